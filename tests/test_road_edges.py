"""The road-edge cue and the weak-direction bounds of the extrinsics refinement (six axes)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from smallobs_lite.data.paths import sample_sequence
from smallobs_lite.extrinsics.edges import boundary_normals, edge_points, road_boundary
from smallobs_lite.extrinsics.observability import observability
from smallobs_lite.extrinsics.refine import (
    axis_errors,
    edge_sample,
    make_samples,
    perturb,
    refine_extrinsics,
)
from smallobs_lite.geometry import project, xi_to_matrix
from smallobs_lite.params import RefineParams
from smallobs_lite.pipeline import run_frame

from .test_calibration import CAM, T_TRUE, H, W, _Cal, box_scene


def _road_label(T, half_width=3.0, ground=-1.7, x=(3.0, 80.0)):
    """Label image of a straight road |y| < half_width on the ground plane, seen with T."""
    corners = np.array([[x[0], -half_width, ground], [x[1], -half_width, ground],
                        [x[1], half_width, ground], [x[0], half_width, ground]])
    uv = project(corners, _Cal(T)).uv
    lab = np.zeros((H, W), np.uint8)
    cv2.fillConvexPoly(lab, np.round(uv).astype(np.int32), 1)
    return lab


def _edge_scene(T, n=14, half_width=3.0):
    """One road-edge sample: points on both edges of that road, 5-30 m ahead."""
    xs = np.linspace(5, 30, n)
    pts = np.array([[x, s * half_width, -1.7] for s in (-1, 1) for x in xs])
    return edge_sample(pts, _road_label(T_TRUE, half_width), CAM, T)


def _roll(T, deg):
    xi = np.zeros(6)
    xi[5] = np.radians(deg)
    return xi_to_matrix(xi) @ T


def test_road_boundary_is_the_transition_line_and_not_the_image_border():
    lab = np.zeros((20, 30), np.uint8)
    lab[:, 10:20] = 1  # a vertical road band, touching the top and bottom borders
    lab[8:10, 14:16] = 2  # an obstacle on it is road for the boundary
    b = road_boundary(lab)
    assert b[5, 9] and b[5, 10] and b[5, 19] and b[5, 20]  # both sides of both edges
    assert not b[5, 8] and not b[5, 11] and not b[9, 13] and not b[9, 14]
    assert not b[0].any() and not b[-1].any()
    assert b.sum() == 4 * 18
    with pytest.raises(ValueError, match="label: expected an \\(H, W\\)"):
        road_boundary(np.zeros((2, 3, 4)))


def test_normals_point_across_the_boundary():
    lab = _road_label(T_TRUE)
    b = road_boundary(lab)
    s = _edge_scene(T_TRUE)
    n = boundary_normals(lab, b, project(s.points, CAM, T_cam_lidar=T_TRUE).uv)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    # Perpendicular to each projected edge line, and pointing into the road (the left
    # edge's points, y > 0, lie left of it in the image).
    uv = project(s.points, CAM, T_cam_lidar=T_TRUE).uv
    left = s.points[:, 1] > 0
    for side in (left, ~left):
        d = uv[side][-1] - uv[side][0]
        d /= np.linalg.norm(d)
        assert np.abs(n[side] @ d).max() < 0.1  # 6 deg: a rasterised line
    assert (n[left, 0] > 0.2).all() and (n[~left, 0] < -0.2).all()


def test_edge_points_of_the_samples_project_onto_the_road_boundary():
    """At the true extrinsics the LiDAR road ends land on the label image's road edge; a
    1 deg roll moves most of them off it."""
    seq = sample_sequence("test", 0)  # the curb sequence
    c = seq.calibration
    d_true, d_roll = [], []
    for k in seq.indices[:6]:
        fr = seq.read_frame(k)
        pts, rings = edge_points(run_frame(fr))
        assert len(pts) == len(rings) and len(pts) >= 6
        s = edge_sample(pts, fr.label, c, c.T_cam_lidar, k, rings)
        for T, out in ((c.T_cam_lidar, d_true), (_roll(c.T_cam_lidar, 1.0), d_roll)):
            uv = np.round(project(s.points, c, T_cam_lidar=T).uv).astype(int)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] >= 0) & \
                (uv[:, 1] < c.height)
            out.extend(s.dt[uv[ok, 1], uv[ok, 0]])
    d_true, d_roll = np.array(d_true), np.array(d_roll)
    # The rest are road-estimate errors (a ring whose curb was missed runs on over the
    # sidewalk): what the term's robust cost is for.
    assert np.median(d_true) <= 0.5 and np.mean(d_true <= 2.0) >= 0.6, d_true
    assert np.mean(d_roll > 2.0) >= 0.5 and np.median(d_roll) >= 2.0, d_roll


def test_road_edges_make_roll_observable_on_a_centre_line_scene():
    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.02)
    alone = observability(narrow, CAM, T_TRUE, min_shift_px=0.2)
    both = observability(narrow + [_edge_scene(T_TRUE)], CAM, T_TRUE, min_shift_px=0.2)
    assert any("roll" in d.split("(moves")[0] for d in alone.unobservable)
    assert not any("roll" in d.split("(moves")[0] for d in both.unobservable), \
        both.unobservable
    assert both.sigma[5] < alone.sigma[5] / 3  # [deg per px of noise]
    assert both.weak.shape[1] == 6 - both.basis.shape[1]


def test_the_weak_bound_holds_where_roll_is_unobservable():
    """Obstacles on the centre line only: roll cannot be observed, so from a start 1 deg
    off in roll the correction may move at most ``weak_max`` steps along it; with 0 it
    stays exactly; unbounded it drifts farther than the bound allows."""
    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.02)
    T0 = perturb(_roll(T_TRUE, 1.0), np.random.default_rng(4), max_deg=0.3, max_cm=2.0)
    for bound in (0.0, 1.0):
        res = refine_extrinsics(narrow, CAM, T0, max_iters=200, weak_max=bound, prior=1.0)
        assert res.final_loss <= res.initial_loss
        assert res.weak_steps.size >= 1
        assert np.abs(res.weak_steps).max() <= bound + 1e-9, res.weak_steps
        assert any("unobservable (" in f and "roll" in f for f in res.flags)
        steps = res.observability.weak_steps(res.xi)
        np.testing.assert_allclose(steps, res.weak_steps)
    free = refine_extrinsics(narrow, CAM, T0, max_iters=200, weak_max=None, tz_sigmas=None)
    assert np.abs(free.weak_steps).max() > 1.0, free.weak_steps


def test_with_road_edges_all_six_axes_are_recovered_on_a_synthetic_scene():
    """Boxes near the centre line plus both road edges: a 1 deg / 5 cm start comes back
    to within 0.1 deg on every rotation axis; the obstacle loss alone leaves roll off."""
    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.05)
    # This half-size camera (f = 350 px) moves points half as far per step as the course's
    # (f = 700 px): the weak-direction threshold is halved with it. The start is 5 cm off
    # in a random direction, so t_z is left free here (its bound: the test below).
    kw = {"min_shift_px": 0.25, "tz_sigmas": None}
    rng = np.random.default_rng(7)
    errs, paper = [], []
    for _ in range(3):
        T0 = perturb(T_TRUE, rng, min_deg=1.0, max_deg=1.0, min_cm=5.0, max_cm=5.0)
        s = narrow + [_edge_scene(T0)]
        errs.append(axis_errors(refine_extrinsics(s, CAM, T0, edge=1.0, **kw).T, T_TRUE))
        paper.append(axis_errors(refine_extrinsics(narrow, CAM, T0, edge=0.0, **kw).T,
                                 T_TRUE))
    errs, paper = np.array(errs), np.array(paper)
    assert np.median(errs[:, :3], axis=0).max() <= 0.1, errs
    assert np.median(paper[:, 2]) > 2 * np.median(errs[:, 2]), (paper, errs)


def test_edge_samples_need_a_positive_weight_and_weights_are_checked():
    narrow = box_scene(T_TRUE, n_boxes=6, seed=3)
    with pytest.warns(UserWarning, match="road-edge samples ignored"):
        res = refine_extrinsics(narrow + [_edge_scene(T_TRUE)], CAM, T_TRUE, max_iters=20,
                                edge=0.0)
    assert "road-edge samples ignored: the edge weight is 0" in res.flags
    for name, value in (("edge", -1.0), ("prior", -0.5), ("weak_max", -1.0),
                        ("edge_scale", 0.0)):
        with pytest.raises(ValueError, match=f"refine.{name}"):
            RefineParams(**{name: value})
    with pytest.raises(ValueError, match="no scan or no road estimate"):
        edge_points(type("R", (), {"scan": None, "road": None, "points": None})())


def test_make_samples_adds_one_edge_sample_per_frame_only_when_asked():
    seq = sample_sequence("test", 0)
    c = seq.calibration
    frames = seq.indices[:3]
    plain = make_samples(seq, frames=frames, T_init=c.T_cam_lidar, edge=0.0)
    with_edges = make_samples(seq, frames=frames, T_init=c.T_cam_lidar)  # edge = 1
    assert all(s.kind == "obstacle" for s in plain)
    edges = [s for s in with_edges if s.kind == "edge"]
    assert sorted(s.index for s in edges) == list(frames)
    assert len(with_edges) - len(edges) == len(plain)
    for s in edges:
        assert s.normals.shape == (len(s.points), 2) and len(s.points) >= 6


def test_detector_points_beyond_max_range_are_left_out_and_truth_points_are_not():
    seq = sample_sequence("test", 0)
    c = seq.calibration
    kw = {"frames": seq.indices[:4], "T_init": c.T_cam_lidar, "edge": 0.0, "min_points": 1}
    far = np.linalg.norm(np.vstack([s.points for s in make_samples(
        seq, max_range_m=None, **kw)]), axis=1)
    limit = float(np.median(far))
    assert far.max() > limit  # the frames hold detector points on both sides of it
    near = np.vstack([s.points for s in make_samples(seq, max_range_m=limit, **kw)])
    assert np.linalg.norm(near, axis=1).max() <= limit
    assert len(near) == int((far <= limit).sum())
    truth = np.vstack([s.points for s in make_samples(seq, select="truth",
                                                      max_range_m=limit, **kw)])
    assert np.linalg.norm(truth, axis=1).max() > limit
    with pytest.raises(ValueError, match="refine.max_range_m"):
        RefineParams(max_range_m=0.0)


def test_t_z_never_ends_worse_than_its_start_by_more_than_its_sigma():
    """The default bound on the translation along the optical axis, on the sample data
    from the coarse start and random ones: |t_z error| after <= before + its 1-sigma."""
    seq = sample_sequence("test", 1)  # the flat sequence
    c = seq.calibration
    rng = np.random.default_rng(3)
    for T0 in [c.T_cam_lidar_coarse] + [perturb(c.T_cam_lidar, rng) for _ in range(2)]:
        samples = make_samples(seq, frames=seq.indices[:6], T_init=T0)
        res = refine_extrinsics(samples, c, T0, max_iters=200)
        # t_z of [R | nu] T0 is (R t0 + nu)_z: its gradient in xi at 0
        g = [0.0, 0.0, 1.0, T0[1, 3], -T0[0, 3], 0.0]
        sigma_cm = 100 * res.observability.sigma_of(g)
        assert sigma_cm == pytest.approx(res.observability.sigma[2], rel=0.05)
        assert res.tz_bound_m == pytest.approx(sigma_cm / 100)
        assert abs(res.T[2, 3] - T0[2, 3]) <= res.tz_bound_m + 1e-9
        before, after = axis_errors(T0, c.T_cam_lidar)[5], axis_errors(res.T, c.T_cam_lidar)[5]
        assert after <= before + sigma_cm + 1e-6, (before, after, sigma_cm)
        assert any(f.startswith("t_z (along the optical axis) kept within") for f in res.flags)


def test_a_mis_paired_point_is_trimmed_after_the_first_pass():
    """A point of another obstacle paired with the wrong mask (what a coarse start does to
    a detector segment near two obstacles) biases the paper's loss; the second pass
    leaves it out, and ends nearer the truth."""
    from smallobs_lite.extrinsics.refine import CalibSample, hausdorff_loss

    boxes = box_scene(T_TRUE, n_boxes=12, seed=5, spread=0.4)
    a, b = boxes[0], boxes[1]
    stray = b.points[:1]
    assert hausdorff_loss([CalibSample(points=stray, mask=a.mask, dt=a.dt)], CAM, T_TRUE,
                          "hard") > 10.0
    boxes[0] = CalibSample(points=np.vstack([a.points, stray]), mask=a.mask, dt=a.dt,
                           index=a.index, rings=np.r_[a.rings, 9])
    T0 = perturb(T_TRUE, np.random.default_rng(2), min_deg=1.0, max_deg=1.0, max_cm=2.0)
    kw = {"edge": 0.0, "weak_max": None, "tz_sigmas": None, "min_shift_px": 0.25}
    one = refine_extrinsics(boxes, CAM, T0, trim_px=None, **kw)
    two = refine_extrinsics(boxes, CAM, T0, **kw)  # trim_px = 10
    assert any(f.startswith("trimmed: 1 of") for f in two.flags), two.flags
    assert two.iterations > one.iterations
    err_one = axis_errors(one.T, T_TRUE)[:3].max()
    err_two = axis_errors(two.T, T_TRUE)[:3].max()
    assert err_two < err_one / 2 and err_two < 0.15, (err_one, err_two)


def test_saturating_l1_edges_resist_a_far_false_sample_that_bends_geman_mcclure():
    """Five obstacles, both road edges, and a far false sample: two returns at 45 m whose
    mask lies 3 px below them at the truth (a false breakpoint paired with an obstacle).
    Inside the obstacle masks pitch and t_y are free together, so the false sample pulls
    them; Geman-McClure edges, flat near the boundary, let it bend pitch by ~0.3 deg,
    saturating-l1 edges (slope 1, as the obstacle term) hold it. Trimming off: the cost
    alone decides."""
    from smallobs_lite.extrinsics.loss import ROBUST, distance_transform, saturating_l1
    from smallobs_lite.extrinsics.refine import CalibSample
    from smallobs_lite.params import EDGE_RHOS

    assert tuple(ROBUST) == EDGE_RHOS
    d = np.array([0.0, 1e-3, 8.0, 1e6])
    np.testing.assert_allclose(saturating_l1(d, 8.0), [0.0, 1e-3, 4.0, 8.0], rtol=2e-4)
    far = np.array([[45.0, 0.3, -1.2], [45.0, 0.5, -1.2]])
    u0, v0 = np.round(project(far, _Cal(T_TRUE)).uv.mean(0)).astype(int)
    mask = np.zeros((H, W), bool)
    mask[v0 + 3:v0 + 7, u0 - 3:u0 + 4] = True
    false = CalibSample(points=far, mask=mask, dt=distance_transform(mask), index=99,
                        rings=np.array([3, 3]))
    scene = box_scene(T_TRUE, n_boxes=5, seed=5, spread=0.3) + [false, _edge_scene(T_TRUE)]
    rng = np.random.default_rng(0)
    pitch = {rho: [] for rho in EDGE_RHOS}
    for T0 in [T_TRUE] + [perturb(T_TRUE, rng, max_deg=1.0, max_cm=5.0) for _ in range(2)]:
        for rho in EDGE_RHOS:
            res = refine_extrinsics(scene, CAM, T0, trim_px=None, edge_rho=rho,
                                    min_shift_px=0.25, tz_sigmas=None)
            pitch[rho].append(axis_errors(res.T, T_TRUE)[0])
    l1, gm = np.median(pitch["saturating-l1"]), np.median(pitch["geman-mcclure"])
    assert l1 <= 0.1 and gm >= 2 * l1, pitch
    with pytest.raises(ValueError, match="refine.edge_rho"):
        RefineParams(edge_rho="huber")


def test_every_bound_holds_at_once_on_the_result():
    """weak_max = 0 with a start whose rotation alone moves t_z past its bound, and a tight
    trust region: the returned correction is inside all three (alternating projections,
    and only feasible iterates are candidates)."""
    from smallobs_lite.extrinsics.bounds import Bounds

    narrow = box_scene(T_TRUE, n_boxes=12, seed=3, spread=0.02)
    T0 = perturb(T_TRUE, np.random.default_rng(6), min_deg=1.5, max_deg=1.5, max_cm=1.0)
    res = refine_extrinsics(narrow, CAM, T0, max_iters=200, weak_max=0.0, tz_sigmas=0.2,
                            max_rot_deg=1.0, edge=0.0)
    assert res.weak_steps.size >= 1 and np.abs(res.weak_steps).max() <= 1e-6
    assert abs(res.T[2, 3] - T0[2, 3]) <= res.tz_bound_m + 1e-6
    assert np.degrees(np.linalg.norm(res.xi[3:])) <= 1.0 + 1e-6
    assert res.final_loss <= res.initial_loss
    # The projection itself, on random corrections.
    rng = np.random.default_rng(0)
    weak = np.linalg.qr(rng.normal(size=(6, 2)))[0]
    b = Bounds(weak, 0.5, np.array([0.02] * 3 + [np.radians(0.1)] * 3), 0.004,
                np.array([0.05, -0.45, -0.25]), np.radians(2.0), 0.1)
    for _ in range(50):
        xi, ok = b.project(np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 0.05, 3)])
        assert ok and b.inside(xi)


def test_the_pooled_calibration_reads_no_validation_or_test_frame(monkeypatch):
    """Only training frames refine the rig: reading a frame of any other sequence fails."""
    from smallobs_lite.ablation import refine_pooled_extrinsics
    from smallobs_lite.data import Sequence, load_sequence, load_split
    from smallobs_lite.data.paths import samples_root

    train = [load_sequence(p) for p in load_split(samples_root(), "train")]
    others = [load_sequence(p) for sp in ("val", "test") for p in load_split(samples_root(), sp)]
    real = Sequence.read_frame

    def guarded(self, k):
        assert self.path.parent.name == "train", f"read {self.path} frame {k}"
        return real(self, k)

    monkeypatch.setattr(Sequence, "read_frame", guarded)
    out = refine_pooled_extrinsics(train, train + others, calib_frames=2,
                                   refine=RefineParams(max_iters=20))
    assert all(out[q.name]["frames"] == [] for q in others)
    assert out[train[0].name]["frames"] and out[train[0].name]["pooled"]["frames"] == 2


def test_six_axes_within_the_targets_on_generated_frames():
    """The package's default refinement (detector points + road edges, bounds, trimming)
    on a generated sequence, from its coarse extrinsics and two random starts: median
    error <= 0.1 deg on pitch, yaw and roll and <= 2 cm on x and y; t_z never ends worse
    than its start by more than its bound. The paper's loss alone misses roll."""
    seq = sample_sequence("test", 0)
    c = seq.calibration
    rng = np.random.default_rng(1)
    errs, paper, z_ok = [], [], []
    for T0 in [c.T_cam_lidar_coarse] + [perturb(c.T_cam_lidar, rng) for _ in range(2)]:
        samples = make_samples(seq, T_init=T0)
        res = refine_extrinsics(samples, c, T0)
        errs.append(axis_errors(res.T, c.T_cam_lidar))
        before = axis_errors(T0, c.T_cam_lidar)
        z_ok.append(errs[-1][5] <= before[5] + 100 * res.tz_bound_m + 1e-6)
        obstacles = [s for s in samples if s.kind == "obstacle"]
        paper.append(axis_errors(refine_extrinsics(obstacles, c, T0, edge=0.0, weak_max=None,
                                                   tz_sigmas=None, trim_px=None).T,
                                 c.T_cam_lidar))
    med, med_paper = np.median(errs, axis=0), np.median(paper, axis=0)
    assert med[:3].max() <= 0.1 and med[3:5].max() <= 2.0, np.round(errs, 3)
    assert all(z_ok)
    assert med_paper[2] > 2 * med[2], (med_paper, med)


