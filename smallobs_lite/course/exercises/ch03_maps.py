"""Exercises of ``notebooks/03_confidence_maps.ipynb``: ``gaussian_splat`` and
``project_pinhole``.
"""

from __future__ import annotations

import numpy as np

from ...geometry import so3_exp
from .core import CheckResult, Exercise, check, register

__all__ = ["gaussian_splat", "project_pinhole",
           "check_gaussian_splat", "check_project_pinhole"]

# ----------------------------------------------------------------- reference solutions
# Plain numpy, written to be read: ``solution(name)`` prints them.


def gaussian_splat(u, v, width, height, sigma=5.0):
    """(height, width) float32 map: at each pixel the largest exp(-r²/2σ²) over the
    anchors (column ``u``, row ``v``, integers)."""
    rows, cols = np.mgrid[0:height, 0:width]
    out = np.zeros((height, width), dtype=np.float32)
    for uu, vv in zip(np.asarray(u).ravel(), np.asarray(v).ravel(), strict=True):
        r2 = (cols - uu) ** 2 + (rows - vv) ** 2
        np.maximum(out, np.exp(-r2 / (2.0 * sigma**2)).astype(np.float32), out=out)
    return out


def project_pinhole(xyz, K, T_cam_lidar):
    """Pixel coordinates (N, 2) [u = column, v = row] of LiDAR points (N, 3) and a (N,)
    bool: in front of the camera (z > 0). The uv of the other points mean nothing."""
    P = np.asarray(xyz, dtype=np.float64)
    T = np.asarray(T_cam_lidar, dtype=np.float64)
    cam = P @ T[:3, :3].T + T[:3, 3]
    uvw = cam @ np.asarray(K, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / cam[:, 2:3]
    return uv, cam[:, 2] > 0


# ----------------------------------------------------------------- checkers


def check_gaussian_splat(fn) -> CheckResult:
    """Check your ``gaussian_splat`` (exercise of notebooks/03_confidence_maps.ipynb)."""
    return check("gaussian_splat", fn)


def check_project_pinhole(fn) -> CheckResult:
    """Check your ``project_pinhole`` (exercise of notebooks/03_confidence_maps.ipynb)."""
    return check("project_pinhole", fn)


# ----------------------------------------------------------------- comparing outputs


#: the Gaussian at 3 sigma: the chapter's C(q) may stop there (its +-3 sigma patch)
_TAIL = float(np.exp(-4.5))


def _same_splat(got, expected, rtol, atol) -> bool:
    """Maps agree within 3 sigma of an anchor (where the reference exceeds e^-4.5), and
    beyond it differ by at most that tail: a map cut at the +-3 sigma patch of the
    chapter's equation is as right as an uncut one."""
    g, e = np.asarray(got, dtype=np.float64), np.asarray(expected, dtype=np.float64)
    if g.shape != e.shape:
        return False
    near = e >= _TAIL - 1e-9
    return bool(np.allclose(g[near], e[near], rtol=rtol, atol=atol)
                and np.all(np.abs(g[~near] - e[~near]) <= _TAIL + 1e-6))


def _same_projection(got, expected, rtol, atol) -> bool:
    """(uv, valid) agree: the flags everywhere, uv only where ``expected`` flags valid
    (behind the camera the projection is meaningless, whatever a function returns)."""
    if not isinstance(got, (tuple, list)) or len(got) != 2:
        return False
    try:
        uv, ok = np.asarray(got[0], dtype=np.float64), np.asarray(got[1])
    except (TypeError, ValueError):
        return False
    ref_uv, ref_ok = np.asarray(expected[0], np.float64), np.asarray(expected[1], bool)
    if uv.shape != ref_uv.shape or not np.array_equal(ok, ref_ok):
        return False
    return bool(np.allclose(uv[ref_ok], ref_uv[ref_ok], rtol=rtol, atol=atol, equal_nan=True))


# ----------------------------------------------------------------- typical mistakes


def _summed_splat(u, v, width, height, sigma=5.0):
    rows, cols = np.mgrid[0:height, 0:width]
    out = np.zeros((height, width), np.float32)
    for uu, vv in zip(np.ravel(u), np.ravel(v), strict=True):
        out += np.exp(-((cols - uu) ** 2 + (rows - vv) ** 2) / (2.0 * sigma**2))
    return out


def _summed_clipped_splat(u, v, width, height, sigma=5.0):
    return np.minimum(_summed_splat(u, v, width, height, sigma), 1.0)


def _sigma_as_variance(u, v, width, height, sigma=5.0):
    return gaussian_splat(u, v, width, height, np.sqrt(sigma))  # exp(-r^2 / (2 sigma))


def _transposed_splat(u, v, width, height, sigma=5.0):
    big = gaussian_splat(v, u, max(width, height), max(width, height), sigma)
    return big[:height, :width]


def _sigma_squared_missing_half(u, v, width, height, sigma=5.0):
    return gaussian_splat(u, v, width, height, sigma / np.sqrt(2.0))


def _uv_swapped(xyz, K, T_cam_lidar):
    uv, ok = project_pinhole(xyz, K, T_cam_lidar)
    return uv[:, ::-1], ok


def _no_division(xyz, K, T):
    P = np.asarray(xyz, float)
    cam = P @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
    return (cam @ np.asarray(K).T)[:, :2], cam[:, 2] > 0


def _no_translation(xyz, K, T):
    T = np.array(T, dtype=np.float64)
    T[:3, 3] = 0.0
    return project_pinhole(xyz, K, T)


def _inverse_extrinsics(xyz, K, T):
    return project_pinhole(xyz, K, np.linalg.inv(np.asarray(T, float)))


def _all_valid(xyz, K, T):
    uv, _ = project_pinhole(xyz, K, T)
    return uv, np.ones(len(uv), bool)


# ----------------------------------------------------------------- test cases


_K = np.array([[700.0, 0, 320], [0, 700.0, 180], [0, 0, 1]])
_T_AXES = np.array([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], float)
_T = _T_AXES.copy()
_T[:3, :3] = so3_exp([0.03, -0.02, 0.01]) @ _T[:3, :3]
_T[:3, 3] = [0.05, -0.4, -0.25]
_PTS = np.array([[10.0, 1.0, -1.0], [25.0, -3.0, 0.2], [6.0, 0.0, 0.0], [-5.0, 1.0, 0.0],
                 [0.4, 0.1, 0.0]])


# ----------------------------------------------------------------- registration


register(Exercise(
    "gaussian_splat", "03_confidence_maps", "(u, v, width, height, sigma=5.0)",
    "Return a (height, width) float32 map whose value at each pixel is the largest "
    "exp(-r^2 / (2 sigma^2)) over the anchors at integer pixels (column u[k], row v[k]); "
    "r is the distance to the anchor in pixels. The map is 1 at every anchor.",
    "np.mgrid gives the row and column of every pixel; combine anchors with np.maximum so "
    "that overlapping Gaussians never exceed 1.",
    gaussian_splat,
    [("one anchor in the middle", (np.array([20]), np.array([12]), 40, 30, 5.0)),
     ("one anchor near the border", (np.array([1]), np.array([28]), 40, 30, 3.0)),
     ("two overlapping anchors", (np.array([10, 14]), np.array([10, 11]), 40, 30, 5.0)),
     ("no anchor", (np.zeros(0, int), np.zeros(0, int), 40, 30, 5.0))],
    [(_summed_splat, "overlapping Gaussians are added: the map exceeds 1 (take the "
                     "maximum)"),
     (_summed_clipped_splat, "overlapping Gaussians are added and clipped to 1 (the "
                             "authors' combine=\"sum\"): between two anchors the map is "
                             "higher than either Gaussian; the chapter's map takes their "
                             "maximum"),
     (_sigma_as_variance, "sigma is used as the variance, exp(-r^2 / (2 sigma)): sigma is "
                          "the standard deviation in pixels, exp(-r^2 / (2 sigma^2))"),
     (_transposed_splat, "rows and columns are swapped: u is the column, v the row"),
     (_sigma_squared_missing_half, "the falloff is exp(-r^2 / (2 sigma^2)): the factor 2 is "
                                   "missing")],
    rtol=1e-5, atol=1e-6, compare=_same_splat))

register(Exercise(
    "project_pinhole", "03_confidence_maps", "(xyz, K, T_cam_lidar)",
    "Project LiDAR points xyz (N, 3) with the 4x4 T_cam_lidar (LiDAR -> camera optical "
    "frame) and the 3x3 intrinsics K. Return uv (N, 2) in pixels (u = column, v = row) and "
    "a (N,) bool array that is True for points in front of the camera (z > 0). The uv of "
    "points flagged False are not checked (dividing by their z is fine).",
    "First x_cam = R x + t, then divide by the depth z_cam, then apply K. Points behind the "
    "camera must be flagged, since dividing by a negative z mirrors them into the image.",
    project_pinhole,
    [("points ahead of the car", (_PTS[:3], _K, _T)),
     ("a point behind the car", (_PTS[3:4], _K, _T)),
     ("a point beside the camera", (_PTS[4:5], _K, _T))],
    [(_no_division, "the perspective division by the depth z is missing"),
     (_no_translation, "the translation is missing: x_cam = R x + t, with t = "
                       "T_cam_lidar[:3, 3] (the camera sits away from the LiDAR)"),
     (_inverse_extrinsics, "T_cam_lidar maps LiDAR points to the camera: do not invert it"),
     (_all_valid, "points behind the camera (z <= 0) must be flagged invalid"),
     (_uv_swapped, "u and v are swapped: u is the column (from x_cam), v the row (from "
                   "y_cam)")],
    compare=_same_projection))
