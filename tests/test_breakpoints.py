"""Breakpoints, segments, road isolation and the loop reference (issue: LiDAR cues)."""

from __future__ import annotations

import numpy as np
import pytest

import smallobs_lite as sol
from smallobs_lite.data import VLP16_ELEVATIONS_DEG
from smallobs_lite.lidar.breakpoints import (
    breakpoints_loop,
    detect_breakpoints,
    predict_range,
    ring_scan,
)
from smallobs_lite.lidar.road import road_mask
from smallobs_lite.lidar.segments import obstacle_segments

STEP = np.radians(0.2)
ORACLE = sol.MethodParams(lidar=sol.LidarParams(road="labels"))


def _segments(points, **overrides):
    """The segment rule alone: every point on the road, no ground plane."""
    return obstacle_segments(points, road=np.ones(len(points), bool), plane=None, **overrides)


def ring_on_wall(alpha_deg, dist=10.0, n=600, ring=3, az0=-60.0, noise=0.0, seed=0):
    """One ring's returns on a straight vertical wall at perpendicular distance ``dist``
    whose normal points at azimuth ``alpha_deg`` (the wall may be seen obliquely)."""
    rng = np.random.default_rng(seed)
    az = np.radians(az0) + STEP * np.arange(n)
    a = np.radians(alpha_deg)
    cosd = np.cos(az - a)
    keep = cosd > 0.2  # rays that meet the wall at a reasonable angle
    r = dist / cosd[keep] + rng.normal(0, noise, keep.sum())
    el = np.radians(VLP16_ELEVATIONS_DEG[ring])
    pts = np.zeros((keep.sum(), 5), np.float32)
    pts[:, 0] = r * np.cos(az[keep])
    pts[:, 1] = r * np.sin(az[keep])
    pts[:, 2] = np.tan(el) * r  # on the wall, at this ring's elevation
    pts[:, 4] = ring
    return pts


def ground_ring(ring=2, height=1.75, n=1800, box=None, noise=0.0, seed=0):
    """A full 360-degree ring on flat ground, optionally crossing a box on the ground.

    box = (x_near, half_width, box_height): a box whose front face is at x = x_near,
    spanning |y| < half_width.
    """
    rng = np.random.default_rng(seed)
    el = np.radians(VLP16_ELEVATIONS_DEG[ring])
    az = -np.pi + STEP * np.arange(n)
    d_ground = height / np.sin(-el)
    horiz = np.full(n, d_ground * np.cos(el))
    z = np.full(n, -height)
    if box is not None:
        x0, hw, bh = box
        # Horizontal distance to the front face along this azimuth.
        with np.errstate(divide="ignore"):
            t_face = x0 / np.cos(az)
        y_face = t_face * np.sin(az)
        z_face = -t_face * np.tan(-el)
        hit = (np.cos(az) > 0) & (np.abs(y_face) < hw) & (t_face < horiz) & (
            z_face <= -height + bh)
        horiz = np.where(hit, t_face, horiz)
        z = np.where(hit, z_face, z)
    r3 = np.hypot(horiz, z) + rng.normal(0, noise, n)
    scale = r3 / np.hypot(horiz, z)
    pts = np.zeros((n, 5), np.float32)
    pts[:, 0] = horiz * np.cos(az) * scale
    pts[:, 1] = horiz * np.sin(az) * scale
    pts[:, 2] = z * scale
    pts[:, 4] = ring
    return pts


def test_predict_range_is_exact_on_a_line():
    # Three returns on the line x = 5 at azimuths 0, t, 2t.
    t = np.radians(0.2)
    d = 5 / np.cos(np.array([0, t, 2 * t]))
    assert predict_range(d[0], d[1], t) == pytest.approx(d[2], rel=1e-12)
    # Swapping d_i and d_{i+1} (the authors' scripts) predicts the wrong thing.
    d_wall = 5 / np.cos(np.radians([30.0, 30.2, 30.4]))
    good = predict_range(d_wall[0], d_wall[1], t)
    swapped = predict_range(d_wall[1], d_wall[0], t)
    assert abs(good - d_wall[2]) < 1e-9 < abs(swapped - d_wall[2])
    assert np.isinf(predict_range(1.0, 2.5, t))  # the line never meets the next ray


