"""Exercise of ``notebooks/01_tour_of_the_data.ipynb``: ``farthest_hit``, the farthest
obstacle that any LiDAR point of a scan hits, and the rings that hit it.
"""

from __future__ import annotations

import numpy as np

from .core import CheckResult, Exercise, check, register

__all__ = ["farthest_hit", "check_farthest_hit"]

# ----------------------------------------------------------------- reference solution
# Plain numpy, written to be read: ``solution(name)`` prints it.


def farthest_hit(points, lidar_labels, distances):
    """The farthest obstacle instance that at least one LiDAR point hits.

    points (N, 5) x, y, z, intensity, ring; lidar_labels (N, 2) each point's class and
    obstacle instance id (0: no obstacle); distances: {instance id: distance [m]} of the
    obstacles in view. Returns (instance id, distance, tuple of the rings that hit it,
    ascending; any sequence of ints), or None when no point hits an obstacle."""
    inst = np.asarray(lidar_labels)[:, 1].astype(int)
    hit = sorted(set(inst[inst > 0].tolist()) & set(distances))
    if not hit:
        return None
    far = max(hit, key=lambda i: distances[i])
    rings = np.unique(np.asarray(points)[inst == far, 4]).astype(int)
    return far, float(distances[far]), tuple(rings.tolist())


# ----------------------------------------------------------------- checker


def check_farthest_hit(fn) -> CheckResult:
    """Check your ``farthest_hit`` (exercise of notebooks/01_tour_of_the_data.ipynb)."""
    return check("farthest_hit", fn)


# ----------------------------------------------------------------- typical mistakes


def _pick(points, lidar_labels, candidates, distances, best):
    """(instance, distance, rings) of ``best`` (max or min by distance) of ``candidates``."""
    if not candidates:
        return None
    i = best(candidates, key=lambda k: distances[k])
    inst = np.asarray(lidar_labels)[:, 1].astype(int)
    rings = np.unique(np.asarray(points)[inst == i, 4]).astype(int)
    return i, float(distances[i]), tuple(rings.tolist())


def _farthest_in_view(points, lidar_labels, distances):
    return _pick(points, lidar_labels, list(distances), distances, max)


def _nearest_hit(points, lidar_labels, distances):
    inst = np.asarray(lidar_labels)[:, 1].astype(int)
    hit = sorted(set(inst[inst > 0].tolist()) & set(distances))
    return _pick(points, lidar_labels, hit, distances, min)


def _rings_of_every_obstacle(points, lidar_labels, distances):
    r = farthest_hit(points, lidar_labels, distances)
    if r is None:
        return None
    inst = np.asarray(lidar_labels)[:, 1].astype(int)
    rings = np.unique(np.asarray(points)[inst > 0, 4]).astype(int)
    return r[0], r[1], tuple(rings.tolist())


def _class_column(points, lidar_labels, distances):
    """Column 0 (the class) read as the instance id."""
    lab = np.asarray(lidar_labels)
    return farthest_hit(points, lab[:, ::-1], distances)


def _same_hit(got, expected, rtol, atol) -> bool:
    """None against None; else the same instance, distance and rings, the rings as any
    sequence of ints (a tuple, a list or the array np.unique returns)."""
    if got is None or expected is None:
        return got is None and expected is None
    try:
        inst, dist, rings = got
        rings = tuple(int(r) for r in np.asarray(rings).ravel())
    except (TypeError, ValueError):
        return False
    return (int(inst) == expected[0] and bool(np.isclose(dist, expected[1], rtol=rtol,
                                                          atol=atol))
            and rings == tuple(expected[2]))


# ----------------------------------------------------------------- test cases


def _scan(rows):
    """(points, lidar_labels) from rows (ring, class, instance)."""
    rows = np.asarray(rows, dtype=np.float64)
    pts = np.zeros((len(rows), 5), np.float32)
    pts[:, 0] = np.arange(len(rows))  # x: any; the exercise reads rings and labels
    pts[:, 4] = rows[:, 0]
    return pts, rows[:, 1:].astype(np.int64)


# Obstacles 1 (12 m), 2 (35 m) and 3 (48 m) in view; 3 is hit by no point, 2 by rings 6
# and 7, 1 by ring 3; the rest is road (class 1) and off-road (0).
_PTS, _LAB = _scan([(0, 1, 0), (3, 2, 1), (3, 2, 1), (6, 2, 2), (7, 2, 2), (7, 2, 2),
                    (9, 0, 0), (12, 0, 0)])
_DIST = {1: 12.0, 2: 35.0, 3: 48.0}
_PTS_ONE, _LAB_ONE = _scan([(2, 1, 0), (4, 2, 5), (5, 1, 0)])

# ----------------------------------------------------------------- registration


register(Exercise(
    "farthest_hit", "01_tour_of_the_data", "(points, lidar_labels, distances)",
    "points is an (N, 5) scan (x, y, z, intensity, ring), lidar_labels its (N, 2) ground "
    "truth (class, obstacle instance id; 0 = no obstacle) and distances a dict {instance "
    "id: distance [m]} of the obstacles in view. Return (instance id, distance, tuple of "
    "the rings that hit it, ascending) for the farthest obstacle that at least one point "
    "hits, or None when no point hits an obstacle.",
    "The instance ids that occur in lidar_labels[:, 1] (other than 0) are the obstacles "
    "hit; keep those that distances knows, take the one with the largest distance, then "
    "np.unique of its points' ring column.",
    farthest_hit,
    [("three obstacles in view, the farthest hit by none", (_PTS, _LAB, _DIST)),
     ("one obstacle hit by one ring", (_PTS_ONE, _LAB_ONE, {5: 21.5})),
     ("no point on an obstacle", (_PTS[[0, 6, 7]], _LAB[[0, 6, 7]], _DIST)),
     ("only the near obstacle in view", (_PTS, _LAB, {1: 12.0}))],
    [(_farthest_in_view, "that is the farthest obstacle in view; the question is the "
                         "farthest one that a LiDAR point hits"),
     (_nearest_hit, "that is the nearest obstacle hit, not the farthest"),
     (_rings_of_every_obstacle, "those are the rings of every obstacle point; give the "
                                "rings of the farthest obstacle's points only"),
     (_class_column, "column 0 of lidar_labels is the class; the instance id is column 1")],
    compare=_same_hit))
