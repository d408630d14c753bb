"""Scoring LiDAR obstacle detectors against the synthetic per-point ground truth.

The ground truth only scores; it never builds a detector's input. Points are scored inside
the camera's field of view and up to 60 m (what a confidence map can use).

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from ..data import as_sequences
from ..data.truth import DISTANCE_BANDS, bands_of, frame_truth
from ..geometry import project
from ..lidar.road import ROAD_METHODS
from ..params import LidarParams, MethodParams
from ..pipeline import run_frame

__all__ = ["evaluate_lidar", "format_lidar_table"]


def _obstacle_mask(detector, frame, seq) -> np.ndarray:
    if isinstance(detector, MethodParams):
        oracle = ROAD_METHODS[detector.lidar.road].needs_label
        with warnings.catch_warnings():  # the scores say how it did, frame by frame
            warnings.simplefilter("ignore")
            return run_frame(frame, seq.calibration if oracle else None, detector,
                             label=frame.label if oracle else None).obstacle_mask
    return detector(frame.points)


def _check_detector(name: str, detector) -> None:
    import inspect

    if isinstance(detector, MethodParams):
        return
    if not callable(detector):
        raise TypeError(f"detectors[{name!r}]: expected a MethodParams or a callable "
                        f"points -> mask, got {type(detector).__name__}")
    try:
        inspect.signature(detector).bind(np.zeros((0, 5), np.float32))
    except TypeError:
        raise TypeError(f"detectors[{name!r}]: a detector takes the points alone (points "
                        "-> (N,) bool mask); the (points, frame, sequence) form is gone: "
                        "give the geometric detector as its MethodParams (the labels "
                        "oracle included)") from None
    except ValueError:  # no signature to read (a builtin): called as it is
        pass


def evaluate_lidar(sequences, detectors: dict[str, MethodParams | Callable], bands=DISTANCE_BANDS,
                   max_range: float = LidarParams.max_range) -> dict[str, dict]:
    """Point precision/recall and obstacle-instance hit rate by distance band.

    Parameters
    ----------
    sequences : iterable of Sequence or sequence folders (synthetic, with ground truth).
    detectors : name -> a detector, either
        * a :class:`~smallobs_lite.params.MethodParams`: the geometric detector with those
          parameters (:func:`~smallobs_lite.pipeline.run_frame`); a road method that needs
          the label (the ``labels`` oracle) is given the frame's, and nothing else is;
        * a callable ``points (N, 5) -> (N,) bool`` obstacle mask: the contract
          ``run_frame(detector=)`` and the :class:`~smallobs_lite.pipeline.Pipeline` take
          (:class:`~smallobs_lite.lidar.baselines.RansacDetector`, a trained
          :class:`~smallobs_lite.lidar.baselines.Conv1DDetector`). It sees the points
          only, so it cannot read the label.

        The geometric detector's per-frame diagnostics (``run_frame``'s warnings, e.g. a
        road estimate covering little ground) are not raised here: the scores are the
        report.
    bands : distance bands [m] for the instance hit rate.

    Returns
    -------
    name -> {"precision", "recall", "tp", "fp", "fn", "bands": [{"band", "visible", "hit",
    "hittable", "rate_visible", "rate_hittable"}]}. An instance is *visible* when it has
    pixels in the image, *hittable* when at least one LiDAR return lies on it, and *hit*
    when the detector flags at least one of those returns.
    """
    for name, det in detectors.items():
        _check_detector(name, det)
    seqs = as_sequences(sequences)
    res = {name: {"tp": 0, "fp": 0, "fn": 0,
                  "band_counts": np.zeros((len(bands), 3), np.int64)} for name in detectors}
    for seq in seqs:
        for k in seq.indices:
            frame = seq.read_frame(k)
            lab, visible, _ = frame_truth(seq, k)
            pts = frame.points
            fov = project(pts, seq.calibration).valid
            rng = np.linalg.norm(pts[:, :3].astype(np.float64), axis=1)
            scope = fov & (rng <= max_range)
            gt = lab[:, 0] >= 2
            inst = lab[:, 1].astype(np.int64)
            for name, det in detectors.items():
                pred = np.asarray(_obstacle_mask(det, frame, seq), dtype=bool)
                if pred.shape != (len(pts),):
                    raise ValueError(f"detector {name!r} returned shape {pred.shape}, "
                                     f"expected ({len(pts)},)")
                r = res[name]
                r["tp"] += int((pred & gt & scope).sum())
                r["fp"] += int((pred & ~gt & scope).sum())
                r["fn"] += int((~pred & gt & scope).sum())
                hit_ids = set(np.unique(inst[pred & gt]).tolist())
                hittable_ids = set(np.unique(inst[gt]).tolist())
                for i, dist in visible.items():
                    for b in bands_of(dist, bands):
                        r["band_counts"][b] += [1, i in hittable_ids, i in hit_ids]
    out = {}
    for name, r in res.items():
        tp, fp, fn = r["tp"], r["fp"], r["fn"]
        rows = []
        for (lo, hi), (vis, hittable, hit) in zip(bands, r["band_counts"].tolist(),
                                                  strict=True):
            rows.append({"band": f"{lo}-{hi} m", "visible": vis, "hittable": hittable,
                         "hit": hit, "rate_visible": hit / vis if vis else float("nan"),
                         "rate_hittable": hit / hittable if hittable else float("nan")})
        out[name] = {"precision": tp / (tp + fp) if tp + fp else float("nan"),
                     "recall": tp / (tp + fn) if tp + fn else float("nan"),
                     "tp": tp, "fp": fp, "fn": fn, "bands": rows}
    return out


def format_lidar_table(results: dict[str, dict]) -> str:
    """A plain-text table: precision, recall and hit rate (of hittable instances) by band."""
    names = list(results)
    bands = [b["band"] for b in results[names[0]]["bands"]]
    w = max(22, *(len(n) + 2 for n in names))  # the longest detector name sets the column
    head = f"{'detector':<{w}}{'precision':>10}{'recall':>8}" + "".join(f"{b:>10}" for b in bands)
    lines = [head, "-" * len(head)]
    for n in names:
        r = results[n]
        cells = "".join(f"{b['rate_hittable']:>10.2f}" if b["hittable"] else f"{'-':>10}"
                        for b in r["bands"])
        lines.append(f"{n:<{w}}{r['precision']:>10.2f}{r['recall']:>8.2f}{cells}")
    first = results[names[0]]["bands"]
    counts = ["{}/{}".format(b["hittable"], b["visible"]) for b in first]
    lines.append(f"{'(hittable / visible)':<{w + 18}}" + "".join(f"{c:>10}" for c in counts))
    return "\n".join(lines)