@pytest.mark.parametrize("alpha", [0.0, 20.0, 45.0, 70.0, -35.0])
def test_no_breakpoints_on_a_straight_wall(alpha):
    pts = ring_on_wall(alpha, noise=0.01)
    assert len(pts) > 100
    G = detect_breakpoints(pts)
    # Only the two ends of the (non-circular) wall may look like steps across the wrap.
    inner = np.ones(len(pts), bool)
    order = np.argsort(np.arctan2(pts[:, 1], pts[:, 0]))
    inner[order[:2]] = inner[order[-2:]] = False
    assert not G[inner].any()


def test_no_breakpoints_on_a_plane():
    for ring in range(8):
        pts = ground_ring(ring=ring, noise=0.012)
        assert not detect_breakpoints(pts).any(), f"ring {ring}"


def test_box_on_a_plane_has_the_right_signs():
    ring = 3  # -9 deg: reaches the ground at 11.05 m
    pts = ground_ring(ring=ring, box=(10.0, 0.15, 0.25), noise=0.005)
    G = detect_breakpoints(pts)
    az = np.arctan2(pts[:, 1], pts[:, 0])
    order = np.argsort(az)
    g = G[order]
    nz = np.nonzero(g)[0]
    assert g[nz].tolist() == [-1, 1]  # closer at the first box return, back at the ground
    srt = pts[order]
    on_box = (srt[:, 0] > 0) & (srt[:, 0] < 10.5) & (np.abs(srt[:, 1]) < 1.0)
    first_box = np.nonzero(on_box)[0][0]
    last_box = np.nonzero(on_box)[0][-1]
    assert nz[0] == first_box and nz[1] == last_box + 1
    seg = _segments(pts, max_height=None)
    assert len(seg) == 1 and seg.mask.sum() == on_box.sum()
    assert seg.span_deg[0] == pytest.approx(np.degrees(2 * 0.15 / 10.0), abs=0.3)
    assert seg.mean_range[0] == pytest.approx(np.linalg.norm(srt[on_box, :3], axis=1).mean())
    # Without echo suppression every edge is followed by one of the opposite sign.
    raw = detect_breakpoints(pts, suppress_echoes=False)[order]
    assert np.count_nonzero(raw) == 4
    # The 2-degree rule: a wide box (a car) is not a small obstacle.
    wide = ground_ring(ring=ring, box=(10.0, 1.0, 0.25), noise=0.005)
    assert len(_segments(wide, max_height=None)) == 0
    assert len(_segments(wide, max_height=None, max_span_deg=20)) == 1
    # The width rule in metres: 2 m wide (11 deg at 10 m) is no small obstacle under 0.6 m,
    # a 30 cm box spanning 3.4 deg at 5 m (ring 0) is one under it, not under the 2 deg rule.
    assert len(_segments(wide, max_height=None, max_width_m=0.6)) == 0
    near = ground_ring(ring=0, box=(5.0, 0.15, 0.5), noise=0.005)
    assert len(_segments(near, max_height=None)) == 0
    assert len(_segments(near, max_height=None, max_width_m=0.6)) == 1


def test_dropped_return_gap_is_not_a_step():
    pts = ground_ring(ring=3, noise=0.005)
    # Drop 10 consecutive returns: the gap is not a step, and the return after it and
    # the next one are not evaluated (G = 0), as documented.
    keep = np.ones(len(pts), bool)
    keep[900:910] = False
    gap = pts[keep]
    rs = ring_scan(gap)
    assert not rs.G.any()
    after = np.nonzero(np.diff(rs.azimuth) > 3 * rs.theta)[0] + 1
    assert after.size == 1
    assert not rs.evaluated[after[0]] and not rs.evaluated[after[0] + 1]
    assert rs.evaluated[after[0] + 2]
    # A step hidden in a gap is not reported either.
    stepped = gap.copy()
    far = np.arange(len(stepped)) >= 900
    stepped[far, :3] *= 1.2
    G = detect_breakpoints(stepped)
    assert not G[900:902].any()


