"""Gaussian confidence maps from projected LiDAR obstacle points (paper §III-B).

Each projected point is an *anchor*: the pixel that contains it gets confidence 1, and
confidence falls off as a Gaussian of ``sigma`` pixels around it. Overlapping Gaussians
combine by their **maximum** (the default: anchors stay exactly 1 and the falloff shape is
kept) or by a **clipped sum** (the authors' code: nearby anchors reinforce each other
up to 1). Each Gaussian is evaluated only in a +-3 sigma patch around its anchor, never
over the whole image.

Explained in ``notebooks/03_confidence_maps.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..data.camera import Calibration
from ..geometry import pixel_index, project
from ..params import ConfidenceParams, resolve

__all__ = ["confidence_map", "splat_gaussians", "gaussian_patch", "downscale_max"]

_PATCHES: dict[tuple[float, int], np.ndarray] = {}


def gaussian_patch(sigma: float, radius: int | None = None) -> np.ndarray:
    """(2r+1, 2r+1) float32 Gaussian with peak 1 at the centre (r = ceil(3 sigma))."""
    if not sigma > 0:
        raise ValueError(f"sigma: must be a positive number of pixels, got {sigma}")
    r = int(np.ceil(3 * sigma)) if radius is None else int(radius)
    key = (float(sigma), r)
    g = _PATCHES.get(key)
    if g is None:
        x = np.arange(-r, r + 1, dtype=np.float64)
        g1 = np.exp(-(x**2) / (2 * sigma**2))
        g = np.outer(g1, g1).astype(np.float32)
        _PATCHES[key] = g
    return g


def splat_gaussians(cols: np.ndarray, rows: np.ndarray, width: int, height: int,
                    params: ConfidenceParams | None = None, *,
                    values: np.ndarray | None = None, **overrides) -> np.ndarray:
    """Paint Gaussians of ``sigma`` px centred on integer pixels into an (H, W) map.

    Parameters
    ----------
    cols, rows : (K,) integer pixel coordinates of the anchors (outside ones are skipped).
    width, height : map size [px].
    params : :class:`~smallobs_lite.params.ConfidenceParams` (``sigma``, ``combine``:
        "max" or "sum" — sum is clipped to [0, 1] —, ``radius``); ``**overrides`` change
        fields (``splat_gaussians(c, r, W, H, sigma=7)``).
    values : optional (K,) peak values in [0, 1] (default 1).

    Returns
    -------
    (H, W) float32 in [0, 1].
    """
    prm = resolve(ConfidenceParams, params, overrides)
    sigma, combine, radius = prm.sigma, prm.combine, prm.radius
    out = np.zeros((height, width), np.float32)
    cols = np.asarray(cols, dtype=np.int64)
    rows = np.asarray(rows, dtype=np.int64)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    if values is None:
        vals = np.ones(int(inside.sum()), np.float32)
    else:
        vals = np.clip(np.nan_to_num(np.asarray(values, np.float32)[inside]), 0.0, 1.0)
    cols, rows = cols[inside], rows[inside]
    if cols.size == 0:
        return out
    g = gaussian_patch(sigma, radius)
    r = g.shape[0] // 2
    # Anchors sharing a pixel and a value paint the same patch: splat each once.
    key = (rows * width + cols) * 1024 + np.round(vals * 1000).astype(np.int64)
    _, first = np.unique(key, return_index=True)
    for c, rr, v in zip(cols[first].tolist(), rows[first].tolist(), vals[first].tolist(),
                        strict=True):
        r0, r1 = max(rr - r, 0), min(rr + r + 1, height)
        c0, c1 = max(c - r, 0), min(c + r + 1, width)
        patch = g[r0 - rr + r:r1 - rr + r, c0 - c + r:c1 - c + r]
        view = out[r0:r1, c0:c1]
        if combine == "max":
            np.maximum(view, patch * v if v != 1.0 else patch, out=view)
        else:
            view += patch * v
    if combine == "sum":
        np.clip(out, 0.0, 1.0, out=out)
    return out


def confidence_map(points_xyz, calib: Calibration, params: ConfidenceParams | None = None,
                   *, T_cam_lidar=None, **overrides) -> np.ndarray:
    """Confidence map of LiDAR obstacle points: 1 at each anchor pixel, Gaussian falloff.

    Parameters
    ----------
    points_xyz : (K, >=3) array_like
        LiDAR-frame obstacle points [m] (e.g. ``points[segments.mask]``).
    calib : Calibration (image size, K, default extrinsics).
    params : :class:`~smallobs_lite.params.ConfidenceParams`: ``sigma``, the Gaussian
        standard deviation [px] (paper: 5 and 7 px at 1280x720), ``combine`` ("max", the
        default, or "sum", clipped; see the module docstring) and ``radius``, the patch
        half-size [px] (default ceil(3 sigma)); ``**overrides`` change fields.
    T_cam_lidar : optional (4, 4) extrinsics overriding ``calib.T_cam_lidar``.

    Returns
    -------
    (H, W) float32 in [0, 1]. Points behind the camera, outside the image or not finite
    are ignored; with none left the map is all zeros (never NaN).

    Explained in ``notebooks/03_confidence_maps.ipynb``.
    """
    P = np.asarray(points_xyz, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points_xyz: expected shape (K, 3) or (K, 5), got {P.shape}")
    if P.shape[0] == 0:
        return np.zeros((calib.height, calib.width), np.float32)
    prm = resolve(ConfidenceParams, params, overrides)
    pr = project(P, calib, T_cam_lidar=T_cam_lidar)
    ij = pixel_index(pr.uv[pr.valid])
    return splat_gaussians(ij[:, 0], ij[:, 1], calib.width, calib.height, prm)


def downscale_max(cmap: np.ndarray, factor: int) -> np.ndarray:
    """Max-pool a map by an integer factor, so that one-pixel anchors survive (also used
    on label images, where it keeps small obstacles: class ids 0 < 1 < 2)."""
    a = np.asarray(cmap)
    if a.ndim != 2 or int(factor) != factor or factor < 1:
        raise ValueError(f"downscale_max: expected a 2-D map and a positive integer factor, "
                         f"got shape {a.shape} and factor {factor!r}")
    f = int(factor)
    h, w = (a.shape[0] // f) * f, (a.shape[1] // f) * f
    # Strided element-wise maxima, columns then rows: the same values as one
    # reshape(...).max(axis=(1, 3)), whose two strided reduction axes run 16x slower
    # (9 ms for a 1280x720 map, a quarter of building a training set).
    cols = a[:h, 0:w:f].copy()
    for k in range(1, f):
        np.maximum(cols, a[:h, k:w:f], out=cols)
    out = cols[0::f].copy()
    for k in range(1, f):
        np.maximum(out, cols[k::f], out=out)
    return out
