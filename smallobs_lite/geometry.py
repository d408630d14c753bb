"""Rigid-body geometry and the pinhole projection used by every chapter.

Conventions, stated once for the whole package
----------------------------------------------
* LiDAR frame: x forward, y left, z up [m].
* Camera optical frame: x right, y down, z forward [m].
* ``T_cam_lidar`` (4, 4) maps homogeneous LiDAR points into the camera frame:
  ``X_cam = T_cam_lidar @ X_lidar``.
* Poses ``T_world_lidar`` map LiDAR points into the world frame.
* Rotation vectors ``omega`` (3,) are axis * angle [rad]; quaternions are stored
  ``[qx, qy, qz, qw]`` as in the Small Obstacle Dataset odometry files.
* The 6-vector ``xi = (nu, omega)`` of the calibration chapter is translation [m]
  followed by a rotation vector [rad], i.e. SO(3) x R^3, not the coupled se(3)
  exponential.

Explained in ``notebooks/00_setup_check.ipynb`` (frames) and
``notebooks/05_hausdorff_calibration.ipynb`` (exponential map, gradients).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import torch


__all__ = [
    "skew",
    "so3_exp",
    "so3_log",
    "se3",
    "se3_compose",
    "se3_inverse",
    "check_rigid",
    "is_rigid",
    "quat_to_matrix",
    "matrix_to_quat",
    "pose_from_odometry",
    "xi_to_matrix",
    "Projection",
    "project",
    "pixel_index",
    "atan2_f32",
    "distort_normalized",
    "so3_exp_torch",
    "skew_torch",
    "xi_to_matrix_torch",
    "se3_inverse_torch",
]

# Below this angle [rad] the closed-form coefficients sin(t)/t and (1-cos t)/t^2 lose
# precision; their Taylor series are exact to float64 round-off there.
_SMALL_ANGLE = 1e-4


def _as_vec3(v, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (..., 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def skew(omega) -> np.ndarray:
    """Skew-symmetric matrix ``[omega]x`` with ``skew(a) @ b == cross(a, b)``.

    Parameters
    ----------
    omega : (..., 3) array_like

    Returns
    -------
    (..., 3, 3) float64
    """
    w = _as_vec3(omega, "omega")
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def so3_exp(omega) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues' formula).

    ``R = I + (sin t / t) [w]x + ((1 - cos t) / t^2) [w]x^2`` with ``t = |w|``; the
    coefficients switch to their Taylor series below 1e-4 rad so that ``w = 0`` is exact.

    Parameters
    ----------
    omega : (..., 3) array_like
        Axis times angle [rad].

    Returns
    -------
    (..., 3, 3) float64 rotation matrices.
    """
    w = _as_vec3(omega, "omega")
    t2 = np.sum(w * w, axis=-1)
    t = np.sqrt(t2)
    small = t < _SMALL_ANGLE
    safe_t = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(safe_t) / safe_t)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - np.cos(safe_t)) / safe_t**2)
    k = skew(w)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_log(R) -> np.ndarray:
    """Rotation vector of a rotation matrix, the inverse of :func:`so3_exp`.

    Angles are returned in [0, pi]; near pi the axis is taken from the symmetric part
    of R, which stays accurate where the antisymmetric part vanishes.

    Parameters
    ----------
    R : (3, 3) array_like, a rotation matrix (checked).

    Returns
    -------
    (3,) float64 rotation vector [rad].
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R: expected shape (3, 3), got {R.shape}")
    _check_rotation(R, "R")
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    # atan2 of sin and cos stays accurate at every angle; arccos of the trace loses half
    # the digits near 0 and near pi.
    cos_t = (np.trace(R) - 1.0) / 2.0
    t = float(np.arctan2(np.linalg.norm(vee) / 2.0, cos_t))
    if t < _SMALL_ANGLE:
        # sin(t)/t ~ 1 - t^2/6: first-order accurate and exact at the identity.
        return vee / 2.0 * (1.0 + t * t / 6.0)
    if np.pi - t > 1e-3:
        return vee * (t / (2.0 * np.sin(t)))
    # Near pi the antisymmetric part vanishes; the symmetric part is exactly
    # cos(t) I + (1 - cos t) a a^T, so a a^T follows without approximation.
    A = ((R + R.T) / 2.0 - cos_t * np.eye(3)) / (1.0 - cos_t)
    col = int(np.argmax(np.diag(A)))
    axis = A[:, col] / np.sqrt(max(A[col, col], 1e-300))
    # Fix the sign with the (small) antisymmetric part when it is informative.
    if np.dot(axis, vee) < 0:
        axis = -axis
    return axis / np.linalg.norm(axis) * t


def se3(R=None, t=None) -> np.ndarray:
    """Build a 4x4 homogeneous transform from a rotation (3, 3) and translation (3,) [m]."""
    T = np.eye(4)
    if R is not None:
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (3, 3):
            raise ValueError(f"R: expected shape (3, 3), got {R.shape}")
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = _as_vec3(t, "t")
    return T


def _check_rotation(R: np.ndarray, name: str, tol: float = 1e-5) -> None:
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{name}: contains NaN or inf")
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > tol:
        raise ValueError(f"{name}: rotation part is not orthonormal (max |R R^T - I| = {err:.2e})")
    det = np.linalg.det(R)
    if det < 0:
        raise ValueError(f"{name}: rotation part is a reflection (det = {det:.3f})")


def check_rigid(T, name: str = "T", tol: float = 1e-5) -> np.ndarray:
    """Validate a 4x4 rigid transform and return it as float64.

    Raises ``ValueError`` naming ``name`` when the shape is wrong, a value is not finite,
    the rotation block is not orthonormal with det +1 (within ``tol``), or the last row
    is not ``[0, 0, 0, 1]``.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > tol:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    _check_rotation(T[:3, :3], name, tol)
    return T


