"""Real-recording robustness: deterministic stage, rings from scan order, clear messages
for bad inputs, plane checks, calibration builders, the single-frame command. Every
fixture is made here (synth.fixtures and the samples), never read from outside."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

import smallobs_lite as sol
from smallobs_lite.cli import main
from smallobs_lite.cpu import narrowed_dispatch_env
from smallobs_lite.data import (
    HDL64E_ELEVATIONS_DEG,
    T_CAM_LIDAR_AXES,
    VLP16_ELEVATIONS_DEG,
    Calibration,
    keep_rings,
    load_sequence,
    load_split,
    read_kitti_calib,
    read_kitti_velodyne,
    read_pcd,
    rings_closest_to,
    rings_from_scan_order,
    scan_problems,
)
from smallobs_lite.data.formats import export_kitti_frame, export_pcd_frame
from smallobs_lite.data.paths import sample_sequence, samples_root
from smallobs_lite.geometry import so3_exp
from smallobs_lite.lidar.road import fit_plane_ransac, ground_plane
from smallobs_lite.synth.fixtures import hdl64_scan, write_kitti_bin, write_pcd_fixtures

DIGEST = """
import hashlib, numpy as np, smallobs_lite as sol
from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.data.paths import samples_root
h = hashlib.sha256()
for sp in ("train", "val", "test"):
    for p in load_split(samples_root(), sp):
        seq = load_sequence(p)
        for k in seq.indices:
            r = sol.run_frame(seq.read_frame(k), seq.calibration)
            for a in (r.plane, r.road, r.obstacle_mask, r.segments.first, r.cmap):
                h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest())
"""


def test_every_sample_frame_repeats_across_calls_processes_and_cpus():
    """Planes, road, segments and maps: identical on every call, and in a second process
    whose numpy, OpenBLAS, OpenCV and numba run their plainest kernels (another CPU's
    roundings; Open3D's threaded RANSAC once gave different planes on 13 of these 40
    frames). Bit-identical, floats included: the stage's sums run in a fixed order."""
    differ = 0
    h = hashlib.sha256()
    for sp in ("train", "val", "test"):
        for p in load_split(samples_root(), sp):
            seq = load_sequence(p)
            for k in seq.indices:
                fr = seq.read_frame(k)
                a, b = (sol.run_frame(fr, seq.calibration) for _ in range(2))
                differ += not (np.array_equal(a.plane, b.plane) and
                               np.array_equal(a.obstacle_mask, b.obstacle_mask) and
                               np.array_equal(a.cmap, b.cmap))
                for x in (a.plane, a.road, a.obstacle_mask, a.segments.first, a.cmap):
                    h.update(np.ascontiguousarray(x).tobytes())
    assert differ == 0
    other = subprocess.run([sys.executable, "-c", DIGEST], capture_output=True, text=True,
                           env=narrowed_dispatch_env(), timeout=300, check=True
                           ).stdout.strip()
    assert other == h.hexdigest()


def test_temporal_evaluation_has_no_hidden_state():
    """Chapter 04 printed off-obstacle mass 0.753 on the first call and 0.544 after."""
    from smallobs_lite.evaluation.maps import evaluate_temporal

    seqs = [load_sequence(p) for p in load_split(samples_root(), "test")]
    a, b = evaluate_temporal(seqs), evaluate_temporal(seqs)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


# ------------------------------------------------------------------------- rings


