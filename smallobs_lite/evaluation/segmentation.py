"""The paper's segmentation metrics (§V-A): IDR, iFDR, PDR and 3-class mIoU.

Classes are 0 off-road, 1 road, 2 small obstacle (label values 2-9 are merged into 2).

* **Instances** are the connected components (4-connectivity, as the authors' code) of the
  ground-truth obstacle mask. An instance is **detected** when at least 20 % of its pixels
  are predicted obstacle.
* **IDR** (instance detection rate) = detected instances / all instances. The paper defines
  it over the whole dataset (``idr``); the authors' code averages per-frame ratios over the
  frames that have instances (``idr_per_frame``). Both are reported, labelled.
* **iFDR** (instance false detection rate) = predicted obstacle components that overlap no
  ground-truth obstacle pixel / all predicted obstacle components. ``restrict_to_road=True``
  reproduces the authors' variant, which first discards predicted obstacle pixels whose
  label is off-road.
* **PDR** (pixel detection rate) = obstacle pixel recall.
* **mIoU** = mean over the 3 classes of IoU from the confusion matrix.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..data.labels import obstacle_instances, to_three_classes
from ..data.truth import DISTANCE_BANDS, bands_of

__all__ = ["frame_counts", "SegmentationMetrics", "bootstrap_idr", "bootstrap_mean",
           "bootstrap_seeds_obstacles"]


def frame_counts(pred: np.ndarray, label: np.ndarray, restrict_to_road: bool = False,
                 min_overlap: float = 0.2, instance_distance=None, covered=None,
                 instance_key=None) -> dict:
    """Counts of one frame (see :class:`SegmentationMetrics` for the definitions).

    ``covered`` : optional (H, W) bool, e.g. a confidence map above 0.5: each instance is
    marked covered when one of its pixels is. ``instance_key(mask)`` : optional, the
    physical obstacle an instance shows (for confidence intervals over obstacles).
    """
    p = to_three_classes(pred, "prediction")
    g = to_three_classes(label, "label")
    if p.shape != g.shape:
        raise ValueError(f"prediction {p.shape} and label {g.shape} differ in size")
    conf = np.bincount(g.ravel().astype(np.int64) * 3 + p.ravel(), minlength=9).reshape(3, 3)
    gt_ob = g == 2
    pr_ob = p == 2
    ids, n = obstacle_instances(gt_ob)
    detected, sizes, hits = [], np.zeros(0, np.int64), np.zeros(0, np.int64)
    if n:
        sizes = np.bincount(ids.ravel(), minlength=n + 1)[1:]
        hits = np.bincount(ids[pr_ob], minlength=n + 1)[1:]
        detected = (hits >= min_overlap * sizes).tolist()
    band = []
    if instance_distance is not None and n:
        band = [float(instance_distance(ids == i + 1)) for i in range(n)]
    cov = []
    if covered is not None and n:
        c = np.asarray(covered, bool)
        if c.shape != g.shape:
            raise ValueError(f"covered {c.shape} and label {g.shape} differ in size")
        cov = (np.bincount(ids[c], minlength=n + 1)[1:] > 0).tolist()
    keys = [instance_key(ids == i + 1) for i in range(n)] if instance_key is not None \
        and n else []
    pr_used = pr_ob & (g >= 1) if restrict_to_road else pr_ob
    pids, m = obstacle_instances(pr_used)
    false = 0
    if m:
        overlap = np.bincount(pids[gt_ob], minlength=m + 1)[1:]
        false = int((overlap == 0).sum())
    return {"confusion": conf, "instances": n, "detected": int(sum(detected)),
            "detected_flags": detected, "distances": band, "covered": cov, "keys": keys,
            "instance_pixels": sizes.tolist(), "instance_hits": hits.tolist(),
            "pred_components": m,
            "false_components": false, "gt_pixels": int(gt_ob.sum()),
            "tp_pixels": int((gt_ob & pr_ob).sum())}


def bootstrap_mean(rows, resamples: int = 2000, seed: int = 0,
                   level: float = 0.95) -> tuple[float, float, float]:
    """Mean of per-instance values and its percentile bootstrap interval over **physical
    obstacles**: (estimate, low, high), NaN for no rows.

    ``rows`` are (obstacle key, value) per instance-frame (value: detected 0/1, a
    detection rate over seeds, or a paired difference of two rows). The frames of one
    obstacle are not independent (the same stone seen from 10 positions), so whole
    obstacles are resampled with replacement, never single instance-frames. Seeded: the
    same rows give the same interval.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    nan = float("nan")
    if not rows:
        return nan, nan, nan
    keys = sorted({k for k, _ in rows}, key=repr)
    index = {k: i for i, k in enumerate(keys)}
    n = np.zeros(len(keys))
    tot = np.zeros(len(keys))
    for k, v in rows:
        n[index[k]] += 1
        tot[index[k]] += v
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(keys), (resamples, len(keys)))
    boot = tot[pick].sum(1) / np.maximum(n[pick].sum(1), 1)
    a = (1 - level) / 2
    return (float(tot.sum() / n.sum()), float(np.quantile(boot, a)),
            float(np.quantile(boot, 1 - a)))


