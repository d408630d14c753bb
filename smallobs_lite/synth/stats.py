"""Statistics of synthetic sequences from their ground truth: how often obstacles are
seen by the camera and hit by the sparse LiDAR, by distance.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.truth import (
    DISTANCE_BANDS,
    bands_of,
    instance_image,
    obstacles,
    point_labels,
    truth_path,
)
from ..files import load_npy
from ..geometry import pose_from_odometry

__all__ = ["obstacle_visibility", "summarise_visibility", "obstacle_contrast",
           "world_statistics", "format_world_statistics"]


def obstacle_visibility(seq_dir, min_pixels: int = 1) -> list[dict]:
    """One row per (frame, obstacle instance visible in the image).

    Parameters
    ----------
    seq_dir : a synthetic sequence folder (needs ``ground_truth/``).
    min_pixels : an instance counts as visible with at least this many pixels.

    Returns
    -------
    list of dict with keys ``frame``, ``instance``, ``kind``, ``distance`` [m, horizontal
    from the LiDAR], ``pixels``, ``lidar_points`` (points of that instance in the scan).
    """
    seq_dir = Path(seq_dir)
    table = obstacles(seq_dir)
    rows = []
    for pose_file in sorted(truth_path(seq_dir, "poses", 0).parent.glob("*.npy")):
        name = pose_file.stem
        T = pose_from_odometry(load_npy(pose_file))
        inst_img = instance_image(seq_dir, int(name))
        ids, counts = np.unique(inst_img[inst_img > 0], return_counts=True)
        pts_lab = point_labels(seq_dir, int(name))
        hit_ids, hit_counts = np.unique(pts_lab[pts_lab[:, 1] > 0, 1], return_counts=True)
        hits = dict(zip(hit_ids.tolist(), hit_counts.tolist(), strict=True))
        for i, c in zip(ids.tolist(), counts.tolist(), strict=True):
            if c < min_pixels:
                continue
            o = table[i]
            rel = np.asarray(o["position"][:2]) - T[:2, 3]
            rows.append({"frame": int(name), "instance": i, "kind": o["kind"],
                         "distance": float(np.hypot(*rel)), "pixels": int(c),
                         "lidar_points": int(hits.get(i, 0))})
    return rows


def summarise_visibility(rows: list[dict], bands=DISTANCE_BANDS) -> list[dict]:
    """Per distance band: visible instance-frames and the fraction hit by >= 1 point."""
    out = []
    for b, (lo, hi) in enumerate(bands):
        sel = [r for r in rows if b in bands_of(r["distance"], bands)]
        hit = sum(1 for r in sel if r["lidar_points"] > 0)
        out.append({"band": f"{lo}-{hi} m", "visible": len(sel), "hit": hit,
                    "fraction_hit": hit / len(sel) if sel else float("nan"),
                    "median_points_when_hit": float(np.median(
                        [r["lidar_points"] for r in sel if r["lidar_points"] > 0]))
                    if hit else 0.0})
    return out


def obstacle_contrast(seq_dir, min_pixels: int = 12, ring_px: int = 6,
                      visibility: list[dict] | None = None) -> list[dict]:
    """Grey-level contrast of each visible obstacle to the road around it, in units of
    the road texture's standard deviation: ``|mean(obstacle) - mean(ring)| / std(ring)``,
    where the ring is the road pixels within ``ring_px`` pixels of the obstacle's mask.

    A contrast under 1 means the obstacle is about as far from the road's mean grey as
    the road's own texture: the image alone barely shows it (shape and shading may).

    ``visibility`` : the sequence's :func:`obstacle_visibility` rows for ``min_pixels``, if
    already computed (they are read from the ground truth otherwise).

    Returns
    -------
    list of dict with keys ``frame``, ``instance``, ``distance`` [m], ``pixels``,
    ``contrast`` [road-texture sigma], one per (frame, instance with >= ``min_pixels``
    pixels and >= ``min_pixels`` road pixels around it).

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    import cv2

    from ..data.sequence import load_sequence

    seq = load_sequence(seq_dir)
    if visibility is None:
        visibility = obstacle_visibility(seq_dir, min_pixels)
    dist = {(r["frame"], r["instance"]): r["distance"] for r in visibility}
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring_px + 1, 2 * ring_px + 1))
    rows = []
    for k in sorted({f for f, _ in dist}):
        frame = seq.read_frame(k)
        if frame.label is None:  # an unlabelled frame of a strided sequence
            continue
        grey = cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY).astype(np.float64)
        inst = instance_image(seq_dir, k)
        road = frame.label == 1
        for i in np.unique(inst[inst > 0]).tolist():
            if (k, i) not in dist:
                continue
            m = inst == i
            ring = (cv2.dilate(m.astype(np.uint8), kernel) > 0) & ~m & road
            if m.sum() < min_pixels or ring.sum() < min_pixels:
                continue
            sd = max(float(grey[ring].std()), 1.0)
            rows.append({"frame": k, "instance": i, "distance": dist[(k, i)],
                         "pixels": int(m.sum()),
                         "contrast": abs(float(grey[m].mean()) - float(grey[ring].mean())) / sd})
    return rows


