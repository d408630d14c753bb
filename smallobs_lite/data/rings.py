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
    "rings_from_scan_order",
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
    nearest = np.abs(src[None, :] - tgt[inside, None]).argmin(axis=1)
    idx = np.unique(nearest)
    if idx.size < tgt.size:
        kept = ", ".join(f"{v:.1f}" for v in src[idx])
        why = []
        if (~inside).any():
            why.append(f"the sensor covers {src[0]:.1f} to {src[-1]:.1f} deg, so the targets "
                       f"{', '.join(f'{v:g}' for v in tgt[~inside])} deg have no ring")
        shared = [t for t, r in zip(tgt[inside], nearest, strict=True)
                  if np.sum(nearest == r) > 1]
        if shared:
            why.append(f"the targets {', '.join(f'{v:g}' for v in shared)} deg share rings "
                       "(the sensor's rings are sparser there)")
        warnings.warn(f"rings_closest_to: {idx.size} of the {tgt.size} target rings kept "
                      f"(elevations {kept} deg): " + "; ".join(why), stacklevel=2)
    return idx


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


def rings_from_scan_order(points, turns_range=(8, 128), max_spread_deg: float = 0.35,
                          size_range: tuple = (0.4, 1.6)):
    """Laser rings of a cloud stored laser by laser (KITTI's HDL-64 ``.bin`` files, many
    drivers' unorganised exports), recovered from the order of the points.

    What the file order shows decides: each laser's points form one 360-degree sweep, so
    the azimuth unwrapped along the file turns once per laser, each row holds about as
    many points as the others, and a laser change is where the elevation jumps, found near
    each whole turn. A real unit's lasers do not start at the sensor's origin (an HDL-64E's
    sit about 20 cm above it), so a row's elevation seen from the origin climbs as its
    returns come nearer, by ``offset / range``: each row is fitted as ``e0 + c / r`` (e0
    the laser's own elevation, c its offset), and the rows are numbered by e0, 0 = lowest.

    Parameters
    ----------
    points : (N, >=3) array_like, x, y, z [m], in file order.
    turns_range : plausible numbers of lasers; outside it the cloud is not laser by laser.
    max_spread_deg : largest elevation spread within a row (median absolute deviation)
        left by that fit: a row that mixes lasers spreads by their spacing.
    size_range : every row holds this share of the median row's points (min, max).

    Returns
    -------
    (rings, reason): (N,) int64 ring ids, or None with the reason the order does not hold
    (e.g. a VLP-16 cloud stored firing by firing turns once in all).

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, 3) or more columns, got {P.shape}")
    if not np.all(np.isfinite(P[:, :3])):
        return None, "non-finite points (drop them first: the order counts every row)"
    n = len(P)
    if n < 100:
        return None, f"only {n} points"
    az = np.unwrap(np.arctan2(P[:, 1], P[:, 0]))
    total = float(az[-1] - az[0])
    turns = abs(total) / (2 * np.pi)
    K = int(round(turns))
    if not turns_range[0] <= K <= turns_range[1] or abs(turns - K) > 0.25:
        return None, (f"the azimuth turns {turns:.2f} times along the file: not stored laser "
                      "by laser")
    rel = (az - az[0]) * np.sign(total)
    rel = np.maximum.accumulate(rel)  # noise can step back a little; turns only grow
    el = elevation_deg(P)
    jump = np.abs(np.diff(el))
    per_turn = n / turns
    half = max(3, int(per_turn * 12.0 / 360.0))  # lasers start within +-12 deg of each other
    cuts = []
    for k in range(1, K):
        b = int(np.searchsorted(rel, 2 * np.pi * k))
        lo, hi = max(1, b - half), min(n - 1, b + half)
        if cuts and lo <= cuts[-1]:
            lo = cuts[-1] + 1
        if hi <= lo:
            return None, "laser changes too close together"
        cuts.append(lo + int(np.argmax(jump[lo - 1:hi - 1])))
    bounds = np.concatenate([[0], cuts, [n]])
    span = (rel[bounds[1:] - 1] - rel[bounds[:-1]]) / (2 * np.pi)
    if span.min() < 0.75 or span.max() > 1.25:
        return None, (f"a laser's sweep turns {span.min():.2f}-{span.max():.2f} times (a long "
                      "gap in its returns?): not one turn per laser")
    sizes = np.diff(bounds)
    rel_size = sizes / np.median(sizes)
    if rel_size.min() < size_range[0] or rel_size.max() > size_range[1]:
        return None, (f"the rows hold {rel_size.min():.2f}-{rel_size.max():.2f} times the "
                      "median row's points: not one laser per row")
    group = np.repeat(np.arange(K), sizes)
    inv_r = 1.0 / np.maximum(np.hypot(P[:, 0], P[:, 1]), 0.5)
    e0 = np.empty(K)
    spread = np.empty(K)
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        e0[i], spread[i] = _row_elevation(el[a:b], inv_r[a:b])
    if spread.max() > max_spread_deg:
        return None, (f"a row's elevations spread {spread.max():.2f} deg around the laser's "
                      f"own (more than {max_spread_deg}): not stored laser by laser")
    rank = np.empty(K, np.int64)
    rank[np.argsort(e0, kind="stable")] = np.arange(K)
    return rank[group], None


def _row_elevation(el: np.ndarray, inv_r: np.ndarray) -> tuple[float, float]:
    """A laser's own elevation [deg] from its row, ``el = e0 + c / r`` (least squares, then
    once more without the points farther than 3 deviations), and the deviation left
    (median absolute)."""
    A = np.column_stack([np.ones_like(inv_r), inv_r])
    keep = np.ones(len(el), bool)
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(A[keep], el[keep], rcond=None)
        res = el - A @ coef
        mad = float(np.median(np.abs(res[keep])))
        keep = np.abs(res) <= max(3 * 1.4826 * mad, 1e-3)
    return float(coef[0]), mad