def test_wrap_duplicates_small_rings_and_order():
    pts = ground_ring(ring=2, box=(8.0, 0.12, 0.2), noise=0.005)
    shuffled = pts[np.random.default_rng(1).permutation(len(pts))]
    G1 = detect_breakpoints(pts)
    G2 = detect_breakpoints(shuffled)
    # Unsorted input gives the same flags, point for point.
    back = np.zeros_like(G2)
    key = {tuple(p): g for p, g in zip(map(tuple, shuffled), G2, strict=True)}
    back = np.array([key[tuple(p)] for p in pts], dtype=np.int8)
    assert np.array_equal(G1, back)
    # The wrap: a box straddling azimuth 180 deg (behind) is found like any other.
    behind = pts.copy()
    behind[:, :2] *= -1
    assert np.count_nonzero(detect_breakpoints(behind)) == 2
    # Duplicates get G = 0 and do not create breakpoints.
    dup = np.vstack([pts, pts[100:110]])
    Gd = detect_breakpoints(dup)
    assert not Gd[len(pts):].any() and np.array_equal(Gd[:len(pts)] != 0, G1 != 0)
    # A ring with fewer than three returns.
    two = pts[:2].copy()
    two[:, 4] = 9
    assert not detect_breakpoints(np.vstack([pts, two]))[-2:].any()


def test_bad_and_empty_inputs():
    empty = np.zeros((0, 5), np.float32)
    assert detect_breakpoints(empty).shape == (0,)
    seg = _segments(empty)
    assert len(seg) == 0 and seg.mask.shape == (0,)
    pts = ground_ring(ring=3, box=(10.0, 0.15, 0.25))
    pts[5, 0] = np.nan
    pts[7, :3] = 0.0
    G = detect_breakpoints(pts)
    assert G[5] == 0 and G[7] == 0 and np.count_nonzero(G) == 2
    one_ring = ground_ring(ring=0)
    assert len(_segments(one_ring)) == 0
    with pytest.raises(ValueError, match="shape"):
        detect_breakpoints(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="d_th"):
        detect_breakpoints(pts, d_th=0)
    with pytest.raises(ValueError, match=r"lidar.road: expected one of \('auto', 'curbs'"):
        sol.LidarParams(road="sidewalk")
    with pytest.raises(ValueError, match="oracle"):
        road_mask(pts, road="labels", plane=None)
    with pytest.raises(ValueError, match=r"road: expected a bool mask of shape \(\d+,\)"):
        obstacle_segments(pts, road=np.ones(3, bool), plane=None)
    with pytest.raises(ValueError, match="plane: expected"):
        obstacle_segments(pts, road=np.ones(len(pts), bool), plane=np.zeros(3))


def test_loop_reference_agrees_on_synthetic_scans():
    from smallobs_lite.data.paths import sample_sequence

    seq = sample_sequence("test", 1)
    for k in seq.indices[:4]:
        pts = seq.read_points(k)
        for kw in ({}, {"suppress_echoes": False}, {"d_th": 0.2, "theta_deg": 0.25}):
            assert np.array_equal(detect_breakpoints(pts, **kw), breakpoints_loop(pts, **kw))


def test_geometric_detector_on_sample_test_split():
    """The label-free detector finds obstacles on the sample test split, with the oracle
    road as its upper bound (numbers asserted loosely: they document, not tune)."""
    from smallobs_lite.data import load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.evaluation.lidar import evaluate_lidar

    res = evaluate_lidar(load_split(samples_root(), "test")[:1], {
        "geometric": sol.MethodParams(),
        "oracle": ORACLE,
    })
    assert res["geometric"]["precision"] > 0.5 and res["geometric"]["tp"] > 10
    assert res["oracle"]["precision"] >= res["geometric"]["precision"] - 1e-9


RS_FIELDS = ("index", "ring", "azimuth", "range", "G", "G_raw", "evaluated", "start", "end",
             "ring_ids")


def _same_scan(a, b):
    for f in RS_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f
    assert a.theta == b.theta and a.n_points == b.n_points


def _layouts():
    """Scans in the layouts a reader may deliver: the sensor's firing order starting at
    various azimuths, counter-clockwise, shuffled, with invalid rows and duplicates."""
    from smallobs_lite.synth import full_sweep

    full = full_sweep(2)
    out = {"firing order": full}
    # Start the sweep at azimuth 37 deg instead of 180: one wrap inside every ring.
    out["rotated start"] = np.roll(full, -16 * 787, axis=0)
    out["counter-clockwise"] = full[::-1].copy()
    out["shuffled"] = full[np.random.default_rng(0).permutation(len(full))]
    holes = full.copy()
    holes[::97, 0] = np.nan
    holes[5::113, :3] = 0.0
    out["invalid rows"] = holes
    out["exact duplicates"] = np.vstack([full, full[1000:1200], full[5000:5003]])
    out["float64"] = full.astype(np.float64)
    small = ground_ring(ring=4, box=(6.0, 0.2, 0.3), noise=0.01)
    out["one ring with a box"] = small
    out["one ring, descending"] = small[::-1].copy()
    out["tiny rings"] = np.vstack([small, small[:2] * [1, 1, 1, 1, 0] + [0, 0, 0, 0, 7]])
    out["empty"] = np.zeros((0, 5), np.float32)
    return out


