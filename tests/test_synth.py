"""The synthetic world: VLP-16 geometry, labels, obstacles, determinism, atomic output."""

from __future__ import annotations

import importlib
import json
import os

import numpy as np
import pytest

from smallobs_lite.data import VLP16_ELEVATIONS_DEG, elevation_deg, load_sequence
from smallobs_lite.files import load_npy, read_uint16_png
from smallobs_lite.geometry import pixel_index, pose_from_odometry, project, se3_inverse, so3_log
from smallobs_lite.synth import OBSTACLE_KINDS, generate, verify_manifest
from smallobs_lite.synth.world import _obstacle_mesh


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "tiny"
    generate(out, preset="tiny", frames=4, progress=False)
    return out / "test" / "syn_tiny"


def test_vlp16_geometry(tiny):
    pts = load_sequence(tiny)[1].points
    ring = pts[:, 4].astype(int)
    assert set(ring.tolist()) == set(range(16))
    el = elevation_deg(pts)
    for r in range(16):
        e = el[ring == r]
        assert np.abs(e - VLP16_ELEVATIONS_DEG[r]).max() < 0.05, f"ring {r}"
    # Azimuth step: consecutive returns of one ring are 0.2 deg apart (or a multiple of it
    # where returns were dropped); the spin is clockwise, so atan2(y, x) decreases.
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    steps = np.mod(-np.diff(az[ring == 0]), 360.0)
    steps = steps[steps < 10]
    assert np.median(steps) == pytest.approx(0.2, abs=1e-3)
    multiples = steps / 0.2
    assert np.abs(multiples - np.round(multiples)).max() < 0.01
    rng = np.linalg.norm(pts[:, :3], axis=1)
    assert rng.min() >= 0.9 and rng.max() <= 100.0
    assert 15_000 < len(pts) < 28_800  # drop-outs and sky leave fewer than 16 x 1800
    near = rng < 20
    q = rng[near] / 0.002
    assert np.abs(q - np.round(q)).max() < 0.05  # 2 mm range quantisation


def test_range_noise_on_the_road(tiny):
    seq = load_sequence(tiny)
    f = seq[2]
    lab = load_npy(tiny / "ground_truth" / "lidar_labels" / "0000000002.npy")
    T = pose_from_odometry(load_npy(tiny / "ground_truth" / "poses" / "0000000002.npy"))
    road = f.points[lab[:, 0] == 1, :3].astype(np.float64)
    z = road @ T[:3, :3].T[:, 2] + T[2, 3]
    assert len(road) > 2000
    assert abs(np.median(z)) < 0.01  # the road is the plane z = 0
    assert 0.001 < np.std(z) < 0.015  # sigma 1.2 cm along mostly grazing rays


def test_labels_and_consistency_between_sensors(tiny):
    seq = load_sequence(tiny)
    f = seq[3]
    assert f.image.shape == (720, 1280, 3) and set(np.unique(f.label)) <= set(range(10))
    assert {0, 1} <= set(np.unique(f.label).tolist())
    lab = load_npy(tiny / "ground_truth" / "lidar_labels" / "0000000003.npy")
    assert lab.shape == (len(f.points), 2) and lab.dtype == np.uint16
    assert set(np.unique(lab[:, 0]).tolist()) <= set(range(10))
    # Points projected with the true extrinsics land on pixels of the same class.
    pr = project(f.points, seq.calibration)
    ij = pixel_index(pr.uv[pr.valid])
    agree = np.mean(f.label[ij[:, 1], ij[:, 0]] == lab[pr.valid, 0])
    assert agree > 0.97
    inst = read_uint16_png(tiny / "ground_truth" / "instances" / "0000000003.png")
    assert np.array_equal(inst > 0, f.label >= 2)


def test_calibration_true_and_coarse(tiny):
    c = load_sequence(tiny).calibration
    assert (c.width, c.height) == (1280, 720) and 690 <= c.fx <= 710 and c.fx == c.fy
    assert abs(c.cx - 640) < 10 and abs(c.cy - 360) < 10
    err = c.T_cam_lidar_coarse @ se3_inverse(c.T_cam_lidar)
    rot_deg = np.degrees(np.linalg.norm(so3_log(err[:3, :3])))
    # err = [dR, dt] applied in the camera frame; its translation is the offset.
    assert 0.5 <= rot_deg <= 2.0
    lidar_in_cam = c.T_cam_lidar[:3, 3]
    moved = err[:3, :3] @ lidar_in_cam + err[:3, 3] - lidar_in_cam
    assert 0.0 < np.linalg.norm(err[:3, 3]) <= 0.10 + 1e-9 and np.linalg.norm(moved) < 0.2


