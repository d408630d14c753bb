"""run_frame and Pipeline: the same results as the stage-by-stage calls, on a sample frame
and on a frame read back from PCD; state held by the object; parameters passed down."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import smallobs_lite as sol
from smallobs_lite.data.formats import export_pcd_frame, load_pcd_frame
from smallobs_lite.data.paths import sample_sequence
from smallobs_lite.lidar.breakpoints import ring_scan
from smallobs_lite.lidar.road import ground_plane, road_mask
from smallobs_lite.lidar.segments import obstacle_segments
from smallobs_lite.maps.confidence import confidence_map
from smallobs_lite.maps.temporal import TemporalAggregator, lidar_rois

SEGMENT_FIELDS = ("ring", "first", "last", "span_deg", "mean_range", "n_points", "mask", "G",
                  "road")


def _stage_by_stage(points, calib, params: sol.MethodParams):
    lp = params.lidar
    rs = ring_scan(points, lp)
    plane = ground_plane(points, lp)
    road = road_mask(points, lp, rs=rs, plane=plane)
    seg = obstacle_segments(points, lp, rs=rs, road=road, plane=plane)
    cmap = confidence_map(points[seg.mask], calib, params.confidence)
    return rs, plane, road, seg, cmap


def _assert_same(res: sol.FrameResult, rs, plane, road, seg, cmap):
    np.testing.assert_array_equal(res.scan.G, rs.G)
    np.testing.assert_array_equal(res.plane, plane)
    np.testing.assert_array_equal(res.road, road)
    for f in SEGMENT_FIELDS:
        np.testing.assert_array_equal(getattr(res.segments, f), getattr(seg, f), err_msg=f)
    np.testing.assert_array_equal(res.cmap, cmap)
    np.testing.assert_array_equal(res.obstacle_mask, seg.mask)


def test_top_level_exports():
    assert callable(sol.run_frame) and sol.Pipeline and sol.load_sequence
    assert sol.MethodParams().confidence.sigma == sol.ConfidenceParams().sigma


@pytest.mark.parametrize("params", [sol.MethodParams(), sol.MethodParams(
    lidar=sol.LidarParams(d_th=0.25, road="curbs"), confidence=sol.ConfidenceParams(sigma=7))],
    ids=["defaults", "d_th 0.25, curbs, sigma 7"])
def test_run_frame_equals_the_stages_on_a_sample_frame(params):
    seq = sample_sequence("test", 0)
    for k in (seq.indices[3], seq.indices[8]):
        fr = seq.read_frame(k)
        res = sol.run_frame(fr, seq.calibration, params)
        _assert_same(res, *_stage_by_stage(fr.points, seq.calibration, params))
        assert res.params == params
        assert set(res.timings) >= {"breakpoints", "plane", "road", "segments", "confidence",
                                    "total"}
    # an obstacle was found in at least one frame at the defaults (the test is not vacuous)
    hits = [len(sol.run_frame(seq.read_points(k)).segments) for k in seq.indices]
    assert max(hits) >= 1


def test_run_frame_on_a_frame_read_from_pcd(tmp_path):
    seq = sample_sequence("test", 1)
    k = max(seq.indices, key=lambda i: sol.run_frame(seq.read_points(i)).obstacle_mask.sum())
    fr = seq.read_frame(k)
    out = export_pcd_frame(fr, seq.calibration, tmp_path / "pcd")
    frame, calib = load_pcd_frame(out["pcd"], out["image"], out["calib"])
    res = sol.run_frame(frame, calib)
    _assert_same(res, *_stage_by_stage(frame.points, calib, sol.MethodParams()))
    # the PCD round trip keeps the scan exactly: the same obstacles as the sequence frame
    direct = sol.run_frame(fr, seq.calibration)
    assert res.obstacle_mask.sum() > 0
    np.testing.assert_array_equal(res.obstacle_mask, direct.obstacle_mask)
    np.testing.assert_array_equal(res.cmap, direct.cmap)


def test_run_frame_without_calibration_and_with_a_detector():
    seq = sample_sequence("test", 0)
    pts = seq.read_points(seq.indices[4])
    res = sol.run_frame(pts)
    assert res.cmap is None and res.segments is not None
    none = sol.run_frame(pts, seq.calibration, detector=lambda p: np.zeros(len(p), bool))
    assert len(none.segments) == 0 and none.plane is None and none.road is None
    assert none.cmap.max() == 0
    with pytest.raises(ValueError, match="detector: expected a"):
        sol.run_frame(pts, detector=lambda p: np.zeros(3, bool))
    with pytest.raises(TypeError, match="MethodParams"):
        sol.run_frame(pts, params=sol.LidarParams())
    with pytest.raises(ValueError, match=r"\(N, 5\)"):
        sol.run_frame(pts[:, :3])


def test_pipeline_matches_a_hand_wired_aggregator_and_holds_its_state():
    seq = sample_sequence("test", 0)
    pipe = sol.Pipeline("aggregation")
    ta = TemporalAggregator(seq.calibration)
    for k in seq.indices[:6]:
        fr = seq.read_frame(k)
        got = pipe(fr, seq)
        seg = _stage_by_stage(fr.points, seq.calibration, sol.MethodParams())[3]
        cm = confidence_map(fr.points[seg.mask], seq.calibration)
        want = ta.step(fr.image, cm, lidar_rois(fr.points, seg, seq.calibration), fr.pose,
                       fr.index, fr.points[seg.mask])
        np.testing.assert_array_equal(got, want)
    assert len(pipe.state._h.buf) == 4  # the history lives in the object
    pipe.reset()
    assert len(pipe.state._h.buf) == 0
    # two pipelines never share state: a fresh one on frame 5 sees no history
    fresh = sol.Pipeline("aggregation")(seq.read_frame(seq.indices[5]), seq)
    np.testing.assert_array_equal(fresh, sol.run_frame(seq.read_frame(seq.indices[5]),
                                                       seq.calibration).cmap)


def test_pipeline_repeats_exactly():
    """Same input, same output: the ground plane is deterministic, nothing is cached."""
    seq = sample_sequence("test", 1)
    runs = []
    for _ in range(2):
        pipe = sol.Pipeline("aggregation")
        runs.append([pipe(seq.read_frame(k), seq) for k in seq.indices])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_parameters_reach_every_stage():
    seq = sample_sequence("test", 0)
    # The first frame with a detection (a change of the sample world moves it).
    fr, a = next((f, r) for f in map(seq.read_frame, seq.indices)
                 if (r := sol.run_frame(f, seq.calibration)).obstacle_mask.sum() > 0)
    b = sol.run_frame(fr, seq.calibration, sol.MethodParams(
        confidence=sol.ConfidenceParams(sigma=7.0)))
    assert a.obstacle_mask.sum() > 0
    assert (b.cmap > 0.01).sum() > (a.cmap > 0.01).sum()  # wider Gaussians
    c = sol.run_frame(fr, seq.calibration, sol.MethodParams(lidar=sol.LidarParams(d_th=5.0)))
    assert c.obstacle_mask.sum() < a.obstacle_mask.sum()
    t = sol.Pipeline("aggregation", sol.MethodParams(temporal=sol.TemporalParams(history=1)))
    t(fr, seq)
    assert t.state._h.history == 1


@pytest.mark.parametrize("kind", sol.pipeline.MAP_KINDS)
def test_a_mask_only_detector_runs_through_every_map_kind(kind):
    """One detector contract: a detector that returns only a mask gets segments from its
    mask's runs (mask_segments), which temporal propagation places its ROIs at. Given the
    geometric detector's own mask it makes the geometric pipeline's maps."""
    from smallobs_lite.lidar.baselines import ransac_obstacles

    seq = sample_sequence("test", 0)

    def geometric_mask(points):
        return sol.run_frame(points).obstacle_mask

    plain = sol.Pipeline(kind)
    as_mask = sol.Pipeline(kind, detector=geometric_mask)
    ransac = sol.Pipeline(kind, detector=ransac_obstacles)
    propagated = 0
    for k in seq.indices[:6]:
        fr = seq.read_frame(k)
        want = plain.run(fr, seq)
        got = as_mask.run(fr, seq)
        np.testing.assert_array_equal(got.obstacle_mask, want.obstacle_mask)
        np.testing.assert_array_equal(got.map, want.map)
        np.testing.assert_array_equal(got.segments.first, want.segments.first)
        np.testing.assert_array_equal(got.segments.last, want.segments.last)
        res = ransac.run(fr, seq)
        assert res.map.shape == (seq.calibration.height, seq.calibration.width)
        assert res.segments.mask.sum() == res.obstacle_mask.sum() > 0
        if kind != "current":
            assert res.temporal_map is not None
            propagated += int((res.temporal_map > res.cmap).any())
    if kind == "aggregation":  # past RANSAC detections were pasted into later maps
        assert propagated > 0


def test_mask_segments_are_the_runs_of_the_mask_on_each_ring():
    from smallobs_lite.lidar.breakpoints import ring_scan
    from smallobs_lite.lidar.segments import mask_segments

    seq = sample_sequence("test", 0)
    pts = seq.read_points(seq.indices[3])
    rs = ring_scan(pts)
    mask = np.zeros(len(pts), bool)
    r0 = rs.index[rs.start[2]:rs.end[2]]  # ring 2's returns in azimuth order
    mask[r0[10:15]] = True
    mask[r0[20:21]] = True
    mask[r0[-3:]] = True  # the ring's last returns: not joined to its first
    seg = mask_segments(pts, mask, rs=rs)
    assert seg.ring.tolist() == [int(rs.ring_ids[2])] * 3
    assert seg.first.tolist() == [r0[10], r0[20], r0[-3]]
    assert seg.last.tolist() == [r0[14], r0[20], r0[-1]]
    assert seg.n_points.tolist() == [5, 1, 3]
    assert seg.mean_range[0] == pytest.approx(rs.range[rs.start[2] + 10:rs.start[2] + 15].mean())
    assert len(mask_segments(pts, np.zeros(len(pts), bool), rs=rs)) == 0
    with pytest.raises(ValueError, match="mask: expected a bool mask"):
        mask_segments(pts, np.zeros(3, bool))


def test_a_run_records_the_detector_its_maps_were_built_with():
    """Checkpoints record the detector truthfully (they always said "geometric"); one that
    is not the geometric detector cannot be rebuilt from the checkpoint, and says so."""
    from smallobs_lite.lidar.baselines import RansacDetector
    from smallobs_lite.params import TrainParams
    from smallobs_lite.segmenter.inputs import build_set
    from smallobs_lite.segmenter.runs import inputs_of, run_config

    small = sample_sequence("test", 0)
    geo = build_set([small], "rgb+cm")
    ran = build_set([small], "rgb+cm", detector=RansacDetector())
    mine = build_set([small], "rgb+cm", detector=lambda p: np.zeros(len(p), bool))
    assert (geo.detector, ran.detector, mine.detector) == ("geometric", "ransac", "custom")
    assert build_set([small], "rgb", detector=RansacDetector()).detector == "geometric"
    assert run_config(ran, TrainParams())["detector"] == "ransac"
    with pytest.raises(ValueError, match="detector 'ransac': only the geometric"):
        inputs_of(run_config(ran, TrainParams()))
    assert inputs_of(run_config(geo, TrainParams()))["input"] == "rgb+cm"


def test_diagnostics_from_the_ring_scan_are_the_ones_computed_afresh():
    """run_frame hands diagnose its ring scan (shared heights, a range bound for the
    millimetre check): the diagnostics are those computed without it, on every sample
    test frame and on the same frames in millimetres (which must still warn)."""
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.pipeline import diagnose

    seq = sample_sequence("test", 0)
    for k in seq.indices:
        for scale in (1.0, 1000.0):
            P = seq.read_points(k).copy()
            P[:, :3] *= scale
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = sol.run_frame(P, seq.calibration)
            fresh = diagnose(P, r.params, r.plane, r.road, seq.calibration)
            assert r.diagnostics == fresh, (k, scale)
            assert ("millimetres" in " ".join(fresh["warnings"])) == (scale > 1)
