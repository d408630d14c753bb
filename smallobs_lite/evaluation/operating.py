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
* a predicted component is a **true detection** when at least ``MIN_PRECISION`` (2 %) of
  its pixels lie on ground-truth obstacles, else a **false component**; an instance is
  detected when 20 % of its pixels lie in true detections (the paper's rule, with the
  credit of blobs that are mostly elsewhere withdrawn: a blob over the whole road is one
  false component, not a detection of every obstacle on it);
* ``threshold`` and ``min_pixels`` are the pair (among :data:`SELECT_THRESHOLDS` and
  :data:`MIN_SIZES`) with the highest validation IDR whose false components per frame
  stay within ``budget`` (:data:`FALSE_PER_FRAME`).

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
from ..params import TrainParams

__all__ = ["OperatingPoint", "FALSE_PER_FRAME", "MIN_PRECISION", "THRESHOLDS", "MIN_SIZES",
           "SELECT_THRESHOLDS",
           "obstacle_probability", "classes_at", "classes_of", "FrameSweep", "PointScore",
           "sweep_frame", "sweep_table", "choose_point", "froc"]

#: The false-component budget of the operating point: 1.5 false obstacle components per
#: validation frame. The paper's networks report iFDR 0.18-0.28 at IDR 0.39-0.60; with
#: about 9 obstacle instances a frame, as in the course's test split, that is 1-2 false
#: components a frame. Read on the validation split with the seed-0 networks of the
#: record made at budget 2 (results/ablation.json as committed in 237e5a0, made at
#: 4d67596; the course's record has been remade since): at 2 a frame the three Table 1
#: networks kept validation iFDR 0.35-0.40, and on test their five seeds' means landed at
#: 0.404-0.407, above the 0.4 at which two of five kept blobs are false; at 1.5 their
#: validation iFDR is 0.33-0.35 for validation IDR 0.28-0.35; at 1 they are in the tail
#: of their curves (IDR about 0.22, iFDR 0.37-0.38: the few blobs left are not the
#: cleaner ones). The curves (:func:`froc`) give every other budget.
FALSE_PER_FRAME = TrainParams.budget
#: Share of a predicted component's pixels that must lie on ground-truth obstacles for it
#: to be a detection: at most 50 times the obstacle it covers. The paper credits any
#: overlap, so one blob over the road detects every obstacle on it; 2 % still credits the
#: coarse blobs a 1/4-resolution network paints around an obstacle of a few pixels.
MIN_PRECISION = 0.02
#: The thresholds on p(obstacle) and the minimum component sizes [full-resolution px]
#: that the operating point is chosen among.
THRESHOLDS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95)
#: The thresholds the operating point is chosen among on validation, at every check of a
#: training run: fewer than the test curve's (each costs a labelling of every frame).
SELECT_THRESHOLDS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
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


def obstacle_probability(logits: np.ndarray, size: tuple[int, int],
                         interpolation: str = "bilinear") -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution obstacle probability and road mask of one frame's logits.

    Parameters
    ----------
    logits : (3, h, w) float32, classes off-road, road, obstacle.
    size : (H, W) of the label [px].
    interpolation : "bilinear" (the package's rule) or "nearest" (each network pixel a
        block of full-resolution pixels: a coarse pixel then covers a 3-pixel obstacle
        whole; for comparison, chapter 07).

    Returns
    -------
    p_obstacle : (H, W) float32 softmax probability of the obstacle class, upsampled
        bilinearly from the network's resolution; road : (H, W) bool, road more likely
        than off-road (their logit difference upsampled bilinearly).
    """
    import cv2

    z = np.asarray(logits, dtype=np.float32)
    if z.ndim != 3 or z.shape[0] != 3:
        raise ValueError(f"logits: expected (3, h, w), got {z.shape}")
    if interpolation not in ("bilinear", "nearest"):
        raise ValueError(f"interpolation: expected 'bilinear' or 'nearest', got "
                         f"{interpolation!r}")
    flag = cv2.INTER_LINEAR if interpolation == "bilinear" else cv2.INTER_NEAREST
    H, W = int(size[0]), int(size[1])
    e = np.exp(z - z.max(0, keepdims=True))
    p = (e[2] / e.sum(0)).astype(np.float32)
    up = cv2.resize(p, (W, H), interpolation=flag)
    road = cv2.resize(z[1] - z[0], (W, H), interpolation=flag) > 0
    return up, road


def _bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1): the rows and columns of a 2-D bool mask's True pixels, as slice
    bounds; None when it has none. Components are labelled inside it: obstacle masks are
    sparse, and the labelling of a whole 1280x720 frame costs ten times that of its road
    band (a component's label order and area do not depend on the box around it)."""
    rows = np.flatnonzero(mask.any(1))
    if not len(rows):
        return None
    r0, r1 = rows[0], rows[-1] + 1
    cols = np.flatnonzero(mask[r0:r1].any(0))
    return r0, r1, cols[0], cols[-1] + 1