def test_kitti_rings_from_scan_order_hold_on_an_hdl64e_with_laser_offsets(tmp_path):
    """The fixture's lasers start about 20 cm above the origin, as a real HDL-64E's: seen
    from the origin a row's elevation spreads by about 1.5 deg (5-95 %) and 0.6 deg
    beyond 10 m, as in a real KITTI file. The decision rests on the file's order (a turn
    per row, rows of like size) and each row's own elevation fitted as e0 + c / r: the
    rings come out right where a spread limit on the raw elevations refused the order
    and the elevation table got 2 % right."""
    from smallobs_lite.data import elevation_deg

    xyzr, truth, elev = hdl64_scan(seed=3)
    el, r = elevation_deg(xyzr), np.hypot(xyzr[:, 0], xyzr[:, 1])
    spread = [np.subtract(*np.percentile(el[truth == k], [95, 5])) for k in range(64)]
    far = [np.subtract(*np.percentile(el[(truth == k) & (r > 10)], [95, 5]))
           for k in range(64) if ((truth == k) & (r > 10)).sum() > 20]
    assert np.median(spread) > 1.3 and 0.4 < np.median(far) < 0.8
    path = write_kitti_bin(tmp_path / "000000.bin", xyzr)
    pts = read_kitti_velodyne(path)  # auto: the file is laser by laser
    assert np.mean(pts[:, 4] == truth) > 0.995
    by_table = read_kitti_velodyne(path, rings="elevation")
    assert np.mean(by_table[:, 4] == truth) < 0.1
    with pytest.raises(ValueError, match="rings"):
        read_kitti_velodyne(path, rings="guess")
    # Without offsets (all lasers at the origin) every ring is exact.
    xyzr0, truth0, _ = hdl64_scan(seed=3, offsets=False)
    ring0, why = rings_from_scan_order(xyzr0)
    assert why is None and np.array_equal(ring0, truth0)
    # A file whose rows mix lasers is refused with the reason.
    mixed = xyzr.copy()
    mixed[::2] = mixed[::2][np.random.default_rng(0).permutation(len(mixed[::2]))]
    ring, why = rings_from_scan_order(mixed)
    assert ring is None and why


def test_emulating_16_rings_says_what_it_kept():
    _, _, elev = hdl64_scan(seed=1)
    with pytest.warns(UserWarning, match=r"9 of the 16 target rings kept"):
        keep = rings_closest_to(elev, VLP16_ELEVATIONS_DEG)
    xyzr, truth, _ = hdl64_scan(seed=1)
    sparse = keep_rings(np.column_stack([xyzr, truth]), keep)
    assert len(np.unique(sparse[:, 4])) == 9


def test_a_cloud_stored_firing_by_firing_falls_back_to_the_table(tmp_path):
    """A VLP-16 scan in firing order turns once in all: the order cannot give rings, the
    reader says so and uses the elevation table."""
    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[2])
    ring, why = rings_from_scan_order(fr.points)
    assert ring is None and "not stored laser by laser" in why
    root = export_kitti_frame(fr, seq.calibration, tmp_path / "kitti")
    with pytest.warns(UserWarning, match="rings from the elevations_deg given") as got:
        pts = read_kitti_velodyne(root / "velodyne" / "000000.bin", VLP16_ELEVATIONS_DEG)
    # the table was passed: the warning must not ask for it
    assert not any("pass the sensor's elevations_deg" in str(w.message) for w in got)
    np.testing.assert_array_equal(pts[:, 4], fr.points[:, 4])
    with pytest.warns(UserWarning, match="nominal HDL-64E table.*pass the sensor's"):
        read_kitti_velodyne(root / "velodyne" / "000000.bin")
    with pytest.raises(ValueError, match="rings='order'.*not stored laser by laser"):
        read_kitti_velodyne(root / "velodyne" / "000000.bin", rings="order")


def test_pcd_fixtures_with_and_without_ring(tmp_path):
    seq = sample_sequence("test", 1)
    fr = seq.read_frame(seq.indices[4])
    files = write_pcd_fixtures(tmp_path, fr.points)
    np.testing.assert_array_equal(read_pcd(files["with_ring"])[:, 4], fr.points[:, 4])
    np.testing.assert_array_equal(read_pcd(files["no_ring"])[:, 4], fr.points[:, 4])


# ------------------------------------------------------------------------- bad inputs


def test_bad_kitti_bin_files_say_what_they_are(tmp_path):
    xyzr, _, _ = hdl64_scan(seed=2)
    p = tmp_path / "x.bin"
    p.write_bytes(np.asarray(xyzr[:999, :3], "<f4").tobytes())  # xyz only, 999 * 12 bytes
    with pytest.raises(ValueError, match="x.bin.*not a multiple of 16.*x, y, z-only"):
        read_kitti_velodyne(p)
    p.write_bytes(np.asarray(xyzr[:1000, :3], "<f4").tobytes())  # xyz only, 12,000 bytes
    with pytest.raises(ValueError, match="x.bin.*column 4 is not a reflectance"):
        read_kitti_velodyne(p)
    p.write_bytes(np.asarray(xyzr, "<f8").tobytes())  # doubles
    with pytest.raises(ValueError, match="x.bin.*holds doubles.*np.float64"):
        read_kitti_velodyne(p)


