"""The synthetic ground truth on disk: the one place that knows its files.

A synthetic sequence has, beside the Small Obstacle Dataset layout, a ``ground_truth/``
folder::

    ground_truth/instances/%010d.png     uint16 obstacle instance id per pixel (0: none)
    ground_truth/lidar_labels/%010d.npy  (N, 2) uint16 per point: class (0/1/2+), instance
    ground_truth/poses/%010d.npy         true T_world_lidar as [tx ty tz qx qy qz qw]
    ground_truth/obstacles.json          instance -> kind, size, position [m, world]
    ground_truth/scene.json              the generator's scene description

The ground truth only scores: it never builds a network input or a detector's input.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..files import load_npy, read_uint16_png
from ..geometry import pose_from_odometry

__all__ = [
    "DISTANCE_BANDS", "bands_of", "TRUTH_DIR", "truth_path", "has_truth", "true_pose",
    "instance_image", "point_labels", "obstacles", "visible_instances", "frame_truth",
]

#: Distance bands [m] of every by-distance table (chapters 02, 03, 07): 0-10 ... 50-60 m.
DISTANCE_BANDS = tuple((lo, lo + 10) for lo in range(0, 60, 10))


def bands_of(distance: float, bands=DISTANCE_BANDS) -> list[int]:
    """Indices of the ``bands`` ``(lo, hi)`` [m] holding ``distance`` (``lo <= d < hi``):
    the one rule every table by distance bins with (one index for bands that do not
    overlap; none for a distance outside them, or NaN)."""
    return [b for b, (lo, hi) in enumerate(bands) if lo <= distance < hi]

#: The folder of a sequence that holds the synthetic ground truth.
TRUTH_DIR = "ground_truth"
_KINDS = {"instances": ".png", "lidar_labels": ".npy", "poses": ".npy"}


def _path(seq) -> Path:
    return Path(getattr(seq, "path", seq))


def truth_path(seq, kind: str, k: int | None = None) -> Path:
    """Path of a ground-truth file: ``kind`` one of instances, lidar_labels, poses (per
    frame ``k``) or obstacles, scene (per sequence). ``seq``: a Sequence or its folder."""
    root = _path(seq) / TRUTH_DIR
    if kind in ("obstacles", "scene"):
        return root / f"{kind}.json"
    if kind not in _KINDS:
        raise ValueError(f"kind: expected one of {sorted(_KINDS) + ['obstacles', 'scene']}, "
                         f"got {kind!r}")
    if k is None:
        raise ValueError(f"k: the frame number is needed for {kind!r}")
    return root / kind / f"{int(k):010d}{_KINDS[kind]}"


def has_truth(seq) -> bool:
    """True for a synthetic sequence (its ``ground_truth/`` folder exists)."""
    return (_path(seq) / TRUTH_DIR).is_dir()


def _require(seq) -> None:
    if not has_truth(seq):
        raise FileNotFoundError(f"{_path(seq)}: no {TRUTH_DIR}/ folder (synthetic data only)")


def true_pose(seq, k: int) -> np.ndarray | None:
    """True ``T_world_lidar`` (4, 4) of frame ``k``, or None when the file is absent."""
    p = truth_path(seq, "poses", k)
    return pose_from_odometry(load_npy(p)) if p.is_file() else None


def instance_image(seq, k: int) -> np.ndarray:
    """(H, W) uint16 obstacle instance ids of frame ``k`` (0: no obstacle)."""
    _require(seq)
    return read_uint16_png(truth_path(seq, "instances", k))


def point_labels(seq, k: int) -> np.ndarray:
    """(N, 2) per-point class and instance of frame ``k``'s scan."""
    _require(seq)
    return load_npy(truth_path(seq, "lidar_labels", k))


def obstacles(seq) -> dict[int, dict]:
    """Instance id -> obstacle record (kind, size, position) of a synthetic sequence."""
    _require(seq)
    rows = json.loads(truth_path(seq, "obstacles").read_text())
    return {o["instance"]: o for o in rows}


def _visible(seq, k: int):
    inst_img = instance_image(seq, k)
    T = true_pose(seq, k)
    if T is None:
        raise FileNotFoundError(f"{truth_path(seq, 'poses', k)}: true pose missing")
    table = obstacles(seq)
    visible = {}
    for i in np.unique(inst_img[inst_img > 0]).tolist():
        rel = np.asarray(table[i]["position"][:2]) - T[:2, 3]
        visible[i] = float(np.hypot(*rel))
    return inst_img, visible, T


def visible_instances(seq, k: int) -> tuple[np.ndarray, dict[int, float]]:
    """The synthetic instance image (H, W) uint16 of frame ``k`` and its visible obstacle
    instances with their horizontal distance [m] from the LiDAR."""
    inst_img, visible, _ = _visible(seq, k)
    return inst_img, visible


def frame_truth(seq, k: int):
    """Ground truth of frame ``k`` of a synthetic sequence: per-point (class, instance),
    visible obstacle instances with their distance [m], and the true pose."""
    lab = point_labels(seq, k)
    _, visible, T = _visible(seq, k)
    return lab, visible, T
