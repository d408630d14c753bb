"""Exercises of ``notebooks/02_breakpoint_geometry.ipynb``: ``predict_range`` and
``gradient_signs``.
"""

from __future__ import annotations

import numpy as np

from .core import CheckResult, Exercise, check, register

__all__ = ["predict_range", "gradient_signs",
           "check_predict_range", "check_gradient_signs"]

# ----------------------------------------------------------------- reference solutions
# Plain numpy, written to be read: ``solution(name)`` prints them.


def predict_range(d_i, d_next, theta):
    """Range of the next return if it lies on the line through the two previous ones."""
    d_i = np.asarray(d_i, dtype=np.float64)
    d_next = np.asarray(d_next, dtype=np.float64)
    denom = 2.0 * d_i * np.cos(theta) - d_next
    with np.errstate(divide="ignore", invalid="ignore"):
        d_p = d_i * d_next / denom
    # The line never meets the next ray: any real return is closer than "predicted".
    return np.where(denom > 0, d_p, np.inf)


def gradient_signs(d, theta, d_th=0.4):
    """G per return of one ring (ranges ``d`` in azimuth order, step ``theta``):
    sign(d[i+2] - d_p) where |d[i+2] - d_p| >= d_th, else 0; the first two are 0."""
    d = np.asarray(d, dtype=np.float64)
    G = np.zeros(d.shape, dtype=np.int8)
    if d.size < 3:
        return G
    d_p = predict_range(d[:-2], d[1:-1], theta)
    diff = d[2:] - d_p
    brk = np.abs(diff) >= d_th
    G[2:][brk] = np.sign(diff[brk]).astype(np.int8)
    return G


# ----------------------------------------------------------------- checkers


def check_predict_range(fn) -> CheckResult:
    """Check your ``predict_range`` (exercise of notebooks/02_breakpoint_geometry.ipynb)."""
    return check("predict_range", fn)


def check_gradient_signs(fn) -> CheckResult:
    """Check your ``gradient_signs`` (exercise of notebooks/02_breakpoint_geometry.ipynb)."""
    return check("gradient_signs", fn)


# ----------------------------------------------------------------- typical mistakes


def _swapped_prediction(d_i, d_next, theta):
    return predict_range(d_next, d_i, theta)