def test_a_scan_in_millimetres_and_without_fields_is_reported():
    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[5])
    mm = fr.points.copy()
    mm[:, :3] *= 1000
    assert any("millimetres" in w for w in scan_problems(mm))
    with pytest.warns(UserWarning, match="millimetres"):
        res = sol.run_frame(mm, seq.calibration)
    text = " ".join(res.diagnostics["warnings"])
    assert "millimetres" in text and "ground plane" in text
    bare = fr.points.copy()
    bare[:, 3:] = 0
    probs = " ".join(scan_problems(bare))
    assert "no intensity field" in probs and "no ring field" in probs
    assert scan_problems(fr.points) == []


def test_the_millimetre_check_counts_before_it_takes_the_median():
    """The median range exceeds the limit only if at least half the ranges do, so the
    count decides first; at the boundary the median itself decides, as before."""
    def scan(far, near):
        P = np.zeros((far + near, 5), np.float32)
        P[:far, 0] = 1000.0  # 1 km
        P[far:, 0] = 10.0
        P[:, 3:] = 1
        return P

    # 5 of 10 far: the median is the mean of 10^6 and 100 (squared), sqrt 707 m > 250 m.
    assert any("millimetres" in w for w in scan_problems(scan(5, 5)))
    assert any("millimetres" in w for w in scan_problems(scan(6, 5)))
    assert not scan_problems(scan(4, 6)) and not scan_problems(scan(5, 6))


def test_the_ground_plane_refit_is_the_least_squares_plane_of_its_points():
    """The refit (eigenvector of the points' scatter matrix) is the plane an SVD of the
    same centred points gives, to 1e-12, on tilted noisy floors; and RANSAC's plane is
    that refit of its inliers (outliers, obstacles and walls, left out)."""
    from smallobs_lite.lidar.road import _least_squares_normal

    for seed in range(5):
        rng = np.random.default_rng(seed)
        xy = rng.uniform(-20, 20, (3000, 2))
        a, b = rng.uniform(-0.1, 0.1, 2)
        z = a * xy[:, 0] + b * xy[:, 1] - 1.7 + rng.normal(0, 0.02, 3000)
        pts = np.column_stack([xy, z])
        normal, c = _least_squares_normal(pts)
        assert np.allclose(c, pts.mean(axis=0), rtol=0, atol=1e-13)
        ref = np.linalg.svd(pts - c)[2][2]
        assert min(np.abs(normal - ref).max(), np.abs(normal + ref).max()) < 1e-12, seed
        assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-15)
        pts[:300, 2] += rng.uniform(0.2, 2.0, 300)  # obstacles and walls
        plane, inl = fit_plane_ransac(pts, 0.08, 200)
        assert not inl[:300].any() and inl[300:].mean() > 0.99
        assert abs(plane[2] - 1 / np.sqrt(1 + a * a + b * b)) < 1e-3
        assert plane[3] == pytest.approx(1.7 * plane[2], abs=0.01)


BLOCKED_RESIDUALS = """
import json, numpy as np
from smallobs_lite.lidar.road import _score_blocks
rng = np.random.default_rng(7)
bad, spans_ok = 0, True
for H in list(range(1, 70)) + [97, 129, 200, 353]:
    M = int(rng.integers(3, 4100))
    planes, hom = rng.normal(size=(H, 4)), np.vstack([rng.normal(size=(3, M)) * 20, np.ones(M)])
    spans = _score_blocks(H, M)
    edges = [a for a, _ in spans] + [spans[-1][1]]
    sizes = [b - a for a, b in spans]
    spans_ok &= edges[0] == 0 and edges[-1] == H and all(
        b == c for (_, b), (c, _) in zip(spans, spans[1:]))
    spans_ok &= all(k % 32 == 0 for k in sizes[:-1]) and (sizes[-1] > 1 or H == 1)
    bad += not np.array_equal(planes @ hom, np.vstack([planes[a:b] @ hom for a, b in spans]))
print(json.dumps({"differ": bad, "spans_ok": bool(spans_ok)}))
"""