def is_rigid(T, tol: float = 1e-5) -> bool:
    """True when :func:`check_rigid` accepts ``T``."""
    try:
        check_rigid(T, tol=tol)
    except ValueError:
        return False
    return True


def se3_compose(*Ts) -> np.ndarray:
    """Compose transforms left to right: ``se3_compose(A, B) == A @ B``."""
    out = np.eye(4)
    for i, T in enumerate(Ts):
        out = out @ check_rigid(T, f"T[{i}]")
    return out


def se3_inverse(T) -> np.ndarray:
    """Inverse of a rigid transform, ``[R^T, -R^T t]``, exact rather than ``np.linalg.inv``."""
    T = check_rigid(T)
    R, t = T[:3, :3], T[:3, 3]
    return se3(R.T, -R.T @ t)


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion ``[qx, qy, qz, qw]`` (normalised first).

    Raises ``ValueError`` for a zero or non-finite quaternion.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f"quaternion: expected shape (4,) [qx, qy, qz, qw], got {q.shape}")
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-8:
        raise ValueError(f"quaternion: norm {n} is zero or not finite")
    x, y, z, w = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R) -> np.ndarray:
    """Quaternion ``[qx, qy, qz, qw]`` with ``qw >= 0`` of a rotation matrix (Shepperd)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R: expected shape (3, 3), got {R.shape}")
    _check_rotation(R, "R")
    tr = np.trace(R)
    # Pick the largest of 4 candidate denominators so no division is near zero.
    cands = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def pose_from_odometry(v) -> np.ndarray:
    """4x4 pose from an odometry vector ``[tx, ty, tz, qx, qy, qz, qw]``."""
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (7,):
        raise ValueError(f"odometry: expected 7 values [tx, ty, tz, qx, qy, qz, qw], got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError("odometry: contains NaN or inf")
    return se3(quat_to_matrix(v[3:]), v[:3])


def xi_to_matrix(xi) -> np.ndarray:
    """4x4 transform of ``xi = (nu, omega)``: translation [m] then rotation vector [rad]."""
    xi = np.asarray(xi, dtype=np.float64)
    if xi.shape != (6,):
        raise ValueError(f"xi: expected shape (6,) (tx, ty, tz, wx, wy, wz), got {xi.shape}")
    return se3(so3_exp(xi[3:]), xi[:3])


# --------------------------------------------------------------------------- projection


@dataclass(frozen=True)
class Projection:
    """Result of :func:`project`.

    Attributes
    ----------
    uv : (N, 2) float64
        Pixel coordinates (u right, v down) [px], OpenCV convention: the centre of pixel
        column i is u = i. Meaningful only where ``valid``; :func:`pixel_index` rounds.
    depth : (N,) float64
        Depth along the camera's optical axis z [m].
    valid : (N,) bool
        In front of the camera (``depth > min_depth``), inside the image, and (with
        distortion) inside the radius where the lens model is monotonic.
    """

    uv: np.ndarray
    depth: np.ndarray
    valid: np.ndarray


def distort_normalized(xy: np.ndarray, dist) -> np.ndarray:
    """Apply OpenCV's radial-tangential model (k1, k2, p1, p2, k3) to normalised coordinates.

    Parameters
    ----------
    xy : (N, 2) normalised image coordinates ``(X/Z, Y/Z)``.
    dist : (5,) distortion coefficients in OpenCV order.
    """
    k1, k2, p1, p2, k3 = np.asarray(dist, dtype=np.float64)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def _monotonic_radius(dist, r_max: float = 3.0) -> float:
    """Largest normalised radius up to which the radial model r -> r*f(r) keeps increasing.

    Beyond it a strongly distorted lens model folds back and maps far-off-axis points
    into the image; those points must be reported invalid, not drawn.
    """
    k1, k2, _, _, k3 = np.asarray(dist, dtype=np.float64)
    r = np.linspace(0.0, r_max, 3001)
    rd = r * (1.0 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    bad = np.nonzero(np.diff(rd) <= 0)[0]
    return float(r[bad[0]]) if bad.size else float("inf")


def project(points_xyz, calib, T_cam_lidar=None, min_depth: float = 0.1) -> Projection:
    """Project LiDAR points into the image: the mapping phi(X, K, T) of the paper (§III-B).

    Parameters
    ----------
    points_xyz : (N, 3) or (N, >=3) array_like
        LiDAR-frame points [m]; extra columns (intensity, ring) are ignored.
    calib : :class:`smallobs_lite.data.Calibration` (or any object with ``K``, ``width``,
        ``height``, ``distortion`` and ``T_cam_lidar``)
        Intrinsics, image size, optional distortion and the default ``T_cam_lidar``.
    T_cam_lidar : (4, 4) array_like, optional
        Overrides ``calib.T_cam_lidar`` (e.g. the coarse estimate).
    min_depth : float
        Points with camera depth <= this [m] are behind or too close to the camera.

    Returns
    -------
    Projection
        ``uv`` (N, 2) [px], ``depth`` (N,) [m], ``valid`` (N,) bool. Non-finite input points
        are reported invalid (never NaN pixels where ``valid``).

    Explained in ``notebooks/00_setup_check.ipynb`` and used from chapter 03 on.
    """
    P = np.asarray(points_xyz, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points_xyz: expected shape (N, 3) or (N, 5), got {P.shape}")
    T = check_rigid(calib.T_cam_lidar if T_cam_lidar is None else T_cam_lidar, "T_cam_lidar")
    X = P[:, :3] @ T[:3, :3].T + T[:3, 3]
    depth = X[:, 2]
    finite = np.all(np.isfinite(X), axis=1)
    front = finite & (depth > min_depth)
    safe_z = np.where(front, depth, 1.0)
    xy = np.where(front[:, None], X[:, :2] / safe_z[:, None], 0.0)
    ok = front.copy()
    if calib.distortion is not None and np.any(calib.distortion):
        r = np.hypot(xy[:, 0], xy[:, 1])
        ok &= r < _monotonic_radius(calib.distortion)
        xy = distort_normalized(xy, calib.distortion)
    K = calib.K
    u = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
    v = K[1, 1] * xy[:, 1] + K[1, 2]
    uv = np.stack([u, v], axis=1)
    # OpenCV convention: pixel (i, j) is centred on integer coordinates (u=i, v=j) and
    # covers [i - 0.5, i + 0.5); see pixel_index.
    inside = (u >= -0.5) & (u < calib.width - 0.5) & (v >= -0.5) & (v < calib.height - 0.5)
    return Projection(uv=uv, depth=depth, valid=ok & inside)


def pixel_index(uv) -> np.ndarray:
    """Integer (column, row) of the pixel containing each projected point.

    Parameters
    ----------
    uv : (N, 2) float pixel coordinates from :func:`project` (pixel centres on integers).

    Returns
    -------
    (N, 2) int64 ``[col, row]``: index an image as ``img[row, col]``.
    """
    return np.floor(np.asarray(uv, dtype=np.float64) + 0.5).astype(np.int64)


# atan2_f32: fdlibm's single-precision arctangent (Sun Microsystems, 1993; the atan2f of
# glibc up to 2.40 and of newlib; FreeBSD's and musl's use a shorter polynomial). Per
# interval k = 0..4 of t = |y / x| (split at the breaks): the reduction
# t' = (p t - q) / (p + q t), i.e. t, (2t - 1)/(2 + t), (t - 1)/(1 + t),
# (t - 1.5)/(1 + 1.5 t), -1/t, each the same float32 operations as fdlibm's; then
# atan(centre) as hi + lo. One row per k, so one gather fetches all four.
_ATAN_BREAKS = tuple(np.float32(b) for b in (0.4375, 0.6875, 1.1875, 2.4375))
_ATAN_TABLE = np.array([[1, 0, 0.0, 0.0],
                        [2, 1, 4.6364760399e-01, 5.0121582440e-09],
                        [1, 1, 7.8539812565e-01, 3.7748947079e-08],
                        [1, 1.5, 9.8279368877e-01, 3.4473217170e-08],
                        [0, 1, 1.5707962513e+00, 7.5497894159e-08]], np.float32)
_ATAN_ROWS = _ATAN_TABLE.view(np.complex128).ravel()  # 16 bytes: one row of four float32
_ATAN_POLY = tuple(np.float32(c) for c in (
    3.3333334327e-01, -2.0000000298e-01, 1.4285714924e-01, -1.1111110449e-01,
    9.0908870101e-02, -7.6918758452e-02, 6.6610731184e-02, -5.8335702866e-02,
    4.9768779427e-02, -3.6531571299e-02, 1.6285819933e-02))
_F32_PI = np.float32(3.1415927410e+00)
_F32_PI_2 = np.float32(1.5707963705e+00)
_F32_PI_4 = np.float32(7.8539818525e-01)
_F32_PI_LO = np.float32(-8.7422776573e-08)


def _atan_f32_nonneg(t: np.ndarray) -> np.ndarray:
    """fdlibm's atanf of finite t >= 0 (1-D float32), in float32 operations only."""
    k = (t >= _ATAN_BREAKS[0]).view(np.int8)
    for b in _ATAN_BREAKS[1:]:
        k = k + (t >= b).view(np.int8)
    row = _ATAN_ROWS.take(k).view(np.float32).reshape(-1, 4)
    p, q = row[:, 0], row[:, 1]
    x = p * t
    x -= q
    den = q * t
    den += p
    x /= den
    z = x * x
    w = z * z
    a = _ATAN_POLY
    # fdlibm's split of the degree-11 polynomial into its odd and even parts, in its order
    s1 = w * a[10]
    s1 += a[8]
    for c in (a[6], a[4], a[2], a[0]):
        s1 *= w
        s1 += c
    s1 *= z
    s2 = w * a[9]
    s2 += a[7]
    for c in (a[5], a[3], a[1]):
        s2 *= w
        s2 += c
    s2 *= w
    s1 += s2
    s1 *= x
    s1 -= row[:, 3]
    s1 -= x
    r = row[:, 2] - s1
    big = t >= np.float32(2.0 ** 25)
    if big.any():
        r[big] = _ATAN_TABLE[4, 2] + _ATAN_TABLE[4, 3]
    tiny = t < np.float32(2.0 ** -29)
    if tiny.any():
        r[tiny] = t[tiny]
    return r


