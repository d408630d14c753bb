"""The analogues of the paper's Tables 1, 4, 5 and 6 on the synthetic course data.

One *configuration* is one way to build the network's input (which LiDAR detector, which
temporal propagation, which extrinsics, which σ); each is trained with several seeds and
scored on the test split. The tables are views on the configurations:

=========  ==============================================================================
Table 1    rgb / rgb+cm / rgb+cm+tp (refined extrinsics, σ = 5 px, geometric detector)
Table 4    the map's LiDAR detector: RANSAC / Conv-1D / geometric (rgb+cm)
Table 5    temporal propagation: forward projection by odometry / template aggregation
Table 6    extrinsics coarse / refined, σ = 5 and 7 px (rgb+cm)
=========  ==============================================================================

Protocol, chosen so that no test label builds a test input:

* The extrinsics are refined once, as in the paper: all sequences were recorded with one
  rig (one camera, one coarse calibration), and the Hausdorff refinement (chapter 05, with
  its road-edge term) is run on ``calib_frames`` labelled frames of each *training*
  sequence, pooled, from the coarse extrinsics. No validation or test label enters it, and
  every test frame is scored. ``calibration="per-sequence"`` (the earlier protocol, for
  data whose sequences have rigs of their own) refines each sequence on its own first
  ``calib_frames`` labelled frames; test frames used so are **never scored**, in any
  table: their inputs were built with their own labels.
* Model selection (the kept iterate) uses the validation split only
  (:func:`smallobs_lite.segmenter.train.selection_score`).
* Training: each seed's RGB network is trained once from scratch (``settings.base``) and
  every row fine-tunes it (``settings.train``), the 4-channel rows widened with zero
  weights on the map, as the paper adapted its pretrained RGB networks: rows of one seed
  share everything but what their input adds.
* Test metrics are computed at full resolution against the label PNGs (predictions
  upsampled, nearest), dataset-wide as the paper defines them.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

import json
import platform
import re
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .data.truth import has_truth
from .params import BaselineParams, LidarParams, MethodParams, RefineParams, TrainParams

__all__ = ["CONFIGS", "TABLES", "PAPER", "AblationSettings", "run_ablation",
           "format_tables", "refine_split_extrinsics", "refine_pooled_extrinsics",
           "CALIBRATIONS", "instance_distance", "config_params", "instance_meta",
           "instance_identity", "reference_coverage", "row_interval", "curve_thresholds",
           "SUBSETS", "CURVE_LEVELS", "BANDS", "unpack_bits"]

#: Input configurations: name -> build_set arguments (extrinsics "refined": the run's
#: refinement, one T per sequence name; pooled, the same T for all).
CONFIGS: dict[str, dict] = {
    "rgb": {"input": "rgb"},
    "rgb+cm": {"input": "rgb+cm", "extrinsics": "refined"},
    "rgb+cm+tp": {"input": "rgb+cm+tp", "extrinsics": "refined", "temporal": "aggregation"},
    "cm/ransac": {"input": "rgb+cm", "extrinsics": "refined", "detector": "ransac"},
    "cm/conv1d": {"input": "rgb+cm", "extrinsics": "refined", "detector": "conv1d"},
    "tp/forward": {"input": "rgb+cm+tp", "extrinsics": "refined", "temporal": "forward"},
    # Table 6 compares sigma 5 and 7 px: those rows fix sigma; the others take the run's.
    "cm/coarse-s5": {"input": "rgb+cm", "extrinsics": "coarse", "sigma": 5.0},
    "cm/coarse-s7": {"input": "rgb+cm", "extrinsics": "coarse", "sigma": 7.0},
    "cm/refined-s7": {"input": "rgb+cm", "extrinsics": "refined", "sigma": 7.0},
    # The synthetic world knows the true extrinsics (calib.json): the refinement's ceiling.
    "cm/true-s5": {"input": "rgb+cm", "extrinsics": "calib", "sigma": 5.0},
}

#: Table -> rows (label, configuration).
TABLES: dict[str, list[tuple[str, str]]] = {
    "Table 1 (inputs)": [("Image", "rgb"), ("Image + CM", "rgb+cm"),
                         ("Image + CM + TP", "rgb+cm+tp")],
    "Table 4 (LiDAR detector of the CM)": [("RANSAC", "cm/ransac"), ("Conv-1D", "cm/conv1d"),
                                           ("Geometric", "rgb+cm")],
    "Table 5 (temporal propagation)": [("Forward projection", "tp/forward"),
                                       ("Temporal aggregation", "rgb+cm+tp")],
    "Table 6 (extrinsics, sigma)": [("Coarse, σ 5", "cm/coarse-s5"),
                                    ("Coarse, σ 7", "cm/coarse-s7"),
                                    ("Refined, σ 5", "rgb+cm"),
                                    ("Refined, σ 7", "cm/refined-s7"),
                                    ("calib.json (synthetic: true), σ 5", "cm/true-s5")],
}

#: The paper's numbers (DeepLabV3+) for the same rows: IDR, iFDR, PDR, mIoU (None: not
#: reported).
PAPER: dict[str, tuple] = {
    "rgb": (0.39, 0.28, 0.37, 0.73), "rgb+cm": (0.50, 0.26, 0.45, 0.74),
    "rgb+cm+tp": (0.60, 0.18, 0.60, 0.76), "cm/ransac": (0.424, None, 0.43, None),
    "cm/conv1d": (0.421, None, 0.373, None), "tp/forward": (0.52, 0.23, 0.43, None),
    "cm/coarse-s5": (0.412, 0.263, 0.363, None), "cm/coarse-s7": (0.426, 0.217, 0.36, None),
    "cm/refined-s7": (0.49, 0.22, 0.464, None), "cm/true-s5": (None, None, None, None),
}

METRICS = ("idr", "ifdr", "pdr", "miou")
#: Also summarised over seeds when present: false components per frame at the operating
#: point, IDR beyond the LiDAR's reach and on every instance, on the in-range instances
#: the LiDAR map covers or not and on camouflaged or visible ones.
SPLIT_METRICS = ("false_per_frame", "idr_beyond", "idr_all", "idr_covered", "idr_uncovered",
                 "idr_camouflaged", "idr_visible")


@dataclass(frozen=True)
class AblationSettings:
    """What one ablation run does (all recorded in the JSON).

    ``train``, ``method`` and ``refine`` are the parameter objects of the training, of the
    map-building stages (each configuration changes only what its row names, e.g. σ) and
    of the extrinsics refinement (pooled by default, ``calibration``); ``conv1d_epochs`` /
    ``conv1d_sequences`` size the Conv-1D baseline's training. The reduced CI run shortens
    every stage.
    """

    seeds: int = 3
    #: Seeds of Table 1's rows (the course's central comparison), when more than ``seeds``:
    #: their intervals must hold the seed-to-seed spread. None: ``seeds``.
    table1_seeds: int | None = None
    #: "pooled": one refinement on the training split (``calib_frames`` frames of each
    #: training sequence, evenly spaced), the paper's protocol; "per-sequence": each
    #: sequence on its own first ``calib_frames`` labelled frames.
    calibration: str = "pooled"
    calib_frames: int = 8
    configs: tuple = tuple(CONFIGS)
    max_frames: int | None = None  # per sequence, for the reduced CI run
    #: Each seed's RGB network, trained once from scratch (``TrainParams``' recipe); every
    #: row then fine-tunes it with ``train`` (4-channel rows widened with zero weights on
    #: the map), as the paper adapted its pretrained RGB networks. None: every row trains
    #: from scratch with ``train``.
    base: TrainParams | None = field(default_factory=TrainParams)
    train: TrainParams = field(default_factory=lambda: TrainParams(iters=300, lr=1e-3))
    method: MethodParams = field(default_factory=MethodParams)
    refine: RefineParams = field(default_factory=RefineParams)
    conv1d_epochs: int = BaselineParams.conv1d_epochs
    conv1d_sequences: int = 6
    #: Configurations whose seed-0 network is saved as a reference checkpoint (with its
    #: validation curve) under ``<out>/checkpoints/`` when the run has them (chapters 07
    #: and 08 load them).
    checkpoints: tuple = ("rgb", "rgb+cm", "rgb+cm+tp")

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if hasattr(v, "to_dict") else (
                list(v) if isinstance(v, tuple) else v)
        return out


def instance_distance(seq, k: int):
    """``mask -> metres``: the distance of the synthetic obstacle under a ground-truth
    instance mask (majority vote of the instance image), NaN when it is not in the
    synthetic ground truth. For IDR by distance band."""
    from .data.truth import visible_instances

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
    from .data.truth import instance_image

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
    from .data.labels import obstacle_instances, to_three_classes
    from .data.truth import obstacles, visible_instances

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
    from .evaluation.maps import COVERED_ABOVE
    from .pipeline import Pipeline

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
    from .data import as_sequences
    from .extrinsics.refine import extrinsic_error, make_samples, refine_extrinsics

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
        samples = make_samples(seq, frames=frames, select="detector", T_init=T0,
                               params=refine, lidar=lidar)
        entry = {"frames": [int(k) for k in frames]}
        if samples:
            res = refine_extrinsics(samples, c, T0, refine)
            T = res.T
            entry["loss"] = (float(res.initial_loss), float(res.final_loss))
            entry["flags"] = list(res.flags)
        else:
            T = T0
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
    from .data import as_sequences
    from .extrinsics.refine import (
        axis_errors,
        extrinsic_error,
        pool_samples,
        refine_extrinsics,
        same_rig,
    )

    train = as_sequences(train)
    seqs = as_sequences(sequences)
    same_rig([s.calibration for s in train + seqs], "the ablation's sequences (pooled "
             "calibration: use calibration='per-sequence' for sequences of several rigs)",
             names=[s.name for s in train + seqs])
    c = train[0].calibration
    T0 = c.coarse(f"{train[0].path / 'calib.json'}", REFINES_FROM_COARSE)
    samples = pool_samples(train, frames_per_sequence=calib_frames, select="detector",
                           T_init=T0, params=refine, lidar=lidar)
    used: dict[str, set[int]] = {}
    for smp in samples:
        used.setdefault(smp.sequence, set()).add(int(smp.index))
    summary = {"frames": sum(len(v) for v in used.values()), "samples": len(samples),
               "sequences": [s.name for s in train]}
    if samples:
        res = refine_extrinsics(samples, c, T0, refine)
        T = res.T
        summary.update(loss=(float(res.initial_loss), float(res.final_loss)),
                       flags=list(res.flags), seconds=round(res.seconds, 2),
                       weak_steps=[round(float(v), 4) for v in res.weak_steps])
    else:
        T = T0
        summary.update(loss=None, flags=["no refinement samples: coarse extrinsics kept"])
    if has_truth(train[0]):
        summary["axis_error_before"] = [round(float(v), 4) for v in
                                        axis_errors(T0, c.T_cam_lidar)]
        summary["axis_error_after"] = [round(float(v), 4) for v in
                                       axis_errors(T, c.T_cam_lidar)]
    out = {}
    for seq in seqs:
        entry = {"T": np.asarray(T).tolist(), "frames": sorted(used.get(seq.name, ())),
                 "pooled": summary}
        if has_truth(seq):
            entry["error_before"] = extrinsic_error(T0, seq.calibration.T_cam_lidar)
            entry["error_after"] = extrinsic_error(T, seq.calibration.T_cam_lidar)
        out[seq.name] = entry
    return out


def _detector(name: str | None, cache: dict, settings: AblationSettings):
    if name in (None, "geometric"):
        return None
    if name == "ransac":
        from .lidar.baselines import RansacDetector

        return RansacDetector(settings.method.lidar)
    if name == "conv1d":
        if "conv1d" not in cache:
            from .lidar.baselines import train_conv1d
            from .synth import lidar_only_scans

            # Trained on scenes of their own (no split contains them), as in notebook 02.
            scans, labels = lidar_only_scans(seed=1000, sequences=settings.conv1d_sequences)
            cache["conv1d"] = train_conv1d(scans, labels, epochs=settings.conv1d_epochs,
                                           threads=settings.train.threads)
        return cache["conv1d"]
    raise ValueError(f"detector: unknown {name!r}")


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
    from .segmenter.inputs import build_set

    kw = dict(config)
    ext = kw.pop("extrinsics", None)
    if ext == "refined":
        ext = {name: np.asarray(e["T"]) for name, e in refined.items()}
    elif ext == "calib":  # each sequence's calib.json (synthetic: the true extrinsics)
        ext = None
    det = _detector(kw.pop("detector", None), cache, settings)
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
    from .files import atomic_write_bytes
    from .segmenter.model import save_checkpoint
    from .segmenter.runs import run_config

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


def _bits(flags) -> str:
    return np.packbits(np.asarray(flags, bool)).tobytes().hex()


def unpack_bits(text: str, n: int) -> np.ndarray:
    """The (n,) bool flags that the record stores as hex (``detected_at``)."""
    return np.unpackbits(np.frombuffer(bytes.fromhex(text), np.uint8))[:n].astype(bool)


def _score(model, data, truth, threads: int, point) -> dict:
    """One trained network on the test split, at its validation operating point.

    ``truth`` : {(sequence, frame): (label, instance meta)}; frames without an entry
    (calibration frames) are never scored. The headline counts the instances within the
    LiDAR's reach; the record keeps every instance's detection, the detections at each
    threshold of the curve (``detected_at``) and, for comparison with earlier records,
    the arg-max scores by the course's 20 % rule (``argmax``)."""
    from .evaluation.operating import PointScore, classes_of, sweep_frame_counts
    from .evaluation.segmentation import SegmentationMetrics
    from .segmenter.train import predict_logits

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
    from .evaluation.operating import OperatingPoint
    from .segmenter.train import validate_at_point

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
                  "std": float(np.nanstd(v)) if np.isfinite(v).any() else float("nan"),
                  "values": v.tolist()}
    return out


