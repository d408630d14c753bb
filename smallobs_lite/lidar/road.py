"""Isolating the road ahead from the LiDAR alone: ground plane, curbs, dark asphalt.

The paper keeps only breakpoints on the road (between the curbs, §III-B). Three label-free
estimates are offered (``LidarParams.road``), plus an oracle for teaching and "none"; each
is one function and one entry of the table :data:`ROAD_METHODS` (name -> function, whether
it needs the ground plane).

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# At import, not on first use: numpy loads numpy.random lazily (about 11 ms), which would
# otherwise land in the first frame's plane timing (`frame` reports that frame's stages).
from numpy.random import default_rng

from ..params import ROAD_METHODS, LidarParams, resolve
from .breakpoints import RingScan, scan_for, scan_heights
from .segments import small_segment_positions

__all__ = ["ROAD_METHODS", "RoadMethod", "register_road_method", "plane_needed", "isolate_road",
           "RANSAC_SUBSAMPLE", "fit_plane_ransac", "plane_tilt_deg", "check_ground_plane",
           "ground_plane", "plane_candidates", "MIN_PLANE_POINTS", "road_mask"]


def _curb_bounds(rs: RingScan, height: np.ndarray | None, max_span: float,
                 max_azimuth: float, curb_height: tuple):
    """Per ring, the azimuth interval of the road ahead bounded by curb breakpoints.

    Going left from straight ahead (increasing azimuth) the curb is the first breakpoint
    with G = -1 (the sidewalk comes closer) that does not open a small segment and whose
    return lies at curb height above the ground plane; going right it is the first G = +1
    (back down from the sidewalk, in azimuth order) that does not close a small segment and
    whose previous return is at curb height. ``height``: (n,) height of each scan position
    above the ground plane [m] (None without a plane). Returns (R,) left and right bounds
    [rad] and whether both were found.
    """
    every = np.ones(rs.index.size, bool)
    A, B, _ = small_segment_positions(rs, every, max_span)
    in_small = np.zeros(rs.index.size, bool)
    in_small[A] = True
    in_small[B] = True
    R = rs.ring_ids.size
    left = np.full(R, max_azimuth)
    right = np.full(R, -max_azimuth)
    found = np.zeros(R, bool)
    if height is None:
        return left, right, found
    at_curb = (height >= curb_height[0]) & (height <= curb_height[1])
    az, G = rs.azimuth, rs.G
    # All rings at once: positions are grouped by ring, so "the previous return" is the
    # previous position, wrapping to the ring's last one at its first.
    ring_of = rs.ring_of
    prev = rs.prev
    c_prev = at_curb[prev] if prev.size else at_curb
    lc = np.flatnonzero((G < 0) & ~in_small & at_curb & (az > 0) & (az < max_azimuth))
    rc = np.flatnonzero((G > 0) & ~in_small & c_prev & (az < 0) & (az > -max_azimuth))
    np.minimum.at(left, ring_of[lc], az[lc])
    np.maximum.at(right, ring_of[rc], az[rc])
    found = (np.bincount(ring_of[lc], minlength=R) > 0) & (
        np.bincount(ring_of[rc], minlength=R) > 0)
    return left, right, found


#: Points scored per RANSAC hypothesis (an evenly strided subsample of the candidates): the
#: best of 200 planes is found on 2,048 points as reliably as on all, at a tenth the cost.
RANSAC_SUBSAMPLE = 2048
#: Bytes of residuals scored at a time (:func:`fit_plane_ransac`), where 32 rows fit in
#: them; a block holds at least 32 rows (512 KB for the usual 2,048 subsample points).
_SCORE_BLOCK_BYTES = 256 * 1024


def _score_blocks(hypotheses: int, points: int) -> list[tuple[int, int]]:
    """Row spans [a, b) of the RANSAC residual product, scored one after another.

    Every span holds a multiple of 32 rows, or the remainder, which is a single row only
    when there is one hypothesis in all: a one-row product is a matrix-vector product to
    BLAS, summed in another order, and 32 rows is a whole number of the row blocks of
    every OpenBLAS double kernel tried. The residuals are then bit for bit those of the
    one product of all rows (checked on random shapes with OpenBLAS' Haswell, Sandy
    Bridge, Nehalem, Prescott and other kernels on an AVX2 machine; AVX-512 kernels not
    tried; see tests/test_recordings.py)."""
    rows = max(32, _SCORE_BLOCK_BYTES // (8 * max(points, 1)) // 32 * 32)
    edges = list(range(0, hypotheses, rows)) + [hypotheses]
    if len(edges) > 2 and edges[-1] - edges[-2] == 1:
        del edges[-2]
    return list(zip(edges[:-1], edges[1:], strict=True))


def fit_plane_ransac(xyz: np.ndarray, distance: float, iterations: int, seed: int = 0,
                     max_tilt_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic RANSAC plane: the same input gives the same plane on every call, in
    every thread and every process.

    Hypotheses are point triples drawn from a seeded numpy generator (no threads, so no
    race decides the winner, unlike Open3D's parallel ``segment_plane``); each is scored
    by its inliers within ``distance`` [m] among an evenly strided subsample; the winner
    (the first of the best, ties broken by order) is refitted by least squares to all its
    inliers: the normal is the eigenvector of the smallest eigenvalue of their 3 x 3
    scatter matrix (the plane the SVD of the centred points gives, to ~1e-13, at a fifth
    of the cost).

    Parameters
    ----------
    xyz : (M, 3) float64 candidate points [m]; distance : inlier distance [m];
    iterations : hypotheses; seed : seed of the triples.
    max_tilt_deg : hypotheses whose normal leans further from +z are rejected (None: any
        orientation).

    Returns
    -------
    plane (4,) ``(a, b, c, d)`` with a unit normal pointing up (c >= 0), and the (M,) bool
    inliers of the refitted plane.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    m = len(xyz)
    if m < 3:
        raise ValueError(f"xyz: a plane needs at least 3 points, got {m}")
    rng = default_rng(seed)
    tri = rng.integers(0, m, (int(iterations), 3))
    # np.take / np.compress along rows: the same rows as xyz[idx] / xyz[mask], 3-6x faster.
    p0, p1, p2 = (np.take(xyz, tri[:, k], axis=0) for k in range(3))
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n = n[ok] / norm[ok, None]
    p0 = p0[ok]
    if max_tilt_deg is not None:
        upright = np.abs(n[:, 2]) >= np.cos(np.radians(max_tilt_deg))
        n, p0 = n[upright], p0[upright]
    d = -np.einsum("ij,ij->i", n, p0)
    if len(n) == 0:  # every triple degenerate (collinear) or too steep
        raise ValueError("xyz: no plane hypothesis (points collinear, or every plane steeper "
                         f"than max_tilt_deg={max_tilt_deg})")
    sub = xyz[:: max(1, m // RANSAC_SUBSAMPLE)]
    # Residuals of the hypotheses (rows) at every subsample point (columns) by products,
    # in homogeneous coordinates (x, y, z, 1) . (n, d), taken in place: each pass over a
    # (hypotheses x subsample) array costs more than its arithmetic. In blocks of rows
    # (_score_blocks): the whole array (3.3 MB for 200 x 2,048) was fresh memory on a
    # process's first two frames, and its page faults were most of their plane time; a
    # block's few hundred KB is reused from the allocator's heap.
    hom = np.empty((4, len(sub)))
    hom[:3] = sub.T
    hom[3] = 1.0
    planes = np.column_stack([n, d])
    score = np.empty(len(planes), np.int64)
    spans = _score_blocks(len(planes), len(sub))
    block = np.empty((max(b - a for a, b in spans), len(sub)))
    for a, b in spans:
        resid = block[:b - a]
        np.matmul(planes[a:b], hom, out=resid)
        score[a:b] = _count_per_row(np.abs(resid, out=resid) < distance)
    best = int(np.argmax(score))
    inl = np.abs(xyz @ n[best] + d[best]) < distance
    if inl.sum() >= 3:
        normal, c = _least_squares_normal(np.compress(inl, xyz, axis=0))
        # Three products summed in this order, not a BLAS dot (whose order is its kernel's).
        plane = np.append(normal, -(normal[0] * c[0] + normal[1] * c[1] + normal[2] * c[2]))
        inl = np.abs(xyz @ plane[:3] + plane[3]) < distance
    else:
        plane = np.append(n[best], d[best])
    return (-plane if plane[2] < 0 else plane), inl


def _count_per_row(flags: np.ndarray) -> np.ndarray:
    """(H,) int64 True count of each row of an (H, M) bool array. Packed to bits and
    popcounted where numpy has ``bitwise_count`` (2.0+): half the time of
    ``count_nonzero(axis=1)``, which sums the bools as integers."""
    if not hasattr(np, "bitwise_count"):
        return np.count_nonzero(flags, axis=1)
    return np.add.reduce(np.bitwise_count(np.packbits(flags, axis=1)), axis=1, dtype=np.int64)


def _least_squares_normal(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal and centroid of the least-squares plane through (K, 3) points: the
    eigenvector of the smallest eigenvalue of their scatter matrix.

    Every sum is numpy's pairwise sum over a contiguous row of a (3, K) copy, in a fixed
    order; a BLAS product (``D @ D.T``) sums in its kernel's order, which differs between
    CPUs, and gave planes that differ in their last bits under narrowed dispatch. The 3 x 3
    eigenproblem is LAPACK's: its planes were found to repeat bit for bit there
    (``tests/test_recordings.py``), which is a check, not a guarantee for every CPU."""
    D = np.ascontiguousarray(pts.T)
    c = np.add.reduce(D, axis=1) / D.shape[1]
    D -= c[:, None]
    S = np.empty((3, 3))
    for i in range(3):
        for j in range(i, 3):
            S[i, j] = S[j, i] = np.add.reduce(D[i] * D[j])
    _, vecs = np.linalg.eigh(S)  # ascending eigenvalues
    return vecs[:, 0], c


