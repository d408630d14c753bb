"""Breakpoints on each ring (paper §III-B, after Wijesoma et al. 2004).

Each ring is read in increasing azimuth (right to left, seen from above). From two
consecutive returns at ranges ``d_i, d_{i+1}`` the range of the next one, if all three lie
on one straight surface, is

    d_p = d_i d_{i+1} / (2 d_i cos(theta) - d_{i+1})

(1/d along a straight line is a sinusoid in the azimuth). A *breakpoint* is a return whose
measured range differs from the prediction by at least ``d_th``; its gradient sign is
``G = sign(d_{i+2} - d_p)``: -1 where the surface suddenly comes closer, +1 where it falls
back.

Choices this module makes where the paper is silent (each one stated in the docstrings):
gaps left by dropped returns, duplicate azimuths, the 360-degree wrap and the "echo" a
step leaves on the next prediction. Parameters: :class:`smallobs_lite.params.LidarParams`.

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import atan2_f32
from ..params import AZIMUTH_STEP_FALLBACK_DEG, AZIMUTH_STEP_MAX_DEG, LidarParams, resolve

__all__ = [
    "predict_range", "RingScan", "ring_scan", "scan_for", "scan_xyz", "scan_heights",
    "detect_breakpoints", "breakpoints_loop",
]


def predict_range(d_i, d_next, theta):
    """The paper's straight-line prediction of the next range (eq. 1).

    Parameters
    ----------
    d_i, d_next : array_like
        Ranges of two consecutive returns of one ring [m].
    theta : float or array_like
        Azimuth step between consecutive returns [rad].

    Returns
    -------
    ndarray of float64 [m]. Where ``2 d_i cos(theta) <= d_next`` the line through the two
    returns never meets the next ray: the prediction is ``+inf`` (any real return is then
    closer than predicted).

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    d_i = np.asarray(d_i, dtype=np.float64)
    d_next = np.asarray(d_next, dtype=np.float64)
    denom = 2.0 * d_i * np.cos(theta) - d_next
    with np.errstate(divide="ignore", invalid="ignore"):
        out = d_i * d_next / denom
    return np.where(denom > 0, out, np.inf)


@dataclass
class RingScan:
    """A scan reordered ring by ring in increasing azimuth, with breakpoint flags.

    Positions ``0..M-1`` index the sorted, de-duplicated valid points; ``index[k]`` is the
    row of ``points`` at position k. Ring r occupies positions ``start[r]:end[r]``.
    """

    index: np.ndarray  # (M,) int64 rows of the input points
    ring: np.ndarray  # (M,) int64
    azimuth: np.ndarray  # (M,) float64 [rad] in [-pi, pi)
    range: np.ndarray  # (M,) float64 [m]
    G: np.ndarray  # (M,) int8 gradient sign of the breakpoints, 0 elsewhere
    G_raw: np.ndarray  # (M,) int8 before echo suppression
    evaluated: np.ndarray  # (M,) bool: a prediction was made for this return
    ring_ids: np.ndarray  # (R,) ring ids present
    start: np.ndarray  # (R,) first position of each ring
    end: np.ndarray  # (R,) one past the last position
    theta: float  # azimuth step used [rad]
    n_points: int  # rows of the input
    key: tuple = ()  # LidarParams.scan_key() of the parameters used
    #: Per-position geometry the later stages share (:func:`scan_xyz`, :func:`scan_heights`),
    #: computed once per scan and points array.
    memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def ring_of(self) -> np.ndarray:
        """(M,) int64 the ring of each position, as an index into ``ring_ids``."""
        return np.repeat(np.arange(self.ring_ids.size), self.end - self.start)

    @property
    def prev(self) -> np.ndarray:
        """(M,) int64 position of the previous return in the ring (circular)."""
        prev = np.arange(-1, self.index.size - 1, dtype=np.int64)
        nonempty = self.end > self.start  # an empty ring has no first return to wrap
        prev[self.start[nonempty]] = self.end[nonempty] - 1
        return prev