def _no_infinity(d_i, d_next, theta):
    d_i, d_next = np.asarray(d_i, float), np.asarray(d_next, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return d_i * d_next / (2.0 * d_i * np.cos(theta) - d_next)


def _degrees_as_radians(d_i, d_next, theta):
    return predict_range(d_i, d_next, np.radians(theta))


def _reversed_signs(d, theta, d_th=0.4):
    return -gradient_signs(d, theta, d_th)


def _flag_at_i(d, theta, d_th=0.4):
    G = gradient_signs(d, theta, d_th)
    return np.concatenate([G[2:], np.zeros(2, G.dtype)])


def _swapped_in_signs(d, theta, d_th=0.4):
    d = np.asarray(d, dtype=np.float64)
    G = np.zeros(d.shape, dtype=np.int8)
    if d.size >= 3:
        diff = d[2:] - predict_range(d[1:-1], d[:-2], theta)
        brk = np.abs(diff) >= d_th
        G[2:][brk] = np.sign(diff[brk])
    return G


def _no_infinity_in_signs(d, theta, d_th=0.4):
    d = np.asarray(d, dtype=np.float64)
    G = np.zeros(d.shape, dtype=np.int8)
    if d.size >= 3:
        diff = d[2:] - _no_infinity(d[:-2], d[1:-1], theta)
        brk = np.abs(diff) >= d_th
        G[2:][brk] = np.sign(diff[brk])
    return G


def _strict_threshold(d, theta, d_th=0.4):
    d = np.asarray(d, dtype=np.float64)
    G = np.zeros(d.shape, dtype=np.int8)
    if d.size >= 3:
        diff = d[2:] - predict_range(d[:-2], d[1:-1], theta)
        brk = np.abs(diff) > d_th
        G[2:][brk] = np.sign(diff[brk])
    return G


# ----------------------------------------------------------------- test cases


def _wall(angle_deg, dist=6.0, n=40, step_deg=0.2):
    """Ranges of a straight wall at perpendicular distance ``dist``, normal at angle."""
    az = np.radians(np.arange(n) * step_deg - n * step_deg / 2)
    return dist / np.cos(az - np.radians(angle_deg))


def _box_profile():
    d = _wall(0.0, 8.0, 60)
    d[25:33] -= 1.5  # a box 1.5 m in front of the wall
    return d


#: Returns 0.5 m behind and in front of a 4 m wall, theta = 0: the predictions from two
#: 4 m returns are exactly 4 (as d_i d_next / (2 d_i - d_next) and as 1 / (2/4 - 1/4)), so
#: the deviations are exactly d_th = 0.5 and ">=" and ">" differ; every other deviation
#: is at least 0.1 m from d_th.
_STEPS = np.array([4.0, 4.0, 4.0, 4.5, 4.0, 4.0, 4.0, 3.5, 4.0, 4.0, 4.0])


# ----------------------------------------------------------------- registration


register(Exercise(
    "predict_range", "02_breakpoint_geometry", "(d_i, d_next, theta)",
    "Return d_p, the range at which the next return would lie if it were on the straight "
    "line through the returns at ranges d_i and d_next (azimuth step theta, radians). "
    "Work on numpy arrays; where the line never meets the next ray return +inf.",
    "1/d along a straight line is a sinusoid in the azimuth: 1/d_p = 2 cos(theta)/d_next - "
    "1/d_i. Mind the order of d_i and d_next, and the sign of the denominator.",
    predict_range,
    [("a wall facing the sensor (equal ranges)", (np.full(3, 6.0), np.full(3, 6.0), 0.0035)),
     ("a wall seen obliquely", (np.array([5.0, 7.0, 9.0]), np.array([5.02, 7.05, 9.1]),
                                0.0035)),
     ("a large azimuth step, 10 degrees", (np.array([4.0, 6.0]), np.array([4.3, 5.5]),
                                           np.radians(10.0))),
     ("a line that never meets the next ray", (np.array([2.0, 3.0]), np.array([4.5, 7.0]),
                                               0.35))],
    [(_swapped_prediction, "d_i and d_next are swapped (the authors' scripts made this "
                           "mistake): the prediction is wrong on oblique surfaces"),
     (_no_infinity, "where the denominator is <= 0 the line never meets the next ray: "
                    "return +inf there, not a negative or infinite-signed range"),
     (_degrees_as_radians, "theta is in radians here")]))

register(Exercise(
    "gradient_signs", "02_breakpoint_geometry", "(d, theta, d_th=0.4)",
    "d holds the ranges of one ring in azimuth order with a constant step theta (radians). "
    "Return an int array G of the same length: G[i+2] = sign(d[i+2] - d_p) where "
    "|d[i+2] - d_p| >= d_th, d_p predicted from d[i] and d[i+1]; 0 elsewhere (and for "
    "the first two returns).",
    "Use your predict_range on the shifted arrays d[:-2] and d[1:-1]; the flag belongs "
    "to the third return of each triple.",
    gradient_signs,
    [("a flat wall (no breakpoint anywhere)", (_wall(30.0), np.radians(0.2))),
     ("a box in front of a wall", (_box_profile(), np.radians(0.2))),
     ("a box with a larger threshold", (_box_profile(), np.radians(0.2), 2.0)),
     ("a ring of two returns", (np.array([5.0, 5.0]), np.radians(0.2))),
     ("a deviation of exactly d_th (the boundary is a breakpoint)", (_STEPS, 0.0, 0.5)),
     ("a line that never meets the next ray (d_p = +inf)",
      (np.array([2.0, 4.5, 3.0, 3.0]), 0.35))],
    [(_reversed_signs, "sign of G reversed: G is -1 where the surface comes closer"),
     (_flag_at_i, "the flag is placed on the first return of the triple, not the third"),
     (_swapped_in_signs, "the prediction uses d_i and d_next swapped"),
     (_strict_threshold, "uses > where the rule is >= (the boundary case counts)"),
     (_no_infinity_in_signs, "where the prediction's denominator is <= 0 the line never "
                             "meets the next ray: d_p is +inf, so any real return is "
                             "closer and G is -1 (your predict_range must return +inf)")]))
