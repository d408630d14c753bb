"""Laser rings: the VLP-16 table, ring recovery from elevation, and ring sub-sampling.

A *ring* is one laser's 360-degree sweep. Ring ids follow elevation order, 0 = lowest
laser, as the ROS velodyne driver and the Small Obstacle Dataset store them; the laser
*id* (firing order) differs: :data:`VLP16_FIRING_ORDER_DEG` lists elevations by laser id.

Explained in ``notebooks/00_setup_check.ipynb`` and ``notebooks/08_your_own_data.ipynb``.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = [
    "VLP16_FIRING_ORDER_DEG",
    "VLP16_ELEVATIONS_DEG",
    "VLP16_LASER_TO_RING",
    "HDL64E_ELEVATIONS_DEG",
    "elevation_deg",
    "assign_rings",
    "keep_rings",
    "rings_closest_to",
    "azimuth_deg",
    "ring_profile",
]

#: Vertical angle [deg] of VLP-16 lasers 0..15 in firing order (VLP-16 manual).
VLP16_FIRING_ORDER_DEG = np.array(
    [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], dtype=np.float64
)
#: Vertical angle [deg] of rings 0..15 (elevation order): -15, -13, ..., +15.
VLP16_ELEVATIONS_DEG = np.sort(VLP16_FIRING_ORDER_DEG)
#: ``VLP16_LASER_TO_RING[laser_id]`` is that laser's ring id.
VLP16_LASER_TO_RING = np.searchsorted(VLP16_ELEVATIONS_DEG, VLP16_FIRING_ORDER_DEG)

#: Nominal HDL-64E (KITTI) elevations [deg], lowest first: 32 lower-block lasers
#: -24.33..-8.83 at ~1/2 deg, then 32 upper-block lasers -8.33..+2 at ~1/3 deg. Each unit's
#: own calibration differs by a few tenths of a degree, so rings assigned with this table
#: are approximate near the block boundary.
HDL64E_ELEVATIONS_DEG = np.concatenate(
    [np.linspace(-24.33, -8.83, 32), np.linspace(-8.33, 2.0, 32)]
)


def elevation_deg(points) -> np.ndarray:
    """Elevation angle of each point above the sensor's horizontal plane [deg].

    Parameters
    ----------
    points : (N, >=3) array_like, x, y, z [m] in the LiDAR frame.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, 3) or (N, 5), got {P.shape}")
    return np.degrees(np.arctan2(P[:, 2], np.hypot(P[:, 0], P[:, 1])))


def assign_rings(
    points, elevations_deg=None, max_error_deg: float | None = None, source: str = "assign_rings"
) -> np.ndarray:
    """Recover ring ids from point elevations by nearest table elevation.

    Parameters
    ----------
    points : (N, >=3) array_like
        x, y, z [m] in the LiDAR frame.
    elevations_deg : (R,) array_like, optional
        The sensor's laser elevations [deg], any order; ring ids are given in ascending
        elevation (0 = lowest). Default: the VLP-16 table.
    max_error_deg : float, optional
        When the median distance between point elevations and their nearest table entry
        exceeds this (default: a quarter of the smallest table spacing), the table
        probably does not belong to this sensor, and a warning says so.
    source : str
        Named in that warning (readers pass the file path).

    Returns
    -------
    (N,) int64 ring ids in ``0 .. R-1``.
    """
    table = np.sort(np.asarray(
        VLP16_ELEVATIONS_DEG if elevations_deg is None else elevations_deg, dtype=np.float64
    ).reshape(-1))
    if table.size == 0 or not np.all(np.isfinite(table)):
        raise ValueError("elevations_deg: must be a non-empty list of finite angles [deg]")
    if np.any(np.diff(table) <= 0):
        raise ValueError("elevations_deg: angles must be distinct")
    elev = elevation_deg(points)
    if elev.size == 0:
        return np.zeros(0, dtype=np.int64)
    # Nearest neighbour in a sorted table: compare with the midpoints between entries.
    mids = (table[1:] + table[:-1]) / 2.0
    ring = np.searchsorted(mids, elev).astype(np.int64)
    err = np.abs(elev - table[ring])
    spacing = np.min(np.diff(table)) if table.size > 1 else 2.0
    limit = spacing / 4.0 if max_error_deg is None else max_error_deg
    med = float(np.median(err))
    if med > limit:
        warnings.warn(
            f"{source}: median elevation error {med:.2f} deg exceeds {limit:.2f} deg; "
            "the elevation table probably does not match this sensor (pass elevations_deg)",
            stacklevel=2,
        )
    return ring


