"""The compiled engine of :func:`smallobs_lite.lidar.breakpoints.ring_scan` (numba).

The same rule as the vectorised numpy code, one pass per step over the points in machine
code: a counting sort by ring, a per-ring sort by azimuth that is linear for scans in the
sensor's firing order, then duplicates, gaps, the prediction and the echo rule. The float32
ranges and azimuths come from numpy (the same values the numpy engine and the per-point
loop use), so all three give identical flags; the test suite checks it.

Why a compiled engine: the numpy version allocates a dozen temporary arrays of the scan's
size, and on 2 cores their page faults alone cost ~0.3 ms of its ~1 ms. Read the numpy
engine (``engine="numpy"``) to learn the method; this one exists for speed only.

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..optional import has_numba
from ..params import AZIMUTH_STEP_FALLBACK_DEG, AZIMUTH_STEP_MAX_DEG

__all__ = ["available", "scan_kernel"]

_KERNEL = None


def available() -> bool:
    """True when numba imports (the engine compiles on first use, ~3 s, then is cached)."""
    return has_numba()


def _build():
    from numba import njit

    # Indices are cast to unsigned where they are loaded from arrays: numba supports
    # negative (wrap-around) indexing, and the check it adds to every signed index it
    # cannot prove non-negative made these loops 3-4x slower.
    u = np.uint64

    @njit(cache=True, nogil=True)
    def ring_order(ring, max_id):
        """Positions grouped by ring (a stable counting sort) and each ring's bounds."""
        counts = np.zeros(max_id + 2, np.int64)
        for i in range(ring.size):
            counts[u(ring[i]) + u(1)] += 1
        for r in range(max_id + 1):
            counts[r + 1] += counts[r]
        pos = counts[:-1].copy()
        by_ring = np.empty(ring.size, np.int64)
        for i in range(ring.size):
            r = u(ring[i])
            by_ring[u(pos[r])] = i
            pos[r] += 1
        return by_ring, counts

    @njit(cache=True, nogil=True)
    def sort_ring(idx, az):
        """Stable sort of one ring's rows ``idx`` by ``az[idx]``. Linear when the rows are
        ascending or strictly descending with at most one wrap (a sensor's firing order,
        either spin direction); a stable merge sort otherwise."""
        n = idx.size
        if n < 2:
            return idx
        asc_breaks = 0
        desc_breaks = 0
        cut_a = 0
        cut_d = 0
        a0 = az[u(idx[0])]
        for k in range(1, n):
            a1 = az[u(idx[k])]
            if a1 < a0:
                asc_breaks += 1
                cut_a = k
            else:
                desc_breaks += 1
                cut_d = k
            a0 = a1
        first, last = az[u(idx[0])], az[u(idx[n - 1])]
        out = np.empty(n, np.int64)
        if asc_breaks == 0:
            return idx
        if asc_breaks == 1 and last < first:
            # Two ascending runs, the second entirely below the first (strictly, so no
            # ties change order): a rotation.
            m = n - cut_a
            out[:m] = idx[cut_a:]
            out[m:] = idx[:cut_a]
            return out
        if desc_breaks == 0:
            for k in range(n):
                out[k] = idx[n - 1 - k]
            return out
        if desc_breaks == 1 and az[u(idx[cut_d - 1])] < az[u(idx[cut_d])] and first < last:
            # Two strictly descending runs, the first entirely below the second: reverse
            # each, first run first (it holds the earlier rows: stable).
            for k in range(cut_d):
                out[k] = idx[cut_d - 1 - k]
            for k in range(n - cut_d):
                out[cut_d + k] = idx[n - 1 - k]
            return out
        vals = np.empty(n, np.float64)
        for k in range(n):
            vals[k] = az[u(idx[k])]
        return idx[np.argsort(vals, kind="mergesort")]

    @njit(cache=True, nogil=True)
    def measured_step(ring, az, one_deg, fallback):
        """Median azimuth step, exactly as ``breakpoints._measured_step``."""
        m = az.size
        n_sub = (m + 3) // 4
        buf = np.empty(max(n_sub - 1, 0), np.float64)
        c = 0
        for k in range(1, n_sub):
            if ring[4 * k] == ring[4 * k - 4]:
                s = (az[4 * k] - az[4 * k - 4]) / 4.0
                if s > 1e-6 and s < one_deg:
                    buf[c] = s
                    c += 1
        if c == 0:
            buf = np.empty(max(m - 1, 0), np.float64)
            for k in range(1, m):
                if ring[k] == ring[k - 1]:
                    s = az[k] - az[k - 1]
                    if s > 1e-6 and s < one_deg:
                        buf[c] = s
                        c += 1
            if c == 0:
                return fallback
        d = buf[:c]
        if c > 1024:
            d = d[:: c // 1024].copy()
        d = np.sort(d)
        return d[d.size // 2]

    @njit(cache=True, nogil=True)
    def flags(idx, ring, az, rng, theta, d_th, limit, two_cos, suppress):
        """Duplicates, ring bounds, gaps, the prediction and the echo rule."""
        m = idx.size
        half = theta / 2
        d = np.empty(m, np.float64)
        n = 0
        n_rings = 0
        prev_ring, prev_az = -1, 0.0
        for k in range(m):
            rk, ak, ik = ring[k], az[k], idx[k]
            # A duplicate is within theta/2 of the previous return *before* removal.
            dup = k > 0 and rk == prev_ring and ak - prev_az < half
            new_ring = rk != prev_ring
            prev_ring, prev_az = rk, ak
            if dup:
                continue
            if new_ring:
                n_rings += 1
            w = u(n)
            idx[w] = ik
            ring[w] = rk
            az[w] = ak
            d[w] = rng[u(ik)]
            n += 1
        idx, ring, az, d = idx[:n], ring[:n], az[:n], d[:n]
        start = np.empty(n_rings, np.int64)
        end = np.empty(n_rings, np.int64)
        r = -1
        prev_ring = -1
        for k in range(n):
            if ring[k] != prev_ring:
                r += 1
                start[r] = k
                prev_ring = ring[k]
            end[r] = k + 1
        G_raw = np.zeros(n, np.int8)
        evaluated = np.zeros(n, np.bool_)
        two_pi = 2 * np.pi
        for r in range(n_rings):
            s, e = u(start[r]), u(end[r])
            if e - s < u(3):
                continue
            # Walk the ring circularly, carrying the two previous returns and the gap
            # between them: first the ring's last two, then on.
            az1 = az[e - u(1)]
            d2, d1 = d[e - u(2)], d[e - u(1)]
            g_prev = az1 - az[e - u(2)]
            if g_prev < 0:
                g_prev += two_pi
            for k in range(s, e):
                ak, dk = az[k], d[k]
                g1 = ak - az1
                if g1 < 0:
                    g1 += two_pi
                if g1 > 0 and g1 <= limit and g_prev > 0 and g_prev <= limit:
                    evaluated[k] = True
                    denom = d2 * two_cos - d1
                    dev = dk - d2 * d1 / denom if denom > 0 else -np.inf
                    if dev >= d_th:
                        G_raw[k] = 1
                    elif dev <= -d_th:
                        G_raw[k] = -1
                az1, d2, d1, g_prev = ak, d1, dk, g1
        G = G_raw.copy()
        if suppress:
            for r in range(n_rings):
                s, e = u(start[r]), u(end[r])
                g1, d1 = G_raw[e - u(1)], d[e - u(1)]
                for k in range(s, e):
                    g, dk = G_raw[k], d[k]
                    if g != 0 and g1 == -g and abs(dk - d1) < d_th:
                        G[k] = 0
                    g1, d1 = g, dk
        return idx, ring, az, d, G, G_raw, evaluated, start, end

    @njit(cache=True, nogil=True)
    def order_all(ring, az32, rows, max_id):
        """Sorted positions: input rows, ring ids and float64 azimuths."""
        by_ring, counts = ring_order(ring, max_id)
        out_idx = np.empty(by_ring.size, np.int64)
        out_ring = np.empty(by_ring.size, np.int64)
        out_az = np.empty(by_ring.size, np.float64)
        use_rows = rows.size > 0
        for r in range(max_id + 1):
            s, e = u(counts[r]), u(counts[r + 1])
            if e > s:
                srt = sort_ring(by_ring[s:e], az32)
                for k in range(srt.size):
                    i = u(srt[k])
                    w = s + u(k)
                    out_idx[w] = rows[i] if use_rows else i
                    out_ring[w] = r
                    out_az[w] = az32[i]
        return out_idx, out_ring, out_az

    return order_all, measured_step, flags


def scan_kernel(ring, az32, rows, rng32, d_th, theta_deg, gap_factor, suppress_echoes):
    """Positions, flags and ring bounds of a scan (see ``breakpoints.ring_scan``).

    Parameters
    ----------
    ring : (M,) int64 ring ids of the valid returns; az32 : (M,) float32 their azimuths
    [rad]; rows : (M,) int64 their rows in the scan, or None when every row is valid;
    rng32 : (N,) float32 ranges [m] of all rows.

    Returns
    -------
    (index, ring, azimuth, range, G, G_raw, evaluated, start, end, theta), or None when
    the ring ids are not small non-negative integers (the numpy engine handles those).
    """
    global _KERNEL
    if ring.size and (ring.min() < 0 or ring.max() >= 32767):
        return None
    if _KERNEL is None:
        _KERNEL = _build()
    order_all, measured_step, flags = _KERNEL
    max_id = int(ring.max()) if ring.size else 0
    rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
    idx, ring_s, az = order_all(np.ascontiguousarray(ring), np.ascontiguousarray(az32),
                                rows, max_id)
    if theta_deg is not None:
        theta = float(np.radians(theta_deg))
    else:
        theta = float(measured_step(ring_s, az, float(np.radians(AZIMUTH_STEP_MAX_DEG)),
                                    float(np.radians(AZIMUTH_STEP_FALLBACK_DEG))))
    out = flags(idx, ring_s, az, rng32, theta, float(d_th), float(gap_factor * theta),
                float(2.0 * np.cos(theta)), bool(suppress_echoes))
    return (*out, theta)