def test_the_bounds_projection_is_exact_when_the_weak_direction_is_nearly_t_z():
    """On the course data the weak direction is mostly t_z (-0.95 t_z + 0.25 roll +
    0.17 x), nearly parallel to the t_z bound's normal. Projecting onto one bound after the
    other then zigzags: 50 rounds left a third of the iterates outside, which were never
    candidates, and the refinement stalled (yaw 1.3 deg, t_x 18 cm off on one sequence).
    The projection must land inside and be the nearest feasible point (checked against
    SLSQP on the exact, nonlinear t_z constraint)."""
    from scipy.optimize import minimize

    from smallobs_lite.extrinsics.bounds import Bounds

    w = np.array([0.17, -0.05, -0.95, -0.03, -0.01, 0.25])
    scale = np.array([0.02] * 3 + [np.radians(0.1)] * 3)
    b = Bounds((w / np.linalg.norm(w))[:, None], 1.0, scale, 0.0146,
                np.array([-0.049, -0.338, -0.309]), np.radians(5.0), 0.3)
    rng = np.random.default_rng(4)
    for _ in range(30):
        xi = np.r_[rng.normal(0, 0.05, 3), rng.normal(0, 0.02, 3)]
        got, ok = b.project(xi)
        assert ok and b.inside(got)
        a0 = xi / scale
        cons = [{"type": "ineq", "fun": lambda a: 1.0 - np.abs(b.weak.T @ a)},
                {"type": "ineq", "fun": lambda a: 0.0146 - abs(b.tz_move(a * scale))}]
        ref = minimize(lambda a, a0=a0: np.sum((a - a0) ** 2), np.zeros(6), constraints=cons,
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
        if b.inside(ref.x * scale):
            assert np.sum((got / scale - a0) ** 2) <= ref.fun + 1e-6, (got, ref.x)