def plane_tilt_deg(plane) -> float:
    """Angle between a plane's normal and the sensor's z axis [deg]."""
    return float(np.degrees(np.arccos(min(1.0, abs(float(plane[2]))))))


def check_ground_plane(plane, params: LidarParams) -> list[str]:
    """What is implausible about a ground plane: its tilt and the sensor's height above it
    (``d``, the sensor being at the origin) against ``params``. Empty when it looks like
    the ground."""
    if plane is None:
        return [f"no ground plane: fewer than {MIN_PLANE_POINTS} points below the sensor within "
                f"{params.plane_radius:g} m (a scan in the wrong units or frame?)"]
    out = []
    tilt, height = plane_tilt_deg(plane), float(plane[3])
    if tilt > params.plane_max_tilt_deg:
        out.append(f"ground plane tilted {tilt:.1f} deg from the sensor's z axis (more than "
                   f"{params.plane_max_tilt_deg:g}): is z up in this scan?")
    lo, hi = params.sensor_height
    if not lo <= height <= hi:
        out.append(f"sensor {height:.2f} m above the fitted ground plane, outside the "
                   f"plausible {lo:g}-{hi:g} m (LidarParams.sensor_height): the surface the "
                   "sensor is mounted on, a wall or ceiling, or the wrong units?")
    return out


