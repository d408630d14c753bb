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


def test_every_report_ends_with_the_host_reference_and_the_allocator(monkeypatch, capsys):
    import platform

    from smallobs_lite import bench

    calls = []
    times = iter([0.0110, 0.0113])
    monkeypatch.setitem(bench.BENCHES, "stub",
                        lambda frames, repeats, cores: (calls.append("bench"), print("row")))
    monkeypatch.setattr(bench, "host_reference", lambda: (calls.append("ref"), next(times))[1])
    assert bench.run_bench("stub") == 0
    assert calls == ["ref", "bench", "ref"]
    out = capsys.readouterr().out.splitlines()
    from smallobs_lite.optional import allocator_state

    assert out == ["row", "host reference (a fixed pure-Python loop, one core, Python "
                   f"{platform.python_version()}): 11.0 ms before, 11.3 ms after",
                   f"memory allocator: {allocator_state()}"]


def test_a_run_whose_machine_slowed_down_says_so():
    import pytest

    from smallobs_lite.bench import HOST_DRIFT, host_report

    for before, after in ((0.011, 0.021), (0.021, 0.011)):
        text = host_report(before, after)
        assert "warning: the machine ran 1.91x slower at one end" in text, text
    assert "warning" not in host_report(1.0, HOST_DRIFT)  # 1.25 exactly: not more than it
    assert "warning" in host_report(1.0, HOST_DRIFT * 1.001)
    for bad in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="positive time"):
            host_report(bad, 0.011)


def test_the_host_reference_is_the_median_of_its_loop(monkeypatch):
    import pytest

    from smallobs_lite import bench

    seen = {}

    def fake_median_time(fn, repeats, warmup):
        seen.update(result=fn(), repeats=repeats, warmup=warmup)
        return 0.5

    monkeypatch.setattr(bench, "median_time", fake_median_time)
    monkeypatch.setattr(bench, "HOST_LOOP", 4)
    assert bench.host_reference(repeats=7) == 0.5
    assert seen == {"result": 0 + 1 + 4 + 9, "repeats": 7, "warmup": 1}
    with pytest.raises(ValueError, match="repeats"):
        bench.host_reference(repeats=0)
