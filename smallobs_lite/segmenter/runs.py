"""What a trained run records, so that its inputs can be rebuilt exactly.

A checkpoint's configuration holds the input kind, the map parameters
(:class:`~smallobs_lite.params.MethodParams`), the training parameters, the extrinsics
choice and the temporal variant. :func:`run_config` writes it (the CLI's ``train`` and
chapter 06 use it) and :func:`inputs_of` reads it back into :func:`build_set` arguments
(``evaluate`` and chapters 07-08 use it): a model is never fed inputs built with other
parameters than it was trained with.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..params import MethodParams, TrainParams
from .inputs import INPUTS, SegmentationSet, build_set

__all__ = ["EXTRINSICS", "run_config", "inputs_of", "rebuild_inputs", "reference_checkpoint",
           "calibration_frames", "checkpoint_threads", "operating_point"]

#: Extrinsics choices of a run: each sequence's calib.json ``T_cam_lidar``, its
#: ``T_cam_lidar_coarse``, or "refined": a ``T_cam_lidar`` per sequence name stored in the
#: configuration itself (the ablation's Hausdorff refinement: pooled by default, the same
#: T for every sequence of the rig; one per sequence with ``calibration="per-sequence"``).
EXTRINSICS = {"calib": None, "coarse": "coarse", "refined": "refined"}


def run_config(train: SegmentationSet, params: TrainParams, history: dict | None = None, *,
               extrinsics: str = "calib", temporal: str = "aggregation",
               refined: dict | None = None, **extra) -> dict:
    """The JSON-safe configuration of a run trained on ``train`` with ``params``.

    ``extra`` (e.g. ``data``, ``seed``) is stored beside; ``history`` (from
    :func:`~smallobs_lite.segmenter.train.train_segmenter`) adds the selection result;
    with ``extrinsics="refined"``, ``refined`` maps each sequence name to its (4, 4)
    ``T_cam_lidar``, stored so that the inputs can be rebuilt without refining again.
    """
    if extrinsics not in EXTRINSICS:
        raise ValueError(f"extrinsics: expected one of {sorted(EXTRINSICS)}, got "
                         f"{extrinsics!r}")
    if (extrinsics == "refined") != (refined is not None):
        raise ValueError("run_config: pass refined= (sequence -> T_cam_lidar) exactly when "
                         "extrinsics='refined'")
    cfg = {"input": train.input, "extrinsics": extrinsics, "temporal": temporal,
           "detector": train.detector,
           "method": None if train.params is None else train.params.to_dict(),
           "train": params.to_dict(), **extra}
    if refined is not None:
        cfg["refined_T_cam_lidar"] = {name: np.asarray(T, np.float64).round(9).tolist()
                                      for name, T in refined.items()}
    if history is not None:
        cfg.update(select=history["select"], best_iteration=history["best_iteration"])
        if history.get("operating_point") is not None:
            cfg["operating_point"] = dict(history["operating_point"])
    return cfg


def operating_point(cfg: dict, source: str = "checkpoint"):
    """The :class:`~smallobs_lite.evaluation.operating.OperatingPoint` a run was
    selected at (chosen on its validation split), or None for a run that records none
    (selected at the arg-max): its classes are then the arg-max of the logits.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..evaluation.operating import OperatingPoint

    return OperatingPoint.from_dict(cfg.get("operating_point"), f"{source}: operating_point")


def checkpoint_threads(cfg: dict, source: str = "checkpoint") -> int:
    """The torch CPU thread count a run was trained and validated with, to predict with
    the same (``TrainParams.threads``). A configuration written before the field existed
    has none: such runs trained on torch's default count of their machine, which the file
    does not record, and are predicted on the package's fixed count
    (``optional.TORCH_THREADS``)."""
    from ..optional import TORCH_THREADS, check_threads

    n = (cfg.get("train") or {}).get("threads")
    return TORCH_THREADS if n is None else check_threads(n, f"{source}: train.threads")


