"""The road-edge cue of the extrinsics refinement: where the LiDAR's road ends on each ring,
and where the label image's road ends.

Obstacles on the road ahead sit near the image's vertical centre line, so a roll about the
optical axis (and a shift along it) barely moves them: the paper's obstacle loss cannot fix
those directions (chapter 05, the observability analysis). The road's two edges run from
the bottom corners of the image towards the horizon, far from the centre line and at an
angle, so a roll moves them by several pixels. The cue:

* **LiDAR side (no labels):** on each ring, the two ends of the road estimate of the
  breakpoint stage (:attr:`smallobs_lite.pipeline.FrameResult.road`: curb breakpoints or
  the widest asphalt run) — the midpoint between the last road return and the first
  return beyond it, i.e. where the scan line leaves the road;
* **image side (the annotation):** the boundary between road (label >= 1, obstacles on
  the road included) and off-road (label 0), and its distance transform;
* the term: a robust mean (by default ``edge_scale * d / (d + edge_scale)``, linear near
  the boundary and saturating at ``edge_scale`` px) of the distance ``d`` of each
  projected edge point to that boundary, so that a road end that is not a road edge (an
  occluding car, a ring cut by the sector limit) costs a constant and pulls almost
  nothing, while a true edge resists a shift of one pixel as strongly as an obstacle
  point pulls (:data:`smallobs_lite.extrinsics.loss.ROBUST`).

A point on an edge can slide along it at no cost: each edge point measures one direction,
the boundary's normal (kept per point for :func:`smallobs_lite.extrinsics.observability`).

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["road_boundary", "edge_points", "boundary_normals"]


def road_boundary(label: np.ndarray) -> np.ndarray:
    """Pixels on either side of the road / off-road transition of a label image.

    Parameters
    ----------
    label : (H, W) int label image (0 off-road, 1 road, 2 small obstacle).

    Returns
    -------
    (H, W) bool: road pixels (label >= 1) with an off-road 8-neighbour and off-road pixels
    with a road 8-neighbour — a line two pixels thick centred on the transition, so that a
    point projected exactly on it is 0 px away. The image border is not a road edge and is
    left out.
    """
    import cv2

    lab = np.asarray(label)
    if lab.ndim != 2:
        raise ValueError(f"label: expected an (H, W) label image, got shape {lab.shape}")
    road = (lab >= 1).astype(np.uint8)
    k = np.ones((3, 3), np.uint8)
    # A road pixel next to off-road, or off-road next to road: the 3x3 max of each class.
    b = ((road & cv2.dilate(1 - road, k)) | ((1 - road) & cv2.dilate(road, k))).astype(bool)
    b[0, :] = b[-1, :] = False
    b[:, 0] = b[:, -1] = False
    return b


def edge_points(result, points=None, max_gap_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Where each ring's road estimate ends, from one frame's LiDAR stage.

    Parameters
    ----------
    result : a :class:`smallobs_lite.pipeline.FrameResult` (its ``scan`` and ``road``).
    points : (N, >=3) the frame's points [m, LiDAR frame] (default: ``result.points``).
    max_gap_m : the last road return and the return beyond it must be closer than this
        [m]; a larger gap (a dropout, a far background) leaves that end out.

    Returns
    -------
    (M, 3) float64 edge points [m, LiDAR frame] and (M,) int64 their rings. Per ring at
    most two: the road run's left end (largest azimuth) and right end, each the midpoint
    between the last road return and the first non-road return beyond it, among the
    returns ahead (|azimuth| < 90 deg). An end whose neighbour is road too (the run was
    cut by the sector) is not an edge and is left out.
    """
    rs, road = result.scan, result.road
    if rs is None or road is None:
        raise ValueError("edge_points: the frame result has no scan or no road estimate "
                         "(a mask-only detector, or LidarParams.road = 'none')")
    P = np.asarray(result.points if points is None else points, np.float64)[:, :3]
    road = np.asarray(road, bool)
    out, rings = [], []
    half_pi = np.pi / 2
    for r in range(rs.ring_ids.size):  # 16 rings: a loop over rings, not points
        s, e = int(rs.start[r]), int(rs.end[r])
        idx, az = rs.index[s:e], rs.azimuth[s:e]
        on = road[idx] & (np.abs(az) < half_pi)
        if on.sum() < 2:
            continue
        pos = np.flatnonzero(on)
        for j, step in ((pos.max(), 1), (pos.min(), -1)):
            jn = j + step
            if not 0 <= jn < idx.size or road[idx[jn]]:
                continue
            a, b = P[idx[j]], P[idx[jn]]
            if np.linalg.norm(a - b) > max_gap_m:
                continue
            out.append(0.5 * (a + b))
            rings.append(int(rs.ring_ids[r]))
    return (np.array(out, np.float64).reshape(-1, 3), np.array(rings, np.int64))


def boundary_normals(label: np.ndarray, boundary: np.ndarray, uv: np.ndarray,
                     smooth_px: float = 2.0, margin: int = 64) -> np.ndarray:
    """(M, 2) unit normals of the road boundary nearest to each pixel position ``uv``
    (M, 2) [px]: the gradient of the smoothed road indicator there (pointing into the
    road). The direction along which an edge point is measured. Computed within the
    points' box grown by ``margin`` px (a boundary farther out is not searched)."""
    from scipy.ndimage import distance_transform_edt, gaussian_filter

    lab, bnd = np.asarray(label), np.asarray(boundary, bool)
    H, W = bnd.shape
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    u = np.clip(np.round(uv[:, 0]).astype(np.int64), 0, W - 1)
    v = np.clip(np.round(uv[:, 1]).astype(np.int64), 0, H - 1)
    if not len(u):
        return np.zeros((0, 2))
    x0, x1 = max(u.min() - margin, 0), min(u.max() + margin, W - 1)
    y0, y1 = max(v.min() - margin, 0), min(v.max() + margin, H - 1)
    b = bnd[y0:y1 + 1, x0:x1 + 1]
    if not b.any():
        return np.zeros((len(u), 2))
    road = gaussian_filter((lab[y0:y1 + 1, x0:x1 + 1] >= 1).astype(np.float32), smooth_px)
    gy, gx = np.gradient(road)
    _, (iy, ix) = distance_transform_edt(~b, return_indices=True)
    ny, nx = iy[v - y0, u - x0], ix[v - y0, u - x0]
    n = np.stack([gx[ny, nx], gy[ny, nx]], 1).astype(np.float64)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(norm > 1e-9, n / np.maximum(norm, 1e-12), 0.0)