#: Fewer candidate points than this give no ground plane.
MIN_PLANE_POINTS = 50


def plane_candidates(points, params: LidarParams) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float64 coordinates and the (N,) mask of the points a ground plane is fitted
    to: finite, below the sensor, within ``params.plane_radius`` horizontally."""
    xyz = np.asarray(np.asarray(points)[:, :3], dtype=np.float64)
    x, y, z = xyz.T  # per column: np.all(..., axis=1) over 3-wide rows is 10x slower
    # A NaN or infinite x or y fails the radius test (its hypot is NaN or inf); z needs
    # its own test (z = -inf is below the sensor).
    near = (z < 0) & np.isfinite(z) & (np.hypot(x, y) < params.plane_radius)
    return xyz, near


def ground_plane(points, params: LidarParams | None = None, *, stacklevel: int = 2,
                 **overrides) -> np.ndarray | None:
    """RANSAC ground plane ``(a, b, c, d)``, unit normal pointing up, of the low points
    (below the sensor) within ``params.plane_radius`` metres, with inlier distance
    ``plane_distance`` and ``plane_iterations`` hypotheses (:func:`fit_plane_ransac`:
    deterministic, then refitted by least squares).

    Only near-horizontal hypotheses compete (``plane_max_tilt_deg``): a building face
    with many returns would otherwise win on a street (as it did on a real Pandar64
    frame). The result is then checked (:func:`check_ground_plane`: tilt and sensor
    height): an implausible plane is refused with a warning, and None is returned.

    Returns None when fewer than MIN_PLANE_POINTS (50) candidate points exist or the plane
    is refused; the stage then runs without the height gate and the plane-based road
    estimates find no road (``run_frame`` reports it in its diagnostics). Height above the
    ground of a point p is ``p @ (a, b, c) + d``. ``stacklevel``: where the refusal's
    warning points (2: the caller).

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    prm = resolve(LidarParams, params, overrides)
    xyz, near = plane_candidates(points, prm)
    if near.sum() < MIN_PLANE_POINTS:
        return None
    try:
        plane, _ = fit_plane_ransac(np.compress(near, xyz, axis=0), prm.plane_distance,
                                    prm.plane_iterations,
                                    max_tilt_deg=prm.plane_max_tilt_deg)
    except ValueError as exc:
        warnings.warn(f"ground_plane: {exc} -- refused, no plane used",
                      stacklevel=stacklevel)
        return None
    problems = check_ground_plane(plane, prm)
    if problems:
        warnings.warn("ground_plane: " + "; ".join(problems) + " -- refused, no plane used",
                      stacklevel=stacklevel)
        return None
    return plane


