"""Bounds on the refinement's correction: the weak directions found by the observability
analysis (at most ``weak_max`` steps, pulled back by ``prior``) and t_z (``tz_sigmas``).

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["Bounds"]


#: How far past a bound an iterate may lie and still count as inside it (scaled units
#: along weak directions, metres for t_z, radians and metres for the trust region):
#: rounding of the projection, not a margin. refusal_of reads the same tolerance.
BOUND_TOL = 1e-7


class Bounds:
    """The set a correction xi must stay in: along each weak direction (columns of
    ``weak``, scaled units) at most ``weak_max`` steps; t_z of ``[R | nu] T0`` within
    ``tz_bound`` [m] of T0's; the trust region ``|omega| <= max_rot`` [rad],
    ``|nu| <= max_trans`` [m]. Each is convex and holds 0 (the start)."""

    def __init__(self, weak, weak_max, scale, tz_bound, t0, max_rot, max_trans,
                 tol: float = BOUND_TOL):
        self.weak = np.asarray(weak, np.float64) if weak_max is not None else np.zeros((6, 0))
        self.weak_max, self.scale, self.tz_bound = weak_max, np.asarray(scale), tz_bound
        self.t0, self.max_rot, self.max_trans, self.tol = np.asarray(t0), max_rot, max_trans, tol

    def tz_move(self, xi) -> float:
        from ..geometry import so3_exp

        return float((so3_exp(xi[3:]) @ self.t0)[2] - self.t0[2] + xi[2])

    def inside(self, xi) -> bool:
        a = xi / self.scale
        return bool((np.abs(self.weak.T @ a) <= (self.weak_max or 0.0) + self.tol).all()
                    and (self.tz_bound is None or abs(self.tz_move(xi)) <=
                         self.tz_bound + self.tol)
                    and np.linalg.norm(xi[3:]) <= self.max_rot + self.tol
                    and np.linalg.norm(xi[:3]) <= self.max_trans + self.tol)

    def _tz_gradient(self, xi) -> np.ndarray:
        """d t_z / d xi at xi: 1 along nu_z, numerically along omega (R(omega) t0)."""
        g = np.zeros(6)
        g[2] = 1.0
        for k in range(3, 6):
            h = np.zeros(6)
            h[k] = 1e-6
            g[k] = (self.tz_move(xi + h) - self.tz_move(xi - h)) / 2e-6
        return g

    def _slabs(self, xi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows C (scaled units) and limits lo <= C a <= hi of the linear bounds: each weak
        direction, and t_z linearised at xi (exact in nu, first order in omega)."""
        rows, lo, hi = [], [], []
        for w in self.weak.T:
            rows.append(w)
            lo.append(-self.weak_max)
            hi.append(self.weak_max)
        if self.tz_bound is not None:
            g = self._tz_gradient(xi)
            off = self.tz_move(xi) - g @ xi
            rows.append(g * self.scale)
            lo.append(-self.tz_bound - off)
            hi.append(self.tz_bound - off)
        return np.array(rows).reshape(-1, 6), np.array(lo), np.array(hi)

    @staticmethod
    def _nearest(a0, C, lo, hi) -> np.ndarray:
        """The point of {a : lo <= C a <= hi} nearest to a0 (Euclidean): the best of the
        KKT candidates of every active set (a handful of rows: weak directions + t_z)."""
        best, best_d = np.zeros_like(a0), np.inf  # 0 (the start) is always feasible
        for sides in itertools.product((0, -1, 1), repeat=len(C)):
            act = [j for j, sd in enumerate(sides) if sd]
            a = a0
            if act:
                A = C[act]
                d = np.array([lo[j] if sides[j] < 0 else hi[j] for j in act])
                a = a0 - A.T @ (np.linalg.pinv(A @ A.T) @ (A @ a0 - d))
            v = C @ a
            if (v >= lo - 1e-9).all() and (v <= hi + 1e-9).all():
                dist = float(np.sum((a - a0) ** 2))
                if dist < best_d:
                    best, best_d = a, dist
        return best

    def project(self, xi, rounds: int = 4) -> tuple[np.ndarray, bool]:
        """xi moved into the set, and whether it got there.

        The linear bounds are met together by an exact projection (the weak directions and
        t_z are nearly parallel: projecting onto one after the other zigzags and need not
        arrive), t_z re-linearised ``rounds`` times; then one factor for all of xi meets the
        trust region (it keeps every slab, which holds 0); a last shrink towards 0 absorbs
        what the linearisation missed.
        """
        xi = np.array(xi, np.float64)
        if self.inside(xi):
            return xi, True
        a0, x = xi / self.scale, xi.copy()
        for _ in range(rounds):
            C, lo, hi = self._slabs(x)
            if not len(C):
                break
            x = self._nearest(a0, C, lo, hi) * self.scale
        f = min(1.0, self.max_rot / max(np.linalg.norm(x[3:]), 1e-300),
                self.max_trans / max(np.linalg.norm(x[:3]), 1e-300))
        x = x * f
        if not self.inside(x):  # the start is inside: bisect on the segment towards it
            t_in, t_out = 0.0, 1.0
            for _ in range(40):
                t = 0.5 * (t_in + t_out)
                t_in, t_out = (t, t_out) if self.inside(t * x) else (t_in, t)
            x = t_in * x
        return x, self.inside(x)