@pytest.mark.parametrize("narrowed", [False, True], ids=["default", "narrowed dispatch"])
def test_the_residual_blocks_give_the_one_products_residuals(narrowed):
    """fit_plane_ransac scores its hypotheses' residuals in row blocks (no fresh 3 MB
    array on a process's first frames): the blocks tile the rows, and their products are
    bit for bit the one product of all rows, on the default and the plainest BLAS
    kernels. A one-row block (a matrix-vector product) or blocks of 20 rows differ."""
    r = subprocess.run([sys.executable, "-c", BLOCKED_RESIDUALS], capture_output=True,
                       text=True, timeout=300, env=narrowed_dispatch_env() if narrowed else None)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == {"differ": 0, "spans_ok": True}


def test_the_plane_is_the_same_scored_in_one_block_or_many(monkeypatch):
    from smallobs_lite.lidar import road

    seq = sample_sequence("test", 0)
    for k in seq.indices[:4]:
        xyz, near = road.plane_candidates(seq.read_points(k), sol.LidarParams())
        blocked = fit_plane_ransac(xyz[near], 0.08, 200)
        with monkeypatch.context() as m:
            m.setattr(road, "_SCORE_BLOCK_BYTES", 1 << 40)
            assert len(road._score_blocks(200, 2048)) == 1
            whole = fit_plane_ransac(xyz[near], 0.08, 200)
        assert np.array_equal(blocked[0], whole[0]) and np.array_equal(blocked[1], whole[1])
    assert len(road._score_blocks(200, 2048)) > 1


def test_hypotheses_are_counted_alike_with_and_without_bit_counting(monkeypatch):
    """The inlier counts by popcount (numpy 2's bitwise_count) are count_nonzero's, and the
    fallback for older numpy gives the same plane."""
    from smallobs_lite.lidar import road

    rng = np.random.default_rng(3)
    flags = rng.random((200, 2093)) < rng.random((200, 1))
    assert np.array_equal(road._count_per_row(flags), np.count_nonzero(flags, axis=1))
    seq = sample_sequence("test", 0)
    xyz, near = road.plane_candidates(seq.read_points(seq.indices[5]), sol.LidarParams())
    with_bits = fit_plane_ransac(xyz[near], 0.08, 200)[0]
    monkeypatch.delattr(np, "bitwise_count", raising=False)
    assert np.array_equal(road._count_per_row(flags), np.count_nonzero(flags, axis=1))
    assert np.array_equal(fit_plane_ransac(xyz[near], 0.08, 200)[0], with_bits)


def test_the_millimetre_check_skips_its_median_only_below_the_limit():
    """range_bound (run_frame: the ring scan's largest range) below 249.75 m skips the
    median; at the limit the full check runs (and warns on a scan in millimetres)."""
    P = np.zeros((200, 5), np.float32)
    P[:, 0] = 1000.0
    P[:, 3:] = 1
    assert any("millimetres" in w for w in scan_problems(P, range_bound=249.8))
    assert any("millimetres" in w for w in scan_problems(P, range_bound=None))
    near = P.copy()
    near[:, 0] = 240.0
    assert scan_problems(near, range_bound=240.0) == scan_problems(near) == []


def test_the_ground_plane_is_checked():
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(2, 30, 2000), rng.uniform(-10, 10, 2000),
                             np.full(2000, -1.7)])
    wall = np.column_stack([np.full(4000, 6.0), rng.uniform(-10, 10, 4000),
                            rng.uniform(-1.7, -0.1, 4000)])
    scan = np.zeros((6000, 5), np.float32)
    scan[:, :3] = np.vstack([floor, wall])
    # unconstrained RANSAC picks the wall; the ground plane only looks at upright planes
    wall_fit, _ = fit_plane_ransac(scan[:, :3].astype(float), 0.08, 200)
    assert abs(wall_fit[2]) < 0.2
    plane = ground_plane(scan)
    assert plane is not None and plane[2] > 0.99 and plane[3] == pytest.approx(1.7, abs=0.03)
    only_wall = scan[2000:]
    with pytest.warns(UserWarning, match="ground_plane.*refused"):
        assert ground_plane(only_wall) is None
    with pytest.warns(UserWarning):
        res = sol.run_frame(only_wall)
    assert res.plane is None and res.diagnostics["warnings"]


def test_diagnostics_on_a_sample_frame():
    seq = sample_sequence("test", 0)
    d = sol.run_frame(seq.read_frame(seq.indices[3]), seq.calibration).diagnostics
    assert d["plane_tilt_deg"] < 2 and 1.6 < d["sensor_height_m"] < 1.9
    assert 0.05 < d["road_share_of_ground"] < 0.5 and 0.1 < d["in_view_share"] < 0.5
    assert d["warnings"] == []
    wrong = seq.calibration.with_extrinsics(np.eye(4))  # the LiDAR frame taken as optical
    with pytest.warns(UserWarning, match="axis convention"):
        d = sol.run_frame(seq.read_frame(seq.indices[3]), wrong).diagnostics
    assert any("axis convention" in w for w in d["warnings"])


