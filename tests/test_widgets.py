"""The chapter 02-03 explorer: sliders recompute, update artists in place, redraw."""

from __future__ import annotations

import numpy as np

from smallobs_lite.course.widgets import BreakpointExplorer
from smallobs_lite.data.paths import sample_sequence


def _explorer():
    seq = sample_sequence("test", 0)
    return BreakpointExplorer(seq.read_frame(seq.indices[8]), seq.calibration)


def test_sliders_change_the_figure_in_place():
    ex = _explorer()
    panel = ex.show()
    fig = ex.figure()
    first = ex._image.value
    n_artists = len(fig.axes[0].lines)
    ex.sliders["d_th"].value = 0.15  # observe -> update
    assert ex._image.value != first
    assert ex.figure() is fig and len(fig.axes[0].lines) == n_artists  # not rebuilt
    assert len(ex.segments) >= 0 and ex.params["d_th"] == 0.15
    before = ex.cmap.copy()
    ex.sliders["sigma"].value = 12.0
    assert ex.cmap.sum() > before.sum()  # wider Gaussians, same anchors
    ex.sliders["extrinsics"].value = "coarse"
    assert ex.params["extrinsics"] == "coarse"
    assert len(panel.children) == 2
    assert all(not w.continuous_update for k, w in ex.sliders.items() if k != "extrinsics")


def test_more_permissive_threshold_finds_more_breakpoints():
    ex = _explorer()
    ex.recompute(d_th=1.0)
    strict = np.count_nonzero(ex.segments.G)
    ex.recompute(d_th=0.1)
    assert np.count_nonzero(ex.segments.G) > strict
    png = ex.render_png()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_temporal_explorer_sliders():
    from smallobs_lite.course.widgets import TemporalExplorer

    seq = sample_sequence("test", 0)
    ex = TemporalExplorer(seq, seq.indices[7])
    panel = ex.show()
    first = ex._image.value
    tried = len(ex.matches)
    ex.sliders["history"].value = 0
    assert ex.matches == [] and ex._image.value != first
    np.testing.assert_array_equal(ex.aggregated, ex.current_map)
    ex.sliders["history"].value = 4
    assert len(ex.matches) == tried
    ex.sliders["threshold"].value = 0.5
    assert sum(m["accepted"] for m in ex.matches) >= 0 and len(panel.children) == 2


def test_temporal_threshold_changes_what_is_accepted_on_the_chapter_frame():
    """Chapter 04 opens the explorer on frame 6 of this sequence and reads it: at 0.90 one
    match accepted and one skipped (map strong), 0.85 two, 0.80 three, 0.70 four, 0.95
    none. Moving the acceptance score changes what is pasted."""
    from smallobs_lite.course.widgets import TemporalExplorer

    seq = sample_sequence("test", 0)
    ex = TemporalExplorer(seq, 6)
    ex.show()
    got = {}
    for th in (0.70, 0.80, 0.85, 0.90, 0.95):
        ex.sliders["threshold"].value = th
        got[th] = ex.counts["accepted"]
        if th == 0.90:
            assert ex.counts["current map strong"] == 1 and len(ex.matches) == 7
        if th == 0.70:
            mass, first = float(ex.aggregated.sum()), ex._image.value
    assert got == {0.70: 4, 0.80: 3, 0.85: 2, 0.90: 1, 0.95: 0}, got
    assert float(ex.aggregated.sum()) < mass and ex._image.value != first
    assert ex.counts["score too low"] > 0


def test_temporal_matches_carry_a_reason_and_all_three_are_drawn():
    from smallobs_lite.course.widgets import TemporalExplorer

    seq = sample_sequence("test", 0)
    ex = TemporalExplorer(seq, seq.indices[7])
    fig = ex.figure()
    seen = set()
    for th in (0.5, 0.9, 0.93):
        ex.update(threshold=th)
        assert sum(ex.counts.values()) == len(ex.matches) > 0
        for m in ex.matches:
            assert m["reason"] in TemporalExplorer.REASONS
            assert (m["reason"] == "accepted") == m["accepted"]
            if m["reason"] == "score too low":
                assert m["score"] is None or m["score"] < th
            if m["reason"] == "current map strong":
                assert m["score"] >= th
            seen.add(m["reason"])
        shown = {r: len(sc.get_offsets()) for r, sc in ex._markers.items()}
        assert shown == {r: sum(m["reason"] == r and m["match"] is not None
                                for m in ex.matches) for r in TemporalExplorer.REASONS}
    assert seen == set(TemporalExplorer.REASONS)
    assert ex.figure() is fig  # updated in place, not rebuilt
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:4] == [*TemporalExplorer._LEGEND.values(), "obstacle (ground truth)"]
    ringed = any(ln.get_gid() == "small-obstacle-ring" for ln in ex._ax_i.lines)
    assert legend[4:] == (["small obstacle, ringed"] if ringed else [])
    assert ex.box is not None  # zoomed onto the matches
    assert TemporalExplorer.reason({"accepted": False, "score": None}, 0.9) == "score too low"
    assert TemporalExplorer.reason({"accepted": False, "score": 0.95}, 0.9) == \
        "current map strong"