def _measured_step(ring: np.ndarray, az: np.ndarray) -> float:
    # Every 4th step is plenty for a median of ~7k steps, and 8x cheaper than all of them.
    d = np.diff(az[::4]) / 4.0
    same = ring[4::4] == ring[:-4:4] if ring.size > 4 else np.zeros(0, bool)
    d = d[: same.size][same]
    d = d[(d > 1e-6) & (d < np.radians(AZIMUTH_STEP_MAX_DEG))]
    if d.size == 0:
        d = np.diff(az)[(ring[1:] == ring[:-1])]
        d = d[(d > 1e-6) & (d < np.radians(AZIMUTH_STEP_MAX_DEG))]
    if d.size == 0:
        return float(np.radians(AZIMUTH_STEP_FALLBACK_DEG))
    # The steps take a few quantised values, and selection on thousands of near-equal
    # values is slow: the median of an evenly spread subsample of 1,024 is as good.
    if d.size > 1024:
        d = d[:: d.size // 1024]
    d = np.sort(d)
    return float(d[d.size // 2])


def _ring_bounds(ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and one-past-last positions of each ring in a ring-sorted array."""
    m = ring.size
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    change = np.flatnonzero(ring[1:] != ring[:-1]) + 1
    start = np.concatenate([[0], change]).astype(np.int64)
    return start, np.append(start[1:], m).astype(np.int64)


def _range32(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Range [m] of float32 coordinates, float32 (the loop reference uses the same)."""
    r = x * x
    r += y * y
    r += z * z
    return np.sqrt(r, out=r)


def _shifted(a: np.ndarray, start: np.ndarray, last: np.ndarray) -> np.ndarray:
    """``a`` at the previous position of each ring, circularly: ``a[prev]``."""
    out = np.empty_like(a)
    out[1:] = a[:-1]
    out[start] = a[last]
    return out


def ring_scan(points, params: LidarParams | None = None, **overrides) -> RingScan:
    """Order a scan ring by ring and flag its breakpoints (vectorised, no per-point loop).

    Parameters
    ----------
    points : (N, 5) array_like
        x, y, z [m], intensity, ring. Any order; NaN/inf rows and zero-range returns are
        ignored (they get G = 0).
    params : :class:`~smallobs_lite.params.LidarParams` (default: the paper's values);
        ``**overrides`` change single fields (``ring_scan(points, d_th=0.2)``). The fields
        used here:
    d_th : float
        Breakpoint threshold [m] (paper: 0.4).
    theta_deg : float, optional
        Azimuth step used in the prediction [deg]; default: the median step measured in
        the scan (0.2 deg for a VLP-16 at 10 Hz).
    gap_factor : float
        Dropped returns leave gaps. A triplet is only evaluated when both of its angular
        steps are at most ``gap_factor * theta``; a return right after a gap gets G = 0:
        **a gap is not a surface step**, and nothing is known about the surface inside it.
    suppress_echoes : bool
        A step in range also throws off the *next* prediction, which straddles the step:
        without suppression every edge is followed by a breakpoint of the opposite sign.
        With it, a breakpoint whose previous return is a breakpoint of opposite sign and
        lies on the same surface (range within ``d_th``) is cleared. The paper does not say
        how it handled this; chapter 02 shows both.
    engine : ``"numpy"`` — the vectorised code below (the rule itself is
        ``_breakpoint_rule``, the part to read); ``"numba"`` — the
        same rule compiled (:mod:`smallobs_lite.lidar.ring_kernel`), identical flags, ~2x
        faster, but 2-4 s to load once per process; ``"auto"`` — numba when it
        imports. The default (LidarParams.engine) is numpy.

    Notes
    -----
    * Returns whose azimuth is within ``theta / 2`` of the previous one in the ring
      (duplicates, e.g. dual returns) are dropped from the ring's sequence and get G = 0.
    * Each ring is circular: the first returns are predicted from the last ones across
      the 360-degree wrap.
    * Rings with fewer than 3 returns get G = 0.
    """
    prm = resolve(LidarParams, params, overrides)
    d_th, theta_deg, gap_factor, suppress_echoes = prm.scan_key()
    P = np.asarray(points)
    if P.ndim != 2 or P.shape[1] != 5:
        raise ValueError(f"points: expected shape (N, 5) x,y,z,intensity,ring, got {P.shape}")
    rng_all, idx, ring, az32 = _valid_returns(P)
    if prm.engine != "numpy":
        from . import ring_kernel

        if ring_kernel.available():
            out = ring_kernel.scan_kernel(ring, az32, idx, rng_all, d_th, theta_deg,
                                          gap_factor, suppress_echoes)
            if out is not None:
                idx, ring, az, d, G, G_raw, evaluated, start, end, theta = out
                return RingScan(index=idx, ring=ring, azimuth=az, range=d, G=G, G_raw=G_raw,
                                evaluated=evaluated, ring_ids=ring[start], start=start,
                                end=end, theta=theta, n_points=P.shape[0],
                                key=prm.scan_key())
        elif prm.engine == "numba":
            raise ImportError("engine='numba': numba is not installed (pip install numba)")
    idx, ring, az, start, end, theta = _ring_order(ring, az32, idx, theta_deg)
    d = rng_all.take(idx).astype(np.float64)
    G, G_raw, evaluated = _breakpoint_rule(az, d, start, end, theta, d_th, gap_factor,
                                           suppress_echoes)
    return RingScan(index=idx, ring=ring, azimuth=az, range=d, G=G, G_raw=G_raw,
                    evaluated=evaluated, ring_ids=ring[start],
                    start=start.astype(np.int64), end=end, theta=float(theta),
                    n_points=P.shape[0], key=prm.scan_key())


def _valid_returns(P: np.ndarray):
    """Range [m] of every row (float32), and the rows with a finite ring and a positive
    finite range: their positions (None: all rows are), rings and azimuths [rad]."""
    # float32 geometry: ranges to 100 m keep ~10 um resolution, and the trigonometry and
    # sorting run on half the memory. The prediction itself is computed in float64. The
    # azimuths decide ring order and breakpoints, so they are the same bits on every CPU
    # (atan2_f32; numpy's arctan2 differs in the last bit on AVX-512 CPUs).
    x, y, z = (np.ascontiguousarray(P[:, i], dtype=np.float32) for i in range(3))
    ring_all = np.asarray(P[:, 4], dtype=np.float32)
    rng_all = _range32(x, y, z)
    ok = np.isfinite(rng_all) & np.isfinite(ring_all) & (rng_all > 0)
    if ok.all():
        return rng_all, None, ring_all.astype(np.int64), atan2_f32(y, x)
    idx = np.flatnonzero(ok)
    return rng_all, idx, ring_all[idx].astype(np.int64), atan2_f32(y[idx], x[idx])


def _ring_order(ring, az32, idx, theta_deg):
    """The returns sorted by (ring, azimuth), duplicates dropped: their row positions,
    rings, azimuths [rad, float64], each ring's ``start:end`` and the azimuth step
    theta [rad] (measured when ``theta_deg`` is None)."""
    # Sort by (ring, azimuth): a stable radix sort of the (small) ring ids, then a stable
    # run-aware sort of ring * 8 + azimuth + pi (the azimuth term is < 8), which is linear
    # time for scans in the sensor's firing order and ~15x faster than lexsort. Ring ids
    # of the sorted scan follow from the counts, without a gather.
    small_ids = ring.size == 0 or (ring.min() >= 0 and ring.max() < 32767)
    by_ring = np.argsort(ring.astype(np.int16) if small_ids else ring, kind="stable")
    if small_ids:
        counts = np.bincount(ring, minlength=1)
        ring_ids = np.flatnonzero(counts)
        ring = np.repeat(ring_ids, counts[ring_ids])
        end = np.cumsum(counts[ring_ids])
        start, end = end - counts[ring_ids], end
    else:
        ring = ring.take(by_ring)
        start, end = _ring_bounds(ring)
    az_br = az32.take(by_ring).astype(np.float64)
    key = ring * 8.0
    key += az_br
    key += np.pi
    within = np.argsort(key, kind="stable")
    order = by_ring.take(within)
    az = az_br.take(within)
    idx = order if idx is None else idx.take(order)
    theta = np.radians(theta_deg) if theta_deg is not None else _measured_step(ring, az)
    m = idx.size
    # Duplicates: same ring, azimuth within theta/2 of the previous return.
    if m > 1:
        dup = np.empty(m, dtype=bool)
        dup[0] = False
        np.less(np.diff(az), theta / 2, out=dup[1:])
        dup[start] = False
        if dup.any():
            keep = ~dup
            idx, ring, az = idx[keep], ring[keep], az[keep]
            start, end = _ring_bounds(ring)
    return idx, ring, az, start, end, theta


def _breakpoint_rule(az, d, start, end, theta, d_th, gap_factor, suppress_echoes):
    """The paper's rule on ring-ordered returns (azimuth [rad] and range [m], rings at
    ``start:end``): each range against the one predicted from its two predecessors,
    G = +1 / -1 beyond ``d_th``. Returns G, G before echo suppression, and which
    returns were evaluated."""
    length = end - start
    # Circular neighbours inside each ring: values at the previous position are a shifted
    # copy with the ring starts patched, several times cheaper than a gather through an
    # index array (RingScan.prev).
    last = end - 1
    two_pi = 2 * np.pi
    g1 = _shifted(az, start, last)
    np.subtract(az, g1, out=g1)
    wrap = g1[start]
    g1[start] = np.where(wrap < 0, wrap + two_pi, wrap)
    g2 = _shifted(g1, start, last)
    limit = gap_factor * theta
    evaluated = (g1 > 0) & (g1 <= limit) & (g2 > 0) & (g2 <= limit)
    short = length < 3
    if short.any():
        evaluated &= ~np.repeat(short, length)
    # predict_range inlined: the hot path of the chapter's sliders. The gap arrays are
    # dead now and hold the denominator and the deviation: every fresh 200 kB array costs
    # page faults, a third of this function's time before they were reused.
    d1 = _shifted(d, start, last)
    d2 = _shifted(d1, start, last)
    denom = np.multiply(d2, 2.0 * np.cos(theta), out=g2)
    denom -= d1
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = np.multiply(d2, d1, out=g1)
        dev /= denom
        np.subtract(d, dev, out=dev)
    dev[denom <= 0] = -np.inf  # the line never meets the ray: a step towards the sensor
    G_raw = (dev >= d_th).view(np.int8) - (dev <= -d_th).view(np.int8)
    G_raw *= evaluated
    G = G_raw.copy()
    if suppress_echoes and d.size:
        step = np.abs(np.subtract(d, d1, out=d2), out=d2)
        echo = (G_raw != 0) & (_shifted(G_raw, start, last) == -G_raw) & (step < d_th)
        G[echo] = 0
    return G, G_raw, evaluated


def scan_for(points, params: LidarParams, rs: RingScan | None = None) -> RingScan:
    """``rs`` when it was made with ``params``' breakpoint fields, else a new ring scan.

    A precomputed scan made with other values is refused with the values side by side:
    silently using it would mix two parameter sets.
    """
    if rs is None:
        return ring_scan(points, params)
    if rs.key != params.scan_key():
        names = ("d_th", "theta_deg", "gap_factor", "suppress_echoes")
        raise ValueError("rs: this ring scan was made with " + ", ".join(
            f"{n}={a!r}" for n, a in zip(names, rs.key, strict=False)) + " but the parameters "
            "say " + ", ".join(f"{n}={b!r}" for n, b in zip(names, params.scan_key(),
                                                              strict=True)))
    if rs.n_points != len(points):
        raise ValueError(f"rs: this ring scan has {rs.n_points} points, the scan {len(points)}")
    return rs


def scan_xyz(points, rs: RingScan) -> np.ndarray:
    """(n, 3) float64 x, y, z [m] of each scan position (the rows ``rs.index``): the values
    of ``points[rs.index, :3]``, read-only. Kept in ``rs.memo`` for the same ``points``
    array and ring order (the road estimate and the height gate both need them); like the
    ring scan itself, they describe ``points`` as they were when first asked for."""
    hit = rs.memo.get("xyz")
    if hit is not None and hit[0] is points and hit[1] is rs.index:
        return hit[2]
    # Whole rows, then the slice: numpy's mixed fancy-and-slice indexing is 2x slower.
    xyz = np.take(np.asarray(points), rs.index, axis=0)[:, :3].astype(np.float64)
    xyz.setflags(write=False)
    rs.memo["xyz"] = (points, rs.index, xyz)  # holding points: its id is not reused
    return xyz


def scan_heights(points, rs: RingScan, plane) -> np.ndarray:
    """(n,) float64 height [m] of each scan position above ``plane`` (a, b, c, d):
    ``scan_xyz(points, rs) @ (a, b, c) + d``, read-only; the last plane's are kept in
    ``rs.memo`` (as :func:`scan_xyz`)."""
    plane = np.asarray(plane, dtype=np.float64)
    key = plane.tobytes()
    hit = rs.memo.get("heights")
    if hit is not None and hit[0] is points and hit[1] is rs.index and hit[2] == key:
        return hit[3]
    h = scan_xyz(points, rs) @ plane[:3] + plane[3]
    h.setflags(write=False)
    rs.memo["heights"] = (points, rs.index, key, h)
    return h


def detect_breakpoints(points, params: LidarParams | None = None, **overrides) -> np.ndarray:
    """Gradient sign G in {-1, 0, +1} of every point (0: not a breakpoint).

    See :func:`ring_scan` for the parameters (``params`` and ``**overrides``) and the
    handling of gaps, duplicates, the wrap and echoes.

    Returns
    -------
    (N,) int8, aligned with ``points``.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    rs = ring_scan(points, params, **overrides)
    out = np.zeros(rs.n_points, dtype=np.int8)
    out[rs.index] = rs.G
    return out


def breakpoints_loop(points, params: LidarParams | None = None, **overrides) -> np.ndarray:
    """The same rule as :func:`detect_breakpoints`, one point at a time in plain Python.

    A readable reference and the benchmark's baseline: ordering, duplicates, gaps, the
    wrap, the prediction and the echo rule are all written out per point. Geometry is
    rounded to float32 first, as the vectorised code does, so both give identical flags.
    """
    import math

    d_th, theta_deg, gap_factor, suppress_echoes = resolve(LidarParams, params,
                                                           overrides).scan_key()
    P = np.asarray(points)
    x, y, z = (np.ascontiguousarray(P[:, i], dtype=np.float32) for i in range(3))
    rng32 = _range32(x, y, z)  # the same float32 ranges and azimuths
    az32 = atan2_f32(y, x)
    rings: dict[int, list] = {}
    for i in range(P.shape[0]):
        r, ring = float(rng32[i]), float(P[i, 4])
        if not (math.isfinite(r) and math.isfinite(ring)) or r <= 0:
            continue
        rings.setdefault(int(ring), []).append((float(az32[i]), r, i))
    if theta_deg is not None:
        theta = math.radians(theta_deg)
    else:  # median step over every 4th return (subsampled), as the vectorised code does
        seq = [(ring, a) for ring in sorted(rings) for a, _, _ in sorted(rings[ring])]
        steps = []
        for k in range(4, len(seq), 4):
            if seq[k][0] == seq[k - 4][0]:
                st = (seq[k][1] - seq[k - 4][1]) / 4.0
                if 1e-6 < st < math.radians(AZIMUTH_STEP_MAX_DEG):
                    steps.append(st)
        if len(steps) > 1024:
            steps = steps[:: len(steps) // 1024]
        theta = sorted(steps)[len(steps) // 2] if steps else math.radians(AZIMUTH_STEP_FALLBACK_DEG)
    two_cos = 2.0 * math.cos(theta)
    out = np.zeros(P.shape[0], dtype=np.int8)
    for ring in sorted(rings):
        pts = []
        for a, r, i in sorted(rings[ring]):
            if pts and a - pts[-1][0] < theta / 2:  # duplicate azimuth: dropped, G = 0
                continue
            pts.append((a, r, i))
        L = len(pts)
        if L < 3:
            continue
        raw = [0] * L
        for k in range(L):
            p1, p2 = (k - 1) % L, (k - 2) % L
            g1 = (pts[k][0] - pts[p1][0]) % (2 * math.pi)
            g2 = (pts[p1][0] - pts[p2][0]) % (2 * math.pi)
            if not (0 < g1 <= gap_factor * theta and 0 < g2 <= gap_factor * theta):
                continue
            denom = two_cos * pts[p2][1] - pts[p1][1]
            dev = pts[k][1] - pts[p2][1] * pts[p1][1] / denom if denom > 0 else -math.inf
            if abs(dev) >= d_th:
                raw[k] = 1 if dev > 0 else -1
        for k in range(L):
            g = raw[k]
            p1 = (k - 1) % L
            if suppress_echoes and g and raw[p1] == -g and abs(pts[k][1] - pts[p1][1]) < d_th:
                g = 0
            out[pts[k][2]] = g
    return out