def _components(mask: np.ndarray):
    """4-connected components of a boolean (h, w) mask, labelled in raster order (the
    first pixel of component k comes before that of k + 1 in row-major order). The
    metrics do not depend on the order, but :func:`sweep_frame`'s arrays (component
    areas, overlaps and pairs, in label order) are then the same box by box as from one
    whole-frame labelling, which the tests compare. OpenCV promises that order for its
    SAUF algorithm only, so it is named instead of the default (Spaghetti for
    4-connectivity, which gave the same labels on OpenCV 5.1; SAUF is as fast here).
    Returns OpenCV's (n, labels int32, stats, centroids)."""
    import cv2

    return cv2.connectedComponentsWithStatsWithAlgorithm(
        mask.astype(np.uint8), 4, cv2.CV_32S, cv2.CCL_SAUF)


def classes_at(p_obstacle: np.ndarray, road: np.ndarray, point: OperatingPoint) -> np.ndarray:
    """(H, W) uint8 classes (0 off-road, 1 road, 2 obstacle) at an operating point."""
    import cv2

    mask = p_obstacle >= point.threshold
    box = _bounding_box(mask) if point.min_pixels > 1 else None
    if box is not None:  # 4-connected components of at least min_pixels are kept
        r0, r1, c0, c1 = box
        _, sub, stats, _ = _components(mask[r0:r1, c0:c1])
        keep = np.concatenate([[False], stats[1:, cv2.CC_STAT_AREA] >= point.min_pixels])
        mask[r0:r1, c0:c1] = keep[sub]
    out = road.astype(np.uint8)
    out[mask] = 2
    return out


def classes_of(logits: np.ndarray, size: tuple[int, int],
               point: OperatingPoint | None) -> np.ndarray:
    """(H, W) uint8 classes of one frame's (3, h, w) logits at full resolution ``size``:
    at ``point``, or the arg-max upsampled nearest when there is none (a checkpoint made
    before operating points)."""
    import cv2

    if point is None:
        arg = np.asarray(logits).argmax(0).astype(np.uint8)
        return cv2.resize(arg, (int(size[1]), int(size[0])), interpolation=cv2.INTER_NEAREST)
    p, road = obstacle_probability(logits, size)
    return classes_at(p, road, point)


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
    import cv2

    gt = to_three_classes(label) == 2
    gy, gx = np.nonzero(gt)
    n, g_inst = 0, np.zeros(0, np.int64)
    if len(gy):
        # The instances are labelled inside the obstacles' bounding box: the same ids, in
        # the same (raster) order, as over the whole frame.
        r0, r1, c0, c1 = gy.min(), gy.max() + 1, gx.min(), gx.max() + 1
        ids, n = obstacle_instances(gt[r0:r1, c0:c1])
        g_inst = ids[gy - r0, gx - c0] - 1
    sizes = np.bincount(g_inst, minlength=n)  # every instance pixel is a gt pixel
    # Every threshold's mask lies inside the lowest one's: its box is cropped once, and
    # each threshold's mask is labelled inside its own box (the higher ones are a few
    # blobs, and labelling costs what the box holds).
    low = _bounding_box(p_obstacle >= min(thresholds))
    area, overlap, pairs = [], [], []
    if low is not None:
        r0, r1, c0, c1 = low
        crop = p_obstacle[r0:r1, c0:c1]
        inside = (gy >= r0) & (gy < r1) & (gx >= c0) & (gx < c1)
        gy, gx, g_inst = gy[inside] - r0, gx[inside] - c0, g_inst[inside]
    for t in thresholds:
        mask = crop >= t if low is not None else None
        box = _bounding_box(mask) if mask is not None else None
        if box is None:
            area.append(np.zeros(0, np.int64))
            overlap.append(np.zeros(0, np.int64))
            pairs.append(np.zeros((0, 3), np.int64))
            continue
        a0, a1, b0, b1 = box
        _, lab, stats, _ = _components(mask[a0:a1, b0:b1])
        ar = stats[1:, cv2.CC_STAT_AREA].astype(np.int64)
        in_box = (gy >= a0) & (gy < a1) & (gx >= b0) & (gx < b1)
        c_on_gt = np.zeros(gy.shape, lab.dtype)
        c_on_gt[in_box] = lab[gy[in_box] - a0, gx[in_box] - b0]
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