def world_statistics(root, bands=DISTANCE_BANDS, min_pixels: int = 12) -> dict:
    """What a generated data set holds, per split: sequences, labelled frames, distinct
    physical obstacles seen in labelled frames, instance-frames and the share hit by at
    least one LiDAR return by distance band, and the obstacle/road contrast distribution
    (:func:`obstacle_contrast`).

    Parameters
    ----------
    root : a data set root with ``train/``, ``val/``, ``test/`` of synthetic sequences.
    min_pixels : an instance counts in a frame with at least this many pixels.

    Made by ``python -m smallobs_lite world-stats``; explained in
    ``notebooks/01_tour_of_the_data.ipynb``.
    """
    import json

    root = Path(root)
    out = {}
    for split in ("train", "val", "test"):
        seqs = sorted(p for p in (root / split).glob("*") if (p / "ground_truth").is_dir())
        if not seqs:
            continue
        rows, contrast, lighting, distinct, frames = [], [], [], set(), 0
        for seq in seqs:
            labelled = {int(p.stem) for p in (seq / "labels").glob("*.png")}
            frames += len(labelled)
            every = obstacle_visibility(seq, min_pixels)
            vis = [r for r in every if r["frame"] in labelled]
            rows += vis
            distinct |= {(seq.name, r["instance"]) for r in vis}
            contrast += [r["contrast"] for r in obstacle_contrast(seq, min_pixels,
                                                                  visibility=every)]
            scene = json.loads(truth_path(seq, "scene").read_text())
            if "lighting" in scene:
                lighting.append(scene["lighting"])
        c = np.array(contrast, np.float64)
        out[split] = {
            "sequences": len(seqs), "labelled_frames": frames,
            "distinct_obstacles": len(distinct), "instance_frames": len(rows),
            "bands": summarise_visibility(rows, bands),
            "contrast": {"n": int(c.size),
                         "quartiles": np.percentile(c, [25, 50, 75]).round(2).tolist()
                         if c.size else [],
                         "share_below_1": float((c < 1).mean()) if c.size else float("nan"),
                         "share_below_2": float((c < 2).mean()) if c.size else float("nan")},
            "ambient": [round(min(x["ambient"] for x in lighting), 2),
                        round(max(x["ambient"] for x in lighting), 2)] if lighting else [],
        }
    return out


def format_world_statistics(stats: dict) -> str:
    """A plain-text table of :func:`world_statistics`."""
    lines = []
    for split, r in stats.items():
        c = r["contrast"]
        lines.append(f"{split}: {r['sequences']} sequences, {r['labelled_frames']} labelled "
                     f"frames, {r['distinct_obstacles']} distinct obstacles, "
                     f"{r['instance_frames']} instance-frames")
        lines.append("  band      visible  hit by LiDAR")
        for b in r["bands"]:
            lines.append(f"  {b['band']:<9}{b['visible']:>8}  {b['fraction_hit']:>6.2f}")
        if c["n"]:
            lines.append(f"  contrast to the road [road-texture sigma]: quartiles "
                         f"{c['quartiles']}, {c['share_below_1']:.0%} below 1, "
                         f"{c['share_below_2']:.0%} below 2 (n = {c['n']})")
        if r["ambient"]:
            lines.append(f"  ambient light share {r['ambient'][0]}-{r['ambient'][1]} "
                         "(0.35 clear ... 0.75 overcast)")
    return "\n".join(lines)