def _ground_mask(intensity: np.ndarray, rs: RingScan, max_span: float, max_azimuth: float,
                 distance: float, height: np.ndarray | None,
                 start: str = LidarParams.road_start):
    """LiDAR-only road estimate for roads without curbs: ground plane + dark asphalt.

    The RANSAC ground plane (:func:`ground_plane`) gives the ground (returns within
    ``distance`` [m] of it); its returns split by intensity (Otsu's threshold: asphalt reflects
    less than soil, grass or paint-free kerbs). Per ring the road is one run of asphalt,
    allowed to be interrupted by runs shorter than ``max_span`` (obstacles, lane markings,
    stains): with ``start="ahead"`` the run walked outwards from straight ahead, which
    loses the road where a ring meets it off the forward axis (a bend 30 m ahead); with
    ``start="widest"`` (default) the widest such run within ``max_azimuth``. The paper
    does not say how it isolates the road. On the course's training split (400 frames,
    ``python tests/bench/detector_recall.py``, recorded in ``results/detector_recall.md``)
    "widest" flags 0.54 / 0.74 / 0.54 / 0.66 / 0.44 of the hittable obstacles at 10-20 /
    20-30 / 30-40 / 40-50 / 50-60 m against 0.51 / 0.58 / 0.46 / 0.39 / 0.20 for "ahead"
    (the labels as road: 0.59 / 0.80 / 0.46 / 0.77 / 0.58), at the same point precision
    0.86. ``intensity``, ``height``: (n,) per
    scan position (``height`` above the plane [m], None without a plane). Returns
    per-position road flags.
    """
    on_road = np.zeros(rs.index.size, bool)
    if height is None:
        return on_road
    ground = np.abs(height) < distance
    if ground.sum() < MIN_PLANE_POINTS:
        return on_road
    th = _otsu(intensity[ground])
    asphalt = ground & (intensity <= th)
    az = rs.azimuth
    if start == "widest":
        return _widest_runs(asphalt & (np.abs(az) < max_azimuth), rs, max_span)
    for r in range(rs.ring_ids.size):
        s, e = rs.start[r], rs.end[r]
        a_r, ok = az[s:e], asphalt[s:e]
        fwd = np.abs(a_r) < max_azimuth
        if not ok[fwd].any():
            continue
        centre = int(np.argmin(np.abs(a_r)))
        lo = hi = centre
        # Walk outwards from straight ahead; stop at a non-asphalt run wider than max_span.
        for direction in (1, -1):
            k = centre
            run_start = None
            while 0 <= k + direction < e - s and abs(a_r[k + direction]) < max_azimuth:
                k += direction
                if ok[k]:
                    run_start = None
                    if direction > 0:
                        hi = k
                    else:
                        lo = k
                elif run_start is None:
                    run_start = a_r[k]
                elif abs(a_r[k] - run_start) > max_span:
                    break
        on_road[s + lo:s + hi + 1] = True
    return on_road