@pytest.mark.parametrize("kw", [{}, {"suppress_echoes": False}, {"theta_deg": 0.25},
                                {"d_th": 0.2, "gap_factor": 3.0}])
def test_the_compiled_engine_is_identical_to_numpy_and_the_loop(kw):
    from smallobs_lite.lidar import ring_kernel

    assert ring_kernel.available()  # numba is a declared dependency
    for name, pts in _layouts().items():
        a = ring_scan(pts, engine="numba", **kw)
        b = ring_scan(pts, engine="numpy", **kw)
        try:
            _same_scan(a, b)
        except AssertionError as e:
            raise AssertionError(f"{name}: {e}") from None
        G = detect_breakpoints(pts, engine="numba", **kw)
        assert np.array_equal(G, breakpoints_loop(pts, **kw)), name
        if name in ("firing order", "rotated start", "counter-clockwise"):
            assert np.count_nonzero(G) >= 10, name  # boxes were seen


def test_engine_argument_and_fallbacks(monkeypatch):
    pts = ground_ring(ring=2, box=(8.0, 0.12, 0.2))
    with pytest.raises(ValueError, match="engine"):
        ring_scan(pts, engine="cuda")
    # Ring ids the counting sort cannot take go to the numpy engine, with the same result.
    odd = pts.copy()
    odd[:, 4] = 40000
    _same_scan(ring_scan(odd, engine="numba"), ring_scan(odd, engine="numpy"))
    from smallobs_lite.lidar import ring_kernel

    monkeypatch.setattr(ring_kernel, "available", lambda: False)
    with pytest.raises(ImportError, match="numba"):
        ring_scan(pts, engine="numba")
    _same_scan(ring_scan(pts), ring_scan(pts, engine="numpy"))  # auto falls back


def test_widest_road_run_finds_the_road_off_the_forward_axis():
    """A ring meeting the road only left of straight ahead (a bend): walking from azimuth
    0 stops in the soil; the widest asphalt run finds the road."""
    from smallobs_lite.lidar.road import ground_plane, road_mask

    pts = ground_ring(ring=3)
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    pts[:, 3] = np.where((az > 15) & (az < 40), 5.0, 40.0)  # dark asphalt 15-40 deg left
    plane = ground_plane(pts)
    ahead = road_mask(pts, road="ground", road_start="ahead", plane=plane)
    widest = road_mask(pts, road="ground", road_start="widest", plane=plane)
    on = (az > 16) & (az < 39)
    assert widest[on].all() and not widest[np.abs(az) < 10].any()
    assert not ahead[on].any()


def _widest_runs_loop(ok, rs, max_span):
    """The per-ring loop the vectorised road estimate replaced (its reference)."""
    out = np.zeros(rs.index.size, bool)
    for r in range(rs.ring_ids.size):
        s, e = rs.start[r], rs.end[r]
        a_r = rs.azimuth[s:e]
        pos = np.flatnonzero(ok[s:e])
        if pos.size == 0:
            continue
        groups = np.split(pos, np.flatnonzero(np.diff(a_r[pos]) > max_span) + 1)
        best = max(groups, key=lambda g: a_r[g[-1]] - a_r[g[0]])
        out[s + best[0]:s + best[-1] + 1] = True
    return out