def rings_closest_to(sensor_elevations_deg, target_elevations_deg=None) -> np.ndarray:
    """Ring ids of a dense sensor whose elevations are nearest a sparser sensor's.

    Use it with :func:`keep_rings` to emulate a VLP-16 from 64-ring data. Each target
    elevation outside the dense sensor's field of view is left out.

    Returns
    -------
    (K,) int64 unique ring ids of the dense sensor (ascending elevation order).
    """
    src = np.sort(np.asarray(sensor_elevations_deg, dtype=np.float64).reshape(-1))
    tgt = np.asarray(
        VLP16_ELEVATIONS_DEG if target_elevations_deg is None else target_elevations_deg,
        dtype=np.float64,
    ).reshape(-1)
    spacing = np.median(np.diff(src)) if src.size > 1 else 1.0
    inside = (tgt >= src[0] - spacing) & (tgt <= src[-1] + spacing)
    idx = np.abs(src[None, :] - tgt[inside, None]).argmin(axis=1)
    return np.unique(idx)


def keep_rings(points, rings, renumber: bool = True) -> np.ndarray:
    """Keep only the points of the given rings (e.g. to emulate a 16-ring sensor).

    Parameters
    ----------
    points : (N, 5) array_like, x, y, z, intensity, ring.
    rings : iterable of int, the ring ids to keep.
    renumber : bool
        Renumber the kept rings 0..K-1 in ascending order of their old ids, so the
        result looks like a K-ring sensor's scan.

    Returns
    -------
    (M, 5) float32.
    """
    P = np.asarray(points, dtype=np.float32)
    if P.ndim != 2 or P.shape[1] != 5:
        raise ValueError(f"points: expected shape (N, 5), got {P.shape}")
    keep = np.unique(np.asarray(list(rings), dtype=np.int64))
    if keep.size == 0:
        raise ValueError("rings: give at least one ring id to keep")
    ring = P[:, 4].astype(np.int64)
    mask = np.isin(ring, keep)
    out = P[mask].copy()
    if renumber:
        out[:, 4] = np.searchsorted(keep, ring[mask]).astype(np.float32)
    return out


def azimuth_deg(points) -> np.ndarray:
    """Azimuth of each point, ``atan2(y, x)`` in degrees in [-180, 180) (0 = forward,
    positive to the left)."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, 3) or (N, 5), got {P.shape}")
    return np.degrees(np.arctan2(P[:, 1], P[:, 0]))


def ring_profile(points, ring: int, azimuth_range_deg=None):
    """One ring's points in azimuth order: the range profile the breakpoint detector reads.

    Parameters
    ----------
    points : (N, 5) array_like, x, y, z, intensity, ring.
    ring : ring id (0 = lowest laser).
    azimuth_range_deg : (lo, hi), optional: keep azimuths in [lo, hi] degrees.

    Returns
    -------
    index : (M,) int64 rows of ``points``, sorted by increasing azimuth.
    azimuth : (M,) float64 [deg].
    range : (M,) float64 distance from the sensor [m].

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    P = np.asarray(points)
    if P.ndim != 2 or P.shape[1] != 5:
        raise ValueError(f"points: expected shape (N, 5), got {P.shape}")
    idx = np.nonzero(P[:, 4] == ring)[0]
    az = azimuth_deg(P[idx])
    if azimuth_range_deg is not None:
        lo, hi = azimuth_range_deg
        keep = (az >= lo) & (az <= hi)
        idx, az = idx[keep], az[keep]
    order = np.argsort(az, kind="stable")
    idx, az = idx[order], az[order]
    rng = np.linalg.norm(np.asarray(P[idx, :3], dtype=np.float64), axis=1)
    return idx, az, rng