def _widest_runs(ok: np.ndarray, rs: RingScan, max_span: float) -> np.ndarray:
    """Per ring, the widest run (in azimuth) of ``ok`` positions with gaps of at most
    ``max_span`` [rad], the first on ties; (n,) flags of the positions it spans."""
    pos = np.flatnonzero(ok)
    out = np.zeros(rs.index.size, bool)
    if pos.size == 0:
        return out
    ring = rs.ring_of[pos]
    a = rs.azimuth[pos]
    new_run = np.ones(pos.size, bool)
    new_run[1:] = (ring[1:] != ring[:-1]) | (np.diff(a) > max_span)
    first = np.flatnonzero(new_run)
    last = np.append(first[1:], pos.size) - 1
    span = a[last] - a[first]
    run_ring = ring[first]
    # Per ring the widest run, the earliest among equals (runs are in azimuth order).
    order = np.lexsort((np.arange(first.size), -span, run_ring))
    lead = order[np.r_[True, run_ring[order][1:] != run_ring[order][:-1]]]
    edges = np.zeros(rs.index.size + 1, np.int64)
    np.add.at(edges, pos[first[lead]], 1)
    np.add.at(edges, pos[last[lead]] + 1, -1)
    return np.cumsum(edges[:-1]) > 0


def _otsu(values: np.ndarray, bins: int = 64) -> float:
    hist, edges = np.histogram(values, bins=bins)
    centres = (edges[:-1] + edges[1:]) / 2
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * centres)
    mu0 = m0 / np.maximum(w0, 1)
    mu1 = (m0[-1] - m0) / np.maximum(w1, 1)
    between = w0 * w1 * (mu0 - mu1) ** 2
    return float(centres[int(np.argmax(between))])


def _heights(P: np.ndarray, rs: RingScan, plane) -> np.ndarray | None:
    """(n,) height above ``plane`` of each scan position [m]; None without a plane."""
    return None if plane is None else scan_heights(P, rs, plane)


def _between_curbs(rs: RingScan, height, prm: LidarParams):
    """Per position, inside its ring's curb bounds; and per position, both curbs found."""
    left, right, found = _curb_bounds(rs, height, np.radians(prm.max_span_deg),
                                      np.radians(prm.max_azimuth_deg), prm.curb_height)
    r_of = np.searchsorted(rs.ring_ids, rs.ring)
    return (rs.azimuth >= right[r_of]) & (rs.azimuth <= left[r_of]), found[r_of]