def test_odometry_is_noisy_but_close(tiny):
    seq = load_sequence(tiny)
    odo = [seq.read_pose(k) for k in seq.indices]
    true = [pose_from_odometry(load_npy(tiny / "ground_truth" / "poses" / f"{k:010d}.npy"))
            for k in seq.indices]
    np.testing.assert_allclose(odo[0], np.eye(4), atol=1e-12)
    for k in range(1, len(odo)):
        d_odo = se3_inverse(odo[k - 1]) @ odo[k]
        d_true = se3_inverse(true[k - 1]) @ true[k]
        step = np.linalg.norm(d_true[:3, 3])
        assert 0.45 <= step <= 1.05  # 5-10 m/s at 10 Hz
        err = np.linalg.norm(d_odo[:3, 3] - d_true[:3, 3])
        assert 1e-5 < err < 0.08


def test_obstacle_kinds_and_sizes(tiny):
    import smallobs_lite

    o3d = smallobs_lite.import_open3d()
    assert len(OBSTACLE_KINDS) >= 8
    rng = np.random.default_rng(0)
    for kind in OBSTACLE_KINDS:
        for _ in range(5):
            size = np.array([rng.uniform(*r) for r in kind["size"]])
            assert 0.10 <= size.max() <= 0.50
            v, t = _obstacle_mesh(o3d, kind["name"], size, rng)
            np.testing.assert_allclose(v.max(0) - v.min(0), size, rtol=1e-6)
            assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    obstacles = json.loads((tiny / "ground_truth" / "obstacles.json").read_text())
    assert obstacles and all(0.10 <= max(o["size"]) <= 0.50 for o in obstacles)
    assert all(2 <= o["label"] <= 9 for o in obstacles)


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    """Byte-identical on one machine (across CPUs: the rule of synth.compare, tested in
    test_samples.py)."""
    a = generate(tmp_path / "a", preset="tiny", frames=2, seed=5, progress=False)[0]
    b = generate(tmp_path / "b", preset="tiny", frames=2, seed=5, progress=False)[0]
    c = generate(tmp_path / "c", preset="tiny", frames=2, seed=6, progress=False)[0]
    ma = (tmp_path / "a" / "MANIFEST.sha256").read_text()
    assert ma == (tmp_path / "b" / "MANIFEST.sha256").read_text()
    assert ma != (tmp_path / "c" / "MANIFEST.sha256").read_text()
    assert len(ma.splitlines()) == 1 + 2 * 7 + 2  # calib, 7 files per frame, 2 json
    assert verify_manifest(tmp_path / "a") == []
    (a / "velodyne" / "0000000001.npy").write_bytes(b"x")
    assert verify_manifest(tmp_path / "a") == ["sha256 differs: test/syn_tiny/velodyne/"
                                               "0000000001.npy"]
    assert b.name == c.name


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="--preset: unknown preset 'huge'"):
        generate(tmp_path / "x", preset="huge")
    with pytest.raises(ValueError, match="--frames"):
        generate(tmp_path / "x", preset="tiny", frames=-1)
    with pytest.raises(ValueError, match="--seed"):
        generate(tmp_path / "x", preset="tiny", seed=-3)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "something").write_text("keep me")
    with pytest.raises(FileExistsError, match="--overwrite"):
        generate(tmp_path / "full", preset="tiny", frames=1, progress=False)
    assert (tmp_path / "full" / "something").read_text() == "keep me"
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="not a folder"):
        generate(tmp_path / "file", preset="tiny")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if os.access(ro, os.W_OK):  # root ignores permissions: use a path under a file
            target = tmp_path / "file" / "sub"
            with pytest.raises((PermissionError, ValueError)):
                generate(target, preset="tiny", frames=1, progress=False)
        else:
            with pytest.raises(PermissionError, match="not writable"):
                generate(ro / "out", preset="tiny", frames=1, progress=False)
    finally:
        ro.chmod(0o700)


