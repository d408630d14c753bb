"""Small-obstacle segments: a breakpoint with G < 0 followed by the next one with G > 0 on
the road, spread below 2 deg (paper §III-B).

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import LidarParams, resolve
from .breakpoints import RingScan, scan_for, scan_heights

__all__ = ["Segments", "obstacle_segments", "mask_segments", "small_segment_positions"]


@dataclass
class Segments:
    """Small-obstacle segments of one scan.

    Attributes
    ----------
    ring, first, last : (S,) int64
        Ring id and the rows of ``points`` of the segment's first point (breakpoint A)
        and last point (the return before breakpoint B).
    span_deg : (S,) float64
        Azimuth spread between breakpoints A and B [deg].
    mean_range : (S,) float64 [m]; n_points : (S,) int64.
    mask : (N,) bool
        Points inside kept segments (the obstacle points).
    G : (N,) int8
        Breakpoint signs of every point.
    road : (N,) bool
        The road estimate used.
    """

    ring: np.ndarray
    first: np.ndarray
    last: np.ndarray
    span_deg: np.ndarray
    mean_range: np.ndarray
    n_points: np.ndarray
    mask: np.ndarray
    G: np.ndarray
    road: np.ndarray

    def __len__(self) -> int:
        return int(self.ring.size)


def _pairs(rs: RingScan, use: np.ndarray):
    """Consecutive breakpoints (A, B) of each ring among positions where ``use``, circular.

    Returns positions A, B (int64) and the azimuth spread from A to B [rad].
    """
    bp = np.nonzero((rs.G != 0) & use)[0]
    if bp.size == 0:
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0)
    r = rs.ring[bp]
    nxt = np.concatenate([bp[1:], [-1]])
    change = r[1:] != r[:-1]
    last_of_ring = np.concatenate([change, [True]])
    # The last breakpoint of a ring pairs with the ring's first one (360-degree wrap).
    first_idx = np.flatnonzero(np.concatenate([[True], change]))
    ring_first = np.repeat(bp[first_idx], np.diff(np.append(first_idx, bp.size)))
    B = np.where(last_of_ring, ring_first, nxt)
    A = bp
    spread = np.mod(rs.azimuth[B] - rs.azimuth[A], 2 * np.pi)
    return A, B, spread


def small_segment_positions(rs: RingScan, use: np.ndarray, max_span: float,
                            max_width: float | None = None):
    """The paper's segment rule on a ring scan: consecutive breakpoints A (G < 0) then B
    (G > 0) among the positions where ``use``, spread less than ``max_span`` [rad] -- or,
    with ``max_width`` [m], narrower than that at the range of A (chord 2 r sin(spread /
    2)). Returns positions A, B (int64) and their spreads [rad]; the segment's returns are
    A .. B-1 (:func:`_interval_mask`). The curb search of the road estimate uses it too.
    """
    A, B, spread = _pairs(rs, use)
    small = spread < max_span
    if max_width is not None and A.size:
        small |= 2 * rs.range[A] * np.sin(np.minimum(spread, np.pi) / 2) < max_width
    keep = (rs.G[A] < 0) & (rs.G[B] > 0) & small & (A != B)
    return A[keep], B[keep], spread[keep]


def _interval_mask(rs: RingScan, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Positions from A (inclusive) to B (exclusive) within each ring, wrap-aware."""
    m = rs.index.size
    diff = np.zeros(m + 1, dtype=np.int64)
    wrap = B < A
    # Non-wrapping: [A, B). Wrapping: [A, ring end) and [ring start, B).
    np.add.at(diff, A[~wrap], 1)
    np.add.at(diff, B[~wrap], -1)
    if wrap.any():
        r = np.searchsorted(rs.ring_ids, rs.ring[A[wrap]])
        np.add.at(diff, A[wrap], 1)
        np.add.at(diff, rs.end[r], -1)
        np.add.at(diff, rs.start[r], 1)
        np.add.at(diff, B[wrap], -1)
    # Intervals never overlap (consecutive breakpoints), so an int8 running sum is exact.
    return np.cumsum(diff[:-1].astype(np.int8), dtype=np.int8) > 0


def _segment_sums(values: np.ndarray, A, B, ring_start, L_ring) -> np.ndarray:
    """Sum of ``values`` over positions A..B-1 of each segment (wrapping ones go to the
    ring's end, then on from its start)."""
    wrap = B <= A
    out = np.zeros(A.size)
    if (~wrap).any():
        # Segments are disjoint and in position order: one reduceat over (A, B) pairs.
        bounds = np.column_stack([A[~wrap], B[~wrap]]).ravel()
        out[~wrap] = np.add.reduceat(values, bounds)[::2]
    for k in np.flatnonzero(wrap):  # at most one per ring
        out[k] = values[A[k]:ring_start[k] + L_ring[k]].sum() + \
            values[ring_start[k]:B[k]].sum()
    return out