def _ground_positions(P: np.ndarray, rs: RingScan, height, prm: LidarParams) -> np.ndarray:
    return _ground_mask(np.take(P[:, 3], rs.index).astype(np.float64), rs,
                        np.radians(prm.max_span_deg), np.radians(prm.max_azimuth_deg),
                        prm.plane_distance, height, prm.road_start)


def _on_positions(rs: RingScan, pos_road: np.ndarray) -> np.ndarray:
    out = np.zeros(rs.n_points, dtype=bool)
    out[rs.index] = pos_road
    return out


def road_curbs(P, prm: LidarParams, rs: RingScan, plane, label=None, calib=None):
    """``"curbs"``: ring by ring between the curb breakpoints left and right of the forward
    direction (the paper, where curbs exist); within +-``max_azimuth_deg`` when a curb is
    not found. A curb breakpoint must sit at ``curb_height`` above the ground plane, so
    that cars and poles are not taken for curbs."""
    between, _ = _between_curbs(rs, _heights(P, rs, plane), prm)
    return _on_positions(rs, between)


def road_ground(P, prm: LidarParams, rs: RingScan, plane, label=None, calib=None):
    """``"ground"``: LiDAR-only, for roads without curbs: the ground plane's dark asphalt
    returns (``_ground_mask``); uses no labels."""
    return _on_positions(rs, _ground_positions(P, rs, _heights(P, rs, plane), prm))


def road_auto(P, prm: LidarParams, rs: RingScan, plane, label=None, calib=None):
    """``"auto"`` (default): ``"ground"``, narrowed to the curbs on rings where both curbs
    are found."""
    height = _heights(P, rs, plane)  # shared by both estimates
    between, found = _between_curbs(rs, height, prm)
    return _on_positions(rs, _ground_positions(P, rs, height, prm) & (between | ~found))


def road_labels(P, prm: LidarParams, rs: RingScan, plane, label=None, calib=None):
    """``"labels"``: ORACLE, an upper bound for teaching only: points whose pixel in the
    ground-truth label image is annotated road or obstacle (``label >= 1``, as the authors'
    scripts select them). This is the leak of the authors' scripts; never use it for
    reported test figures."""
    from ..geometry import pixel_index, project

    out = np.zeros(len(P), dtype=bool)
    pr = project(P, calib)
    ij = pixel_index(pr.uv[pr.valid])
    lab = np.asarray(label)
    out[np.nonzero(pr.valid)[0]] = lab[ij[:, 1], ij[:, 0]] >= 1
    return out


def road_none(P, prm: LidarParams, rs: RingScan, plane, label=None, calib=None):
    """``"none"``: every point counts."""
    return np.ones(len(P), dtype=bool)


@dataclass(frozen=True)
class RoadMethod:
    """One road estimate of :data:`ROAD_METHODS`.

    Attributes
    ----------
    function : ``(points (N, 5), params LidarParams, rs RingScan, plane (4,) or None,
        label, calib) -> (N,) bool`` the road. ``plane`` is the frame's ground plane,
        None when it was refused or is not needed; ``label`` and ``calib`` are given only
        to a method that needs the label.
    needs_plane : :func:`~smallobs_lite.pipeline.run_frame` fits the ground plane first.
    needs_label : the ground-truth label image (an oracle: teaching only).
    """

    function: Callable
    needs_plane: bool
    needs_label: bool = False