def bootstrap_seeds_obstacles(detected, keys, minus=None, resamples: int = 2000,
                              seed: int = 0, level: float = 0.95
                              ) -> tuple[float, float, float]:
    """IDR over seeds and its hierarchical bootstrap interval: (estimate, low, high).

    ``detected`` : (S, I) 0/1, instance-frame i detected by the network of seed s;
    ``keys`` : (I,) the physical obstacle of each instance-frame; ``minus`` : an (S, I)
    array of another row, for the paired difference (the same seeds and obstacles
    resampled for both). Each resample draws S seeds with replacement (the networks are a
    sample of what the recipe trains, not fixed), then the physical obstacles with
    replacement (their frames are not independent); the statistic is the mean over the
    drawn seeds of the IDR over the drawn obstacles. NaN for no instance.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    nan = float("nan")
    d = np.asarray(detected, dtype=np.float64)
    if minus is not None:
        d = d - np.asarray(minus, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != len(keys):
        raise ValueError(f"detected: expected (seeds, {len(keys)}), got {d.shape}")
    if d.shape[1] == 0 or d.shape[0] == 0:
        return nan, nan, nan
    uniq = sorted({tuple(k) if isinstance(k, list) else k for k in keys}, key=repr)
    index = {k: i for i, k in enumerate(uniq)}
    col = np.array([index[tuple(k) if isinstance(k, list) else k] for k in keys])
    tot = np.zeros((d.shape[0], len(uniq)))
    np.add.at(tot, (slice(None), col), d)
    n = np.bincount(col, minlength=len(uniq)).astype(np.float64)
    rng = np.random.default_rng(seed)
    pick_o = rng.integers(0, len(uniq), (resamples, len(uniq)))
    pick_s = rng.integers(0, d.shape[0], (resamples, d.shape[0]))
    per_seed = tot[:, pick_o].sum(-1) / n[pick_o].sum(-1)  # (S, R)
    boot = per_seed[pick_s, np.arange(resamples)[:, None]].mean(1)
    a = (1 - level) / 2
    return (float(tot.sum(1).mean() / n.sum()), float(np.quantile(boot, a)),
            float(np.quantile(boot, 1 - a)))


def bootstrap_idr(rows, resamples: int = 2000, seed: int = 0,
                  level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of IDR over physical obstacles; ``rows`` are
    (obstacle key, detected) per instance-frame (:func:`bootstrap_mean`)."""
    return bootstrap_mean(rows, resamples, seed, level)[1:]


