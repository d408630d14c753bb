"""Road isolation is one table (issue: one place composes the stages): a method registered
once runs through run_frame, the Pipeline, the widget and the ablation."""

from __future__ import annotations

import numpy as np
import pytest

import smallobs_lite as sol
from smallobs_lite.data.paths import sample_sequence, samples_root
from smallobs_lite.lidar.road import ROAD_METHODS, plane_needed, register_road_method
from smallobs_lite.lidar.segments import obstacle_segments


class Band:
    """A toy road: the points within ``half_width`` m of the forward axis, ahead. Counts
    its calls and records the plane it was given."""

    def __init__(self, half_width: float = 4.0):
        self.half_width, self.calls, self.planes = half_width, 0, []

    def __call__(self, points, params, rs, plane, label=None, calib=None):
        self.calls += 1
        self.planes.append(plane)
        return (points[:, 0] > 0) & (np.abs(points[:, 1]) < self.half_width)


@pytest.fixture
def band():
    """The toy registered as "band" (needs no plane) and "band_plane" (needs one)."""
    toy, toy_plane = Band(), Band()
    register_road_method("band", toy, needs_plane=False)
    register_road_method("band_plane", toy_plane, needs_plane=True)
    yield toy, toy_plane
    ROAD_METHODS.pop("band")
    ROAD_METHODS.pop("band_plane")


def _params(road: str, **lidar) -> sol.MethodParams:
    return sol.MethodParams(lidar=sol.LidarParams(road=road, **lidar))


def test_a_registered_road_method_runs_through_run_frame(band):
    toy, toy_plane = band
    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[4])
    want = toy(fr.points, None, None, None)
    res = sol.run_frame(fr, seq.calibration, _params("band", max_height=None))
    np.testing.assert_array_equal(res.road, want)
    assert res.plane is None and toy.planes[-1] is None  # neither needed nor fitted
    seg = obstacle_segments(fr.points, res.params.lidar, road=want, plane=None)
    np.testing.assert_array_equal(res.obstacle_mask, seg.mask)
    assert not (res.obstacle_mask & ~want).any()
    # The height gate needs the plane whatever the method; a method that needs it gets it.
    assert sol.run_frame(fr, params=_params("band")).plane is not None
    res = sol.run_frame(fr, params=_params("band_plane", max_height=None))
    assert res.plane is not None and toy_plane.planes[-1] is res.plane
    assert plane_needed(sol.LidarParams(road="band_plane", max_height=None))
    assert not plane_needed(sol.LidarParams(road="band", max_height=None))
    # The table is the parameter's vocabulary: a name it lacks is refused by LidarParams.
    with pytest.raises(ValueError, match=r"lidar.road: expected one of \(.*'band'"):
        sol.LidarParams(road="bnad")


def test_a_registered_road_method_runs_through_the_pipeline_and_the_widget(band):
    from smallobs_lite.course.widgets import BreakpointExplorer

    toy, _ = band
    seq = sample_sequence("test", 0)
    prm = _params("band")
    pipe = sol.Pipeline("aggregation", prm)
    for k in seq.indices[:3]:
        got = pipe.run(seq.read_frame(k), seq)
        np.testing.assert_array_equal(got.road, toy(got.points, None, None, None))
    fr = seq.read_frame(seq.indices[4])
    calls = toy.calls
    w = BreakpointExplorer(fr, seq.calibration, prm)
    assert toy.calls == calls + 1  # the widget's first run_frame
    segs, _ = w.recompute(d_th=0.3)
    assert toy.calls == calls + 1  # a slider move reuses the road, as with the built-ins
    np.testing.assert_array_equal(w.road, toy(fr.points, None, None, None))
    np.testing.assert_array_equal(segs.road, w.road)


def test_a_registered_road_method_runs_through_the_ablation(band, tmp_path, monkeypatch):
    import smallobs_lite.segmenter.inputs as inputs
    from smallobs_lite.ablation import AblationSettings, run_ablation
    from smallobs_lite.params import RefineParams, TrainParams

    toy, _ = band
    built = []
    real = inputs.build_set

    def spy(sequences, input="rgb+cm", params=None, **kw):
        before = toy.calls
        out = real(sequences, input, params, **kw)
        built.append((input, params.lidar.road, len(out), toy.calls - before))
        return out

    monkeypatch.setattr(inputs, "build_set", spy)  # the ablation imports it when it runs
    tiny = TrainParams(iters=2, eval_every=2, batch=2, crop=(48, 64))
    s = AblationSettings(seeds=1, configs=("cm/true-s5",), max_frames=2, base=None,
                         train=tiny, calib_frames=2, refine=RefineParams(max_iters=5),
                         method=_params("band"), checkpoints=())
    rec = run_ablation(samples_root(), s, out=tmp_path, progress=False)
    assert rec["settings"]["method"]["lidar"]["road"] == "band"
    # Every split's maps were built with the toy road, one call per frame of the split.
    assert [(i, r) for i, r, _, _ in built] == [("rgb+cm", "band")] * 3
    assert all(calls == frames > 0 for _, _, frames, calls in built), built


def test_registering_is_checked(band):
    with pytest.raises(ValueError, match="'band' is already registered"):
        register_road_method("band", Band(), needs_plane=False)
    with pytest.raises(TypeError, match="function: expected a callable"):
        register_road_method("other", 3, needs_plane=False)
    with pytest.raises(ValueError, match="name: expected an identifier"):
        register_road_method("two words", Band(), needs_plane=False)
    register_road_method("broken", lambda *a: np.ones(3, bool), needs_plane=False)
    try:
        pts = sample_sequence("test", 0).read_points(0)
        with pytest.raises(ValueError, match=r"road method 'broken': expected a \(\d+,\) bool"):
            sol.run_frame(pts, params=_params("broken"))
    finally:
        ROAD_METHODS.pop("broken")


def test_the_ransac_baseline_isolates_the_road_as_run_frame_does(band, monkeypatch):
    """ransac_obstacles takes its road from isolate_road, run_frame's own step: the
    registered method, and a ground plane only where the method or the gate needs one
    (it fitted one always)."""
    import smallobs_lite.lidar.road as road
    from smallobs_lite.lidar.baselines import ransac_obstacles

    toy, _ = band
    fr = sample_sequence("test", 0).read_frame(4)
    fitted = []
    real = road.ground_plane
    monkeypatch.setattr(road, "ground_plane", lambda *a, **k: fitted.append(1) or real(*a, **k))
    lp = sol.LidarParams(road="band", max_height=None)
    mask = ransac_obstacles(fr.points, lp)
    assert toy.calls == 1 and toy.planes == [None] and not fitted
    assert mask.any() and not (mask & ~toy(fr.points, None, None, None)).any()
    plane, on_road = road.isolate_road(fr.points, lp)
    assert plane is None and np.array_equal(on_road, sol.run_frame(fr, params=_params(
        "band", max_height=None)).road)
    ransac_obstacles(fr.points, sol.LidarParams(road="band"))  # the height gate needs it
    assert fitted == [1]


def test_the_first_planes_timing_holds_no_module_import():
    """numpy loads numpy.random lazily; the plane fit draws its hypotheses from it, so
    without road.py importing it the first frame's ``plane`` timing (what `frame`
    prints) held that import (about 11 ms beside a 2 ms fit). Checked in a fresh
    process, as `frame` runs."""
    import subprocess
    import sys

    # numpy alone does not load it (else this test could not fail); road.py does.
    code = ("import sys, numpy\n"
            "print('numpy.random' in sys.modules)\n"
            "import smallobs_lite.lidar.road\n"
            "print('numpy.random' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out == ["False", "True"], out