def sweep_frame_counts(fs: FrameSweep, ti: int, min_pixels: int, min_precision: float,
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


def _totals(frames: list[FrameSweep], ti: int, min_pixels: int, min_precision: float,
            select=None) -> tuple[dict, list[np.ndarray]]:
    """Detected / counted instances, false components (this module's rule and the
    paper's) and kept components over ``frames`` at threshold index ``ti``; and each
    frame's detected flags over all its instances."""
    tot = {"detected": 0, "instances": 0, "false": 0, "false_paper": 0, "kept": 0}
    flags = []
    for i, fs in enumerate(frames):
        d, f, fp, k = sweep_frame_counts(fs, ti, min_pixels, min_precision)
        flags.append(d)
        counted = d if select is None else d[select[i]]
        tot["detected"] += int(counted.sum())
        tot["instances"] += len(counted)
        tot["false"] += f
        tot["false_paper"] += fp
        tot["kept"] += k
    return tot, flags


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
            tot, _ = _totals(frames, ti, m, min_precision, select)
            n = tot["instances"]
            rows.append({"threshold": float(t), "min_pixels": int(m),
                         "idr": tot["detected"] / n if n else float("nan"), "instances": n,
                         "false_per_frame": tot["false"] / len(frames),
                         "ifdr": tot["false_paper"] / tot["kept"] if tot["kept"] else 0.0})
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


def _workers(workers: int | None) -> int:
    import os

    if workers is not None:
        return max(1, int(workers))
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(4, n or 1))