# ------------------------------------------------------------------------- calibration


def test_calibration_from_K_R_t_in_two_conventions():
    c = sample_sequence("test", 0).calibration
    T = c.T_cam_lidar
    K, size = c.K, (c.width, c.height)
    same = Calibration.from_K_R_t(K, T[:3, :3], T[:3, 3], size)
    np.testing.assert_allclose(same.T_cam_lidar, T, atol=1e-12)
    # the same extrinsics given into a camera body frame x fwd, y left, z up
    flu = T_CAM_LIDAR_AXES[:3, :3].T @ T[:3, :3], T_CAM_LIDAR_AXES[:3, :3].T @ T[:3, 3]
    via = Calibration.from_K_R_t(K, *flu, size, convention="flu")
    np.testing.assert_allclose(via.T_cam_lidar, T, atol=1e-12)
    inv = np.linalg.inv(T)
    back = Calibration.from_K_R_t(K, inv[:3, :3], inv[:3, 3], size, inverse=True)
    np.testing.assert_allclose(back.T_cam_lidar, T, atol=1e-9)
    with pytest.raises(ValueError, match="convention"):
        Calibration.from_K_R_t(K, T[:3, :3], T[:3, 3], size, convention="nwu")


def test_a_rounded_rotation_is_refused_with_the_fix_then_orthonormalised():
    R = so3_exp([0.3, -0.2, 1.1]) @ T_CAM_LIDAR_AXES[:3, :3]
    Rr = np.round(R, 3)
    K = [[700.0, 0, 640], [0, 700, 360], [0, 0, 1]]
    with pytest.raises(ValueError, match="orthonormalize=True"):
        Calibration.from_K_R_t(K, Rr, [0, 0, 0.1], (1280, 720))
    ok = Calibration.from_K_R_t(K, Rr, [0, 0, 0.1], (1280, 720), orthonormalize=True)
    assert np.abs(ok.T_cam_lidar[:3, :3] - R).max() < 2e-3


def test_kitti_calib_needs_the_image_size(tmp_path):
    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[0])
    root = export_kitti_frame(fr, seq.calibration, tmp_path / "k")
    calib_txt = root / "calib" / "000000.txt"
    with pytest.raises(ValueError, match="holds no image size"):
        read_kitti_calib(calib_txt)
    c = read_kitti_calib(calib_txt, image=root / "image_2" / "000000.png")
    assert (c.width, c.height) == (1280, 720)
    with pytest.raises(ValueError, match="differs from the image"):
        read_kitti_calib(calib_txt, image_size=(1242, 375), image=fr.image)


# ------------------------------------------------------------------------- frame command


def test_sensor_profiles_on_the_hdl64_fixture():
    """The paper's VLP-16 values on 64 rings and on 16 emulated: no point off the boxes
    flagged on the fixture's road, walls and parked cars, and the boxes still found."""
    from smallobs_lite.lidar.sensors import apply_profile, sensor_profile

    found = {"hdl64": 0, "hdl64-as-vlp16": 0}
    for seed in (0, 3):
        xyzr, _, _, on_box = hdl64_scan(seed=seed, boxes=True)
        pts = scan_order_points(xyzr)
        auto, why = sensor_profile("auto", pts)
        assert auto.name == "hdl64" and "64 rings" in why
        for name in found:
            prof, _ = sensor_profile(name, pts)
            run, note = apply_profile(pts, prof)
            keep = np.ones(len(pts), bool) if note is None else np.isin(
                pts[:, 4], prof.kept_rings())
            m = sol.run_frame(run).obstacle_mask
            assert len(m) == keep.sum()
            assert not (m & ~on_box[keep]).any(), (seed, name)
            found[name] += int((m & on_box[keep]).sum())
    assert found["hdl64"] > 20 and found["hdl64-as-vlp16"] > 0, found
    prof, _ = sensor_profile("hdl64-as-vlp16", pts)
    run, note = apply_profile(pts, prof)
    assert len(np.unique(run[:, 4])) == 9 and "kept 9 of 64 rings" in note
    with pytest.warns(UserWarning, match="9 of the 16 target rings"):
        table = rings_closest_to(HDL64E_ELEVATIONS_DEG, VLP16_ELEVATIONS_DEG)
    assert prof.kept_rings().tolist() == table.tolist()
    assert sensor_profile("hdl64", pts)[0].kept_rings() is None
    with pytest.raises(ValueError, match="--sensor vlp16.*has 16 rings but the scan has 64"):
        sensor_profile("vlp16", pts)
    with pytest.raises(ValueError, match="--sensor: expected one of"):
        sensor_profile("hdl32", pts)
    g, why = sensor_profile("auto", pts[pts[:, 4] < 32])
    assert g.name == "generic" and g.rings == 32 and g.elevations_deg is None
    # a VLP-16 scan whose top ring saw only sky is still a VLP-16
    v, why = sensor_profile("auto", pts[pts[:, 4] < 15])
    assert v.name == "vlp16" and "15 rings" in why
    assert sensor_profile("vlp16", pts[pts[:, 4] < 15])[0].name == "vlp16"