def atan2_f32(y, x) -> np.ndarray:
    """float32 ``atan2(y, x)`` [rad] in [-pi, pi], the same bits on every CPU and system.

    numpy's ``arctan2`` calls the C library on most CPUs but Intel's SVML on AVX-512 ones,
    and C libraries differ (glibc 2.41 made its ``atan2f`` correctly rounded): the same
    float32 inputs give azimuths a last bit apart, and the LiDAR stage's ring order and
    breakpoint decisions can follow them. This is fdlibm's ``atan2f`` (the C library's of
    glibc up to 2.40 and newlib; within 1.5 ulp of the exact value) written in numpy
    float32 additions, multiplications and divisions, which IEEE 754 rounds alike
    everywhere (in its default mode: a thread that flushes subnormals to zero gets other
    results for subnormal ones). Checked bit for bit against x86-64 glibc 2.36's
    ``atan2f`` on random, edge and special values (``tests/test_geometry.py``), so there
    it changes nothing. ``pi`` is float32's, a little above pi: ``atan2_f32(-0.0, -1)``
    is ``-pi``.

    Parameters
    ----------
    y, x : array_like, broadcast together; cast to float32.

    Returns
    -------
    float32 ndarray of the broadcast shape. Special values as C99's ``atan2``
    (signed zeros, infinities; NaN in, NaN out).

    Explained in ``notebooks/00_setup_check.ipynb`` ("Same results on another CPU"); the
    azimuths it gives order each ring in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    with np.errstate(over="ignore"):  # float64 beyond float32's range: +-inf, as a cast
        y = np.asarray(y, dtype=np.float32)
        x = np.asarray(x, dtype=np.float32)
    if y.shape != x.shape:
        y, x = np.broadcast_arrays(y, x)
    shape = y.shape
    y, x = np.ravel(y), np.ravel(x)
    hx, hy = x.view(np.int32), y.view(np.int32)
    ix = hx & np.int32(0x7FFFFFFF)  # the bits of |x|, |y|: fdlibm branches on them
    iy = hy & np.int32(0x7FFFFFFF)
    with np.errstate(all="ignore"):
        t = iy.view(np.float32) / ix.view(np.float32)
        special = ix.size > 0 and (min(ix.min(), iy.min()) == 0
                                   or max(ix.max(), iy.max()) >= 0x7F800000)
        if special:
            t[~np.isfinite(t)] = 0  # those results are set below
        z = _atan_f32_nonneg(t)
        e = iy - ix
        e >>= 23  # the difference of the exponents (fdlibm's k)
        if e.size and e.max() > 60:
            z[e > 60] = _F32_PI_2 + np.float32(0.5) * _F32_PI_LO
        if e.size and e.min() < -60:
            z[(e < -60) & (hx < 0)] = 0
        # x < 0: pi - (z - pi_lo); then y's sign, as the result is odd in y
        np.subtract(_F32_PI, z - _F32_PI_LO, out=z, where=hx < 0)
        bits = z.view(np.int32)
        bits ^= hy & np.int32(-0x80000000)
        r = z
        if special:
            neg_x, neg_y = hx < 0, hy < 0
            xinf, yinf = ix == 0x7F800000, iy == 0x7F800000

            def signed(v):
                return np.where(neg_y, -v, v)

            corner = np.where(neg_x, np.float32(3.0) * _F32_PI_4, _F32_PI_4)
            r = np.where(yinf, signed(_F32_PI_2), r)
            r = np.where(xinf, signed(np.where(yinf, corner,
                                               np.where(neg_x, _F32_PI, np.float32(0)))), r)
            r = np.where(ix == 0, signed(_F32_PI_2), r)
            r = np.where(iy == 0, np.where(neg_x, signed(_F32_PI), y), r)
            r = np.where((ix > 0x7F800000) | (iy > 0x7F800000), x + y, r)
    return r.astype(np.float32, copy=False).reshape(shape)


# --------------------------------------------------------------------------- torch


def skew_torch(omega: torch.Tensor) -> torch.Tensor:
    """Differentiable :func:`skew` for a (..., 3) tensor."""
    import torch

    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack(
        [zero, -z, y, z, zero, -x, -y, x, zero], dim=-1
    ).reshape(omega.shape[:-1] + (3, 3))


def so3_exp_torch(omega: torch.Tensor) -> torch.Tensor:
    """Differentiable Rodrigues map with a finite gradient at ``omega = 0``.

    The unit-axis form ``omega / |omega|`` has an undefined (NaN) gradient at zero, which
    is exactly where a calibration refinement starts. Here the coefficients are functions
    of ``t^2`` and fall back to their Taylor series below 1e-4 rad; ``torch.where`` is fed
    a safe angle in the unused branch so no NaN reaches the backward pass.

    Parameters
    ----------
    omega : (..., 3) tensor, rotation vector [rad].

    Returns
    -------
    (..., 3, 3) tensor.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    import torch

    t2 = (omega * omega).sum(-1)
    small = t2 < _SMALL_ANGLE**2
    t2_safe = torch.where(small, torch.ones_like(t2), t2)
    t = torch.sqrt(t2_safe)
    a = torch.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, torch.sin(t) / t)
    b = torch.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - torch.cos(t)) / t2_safe)
    K = skew_torch(omega)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand(K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


def xi_to_matrix_torch(xi: torch.Tensor) -> torch.Tensor:
    """Differentiable :func:`xi_to_matrix` for a (..., 6) tensor ``(nu, omega)``."""
    import torch

    R = so3_exp_torch(xi[..., 3:])
    top = torch.cat([R, xi[..., :3, None]], dim=-1)
    bottom = torch.zeros(xi.shape[:-1] + (1, 4), dtype=xi.dtype, device=xi.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def se3_inverse_torch(T: torch.Tensor) -> torch.Tensor:
    """Differentiable rigid inverse ``[R^T, -R^T t]`` of (..., 4, 4) tensors."""
    import torch

    R = T[..., :3, :3]
    t = T[..., :3, 3:]
    Rt = R.transpose(-1, -2)
    top = torch.cat([Rt, -Rt @ t], dim=-1)
    return torch.cat([top, T[..., 3:, :]], dim=-2)