#: The instance subsets of the record's interval tables: name -> (label, selector on an
#: instance record). "in range" is the headline's.
SUBSETS = {
    "in range": ("within the LiDAR's reach", lambda i: i.get("in_range", True)),
    "beyond": ("beyond it", lambda i: i.get("in_range", True) is False),
    "covered": ("in range, covered by the map", lambda i: i.get("in_range", True)
                and i["covered"] is True),
    "uncovered": ("in range, not covered", lambda i: i.get("in_range", True)
                  and i["covered"] is False),
    "camouflaged": ("in range, camouflaged", lambda i: i.get("in_range", True)
                    and i.get("camouflaged") is True),
    "visible": ("in range, not camouflaged", lambda i: i.get("in_range", True)
                and i.get("camouflaged") is False),
    "all": ("every instance", lambda i: True),
}


def _detections(record: dict, config: str, threshold=None,
                seeds=None) -> np.ndarray | None:
    """(seeds, instances) detections of a row at its operating point, or at ``threshold``
    per seed (a list, one threshold each) from the curve's stored detections; ``seeds``:
    only the runs of these seeds, in this order."""
    runs = record["results"][config]["runs"]
    if not runs or "instance_detected" not in runs[0]:
        return None
    if threshold is not None:
        n = len(runs[0]["instance_detected"])
        rows = [unpack_bits(r["detected_at"][f"{t:g}"], n) for r, t in
                zip(runs, threshold, strict=True)]
    else:
        rows = [r["instance_detected"] for r in runs]
    if seeds is not None:
        by_seed = {r.get("seed", k): row for k, (r, row) in enumerate(zip(runs, rows,
                                                                          strict=True))}
        rows = [by_seed[sd] for sd in seeds]
    return np.array(rows, dtype=np.float64)