def scan_order_points(xyzr) -> np.ndarray:
    """(N, 5) points of a fixture scan with rings from its scan order."""
    ring, why = rings_from_scan_order(xyzr)
    assert why is None
    return np.column_stack([xyzr, ring]).astype(np.float32)


def test_frame_command_on_a_pcd_and_a_kitti_fixture(tmp_path, capsys):
    seq = sample_sequence("test", 0)
    k = max(seq.indices, key=lambda i: sol.run_frame(seq.read_points(i)).obstacle_mask.sum())
    fr = seq.read_frame(k)
    f = export_pcd_frame(fr, seq.calibration, tmp_path / "pcd")
    out = tmp_path / "report_pcd"
    assert main(["frame", str(f["pcd"]), "--image", str(f["image"]), "--calib",
                 str(f["calib"]), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "obstacle points" in text and "ground     tilt" in text
    rec = json.loads((out / "frame.json").read_text())
    assert rec["obstacle_points"] == int(sol.run_frame(fr).obstacle_mask.sum()) > 0
    assert {"overlay.png", "confidence.png", "frame.json"} <= {p.name for p in out.iterdir()}
    assert rec["params"]["confidence"]["sigma"] == 5.0 and rec["diagnostics"]["warnings"] == []
    assert main(["frame", str(f["pcd"]), "--image", str(f["image"]), "--calib",
                 str(f["calib"]), "--out", str(out)]) == 2  # exists
    # KITTI layout: a 64-ring fixture scan, no camera needed for the LiDAR part
    xyzr, truth, _ = hdl64_scan(seed=4)
    kbin = write_kitti_bin(tmp_path / "kitti" / "000000.bin", xyzr)
    out2 = tmp_path / "report_kitti"
    capsys.readouterr()
    assert main(["frame", str(kbin), "--out", str(out2), "--sigma", "7"]) == 0
    assert "sensor     Velodyne HDL-64E (KITTI), chosen from the data's 64 rings" in (
        capsys.readouterr().out)
    rec2 = json.loads((out2 / "frame.json").read_text())
    assert rec2["points"] == len(truth) and rec2["params"]["confidence"]["sigma"] == 7.0
    assert rec2["sensor"]["name"] == "hdl64" and rec2["sensor"]["note"] is None
    out4 = tmp_path / "report_emulated"
    assert main(["frame", str(kbin), "--sensor", "hdl64-as-vlp16", "--out", str(out4)]) == 0
    rec4 = json.loads((out4 / "frame.json").read_text())
    assert rec4["sensor"]["emulate_vlp16"] and "kept 9 of 64 rings" in rec4["sensor"]["note"]
    assert rec4["points"] < len(truth) / 5
    assert main(["frame", str(kbin), "--sensor", "vlp16", "--out",
                 str(tmp_path / "refused")]) == 2
    assert "has 16 rings but the scan has 64" in capsys.readouterr().err
    assert not (tmp_path / "refused").exists()
    assert rec2["diagnostics"]["sensor_height_m"] == pytest.approx(1.73, abs=0.05)
    root = export_kitti_frame(fr, seq.calibration, tmp_path / "kitti_frame")
    out3 = tmp_path / "report_kitti_frame"
    with pytest.warns(UserWarning, match="rings from the elevations_deg given"):
        assert main(["frame", str(root), "--elevations", "vlp16", "--out", str(out3)]) == 0
    assert (out3 / "overlay.png").is_file()
    assert main(["frame", str(tmp_path / "nothing.pcd"), "--out", str(tmp_path / "o")]) == 2
    assert main(["frame", str(f["pcd"]), "--image", str(f["image"]), "--out",
                 str(tmp_path / "o")]) == 2
    assert "--image and --calib go together" in capsys.readouterr().err


def test_frame_command_refuses_a_mismatched_checkpoint(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--input", "rgb+cm+tp", "--data", "samples", "--out", str(run),
                 "--iters", "1", "--batch", "1", "--factor", "8", "--eval-every", "1"]) == 0
    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[6])
    f = export_pcd_frame(fr, seq.calibration, tmp_path / "pcd")
    capsys.readouterr()
    assert main(["frame", str(f["pcd"]), "--image", str(f["image"]), "--calib",
                 str(f["calib"]), "--out", str(tmp_path / "o"), "--checkpoint",
                 str(run / "model.pt")]) == 2
    assert "rgb+cm+tp" in capsys.readouterr().err
    # from a sequence the frames before give the temporal input
    out = tmp_path / "seq"
    assert main(["frame", str(seq.path), "--frame", str(seq.indices[6]), "--out", str(out),
                 "--checkpoint", str(run / "model.pt")]) == 0
    rec = json.loads((out / "frame.json").read_text())
    assert rec["segmentation"]["input"] == "rgb+cm+tp" and (out / "segmentation.png").is_file()


