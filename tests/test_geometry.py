"""Geometry: exp/log maps, SE(3), quaternions, projection (vs scipy, OpenCV and by hand)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from smallobs_lite.data import Calibration
from smallobs_lite.geometry import (
    atan2_f32,
    check_rigid,
    is_rigid,
    matrix_to_quat,
    pose_from_odometry,
    project,
    quat_to_matrix,
    se3,
    se3_compose,
    se3_inverse,
    se3_inverse_torch,
    skew,
    so3_exp,
    so3_exp_torch,
    so3_log,
    xi_to_matrix,
    xi_to_matrix_torch,
)

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
rotvec = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=3, max_size=3).map(np.array)
small_rotvec = st.lists(st.floats(-1e-5, 1e-5, allow_nan=False), min_size=3, max_size=3).map(
    np.array)


def test_skew_is_cross_product():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 4.0, -1.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))
    np.testing.assert_allclose(skew(a), -skew(a).T)


def test_so3_exp_known_values():
    R = so3_exp([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(so3_exp([0.0, 0.0, 0.0]), np.eye(3))


@given(rotvec)
@settings(max_examples=200, deadline=None)
def test_so3_exp_matches_scipy_and_is_orthonormal(w):
    R = so3_exp(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@given(small_rotvec)
@settings(max_examples=100, deadline=None)
def test_so3_exp_small_angles_match_scipy(w):
    np.testing.assert_allclose(so3_exp(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-15)


@given(rotvec)
@settings(max_examples=200, deadline=None)
# 0.0007 rad short of pi: arccos of the trace lost half the digits there (found by
# hypothesis; so3_log now takes the angle from atan2 and the axis from the exact formula).
@example(np.array([1.5078125, 1.50390625, 2.30859375]))
@example(np.array([0.0, 0.0, np.pi - 1e-7]))
def test_so3_log_round_trip(w):
    t = np.linalg.norm(w)
    if t > np.pi:  # log returns the equivalent vector with angle in [0, pi]
        w = w / t * (t - 2 * np.pi)
    np.testing.assert_allclose(so3_exp(so3_log(so3_exp(w))), so3_exp(w), atol=1e-9)
    np.testing.assert_allclose(so3_log(so3_exp(w)), Rotation.from_matrix(so3_exp(w)).as_rotvec(),
                               atol=1e-6)


def test_so3_log_near_pi():
    for axis in ([1, 0, 0], [0, 1, 0], [1, 1, 1], [0.2, -0.7, 0.4]):
        a = np.array(axis, float) / np.linalg.norm(axis)
        w = a * (np.pi - 1e-7)
        np.testing.assert_allclose(so3_exp(so3_log(so3_exp(w))), so3_exp(w), atol=1e-6)


@given(rotvec, st.lists(finite, min_size=3, max_size=3))
@settings(max_examples=100, deadline=None)
def test_se3_inverse_and_compose(w, t):
    T = se3(so3_exp(w), t)
    np.testing.assert_allclose(se3_compose(T, se3_inverse(T)), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(se3_inverse(T), np.linalg.inv(T), atol=1e-8)


def test_check_rigid_rejects_bad_transforms():
    T = np.eye(4)
    T[0, 0] = 1.2
    with pytest.raises(ValueError, match="not orthonormal"):
        check_rigid(T, "T_cam_lidar")
    R = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="reflection"):
        check_rigid(se3(R), "T")
    bad = np.eye(4)
    bad[3, 0] = 1
    with pytest.raises(ValueError, match="last row"):
        check_rigid(bad)
    with pytest.raises(ValueError, match="4x4"):
        check_rigid(np.eye(3))
    nan = np.eye(4)
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        check_rigid(nan, "pose")
    assert is_rigid(np.eye(4)) and not is_rigid(T)


@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4))
@settings(max_examples=200, deadline=None)
def test_quaternion_round_trip_and_scipy(q):
    q = np.array(q)
    if np.linalg.norm(q) < 1e-3:
        return
    R = quat_to_matrix(q)
    np.testing.assert_allclose(R, Rotation.from_quat(q).as_matrix(), atol=1e-10)
    q2 = matrix_to_quat(R)
    qn = q / np.linalg.norm(q)
    assert min(np.abs(q2 - qn).max(), np.abs(q2 + qn).max()) < 1e-8
    assert q2[3] >= 0


def test_quaternion_errors_and_odometry():
    with pytest.raises(ValueError, match="norm"):
        quat_to_matrix([0, 0, 0, 0])
    with pytest.raises(ValueError, match="7 values"):
        pose_from_odometry([1, 2, 3])
    T = pose_from_odometry([1.0, 2.0, 3.0, 0.0, 0.0, np.sin(0.25), np.cos(0.25)])
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(so3_log(T[:3, :3]), [0, 0, 0.5], atol=1e-12)


def test_xi_to_matrix_is_translation_then_rotation():
    T = xi_to_matrix([1.0, 2.0, 3.0, 0.0, 0.0, np.pi])
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [-1, 0, 0], atol=1e-12)


# ----------------------------------------------------------------------------- torch


def test_so3_exp_torch_matches_numpy():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(50, 3))
    w[:5] *= 1e-6
    w[5] = 0
    out = so3_exp_torch(torch.tensor(w)).numpy()
    np.testing.assert_allclose(out, so3_exp(w), atol=1e-12)


def test_so3_exp_torch_gradient_finite_at_zero():
    w = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    v = torch.tensor([0.3, -1.0, 2.0], dtype=torch.float64)
    loss = (so3_exp_torch(w) @ v).sum()
    loss.backward()
    assert torch.all(torch.isfinite(w.grad))
    # d/dw (R v) at 0 is -[v]x, so the gradient of sum(R v) is cross(v, 1) summed: v x 1.
    expected = np.cross(v.numpy(), np.ones(3))
    np.testing.assert_allclose(w.grad.numpy(), expected, atol=1e-12)


def test_so3_exp_torch_gradcheck_away_from_and_at_zero():
    for w0 in ([0.0, 0.0, 0.0], [0.3, -0.2, 0.9], [1e-6, 0, 0]):
        w = torch.tensor(w0, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(so3_exp_torch, (w,), eps=1e-7, atol=1e-6)


def test_xi_and_inverse_torch():
    xi = torch.tensor([0.1, -0.2, 0.3, 0.05, 0.4, -0.1], dtype=torch.float64)
    T = xi_to_matrix_torch(xi)
    np.testing.assert_allclose(T.numpy(), xi_to_matrix(xi.numpy()), atol=1e-12)
    np.testing.assert_allclose((se3_inverse_torch(T) @ T).numpy(), np.eye(4), atol=1e-12)


# ----------------------------------------------------------------------------- projection


def _cam(width=640, height=480, dist=None):
    K = [[500.0, 0, 320.0], [0, 480.0, 240.0], [0, 0, 1]]
    # LiDAR x fwd, y left, z up -> camera x right, y down, z fwd.
    T = [[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]]
    return Calibration(K=K, T_cam_lidar=T, width=width, height=height, distortion=dist)


def test_project_by_hand():
    cal = _cam()
    # A point 10 m ahead, 1 m left, 0.5 m up: camera (x, y, z) = (-1, -0.5, 10).
    pr = project(np.array([[10.0, 1.0, 0.5], [5.0, 0.0, 0.0]]), cal)
    np.testing.assert_allclose(pr.uv[0], [320 - 500 * 0.1, 240 - 480 * 0.05])
    np.testing.assert_allclose(pr.uv[1], [320, 240])
    np.testing.assert_allclose(pr.depth, [10.0, 5.0])
    assert pr.valid.tolist() == [True, True]


def test_project_validity_behind_outside_nan():
    cal = _cam()
    pts = np.array([
        [-5.0, 0.0, 0.0],      # behind
        [1.0, -10.0, 0.0],     # far right: outside the image
        [np.nan, 0.0, 0.0],    # not finite
        [0.05, 0.0, 0.0],      # closer than min_depth
        [3.0, 0.0, 0.0],       # fine
    ])
    pr = project(pts, cal)
    assert pr.valid.tolist() == [False, False, False, False, True]
    assert np.all(np.isfinite(pr.uv))
    with pytest.raises(ValueError, match="points_xyz"):
        project(np.zeros((3, 2)), cal)


def test_project_with_distortion_matches_opencv():
    dist = [-0.10, -0.04, 0.0006, -0.004, 0.43]
    cal = _cam(dist=dist)
    rng = np.random.default_rng(1)
    pts = np.stack([rng.uniform(2, 40, 500), rng.uniform(-8, 8, 500), rng.uniform(-2, 2, 500)], 1)
    pr = project(pts, cal)
    T = cal.T_cam_lidar
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(pts[pr.valid], rvec, T[:3, 3], cal.K, np.array(dist))
    np.testing.assert_allclose(pr.uv[pr.valid], uv[:, 0, :], atol=1e-6)
    assert pr.valid.sum() > 100


def test_project_distortion_fold_back_is_invalid():
    # k1 strongly negative: the radial model folds back near r = 1/sqrt(3|k1|) ~ 0.58,
    # so a point far off axis would land inside the image if not rejected.
    cal = _cam(dist=[-1.0, 0.0, 0.0, 0.0, 0.0])
    far_off_axis = np.array([[1.0, -1.2, 0.0]])  # normalised x = 1.2
    assert not project(far_off_axis, cal).valid[0]


def test_pixel_convention_centres_on_integers():
    from smallobs_lite.geometry import pixel_index

    cal = _cam(width=4, height=3)
    cal.K[:2, 2] = [0.0, 0.0]  # principal point on pixel (0, 0)'s centre
    # x_cam = -y_lidar, so LiDAR y = -u z / fx puts the point at pixel coordinate u.
    u = np.array([-0.6, -0.4, 0.49, 3.4, 3.6])
    pts = np.stack([np.full(5, 10.0), -u * 10 / 500.0, np.zeros(5)], 1)
    pr = project(pts, cal)
    np.testing.assert_allclose(pr.uv[:, 0], u, atol=1e-12)
    assert pr.valid.tolist() == [False, True, True, True, False]
    assert pixel_index(pr.uv)[1:4, 0].tolist() == [0, 0, 3]


def test_project_uses_override_extrinsics():
    cal = _cam()
    T2 = cal.T_cam_lidar.copy()
    T2[0, 3] = 1.0  # camera x shifted by 1 m
    p = np.array([[10.0, 0.0, 0.0]])
    assert project(p, cal, T_cam_lidar=T2).uv[0, 0] == pytest.approx(320 + 50.0)


# glibc 2.36's atan2f (fdlibm's), bit patterns of the float32 results: special values,
# the interval breaks of its reduction, tiny and huge ratios, every quadrant.
ATAN2F_GLIBC_2_36 = [
    (1.0, 1.0, 0x3f490fdb), (3.0, -4.0, 0x401fe0bc), (-0.5, 0.25, 0xbf8db70d),
    (-2.0, -7.0, 0xc0374031), (0.4375, 1.0, 0x3ed32776), (0.6875, 1.0, 0x3f1a2f81),
    (1.1875, 1.0, 0x3f5ef387), (2.4375, 1.0, 0x3f973ab9), (2.0**25, 1.0, 0x3fc90fdb),
    (2.0**-29, 1.0, 0x31000000), (2.0**-30, -1.0, 0x40490fdb), (1e-40, 3.0, 0x00005ceb),
    (5.0, 1e-30, 0x3fc90fdb), (12.34, 56.78, 0x3e5b2364), (-33.3, 0.001, 0xbfc90edf),
    (0.0, -1.0, 0x40490fdb), (-0.0, -1.0, 0xc0490fdb), (-0.0, 2.0, 0x80000000),
    (1.0, 0.0, 0x3fc90fdb), (-1.0, -0.0, 0xbfc90fdb), (np.inf, np.inf, 0x3f490fdb),
    (-np.inf, -np.inf, 0xc016cbe4), (1.0, -np.inf, 0x40490fdb), (-1.0, np.inf, 0x80000000),
    (np.inf, -3.0, 0x3fc90fdb),
]


def test_atan2_f32_is_glibc_atan2f_bit_for_bit():
    y = np.array([p[0] for p in ATAN2F_GLIBC_2_36], np.float32)
    x = np.array([p[1] for p in ATAN2F_GLIBC_2_36], np.float32)
    want = np.array([p[2] for p in ATAN2F_GLIBC_2_36], np.uint32)
    got = atan2_f32(y, x)
    assert got.dtype == np.float32 and got.shape == y.shape
    np.testing.assert_array_equal(got.view(np.uint32), want)
    assert np.isnan(atan2_f32(np.nan, 1.0)) and np.isnan(atan2_f32(1.0, np.nan))
    assert atan2_f32(np.zeros((2, 3)), 1.0).shape == (2, 3)
    assert atan2_f32(np.zeros(0), np.zeros(0)).shape == (0,)


def _atan2_fixed_inputs():
    """The same float32 pairs on every system, made by integer arithmetic (no generator
    whose stream could change): hashed bit patterns (every exponent, subnormals,
    infinities, NaNs), coordinates of -80..80 m on a 2^-24 grid, and ratios a few ulps
    either side of each interval break, in every quadrant. 528,176 pairs."""
    k = np.arange(1 << 18, dtype=np.uint64)
    mask = np.uint64(0xFFFFFFFF)
    ys = [((k * np.uint64(2654435761) + np.uint64(12345)) & mask).astype(np.uint32)
          .view(np.float32)]
    xs = [((k * np.uint64(2246822519) + np.uint64(777)) & mask).astype(np.uint32)
          .view(np.float32)]
    m = (k * np.uint64(40503)) % np.uint64(1 << 24)
    n = (k * np.uint64(9973) + np.uint64(5)) % np.uint64(1 << 24)
    ys.append((m.astype(np.float64) * 160 / 2**24 - 80).astype(np.float32))
    xs.append((n.astype(np.float64) * 160 / 2**24 - 80).astype(np.float32))
    breaks = np.array([0.4375, 0.6875, 1.1875, 2.4375, 2.0**25, 2.0**-29], np.float32)
    t = (breaks.view(np.int32)[:, None] + np.arange(-40, 41, dtype=np.int32)).ravel()
    for sx in (1.0, -1.0, 3.0, -0.01):
        for sy in (1.0, -1.0):
            ys.append(t.view(np.float32) * np.float32(sy * abs(sx)))
            xs.append(np.full(t.size, sx, np.float32))
    return np.concatenate(ys), np.concatenate(xs)


#: sha256 of ``atan2_f32(*_atan2_fixed_inputs())``'s bits: x86-64 glibc 2.36's atan2f
#: gave the same digest (test below), so this pins fdlibm's results on any system.
ATAN2F_FIXED_DIGEST = "47259c2f357e61be067934788c255189cc00803d9d3548d0d52191bb3d3692c0"


def test_atan2_f32_is_within_1_5_ulp_and_fdlibm_bit_for_bit_on_528176_pairs():
    """Everywhere: the fixed pairs' results hash to glibc 2.36's (a wrong coefficient or
    a float64 polynomial moves thousands of them), and are within 1.5 ulp of the float64
    arctangent (fdlibm's float atanf reaches 1.42 ulp). On x86-64 glibc before 2.41
    (fdlibm's atan2f, compiled without fused multiply-adds), also identical to the C
    library pair by pair, through numpy's baseline kernels in a child process (numpy's
    AVX-512 ones call SVML instead)."""
    import hashlib
    import platform
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from smallobs_lite.cpu import narrowed_dispatch_env

    y, x = _atan2_fixed_inputs()
    assert y.size == 528_176
    got = atan2_f32(y, x)
    assert hashlib.sha256(got.view(np.uint32).tobytes()).hexdigest() == ATAN2F_FIXED_DIGEST
    fin = np.isfinite(y) & np.isfinite(x)
    exact = np.arctan2(y[fin].astype(np.float64), x[fin].astype(np.float64))
    ulp = np.spacing(np.abs(got[fin])).astype(np.float64)
    err = np.abs(got[fin] - exact) / np.maximum(ulp, np.float64(2.0**-149))
    assert err.max() <= 1.5, err.max()
    lib, ver = platform.libc_ver()
    if (platform.machine() != "x86_64" or lib != "glibc"
            or tuple(int(v) for v in ver.split(".")[:2]) >= (2, 41)):
        return  # another C library: the digest above is the check
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); "
            "from tests.test_geometry import _atan2_fixed_inputs as f; y, x = f(); "
            "np.save(sys.argv[2], np.arctan2(y, x))")
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "libm.npy"
        subprocess.run([sys.executable, "-c", code, str(root), str(out)], check=True,
                       env=narrowed_dispatch_env(), timeout=300)
        libm = np.load(out, allow_pickle=False)
    same = (libm.view(np.uint32) == got.view(np.uint32)) | (np.isnan(libm) & np.isnan(got))
    assert same.all(), f"{np.count_nonzero(~same)} of {same.size} differ"


def test_the_lidar_stage_takes_its_azimuths_from_atan2_f32(monkeypatch):
    """An AVX-512 CPU's numpy arctan2 (SVML) moves a last bit here and there: stand-in, a
    perturbed arctan2. Neither the scan's azimuths (with every row valid, and with an
    invalid one) nor the plain loop's flags may follow it (they once did: one road of
    the 40 sample frames differed on an AMD Zen 5)."""
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.lidar.breakpoints import breakpoints_loop, ring_scan

    pts = sample_sequence("test", 0).read_points(0)
    holed = pts.copy()
    holed[7, :3] = np.nan  # another branch: the valid rows are picked first
    want = [ring_scan(p).azimuth.copy() for p in (pts, holed)]
    real = np.arctan2
    sub = pts[::40]  # the plain loop is slow: every 40th return, whose gaps it flags
    want_loop = breakpoints_loop(sub)

    calls = []

    def svml_like(y, x, *a, **k):
        calls.append(np.shape(y))
        r = real(y, x, *a, **k)
        return np.nextafter(r, np.inf).astype(r.dtype)

    monkeypatch.setattr(np, "arctan2", svml_like)
    assert not np.array_equal(np.arctan2(pts[:, 1], pts[:, 0]),
                              real(pts[:, 1], pts[:, 0]))
    calls.clear()
    for p, w in zip((pts, holed), want, strict=True):
        np.testing.assert_array_equal(ring_scan(p).azimuth, w)
    np.testing.assert_array_equal(breakpoints_loop(sub), want_loop)
    assert calls == []  # the loop's flags can survive a uniform shift: so, no call at all
