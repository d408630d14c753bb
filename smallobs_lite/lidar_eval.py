"""Scoring LiDAR obstacle detectors against the synthetic per-point ground truth.

The ground truth only scores; it never builds a detector's input. Points are scored inside
the camera's field of view and up to 60 m (what a confidence map can use).

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._io import load_npy, read_uint16_png
from .data import Sequence, load_sequence
from .geometry import pose_from_odometry, project
from .synth.stats import DISTANCE_BANDS

__all__ = ["evaluate_lidar", "format_lidar_table", "frame_truth", "visible_instances"]


def _ground_truth_dir(seq: Sequence) -> Path:
    gt = Path(seq.path) / "ground_truth"
    if not gt.is_dir():
        raise FileNotFoundError(f"{seq.path}: no ground_truth/ folder (synthetic data only)")
    return gt


def _visible(gt: Path, k: int) -> tuple[np.ndarray, dict[int, float], np.ndarray]:
    import json

    inst_img = read_uint16_png(gt / "instances" / f"{k:010d}.png")
    T = pose_from_odometry(load_npy(gt / "poses" / f"{k:010d}.npy"))
    obstacles = {o["instance"]: o for o in json.loads((gt / "obstacles.json").read_text())}
    visible = {}
    for i in np.unique(inst_img[inst_img > 0]).tolist():
        rel = np.asarray(obstacles[i]["position"][:2]) - T[:2, 3]
        visible[i] = float(np.hypot(*rel))
    return inst_img, visible, T


def visible_instances(seq: Sequence, k: int) -> tuple[np.ndarray, dict[int, float]]:
    """The synthetic instance image (H, W) uint16 of frame ``k`` and its visible obstacle
    instances with their distance [m] from the LiDAR."""
    inst_img, visible, _ = _visible(_ground_truth_dir(seq), k)
    return inst_img, visible


def frame_truth(seq: Sequence, k: int):
    """Ground truth of frame ``k`` of a synthetic sequence: per-point (class, instance),
    visible obstacle instances with their distance [m], and the true pose."""
    gt = _ground_truth_dir(seq)
    lab = load_npy(gt / "lidar_labels" / f"{k:010d}.npy")
    _, visible, T = _visible(gt, k)
    return lab, visible, T


def evaluate_lidar(sequences, detectors: dict[str, Callable], bands=DISTANCE_BANDS,
                   max_range: float = 60.0) -> dict[str, dict]:
    """Point precision/recall and obstacle-instance hit rate by distance band.

    Parameters
    ----------
    sequences : iterable of Sequence or sequence folders (synthetic, with ground truth).
    detectors : name -> callable(points (N, 5), frame, sequence) returning an (N,) bool
        obstacle mask. The frame is passed for detectors that need the image; a detector
        must not read the frame's label (only the ``labels`` oracle does, by name).
    bands : distance bands [m] for the instance hit rate.

    Returns
    -------
    name -> {"precision", "recall", "tp", "fp", "fn", "bands": [{"band", "visible", "hit",
    "hittable", "rate_visible", "rate_hittable"}]}. An instance is *visible* when it has
    pixels in the image, *hittable* when at least one LiDAR return lies on it, and *hit*
    when the detector flags at least one of those returns.
    """
    seqs = [s if isinstance(s, Sequence) else load_sequence(s) for s in sequences]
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
                pred = np.asarray(det(pts, frame, seq), dtype=bool)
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
                    for b, (lo, hi) in enumerate(bands):
                        if lo <= dist < hi:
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
    head = f"{'detector':<22}{'precision':>10}{'recall':>8}" + "".join(f"{b:>10}" for b in bands)
    lines = [head, "-" * len(head)]
    for n in names:
        r = results[n]
        cells = "".join(f"{b['rate_hittable']:>10.2f}" if b["hittable"] else f"{'-':>10}"
                        for b in r["bands"])
        lines.append(f"{n:<22}{r['precision']:>10.2f}{r['recall']:>8.2f}{cells}")
    first = results[names[0]]["bands"]
    counts = ["{}/{}".format(b["hittable"], b["visible"]) for b in first]
    lines.append(f"{'(hittable / visible)':<40}" + "".join(f"{c:>10}" for c in counts))
    return "\n".join(lines)
