"""Hausdorff refinement of the extrinsics: maps, loss, recovery, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from scipy.spatial.distance import directed_hausdorff
from scipy.spatial.transform import Rotation

from smallobs_lite.data import T_CAM_LIDAR_AXES, Calibration
from smallobs_lite.extrinsics.loss import PackedSamples, distance_transform
from smallobs_lite.extrinsics.observability import observability
from smallobs_lite.extrinsics.refine import (
    CalibSample,
    extrinsic_error,
    hausdorff_loss,
    make_samples,
    pack_samples,
    perturb,
    refine_extrinsics,
)
from smallobs_lite.geometry import project, se3, so3_exp_torch

W, H = 640, 360
K = np.array([[350.0, 0, 320.0], [0, 350.0, 180.0], [0, 0, 1]])
#: The camera of these tests (the refinement takes the same Calibration as the projection).
CAM = Calibration(K=K, T_cam_lidar=T_CAM_LIDAR_AXES, width=W, height=H, source="test")


class _Cal:
    def __init__(self, T):
        self.K, self.T_cam_lidar, self.width, self.height, self.distortion = K, T, W, H, None


def box_scene(T_true, n_boxes=12, seed=0, spread=0.4):
    """Boxes on a ground plane 1.7 m below the LiDAR, 4-30 m ahead and within
    ``spread * x`` of the axis sideways; one sample per box: points on the box faces and
    the box's exact mask in the image."""
    rng = np.random.default_rng(seed)
    samples = []
    for i in range(n_boxes):
        x = rng.uniform(4, 30)
        y = rng.uniform(-spread, spread) * x
        size = rng.uniform(0.2, 0.5, 3)
        corners = np.array([[x + sx * size[0], y + sy * size[1], -1.7 + sz * size[2]]
                            for sx in (0, 1) for sy in (-0.5, 0.5) for sz in (0, 1)])
        pr = project(corners, _Cal(T_true))
        if not pr.valid.all():
            continue
        mask = np.zeros((H, W), np.uint8)
        hull = cv2.convexHull(np.round(pr.uv).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1)
        # Points across the front face (x = x) from edge to edge, as two rings crossing
        # the obstacle would hit it: the first and last returns lie on its edges.
        ys = y + np.linspace(-0.5, 0.5, 6) * size[1]
        zs = -1.7 + np.array([0.3, 0.9]) * size[2]
        pts = np.array([[x, yy, zz] for zz in zs for yy in ys])
        samples.append(CalibSample(points=pts, mask=mask.astype(bool),
                                   dt=distance_transform(mask.astype(bool)), index=i,
                                   rings=np.repeat([0, 1], len(ys))))
    return samples


T_TRUE = se3(T_CAM_LIDAR_AXES[:3, :3], [0.05, -0.45, -0.25])


def test_rotation_map_matches_scipy_and_has_finite_gradient_at_zero():
    rng = np.random.default_rng(0)
    for w in rng.normal(size=(20, 3)):
        R = so3_exp_torch(torch.tensor(w)).numpy()
        np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    w = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    s = box_scene(T_TRUE)
    from smallobs_lite.geometry import xi_to_matrix_torch

    nu = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    T = xi_to_matrix_torch(torch.cat([nu, w])) @ torch.tensor(perturb(T_TRUE,
                                                                      np.random.default_rng(1)))
    loss = hausdorff_loss(s, CAM, T, "smooth")
    loss.backward()
    assert torch.isfinite(w.grad).all() and torch.isfinite(nu.grad).all()
    assert w.grad.abs().sum() > 0


def test_packed_once_the_loss_is_the_lists_at_every_pose():
    """Chapter 05 packs its samples once for a 303-point landscape: the same values as
    packing them per call, for every loss kind."""
    samples = box_scene(T_TRUE, seed=3)
    packed = pack_samples(samples, CAM)
    assert packed.n == len(samples)
    rng = np.random.default_rng(4)
    for _ in range(4):
        T = perturb(T_TRUE, rng, 2.0, 10.0)
        for kind in ("hard", "smooth", "mean"):
            assert hausdorff_loss(packed, CAM, T, kind) == hausdorff_loss(samples, CAM, T, kind)


