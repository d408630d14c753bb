"""Exercises of ``notebooks/05_hausdorff_calibration.ipynb``: ``rodrigues`` and
``directed_hausdorff_px``.
"""

from __future__ import annotations

import numpy as np

from ...geometry import skew
from .core import CheckResult, Exercise, check, register

__all__ = ["rodrigues", "directed_hausdorff_px",
           "check_rodrigues", "check_directed_hausdorff_px"]

# ----------------------------------------------------------------- reference solutions
# Plain numpy, written to be read: ``solution(name)`` prints them.


def rodrigues(omega):
    """Rotation matrix exp([ω]×) of an axis-angle vector ω [rad], exact and finite at 0."""
    w = np.asarray(omega, dtype=np.float64)
    th = float(np.linalg.norm(w))
    Wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-8:  # the series: sin θ/θ -> 1, (1 - cos θ)/θ² -> 1/2
        return np.eye(3) + Wx + 0.5 * Wx @ Wx
    return np.eye(3) + np.sin(th) / th * Wx + (1 - np.cos(th)) / th**2 * Wx @ Wx


def directed_hausdorff_px(points_uv, mask):
    """max over points of the distance [px] to the nearest True pixel of ``mask``
    (points as (u = column, v = row)); inf when the mask is empty."""
    P = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    rows, cols = np.nonzero(np.asarray(mask, dtype=bool))
    if rows.size == 0:
        return float("inf")
    if P.shape[0] == 0:
        return 0.0
    d2 = (P[:, None, 0] - cols[None]) ** 2 + (P[:, None, 1] - rows[None]) ** 2
    return float(np.sqrt(d2.min(axis=1)).max())


# ----------------------------------------------------------------- checkers


def check_rodrigues(fn) -> CheckResult:
    """Check your ``rodrigues`` (exercise of notebooks/05_hausdorff_calibration.ipynb)."""
    return check("rodrigues", fn)


def check_directed_hausdorff_px(fn) -> CheckResult:
    """Check your ``directed_hausdorff_px`` (exercise of
    notebooks/05_hausdorff_calibration.ipynb)."""
    return check("directed_hausdorff_px", fn)


# ----------------------------------------------------------------- typical mistakes


def _interpolated_dt(points_uv, mask):
    from scipy.ndimage import distance_transform_edt, map_coordinates

    dt = distance_transform_edt(~np.asarray(mask, dtype=bool))
    P = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    return float(map_coordinates(dt, [P[:, 1], P[:, 0]], order=1, mode="nearest").max())


def _rounded_points(points_uv, mask):
    return directed_hausdorff_px(np.rint(np.asarray(points_uv, dtype=np.float64)), mask)


def _paper_typo(omega):
    # What the paper prints (SS IV-C): the coefficient of W^2 as (1 - cos |w|^2)/|w|^2,
    # the cosine of the squared angle instead of (1 - cos theta)/theta^2; the limit at 0.
    w = np.asarray(omega, float)
    th = float(np.linalg.norm(w))
    Wx = skew(w)
    if th < 1e-8:
        return np.eye(3) + Wx + 0.5 * Wx @ Wx
    return np.eye(3) + np.sin(th) / th * Wx + (1 - np.cos(th**2)) / th**2 * Wx @ Wx