def test_map_overlay_zooms_onto_the_map_and_the_obstacles():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smallobs_lite.course import plotting

    image = np.zeros((720, 1280, 3), np.uint8)
    cmap = np.zeros((720, 1280), np.float32)
    cmap[300, 600] = 1.0
    label = np.zeros((720, 1280), np.uint8)
    label[310:316, 640:650] = 2
    box = plotting.zoom_box(cmap, label, pad=10, min_size=(0, 0))
    assert box == (590, 290, 659, 325)
    assert plotting.zoom_box(np.zeros_like(cmap)) is None
    wide = plotting.zoom_box(cmap, label, pad=10, min_size=(0, 0), aspect=2.0)
    assert wide[2] - wide[0] + 1 == 2 * (wide[3] - wide[1] + 1)
    fig, ax = plt.subplots()
    plotting.map_overlay(ax, image, cmap, label, zoom=box, title="t")
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "confidence"
    assert ax.get_xlim() == (589.5, 659.5) and ax.get_ylim() == (325.5, 289.5)
    assert ax.images[1].get_array()[10, 10, 3] == 1.0  # opacity = confidence
    plt.close(fig)


def _updates_against_whole_redraws(ex, changes):
    """Apply each slider change with ``ex.update`` and assert the image is the whole
    figure's, pixel for pixel; return the titles put back instead of drawn, per update
    (``_draw_text``)."""
    import cv2
    from matplotlib.text import Text

    from smallobs_lite.course.widgets import _figure_png

    def decode(png):
        return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)

    fig = ex.figure()
    drawn = []
    draw_artist = fig.draw_artist
    fig.draw_artist = lambda a: (drawn.append(a) if isinstance(a, Text) else None,
                                 draw_artist(a))
    reused = []
    try:
        for change in changes:
            drawn.clear()
            if "dpi" in change:
                fig.set_dpi(change["dpi"])
                got = decode(ex.update())
            else:
                got = decode(ex.update(**change))
            reused.append([a for a in ex._dynamic() if isinstance(a, Text) and a not in drawn])
            for a in ex._dynamic():
                a.set_animated(False)
            whole = decode(_figure_png(fig))
            for a in ex._dynamic():
                a.set_animated(True)
            assert np.array_equal(got, whole), change
    finally:
        del fig.draw_artist
    return reused


def test_an_update_draws_what_a_whole_redraw_draws_and_the_map_is_zoomed():
    """Only the changed artists are drawn on an update (over a saved copy of the rest),
    and a title drawn before alike over the same pixels is put back; the image must be the
    whole figure's, pixel for pixel, after every kind of slider, the ring (new axis
    limits) and a new dpi included. The map panel is zoomed onto the true obstacles."""
    ex = _explorer()
    ex.update()
    # d_th and sigma go back to earlier values, so that titles drawn before are put back,
    # over each of two backgrounds (the ring's new axis limits draw the whole figure)
    reused = _updates_against_whole_redraws(ex, (
        {"d_th": 0.25}, {"d_th": 0.3}, {"d_th": 0.25}, {"sigma": 9.0}, {"sigma": 5.0},
        {"ring": 2}, {"d_th": 0.3}, {"max_span_deg": 3.0}, {"theta_deg": 0.25},
        {"extrinsics": "coarse"}, {"d_th": 0.25}, {"dpi": 60}, {"d_th": 0.3}))
    # the map's title (sigma, zoom) was put back on d_th moves
    assert sum(r.count(ex._ax_c.title) for r in reused) >= 4, reused
    x0, y0, x1, y1 = ex.map_zoom
    ys, xs = np.nonzero(ex.frame.label >= 2)
    assert x0 <= xs.min() and xs.max() <= x1 and y0 <= ys.min() and ys.max() <= y1
    assert (x1 - x0 + 1) < ex.calib.width and "zoom" in ex._ax_c.get_title()