def test_hard_loss_matches_scipy_directed_hausdorff():
    samples = box_scene(T_TRUE, seed=3)
    T = perturb(T_TRUE, np.random.default_rng(2), 2.0, 10.0)
    checked = 0
    for s in samples:
        pr = project(s.points, _Cal(T))
        assert pr.valid.all()
        mask_px = np.argwhere(s.mask)[:, ::-1].astype(float)  # (col, row) = (u, v)
        ref = directed_hausdorff(pr.uv, mask_px)[0]
        ours = hausdorff_loss([s], CAM, T, "hard")
        # Inside the mask the discrete set (pixel centres) and the interpolated distance
        # transform differ by up to half a pixel diagonal; the check is where it matters,
        # for points that miss the obstacle.
        if ref > 1.0:
            assert abs(ours - ref) <= 0.5, (ours, ref)
            checked += 1
    assert checked >= 3


def test_recovers_a_known_rotation_perturbation():
    """Rotation is recovered to about 0.1 deg; translation is not better than it started:
    with obstacle masks several pixels wide, a translation error of t moves far points by
    only f t / Z pixels and the loss is already zero (see the issue's closing note)."""
    samples = box_scene(T_TRUE, n_boxes=16, seed=5)
    before, after = [], []
    for seed in range(3):
        T0 = perturb(T_TRUE, np.random.default_rng(10 + seed), 2.0, 10.0, min_deg=1.0,
                     min_cm=3.0)
        # The paper's loss, unbounded: at this half-size camera the default bounds on weak
        # directions (tests/test_road_edges.py) would hold roll where it started.
        res = refine_extrinsics(samples, CAM, T0, loss="hard", max_iters=800, seed=seed,
                                weak_max=None, tz_sigmas=None)
        assert res.final_loss <= res.initial_loss / 5
        before.append(extrinsic_error(T0, T_TRUE))
        after.append(extrinsic_error(res.T, T_TRUE))
    rot_b, trans_b = np.median(np.array(before), axis=0)
    rot_a, trans_a = np.median(np.array(after), axis=0)
    assert rot_b > 0.8 and rot_a <= 0.2, (before, after)
    assert trans_a <= trans_b + 3.0


def test_never_worse_than_the_start_and_bad_inputs():
    samples = box_scene(T_TRUE, seed=7)
    res = refine_extrinsics(samples, CAM, T_TRUE, max_iters=60)
    assert res.final_loss <= res.initial_loss
    assert np.isfinite(res.T).all()
    with pytest.raises(ValueError, match="T_init"):
        refine_extrinsics(samples, CAM, np.diag([1.1, 1, 1, 1]))
    empty = CalibSample(points=np.zeros((0, 3)), mask=samples[0].mask, dt=samples[0].dt)
    with pytest.raises(ValueError, match="no usable frame"):
        refine_extrinsics([empty], CAM, T_TRUE)
    with pytest.warns(UserWarning, match="no points"):
        refine_extrinsics(samples[:2] + [empty], CAM, T_TRUE, max_iters=20)
    with pytest.raises(ValueError, match="empty"):
        distance_transform(np.zeros((4, 4), bool))
    line = np.stack([np.linspace(8, 20, 10), np.zeros(10), np.full(10, -1.5)], 1)
    col = CalibSample(points=line, mask=samples[0].mask, dt=samples[0].dt)
    res = refine_extrinsics([col], CAM, T_TRUE, max_iters=20)
    assert any("collinear" in f for f in res.flags)
    assert np.isfinite(res.T).all() and res.final_loss <= res.initial_loss
    with pytest.raises(ValueError, match="loss"):
        refine_extrinsics(samples, CAM, T_TRUE, loss="median")


def test_points_outside_and_behind_are_penalised():
    s = box_scene(T_TRUE, seed=9)[:1]
    behind = CalibSample(points=np.array([[-5.0, 0.0, 0.0]]), mask=s[0].mask, dt=s[0].dt)
    outside = CalibSample(points=np.array([[5.0, 20.0, 0.0]]), mask=s[0].mask, dt=s[0].dt)
    diag = np.hypot(W, H)
    assert hausdorff_loss([behind], CAM, T_TRUE, "hard") > diag
    far_out = hausdorff_loss([outside], CAM, T_TRUE, "hard")
    assert far_out > float(s[0].dt.max()) * 0.5