class PointScore:
    """Score frames at an operating point, as the test split and the validation split are.

    Add frames with :meth:`add` (the network's logits and the full-resolution label);
    :meth:`result` gives the paper's metrics at the point (IDR by the credit rule of the
    module docstring, false components per frame, the paper's iFDR, PDR, mIoU) and the
    detector's curve, all over the instances ``keep`` selects (default all).

    Parameters
    ----------
    point : the :class:`OperatingPoint` (None: score the sweep only, e.g. to choose one).
    thresholds : the sweep's thresholds (the point's is added when missing).
    """

    def __init__(self, point: OperatingPoint | None = None, thresholds: tuple = THRESHOLDS,
                 min_precision: float = MIN_PRECISION, interpolation: str = "bilinear"):
        ts = set(thresholds) | ({point.threshold} if point is not None else set())
        self.thresholds = tuple(sorted(ts))
        self.point = point
        self.min_precision = min_precision
        self.interpolation = interpolation
        self.sweeps: list[FrameSweep] = []
        self.meta: list[list[dict]] = []
        self.confusion = np.zeros((3, 3), np.int64)
        self.gt_pixels = 0
        self.tp_pixels = 0

    def add(self, logits: np.ndarray, label: np.ndarray, instances: list[dict] | None = None
            ) -> np.ndarray | None:
        """One frame: (3, h, w) logits, its (H, W) label, and optionally one dict per
        ground-truth instance (scipy's component order) of what is known about it
        (``distance``, ``covered``, ``key``, ``camouflaged``). Returns the (H, W) classes
        at the point (None without a point)."""
        lab = to_three_classes(label)
        p, road = obstacle_probability(logits, lab.shape, self.interpolation)
        fs = sweep_frame(p, lab, self.thresholds)
        if instances is not None and len(instances) != len(fs.sizes):
            raise ValueError(f"instances: {len(instances)} entries for {len(fs.sizes)} "
                             "ground-truth instances")
        self.sweeps.append(fs)
        self.meta.append(instances if instances is not None else [{} for _ in fs.sizes])
        if self.point is None:
            return None
        return self._classes(p, road, lab)

    def add_frames(self, logits, labels, instances=None, workers: int | None = None) -> None:
        """:meth:`add` for many frames, the per-frame work on ``workers`` threads (default
        the CPUs this process may use, at most 4): OpenCV and numpy release the
        interpreter, and the frames are added in their order, so the result is the same
        for any count."""
        from concurrent.futures import ThreadPoolExecutor

        labels = list(labels)
        metas = list(instances) if instances is not None else [None] * len(labels)
        if len(metas) != len(labels):
            raise ValueError(f"instances: {len(metas)} entries for {len(labels)} frames")

        def one(i):
            lab = to_three_classes(labels[i])
            p, road = obstacle_probability(logits[i], lab.shape, self.interpolation)
            fs = sweep_frame(p, lab, self.thresholds)
            if metas[i] is not None and len(metas[i]) != len(fs.sizes):
                raise ValueError(f"instances: {len(metas[i])} entries for {len(fs.sizes)} "
                                 "ground-truth instances")
            cls = None if self.point is None else classes_at(p, road, self.point)
            return fs, lab, cls

        with ThreadPoolExecutor(_workers(workers)) as ex:
            for i, (fs, lab, cls) in enumerate(ex.map(one, range(len(labels)))):
                self.sweeps.append(fs)
                self.meta.append(metas[i] if metas[i] is not None else [{} for _ in fs.sizes])
                if cls is not None:
                    self._count(cls, lab)

    def _count(self, classes: np.ndarray, lab: np.ndarray) -> None:
        self.confusion += np.bincount(lab.ravel().astype(np.int64) * 3 + classes.ravel(),
                                      minlength=9).reshape(3, 3)
        self.gt_pixels += int((lab == 2).sum())
        self.tp_pixels += int(((lab == 2) & (classes == 2)).sum())

    def _classes(self, p, road, lab) -> np.ndarray:
        classes = classes_at(p, road, self.point)
        self._count(classes, lab)
        return classes

    def at_point(self, point: OperatingPoint, logits, labels,
                 workers: int | None = None) -> PointScore:
        """A scorer at ``point`` that reuses this one's sweeps (``point.threshold`` must be
        one of its thresholds): ``logits`` and ``labels`` are the same frames again, for
        the pixel counts of the classes."""
        from concurrent.futures import ThreadPoolExecutor

        if point.threshold not in self.thresholds:
            raise ValueError(f"at_point: threshold {point.threshold} is not swept")
        labels = list(labels)
        if len(labels) != len(self.sweeps):
            raise ValueError(f"at_point: {len(labels)} frames for {len(self.sweeps)} swept")
        out = PointScore(point, self.thresholds, self.min_precision, self.interpolation)
        out.sweeps, out.meta = self.sweeps, self.meta

        def one(i):
            lab = to_three_classes(labels[i])
            p, road = obstacle_probability(logits[i], lab.shape, self.interpolation)
            return classes_at(p, road, point), lab

        with ThreadPoolExecutor(_workers(workers)) as ex:
            for cls, lab in ex.map(one, range(len(labels))):
                out._count(cls, lab)
        return out

    def _select(self, keep) -> list[np.ndarray]:
        return [np.array([bool(keep(m)) for m in meta], bool) for meta in self.meta]

    def table(self, keep=None, min_sizes: tuple = MIN_SIZES) -> list[dict]:
        """:func:`sweep_table` of the frames added, over the instances ``keep(meta)``."""
        return sweep_table(self.sweeps, min_sizes, self.min_precision,
                           None if keep is None else self._select(keep))

    def choose(self, budget: float = FALSE_PER_FRAME, keep=None) -> OperatingPoint:
        """The operating point these frames (validation) call for."""
        return choose_point(self.table(keep), budget)

    def result(self, keep=None) -> dict:
        """Metrics at the point over the instances ``keep`` selects, with one record per
        instance (its meta and ``detected``) and the curve at the point's minimum size."""
        if self.point is None:
            raise ValueError("PointScore.result: no operating point (use choose)")
        ti = self.thresholds.index(self.point.threshold)
        sel = None if keep is None else self._select(keep)
        tot, flags = _totals(self.sweeps, ti, self.point.min_pixels, self.min_precision, sel)
        records = [{**m, "frame": i, "detected": bool(flags[i][j]),
                    "counted": bool(sel is None or sel[i][j])}
                   for i, meta in enumerate(self.meta) for j, m in enumerate(meta)]
        det, n = tot["detected"], tot["instances"]
        conf = self.confusion.astype(np.float64)
        inter = np.diag(conf)
        union = conf.sum(0) + conf.sum(1) - inter
        iou = np.where(union > 0, inter / np.maximum(union, 1), np.nan)
        rows = sweep_table(self.sweeps, (self.point.min_pixels,), self.min_precision, sel)
        nan = float("nan")
        return {
            "idr": det / n if n else nan, "instances": n, "detected": det,
            "false_per_frame": tot["false"] / len(self.sweeps) if self.sweeps else nan,
            "ifdr": tot["false_paper"] / tot["kept"] if tot["kept"] else 0.0,
            "pdr": self.tp_pixels / self.gt_pixels if self.gt_pixels else nan,
            "iou": {"off-road": float(iou[0]), "road": float(iou[1]),
                    "obstacle": float(iou[2])},
            "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else nan,
            "frames": len(self.sweeps), "operating_point": self.point.to_dict(),
            "curve": [{"threshold": r["threshold"], "false_per_frame": r["false_per_frame"],
                       "idr": r["idr"]} for r in rows],
            "records": records,
        }
