"""What ``python -m smallobs_lite bench`` reports: the rows exist and describe the path timed.

The figures themselves are machine-dependent and are read from the benchmark, not asserted.
"""

from __future__ import annotations

from smallobs_lite.bench import bench_lidar, bench_training_blocks
from smallobs_lite.params import TrainParams


def test_training_blocks_cover_the_recipe_network_on_its_crops():
    tp = TrainParams()
    rows = bench_training_blocks(repeats=1)
    names = [r[0] for r in rows]
    assert names == ["enc0", "enc1", "enc2", "enc3", "dec0", "dec1", "dec2", "head",
                     "between blocks", "step"]
    shape = {n: s for n, s, _ in rows}
    h, w = tp.crop
    w0, w1, w2, w3 = tp.widths
    assert shape["enc0"] == f"4x{h}x{w}"
    assert shape["enc3"] == f"{w2}x{h // 8}x{w // 8}"
    assert shape["dec0"] == f"{w3 + w2}x{h // 4}x{w // 4}"  # upsampled + skip, concatenated
    assert shape["dec2"] == f"{w1 + w0}x{h}x{w}"
    assert shape["head"] == f"{w0}x{h}x{w}"


def test_lidar_bench_reports_run_frames_own_stages():
    r = bench_lidar(repeats=1)
    for scan in ("full", "sample"):
        head = f"{scan}_stage_"
        stages = {k[len(head):] for k in r if k.startswith(head)}
        assert stages == {"breakpoints", "plane", "road", "segments"}, stages
    # The KITTI-size row: a 64-ring scan of more than 120k points, its plane inside run_frame.
    assert r["kitti_points"] > 120_000
    assert 0 < r["kitti_plane"] < r["kitti_run_frame"]


def test_every_report_ends_with_the_host_reference(monkeypatch, capsys):
    from smallobs_lite import bench

    monkeypatch.setitem(bench.BENCHES, "stub", lambda frames, repeats, cores: print("row"))
    times = iter([0.0110, 0.0113])
    monkeypatch.setattr(bench, "host_reference", lambda: next(times))
    assert bench.run_bench("stub") == 0
    out = capsys.readouterr().out.splitlines()
    assert out == ["row", "host reference (a fixed pure-Python loop, one core): 11.0 ms "
                   "before, 11.3 ms after"]


def test_a_run_whose_machine_slowed_down_says_so():
    from smallobs_lite.bench import HOST_DRIFT, host_report

    for before, after in ((0.011, 0.021), (0.021, 0.011)):
        text = host_report(before, after)
        assert "warning: the machine ran 1.9x slower at one end" in text, text
    assert "warning" not in host_report(0.0110, 0.0110 * HOST_DRIFT * 0.99)
    assert "warning" in host_report(0.0110, 0.0110 * HOST_DRIFT * 1.01)


def test_the_host_reference_times_its_loop():
    from smallobs_lite.bench import host_reference

    t = host_reference(repeats=1)
    assert 1e-4 < t < 5.0  # 200,000 interpreted steps: milliseconds, on any machine