def _curb_bounds_loop(rs, height, max_span, max_azimuth, curb_height):
    from smallobs_lite.lidar.segments import small_segment_positions

    A, B, _ = small_segment_positions(rs, np.ones(rs.index.size, bool), max_span)
    small = np.zeros(rs.index.size, bool)
    small[A] = small[B] = True
    R = rs.ring_ids.size
    left, right, found = np.full(R, max_azimuth), np.full(R, -max_azimuth), np.zeros(R, bool)
    c_all = (height >= curb_height[0]) & (height <= curb_height[1])
    for r in range(R):
        s, e = rs.start[r], rs.end[r]
        a, g, sm, c = rs.azimuth[s:e], rs.G[s:e], small[s:e], c_all[s:e]
        c_prev = c[(np.arange(e - s) - 1) % max(e - s, 1)]
        lc = np.nonzero((g < 0) & ~sm & c & (a > 0) & (a < max_azimuth))[0]
        rc = np.nonzero((g > 0) & ~sm & c_prev & (a < 0) & (a > -max_azimuth))[0]
        if lc.size:
            left[r] = a[lc].min()
        if rc.size:
            right[r] = a[rc].max()
        found[r] = bool(lc.size and rc.size)
    return left, right, found


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_road_estimates_equal_their_per_ring_loops(seed):
    """The all-rings-at-once curb bounds and widest asphalt runs give exactly what the
    per-ring loops gave (ties, a ring missing from the scan and wrap-around included)."""
    from smallobs_lite.lidar.road import _curb_bounds, _widest_runs
    from smallobs_lite.synth.sensors import full_sweep

    rng = np.random.default_rng(seed)
    pts = full_sweep()
    pts = pts[rng.random(len(pts)) < 0.6]  # gaps, so runs split
    if seed == 5:
        pts = pts[pts[:, 4] != 3]  # a ring with no returns
    pts[:, 0] += rng.normal(0, 0.3, len(pts)).astype(np.float32)  # breakpoints everywhere
    rs = ring_scan(pts)
    span = np.radians([0.5, 2.0, 5.0][seed % 3])
    height = rng.uniform(-0.1, 0.4, rs.index.size)
    for share in (0.3, 0.7, 0.97):
        ok = (rng.random(rs.index.size) < share) & (np.abs(rs.azimuth) < np.radians(60))
        assert np.array_equal(_widest_runs(ok, rs, span), _widest_runs_loop(ok, rs, span))
    band = (0.05, 0.3) if seed % 2 else (0.39, 0.4)  # a narrow band misses some curbs
    got = _curb_bounds(rs, height, span, np.radians(60), band)
    want = _curb_bounds_loop(rs, height, span, np.radians(60), band)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
    # The comparison saw curbs: both found on some rings (wide band), one side on others.
    assert want[2].any() if seed % 2 else (want[0] < np.radians(60)).any() and not want[2].all()


def test_ring_scan_prev_is_the_circular_predecessor_and_bears_an_empty_ring():
    """RingScan.prev, which the curb search reads: each position's previous return in its
    ring, the first wrapping to the last; a ring without returns (start == end, here
    appended after the last) is skipped instead of indexing past the end."""
    import dataclasses

    from smallobs_lite.data.paths import sample_sequence

    rs = ring_scan(sample_sequence("test", 0).read_frame(0).points)
    want = np.arange(rs.index.size) - 1
    for a, b in zip(rs.start, rs.end, strict=True):
        want[a] = b - 1
    np.testing.assert_array_equal(rs.prev, want)
    n = rs.index.size
    padded = dataclasses.replace(rs, start=np.append(rs.start, n), end=np.append(rs.end, n),
                                 ring_ids=np.append(rs.ring_ids, 99))
    np.testing.assert_array_equal(padded.prev, want)


def test_scan_positions_geometry_is_shared_but_never_stale():
    """scan_xyz / scan_heights: the values of points[rs.index], computed once per points
    array (the road estimate and the height gate share them); another array with the same
    ring scan gets its own values, not the first one's."""
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.lidar.breakpoints import ring_scan, scan_heights, scan_xyz

    seq = sample_sequence("test", 0)
    P = seq.read_points(seq.indices[5])
    rs = ring_scan(P)
    xyz = scan_xyz(P, rs)
    assert xyz.dtype == np.float64 and np.array_equal(xyz, P[rs.index, :3].astype(np.float64))
    assert scan_xyz(P, rs) is xyz
    plane = np.array([0.01, -0.02, 0.9997, 1.75])
    h = scan_heights(P, rs, plane)
    assert np.array_equal(h, xyz @ plane[:3] + plane[3]) and scan_heights(P, rs, plane) is h
    lifted = P.copy()
    lifted[:, 2] += 1.0
    assert np.allclose(scan_heights(lifted, rs, plane), h + plane[2], atol=1e-5)
    assert np.array_equal(scan_xyz(P, rs), xyz)  # the first array is served again