def _paper_typo_verbatim(omega):
    # The paper's formula copied as printed, without a branch at 0 (NaN there).
    w = np.asarray(omega, float)
    th = float(np.linalg.norm(w))
    Wx = skew(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.eye(3) + np.sin(th) / th * Wx + (1 - np.cos(th**2)) / th**2 * Wx @ Wx


_PAPER_TYPO = "the paper's typo: (1 − cos ‖ω‖²)/‖ω‖² for (1 − cos ‖ω‖)/‖ω‖²"


def _no_one_minus(omega):
    # cos(theta^2)/theta^2: the cosine of the squared angle and the "1 -" dropped too.
    w = np.asarray(omega, float)
    th = float(np.linalg.norm(w))
    Wx = skew(w)
    if th < 1e-8:
        return np.eye(3) + Wx + 0.5 * Wx @ Wx
    return np.eye(3) + np.sin(th) / th * Wx + np.cos(th**2) / th**2 * Wx @ Wx


def _over_t(omega):
    # (1 - cos θ)/θ instead of /θ²: dimensionally wrong, right only at θ = 1 rad.
    w = np.asarray(omega, float)
    th = float(np.linalg.norm(w))
    Wx = skew(w)
    if th < 1e-8:
        return np.eye(3) + Wx
    return np.eye(3) + np.sin(th) / th * Wx + (1 - np.cos(th)) / th * Wx @ Wx


def _transposed_rotation(omega):
    return rodrigues(omega).T


def _nan_at_zero(omega):
    w = np.asarray(omega, float)
    th = float(np.linalg.norm(w))
    Wx = skew(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.eye(3) + np.sin(th) / th * Wx + (1 - np.cos(th)) / th**2 * Wx @ Wx


def _mean_distance(points_uv, mask):
    P = np.asarray(points_uv, float).reshape(-1, 2)
    if P.shape[0] == 0 or not np.any(mask):
        return directed_hausdorff_px(points_uv, mask)
    return float(np.mean([directed_hausdorff_px(p, mask) for p in P]))


def _uv_swapped(points_uv, mask):
    return directed_hausdorff_px(np.asarray(points_uv, float).reshape(-1, 2)[:, ::-1], mask)


def _symmetric(points_uv, mask):
    P = np.asarray(points_uv, float).reshape(-1, 2)
    there = directed_hausdorff_px(P, mask)
    rows, cols = np.nonzero(mask)
    if rows.size == 0 or P.shape[0] == 0:
        return there
    d2 = (cols[:, None] - P[None, :, 0]) ** 2 + (rows[:, None] - P[None, :, 1]) ** 2
    return float(max(there, np.sqrt(d2.min(axis=1)).max()))  # and back from the mask


# ----------------------------------------------------------------- test cases


_MASK = np.zeros((40, 60), bool)
_MASK[10:16, 20:30] = True
_MASK[30:34, 45:50] = True


# ----------------------------------------------------------------- registration


register(Exercise(
    "rodrigues", "05_hausdorff_calibration", "(omega)",
    "Return the 3x3 rotation matrix exp([omega]x) of the axis-angle vector omega (radians), "
    "exact for any angle and finite at omega = 0.",
    "R = I + sin(t)/t W + (1 - cos t)/t^2 W^2 with t = |omega| and W the cross-product "
    "matrix of omega (the paper prints this formula with typos). At t -> 0 use the limits "
    "1 and 1/2.",
    rodrigues,
    [("a small rotation about z", (np.array([0.0, 0.0, 0.02]),)),
     ("a general rotation of 1.3 rad", (np.array([0.5, -0.9, 0.7]),)),
     ("a rotation of about 1 rad", (np.array([0.6, 0.8, 0.0]),)),
     ("omega = 0", (np.zeros(3),))],
    [(_paper_typo, _PAPER_TYPO),
     (_paper_typo_verbatim, _PAPER_TYPO),
     (_no_one_minus, "cos(‖ω‖²)/‖ω‖²: the coefficient of W² is (1 − cos ‖ω‖)/‖ω‖² (one "
                     "minus the cosine, of the angle itself)"),
     (_over_t, "the second-order term is (1 − cos ‖ω‖)/‖ω‖² W², not (1 − cos ‖ω‖)/‖ω‖ W²"),
     (_transposed_rotation, "the matrix is transposed (the sign of the sin term is flipped)"),
     (_nan_at_zero, "at omega = 0 the formula divides 0 by 0: handle the limit")],
    rtol=1e-6, atol=1e-9))

register(Exercise(
    "directed_hausdorff_px", "05_hausdorff_calibration", "(points_uv, mask)",
    "points_uv (N, 2) are projected points (u = column, v = row), mask a 2-D bool "
    "obstacle mask. Return the directed Hausdorff distance from the points to the mask: "
    "the largest, over the points, of the distance to the nearest True pixel [px].",
    "For each point take the minimum distance to all True pixels (np.nonzero gives rows, "
    "cols), then the maximum over points. Directed: only from the points to the mask.",
    directed_hausdorff_px,
    [("points inside the mask", (np.array([[22.0, 12.0], [46.0, 31.0]]), _MASK)),
     ("points off to the side", (np.array([[5.0, 2.0], [58.0, 20.0], [25.0, 14.0]]), _MASK)),
     ("one far point", (np.array([[0.0, 39.0]]), _MASK)),
     ("a single point near one blob", (np.array([[31.0, 11.0]]), _MASK)),
     # Projected points land between pixel centres: rounding them first is a mistake.
     ("points between pixel centres", (np.array([[5.4, 2.6], [58.3, 20.7]]), _MASK))],
    [(_mean_distance, "the Hausdorff distance is the maximum over the points, not the mean"),
     (_interpolated_dt, "a distance transform read bilinearly at the points is the "
                        "loss's approximation (exact only at pixel centres): here the "
                        "exact distance to the nearest True pixel is asked"),
     (_rounded_points, "the points are rounded to whole pixels first: projected points lie "
                       "between pixel centres, measure from where they are"),
     (_uv_swapped, "u is the column and v the row of the mask"),
     (_symmetric, "directed: measure from the points to the mask only, not back")]))
