"""The operating point of a segmenter: where "obstacle" starts, chosen on validation.

A network's arg-max is one arbitrary point on its detection / false-alarm trade-off:
two networks scored at their arg-max end at other obstacle areas, and IDR moves with
the area far more than with what the inputs add. So every network here is scored at an
**operating point** chosen on the validation split, by the same rule for every row:

* the logits are upsampled to the label's resolution (bilinear) before anything is
  decided, so that one coarse output pixel cannot detect a 3-pixel obstacle for free;
* a pixel is obstacle where the softmax probability of the obstacle class reaches
  ``threshold``; predicted obstacle components (4-connected) smaller than
  ``min_pixels`` are dropped; every other pixel takes the more likely of road and
  off-road;
* a predicted component is a **true detection** when at least ``MIN_PRECISION`` of its
  pixels lie on ground-truth obstacles, else a **false component**; an instance is
  detected when 20 % of its pixels lie in true detections (the paper's rule, with the
  credit of blobs that are mostly elsewhere withdrawn: a blob over the whole road is one
  false component, not a detection of every obstacle on it);
* ``threshold`` and ``min_pixels`` are the pair with the highest validation IDR whose
  false components per frame stay within ``budget`` (:data:`FALSE_PER_FRAME`).

The threshold and minimum size are saved in the checkpoint and used by ``predict``,
``evaluate``, ``frame`` and the notebooks. Sweeping the threshold at the chosen minimum
size gives the detector's curve: IDR against false components per frame (FROC), the
fair way to compare two detectors.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data.labels import obstacle_instances, to_three_classes

__all__ = ["OperatingPoint", "FALSE_PER_FRAME", "MIN_PRECISION", "THRESHOLDS", "MIN_SIZES",
           "obstacle_probability", "classes_at", "FrameSweep", "sweep_frame", "sweep_table",
           "choose_point", "froc"]

#: The false-component budget of the operating point: one false obstacle component per
#: frame on validation. The course's test frames hold about 9 obstacle instances each,
#: so at IDR 0.8 one false component per frame is an iFDR near 1 / (1 + 7) = 0.12, the
#: range the paper reports (0.18-0.28); at 10 frames/s it is still ten false alarms a
#: second for a planner to filter with time, as the paper's temporal propagation does.
FALSE_PER_FRAME = 1.0
#: Share of a predicted component's pixels that must lie on ground-truth obstacles for it
#: to be a detection (see the module docstring).
MIN_PRECISION = 0.05
#: The thresholds on p(obstacle) and the minimum component sizes [full-resolution px]
#: that the operating point is chosen among.
THRESHOLDS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
MIN_SIZES = (1, 16, 36, 64, 144)


@dataclass(frozen=True)
class OperatingPoint:
    """Where a segmenter's obstacle class starts (see the module docstring).

    Attributes
    ----------
    threshold : softmax probability of the obstacle class, at full resolution.
    min_pixels : smallest predicted obstacle component kept [full-resolution px].
    budget : false components per frame the point was chosen for, on validation.
    val_idr, val_false_per_frame : what it scored there.
    """

    threshold: float
    min_pixels: int
    budget: float = FALSE_PER_FRAME
    val_idr: float = float("nan")
    val_false_per_frame: float = float("nan")

    def __post_init__(self):
        if not 0.0 < float(self.threshold) < 1.0:
            raise ValueError(f"operating point: threshold must lie in (0, 1), got "
                             f"{self.threshold!r}")
        if isinstance(self.min_pixels, bool) or int(self.min_pixels) != self.min_pixels \
                or self.min_pixels < 1:
            raise ValueError(f"operating point: min_pixels must be a positive integer, got "
                             f"{self.min_pixels!r}")

    def to_dict(self) -> dict:
        return {"threshold": float(self.threshold), "min_pixels": int(self.min_pixels),
                "budget": float(self.budget), "val_idr": float(self.val_idr),
                "val_false_per_frame": float(self.val_false_per_frame)}

    @classmethod
    def from_dict(cls, d: dict | None, source: str = "operating point"):
        """The point a checkpoint records (None when it records none)."""
        if d is None:
            return None
        try:
            return cls(threshold=float(d["threshold"]), min_pixels=int(d["min_pixels"]),
                       budget=float(d.get("budget", FALSE_PER_FRAME)),
                       val_idr=float(d.get("val_idr", float("nan"))),
                       val_false_per_frame=float(d.get("val_false_per_frame", float("nan"))))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{source}: not an operating point ({exc})") from None


def obstacle_probability(logits: np.ndarray, size: tuple[int, int]
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution obstacle probability and road mask of one frame's logits.

    Parameters
    ----------
    logits : (3, h, w) float32, classes off-road, road, obstacle.
    size : (H, W) of the label [px].

    Returns
    -------
    p_obstacle : (H, W) float32 softmax probability of the obstacle class, from the
        logits upsampled bilinearly; road : (H, W) bool, road more likely than off-road.
    """
    import cv2

    z = np.asarray(logits, dtype=np.float32)
    if z.ndim != 3 or z.shape[0] != 3:
        raise ValueError(f"logits: expected (3, h, w), got {z.shape}")
    H, W = int(size[0]), int(size[1])
    up = [cv2.resize(c, (W, H), interpolation=cv2.INTER_LINEAR) for c in z]
    m = np.maximum(np.maximum(up[0], up[1]), up[2])
    e = [np.exp(c - m) for c in up]
    p = e[2] / (e[0] + e[1] + e[2])
    return p.astype(np.float32), up[1] > up[0]