def obstacle_segments(points, params: LidarParams | None = None, *, road, plane,
                      rs: RingScan | None = None, **overrides) -> Segments:
    """Small-obstacle segments: G(A) < 0 then G(B) > 0 on the road, spread < max_span_deg.

    Parameters
    ----------
    points : (N, 5) array_like.
    params : :class:`~smallobs_lite.params.LidarParams` (the paper's values by default);
        ``**overrides`` change fields, e.g. ``obstacle_segments(points, road=road,
        plane=plane, d_th=0.2)``. Used here beyond the breakpoints (:func:`ring_scan`):

        * ``max_span_deg`` — the paper's 2 deg rule;
        * ``max_range`` — segments farther than this [m] are dropped (the course evaluates
          obstacles up to 60 m; beyond, the near-horizontal rings graze distant walls and
          poles). Breakpoints above the sensor's horizon (elevation >= 0) never count:
          those rays cannot reach a level road;
        * ``max_height`` — a *small* obstacle stands at most this high [m]: breakpoints
          higher above the ground plane (parked cars, walls, the upper part of poles) do
          not count. None disables the gate (the paper relies on road isolation alone).
    road : (N,) bool the road (:func:`~smallobs_lite.lidar.road.road_mask`, or your own).
    plane : the ground plane ``(a, b, c, d)`` of the height gate, or None (refused or not
        fitted: no gate).
    rs : a precomputed ring scan (made with the same parameters, else refused).

    :func:`~smallobs_lite.pipeline.run_frame` composes the stages (ring scan, ground plane,
    road, segments): ``run_frame(points).segments`` is this with the road and plane it
    estimates.

    Returns
    -------
    Segments. An empty scan, a scan without breakpoints or without road gives zero
    segments and an all-False mask.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    P = np.asarray(points)
    prm = resolve(LidarParams, params, overrides)
    rs = scan_for(P, prm, rs)
    on_road = np.array(road)  # Segments keeps its own copy
    if on_road.shape != (rs.n_points,) or on_road.dtype != bool:
        raise ValueError(f"road: expected a bool mask of shape ({rs.n_points},), got "
                         f"{on_road.dtype} {on_road.shape}")
    if plane is not None and np.shape(plane) != (4,):
        raise ValueError(f"plane: expected (a, b, c, d) or None, got shape {np.shape(plane)}")
    use = (on_road & (P[:, 2] < 0)).take(rs.index)
    use &= rs.range <= prm.max_range
    if prm.max_height is not None and plane is not None:
        use &= scan_heights(P, rs, plane) <= prm.max_height
    A, B, spread = small_segment_positions(rs, use, np.radians(prm.max_span_deg),
                                            prm.max_width_m)
    G = np.zeros(rs.n_points, np.int8)
    G[rs.index] = rs.G
    mask_pos = _interval_mask(rs, A, B) if A.size else np.zeros(rs.index.size, bool)
    mask = np.zeros(rs.n_points, bool)
    mask[rs.index] = mask_pos
    # Per-segment statistics from prefix sums over positions (wrap-aware lengths).
    L_ring = (rs.end - rs.start)[np.searchsorted(rs.ring_ids, rs.ring[A])] if A.size else A
    count = np.mod(B - A, np.maximum(L_ring, 1)) if A.size else A
    ring_start = rs.start[np.searchsorted(rs.ring_ids, rs.ring[A])] if A.size else A
    last_pos = np.where(B == ring_start, B + L_ring - 1, B - 1) if A.size else A
    mean_range = _segment_sums(rs.range, A, B, ring_start, L_ring) / np.maximum(count, 1) \
        if A.size else np.zeros(0)
    return Segments(ring=rs.ring[A], first=rs.index[A], last=rs.index[last_pos],
                    span_deg=np.degrees(spread), mean_range=mean_range,
                    n_points=count.astype(np.int64), mask=mask, G=G, road=on_road)


def mask_segments(points, mask, params: LidarParams | None = None, *,
                  rs: RingScan | None = None, **overrides) -> Segments:
    """The segments of an obstacle mask (a mask-only detector's, e.g. RANSAC or Conv-1D):
    on each ring, every run of flagged returns consecutive in azimuth is one segment.

    Temporal propagation places its ROIs at segment ends (:func:`~smallobs_lite.maps.
    temporal.lidar_rois`); this gives a detector that returns only a mask those ends, so
    that every temporal kind runs with every detector. On the geometric detector's own
    mask it gives its segments back, except that two segments which touch become one and
    a run across a ring's seam (its first and last azimuths) stays two. Flagged points
    the ring scan leaves out (non-finite) stay in ``mask`` but in no segment.

    Parameters
    ----------
    points : (N, 5) array_like; mask : (N,) bool the obstacle points.
    params, rs, ``**overrides`` : as in :func:`obstacle_segments` (the ring scan orders
        each ring by azimuth).

    Returns
    -------
    Segments, with ``span_deg`` from the first to the last flagged return (no breakpoints
    bound them), ``mask`` the mask given and ``road`` all True (the detector applied its
    own road, if any).
    """
    P = np.asarray(points)
    prm = resolve(LidarParams, params, overrides)
    rs = scan_for(P, prm, rs)
    m = np.asarray(mask)
    if m.shape != (rs.n_points,) or m.dtype != bool:
        raise ValueError(f"mask: expected a bool mask of shape ({rs.n_points},), got "
                         f"{m.dtype} {m.shape}")
    on = m[rs.index]
    ring_of = rs.ring_of
    same = ring_of[1:] == ring_of[:-1]
    begins, ends = on.copy(), on.copy()
    begins[1:] &= ~(on[:-1] & same)
    ends[:-1] &= ~(on[1:] & same)
    A, L = np.flatnonzero(begins), np.flatnonzero(ends)
    csum = np.concatenate([[0.0], np.cumsum(rs.range)])
    count = L - A + 1
    G = np.zeros(rs.n_points, np.int8)
    G[rs.index] = rs.G
    return Segments(ring=rs.ring[A], first=rs.index[A], last=rs.index[L],
                    span_deg=np.degrees(rs.azimuth[L] - rs.azimuth[A]),
                    mean_range=(csum[L + 1] - csum[A]) / count,
                    n_points=count.astype(np.int64), mask=m.copy(), G=G,
                    road=np.ones(rs.n_points, bool))
