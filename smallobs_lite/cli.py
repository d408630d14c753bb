"""Command-line interface: ``python -m smallobs_lite <command> ...``.

Each subcommand checks its arguments, calls package functions and reports or saves what
they return, so that what the CLI computes can also be done, and is explained, in a
notebook.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence as Seq

import numpy as np

from .data.sequence import SPLITS
from .maps.temporal import PROPAGATORS
from .params import OBSERVE_STEP, MethodParams, RefineParams, TrainParams
from .segmenter.inputs import INPUTS

__all__ = ["main", "build_parser"]


def _cmd_check(args: argparse.Namespace) -> int:
    from .course.environment import setup

    report = setup(seed=0, verbose=True, strict=False)
    return 1 if report.problems else 0


def _add_check(sub) -> None:
    sp = sub.add_parser("check", help="check the environment (versions, Open3D, torch device)")
    sp.set_defaults(func=_cmd_check)


def _cmd_info(args: argparse.Namespace) -> int:
    from .data import load_sequence

    seq = load_sequence(args.sequence)
    c = seq.calibration
    print(f"sequence   {seq.name}  ({seq.path})")
    print(f"frames     {len(seq)}  labelled {seq.num_labelled}  odometry offset "
          f"{seq.odometry_offset}")
    print(f"camera     {c.width}x{c.height}  fx {c.fx:.2f} fy {c.fy:.2f} cx {c.cx:.2f} "
          f"cy {c.cy:.2f}  distortion {'yes' if c.distortion is not None else 'no'}")
    print(f"calib      {c.source or '(no source given)'}")
    if len(seq):
        k = seq.indices[0] if args.frame is None else args.frame
        pts = seq.read_points(k)
        rings, counts = np.unique(pts[:, 4].astype(int), return_counts=True)
        rng = np.linalg.norm(pts[:, :3], axis=1)
        print(f"frame {k}: {len(pts)} points, range {rng.min():.2f}-{rng.max():.2f} m"
              if len(pts) else f"frame {k}: empty scan")
        print("rings      " + " ".join(f"{r}:{n}" for r, n in zip(rings, counts, strict=True)))
    return 0


def _add_info(sub) -> None:
    sp = sub.add_parser("info", help="summarise a sequence folder (frames, camera, rings)")
    sp.add_argument("sequence", help="a sequence folder in the Small Obstacle Dataset layout")
    sp.add_argument("--frame", type=int, default=None, help="frame number to summarise")
    sp.set_defaults(func=_cmd_info)


def _cmd_synth(args: argparse.Namespace) -> int:
    from .synth import generate

    paths = generate(args.out, preset=args.preset, seed=args.seed, frames=args.frames,
                     overwrite=args.overwrite, progress=not args.quiet)
    for p in paths:
        print(p)
    return 0


def _add_synth(sub) -> None:
    from .synth.generate import PRESETS

    sp = sub.add_parser("synth", help="generate synthetic VLP-16 + camera sequences")
    sp.add_argument("--out", required=True, help="output folder (gets train/ val/ test/)")
    sp.add_argument("--preset", default="samples", help=f"one of: {', '.join(PRESETS)} "
                    "(default: samples)")
    sp.add_argument("--seed", type=int, default=0, help="random seed (default 0); the same "
                    "seed gives byte-identical files on one machine, the same data "
                    "(compare-data) on any")
    sp.add_argument("--frames", type=int, default=None, help="frames per sequence "
                    "(default: the preset's)")
    sp.add_argument("--overwrite", action="store_true", help="replace existing sequences")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_synth)


def _cmd_compare_data(args: argparse.Namespace) -> int:
    from .synth.compare import compare_data

    cmp = compare_data(args.reference, args.other)
    print(cmp.summary())
    return 1 if cmp.violations else 0


def _add_compare_data(sub) -> None:
    sp = sub.add_parser("compare-data", help="do two generated data folders hold the same "
                        "data? (labels and scans identical, images and poses within the "
                        "cross-CPU bounds); exit 1 if not")
    sp.add_argument("reference", help="e.g. data_samples")
    sp.add_argument("other", help="e.g. a folder made by synth --preset samples")
    sp.set_defaults(func=_cmd_compare_data)


def _parse_frames(text: str | None, seq) -> list[int] | None:
    if text is None:
        return None
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            lo = int(a) if a else seq.indices[0]
            hi = int(b) if b else seq.indices[-1] + 1
            return [k for k in seq.indices if lo <= k < hi]
        return [int(v) for v in text.split(",") if v]
    except ValueError:
        raise ValueError(f"--frames: expected START:STOP or a comma list, got {text!r}") from None


def _calibration_sequences(paths: list[str]):
    """Sequences named on the command line: sequence folders, or split folders holding
    them (``course/train``)."""
    from pathlib import Path

    from .data import load_sequence

    seqs = []
    for text in paths:
        p = Path(text).expanduser().resolve()
        if p.is_dir() and not (p / "calib.json").is_file():
            inner = sorted(q for q in p.iterdir() if (q / "calib.json").is_file())
            if not inner:
                raise ValueError(f"{p}: neither a sequence folder (no calib.json) nor a "
                                 "folder of sequences")
            seqs += [load_sequence(q) for q in inner]
        else:
            seqs.append(load_sequence(p))
    return seqs


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .extrinsics.refine import refine_rig, same_rig

    seqs = _calibration_sequences(args.sequence)
    if args.frames_per_sequence is not None and args.frames_per_sequence < 1:
        raise ValueError(f"--frames-per-sequence: expected a positive integer, got "
                         f"{args.frames_per_sequence}")
    if args.frames is not None and args.frames_per_sequence is not None:
        raise ValueError("--frames and --frames-per-sequence: give one of them")
    if len(seqs) > 1 and args.frames is not None:
        raise ValueError("--frames: several sequences are pooled; use --frames-per-sequence")
    if len(seqs) > 1 or args.frames_per_sequence is not None:
        same_rig([q.calibration for q in seqs], "calibrate", names=[str(q.path) for q in seqs],
                 start="T_cam_lidar_coarse" if args.init == "coarse" else "T_cam_lidar")
    seq = seqs[0]
    c = seq.calibration
    T0 = c.coarse(f"{seq.path / 'calib.json'}", "; use --init current") \
        if args.init == "coarse" else c.T_cam_lidar
    out = Path(args.out).expanduser().resolve() if args.out else None
    if out is not None and out.exists() and not args.overwrite:
        raise FileExistsError(f"--out {out}: exists (pass --overwrite to replace it)")
    method = _method_params(args)
    refine = RefineParams.from_dict(_load_params_file(args.params).get("refine"),
                                    "--params refine")
    flags = {k: getattr(args, k) for k in ("loss", "edge", "prior") if getattr(args, k)
             is not None}
    if args.weak_max is not None:
        flags["weak_max"] = None if args.weak_max.lower() == "none" else \
            _number(args.weak_max, "--weak-max")
    refine = refine.replace(**flags)
    rig = refine_rig(seqs, T0, refine, frames=_parse_frames(args.frames, seq),
                     frames_per_sequence=args.frames_per_sequence, select=args.select,
                     lidar=method.lidar)
    samples, res = rig.samples, rig.result
    if res is None or (not any(s.kind == "obstacle" for s in samples) and not refine.edge):
        where = seq.path if len(seqs) == 1 else f"{len(seqs)} sequences ({seq.path} ...)"
        raise ValueError(f"{where}: no frame with labelled obstacles and LiDAR obstacle "
                         "points near them")
    obst = [s for s in samples if s.kind == "obstacle"]
    name = seq.name if len(seqs) == 1 else f"{len(seqs)} sequences pooled ({seqs[0].name} ...)"
    _print_refinement(rig, name, seq, args.select, method)
    if rig.refusal:
        print(f"refused    {rig.refusal}; nothing written", file=sys.stderr)
        return 1
    if out is not None:
        from .data.camera import Calibration

        Calibration(K=c.K, T_cam_lidar=res.T, width=c.width, height=c.height,
                    distortion=c.distortion, T_cam_lidar_coarse=T0,
                    source=f"Hausdorff refinement of {name} ({refine.loss}, edge "
                           f"{refine.edge:g}, {len(obst)} obstacles); T_cam_lidar_coarse = "
                           "the start").save(out)
        print(f"wrote      {out}")
    return 0


def _print_refinement(rig, name: str, seq, select: str, method) -> None:
    """calibrate's report: the samples, what they observe, the loss, the errors per axis
    where the truth is known, the flags and the parameters."""
    import json

    from .data.truth import has_truth
    from .extrinsics.observability import XI_NAMES
    from .extrinsics.refine import axis_errors

    samples, res, refine, T0 = rig.samples, rig.result, rig.params, rig.T_init
    obst = [s for s in samples if s.kind == "obstacle"]
    edges = [s for s in samples if s.kind == "edge"]
    print(f"sequence   {name}: {len({(s.sequence, s.index) for s in samples})} frames, "
          f"{len(obst)} obstacles, {sum(len(s.points) for s in obst)} points ({select})"
          + (f", {sum(len(s.points) for s in edges)} road-edge points" if edges else ""))
    ob = res.observability
    print(f"observe    largest point shift [px] per {OBSERVE_STEP} step along each singular "
          f"direction (weak below {refine.min_shift_px:g} px): "
          + " ".join(f"{v:.2f}" for v in ob.shifts))
    print("sigma      1-sigma per px of noise: " + ", ".join(
        f"{XI_NAMES[i].split(' (')[0]} {ob.sigma[i]:.3g} {'cm' if i < 3 else 'deg'}"
        for i in range(6)))
    for d in ob.unobservable:
        print(f"weak       {d}")
    print(f"loss       {refine.loss}" + (f" + {refine.edge:g} x road edge" if refine.edge
                                         else "") +
          f": {res.initial_loss:.2f} px -> {res.final_loss:.2f} px in {res.iterations} "
          f"iterations, {res.seconds:.1f} s")
    if res.weak_steps.size:
        print("moved      along the weak directions: " + " ".join(
            f"{v:+.2f}" for v in res.weak_steps) + " steps (bound: "
            + ("none" if refine.weak_max is None else f"{refine.weak_max:g}") + ")")
    if has_truth(seq):
        for label, T in (("start", T0), ("refined", res.T)):
            ax = axis_errors(T, seq.calibration.T_cam_lidar)
            print(f"{label:<10} error per axis (synthetic: true extrinsics known): pitch "
                  f"{ax[0]:.3f} yaw {ax[1]:.3f} roll {ax[2]:.3f} deg; x {ax[3]:.2f} "
                  f"y {ax[4]:.2f} z {ax[5]:.2f} cm")
    for f in res.flags:
        print(f"note       {f}")
    print("params     " + json.dumps({"refine": refine.to_dict(),
                                      "lidar": method.lidar.to_dict()}))


def _add_calibrate(sub) -> None:
    from .params import LOSSES

    sp = sub.add_parser("calibrate", help="refine T_cam_lidar by the Hausdorff projection loss")
    sp.add_argument("sequence", nargs="+", help="a labelled sequence folder; several, or a "
                    "split folder of them (one rig), are pooled into one refinement")
    sp.add_argument("--frames", default=None, help="START:STOP or a comma list of frames "
                    "(one sequence)")
    sp.add_argument("--frames-per-sequence", type=int, default=None, help="pooled: labelled "
                    "frames taken from each sequence, evenly spaced (default: all)")
    sp.add_argument("--edge", type=float, default=None, help="weight of the road-edge term "
                    f"(default {RefineParams().edge:g}; 0: the paper's loss alone)")
    sp.add_argument("--weak-max", default=None, help=f"at most this many {OBSERVE_STEP} steps "
                    "along each weak direction, or 'none' (default "
                    f"{RefineParams().weak_max})")
    sp.add_argument("--prior", type=float, default=None, help="weight of the pull towards "
                    f"the start along weak directions (default {RefineParams().prior:g})")
    sp.add_argument("--out", default=None, help="write the refined calib.json here")
    sp.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    sp.add_argument("--loss", default=None, choices=list(LOSSES),
                    help=f"per-sample reduction (default {RefineParams().loss})")
    sp.add_argument("--select", default="detector", choices=["detector", "truth"],
                    help="points from the breakpoint detector (default) or, synthetic only, "
                    "the per-point labels (an upper bound)")
    sp.add_argument("--init", default="coarse", choices=["coarse", "current"],
                    help="start from T_cam_lidar_coarse (default) or T_cam_lidar")
    _method_flags(sp)
    sp.set_defaults(func=_cmd_calibrate)


def _number(text: str, flag: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{flag}: expected a number or 'none', got {text!r}") from None


def _load_params_file(path: str | None) -> dict:
    """A JSON file of parameters: ``{"method": {...}, "train": {...}, "refine": {...}}``
    and, for ``ablate``, ``"base"`` (the RGB base network's training); each optional,
    ``python -m smallobs_lite params --json`` prints the defaults."""
    import json
    from pathlib import Path

    if path is None:
        return {}
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise FileNotFoundError(f"--params {p}: file not found")
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"--params {p}: not JSON ({exc})") from None
    if not isinstance(d, dict) or set(d) - {"method", "train", "refine", "base"}:
        raise ValueError(f"--params {p}: expected an object with keys 'method', 'train', "
                         f"'refine' and/or 'base' (as `params --json` prints), got "
                         f"{sorted(d) if isinstance(d, dict) else type(d).__name__}")
    return d


def _method_params(args: argparse.Namespace) -> MethodParams:
    """MethodParams from --params, then the single-field flags (--sigma, --d-th)."""
    d = _load_params_file(getattr(args, "params", None))
    m = MethodParams.from_dict(d.get("method"), "--params method")
    if getattr(args, "sigma", None) is not None:
        m = m.replace(confidence=m.confidence.replace(sigma=args.sigma))
    if getattr(args, "d_th", None) is not None:
        m = m.replace(lidar=m.lidar.replace(d_th=args.d_th))
    return m


def train_params_of(args: argparse.Namespace, default: TrainParams | None = None,
                    section: str = "train") -> TrainParams:
    """TrainParams from --params (its ``section``; without one, ``default``), then the
    single-field flags."""
    d = _load_params_file(getattr(args, "params", None))
    t = default or TrainParams()
    if section in d:  # the file's fields on top of the command's own defaults
        if not isinstance(d[section], dict):
            raise ValueError(f"--params {section}: expected an object of fields, got "
                             f"{type(d[section]).__name__}")
        t = TrainParams.from_dict({**t.to_dict(), **d[section]}, f"--params {section}")
    changes = {k: getattr(args, k) for k in ("iters", "batch", "lr", "eval_every", "factor",
                                             "threads")
               if getattr(args, k, None) is not None}
    if getattr(args, "crop", None) is not None:
        changes["crop"] = _parse_crop(args.crop)
    return t.replace(**changes)


def _data_root(text: str):
    from pathlib import Path

    from .data.paths import samples_root
    from .synth.course import course_data

    if text == "samples":
        return samples_root()
    if text == "course":
        return course_data()
    root = Path(text).expanduser().resolve()
    if not root.is_dir():
        raise FileNotFoundError(f"--data {root}: folder not found")
    return root


def _parse_crop(text: str):
    if text.lower() == "none":
        return None
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--crop: expected HxW (e.g. 64x128) or 'none', got {text!r}") \
            from None
    return (h, w)


def _cmd_train(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from .data import load_split
    from .files import atomic_write_bytes
    from .segmenter.inputs import build_set
    from .segmenter.model import save_checkpoint
    from .segmenter.runs import EXTRINSICS, run_config
    from .segmenter.train import train_segmenter

    out = Path(args.out).expanduser().resolve()
    if (out / "model.pt").exists() and not args.overwrite:
        raise FileExistsError(f"--out {out}: holds a model already (pass --overwrite)")
    method, tp = _method_params(args), train_params_of(args)
    root = _data_root(args.data)
    kw = dict(factor=tp.factor, extrinsics=EXTRINSICS[args.extrinsics],
              temporal=args.temporal, progress=True)
    train = build_set(load_split(root, "train"), args.input, method, **kw)
    val = build_set(load_split(root, "val"), args.input, method, full_labels=True, **kw)
    model, hist = train_segmenter(train, val, tp, seed=args.seed, progress=True)
    # Everything the inputs depend on, so that evaluate rebuilds them the same way.
    config = run_config(train, tp, hist, extrinsics=args.extrinsics, temporal=args.temporal,
                        data=str(root), seed=args.seed)
    save_checkpoint(out / "model.pt", model, config)
    record = {"config": config, "loss": hist["loss"], "seconds": hist["seconds"],
              "val": [{"iteration": i, **{k: v for k, v in r.items() if k != "iou"},
                       "iou": r["iou"]} for i, r in hist["val"]]}
    atomic_write_bytes(out / "history.json", (json.dumps(record, indent=1) + "\n").encode())
    best = dict(hist["val"])[hist["best_iteration"]]
    print(f"trained {args.input} in {hist['seconds']:.0f} s; best validation IDR "
          f"{best['idr']:.3f} at iteration {hist['best_iteration']} -> {out / 'model.pt'}")
    return 0


def _add_train(sub) -> None:
    tp = TrainParams()
    sp = sub.add_parser("train", help="train the compact segmenter (model selection on val)")
    sp.add_argument("--input", default="rgb+cm+tp", choices=list(INPUTS))
    sp.add_argument("--data", default="course", help="dataset root with train/ val/, or "
                    "'course' (generated on first use) or 'samples'")
    sp.add_argument("--out", required=True, help="run folder, e.g. runs/NAME")
    sp.add_argument("--extrinsics", default="calib", choices=["calib", "coarse"],
                    help="extrinsics of the maps: each sequence's calib.json T_cam_lidar "
                    "(default) or its T_cam_lidar_coarse")
    sp.add_argument("--temporal", default="aggregation", choices=sorted(PROPAGATORS),
                    help="temporal propagation of rgb+cm+tp (default: the paper's "
                    "template aggregation)")
    _train_flags(sp)
    sp.add_argument("--batch", type=int, default=None, help=f"default {tp.batch}")
    sp.add_argument("--crop", default=None, help="training crops HxW at the training "
                    f"resolution, or 'none' for whole frames (default "
                    f"{'x'.join(map(str, tp.crop))})")
    sp.add_argument("--lr", type=float, default=None, help=f"default {tp.lr:g}")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--factor", type=int, default=None,
                    help=f"downscaling (default {tp.factor}: 1280x720 -> 320x180)")
    _method_flags(sp)
    sp.add_argument("--overwrite", action="store_true")
    sp.set_defaults(func=_cmd_train)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from .data import load_sequence, load_split
    from .evaluation.operating import PointScore
    from .files import atomic_write_bytes, encode_image
    from .segmenter.model import load_checkpoint
    from .segmenter.runs import checkpoint_threads, operating_point, rebuild_inputs
    from .segmenter.train import predict_logits, score_full_resolution

    run = Path(args.run).expanduser().resolve()
    model, cfg = load_checkpoint(run / "model.pt")
    point = operating_point(cfg, str(run / "model.pt"))
    root = _data_root(args.data) if args.data else Path(cfg["data"])
    seqs = [load_sequence(p) for p in load_split(root, args.split)]
    data = rebuild_inputs(seqs, cfg, str(run / "model.pt"), progress=True)
    logits = predict_logits(model, data.x, threads=checkpoint_threads(cfg))
    by_name = {s.name: s for s in seqs}
    save = Path(args.save_predictions).expanduser().resolve() if args.save_predictions else None

    def save_png(key, full):
        atomic_write_bytes(save / key[0] / f"{key[1]:010d}.png", encode_image(full))

    # scored at full resolution against the real labels
    if point is None:  # a checkpoint made before operating points: its arg-max
        truth = {(name, k): (by_name[name].read_label(k), None) for name, k in data.frames}
        res = score_full_resolution(logits.argmax(1).astype("uint8"), data.frames, truth,
                                    on_frame=save_png if save is not None else None)
        how = "full (arg-max upsampled nearest: the checkpoint records no operating point)"
    else:
        score = PointScore(point)
        for (name, k), lg in zip(data.frames, logits, strict=True):
            classes = score.add(lg, by_name[name].read_label(k))
            if save is not None:
                save_png((name, k), classes)
        res = score.result()
        res.pop("records")
        how = ("full (logits upsampled bilinearly), at the checkpoint's operating point: "
               f"p(obstacle) >= {point.threshold:g}, components of {point.min_pixels} px "
               "or more")
    res.update({"split": args.split, "input": cfg["input"], "frames": len(data),
                "data": str(root), "resolution": how,
                "extrinsics": cfg.get("extrinsics", "calib"), "temporal": cfg.get("temporal"),
                "params": {"method": None if data.params is None else data.params.to_dict(),
                           "train": cfg.get("train")}})
    out = run / f"metrics_{args.split}.json"
    atomic_write_bytes(out, (json.dumps(res, indent=1) + "\n").encode())
    extra = "" if point is None else f", {res['false_per_frame']:.2f} false components/frame"
    print(f"{cfg['input']} on {args.split} ({len(data)} frames), {how}: IDR {res['idr']:.3f}"
          f"{extra}, iFDR {res['ifdr']:.3f}, PDR {res['pdr']:.3f}, mIoU {res['miou']:.3f} "
          f"-> {out}")
    return 0


def _add_evaluate(sub) -> None:
    sp = sub.add_parser("evaluate", help="evaluate a trained run on a split (full resolution, "
                        "inputs rebuilt with the parameters the run was trained with)")
    sp.add_argument("run", help="run folder written by 'train'")
    sp.add_argument("--split", default="test", choices=list(SPLITS))
    sp.add_argument("--data", default=None, help="dataset root (default: the training one)")
    sp.add_argument("--save-predictions", default=None,
                    help="write one PNG (0/1/2) per frame here, named like the labels")
    sp.set_defaults(func=_cmd_evaluate)


def _cmd_student_copy(args: argparse.Namespace) -> int:
    from .course.exercises import student_copy

    report = student_copy(args.out_dir, args.notebooks, overwrite=args.overwrite)
    n = sum(len(v) for v in report.values())
    for name, ex in report.items():
        print(f"{name:<44} {len(ex)} exercise(s) stubbed" + (f": {', '.join(ex)}" if ex else ""))
    print(f"wrote {len(report)} notebooks ({n} exercises) to {args.out_dir}")
    return 0


def _add_student_copy(sub) -> None:
    sp = sub.add_parser("student-copy", help="write the student version of the notebooks "
                        "(solution cells replaced by stubs)")
    sp.add_argument("out_dir", help="folder to create (refused if it exists)")
    sp.add_argument("--notebooks", default=None, help="source folder (default: the course's)")
    sp.add_argument("--overwrite", action="store_true")
    sp.set_defaults(func=_cmd_student_copy)


def ablate_settings_of(args: argparse.Namespace):
    """The AblationSettings of an ``ablate`` command line."""
    from .ablation import CONFIGS, AblationSettings

    configs = tuple(args.configs.split(",")) if args.configs else tuple(CONFIGS)
    d = AblationSettings()
    if args.from_scratch and args.base_iters is not None:
        raise ValueError("--base-iters: there is no base network with --from-scratch")
    base = None if args.from_scratch else train_params_of(
        argparse.Namespace(params=args.params, iters=args.base_iters, threads=args.threads),
        d.base, "base")
    # From scratch, every row trains with the package's full recipe (TrainParams).
    train = train_params_of(args, TrainParams() if args.from_scratch else d.train)
    return AblationSettings(seeds=args.seeds, table1_seeds=args.table1_seeds,
                            configs=configs, max_frames=args.max_frames,
                            calib_frames=args.calib_frames, calibration=args.calibration,
                            base=base, train=train, method=_method_params(args),
                            refine=RefineParams.from_dict(
                                _load_params_file(args.params).get("refine"),
                                "--params refine"))


def _froc_png(record: dict, out) -> str:
    """The record's curves as froc.png beside it (ablation.md refers to it)."""
    import io
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg", force=False)
    from .course.plotting import froc_curves
    from .files import atomic_write_bytes

    ax = froc_curves(record)
    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(Path(out).expanduser().resolve() / "froc.png", buf.getvalue())
    return "froc.png"


def _cmd_ablate(args: argparse.Namespace) -> int:
    from .ablation import run_ablation

    s = ablate_settings_of(args)
    rec = run_ablation(_data_root(args.data), s, out=args.out)
    from .ablation import format_tables

    print(format_tables(rec))
    wrote = ["ablation.json", "ablation.md"]
    if rec["results"] and "operating_point" in next(iter(rec["results"].values()))["runs"][0]:
        wrote.append(_froc_png(rec, args.out))
    print(f"wrote {', '.join(f'{args.out}/{w}' for w in wrote)}")
    return 0


def _add_ablate(sub) -> None:
    tp = TrainParams()
    from .ablation import AblationSettings

    ab = AblationSettings()
    sp = sub.add_parser("ablate", help="the analogues of the paper's Tables 1, 4, 5 and 6 "
                        "(train and score each input configuration for several seeds)")
    sp.add_argument("--seeds", type=int, default=ab.seeds)
    sp.add_argument("--table1-seeds", type=int, default=None, help="more seeds for Table 1's "
                    "rows (default: --seeds)")
    sp.add_argument("--data", default="course", help="dataset root with train/ val/ test/, "
                    "or 'course' (generated on first use) or 'samples'")
    sp.add_argument("--out", default="results", help="folder for ablation.json and ablation.md")
    _train_flags(sp, ab.train.iters)
    sp.add_argument("--configs", default=None, help="comma-separated subset of the "
                    "configurations (default: all)")
    sp.add_argument("--max-frames", type=int, default=None,
                    help="use only the first frames of each sequence (reduced runs)")
    sp.add_argument("--base-iters", type=int, default=None, help="steps of each seed's RGB "
                    f"base network (default {ab.base.iters})")
    sp.add_argument("--from-scratch", action="store_true", help="train every row from "
                    f"scratch with the package's recipe ({tp.iters} steps unless --iters) "
                    "instead of fine-tuning the seed's RGB network")
    sp.add_argument("--calibration", default=ab.calibration,
                    choices=["pooled", "per-sequence"], help="refine the rig's extrinsics "
                    "once on the training split (pooled, default: the paper's protocol) or "
                    "each sequence on its own first frames")
    sp.add_argument("--calib-frames", type=int, default=ab.calib_frames,
                    help="labelled frames per training sequence (pooled) or per sequence "
                    "that refine the extrinsics (per-sequence: never scored in the test "
                    "split)")
    _method_flags(sp)
    sp.set_defaults(func=_cmd_ablate)


def _load_recording(args: argparse.Namespace):
    """(frame, calib or None, history frames or None, description, sequence name or None)
    for `frame`."""
    from pathlib import Path

    from .data import HDL64E_ELEVATIONS_DEG, VLP16_ELEVATIONS_DEG, Calibration, Frame
    from .files import read_image
    from .lidar.sensors import PROFILES

    elev = {"vlp16": VLP16_ELEVATIONS_DEG, "hdl64": HDL64E_ELEVATIONS_DEG,
            None: None}[args.elevations]
    if elev is None and args.sensor in PROFILES:  # a named sensor brings its table
        elev = np.asarray(PROFILES[args.sensor].elevations_deg)
    src = Path(args.input).expanduser().resolve()
    if not src.exists():
        raise FileNotFoundError(f"INPUT {src}: not found")

    def image_and_calib():
        calib = None
        image = read_image(Path(args.image).expanduser().resolve()) if args.image else None
        if args.calib:
            cp = Path(args.calib).expanduser().resolve()
            if cp.suffix == ".txt":
                from .data import read_kitti_calib

                if image is None:
                    raise ValueError(f"--calib {cp}: a KITTI calib.txt holds no image size: "
                                     "give the frame's image with --image")
                calib = read_kitti_calib(cp, image=image)
            else:
                calib = Calibration.load(cp)
        if (image is None) != (calib is None):
            raise ValueError("--image and --calib go together (the maps need both)")
        return image, calib

    if src.is_dir() and (args.image or args.calib):
        raise ValueError(f"--image/--calib: INPUT {src} is a folder, which holds its own "
                         "image(s) and calibration; give them only with a .pcd or .bin")
    if src.is_dir() and (src / "image_2").is_dir():
        from .data.formats import load_kitti_frame

        frame, calib = load_kitti_frame(src, args.index, elevations_deg=elev, rings=args.rings)
        return frame, calib, None, f"KITTI {src} frame {args.index:06d}", None
    if src.is_dir():
        from .data import load_sequence

        seq = load_sequence(src)
        k = seq.indices[0] if args.frame is None else args.frame
        if k not in seq.indices:
            raise ValueError(f"--frame {k}: not a frame of {src} ({seq.indices[0]}.."
                             f"{seq.indices[-1]})")
        pos = seq.indices.index(k)
        # Temporal propagation looks back `history` frames; twice that lets a jump reset.
        back = 2 * _method_params(args).temporal.history
        hist = [seq.read_frame(i) for i in seq.indices[max(0, pos - back):pos]]
        return seq.read_frame(k), seq.calibration, hist, f"sequence {src} frame {k}", seq.name
    if src.suffix.lower() == ".pcd":
        from .data import read_pcd

        points = read_pcd(src, elevations_deg=elev, invalid="drop")
    elif src.suffix.lower() == ".bin":
        from .data import read_kitti_velodyne

        points = read_kitti_velodyne(src, elev, rings=args.rings, invalid="drop")
    else:
        raise ValueError(f"INPUT {src}: expected a .pcd or .bin file, a KITTI folder (with "
                         "image_2/) or a sequence folder")
    image, calib = image_and_calib()
    if image is not None and (image.shape[1], image.shape[0]) != (calib.width, calib.height):
        raise ValueError(f"--image is {image.shape[1]}x{image.shape[0]} px but --calib says "
                         f"{calib.width}x{calib.height}")
    frame = Frame(image=image, label=None, points=points, pose=None, index=0)
    return frame, calib, None, str(src), None


def _cmd_course_data(args: argparse.Namespace) -> int:
    import time

    from .synth.course import course_data

    t0 = time.perf_counter()
    root = course_data(seed=args.seed, progress=not args.quiet)
    print(f"course data ready in {root} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _add_course_data(sub) -> None:
    sp = sub.add_parser("course-data", help="generate the course data set once (chapters "
                        "06-08; a few minutes with a progress bar), or say where it is")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_course_data)


def _cmd_world_stats(args: argparse.Namespace) -> int:
    import json

    from .synth.stats import format_world_statistics, world_statistics

    stats = world_statistics(_data_root(args.data))
    if not stats:
        raise ValueError(f"--data {args.data}: no synthetic sequence (with ground_truth/) "
                         "under train/, val/ or test/")
    print(json.dumps(stats, indent=1) if args.json else format_world_statistics(stats))
    return 0


def _add_world_stats(sub) -> None:
    sp = sub.add_parser("world-stats", help="what a synthetic data set holds: obstacles per "
                        "split, LiDAR hit rate by distance band, obstacle/road contrast")
    sp.add_argument("--data", default="course", help="dataset root, 'course' or 'samples'")
    sp.add_argument("--json", action="store_true", help="print JSON")
    sp.set_defaults(func=_cmd_world_stats)


def _cmd_frame(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .lidar.sensors import apply_profile, sensor_profile
    from .report import write_frame_report

    frame, calib, hist, what, seq_name = _load_recording(args)
    profile, chosen = sensor_profile(args.sensor, frame.points)
    points, note = apply_profile(frame.points, profile)
    if note is not None:
        frame = replace(frame, points=points)
        hist = None if hist is None else [replace(f, points=apply_profile(f.points, profile)[0])
                                          for f in hist]
    sensor = {**profile.to_dict(), "chosen": chosen, "note": note}
    rec = write_frame_report(frame, calib, args.out, _method_params(args),
                             checkpoint=args.checkpoint, history_frames=hist, source=what,
                             overwrite=args.overwrite, sequence=seq_name, sensor=sensor)
    d = rec["diagnostics"]
    t = rec["timings_ms"]
    print(f"input      {what}: {rec['points']} points")
    print(f"sensor     {profile.label}, {chosen}" + (f"; {note}" if note else ""))
    print(f"found      {rec['segments']} segments, {rec['obstacle_points']} obstacle points; "
          f"road estimate {rec['road_points']} points")

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    print(f"ground     tilt {fmt(d['plane_tilt_deg'], '.2f')} deg, sensor "
          f"{fmt(d['sensor_height_m'], '.2f')} m above it; road covers "
          f"{fmt(d['road_share_of_ground'], '.0%')} of {d['ground_points'] or 0} ground "
          f"points; {fmt(d['in_view_share'], '.1%')} of the points in view")
    print("time       " + ", ".join(f"{k} {v:.1f} ms" for k, v in t.items())
          + " (this process's first frame: one-time warm-up included; `python -m "
          "smallobs_lite bench lidar` times repeated frames)")
    for w in d["warnings"]:
        print(f"WARNING    {w}")
    if "segmentation" in rec:
        sg = rec["segmentation"]
        op = sg.get("operating_point")
        at = ("at the arg-max (the checkpoint records no operating point)" if op is None else
              f"at its operating point p(obstacle) >= {op['threshold']:g}, components >= "
              f"{op['min_pixels']} px")
        print(f"segmenter  {sg['input']}: {sg['pixels']['obstacle']} obstacle pixels {at}")
        if sg.get("maps_extrinsics"):
            print(f"maps       built with {sg['maps_extrinsics']}")
    print(f"wrote      {args.out}: {', '.join(rec['files'])}")
    return 0


def _add_frame(sub) -> None:
    from .lidar.sensors import SENSOR_CHOICES

    sp = sub.add_parser("frame", help="run the method on one recording (PCD, KITTI, a "
                        "sequence frame) and write overlay, map and diagnostics")
    sp.add_argument("input", help="a .pcd or KITTI .bin file, a KITTI folder (velodyne/, "
                    "image_2/, calib/) or a sequence folder (Small Obstacle Dataset layout)")
    sp.add_argument("--out", required=True, help="folder to write (refused if it exists)")
    sp.add_argument("--image", default=None, help="the camera image (with a .pcd/.bin)")
    sp.add_argument("--calib", default=None, help="calib.json, or a KITTI calib.txt (with "
                    "a .pcd/.bin)")
    sp.add_argument("--index", type=int, default=0, help="KITTI folder: the frame number")
    sp.add_argument("--frame", type=int, default=None, help="sequence folder: the frame "
                    "number (default the first)")
    sp.add_argument("--elevations", default=None, choices=["vlp16", "hdl64"],
                    help="laser table for rings recovered from elevation (default: the "
                    "reader's)")
    sp.add_argument("--rings", default="auto", choices=["auto", "order", "elevation"],
                    help="KITTI .bin: rings from the scan order (auto: when laser by laser) "
                    "or from the elevation table")
    sp.add_argument("--checkpoint", default=None, help="a model.pt from train: also the "
                    "segmentation, with the input kind it was trained on")
    sp.add_argument("--sensor", default="auto", choices=SENSOR_CHOICES,
                    help="sensor profile (default auto: from the data's ring count, 16 a "
                    "VLP-16, 64 an HDL-64E, else generic); hdl64-as-vlp16 keeps the rings "
                    "nearest a VLP-16's; a named sensor's table recovers rings from "
                    "elevation unless --elevations says otherwise")
    sp.add_argument("--overwrite", action="store_true")
    _method_flags(sp)
    sp.set_defaults(func=_cmd_frame)


def _cmd_params(args: argparse.Namespace) -> int:
    import json

    from .params import BaselineParams, describe

    objs = {"method": MethodParams(), "refine": RefineParams(), "train": TrainParams()}
    if args.json:  # what --params FILE.json takes (the baselines are set in Python only)
        print(json.dumps({k: v.to_dict() for k, v in objs.items()}, indent=1))
        return 0
    print(f"{'parameter':<28} {'default':<16} {'unit':<10} {'paper':<16} meaning")
    for v in [*objs.values(), BaselineParams()]:
        print(describe(v))
    return 0


def _add_params(sub) -> None:
    sp = sub.add_parser("params", help="every parameter of the method: default, unit, paper "
                        "section, meaning")
    sp.add_argument("--json", action="store_true", help="print the defaults as JSON (a "
                    "starting point for --params FILE.json)")
    sp.set_defaults(func=_cmd_params)


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    return run_bench(args.what, frames=args.frames, repeats=args.repeats)


def _add_bench(sub) -> None:
    from .bench import BENCHES

    sp = sub.add_parser("bench", help="benchmarks: medians and splits on this machine")
    sp.add_argument("what", choices=list(BENCHES),
                    help="what to benchmark")
    sp.add_argument("--frames", type=int, default=20, help="frames per repeat (default 20)")
    sp.add_argument("--repeats", type=int, default=3, help="repeats (default 3)")
    sp.set_defaults(func=_cmd_bench)


def _method_flags(sp) -> None:
    """The flags every command that builds maps takes: --params, --sigma, --d-th."""
    sp.add_argument("--params", default=None, metavar="FILE.json",
                    help="parameters to start from: {\"method\": {...}, \"train\": "
                    "{...}} as `python -m smallobs_lite params --json` prints them")
    sp.add_argument("--sigma", type=float, default=None, help="confidence-map sigma "
                    f"[px] (default {MethodParams().confidence.sigma:g})")
    sp.add_argument("--d-th", type=float, default=None, help="breakpoint threshold [m] "
                    f"(default {MethodParams().lidar.d_th:g})")


def _train_flags(sp, iters: int = TrainParams.iters) -> None:
    """The flags of the commands that train: --iters, --eval-every, --threads."""
    tp = TrainParams()
    sp.add_argument("--iters", type=int, default=None, help=f"default {iters}")
    sp.add_argument("--eval-every", type=int, default=None,
                    help=f"validation interval (default {tp.eval_every})")
    sp.add_argument("--threads", type=int, default=None,
                    help=f"torch CPU threads (default {tp.threads}: the cores this "
                    "process may use). The same seed and the same count give the same "
                    "network; another count, another, equally valid, one (the committed "
                    "record: --threads 2)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m smallobs_lite",
        description="smallobs_lite: LiDAR guided small obstacle segmentation, the course "
        "package. Run a subcommand with --help for its options.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    # Each command's flags are written beside the command (_add_<cmd> after _cmd_<cmd>);
    # this order is the order --help lists them in.
    for add in (_add_check, _add_info, _add_synth, _add_compare_data, _add_course_data,
                _add_world_stats, _add_calibrate, _add_train, _add_evaluate, _add_ablate,
                _add_frame, _add_params, _add_student_copy, _add_bench):
        add(sub)
    return p


def main(argv: Seq[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, FileExistsError, PermissionError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