def _roll(T, deg):
    xi = np.zeros(6)
    xi[5] = np.radians(deg)
    from smallobs_lite.geometry import xi_to_matrix

    return xi_to_matrix(xi) @ T


def test_observability_names_roll_when_obstacles_are_all_ahead():
    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.02)
    wide = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.4)
    # At this half-size test camera (f = 350 px) a 0.1 deg roll moves the spread-out
    # boxes by ~0.2 px and the boxes straight ahead by ~0.04 px.
    o_n = observability(narrow, CAM, T_TRUE, min_shift_px=0.2)
    o_w = observability(wide, CAM, T_TRUE, min_shift_px=0.2)
    assert o_w.unobservable == [] and o_w.basis.shape == (6, 6)
    assert o_n.basis.shape[1] <= 5
    assert o_n.unobservable[-1].startswith(("+0.9", "-0.9")) and "roll" in \
        o_n.unobservable[-1].split("(moves")[0], o_n.unobservable
    assert o_n.shifts[-1] < o_w.shifts[-1] / 3
    # A correction inside the observable subspace is its own projection.
    xi = o_w.scale * o_w.basis[:, 0]
    np.testing.assert_allclose(o_w.project(xi), xi, atol=1e-12)


def test_freezing_keeps_an_unobservable_roll_where_it_started():
    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.02)
    T0 = _roll(T_TRUE, 1.0)
    res = refine_extrinsics(narrow, CAM, T0, max_iters=200, weak_max=0)
    assert any("unobservable (kept at T_init)" in f and "roll" in f for f in res.flags)
    E = res.T @ np.linalg.inv(T_TRUE)
    roll = np.degrees(Rotation.from_matrix(E[:3, :3]).as_rotvec())[2]
    assert abs(roll - 1.0) < 0.05, roll
    free = refine_extrinsics(narrow, CAM, T0, max_iters=200, weak_max=None)
    assert any("unobservable (left free)" in f for f in free.flags)
    bounded = refine_extrinsics(narrow, CAM, T0, max_iters=200)  # weak_max = 5 steps
    assert any("unobservable (within 5 steps of T_init)" in f for f in bounded.flags)


def test_a_single_point_leaves_four_directions_unobservable():
    s = box_scene(T_TRUE, seed=2)[0]
    one = CalibSample(points=s.points[:1], mask=s.mask, dt=s.dt, rings=s.rings[:1])
    ob = observability([one], CAM, T_TRUE)
    assert ob.directions.shape == (6, 6) and len(ob.unobservable) >= 4
    assert np.allclose(ob.shifts[2:], 0.0, atol=1e-9)
    for freeze in (False, True):
        res = refine_extrinsics([one], CAM, perturb(T_TRUE, np.random.default_rng(0)),
                                max_iters=40, weak_max=0 if freeze else None)
        assert np.isfinite(res.T).all() and res.final_loss <= res.initial_loss
        assert sum("unobservable" in f for f in res.flags) >= 4


def test_segment_centres_are_zero_at_the_true_extrinsics():
    """On the synthetic world, a scan line's two end points straddle its obstacle's row:
    the centre offset is ~0 px at the true T and follows a yaw error (0.3 deg = 3.7 px)."""
    from smallobs_lite.data.paths import sample_sequence

    seq = sample_sequence("test", 0)
    c = seq.calibration
    samples = make_samples(seq, select="truth", T_init=c.T_cam_lidar, edge=0.0)
    packed = PackedSamples(samples, c.width, c.height)
    assert packed.n_segments >= 10
    Kt = torch.tensor(c.K)
    at_true = packed.terms(Kt, torch.tensor(c.T_cam_lidar)).centre.numpy()
    xi = np.zeros(6)
    xi[4] = np.radians(0.3)
    from smallobs_lite.geometry import xi_to_matrix

    shifted = packed.terms(Kt, torch.tensor(xi_to_matrix(xi) @ c.T_cam_lidar)).centre.numpy()
    assert np.median(np.abs(at_true)) < 0.6, at_true
    assert np.median(np.abs(shifted)) > 2.5, shifted
    slack = packed.terms(Kt, torch.tensor(c.T_cam_lidar)).slack.numpy()
    assert slack.min() > -1.0  # inside up to the pixel-centre rasterisation