@pytest.mark.parametrize("config", ["rgb", "rgb+cm", "rgb+cm+tp"])
def test_frame_command_runs_every_reference_model_on_every_input_kind(tmp_path, capsys,
                                                                      config):
    """A PCD with its image and calib.json, a KITTI frame folder and a sequence frame,
    with each reference checkpoint: the maps are built with the recording's own
    calibration (the checkpoint's refined extrinsics belong to its rig's sequences), the
    classes at the checkpoint's operating point; rgb+cm+tp needs the frames before, so a
    single frame is refused with a message, never a traceback."""
    from smallobs_lite.files import read_label
    from smallobs_lite.segmenter.runs import reference_checkpoint

    ckpt = str(reference_checkpoint(config))
    seq = sample_sequence("test", 0)
    k = seq.indices[6]
    fr = seq.read_frame(k)
    pcd = export_pcd_frame(fr, seq.calibration, tmp_path / "pcd")
    kitti = export_kitti_frame(fr, seq.calibration, tmp_path / "kitti", index=3)
    inputs = {"pcd": [str(pcd["pcd"]), "--image", str(pcd["image"]), "--calib",
                      str(pcd["calib"])],
              "kitti": [str(kitti), "--index", "3"],
              "sequence": [str(seq.path), "--frame", str(k)]}
    for name, args in inputs.items():
        out = tmp_path / f"out-{name}"
        capsys.readouterr()
        rc = main(["frame", *args, "--out", str(out), "--checkpoint", ckpt])
        err = capsys.readouterr().err
        if config == "rgb+cm+tp" and name != "sequence":
            assert rc == 2 and "needs the frames before this one" in err, err
            assert not out.exists()
            continue
        assert rc == 0, err
        rec = json.loads((out / "frame.json").read_text())["segmentation"]
        assert rec["input"] == config and {p.name for p in out.iterdir()} == {
            "overlay.png", "confidence.png", "segmentation.png", "classes.png", "frame.json"}
        assert rec["operating_point"] is None or 0 < rec["operating_point"]["threshold"] < 1
        if config != "rgb":
            assert "own calibration" in rec["maps_extrinsics"]
        # The result as data: the classes image and the list of detected obstacles.
        classes = read_label(out / "classes.png")
        assert classes.shape == (720, 1280) and set(np.unique(classes)) <= {0, 1, 2}
        obst = rec["obstacles"]
        assert sum(o["pixels"] for o in obst) == rec["pixels"]["obstacle"] == \
            int((classes == 2).sum())
        for o in obst:
            x0, y0, x1, y1 = o["box"]
            assert (classes[y0:y1 + 1, x0:x1 + 1] == 2).sum() >= o["pixels"]
            assert 0 <= o["mean_probability"] <= 1 and o["lidar_points"] >= 0
