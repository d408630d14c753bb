"""Running the ablation: the extrinsics refinement of the run, each configuration's inputs,
training every seed, scoring on the test split at the validation-chosen operating point, and
the record (``ablation.json``, with ``ablation.md`` from :mod:`.report`).

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from ..data.truth import has_truth
from ..params import LidarParams, MethodParams, RefineParams, TrainParams
from .report import _pm, format_tables, seed_std
from .settings import CONFIGS, METRICS, SPLIT_METRICS, TABLES, AblationSettings, _bits

__all__ = ["run_ablation", "refine_split_extrinsics", "refine_pooled_extrinsics",
           "CALIBRATIONS", "instance_distance", "config_params", "config_inputs",
           "instance_meta", "instance_identity", "reference_coverage", "BANDS", "DETECTORS",
           "build_detector"]


def instance_distance(seq, k: int):
    """``mask -> metres``: the distance of the synthetic obstacle under a ground-truth
    instance mask (majority vote of the instance image), NaN when it is not in the
    synthetic ground truth. For IDR by distance band."""
    from ..data.truth import visible_instances

    inst, visible = visible_instances(seq, k)

    def dist(mask: np.ndarray) -> float:
        ids = inst[mask]
        ids = ids[ids > 0]
        if ids.size == 0:
            return float("nan")
        i = int(np.bincount(ids).argmax())
        return visible.get(i, float("nan"))

    return dist


def instance_identity(seq, k: int):
    """``mask -> (sequence, obstacle id)``: which physical synthetic obstacle a ground-truth
    instance mask shows (majority vote of the instance image; id 0 when none), so that
    confidence intervals resample obstacles, not instance-frames."""
    from ..data.truth import instance_image

    inst = instance_image(seq, k)

    def key(mask: np.ndarray) -> tuple:
        ids = inst[mask]
        ids = ids[ids > 0]
        return (seq.name, int(np.bincount(ids).argmax()) if ids.size else 0)

    return key


#: Distance bands [m] of the record's by-distance tables: to 80 m, beyond the LiDAR's
#: 60 m reach, where only the camera sees an obstacle.
BANDS = tuple((lo, lo + 10) for lo in range(0, 80, 10))


def instance_meta(seq, k: int, label: np.ndarray, covered: np.ndarray | None,
                  reach_m: float) -> list[dict]:
    """What is known about each ground-truth instance of frame ``k`` (4-connected
    components of the label's obstacle mask, in scipy's order): ``distance`` [m],
    ``in_range`` (within ``reach_m`` of the LiDAR, the headline's instances), ``covered``
    (the LiDAR map above 0.5 on one of its pixels), ``key`` (the physical obstacle) and
    ``camouflaged`` (the asphalt's look). Real data without ground truth: distance NaN,
    every instance in range, key and camouflage None."""
    from ..data.labels import obstacle_instances, to_three_classes
    from ..data.truth import obstacles, visible_instances

    ids, n = obstacle_instances(to_three_classes(label) == 2)
    cov = [None] * n
    if covered is not None and n:
        cov = (np.bincount(ids[np.asarray(covered, bool)], minlength=n + 1)[1:] > 0).tolist()
    if not has_truth(seq):
        return [{"distance": float("nan"), "in_range": True, "covered": cov[i], "key": None,
                 "camouflaged": None} for i in range(n)]
    inst, visible = visible_instances(seq, k)
    table = obstacles(seq)
    on = ids > 0
    # The synthetic obstacle under each component: the majority of its instance pixels.
    comp, syn = ids[on].astype(np.int64), inst[on].astype(np.int64)
    key = comp * (int(syn.max(initial=0)) + 1) + syn
    u, cnt = np.unique(key[syn > 0], return_counts=True)
    best: dict[int, tuple[int, int]] = {}
    for kk, c in zip(u.tolist(), cnt.tolist(), strict=True):
        ci, si = divmod(kk, int(syn.max(initial=0)) + 1)
        if c > best.get(ci, (0, 0))[0]:
            best[ci] = (c, si)
    out = []
    for i in range(1, n + 1):
        sid = best.get(i, (0, 0))[1]
        d = visible.get(sid, float("nan"))
        out.append({"distance": float(d), "in_range": bool(np.isfinite(d) and d < reach_m),
                    "covered": cov[i - 1], "key": [seq.name, int(sid)],
                    "camouflaged": bool(table[sid]["camouflaged"]) if sid in table else None})
    return out


def reference_coverage(seqs, truth_keys, method: MethodParams, refined: dict) -> dict:
    """``{(sequence, frame): (H, W) bool}``: where the current-scan confidence map of the
    Image + CM row (refined extrinsics) exceeds 0.5. The same split of the test instances
    (covered / not covered by the LiDAR map) serves every row."""
    from ..evaluation.maps import COVERED_ABOVE
    from ..pipeline import Pipeline

    pipe = Pipeline("current", method,
                    extrinsics={n: np.asarray(e["T"]) for n, e in refined.items()})
    out = {}
    for seq in seqs:
        for k in seq.indices:
            if (seq.name, int(k)) in truth_keys:
                out[(seq.name, int(k))] = pipe(seq.read_frame(k), seq) > COVERED_ABOVE
    return out


REFINES_FROM_COARSE = "; the ablation refines from the coarse extrinsics"


def refine_split_extrinsics(sequences, calib_frames: int = AblationSettings.calib_frames,
                            refine: RefineParams | None = None,
                            lidar: LidarParams | None = None,
                            progress: bool = False) -> dict[str, dict]:
    """Hausdorff-refined ``T_cam_lidar`` of each sequence from its coarse extrinsics and its
    first ``calib_frames`` labelled frames (detector points with ``lidar`` parameters;
    ``refine``: the refinement's; chapter 05).

    Returns ``{name: {"T": 4x4 list, "frames": [...], "error_before": (deg, cm),
    "error_after": (deg, cm) or None, "loss": (before, after) px}}``; errors only where
    the sequence has synthetic ground truth.
    """
    from ..data import as_sequences
    from ..extrinsics.refine import extrinsic_error, refine_rig

    out = {}
    seqs = as_sequences(sequences)
    it = seqs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(seqs, desc="refine extrinsics", unit="seq")
    for seq in it:
        c = seq.calibration
        T0 = c.coarse(f"{seq.path / 'calib.json'}", REFINES_FROM_COARSE)
        frames = _labelled(seq)[:calib_frames]
        rig = refine_rig(seq, T0, refine, frames=frames, select="detector", lidar=lidar)
        entry = {"frames": [int(k) for k in frames]}
        T, res = rig.T, rig.result
        if res is not None:
            entry["loss"] = (float(res.initial_loss), float(res.final_loss))
            entry["flags"] = list(res.flags)
        else:
            entry["loss"] = None
            entry["flags"] = ["no refinement samples: coarse extrinsics kept"]
        entry["T"] = np.asarray(T).tolist()
        if has_truth(seq):
            entry["error_before"] = extrinsic_error(T0, c.T_cam_lidar)
            entry["error_after"] = extrinsic_error(T, c.T_cam_lidar)
        out[seq.name] = entry
    return out


CALIBRATIONS = ("pooled", "per-sequence")


def refine_pooled_extrinsics(train, sequences, calib_frames: int = AblationSettings.calib_frames,
                             refine: RefineParams | None = None,
                             lidar: LidarParams | None = None) -> dict[str, dict]:
    """One Hausdorff refinement of the rig's ``T_cam_lidar`` from its coarse extrinsics,
    on ``calib_frames`` labelled frames of each training sequence (evenly spaced, pooled:
    :func:`smallobs_lite.extrinsics.refine.pool_samples`), given to every sequence.

    ``train`` and ``sequences`` must all share one rig (checked). Returns the same
    mapping as :func:`refine_split_extrinsics`, one entry per sequence of ``sequences``
    with the one refined ``T``; ``frames`` lists, per training sequence, its frames that
    refined it (empty for the others: none of their labels was used), and ``pooled``
    holds the refinement's summary (frames, samples, loss, per-axis errors where the
    truth is known).
    """
    from ..data import as_sequences
    from ..extrinsics.refine import axis_errors, extrinsic_error, refine_rig, same_rig

    train = as_sequences(train)
    seqs = as_sequences(sequences)
    same_rig([s.calibration for s in train + seqs], "the ablation's sequences (pooled "
             "calibration: use calibration='per-sequence' for sequences of several rigs)",
             names=[s.name for s in train + seqs])
    c = train[0].calibration
    T0 = c.coarse(f"{train[0].path / 'calib.json'}", REFINES_FROM_COARSE)
    rig = refine_rig(train, T0, refine, frames_per_sequence=calib_frames, select="detector",
                     lidar=lidar)
    used = rig.frames
    T, res = rig.T, rig.result
    summary = {"frames": sum(len(v) for v in used.values()), "samples": len(rig.samples),
               "sequences": [s.name for s in train]}
    if res is not None:
        summary.update(loss=(float(res.initial_loss), float(res.final_loss)),
                       flags=list(res.flags), seconds=round(res.seconds, 2),
                       weak_steps=[round(float(v), 4) for v in res.weak_steps])
    else:
        summary.update(loss=None, flags=["no refinement samples: coarse extrinsics kept"])
    if has_truth(train[0]):
        summary["axis_error_before"] = [round(float(v), 4) for v in
                                        axis_errors(T0, c.T_cam_lidar)]
        summary["axis_error_after"] = [round(float(v), 4) for v in
                                       axis_errors(T, c.T_cam_lidar)]
    out = {}
    for seq in seqs:
        entry = {"T": np.asarray(T).tolist(), "frames": used.get(seq.name, []),
                 "pooled": summary}
        if has_truth(seq):
            entry["error_before"] = extrinsic_error(T0, seq.calibration.T_cam_lidar)
            entry["error_after"] = extrinsic_error(T, seq.calibration.T_cam_lidar)
        out[seq.name] = entry
    return out


def _ransac(settings: AblationSettings, cache: dict):
    from ..lidar.baselines import RansacDetector

    return RansacDetector(settings.method.lidar)


def _conv1d(settings: AblationSettings, cache: dict):
    if "conv1d" not in cache:
        from ..lidar.baselines import train_conv1d
        from ..synth import lidar_only_scans

        # Trained on scenes of their own (no split contains them), as in notebook 02.
        scans, labels = lidar_only_scans(seed=1000, sequences=settings.conv1d_sequences)
        cache["conv1d"] = train_conv1d(scans, labels, epochs=settings.conv1d_epochs,
                                       threads=settings.train.threads)
    return cache["conv1d"]


#: The detectors a configuration names (``CONFIGS[...]["detector"]``), each built from the
#: run's settings and cache: a callable ``points -> (N,) bool`` (None: the geometric
#: detector of ``run_frame``). The names are the detectors' own (``RansacDetector.name``).
DETECTORS = {"geometric": None, "ransac": _ransac, "conv1d": _conv1d}


def build_detector(name: str | None, settings: AblationSettings, cache: dict | None = None):
    """The detector a configuration names, from :data:`DETECTORS` (None: the geometric
    one), built with the run's ``settings``; ``cache`` keeps a trained one for the next
    configuration. An unknown name is refused."""
    cache = {} if cache is None else cache
    build = DETECTORS.get("geometric" if name is None else name, KeyError)
    if build is KeyError:
        raise ValueError(f"detector: unknown {name!r} (choose from {', '.join(DETECTORS)})")
    return None if build is None else build(settings, cache)


def config_params(config: dict, method: MethodParams) -> MethodParams:
    """The map parameters of one configuration: ``method`` with the row's σ, if any."""
    if "sigma" in config:
        return method.replace(confidence=method.confidence.replace(sigma=config["sigma"]))
    return method


def config_inputs(config: dict, seqs, settings: AblationSettings, refined: dict, cache: dict,
                  validation: bool = False):
    """The inputs of one configuration (an entry of :data:`CONFIGS`) on ``seqs``, as the
    ablation builds them: ``refined`` the refined extrinsics by sequence, ``cache`` shared
    between calls (the Conv-1D detector, the in-range flags). A validation split also
    keeps its full-resolution labels and marks the instances within the LiDAR's reach
    (scored as test is)."""
    from ..segmenter.inputs import build_set

    kw = dict(config)
    ext = kw.pop("extrinsics", None)
    if ext == "refined":
        ext = {name: np.asarray(e["T"]) for name, e in refined.items()}
    elif ext == "calib":  # each sequence's calib.json (synthetic: the true extrinsics)
        ext = None
    det = build_detector(kw.pop("detector", None), settings, cache)
    kw.pop("sigma", None)
    data = build_set(seqs, kw.pop("input"), config_params(config, settings.method),
                     factor=settings.train.factor, extrinsics=ext, detector=det,
                     full_labels=validation, **kw)
    if validation:
        key = ("in-range", id(seqs))
        if key not in cache:
            by_name = {q.name: q for q in seqs}
            reach = settings.method.lidar.max_range
            cache[key] = [np.array([m["in_range"] for m in instance_meta(
                by_name[name], k, lab, None, reach)], bool)
                for (name, k), lab in zip(data.frames, data.labels, strict=True)]
        data.instance_select = cache[key]
    return data


def _save_reference(out: Path, name: str, model, train, hist: dict,
                    settings: AblationSettings, refined: dict) -> None:
    """The reference checkpoint of configuration ``name`` and its training curve."""
    from ..files import atomic_write_bytes
    from ..segmenter.model import save_checkpoint
    from ..segmenter.runs import run_config

    cfg = CONFIGS[name]
    ext = cfg.get("extrinsics", "calib")
    config = run_config(train, settings.train, hist, extrinsics=ext,
                        temporal=cfg.get("temporal", "aggregation"),
                        refined={k: v["T"] for k, v in refined.items()}
                        if ext == "refined" else None,
                        seed=0, ablation_config=name,
                        calibration_frames={k: v["frames"] for k, v in refined.items()})

    def curve_of(h: dict) -> dict:
        return {"loss": [round(float(v), 5) for v in h["loss"]],
                "val": [[i, {k: r[k] for k in ("idr", "ifdr", "pdr", "miou")} | {
                    "iou_obstacle": (r.get("iou") or {}).get("obstacle")}]
                        for i, r in h["val"]],
                "best_iteration": h["best_iteration"], "seconds": h["seconds"],
                "params": h["params"]}

    curve = {"config": name, **curve_of(hist)}
    if "base" in hist:  # the RGB network it was fine-tuned from
        curve["base"] = curve_of(hist["base"])
        config["base_train"] = hist["base"]["params"]
        config["base_best_iteration"] = hist["base"]["best_iteration"]
    folder = out / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    save_checkpoint(folder / f"{name}.pt", model, config)
    atomic_write_bytes(folder / f"{name}.curves.json",
                       (json.dumps(curve, indent=1) + "\n").encode())


def _in_range(meta: dict) -> bool:
    return bool(meta["in_range"])


def _score(model, data, truth, threads: int, point) -> dict:
    """One trained network on the test split, at its validation operating point.

    ``truth`` : {(sequence, frame): (label, instance meta)}; frames without an entry
    (calibration frames) are never scored. The headline counts the instances within the
    LiDAR's reach; the record keeps every instance's detection, the detections at each
    threshold of the curve (``detected_at``) and, for comparison with earlier records,
    the arg-max scores by the course's 20 % rule (``argmax``)."""
    from ..evaluation.operating import PointScore, classes_of, sweep_frame_counts
    from ..evaluation.segmentation import SegmentationMetrics
    from ..segmenter.train import predict_logits

    # The test frames are predicted with the training's thread count (as its validation).
    z = predict_logits(model, data.x, threads=threads)
    scored = [i for i, key in enumerate(data.frames) if key in truth]
    ps = PointScore(point)
    ps.add_frames(z[scored], [truth[data.frames[i]][0] for i in scored],
                  [truth[data.frames[i]][1] for i in scored])
    legacy = SegmentationMetrics()
    for i in scored:
        label = truth[data.frames[i]][0]
        legacy.add(classes_of(z[i], label.shape, None), label)
    res = ps.result(keep=_in_range)
    records = res.pop("records")
    nan = float("nan")

    def rate(sel) -> float:
        v = [r["detected"] for r in records if sel(r)]
        return float(np.mean(v)) if v else nan

    rng = [r for r in records if r["in_range"]]
    res.update({
        "idr_beyond": rate(lambda r: not r["in_range"]),
        "idr_all": rate(lambda r: True),
        "idr_covered": rate(lambda r: r["in_range"] and r["covered"] is True),
        "idr_uncovered": rate(lambda r: r["in_range"] and r["covered"] is False),
        "idr_camouflaged": rate(lambda r: r["in_range"] and r["camouflaged"] is True),
        "idr_visible": rate(lambda r: r["in_range"] and r["camouflaged"] is False),
        "instances_in_range": len(rng),
        "idr_by_band": [{"band": f"{lo}-{hi} m",
                         "instances": sum(lo <= r["distance"] < hi for r in records),
                         "idr": rate(lambda r, lo=lo, hi=hi: lo <= r["distance"] < hi)}
                        for lo, hi in BANDS],
        "instance_detected": [int(r["detected"]) for r in records],
        "instance_records": [{k: r.get(k) for k in ("key", "distance", "covered",
                                                   "camouflaged", "in_range")}
                             for r in records],
        "detected_at": {f"{t:g}": _bits(np.concatenate(
            [sweep_frame_counts(fs, ti, point.min_pixels, ps.min_precision)[0]
             for fs in ps.sweeps])) for ti, t in enumerate(ps.thresholds)},
    })
    old = legacy.result()
    res["argmax"] = {"idr": old["idr"], "ifdr": old["ifdr"], "pdr": old["pdr"],
                     "miou": old["miou"]}
    return res


def _point_of(model, hist: dict, val, train: TrainParams):
    """The kept iterate's operating point, chosen on validation (by the selection itself,
    or afterwards for a run selected at the arg-max)."""
    from ..evaluation.operating import OperatingPoint
    from ..segmenter.train import validate_at_point

    if hist.get("operating_point") is not None:
        return OperatingPoint.from_dict(hist["operating_point"])
    point = validate_at_point(model, val, threads=train.threads,
                              budget=train.budget)["operating_point"]
    hist["operating_point"] = point
    return OperatingPoint.from_dict(point)


def _summary(runs: list[dict]) -> dict:
    out = {}
    for k in METRICS + SPLIT_METRICS:
        if k not in runs[0]:
            continue
        v = np.array([r[k] for r in runs], dtype=np.float64)
        out[k] = {"mean": float(np.nanmean(v)) if np.isfinite(v).any() else float("nan"),
                  "std": seed_std(v),
                  "values": v.tolist()}
    return out


def _labelled(seq) -> list[int]:
    return seq.labelled_frames


def _limit(seqs, n):
    return seqs if n is None else [q[:n] for q in seqs]


def run_ablation(data_root, settings: AblationSettings | None = None, out=None,
                 progress: bool = True) -> dict:
    """Train and score every configuration of ``settings`` for each seed.

    Parameters
    ----------
    data_root : a dataset root with train/, val/ and test/ (e.g. ``course_data()``).
    out : folder for ``ablation.json`` and ``ablation.md`` (written atomically), or None.

    Returns the result dict that ``ablation.json`` holds.
    """
    from ..data import load_sequence, load_split
    from ..files import atomic_write_bytes

    s = settings or AblationSettings()
    _check_settings(s)
    root = Path(data_root).expanduser().resolve()
    out = None if out is None else Path(out).expanduser().resolve()
    t_start = time.perf_counter()
    # Which code made the run, read when it starts: files edited while it runs are not it.
    code = _code_version()
    splits = {sp: _limit([load_sequence(p) for p in load_split(root, sp)], s.max_frames)
              for sp in ("train", "val", "test")}
    for sp, seqs in splits.items():
        if not seqs:
            raise ValueError(f"{root / sp}: the {sp} split has no sequences")
    timing = {}
    t = time.perf_counter()
    every = [q for v in splits.values() for q in v]
    if s.calibration == "pooled":
        refined = refine_pooled_extrinsics(splits["train"], every, s.calib_frames, s.refine,
                                           s.method.lidar)
    else:
        refined = refine_split_extrinsics(every, s.calib_frames, s.refine, s.method.lidar,
                                          progress=progress)
    timing["refine_extrinsics_s"] = time.perf_counter() - t
    truth = _test_truth(splits["test"], refined, s, root)
    run = _Runner(s, splits, refined, truth, timing, out, progress)
    results = {name: run.run_config(name) for name in s.configs}
    timing["total_s"] = time.perf_counter() - t_start
    record = {
        "settings": s.to_dict(),
        "data": str(root), "test_frames_scored": len(truth), "instances": run.instances,
        "extrinsics": refined, "results": results, "timing": timing,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "code": code,
    }
    if out is not None:
        atomic_write_bytes(out / "ablation.json",
                           (json.dumps(record, indent=1, default=float) + "\n").encode())
        atomic_write_bytes(out / "ablation.md", format_tables(record).encode())
    return record


def _check_settings(s: AblationSettings) -> None:
    """Refuse settings that cannot run, naming the field (as its CLI flag)."""
    unknown = [c for c in s.configs if c not in CONFIGS]
    if unknown:
        raise ValueError(f"configs: unknown {unknown} (choose from {', '.join(CONFIGS)})")
    if int(s.seeds) < 1:
        raise ValueError(f"--seeds: expected at least 1, got {s.seeds}")
    if s.table1_seeds is not None and int(s.table1_seeds) < 1:
        raise ValueError(f"--table1-seeds: expected at least 1, got {s.table1_seeds}")
    if s.calibration not in CALIBRATIONS:
        raise ValueError(f"--calibration: expected one of {CALIBRATIONS}, got "
                         f"{s.calibration!r}")
    if isinstance(s.calib_frames, bool) or not isinstance(s.calib_frames, int) or \
            s.calib_frames < 1:
        raise ValueError(f"--calib-frames: expected a positive integer, got "
                         f"{s.calib_frames!r}")
    if s.base is not None and (s.base.factor != s.train.factor
                               or tuple(s.base.widths) != tuple(s.train.widths)):
        raise ValueError("base and train: the RGB base network and its fine-tuning need the "
                         f"same factor and widths, got {s.base.factor}/{s.train.factor} and "
                         f"{tuple(s.base.widths)}/{tuple(s.train.widths)} (set both in the "
                         "--params file's 'base' and 'train')")
    bad = [c for c in s.checkpoints if c not in CONFIGS or CONFIGS[c].get("detector")]
    if bad:
        raise ValueError(f"checkpoints: {bad} are not configurations with the geometric "
                         "detector (a checkpoint must rebuild its own inputs); those of "
                         "the run's configurations that are listed are saved")


def _test_truth(test, refined: dict, s: AblationSettings, root: Path) -> dict:
    """``{(sequence, frame): (label, instance metadata)}`` of every labelled test frame
    that did not refine the extrinsics."""
    keys = [(seq, k) for seq in test for k in _labelled(seq)
            if k not in refined[seq.name]["frames"]]
    if not keys:
        raise ValueError(f"{root / 'test'}: no labelled test frame left after the "
                         f"{s.calib_frames} calibration frames of each sequence"
                         if s.calibration == "per-sequence" else
                         f"{root / 'test'}: no labelled test frame")
    covered = reference_coverage(test, {(q.name, k) for q, k in keys}, s.method, refined)
    truth = {}
    for seq, k in keys:
        label = seq.read_label(k)
        truth[(seq.name, k)] = (label, instance_meta(seq, k, label, covered[(seq.name, k)],
                                                     s.method.lidar.max_range))
    return truth


class _Runner:
    """Trains and scores the configurations of one ablation run, sharing what they can:
    the inputs built (``cache``) and each seed's RGB base network."""

    def __init__(self, s: AblationSettings, splits: dict, refined: dict, truth: dict,
                 timing: dict, out: Path | None, progress: bool):
        self.s, self.splits, self.refined, self.truth = s, splits, refined, truth
        self.timing, self.out, self.progress = timing, out, progress
        self.cache: dict = {}
        self.bases: dict = {}
        self.instances: list = []

    def base_model(self, seed: int):
        """The seed's RGB network (trained once, shared by every row of that seed)."""
        from ..segmenter.train import train_segmenter

        if seed not in self.bases:
            if "rgb-sets" not in self.cache:
                self.cache["rgb-sets"] = {
                    sp: config_inputs(CONFIGS["rgb"], q, self.s, self.refined, self.cache,
                                      validation=sp == "val")
                    for sp, q in self.splits.items() if sp != "test"}
            rgb = self.cache["rgb-sets"]
            model, hist = train_segmenter(rgb["train"], rgb["val"], self.s.base, seed=seed,
                                          progress=self.progress)
            self.bases[seed] = (model, hist)
            self.timing[f"base_seed{seed}_s"] = hist["seconds"]
        return self.bases[seed]

    def run_config(self, name: str) -> dict:
        """One configuration's runs, one per seed, and their summary."""
        s = self.s
        t = time.perf_counter()
        sets = {sp: config_inputs(CONFIGS[name], seqs, s, self.refined, self.cache,
                                  validation=sp == "val")
                for sp, seqs in self.splits.items()}
        t_build = time.perf_counter() - t
        table1 = {c for _, c in TABLES["Table 1 (inputs)"]}
        n_seeds = max(int(s.seeds), int(s.table1_seeds or 0)) if name in table1 \
            else int(s.seeds)
        runs = [self._run_seed(name, sets, seed) for seed in range(n_seeds)]
        result = {"config": CONFIGS[name], "build_seconds": t_build, "runs": runs,
                  "params": config_params(CONFIGS[name], s.method).to_dict(),
                  **_summary(runs)}
        if self.progress:
            print(f"{name:<14} IDR {_pm(result, 'idr')}  iFDR {result['ifdr']['mean']:.3f}"
                  f"  ({t_build:.0f} s inputs, "
                  f"{sum(r['train_seconds'] for r in runs):.0f} s training)", flush=True)
        return result

    def _run_seed(self, name: str, sets: dict, seed: int) -> dict:
        """Train one seed's network of ``name`` (fine-tuned from the seed's base network
        when the settings have one), choose its operating point on validation, score it
        on test."""
        from ..segmenter.model import widen_first_conv
        from ..segmenter.train import train_segmenter

        s = self.s
        init, base_hist = self.base_model(seed) if s.base is not None else (None, None)
        if init is not None and sets["train"].x.shape[1] == 4:
            init = widen_first_conv(init, "zero")
        model, hist = train_segmenter(sets["train"], sets["val"], s.train, seed=seed,
                                      progress=self.progress, init_model=init)
        if base_hist is not None:
            hist["base"] = base_hist
        point = _point_of(model, hist, sets["val"], s.train)
        r = _score(model, sets["test"], self.truth, s.train.threads, point)
        if self.out is not None and seed == 0 and name in s.checkpoints:
            _save_reference(self.out, name, model, sets["train"], hist, s, self.refined)
        inst = r.pop("instance_records")
        self.instances = self.instances or inst  # the same frames and labels for every row
        r.update({"seed": seed, "best_iteration": hist["best_iteration"],
                  "train_seconds": hist["seconds"]})
        return r


def _code_version() -> str:
    """The git commit of the package's checkout (``+dirty`` with local changes), or the
    installed version: which code made a result."""
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("smallobs_lite")
    except PackageNotFoundError:  # run from a source tree that was never installed
        __version__ = "unknown"
    here = str(Path(__file__).resolve().parents[1])  # the whole package, not this folder
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return f"smallobs_lite {__version__}"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