def test_interrupted_run_leaves_nothing_half_written(tmp_path, monkeypatch):
    generate_module = importlib.import_module("smallobs_lite.synth.generate")
    real = generate_module._write_frame
    calls = {"n": 0}

    def failing(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(generate_module, "_write_frame", failing)
    with pytest.raises(KeyboardInterrupt):
        generate(tmp_path / "out", preset="tiny", frames=3, progress=False)
    left = [p for p in (tmp_path / "out").rglob("*") if p.is_file()]
    assert left == []
    assert not any(p.name.startswith(".tmp") for p in (tmp_path / "out").rglob("*"))


def test_overwrite_replaces_a_sequence(tmp_path):
    generate(tmp_path / "o", preset="tiny", frames=1, progress=False)
    generate(tmp_path / "o", preset="tiny", frames=2, progress=False, overwrite=True)
    assert len(load_sequence(tmp_path / "o" / "test" / "syn_tiny")) == 2
    assert not [p for p in (tmp_path / "o" / "test").iterdir() if p.name.startswith(".")]


def test_course_data_generates_once_then_reuses(tmp_path, monkeypatch):
    from smallobs_lite.synth import course as datasets

    monkeypatch.setenv("SMALLOBS_CACHE", str(tmp_path / "cache"))
    root = datasets.course_data(preset="tiny", progress=False)
    assert root == tmp_path / "cache" / "tiny-seed0"
    stamp = (root / "MANIFEST.sha256").stat().st_mtime_ns
    assert datasets.course_data(preset="tiny", progress=False) == root
    assert (root / "MANIFEST.sha256").stat().st_mtime_ns == stamp
    assert len(load_sequence(root / "test" / "syn_tiny")) == 3


def test_course_data_waits_for_another_process_generating_it(tmp_path):
    """Two callers at once (two notebooks, two test workers): the second waits on the lock
    while the first generates, then reuses the set instead of generating it again."""
    import subprocess
    import sys

    from filelock import FileLock

    cache = tmp_path / "cache"
    cache.mkdir()
    root = cache / "tiny-seed0"
    env = {**os.environ, "SMALLOBS_CACHE": str(cache)}
    with FileLock(str(cache / ".tiny-seed0.lock")):
        proc = subprocess.Popen(
            [sys.executable, "-c", "from smallobs_lite.synth.course import course_data; "
             "print(course_data('tiny', progress=False), flush=True)"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        first = proc.stdout.readline()
        assert "another process is generating it" in first, first + proc.stderr.read()
        assert not root.exists()  # the waiting caller has not started its own
        generate(root, preset="tiny", seed=0, progress=False)  # as the lock's holder
        stamp = (root / "MANIFEST.sha256").stat().st_mtime_ns
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    assert out.strip() == str(root)
    assert (root / "MANIFEST.sha256").stat().st_mtime_ns == stamp  # reused


def test_rig_geometry_matches_the_ring_distances():
    """At a 1.75 m roof mount the lowest rings meet the road at 6.5, 7.6, 9.0 ... 33 m, and
    at 50 m the lowest ring still above the road (-1 deg) is 0.88 m up: no 15 cm obstacle
    there can be hit."""
    from smallobs_lite.synth.rig import (
        RIGS,
        hit_fraction,
        hittable_rings,
        ring_ground_distances,
        ring_heights,
    )

    d = ring_ground_distances(1.75)
    np.testing.assert_allclose(d[:4], [6.53, 7.58, 9.00, 11.05], atol=0.01)
    assert np.isinf(d[8:]).all() and d[7] == pytest.approx(100.3, abs=0.1)
    assert ring_heights(50.0, 1.75)[0, 7] == pytest.approx(1.75 - 50 * np.tan(np.radians(1)),
                                                            abs=1e-9)
    roof = hittable_rings(0.15, [10, 20, 30, 40, 50], *RIGS["roof"])
    assert roof[-1] == 0 and roof[:2].sum() >= 1
    assert hittable_rings(0.15, [45, 50], *RIGS["low"]).sum() >= 1
    assert hit_fraction(0.15, (40, 50), *RIGS["roof"]) == 0.0
    assert hit_fraction(0.15, (40, 50), *RIGS["low"]) > 0.1
    assert 0 < hit_fraction(0.15, (0, 10), *RIGS["roof"]) < 1


def test_course_rig_is_tilted_and_its_low_ring_reaches_50_m():
    """The samples use the course rig: 1 deg nose-down, so the -1 deg ring (ring 7) meets
    the road near 50 m instead of never (chapter 02, section 8)."""
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.data.truth import point_labels, truth_path

    seq = sample_sequence("test", 0)
    scene = json.loads(truth_path(seq, "scene").read_text())
    assert scene["rig"] == "tilted" and scene["lidar_tilt_deg"] == -1.0
    assert 1.675 <= scene["lidar_height_m"] <= 1.825
    d = []
    for k in seq.indices:
        pts = seq.read_points(k)
        road = (point_labels(seq, k)[:, 0] == 1) & (pts[:, 4] == 7)
        d += np.hypot(pts[road, 0], pts[road, 1]).tolist()
    assert len(d) > 100
    assert 38 < np.median(d) < 60, np.median(d)  # level: no return from the road at all


def test_label_stride_writes_every_other_label(tmp_path):
    from smallobs_lite.synth.generate import SequenceSpec, generate_sequence

    spec = SequenceSpec("val", "syn_stride", 5, False, False, label_stride=2)
    path = generate_sequence(spec, tmp_path / "syn_stride", seed=3, preset="test")
    seq = load_sequence(path)
    assert sorted(int(p.stem) for p in (path / "labels").glob("*.png")) == [0, 2, 4]
    assert len(seq.indices) == 5
    assert [seq.has_label(i) for i in range(5)] == [True, False, True, False, True]
    assert json.loads((path / "ground_truth" / "scene.json").read_text())["label_stride"] == 2


def test_one_vehicle_one_calibration(tmp_path, monkeypatch):
    """Sequences of a preset share their vehicle's camera and calibrations (the samples:
    all four); a sequence with ``vehicle=None`` has a camera of its own; a cached set made
    by another generator version is made again."""
    from smallobs_lite.data import Calibration, load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.synth import GENERATOR_VERSION
    from smallobs_lite.synth import course as datasets
    from smallobs_lite.synth.generate import SequenceSpec, generate_sequence

    calibs = [load_sequence(p).calibration for sp in ("train", "val", "test")
              for p in load_split(samples_root(), sp)]
    assert len(calibs) == 4
    for c in calibs[1:]:
        for a, b in ((c.K, calibs[0].K), (c.T_cam_lidar, calibs[0].T_cam_lidar),
                     (c.T_cam_lidar_coarse, calibs[0].T_cam_lidar_coarse)):
            np.testing.assert_array_equal(a, b)
    own = generate_sequence(SequenceSpec("val", "syn_own", 1, False, False, vehicle=None),
                            tmp_path / "syn_own", seed=0, preset="test")
    car = generate_sequence(SequenceSpec("val", "syn_car", 1, False, False),
                            tmp_path / "syn_car", seed=0, preset="test")
    c_own, c_car = Calibration.load(own / "calib.json"), Calibration.load(car / "calib.json")
    assert not np.allclose(c_own.T_cam_lidar, c_car.T_cam_lidar)
    np.testing.assert_array_equal(c_car.T_cam_lidar, calibs[0].T_cam_lidar)  # seed 0's car
    assert json.loads((car / "ground_truth" / "scene.json").read_text())["vehicle"] == "car"
    with pytest.raises(ValueError, match="x: vehicle must be a non-empty name or None"):
        SequenceSpec("val", "x", 2, False, False, vehicle="")

    root = tmp_path / "cache" / "tiny-seed0"
    (root / "test").mkdir(parents=True)
    car.rename(root / "test" / "syn_car")
    (root / "MANIFEST.sha256").write_text("")
    scene = root / "test" / "syn_car" / "ground_truth" / "scene.json"
    old = json.loads(scene.read_text()) | {"generator_version": "0"}
    scene.write_text(json.dumps(old))
    assert datasets._generator_version(root) == "0" != GENERATOR_VERSION
    monkeypatch.setenv("SMALLOBS_CACHE", str(tmp_path / "cache"))
    assert datasets.course_data(preset="tiny", progress=False) == root
    assert datasets._generator_version(root) == GENERATOR_VERSION
    assert load_sequence(root / "test" / "syn_tiny").num_labelled == 3


def test_unknown_rig_is_refused(tmp_path):
    from smallobs_lite.synth.generate import SequenceSpec

    with pytest.raises(ValueError, match="x: rig: unknown rig 'mast'"):
        SequenceSpec("val", "x", 2, False, False, rig="mast")
    with pytest.raises(ValueError, match="x: label_stride must be a positive integer"):
        SequenceSpec("val", "x", 2, False, False, label_stride=0)
    from smallobs_lite.synth import lidar_only_scans

    with pytest.raises(ValueError, match="rig: unknown rig 'mast'"):
        lidar_only_scans(sequences=1, rig="mast")
    assert not any(tmp_path.iterdir())  # nothing written


def test_camouflaged_obstacles_are_hard_to_see():
    """About a third of the sample test split's obstacles are camouflaged, and their
    grey-level contrast to the road is mostly under one road-texture sigma while the
    other obstacles' is not."""
    from smallobs_lite.data import load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.data.truth import obstacles
    from smallobs_lite.synth.stats import obstacle_contrast

    cam, other, kinds = [], [], []
    for path in load_split(samples_root(), "test"):
        table = obstacles(path)
        kinds += [o["camouflaged"] for o in table.values()]
        for r in obstacle_contrast(path):
            (cam if table[r["instance"]]["camouflaged"] else other).append(r["contrast"])
    assert 0.15 < np.mean(kinds) < 0.6
    assert len(cam) >= 10 and len(other) >= 10
    assert np.median(cam) < 1.0 < np.median(other)


@pytest.mark.skipif(os.name != "posix", reason="a process's existence is asked by signal 0")
def test_a_killed_runs_temporary_folder_is_removed_and_a_live_ones_is_kept(tmp_path):
    """A run killed outright (SIGKILL: no except clause runs) leaves .tmp-<name>-<pid>;
    the next run removes it when that process is gone, and leaves a running one's."""
    import subprocess
    import sys

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    seq_dir = tmp_path / "out" / "test"
    dead = seq_dir / f".tmp-syn_tiny-{gone}"
    live = seq_dir / f".tmp-syn_tiny-{os.getppid()}"
    for d in (dead, live):
        (d / "image").mkdir(parents=True)
        (d / "image" / "0000000000.png").write_bytes(b"half")
    generate(tmp_path / "out", preset="tiny", frames=1, progress=False, overwrite=True)
    assert not dead.exists()
    assert live.exists()


def _views():
    """Camera poses over two worlds: curbs and shadows, and neither."""
    from smallobs_lite.synth.world import build_world

    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical frame in the vehicle's
    for seed, curbs, shadows in ((0, True, True), (1, False, False)):
        world = build_world(np.random.default_rng(seed), length=90.0, curbs=curbs,
                            curvy=True, ego_s_range=(8.0, 30.0), ego_lateral=1.6,
                            shadows=shadows)
        for s in (10.0, 24.0):
            (xy,), (hd,) = world.route.at([s], 1.6)
            c, sn = np.cos(hd), np.sin(hd)
            Tw = np.eye(4)
            Tw[:3, :3] = [[c, -sn, 0], [sn, c, 0], [0, 0, 1]]
            Tw[:3, 3] = [xy[0], xy[1], 1.7]
            yield world, Tw @ T


@pytest.mark.skipif(not importlib.util.find_spec("numba"),
                    reason="numba is not installed: only the torch engine runs")
def test_the_compiled_shading_gives_the_torch_engines_bytes(monkeypatch):
    """The camera's two shading engines (sensors._shade_torch, the reference and the
    fallback without numba, and the compiled passes of synth.shade_kernel) give the same
    gain before gamma, image, labels, instance ids and depth, bit for bit: on full frames
    with and without shadows, and on small odd-sized images whose pixel counts split
    unevenly between the threads."""
    from smallobs_lite.synth import sensors

    K = np.array([[700.0, 0, 640], [0, 700.0, 360], [0, 0, 1]])
    sizes = [(1280, 720, K), (97, 61, K * [[0.08], [0.08], [1]]),
             (1, 1, np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]]))]
    n = 0
    for world, pose in _views():
        for w, h, k in sizes:
            out, gain = {}, {}
            for engine in ("torch", "numba"):
                monkeypatch.setattr(sensors, "_ENGINE", engine)
                monkeypatch.setattr(sensors, "_PROBE", {})
                out[engine] = sensors.render_camera(world, pose, k, w, h)
                gain[engine] = sensors._PROBE["gain"]
            # The float the pixels are made of, before gamma: bit for bit, not only
            # where it moves an 8-bit value.
            assert gain["torch"].dtype == gain["numba"].dtype == np.float32
            assert np.array_equal(gain["torch"].view(np.uint32), gain["numba"].view(np.uint32))
            for f in ("image", "label", "instance", "depth"):
                a, b = getattr(out["torch"], f), getattr(out["numba"], f)
                assert a.dtype == b.dtype and a.shape == b.shape, (f, a.dtype, b.dtype)
                assert np.array_equal(a, b), (f, w, h, int((a != b).sum()))
            n += 1
    assert n == 12
    img = out["numba"].image
    assert img.shape == (1, 1, 3)
    # Exposures other than the world's, a negative one included (its gain is clamped).
    for exposure in (-0.5, 0.0, 2.5):
        for engine in ("torch", "numba"):
            monkeypatch.setattr(sensors, "_ENGINE", engine)
            monkeypatch.setattr(sensors, "_PROBE", {})
            out[engine] = sensors.render_camera(world, pose, sizes[1][2], 97, 61,
                                                exposure=exposure)
            gain[engine] = sensors._PROBE["gain"]
        assert np.array_equal(gain["torch"].view(np.uint32), gain["numba"].view(np.uint32))
        assert np.array_equal(out["torch"].image, out["numba"].image), exposure
    assert sensors.shading_engine() == "numba"