def test_the_refinement_ends_alike_on_another_cpu(tmp_path):
    """torch's kernels for other instruction sets round the loss's float sums otherwise,
    and 600 Adam steps with trimming carry that on: the refined extrinsics are not
    bit-identical across CPUs. Bound: a fifth of the refinement's accuracy targets
    (0.1 deg per axis, 2 cm), i.e. 0.02 deg and 0.2 cm between this process and one whose
    libraries run their plainest kernels (measured on a sample sequence: 0.002 deg and
    0.04 cm)."""
    import subprocess
    import sys

    from smallobs_lite.cli import main
    from smallobs_lite.cpu import narrowed_dispatch_env
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.extrinsics.refine import axis_errors

    seq = str(sample_sequence("test", 0).path)
    assert main(["calibrate", seq, "--out", str(tmp_path / "here.json")]) == 0
    subprocess.run([sys.executable, "-m", "smallobs_lite", "calibrate", seq, "--out",
                    str(tmp_path / "narrowed.json")], env=narrowed_dispatch_env(),
                   capture_output=True, text=True, timeout=600, check=True)
    here, other = (Calibration.load(tmp_path / f"{n}.json").T_cam_lidar
                   for n in ("here", "narrowed"))
    err = axis_errors(here, other)
    assert err[:3].max() <= 0.02 and err[3:].max() <= 0.2, err


def test_the_refinement_projects_with_the_lens_and_skew_of_geometry_project():
    """Samples are chosen with geometry.project (distortion and skew included) and scored
    by the refinement's torch projection: one camera model for both (with k1 = -0.3 they
    differed by about 13 px)."""
    from smallobs_lite.extrinsics.loss import PackedSamples

    K_d = np.array([[350.0, 0.7, 320.0], [0, 352.0, 180.0], [0, 0, 1]])
    cam = Calibration(K=K_d, T_cam_lidar=T_TRUE, width=W, height=H,
                      distortion=[-0.3, 0.08, 0.001, -0.002, 0.0], source="test")
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(3, 30, 400), rng.uniform(-8, 8, 400),
                           rng.uniform(-2, 1, 400)])
    mask = np.zeros((H, W), bool)
    mask[100:120, 100:120] = True
    s = CalibSample(points=pts, mask=mask, dt=distance_transform(mask), index=0,
                    rings=np.zeros(len(pts), int))
    packed = PackedSamples([s], W, H, distortion=cam.distortion)
    u, v, _, front = packed.project(torch.as_tensor(K_d), torch.as_tensor(T_TRUE))
    ref = project(pts, cam)
    ok = ref.valid & front.numpy()
    assert ok.sum() > 100
    err = np.abs(np.column_stack([u.numpy(), v.numpy()])[ok] - ref.uv[ok]).max()
    assert err < 0.01, err
    plain = PackedSamples([s], W, H)  # the pinhole alone is far off on this lens
    u0, v0, _, _ = plain.project(torch.as_tensor(K_d), torch.as_tensor(T_TRUE))
    assert np.abs(np.column_stack([u0.numpy(), v0.numpy()])[ok] - ref.uv[ok]).max() > 5