def _components(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-connected components: (labels image int32, areas (n,) of components 1..n)."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    return lab, stats[1:, cv2.CC_STAT_AREA].astype(np.int64)


def classes_at(p_obstacle: np.ndarray, road: np.ndarray, point: OperatingPoint) -> np.ndarray:
    """(H, W) uint8 classes (0 off-road, 1 road, 2 obstacle) at an operating point."""
    mask = p_obstacle >= point.threshold
    if point.min_pixels > 1 and mask.any():
        lab, area = _components(mask)
        keep = np.concatenate([[False], area >= point.min_pixels])
        mask = keep[lab]
    out = road.astype(np.uint8)
    out[mask] = 2
    return out


@dataclass
class FrameSweep:
    """One frame's components at every threshold, for choosing and scoring points.

    ``sizes`` : (n,) ground-truth instance sizes [px]; per threshold ``area`` (c,),
    ``overlap`` (c,) pixels on ground-truth obstacles, and ``pairs`` (k, 3) rows
    (instance, component, pixels) of their intersections.
    """

    sizes: np.ndarray
    area: list
    overlap: list
    pairs: list
    thresholds: tuple


def sweep_frame(p_obstacle: np.ndarray, label: np.ndarray,
                thresholds: tuple = THRESHOLDS) -> FrameSweep:
    """The components of one frame's prediction at each threshold against its label."""
    gt = to_three_classes(label) == 2
    ids, n = obstacle_instances(gt)
    sizes = np.bincount(ids.ravel(), minlength=n + 1)[1:]
    area, overlap, pairs = [], [], []
    g_idx = np.flatnonzero(gt)
    g_inst = ids.ravel()[g_idx] - 1
    for t in thresholds:
        lab, ar = _components(p_obstacle >= t)
        c_on_gt = lab.ravel()[g_idx]
        on = c_on_gt > 0
        ov = np.bincount(c_on_gt[on] - 1, minlength=len(ar))
        if on.any():
            key = g_inst[on].astype(np.int64) * (len(ar) + 1) + (c_on_gt[on] - 1)
            u, cnt = np.unique(key, return_counts=True)
            pr = np.column_stack([u // (len(ar) + 1), u % (len(ar) + 1), cnt])
        else:
            pr = np.zeros((0, 3), np.int64)
        area.append(ar)
        overlap.append(ov)
        pairs.append(pr)
    return FrameSweep(sizes, area, overlap, pairs, tuple(thresholds))


def _frame_counts(fs: FrameSweep, ti: int, min_pixels: int, min_precision: float,
                  min_overlap: float = 0.2) -> tuple[np.ndarray, int, int, int]:
    """(detected flags (n,), false components, false components by the paper's rule
    (no obstacle pixel), kept components) of a frame at threshold index ``ti``."""
    area, ov, pr = fs.area[ti], fs.overlap[ti], fs.pairs[ti]
    kept = area >= min_pixels
    true = kept & (ov >= np.maximum(1.0, min_precision * area))
    hits = np.zeros(len(fs.sizes))
    if len(pr):
        credit = true[pr[:, 1]]
        np.add.at(hits, pr[credit, 0], pr[credit, 2])
    detected = hits >= min_overlap * fs.sizes
    return (detected, int((kept & ~true).sum()), int((kept & (ov == 0)).sum()),
            int(kept.sum()))


def sweep_table(frames: list[FrameSweep], min_sizes: tuple = MIN_SIZES,
                min_precision: float = MIN_PRECISION, select=None) -> list[dict]:
    """IDR, false components per frame and iFDR at every (threshold, minimum size).

    ``select`` : optional per-frame (n,) bool arrays, the instances that count (e.g.
    those within the LiDAR's range); the false components count in every frame.
    """
    if not frames:
        raise ValueError("sweep_table: no frame")
    rows = []
    for ti, t in enumerate(frames[0].thresholds):
        for m in min_sizes:
            det = n = false = false_paper = kept = 0
            for i, fs in enumerate(frames):
                d, f, fp, k = _frame_counts(fs, ti, m, min_precision)
                if select is not None:
                    d = d[select[i]]
                det += int(d.sum())
                n += len(d)
                false += f
                false_paper += fp
                kept += k
            rows.append({"threshold": float(t), "min_pixels": int(m),
                         "idr": det / n if n else float("nan"), "instances": n,
                         "false_per_frame": false / len(frames),
                         "ifdr": false_paper / kept if kept else 0.0})
    return rows


def choose_point(rows: list[dict], budget: float = FALSE_PER_FRAME) -> OperatingPoint:
    """The (threshold, minimum size) with the highest IDR within ``budget`` false
    components per frame; ties go to the fewer false components, then the higher
    threshold and the larger minimum size. When no pair meets the budget, the one with
    the fewest false components (its ``val_false_per_frame`` says so)."""
    ok = [r for r in rows if r["false_per_frame"] <= budget]
    if ok:
        best = max(ok, key=lambda r: (np.nan_to_num(r["idr"]), -r["false_per_frame"],
                                      r["threshold"], r["min_pixels"]))
    else:
        best = min(rows, key=lambda r: (r["false_per_frame"], -r["threshold"],
                                        -r["min_pixels"]))
    return OperatingPoint(best["threshold"], best["min_pixels"], float(budget),
                          float(best["idr"]), float(best["false_per_frame"]))


def froc(rows: list[dict], min_pixels: int) -> list[tuple[float, float, float]]:
    """The curve at one minimum size: (false components per frame, IDR, threshold),
    from the highest threshold (fewest false components) down."""
    pts = [(r["false_per_frame"], r["idr"], r["threshold"]) for r in rows
           if r["min_pixels"] == min_pixels]
    return sorted(pts, key=lambda p: -p[2])
