"""Which directions of the extrinsics correction the points can resolve.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..optional import import_torch
from ..params import OBSERVE_STEP_CM, OBSERVE_STEP_DEG, RefineParams
from .loss import PackedSamples, pack

__all__ = ["XI_NAMES", "Observability", "observability"]


#: Names of the six correction coordinates xi = (nu, omega), camera optical frame.
XI_NAMES = ("translation x (right)", "translation y (down)", "translation z (forward)",
            "pitch (rotation about camera x)", "yaw (rotation about camera y)",
            "roll (rotation about the optical axis z)")


@dataclass
class Observability:
    """Which corrections the points can resolve (:func:`observability`).

    ``basis`` (6, k): orthonormal directions of the scaled correction ``xi / scale`` that
    move some point by at least ``min_shift_px``; ``shifts`` (6,): for each singular
    direction, the largest point displacement [px] it causes at one tolerance step;
    ``directions`` (6, 6): the singular directions (columns, scaled units), most
    observable first; ``weak`` (6, 6 - k): the others; ``unobservable``: the weak
    directions in words; ``sigma`` (6,): per coordinate of xi, the 1-sigma uncertainty
    [cm, cm, cm, deg, deg, deg] that one pixel of measurement noise per point would leave
    (least squares, all six estimated together; inf where the points say nothing).
    """

    basis: np.ndarray
    directions: np.ndarray
    shifts: np.ndarray
    scale: np.ndarray  # (6,) one tolerance step per coordinate [m, m, m, rad, rad, rad]
    unobservable: list[str]
    weak: np.ndarray = None
    sigma: np.ndarray = None
    #: (6, 6) Fisher information of xi [per m^2, per rad^2] for one pixel of noise per
    #: measured direction (zero rows and columns outside ``coords``).
    fisher: np.ndarray = None

    def project(self, xi: np.ndarray) -> np.ndarray:
        """The part of a correction ``xi`` (6,) that lies in the observable subspace."""
        a = np.asarray(xi, np.float64) / self.scale
        return self.scale * (self.basis @ (self.basis.T @ a))

    def sigma_of(self, g) -> float:
        """The 1-sigma per px of noise of the linear function ``g @ xi`` of the correction
        (``g`` (6,) in the units of xi: m and rad), e.g. one coordinate of the refined
        translation; inf when the points say nothing about it."""
        g = np.asarray(g, np.float64)
        w, U = np.linalg.eigh(self.fisher)
        proj = U.T @ g
        big = w > 1e-9 * max(float(w.max()), 1e-300)
        if np.any(np.abs(proj[~big]) > 1e-9 * max(float(np.abs(g).max()), 1e-300)):
            return float("inf")
        return float(np.sqrt(np.sum(proj[big] ** 2 / w[big])))

    def weak_steps(self, xi: np.ndarray) -> np.ndarray:
        """(6 - k,) how many tolerance steps a correction ``xi`` (6,) moves along each
        weak direction (signed)."""
        return self.weak.T @ (np.asarray(xi, np.float64) / self.scale)


def _describe(d: np.ndarray) -> str:
    order = np.argsort(-np.abs(d))
    terms = [f"{d[i]:+.2f} {XI_NAMES[i]}" for i in order if abs(d[i]) >= 0.25]
    return " ".join(terms)


def observability(samples, calib, T, tol_deg: float = OBSERVE_STEP_DEG,
                  tol_cm: float = OBSERVE_STEP_CM,
                  min_shift_px: float = RefineParams.min_shift_px,
                  coords=range(6), edges=None) -> Observability:
    """What the samples' points can tell about the extrinsics near ``T``.

    The Jacobian of every projected point with respect to the correction xi (six
    coordinates, scaled so that one unit is ``tol_cm`` of translation or ``tol_deg`` of
    rotation) is decomposed by SVD. An obstacle point is measured in both image directions;
    a road-edge point (``kind == "edge"``, :mod:`smallobs_lite.extrinsics.edges`) only
    across the boundary, along its normal: sliding along the edge costs nothing. A
    singular direction counts as *observable* when one tolerance step along it moves at
    least one point by ``min_shift_px`` pixels (in its measured direction): a mask edge is
    sharp to about a pixel, so a smaller shift cannot be told from the mask's
    rasterisation. Typical result for obstacles on the road ahead: roll about the optical
    axis and translation along it move every point by a fraction of a pixel; the road's
    edges resolve roll.

    Parameters
    ----------
    samples : list of CalibSample (obstacle and/or edge samples) or a PackedSamples of
        obstacle samples.
    calib : the camera; ``T`` (4, 4) the T_cam_lidar at which to linearise.
    coords : restricts the analysis to some coordinates (e.g. ``range(3, 6)`` for the
        rotation alone); the others count as fixed.
    edges : a PackedSamples of edge samples (when ``samples`` is packed).

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    torch = import_torch()
    from ..geometry import xi_to_matrix_torch

    coords = list(coords)
    K, width, height = np.asarray(calib.K, np.float64), int(calib.width), int(calib.height)
    if isinstance(samples, PackedSamples) or samples is None:
        obs_pack = samples
    else:
        if edges is not None:
            raise ValueError("observability: edges= goes with packed samples; a list of "
                             "samples carries its road-edge samples itself (kind='edge')")
        obs_pack, edges = pack(list(samples), width, height,
                               getattr(calib, "distortion", None))
    scale = np.array([tol_cm / 100.0] * 3 + [np.radians(tol_deg)] * 3)
    Kt = torch.as_tensor(np.asarray(K, np.float64))
    Tt = torch.as_tensor(np.asarray(T, np.float64))
    packs = [p for p in (obs_pack, edges) if p is not None]

    def measured(a):
        xi = torch.zeros(6, dtype=torch.float64)
        xi = xi.index_put((torch.as_tensor(coords),), a * torch.as_tensor(scale[coords]))
        Tc = xi_to_matrix_torch(xi) @ Tt
        out = []
        for p in packs:
            u, v, _, front = p.project(Kt, Tc)
            n = torch.as_tensor(p.normals)
            two = torch.isnan(n[:, 0]) & front
            one = ~torch.isnan(n[:, 0]) & front
            out.append(torch.stack([u[two], v[two]], 1).reshape(-1))
            out.append(u[one] * n[one, 0] + v[one] * n[one, 1])
        return torch.cat(out) if out else torch.zeros(0, dtype=torch.float64)

    zero = torch.zeros(len(coords), dtype=torch.float64)
    J = torch.autograd.functional.jacobian(measured, zero).numpy()
    # Which rows belong to a point measured in two directions (pairs) or one (edge).
    kinds = []
    with torch.no_grad():
        for p in packs:
            _, _, _, front = p.project(Kt, Tt)
            f = front.numpy()
            two = np.isnan(p.normals[:, 0]) & f
            one = ~np.isnan(p.normals[:, 0]) & f
            kinds += [2] * int(two.sum()) + [1] * int(one.sum())
    directions = np.zeros((6, len(coords)))
    if J.size:
        # Full V: with fewer than three points the Jacobian has fewer rows than columns,
        # and the missing directions are exactly the unobservable ones (shift 0).
        _, _, Vt = np.linalg.svd(J, full_matrices=True)
        V = Vt.T
    else:
        V = np.eye(len(coords))
    shifts = np.array([_largest_shift(J @ V[:, k], kinds) for k in range(V.shape[1])])
    directions[coords] = V
    obs = shifts >= min_shift_px
    unobs = [f"{_describe(directions[:, k])} (moves points by at most {shifts[k]:.2f} px "
             f"per {tol_deg:g} deg / {tol_cm:g} cm)" for k in np.flatnonzero(~obs)]
    sigma = np.full(6, np.inf)
    fisher = np.zeros((6, 6))
    if J.size:
        F = (J / scale[coords]).T @ (J / scale[coords])
        fisher[np.ix_(coords, coords)] = F
        w, U = np.linalg.eigh(F)
        inv = np.where(w > 1e-9 * max(w.max(), 1e-300), 1.0 / np.maximum(w, 1e-300), np.inf)
        with np.errstate(invalid="ignore"):
            var = np.where(np.abs(U) > 1e-9, U ** 2 * inv[None, :], 0.0).sum(axis=1)
        sigma[coords] = np.sqrt(var) * np.where(np.array(coords) < 3, 100.0,
                                                np.degrees(1.0))
    return Observability(basis=directions[:, obs], directions=directions, shifts=shifts,
                         scale=scale, unobservable=unobs, weak=directions[:, ~obs],
                         sigma=sigma, fisher=fisher)


def _largest_shift(d: np.ndarray, kinds: list[int]) -> float:
    """Largest displacement [px] in a stacked vector of point motions: two rows (u, v) per
    obstacle point, one (along the normal) per edge point."""
    if not len(kinds):
        return 0.0
    k = np.asarray(kinds)
    ends = np.cumsum(k)
    two = k == 2
    best = 0.0
    if two.any():
        i = ends[two] - 2
        best = float(np.hypot(d[i], d[i + 1]).max())
    if (~two).any():
        best = max(best, float(np.abs(d[ends[~two] - 1]).max()))
    return best