def inputs_of(cfg: dict, source: str = "checkpoint") -> dict:
    """:func:`build_set` keyword arguments that rebuild a run's inputs (``input``,
    ``params``, ``factor``, ``extrinsics``, ``temporal``)."""
    if "train" not in cfg or ("method" not in cfg and cfg.get("input") != "rgb"):
        raise ValueError(f"{source}: this checkpoint does not record the parameters its "
                         "inputs were built with (made before they were saved); retrain it "
                         "with `python -m smallobs_lite train`")
    if cfg.get("detector", "geometric") != "geometric":
        raise ValueError(f"{source}: detector {cfg['detector']!r}: only the geometric "
                         "detector can be rebuilt from a checkpoint")
    ext = cfg.get("extrinsics", "calib")
    if ext not in EXTRINSICS:
        raise ValueError(f"{source}: extrinsics {ext!r}: expected one of {sorted(EXTRINSICS)}")
    extrinsics = EXTRINSICS[ext]
    if ext == "refined":
        stored = cfg.get("refined_T_cam_lidar")
        if not isinstance(stored, dict) or not stored:
            raise ValueError(f"{source}: extrinsics 'refined' but no refined_T_cam_lidar "
                             "(sequence -> 4x4) in the configuration")
        extrinsics = {}
        for name, T in stored.items():
            T = np.asarray(T, dtype=np.float64)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise ValueError(f"{source}: refined_T_cam_lidar[{name!r}]: expected a "
                                 f"finite 4x4 matrix, got shape {T.shape}")
            extrinsics[name] = T
    return {"input": cfg["input"],
            "params": MethodParams.from_dict(cfg.get("method"), f"{source} method"),
            "factor": TrainParams.from_dict(cfg["train"], f"{source} train").factor,
            "extrinsics": extrinsics, "temporal": cfg.get("temporal", "aggregation")}


def rebuild_inputs(sequences, cfg: dict, source: str = "checkpoint",
                   progress: bool = False, own_calibration: bool = False,
                   full_labels: bool = False) -> SegmentationSet:
    """The inputs of ``sequences`` built exactly as the run ``cfg`` was trained.

    ``own_calibration=True`` builds the maps with each sequence's own ``calib.json``
    instead of the run's extrinsics choice: for recordings the run never saw (your own
    data, chapter 08), whose refined extrinsics it cannot hold. ``full_labels=True``
    also keeps the full-resolution labels (to choose an operating point on the set).
    """
    kw = inputs_of(cfg, source)
    if own_calibration:
        kw["extrinsics"] = None
    return build_set(sequences, kw.pop("input"), kw.pop("params"), progress=progress,
                     full_labels=full_labels, **kw)


def calibration_frames(cfg: dict, checkpoint=None) -> dict[str, list[int]]:
    """The frames of each sequence that refined the extrinsics a run's inputs were built
    with (``{sequence: [frame, ...]}``; empty for calib.json or coarse extrinsics).

    Those frames' labels built their inputs, so they must never be scored. Read from the
    configuration; a reference checkpoint made before it recorded them takes them from
    the ``ablation.json`` beside its ``checkpoints/`` folder.
    """
    import json
    from pathlib import Path

    if cfg.get("extrinsics") != "refined":
        return {}
    if "calibration_frames" in cfg:
        return {k: [int(f) for f in v] for k, v in cfg["calibration_frames"].items()}
    record = None if checkpoint is None else Path(checkpoint).parent.parent / "ablation.json"
    if record is None or not record.is_file():
        raise ValueError("calibration_frames: the configuration does not say which frames "
                         "refined its extrinsics (and no ablation.json beside it does): "
                         "its inputs cannot be scored without leaking labels")
    ext = json.loads(record.read_text()).get("extrinsics", {})
    return {k: [int(f) for f in v["frames"]] for k, v in ext.items()}


def reference_checkpoint(config: str = "rgb+cm+tp"):
    """The path of the committed reference checkpoint of a Table-1 configuration
    (``rgb``, ``rgb+cm`` or ``rgb+cm+tp``), trained with the package's recipe by
    ``python -m smallobs_lite ablate --seeds 1 --table1-seeds 5 --threads 2`` (seed 0), with
    its validation curve
    beside it (``<config>.curves.json``).

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..data.paths import REPO_ROOT

    if config not in INPUTS:  # one reference checkpoint per input kind
        raise ValueError(f"config: expected one of {INPUTS}, got {config!r}")
    path = REPO_ROOT / "results" / "checkpoints" / f"{config}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no reference checkpoint (they live in the "
                                "repository's results/checkpoints/; run `python -m "
                                "smallobs_lite ablate --seeds 1 --table1-seeds 5 "
                                "--threads 2` to make them)")
    return path