def _seeds(record: dict, config: str) -> list:
    """The seeds of a row's runs (their positions for records without seed numbers)."""
    return [r.get("seed", k) for k, r in enumerate(record["results"][config]["runs"])]


def row_interval(record: dict, config: str, subset: str = "in range",
                 minus: str | None = None, resamples: int = 2000, threshold=None
                 ) -> tuple[float, float, float]:
    """IDR of a row (mean over its seeds) on the test instances of ``subset`` (a key of
    :data:`SUBSETS`), with a 95 % hierarchical bootstrap interval over seeds and physical
    obstacles (:func:`~smallobs_lite.evaluation.segmentation.bootstrap_seeds_obstacles`);
    with ``minus``, the paired difference to another row over the seeds both rows trained
    (the same seeds and obstacles resampled for both). ``threshold`` : one threshold per
    seed, to read the row on its curve instead of at its operating point. Returns
    (estimate, low, high); NaN without the records.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from .evaluation.segmentation import bootstrap_seeds_obstacles

    nan = (float("nan"),) * 3
    inst = record.get("instances") or []
    if subset not in SUBSETS:
        raise ValueError(f"subset: expected one of {list(SUBSETS)}, got {subset!r}")
    # A paired difference pairs the networks of one seed (they start from the same RGB
    # network): only the seeds both rows trained, e.g. a Table 4 row's 2 of Table 1's 5.
    common = None
    if minus:
        common = [sd for sd in _seeds(record, config) if sd in set(_seeds(record, minus))]
        if not common:
            return nan
    a = _detections(record, config, threshold, seeds=common if threshold is None else None)
    if threshold is not None and common is not None:
        keep = [_seeds(record, config).index(sd) for sd in common]
        a = a[keep]
    b = _detections(record, minus, seeds=common) if minus else None
    if a is None or not inst or (minus and b is None) or inst[0].get("key") is None:
        return nan
    sel = np.array([bool(SUBSETS[subset][1](i)) for i in inst])
    if not sel.any():
        return nan
    keys = [tuple(i["key"]) for i, s_ in zip(inst, sel, strict=True) if s_]
    return bootstrap_seeds_obstacles(a[:, sel], keys, None if b is None else b[:, sel],
                                     resamples)


#: False components per frame at which the record reads every row's curve.
CURVE_LEVELS = (0.25, 0.5, 1.0, 2.0, 4.0)


def curve_thresholds(record: dict, config: str, level: float) -> list[float] | None:
    """Per seed, the threshold of the row's curve with the highest in-range IDR within
    ``level`` false components per frame (None when a seed's curve never gets there)."""
    out = []
    for r in record["results"][config]["runs"]:
        ok = [c for c in r.get("curve", []) if c["false_per_frame"] <= level]
        if not ok:
            return None
        out.append(max(ok, key=lambda c: (np.nan_to_num(c["idr"]), c["threshold"]))["threshold"])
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
    from .data import load_sequence, load_split
    from .files import atomic_write_bytes
    from .segmenter.model import widen_first_conv
    from .segmenter.train import train_segmenter

    s = settings or AblationSettings()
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
    truth = {}
    for seq in splits["test"]:
        skip = set(refined[seq.name]["frames"])
        for k in _labelled(seq):
            if k not in skip:
                truth[(seq.name, int(k))] = None
    if not truth:
        raise ValueError(f"{root / 'test'}: no labelled test frame left after the "
                         f"{s.calib_frames} calibration frames of each sequence"
                         if s.calibration == "per-sequence" else
                         f"{root / 'test'}: no labelled test frame")
    covered = reference_coverage(splits["test"], truth, s.method, refined)
    reach = s.method.lidar.max_range
    for seq in splits["test"]:
        for k in _labelled(seq):
            if (seq.name, int(k)) in truth:
                label = seq.read_frame(k).label
                truth[(seq.name, int(k))] = (label, instance_meta(
                    seq, k, label, covered[(seq.name, int(k))], reach))
    cache: dict = {}
    results: dict = {}
    instances: list = []
    bases: dict = {}

    def base_model(seed: int):
        """The seed's RGB network (trained once, shared by every row of that seed)."""
        if seed not in bases:
            if "rgb-sets" not in cache:
                cache["rgb-sets"] = {sp: config_inputs(CONFIGS["rgb"], q, s, refined, cache,
                                                validation=sp == "val")
                                     for sp, q in splits.items() if sp != "test"}
            rgb = cache["rgb-sets"]
            model, hist = train_segmenter(rgb["train"], rgb["val"], s.base, seed=seed,
                                          progress=progress)
            bases[seed] = (model, hist)
            timing[f"base_seed{seed}_s"] = hist["seconds"]
        return bases[seed]

    for name in s.configs:
        t = time.perf_counter()
        sets = {sp: config_inputs(CONFIGS[name], seqs, s, refined, cache, validation=sp == "val")
                for sp, seqs in splits.items()}
        t_build = time.perf_counter() - t
        runs = []
        table1 = {c for _, c in TABLES["Table 1 (inputs)"]}
        n_seeds = max(int(s.seeds), int(s.table1_seeds or 0)) if name in table1 \
            else int(s.seeds)
        for seed in range(n_seeds):
            init, base_hist = base_model(seed) if s.base is not None else (None, None)
            if init is not None and sets["train"].x.shape[1] == 4:
                init = widen_first_conv(init, "zero")
            model, hist = train_segmenter(sets["train"], sets["val"], s.train, seed=seed,
                                          progress=progress, init_model=init)
            if base_hist is not None:
                hist["base"] = base_hist
            point = _point_of(model, hist, sets["val"], s.train)
            r = _score(model, sets["test"], truth, s.train.threads, point)
            if out is not None and seed == 0 and name in s.checkpoints:
                _save_reference(Path(out), name, model, sets["train"], hist, s, refined)
            inst = r.pop("instance_records")
            instances = instances or inst  # the same frames and labels for every row
            r.update({"seed": seed, "best_iteration": hist["best_iteration"],
                      "train_seconds": hist["seconds"]})
            runs.append(r)
        results[name] = {"config": CONFIGS[name], "build_seconds": t_build, "runs": runs,
                         "params": config_params(CONFIGS[name], s.method).to_dict(),
                         **_summary(runs)}
        if progress:
            print(f"{name:<14} IDR {results[name]['idr']['mean']:.3f} ± "
                  f"{results[name]['idr']['std']:.3f}  iFDR {results[name]['ifdr']['mean']:.3f}"
                  f"  ({t_build:.0f} s inputs, "
                  f"{sum(r['train_seconds'] for r in runs):.0f} s training)", flush=True)
    timing["total_s"] = time.perf_counter() - t_start
    record = {
        "settings": s.to_dict(),
        "data": str(root), "test_frames_scored": len(truth), "instances": instances,
        "extrinsics": refined, "results": results, "timing": timing,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "code": code,
    }
    if out is not None:
        out = Path(out).expanduser().resolve()
        atomic_write_bytes(out / "ablation.json",
                           (json.dumps(record, indent=1, default=float) + "\n").encode())
        atomic_write_bytes(out / "ablation.md", format_tables(record).encode())
    return record


def _code_version() -> str:
    """The git commit of the package's checkout (``+dirty`` with local changes), or the
    installed version: which code made a result."""
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("smallobs_lite")
    except PackageNotFoundError:  # run from a source tree that was never installed
        __version__ = "unknown"
    here = str(Path(__file__).resolve().parent)
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return f"smallobs_lite {__version__}"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _pm(entry: dict, k: str) -> str:
    m, sd = entry[k]["mean"], entry[k]["std"]
    return "–" if not np.isfinite(m) else f"{m:.3f} ± {sd:.3f}"


def _train_settings(s: dict) -> dict:
    """The training settings of a record (nested since the parameter classes; records made
    before them kept them at the top level)."""
    return s.get("train", s)


def _command(s: dict) -> str:
    cmd = f"python -m smallobs_lite ablate --seeds {s['seeds']}"
    if s.get("table1_seeds"):
        cmd += f" --table1-seeds {s['table1_seeds']}"
    d = AblationSettings()
    t = _train_settings(s)
    if "base" in s and s["base"] is None:
        cmd += " --from-scratch"
    elif (s.get("base") or {}).get("iters", d.base.iters) != d.base.iters:
        cmd += f" --base-iters {s['base']['iters']}"
    for key, flag in (("iters", "--iters"), ("eval_every", "--eval-every")):
        if t.get(key) != getattr(d.train, key):
            cmd += f" {flag} {t[key]}"
    # Always when recorded: the default is the machine's core count, and another count
    # trains other networks. A record made before the field trained on torch's default
    # count of its machine, which it does not say (format_tables notes it).
    if t.get("threads") is not None:
        cmd += f" --threads {t['threads']}"
    if s.get("calibration", "per-sequence") != d.calibration:
        cmd += f" --calibration {s.get('calibration', 'per-sequence')}"
    for key, flag in (("calib_frames", "--calib-frames"), ("max_frames", "--max-frames")):
        if s.get(key) != getattr(d, key):
            cmd += f" {flag} {s[key]}"
    if list(s.get("configs", [])) != list(d.configs):
        cmd += f" --configs {','.join(s['configs'])}"
    return cmd


def _ci(t: tuple) -> str:
    est, lo, hi = t
    return "–" if not np.isfinite(est) else f"{est:.3f} [{lo:.3f}, {hi:.3f}]"


def _interval_tables(record: dict) -> list[str]:
    """IDR with intervals over obstacles, split by LiDAR-map coverage, paired differences
    to the image-only row, and IDR by distance band."""
    res = record["results"]
    inst = record.get("instances") or []
    if not inst or inst[0].get("key") is None:
        return []
    n_cov = sum(1 for i in inst if i["covered"])
    n_obst = len({tuple(i["key"]) for i in inst})
    lines = ["## IDR with 95 % intervals over physical obstacles", "",
             f"{len(inst)} test instance-frames of {n_obst} physical obstacles; "
             f"{n_cov} of them covered by the Image + CM row's LiDAR map (a pixel above "
             "0.5). Intervals: hierarchical bootstrap over the seeds (their networks are a "
             "sample of what the recipe trains) and the physical obstacles (an obstacle's "
             "frames are resampled together).", "",
             "| row | IDR, all | IDR, covered | IDR, not covered |", "|---|---|---|---|"]
    for c in res:
        lines.append(f"| {c} | " + " | ".join(_ci(row_interval(record, c, sub))
                                              for sub in ("all", "covered", "uncovered"))
                     + " |")
    if "rgb" in res:
        lines += ["", "Paired difference to the Image row (the same obstacles and seeds):", "",
                  "| row − Image | all | covered | not covered |", "|---|---|---|---|"]
        for c in res:
            if c != "rgb":
                lines.append(f"| {c} | " + " | ".join(
                    _ci(row_interval(record, c, sub, minus="rgb"))
                    for sub in ("all", "covered", "uncovered")) + " |")
    bands, n, rows = _band_rows(res, "idr")
    if bands:
        lines += ["", "## IDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(f"{b} ({k})" for b, k in zip(bands, n, strict=True))
                  + " |", "|---|" + "---|" * len(bands)] + rows
    _, _, pdr_rows = _band_rows(res, "pdr")
    if bands and pdr_rows:
        lines += ["", "## PDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(bands) + " |", "|---|" + "---|" * len(bands)] + pdr_rows
    if bands:
        lines += ["", "iFDR and mIoU have no distance band: a false blob has no ground-truth "
                  "distance, and the IoU counts pixels per class."]
    return lines + [""]


def _base_line(s: dict) -> str:
    base = s.get("base")
    if not base:
        return "from scratch, " if "base" in s else ""
    return (f"each seed's RGB network {base['iters']} iterations from scratch, then per row "
            "fine-tuned ")


def _band_rows(res: dict, key: str):
    """(bands, instances per band, table rows) of one per-band metric, mean over seeds;
    rows whose runs lack the metric are left out (records made before it existed)."""
    bands, n, rows = None, None, []
    for c, e in res.items():
        per = [r.get("idr_by_band") for r in e["runs"] if r.get("idr_by_band")]
        if not per or not all(key in b for b in per[0]):
            continue
        bands = [b["band"] for b in per[0]]
        n = [b["instances"] for b in per[0]]
        vals = np.nanmean([[b[key] for b in p] for p in per], axis=0)
        rows.append(f"| {c} | " + " | ".join("–" if not np.isfinite(v) else f"{v:.2f}"
                                            for v in vals) + " |")
    return bands, n, rows


def _share(share: float) -> str:
    return "uniform crops" if not share else f"{share:.0%} of the crops on an obstacle"


def _instances_line(record: dict) -> str:
    inst = record.get("instances") or []
    keys = {tuple(i["key"]) for i in inst if i.get("key") is not None}
    if not inst:
        return ""
    return (f"The scored frames hold {len(inst)} obstacle instance-frames of "
            f"{len(keys)} distinct physical obstacles. " if keys else
            f"The scored frames hold {len(inst)} obstacle instance-frames. ")


def _calibration_line(s: dict) -> str:
    if s.get("calibration", "per-sequence") == "pooled":
        return (f"the extrinsics refined once on {s['calib_frames']} labelled frames of each "
                "training sequence, pooled; every test frame scored")
    return (f"each test sequence's first {s['calib_frames']} labelled frames calibrate its "
            "extrinsics and are never scored")


def _seeds_line(s: dict) -> str:
    t1 = s.get("table1_seeds")
    if t1 and t1 > s["seeds"]:
        return f"{t1} seeds for Table 1's rows and {s['seeds']} for the others"
    return f"{s['seeds']} seed(s)"


def _at_point(record: dict) -> bool:
    """True for a record scored at operating points (the others: at the arg-max)."""
    runs = next(iter(record["results"].values()))["runs"]
    return bool(runs) and "operating_point" in runs[0]


def _point_intro(record: dict) -> str:
    from .evaluation.operating import MIN_PRECISION

    s = record["settings"]
    t = _train_settings(s)
    inst = record.get("instances") or []
    n_in = sum(1 for i in inst if i.get("in_range", True))
    reach = s.get("method", {}).get("lidar", {}).get("max_range", 60.0)
    return (f"Every row is scored at its **operating point**, chosen on the validation "
            f"split by the same rule for all: the obstacle threshold (softmax, logits "
            f"upsampled bilinearly to full resolution) and the minimum component size "
            f"with the highest validation IDR within {t.get('budget', 2.0):g} false "
            f"obstacle component(s) per frame; a predicted component counts as a detection "
            f"when at least {MIN_PRECISION:.0%} of it lies on obstacles. IDR, false "
            f"components per frame, "
            f"PDR and mIoU are read there; iFDR is the paper's (components touching no "
            f"obstacle). The headline counts the {n_in} test instance-frames within the "
            f"LiDAR's {reach:g} m reach; the {len(inst) - n_in} beyond it have their own "
            f"column. Intervals: 95 %, hierarchical bootstrap over seeds and physical "
            f"obstacles.")


_POINT_METRICS = ("idr", "false_per_frame", "ifdr", "pdr", "miou", "idr_beyond")


def _on_seeds(entry: dict, seeds: set) -> dict:
    """A result row's metrics over only the runs of ``seeds`` (mean and std as in the row)."""
    runs = [r for r in entry["runs"] if r.get("seed") in seeds]
    out = dict(entry)
    for k in _POINT_METRICS:
        v = np.array([r.get(k, np.nan) for r in runs], dtype=float)
        ok = v[np.isfinite(v)]  # as the row's own summary: a run without the metric is left out
        out[k] = {"mean": float(np.mean(ok)) if len(ok) else float("nan"),
                  "std": float(np.std(ok)) if len(ok) else float("nan"),
                  "values": v.tolist()}
    return out


def _point_rows(res: dict, rows: list, seeds: set | None = None) -> list[str]:
    """One table's rows; with ``seeds``, every row read on those seeds only (a row of one
    seed has no spread, and shows none)."""
    out = ["| method | IDR | false / frame | iFDR | PDR | mIoU | IDR beyond reach | "
           "paper IDR / iFDR / PDR / mIoU |", "|---|---|---|---|---|---|---|---|"]
    for lab, c in rows:
        paper = " / ".join("–" if v is None else f"{v:g}" for v in PAPER[c])
        sigma = res[c].get("params", {}).get("confidence", {}).get("sigma")
        if sigma is not None and "σ" in lab:
            lab = re.sub(r"σ [0-9.]+", f"σ {sigma:g}", lab)
        entry = res[c] if seeds is None else _on_seeds(res[c], seeds)
        one = len(entry["idr"].get("values", [])) == 1
        cells = [(f"{entry[k]['mean']:.3f}" if one and np.isfinite(entry[k]["mean"])
                  else _pm(entry, k)) for k in _POINT_METRICS]
        out.append(f"| {lab} | " + " | ".join(cells) + f" | {paper} |")
    return out


def _point_tables(record: dict) -> list[str]:
    """Intervals by subset, paired differences, the curves, bands, operating points and
    the arg-max scores of the same networks (what the earlier protocol reported)."""
    res = record["results"]
    inst = record.get("instances") or []
    lines: list[str] = []
    if inst and inst[0].get("key") is not None:
        subs = [k for k in SUBSETS if k != "all"]
        lines += ["## IDR with 95 % intervals (seeds and physical obstacles)", "",
                  "| row | " + " | ".join(
                      f"{SUBSETS[k][0]} ({sum(1 for i in inst if SUBSETS[k][1](i))})"
                      for k in subs) + " |", "|---|" + "---|" * len(subs)]
        for c in res:
            lines.append(f"| {c} | " + " | ".join(_ci(row_interval(record, c, k))
                                                  for k in subs) + " |")
        if "rgb" in res:
            lines += ["", "Paired difference to the Image row (the same seeds and obstacles "
                      "resampled for both):", "",
                      "| row − Image | " + " | ".join(SUBSETS[k][0] for k in subs) + " |",
                      "|---|" + "---|" * len(subs)]
            for c in res:
                if c != "rgb":
                    lines.append(f"| {c} | " + " | ".join(
                        _ci(row_interval(record, c, k, minus="rgb")) for k in subs) + " |")
        table1 = [c for _, c in TABLES["Table 1 (inputs)"] if c in res]
        lines += ["", "## The curves: IDR within a false-component budget", "",
                  "Each network's threshold swept at its minimum component size (test "
                  "split, in-range instances): the IDR of the best threshold within each "
                  "budget, mean over seeds [95 % interval]. Figure: `froc.png`.", "",
                  "| row | " + " | ".join(f"≤ {v:g} / frame" for v in CURVE_LEVELS) + " |",
                  "|---|" + "---|" * len(CURVE_LEVELS)]
        for c in table1 + [c for c in res if c not in table1]:
            cells = []
            for v in CURVE_LEVELS:
                th = curve_thresholds(record, c, v)
                cells.append("–" if th is None else _ci(row_interval(record, c,
                                                                     threshold=th)))
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
    bands, n, rows = _band_rows(res, "idr")
    if bands:
        lines += ["", "## IDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(f"{b} ({k})" for b, k in zip(bands, n, strict=True))
                  + " |", "|---|" + "---|" * len(bands)] + rows
        rest = len(record.get("instances") or []) - sum(n)
        if rest > 0:
            lines += ["", f"{rest} instance-frame(s) beyond {bands[-1].split('-')[-1]} lie in "
                      "no band."]
    lines += ["", "## Operating points (chosen on validation; mean over seeds)", "",
              "| row | threshold | min component px | val IDR | val false / frame |",
              "|---|---|---|---|---|"]
    for c, e in res.items():
        pts = [r["operating_point"] for r in e["runs"]]
        lines.append(f"| {c} | " + " | ".join(
            f"{np.mean([p_[k] for p_ in pts]):.{d}f}" for k, d in
            (("threshold", 2), ("min_pixels", 0), ("val_idr", 3),
             ("val_false_per_frame", 2))) + " |")
    lines += ["", "## The same networks at their arg-max (the earlier protocol)", "",
              "Every instance, detected when at least 20 % of its own pixels are predicted "
              "obstacle (the course's reading of the paper's 20 % rule, chapter 07), "
              "predictions upsampled nearest: what the record reported before it scored at "
              "operating points.", "",
              "| row | IDR | iFDR | PDR | mIoU |", "|---|---|---|---|---|"]
    for c, e in res.items():
        am = [r["argmax"] for r in e["runs"]]
        lines.append(f"| {c} | " + " | ".join(
            f"{np.mean([a[k] for a in am]):.3f} ± {np.std([a[k] for a in am]):.3f}"
            for k in METRICS) + " |")
    return lines + [""]


def format_tables(record: dict) -> str:
    """The markdown tables (mean ± std over seeds, the paper's numbers beside)."""
    s = record["settings"]
    t = _train_settings(s)
    res = record["results"]
    lines = ["# Ablations on the synthetic course data", "",
             f"Mean ± std over {_seeds_line(s)}; {record['test_frames_scored']} test frames "
             f"scored at full resolution ({_calibration_line(s)}). Training: "
             f"{_base_line(s)}{t['iters']} iterations of {t['batch']} crops "
             f"{tuple(t['crop'] or ())} at 1/"
             f"{t['factor']} resolution ({_share(t.get('obstacle_share', 0.5))}, class "
             f"weights {t.get('weighting', 'log')}), model selection on the validation split "
             f"({t['select']}). {_instances_line(record)}Paper: DeepLabV3+ on the real "
             "dataset.", "",
             f"Made by `{_command(s)}`" + (f" at commit {record['code']}"
                                             if record.get("code") else "")
             + ("" if t.get("threads") is not None else
                " (its torch thread count was not recorded: torch's default on the machine "
                "that made it)") + ".", ""]
    point = _at_point(record)
    if point:
        lines += [_point_intro(record), ""]
    for title, rows in TABLES.items():
        rows = [(lab, c) for lab, c in rows if c in res]
        if not rows:
            continue
        if point:
            counts = sorted({len(res[c]["runs"]) for _, c in rows})
            shared = None
            if len(counts) > 1:
                # A mean over five seeds beside one seed's value would compare seeds, not
                # rows: every row is read on the seeds all of them trained.
                shared = set.intersection(*({r.get("seed") for r in res[c]["runs"]}
                                            for _, c in rows)) or None
            lines += [f"## {title}", ""] + _point_rows(res, rows, shared) + [""]
            if shared is None and len(counts) > 1:
                lines += ["Rows here trained no seed in common: each is its own mean, and "
                          "they are not compared row by row.", ""]
            if shared is not None:
                more = [(lab, c) for lab, c in rows if len(res[c]["runs"]) > len(shared)]
                names = ", ".join(sorted(str(x) for x in shared))
                lines += [f"Every row here is read on seed{'s' * (len(shared) > 1)} {names}, "
                          + ("the one seed" if len(shared) == 1 else "the seeds")
                          + " every row trained"
                          + "".join(f"; {lab} over its {len(res[c]['runs'])} seeds: IDR "
                                    f"{_pm(res[c], 'idr')} (Table 1)" for lab, c in more)
                          + ". Compare rows by the paired differences below, taken over "
                          "the seeds both rows trained.", ""]
            continue
        lines += [f"## {title}", "",
                  "| method | IDR | iFDR | PDR | mIoU | paper IDR / iFDR / PDR / mIoU |",
                  "|---|---|---|---|---|---|"]
        for lab, c in rows:
            paper = " / ".join("–" if v is None else f"{v:g}" for v in PAPER[c])
            sigma = res[c].get("params", {}).get("confidence", {}).get("sigma")
            if sigma is not None and "σ" in lab:  # the sigma the row really used
                lab = re.sub(r"σ [0-9.]+", f"σ {sigma:g}", lab)
            lines.append(f"| {lab} | " + " | ".join(_pm(res[c], k) for k in METRICS) +
                         f" | {paper} |")
        lines.append("")
    lines += _point_tables(record) if point else _interval_tables(record)
    ext = record.get("extrinsics", {})
    errs = [(e["error_before"], e["error_after"]) for e in ext.values() if "error_after" in e]
    pooled = next((e["pooled"] for e in ext.values() if "pooled" in e), None)
    if pooled is not None and "axis_error_after" in pooled:
        b, a = pooled["axis_error_before"], pooled["axis_error_after"]
        lines += ["## Extrinsics of the rig (true ones known: synthetic)", "",
                  f"One refinement on {pooled['frames']} training frames "
                  f"({pooled['samples']} samples, from the coarse extrinsics; road-edge "
                  f"weight {s.get('refine', {}).get('edge', 0):g}):", "",
                  "| | pitch ° | yaw ° | roll ° | x cm | y cm | z cm |",
                  "|---|---|---|---|---|---|---|",
                  "| coarse | " + " | ".join(f"{v:.3f}" if i < 3 else f"{v:.2f}"
                                             for i, v in enumerate(b)) + " |",
                  "| refined | " + " | ".join(f"{v:.3f}" if i < 3 else f"{v:.2f}"
                                              for i, v in enumerate(a)) + " |", ""]
    elif errs:
        b = np.array([e[0] for e in errs])
        a = np.array([e[1] for e in errs])
        lines += ["## Extrinsics of the sequences (true ones known: synthetic)", "",
                  f"Median rotation error {np.median(b[:, 0]):.2f}° coarse -> "
                  f"{np.median(a[:, 0]):.2f}° refined; translation {np.median(b[:, 1]):.1f} "
                  f"-> {np.median(a[:, 1]):.1f} cm ({len(errs)} sequences).", ""]
    t = record.get("timing", {})
    if "total_s" in t:
        lines += [f"Whole run: {t['total_s'] / 60:.1f} min on {record['machine']['platform']}.",
                  ""]
    return "\n".join(lines)