def test_the_refusal_policy_is_the_package_s():
    """refusal_of (the calibrate command's policy, now in the package for notebooks and
    scripts too) names each reason a result must not be used."""
    from types import SimpleNamespace

    from smallobs_lite.extrinsics.refine import refusal_of
    from smallobs_lite.params import RefineParams

    T0 = np.eye(4)
    ok = SimpleNamespace(initial_loss=3.0, final_loss=2.0, weak_steps=np.array([1.0]),
                         T=T0, T_init=T0, tz_bound_m=0.02)
    p = RefineParams(weak_max=2.0)
    assert refusal_of(ok, p) is None
    worse = SimpleNamespace(**{**vars(ok), "final_loss": 3.5})
    assert "higher than the start's 3.0000 px" in refusal_of(worse, p)
    weak = SimpleNamespace(**{**vars(ok), "weak_steps": np.array([-2.5])})
    assert "2.50 steps along a weak direction" in refusal_of(weak, p)
    assert refusal_of(weak, RefineParams(weak_max=None)) is None
    T = np.eye(4)
    T[2, 3] = 0.03
    moved = SimpleNamespace(**{**vars(ok), "T": T})
    assert "moves t_z by 3.00 cm, more than the 2.00 cm" in refusal_of(moved, p)


def test_pool_samples_takes_sequence_folders_too():
    """A folder, as every other 'sequences' argument takes (it raised AttributeError)."""
    from smallobs_lite.data import load_sequence, load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.extrinsics.refine import pool_samples

    folders = load_split(samples_root(), "train")
    got = pool_samples(folders, frames_per_sequence=1, select="truth")
    want = pool_samples([load_sequence(f) for f in folders], frames_per_sequence=1,
                        select="truth")
    assert len(got) == len(want) > 0
    assert [s.sequence for s in got] == [s.sequence for s in want]


def test_refine_rig_is_sampling_then_refining():
    """refine_rig (what calibrate and the ablation call) gives what its two steps give by
    hand, for one sequence and pooled; with no sample it keeps the start and says so."""
    import dataclasses

    from smallobs_lite.data import load_sequence, load_split
    from smallobs_lite.data.paths import sample_sequence, samples_root
    from smallobs_lite.extrinsics.refine import (
        make_samples,
        pool_samples,
        refine_extrinsics,
        refine_rig,
        refusal_of,
    )
    from smallobs_lite.params import RefineParams

    p = RefineParams(max_iters=40)
    seq = sample_sequence("train", 0)
    T0 = seq.calibration.T_cam_lidar_coarse
    rig = refine_rig(seq, T0, p, frames=[0, 1, 2], select="truth")
    by_hand = refine_extrinsics(make_samples(seq, frames=[0, 1, 2], select="truth",
                                             T_init=T0, params=p), seq.calibration, T0, p)
    assert np.array_equal(rig.T, by_hand.T) and not np.array_equal(rig.T, T0)
    assert list(rig.frames) == [seq.name] and set(rig.frames[seq.name]) <= {0, 1, 2}
    assert rig.frames[seq.name] == sorted({s.index for s in rig.samples})
    assert rig.refusal == refusal_of(rig.result, p)
    folders = load_split(samples_root(), "train") + load_split(samples_root(), "val")
    pooled = refine_rig(folders, T0, p, frames_per_sequence=2, select="truth")
    want = refine_extrinsics(pool_samples(folders, frames_per_sequence=2, select="truth",
                                          T_init=T0, params=p), seq.calibration, T0, p)
    assert np.array_equal(pooled.T, want.T)
    assert len(pooled.frames) == len(folders)
    # Without a start: the sequences' shared coarse extrinsics, checked to be one rig.
    auto = refine_rig(seq, None, p, frames=[0, 1, 2], select="truth")
    assert np.array_equal(auto.T, rig.T) and np.array_equal(auto.T_init, T0)
    other = load_sequence(folders[1])
    moved = T0.copy()
    moved[0, 3] += 0.05
    other.calibration = dataclasses.replace(other.calibration, T_cam_lidar_coarse=moved)
    with pytest.raises(ValueError, match="differ in T_cam_lidar_coarse"):
        refine_rig([seq, other], None, p, frames_per_sequence=1, select="truth")
    empty = refine_rig(seq, T0, p, frames=[], select="truth")
    assert empty.result is None and np.array_equal(empty.T, T0)
    assert empty.refusal == "no sample: nothing was refined, T is the start"
    with pytest.raises(ValueError, match="frames: several sequences are pooled"):
        refine_rig(folders, T0, p, frames=[0])
    with pytest.raises(ValueError, match="give one of them"):
        refine_rig(seq, T0, p, frames=[0], frames_per_sequence=1)