def test_a_title_is_drawn_again_where_the_pixels_under_it_changed():
    """The map's image reaches a pixel row into its title's padded box: on this frame,
    with sigma 15, that row changes with d_th, so the title kept from an earlier update
    must not be put back over it (a restored title once brought back the old row)."""
    seq = sample_sequence("test", 0)
    ex = BreakpointExplorer(seq.read_frame(seq.indices[1]), seq.calibration)
    ex.update()
    reused = _updates_against_whole_redraws(ex, (
        {"sigma": 15.0, "d_th": 0.05}, {"d_th": 0.1}, {"d_th": 0.05}, {"d_th": 0.1}))
    assert any(reused), reused  # the other titles are still put back


def test_an_obstacle_of_a_few_pixels_is_ringed_and_the_legend_says_so():
    """A far obstacle of 4 x 3 px outlined on a whole frame is a dot: it gets a ring of
    fixed size, at its centre; a large one keeps its outline alone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smallobs_lite.course import plotting

    label = np.zeros((720, 1280), np.uint8)
    label[100:103, 200:204] = 2   # 4 x 3 px: below 1/60 of 1280
    label[400:480, 600:700] = 2   # 100 x 80 px
    fig, ax = plt.subplots()
    plotting.outline_obstacles(ax, label)
    rings = [ln for ln in ax.lines if ln.get_gid() == plotting.RING_GID]
    assert len(rings) == 1
    assert np.allclose(rings[0].get_xydata(), [[201.5, 101.0]])
    labels = [h.get_label() for h in plotting.outline_legend_handles(ax)]
    assert labels == ["obstacle (ground truth)", "small obstacle, ringed"]
    # Zoomed onto the small one, it is no longer small: no ring.
    fig2, ax2 = plt.subplots()
    plotting.outline_obstacles(ax2, label, zoom=(190, 90, 215, 112))
    assert not [ln for ln in ax2.lines if ln.get_gid() == plotting.RING_GID]
    assert len(plotting.outline_legend_handles(ax2)) == 1
    plt.close(fig)
    plt.close(fig2)


def test_froc_curve_draws_a_point_with_no_false_component_and_ticks_any_range():
    """On the log axis 0 false components has no place: such a point (common at high
    thresholds, and the operating point itself can be one) sits at FALSE_FLOOR (below
    every positive value drawn) and the axis says so; positive values stay where they
    are; ranges outside the fixed tick list still get ticks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smallobs_lite.course import plotting

    curve = [{"threshold": 0.9, "idr": 0.1, "false_per_frame": 0.0},
             {"threshold": 0.5, "idr": 0.3, "false_per_frame": 0.4}]
    ax = plotting.froc_curve(curve, {"false_per_frame": 0.0, "idr": 0.1})
    star = ax.lines[1].get_xydata()
    assert np.allclose(star, [[plotting.FALSE_FLOOR, 0.1]])
    assert f"; 0 false components drawn at {plotting.FALSE_FLOOR:.2g})" in ax.get_xlabel()
    plt.close(ax.figure)
    for lo, hi in ((60.0, 300.0), (0.005, 0.03), (0.2, 3.0)):
        curve = [{"threshold": 0.5, "idr": 0.2, "false_per_frame": lo},
                 {"threshold": 0.3, "idr": 0.4, "false_per_frame": hi}]
        ax = plotting.froc_curve(curve, {"false_per_frame": hi, "idr": 0.4})
        assert np.allclose(ax.lines[0].get_xdata(), [lo, hi])
        ax.figure.canvas.draw()
        x0, x1 = ax.get_xlim()
        shown = [t for t in ax.get_xticks() if x0 <= t <= x1]
        assert len(shown) >= 1, (lo, hi)
        assert "drawn at" not in ax.get_xlabel()
        plt.close(ax.figure)


def test_plotting_helpers_name_the_argument_they_refuse():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pytest

    from smallobs_lite.course import plotting

    seq = sample_sequence("test", 0)
    fr = seq.read_frame(seq.indices[0])
    with pytest.raises(ValueError, match="extrinsics: expected a dict of at least one"):
        plotting.projection_before_after(fr.image, fr.label, fr.points, seq.calibration, {})
    with pytest.raises(ValueError, match=r"extrinsics\['bad'\]"):
        plotting.projection_before_after(fr.image, fr.label, fr.points, seq.calibration,
                                         {"bad": np.eye(3)})
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="ring_below"):
        plotting.outline_obstacles(ax, fr.label, ring_below=-1.0)
    plt.close("all")