def register_road_method(name: str, function: Callable, *, needs_plane: bool,
                         needs_label: bool = False) -> RoadMethod:
    """Add a road estimate to :data:`ROAD_METHODS`: ``LidarParams(road=name)`` then runs
    it in :func:`~smallobs_lite.pipeline.run_frame`, the :class:`Pipeline`, the widgets
    and the ablation. ``function``: see :class:`RoadMethod`. A name already taken is
    refused (remove it from the table first to replace it).

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"name: expected an identifier-like string, got {name!r}")
    if name in ROAD_METHODS:
        raise ValueError(f"name: road method {name!r} is already registered")
    if not callable(function):
        raise TypeError(f"function: expected a callable, got {type(function).__name__}")
    ROAD_METHODS[name] = method = RoadMethod(function, bool(needs_plane), bool(needs_label))
    return method


# The built-in methods, set (not registered) so that reloading this module replaces them.
ROAD_METHODS.update({
    "auto": RoadMethod(road_auto, needs_plane=True),
    "curbs": RoadMethod(road_curbs, needs_plane=True),
    "ground": RoadMethod(road_ground, needs_plane=True),
    "labels": RoadMethod(road_labels, needs_plane=False, needs_label=True),
    "none": RoadMethod(road_none, needs_plane=False),
})


def plane_needed(params: LidarParams) -> bool:
    """Whether the stage uses the ground plane: for the height gate (``max_height``) or
    for a road method that needs it."""
    return params.max_height is not None or ROAD_METHODS[params.road].needs_plane


def isolate_road(points, params: LidarParams | None = None, *, rs: RingScan | None = None,
                 label: np.ndarray | None = None, calib=None,
                 timings: dict | None = None) -> tuple[np.ndarray | None, np.ndarray]:
    """The road isolation stage as :func:`smallobs_lite.pipeline.run_frame` runs it: the
    ground plane where :func:`plane_needed` (None otherwise, or when refused), then
    :func:`road_mask` with it. What every detector that needs the road calls.

    Returns ``(plane, road)``: the (4,) plane or None, and the (N,) bool road mask.
    ``timings``, when given, receives ``plane`` and ``road`` [ms].

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    import time

    params = resolve(LidarParams, params, {})
    t0 = time.perf_counter()
    # stacklevel: a refused plane's warning names isolate_road's caller (run_frame)
    plane = ground_plane(points, params, stacklevel=3) if plane_needed(params) else None
    t1 = time.perf_counter()
    road = road_mask(points, params, rs=rs, plane=plane, label=label, calib=calib)
    if timings is not None:
        timings.update(plane=(t1 - t0) * 1e3, road=(time.perf_counter() - t1) * 1e3)
    return plane, road


def road_mask(points, params: LidarParams | None = None, *, plane, rs: RingScan | None = None,
              label: np.ndarray | None = None, calib=None, **overrides) -> np.ndarray:
    """Which points lie on the road ahead, by the method ``params.road``: an entry of
    :data:`ROAD_METHODS` (``"curbs"``, ``"ground"``, ``"auto"``, ``"labels"``, ``"none"``;
    each documented at its function, e.g. :func:`road_auto`).

    Parameters
    ----------
    points : (N, 5) array_like.
    params : :class:`~smallobs_lite.params.LidarParams`; ``**overrides`` change fields
        (``road_mask(points, plane=plane, road="curbs")``).
    plane : the frame's :func:`ground_plane` ``(a, b, c, d)``, or None (refused, or not
        needed: :func:`plane_needed`). Without it "ground" and "auto" find no road and
        "curbs" keeps +-``max_azimuth_deg`` of every ring.
    rs : a :func:`ring_scan` of ``points`` made with the same parameters (computed when
        omitted).
    label, calib : the ground-truth label image and calibration, for a method that needs
        the label (``road="labels"``) only.

    Returns
    -------
    (N,) bool.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    P = np.asarray(points)
    prm = resolve(LidarParams, params, overrides)
    method = ROAD_METHODS[prm.road]
    rs = scan_for(P, prm, rs)
    if method.needs_label:
        if label is None or calib is None:
            raise ValueError(f"road={prm.road!r} (oracle) needs the ground-truth label image "
                             "and calib")
    else:
        label = calib = None
    out = np.asarray(method.function(P, prm, rs, plane, label, calib))
    if out.shape != (rs.n_points,) or out.dtype != bool:
        raise ValueError(f"road method {prm.road!r}: expected a ({rs.n_points},) bool road "
                         f"mask, got {out.dtype} {out.shape}")
    return out