@dataclass
class SegmentationMetrics:
    """Accumulate frames with :meth:`add`, read the metrics with :meth:`result`.

    Parameters
    ----------
    restrict_to_road : the authors' iFDR variant (see the module docstring).
    bands : distance bands [m] for IDR by distance; frames added with
        ``instance_distance`` contribute to them.
    """

    restrict_to_road: bool = False
    bands: tuple = DISTANCE_BANDS
    confusion: np.ndarray = field(default_factory=lambda: np.zeros((3, 3), np.int64))
    instances: int = 0
    detected: int = 0
    pred_components: int = 0
    false_components: int = 0
    gt_pixels: int = 0
    tp_pixels: int = 0
    frame_idr: list = field(default_factory=list)
    band_counts: np.ndarray | None = None
    #: One row per ground-truth instance: (frame number, key or None, distance or NaN,
    #: covered or None, detected).
    records: list = field(default_factory=list)

    def add(self, pred: np.ndarray, label: np.ndarray, instance_distance=None, covered=None,
            instance_key=None) -> dict:
        """Add one frame. ``instance_distance(mask) -> metres`` gives a ground-truth
        instance's distance (e.g. from the synthetic ground truth) for IDR by band;
        ``covered`` (H, W) bool splits IDR into covered / uncovered instances;
        ``instance_key(mask)`` names the physical obstacle, for the confidence interval."""
        c = frame_counts(pred, label, self.restrict_to_road, instance_distance=instance_distance,
                         covered=covered, instance_key=instance_key)
        f = len(self.frame_idr) if c["instances"] else -1
        for i, det in enumerate(c["detected_flags"]):
            self.records.append((f, c["keys"][i] if c["keys"] else None,
                                 c["distances"][i] if c["distances"] else float("nan"),
                                 c["covered"][i] if c["covered"] else None, bool(det)))
        self.confusion += c["confusion"]
        self.instances += c["instances"]
        self.detected += c["detected"]
        self.pred_components += c["pred_components"]
        self.false_components += c["false_components"]
        self.gt_pixels += c["gt_pixels"]
        self.tp_pixels += c["tp_pixels"]
        if c["instances"]:
            self.frame_idr.append(c["detected"] / c["instances"])
        if self.band_counts is None:
            # per band: instances, detected, their pixels, their pixels predicted obstacle
            self.band_counts = np.zeros((len(self.bands), 4), np.int64)
        for d, det, px, hit in zip(c["distances"], c["detected_flags"], c["instance_pixels"],
                                   c["instance_hits"], strict=False):
            for b in bands_of(d, self.bands):
                self.band_counts[b] += [1, det, px, hit]
        return c

    def result(self) -> dict:
        """IDR (dataset-wide and per-frame mean), iFDR, PDR, per-class IoU and mIoU."""
        conf = self.confusion.astype(np.float64)
        inter = np.diag(conf)
        union = conf.sum(0) + conf.sum(1) - inter
        iou = np.where(union > 0, inter / np.maximum(union, 1), np.nan)
        nan = float("nan")
        out = {
            "idr": self.detected / self.instances if self.instances else nan,
            "idr_per_frame": float(np.mean(self.frame_idr)) if self.frame_idr else nan,
            "ifdr": self.false_components / self.pred_components if self.pred_components else
            0.0,
            "pdr": self.tp_pixels / self.gt_pixels if self.gt_pixels else nan,
            "iou": {"off-road": float(iou[0]), "road": float(iou[1]),
                    "obstacle": float(iou[2])},
            "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else nan,
            "instances": self.instances, "detected": self.detected,
            "ifdr_variant": "authors (road+obstacle pixels only)" if self.restrict_to_road
            else "paper (all pixels)",
        }
        covered = [r for r in self.records if r[3] is not None]
        if covered:
            for name, flag in (("covered", True), ("uncovered", False)):
                sel = [r[4] for r in covered if r[3] is flag]
                out[f"idr_{name}"] = float(np.mean(sel)) if sel else nan
                out[f"instances_{name}"] = len(sel)
        if self.records and all(r[1] is not None for r in self.records):
            out["idr_ci95"] = list(bootstrap_idr([(r[1], r[4]) for r in self.records]))
            out["obstacles"] = len({r[1] for r in self.records})
        if self.band_counts is not None:
            # PDR by band: pixels of the band's instances predicted obstacle. iFDR and
            # mIoU have no band: a false blob has no ground-truth distance, and the IoU
            # is a per-class pixel count.
            out["idr_by_band"] = [
                {"band": f"{lo}-{hi} m", "instances": int(n), "detected": int(d),
                 "idr": d / n if n else nan, "pdr": t / px if px else nan}
                for (lo, hi), (n, d, px, t) in zip(self.bands, self.band_counts.tolist(),
                                                   strict=True)]
        return out
