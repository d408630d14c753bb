"""Interactive controls for chapters 02-03: sliders for d_th, the span rule, theta and sigma.

One figure, three panels — a ring's range profile with its breakpoints, the image with the
projected obstacle segments, and the confidence map — updated in place (artists' data are
replaced, the figure is never rebuilt) and shown as an ``ipywidgets.Image``. Sliders use
``continuous_update=False``: a redraw takes longer than a drag event.

Explained in ``notebooks/02_breakpoint_geometry.ipynb`` and
``notebooks/03_confidence_maps.ipynb``.
"""

from __future__ import annotations

import time
from dataclasses import fields

import numpy as np

from ..data.camera import Calibration
from ..data.sequence import Frame
from ..geometry import project
from ..lidar.breakpoints import ring_scan
from ..lidar.segments import obstacle_segments
from ..maps.confidence import confidence_map, downscale_max
from ..params import LidarParams, MethodParams
from ..pipeline import run_frame

__all__ = ["BreakpointExplorer", "TemporalExplorer"]


def _figure_png(fig) -> bytes:
    """Draw a figure on its Agg canvas and encode it as PNG with OpenCV (fast)."""
    fig.canvas.draw()
    return _canvas_png(fig.canvas)


def _canvas_png(canvas) -> bytes:
    """Encode what an Agg canvas holds now as PNG (OpenCV, light compression, one row
    filter: :func:`smallobs_lite.files.png_params`)."""
    import cv2

    from ..files import png_params

    rgba = np.asarray(canvas.buffer_rgba())
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR),
                           png_params(colour=True))
    if not ok:  # pragma: no cover - OpenCV always encodes an RGB array
        raise RuntimeError("PNG encoding of the figure failed")
    return buf.tobytes()


def _agg_figure(figsize):
    """A Figure outside pyplot with its own Agg canvas: the inline backend does not show it
    a second time at the end of the cell, and it redraws in place."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=72)
    FigureCanvasAgg(fig)
    return fig


#: Pixels around a title's text box that its glyphs' antialiased edges may reach.
_TEXT_PAD_PX = 3


class _FigureWidget:
    """What both explorers share: an Agg figure built once by ``figure()``, artists updated
    by ``_update_artists()``, and an ``ipywidgets.Image`` refreshed on every control change.

    Subclasses set ``self.params`` and implement ``recompute``, ``figure`` and
    ``_update_artists``.
    """

    def _init_display(self) -> None:
        self._fig = None
        self._image = None
        self._background = None
        self._background_key = None
        # a title's box before and after it was drawn, by the title and what it shows
        self._title_pixels: dict = {}
        self.widget = None
        self.timings: dict[str, list[float]] = {"recompute": [], "redraw": []}

    def _dynamic(self) -> list | None:
        """The artists a slider can change, in drawing order (None: redraw everything).

        A Text among them (a title) is put back from an earlier update where it was
        drawn alike over the same pixels (``_draw_text``).
        """
        return None

    def _static_key(self):
        """What the rest of the figure depends on (e.g. axis limits): when it changes, the
        whole figure is drawn again."""
        return None

    def render_png(self) -> bytes:
        """Draw the current figure and return it as PNG bytes.

        Only the artists of :meth:`_dynamic` are drawn on an update, over a saved copy
        of the rest (the images, axes, ticks and outlines: most of the drawing time);
        the whole figure is drawn when :meth:`_static_key` changes.
        """
        fig = self.figure()
        dyn = self._dynamic()
        if dyn is None:
            return _figure_png(fig)
        # the figure's size in pixels too: a new size or dpi draws everything again
        canvas, key = fig.canvas, (self._static_key(), tuple(fig.bbox.bounds))
        if self._background is None or key != self._background_key:
            for a in dyn:
                a.set_animated(True)  # left out of canvas.draw(), drawn below
            canvas.draw()
            self._background = canvas.copy_from_bbox(fig.bbox)
            self._background_key = key
            self._title_pixels = {}
        else:
            canvas.restore_region(self._background)
        from matplotlib.text import Text

        for a in dyn:
            if isinstance(a, Text):
                self._draw_text(fig, canvas, a)
            else:
                fig.draw_artist(a)
        return _canvas_png(canvas)

    def _draw_text(self, fig, canvas, text) -> None:
        """Draw a title, or put back its pixels from an update that drew it alike (the
        same string, place, font, colour, alpha and angle) over the same pixels.

        Matplotlib 3.11 renders text glyph by glyph in Python (about 0.1 ms a glyph on
        the project's 2-core test machine): chapter 02's three titles, some 200 glyphs,
        were over half of an update's time, though a slider changes one or two of them.
        The title's box, padded for the glyphs' antialiased edges, is kept before and
        after it is drawn; the kept result is put back only where the box holds the same
        pixels as then (the map's image reaches a pixel row into its title's padded
        box). tests/test_widgets.py compares updates with a whole redraw, pixel for pixel.
        """
        from matplotlib.transforms import Bbox

        box = text.get_window_extent(canvas.get_renderer())
        pad = _TEXT_PAD_PX
        region = Bbox.intersection(Bbox([[box.x0 - pad, box.y0 - pad],
                                         [box.x1 + pad, box.y1 + pad]]), fig.bbox)
        if region is None or not text.get_visible() or not text.get_text():
            fig.draw_artist(text)
            return
        key = (id(text), text.get_text(), tuple(np.round(box.bounds, 3)),
               hash(text.get_fontproperties()), str(text.get_color()), text.get_alpha(),
               text.get_rotation())
        # a BufferRegion is an (h, w, 4) array to numpy: the pixels under the box now
        under = np.asarray(canvas.copy_from_bbox(region))
        kept = self._title_pixels.get(key)
        if kept is not None and np.array_equal(kept[0], under):
            canvas.restore_region(kept[1])
            return
        fig.draw_artist(text)
        if len(self._title_pixels) > 64:  # a long session of slider moves
            self._title_pixels.clear()
        self._title_pixels[key] = (under, canvas.copy_from_bbox(region))

    def update(self, **params) -> bytes:
        """Recompute, update the artists in place and redraw; returns the PNG bytes.

        The figure is drawn on its Agg canvas and encoded with OpenCV into an
        ``ipywidgets.Image`` whose value is replaced: no figure is rebuilt, no output is
        cleared (no flicker), and the slow double draw of the inline backend's
        ``bbox_inches="tight"`` is avoided.
        """
        self.figure()
        self.recompute(**params)
        t0 = time.perf_counter()
        self._update_artists()
        png = self.render_png()
        if self._image is not None:
            self._image.value = png
        self.timings["redraw"].append(time.perf_counter() - t0)
        return png

    def _connect(self, sliders: dict):
        """Show the figure in an Image widget and redraw it when any control changes."""
        import ipywidgets as W

        self.sliders = sliders
        self._image = W.Image(value=self.render_png(), format="png",
                              layout=W.Layout(width="100%", max_width="900px"))

        def on_change(change):
            self.update(**{k: w.value for k, w in sliders.items()})

        for w in sliders.values():
            w.observe(on_change, names="value")
        return self._image


def _slider(W, params, name: str, value, **kw):
    """An ipywidgets slider for a parameter field: range, step and unit from its metadata
    (:mod:`smallobs_lite.params`), so the sliders and the defaults cannot disagree."""
    f = {f.name: f for f in fields(params)}[name]
    lo, hi, step = f.metadata["slider"]
    unit = f.metadata.get("unit", "")
    desc = kw.pop("description", name) + (f" [{unit}]" if unit else "")
    cls = W.IntSlider if isinstance(step, int) and not isinstance(step, bool) else W.FloatSlider
    return cls(value=value, min=lo, max=hi, step=step, description=desc,
               continuous_update=False, **kw)


class BreakpointExplorer(_FigureWidget):
    """Sliders over the LiDAR stage of one frame.

    Parameters
    ----------
    frame : the Frame to explore (image + scan).
    calib : its Calibration.
    params : :class:`~smallobs_lite.params.MethodParams` the sliders start from (the
        paper's values by default); ``theta_deg`` None starts at the step measured in the
        scan.
    ring : the ring whose range profile is shown (default: the lowest ring with an
        obstacle segment at the start values, else 3).
    azimuth_window_deg : azimuth range of the profile panel.
    extrinsics : name -> 4x4 T_cam_lidar offered in a dropdown (default: the calibration's
        true and, when present, coarse extrinsics).

    The road estimate and the ground plane (``params.lidar.road``, label-free ``"auto"``
    by default) are computed once by :func:`smallobs_lite.pipeline.run_frame` and reused
    while the sliders move: only the stages a slider changes are recomputed.
    """

    def __init__(self, frame: Frame, calib: Calibration, params: MethodParams | None = None,
                 *, ring: int | None = None, azimuth_window_deg=(-40.0, 40.0),
                 extrinsics=None):
        self.frame, self.calib = frame, calib
        self.points = frame.points
        # azimuth [deg] and range [m] of every return, for the profile panel
        self._az = np.degrees(np.arctan2(self.points[:, 1], self.points[:, 0]))
        self._rng = np.linalg.norm(self.points[:, :3].astype(np.float64), axis=1)
        self.window = azimuth_window_deg
        self.base = params if params is not None else MethodParams()
        first = run_frame(frame, calib, self.base, label=frame.label)  # an oracle road's
        self.plane, self.road = first.plane, first.road
        self.extrinsics = extrinsics or {"true": calib.T_cam_lidar}
        if extrinsics is None and calib.T_cam_lidar_coarse is not None:
            self.extrinsics["coarse"] = calib.T_cam_lidar_coarse
        lp = self.base.lidar
        theta = lp.theta_deg if lp.theta_deg is not None else round(
            float(np.degrees(first.scan.theta)), 3)
        self.params = dict(d_th=lp.d_th, max_span_deg=lp.max_span_deg, theta_deg=theta,
                           sigma=self.base.confidence.sigma,
                           extrinsics=next(iter(self.extrinsics)))
        seg = first.segments
        if ring is None:
            rings = np.unique(seg.ring)
            ring = int(rings.min()) if rings.size else 3
        self.params["ring"] = int(ring)
        self.map_zoom = self._map_zoom(first)
        self._init_display()

    def _map_zoom(self, first) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) [px] of the map panel: around the true obstacles (label >= 2)
        or, without a label, the obstacle points; at the image's aspect, at least a
        quarter of its width, so that a map of sigma a few pixels is visible."""
        W, H = self.calib.width, self.calib.height
        lab = self.frame.label
        if lab is not None and (np.asarray(lab) >= 2).any():
            ys, xs = np.nonzero(np.asarray(lab) >= 2)
        else:
            pr = project(self.points[first.segments.mask], self.calib)
            if not pr.valid.any():
                return (0, 0, W - 1, H - 1)
            xs, ys = pr.uv[pr.valid, 0], pr.uv[pr.valid, 1]
        pad = 40
        w = max(float(xs.max() - xs.min()) + 2 * pad, W / 4.0,
                (float(ys.max() - ys.min()) + 2 * pad) * W / H)
        w = min(w, float(W))
        h = w * H / W
        cx, cy = (xs.max() + xs.min()) / 2.0, (ys.max() + ys.min()) / 2.0
        x0 = int(round(min(max(cx - w / 2, 0), W - w)))
        y0 = int(round(min(max(cy - h / 2, 0), H - h)))
        return (x0, y0, int(min(x0 + round(w), W) - 1), int(min(y0 + round(h), H) - 1))

    def _map_view(self) -> np.ndarray:
        """The map inside :attr:`map_zoom`, max-pooled to at most ~640 px wide."""
        x0, y0, x1, y1 = self.map_zoom
        crop = self.cmap[y0:y1 + 1, x0:x1 + 1]
        return downscale_max(crop, self._map_step) if self._map_step > 1 else crop

    # ------------------------------------------------------------------ computation
    def lidar_params(self) -> LidarParams:
        """The :class:`~smallobs_lite.params.LidarParams` the sliders stand at."""
        p = self.params
        return self.base.lidar.replace(d_th=p["d_th"], max_span_deg=p["max_span_deg"],
                                       theta_deg=p["theta_deg"])

    def _segments(self):
        lp = self.lidar_params()
        return obstacle_segments(self.points, lp, rs=ring_scan(self.points, lp),
                                 road=self.road, plane=self.plane)

    def recompute(self, **params):
        """Segments and confidence map for the given parameters (and store them)."""
        t0 = time.perf_counter()
        self.params.update(params)
        self.segments = self._segments()
        T = self.extrinsics[self.params["extrinsics"]]
        obstacle_pts = self.points[self.segments.mask]
        self.cmap = confidence_map(obstacle_pts, self.calib, self.base.confidence,
                                   sigma=self.params["sigma"], T_cam_lidar=T)
        pr = project(obstacle_pts, self.calib, T_cam_lidar=T)
        self.segment_uv = pr.uv[pr.valid]
        self.timings["recompute"].append(time.perf_counter() - t0)
        return self.segments, self.cmap

    # ------------------------------------------------------------------ drawing
    def figure(self):
        """Build the figure once (three panels) and return it."""
        if self._fig is not None:
            return self._fig
        self.recompute()
        fig = _agg_figure((11, 6.4))
        gs = fig.add_gridspec(2, 2, height_ratios=[1.0, 1.25], left=0.06, right=0.99,
                              top=0.94, bottom=0.02, hspace=0.28, wspace=0.03)
        ax_p = fig.add_subplot(gs[0, :])
        ax_i = fig.add_subplot(gs[1, 0])
        ax_c = fig.add_subplot(gs[1, 1])
        (self._line,) = ax_p.plot([], [], "-", color="0.6", lw=0.8)
        (self._pts,) = ax_p.plot([], [], ".", color="tab:blue", ms=3, label="returns")
        (self._neg,) = ax_p.plot([], [], "v", color="tab:red", ms=7, label="G = -1")
        (self._pos,) = ax_p.plot([], [], "^", color="tab:green", ms=7, label="G = +1")
        (self._seg,) = ax_p.plot([], [], "o", mfc="none", mec="k", ms=8, label="in a segment")
        ax_p.set_xlim(self.window[1], self.window[0])
        ax_p.set_xlabel("azimuth [deg] (positive = left)")
        ax_p.set_ylabel("range [m]")
        self._title_p = ax_p.set_title("", loc="left", fontsize=10)
        # Above the axes, right of the title: off the data, so it is drawn once.
        ax_p.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=4,
                    borderaxespad=0.2, frameon=False)
        # Images are shown at half resolution (with full-resolution coordinates): the
        # figure renders about twice as fast and the screen shows no difference.
        extent = (-0.5, self.calib.width - 0.5, self.calib.height - 0.5, -0.5)
        ax_i.imshow(self.frame.image[::2, ::2], extent=extent, interpolation="nearest")
        self._scat = ax_i.scatter([], [], s=25, facecolors="none", edgecolors="magenta",
                                  linewidths=1.2)
        ax_i.set_xlim(0, self.calib.width)
        ax_i.set_ylim(self.calib.height, 0)
        ax_i.axis("off")
        # The map over the image with the true obstacles outlined, as in chapter 03's
        # figures, zoomed onto them: over the whole frame at this size, Gaussians of a
        # few pixels are invisible.
        from .plotting import outline_obstacles, overlay_rgba

        x0, y0, x1, y1 = self.map_zoom
        self._map_step = max(1, (x1 - x0 + 1) // 640)
        st = self._map_step
        zext = (x0 - 0.5, x0 - 0.5 + st * ((x1 - x0 + 1) // st),
                y0 - 0.5 + st * ((y1 - y0 + 1) // st), y0 - 0.5)
        ax_c.imshow(self.frame.image[y0:y1 + 1:st, x0:x1 + 1:st], extent=(
            x0 - 0.5, x1 + 0.5, y1 + 0.5, y0 - 0.5), interpolation="nearest")
        self._im = ax_c.imshow(overlay_rgba(self._map_view()), extent=zext,
                               interpolation="nearest")
        self._outlines = None
        if self.frame.label is not None:
            self._outlines = outline_obstacles(ax_c, self.frame.label, zoom=self.map_zoom,
                                               lw=1.0)
        ax_c.set_xlim(x0 - 0.5, x1 + 0.5)
        ax_c.set_ylim(y1 + 0.5, y0 - 0.5)
        ax_c.axis("off")
        self._ax_p, self._ax_i, self._ax_c = ax_p, ax_i, ax_c
        self._fig = fig
        self._update_artists()
        return fig

    def _dynamic(self) -> list:
        ax_p = self._ax_p
        # in the order a full draw takes them (z-order): data, the frame over it, legend
        out = [self._line, self._pts, self._neg, self._pos, self._seg,
               *ax_p.spines.values(), self._title_p, self._scat,
               self._ax_i.title, self._im]
        if self._outlines is not None:
            out.append(self._outlines)
            from .plotting import RING_GID

            out += [ln for ln in self._ax_c.lines if ln.get_gid() == RING_GID]
        return out + [self._ax_c.title]

    def _static_key(self):
        return tuple(self._ax_p.get_ylim())

    def _update_artists(self):
        p, seg = self.params, self.segments
        az, rng = self._az, self._rng
        sel = (self.points[:, 4] == p["ring"]) & (az >= self.window[0]) & (az <= self.window[1])
        idx = np.nonzero(sel)[0]
        idx = idx[np.argsort(az[idx])]
        self._line.set_data(az[idx], rng[idx])
        self._pts.set_data(az[idx], rng[idx])
        G = seg.G[idx]
        self._neg.set_data(az[idx][G < 0], rng[idx][G < 0])
        self._pos.set_data(az[idx][G > 0], rng[idx][G > 0])
        m = seg.mask[idx]
        self._seg.set_data(az[idx][m], rng[idx][m])
        if idx.size:
            # The whole profile, obstacle returns included (percentiles would cut the
            # isolated return that makes a segment); far walls are capped at max_range.
            lo = float(rng[idx].min())
            hi = float(min(rng[idx].max(), self.base.lidar.max_range))
            pad = max(0.5, 0.1 * (hi - lo))
            self._ax_p.set_ylim(max(0, lo - pad), hi + pad)
        self._title_p.set_text(
            f"ring {p['ring']}   d_th {p['d_th']:.2f} m   theta {p['theta_deg']:.2f} deg   "
            f"span < {p['max_span_deg']:.1f} deg   ->   {len(seg)} segments in the scan")
        self._scat.set_offsets(self.segment_uv if len(self.segment_uv) else np.zeros((0, 2)))
        self._ax_i.set_title(f"{len(self.segment_uv)} obstacle points in the image "
                             f"({p['extrinsics']} extrinsics)")
        from .plotting import overlay_rgba

        self._im.set_data(overlay_rgba(self._map_view()))
        x0, y0, x1, y1 = self.map_zoom
        what = "; cyan: true obstacles" if self._outlines is not None else ""
        self._ax_c.set_title(f"confidence map, sigma {p['sigma']:.1f} px\n"
                             f"zoom x {x0}-{x1}, y {y0}-{y1} px{what}", fontsize=10)

    def show(self):
        """The ipywidgets panel: sliders above the figure (an ``ipywidgets.Image``)."""
        import ipywidgets as W

        p = self.params
        style = {"description_width": "110px"}
        layout = W.Layout(width="420px")
        lp, cp = self.base.lidar, self.base.confidence
        kw = {"style": style, "layout": layout}
        sliders = {
            "d_th": _slider(W, lp, "d_th", p["d_th"], **kw),
            "max_span_deg": _slider(W, lp, "max_span_deg", p["max_span_deg"],
                                    description="span rule", **kw),
            "theta_deg": _slider(W, lp, "theta_deg", p["theta_deg"], description="theta",
                                 readout_format=".2f", **kw),
            "sigma": _slider(W, cp, "sigma", p["sigma"], **kw),
            "ring": W.IntSlider(value=p["ring"], min=0, max=15, description="ring",
                                continuous_update=False, style=style, layout=layout),
            "extrinsics": W.Dropdown(options=list(self.extrinsics), value=p["extrinsics"],
                                     description="extrinsics", style=style, layout=layout),
        }
        image = self._connect(sliders)
        grid = W.GridBox(list(sliders.values()),
                         layout=W.Layout(grid_template_columns="repeat(2, 440px)"))
        self.widget = W.VBox([grid, image])
        return self.widget


class TemporalExplorer(_FigureWidget):
    """Sliders for temporal aggregation on one frame: history length and acceptance score.

    The LiDAR stage of the frames ``index - span .. index`` is computed once; each slider
    move re-runs only the aggregation over them and redraws the current image with every
    tried match (with its score) and the aggregated map, both zoomed onto every match
    the history slider can produce and the current map, with the ground-truth obstacle
    outlines (label >= 2) when the frame has a label.

    Each entry of :attr:`matches` is a record of
    :attr:`~smallobs_lite.maps.temporal.TemporalAggregator.last_matches` (frame, roi,
    score, match, odometry, accepted) with a ``reason`` added, one of :attr:`REASONS`:

    * ``"accepted"`` — the patch was pasted at the match (green circle);
    * ``"score too low"`` — no finite score (flat template, empty window) or a best score
      below the acceptance threshold (red cross; not drawn when there is no match);
    * ``"current map strong"`` — the score reached the threshold but the map being built
      was already at least ``weak`` (0.5) at the match centre, from the current scan or
      from a patch an earlier match pasted there: nothing to add (orange square).

    Parameters
    ----------
    seq : the Sequence; index : the current frame number.
    params : :class:`~smallobs_lite.params.MethodParams` (``temporal`` gives the slider
        start values).
    span : past frames whose LiDAR stage is computed (the history slider's maximum).
    zoom : ``"auto"`` (a box around every possible match, the current map and the
        obstacles), None (the whole image) or a box (x0, y0, x1, y1) [px].

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """

    REASONS = ("accepted", "score too low", "current map strong")
    _STYLE = {"accepted": dict(marker="o", facecolors="none", edgecolors="lime", s=150,
                               linewidths=1.8),
              "score too low": dict(marker="x", c="red", s=80, linewidths=1.8),
              "current map strong": dict(marker="s", facecolors="none",
                                         edgecolors="orange", s=110, linewidths=1.6)}
    #: Where each kind's score label sits [points from the marker], so that the labels
    #: of nearby matches of different kinds do not cover each other.
    _TEXT_AT = {"accepted": (8, 6), "score too low": (8, -13), "current map strong": (-30, 6)}
    _LEGEND = {"accepted": "accepted (pasted)",
               "score too low": "rejected: score below the threshold",
               "current map strong": "skipped: map already strong there"}

    def __init__(self, seq, index: int, params: MethodParams | None = None, *,
                 span: int = 8, zoom="auto"):
        from ..maps.temporal import lidar_rois

        self.seq, self.index = seq, index
        self.base = params if params is not None else MethodParams()
        tp = self.base.temporal
        self.params = {"history": int(tp.history), "threshold": float(tp.threshold)}
        pos = seq.indices.index(index)
        self.frames = []
        for k in seq.indices[max(0, pos - span):pos + 1]:
            fr = seq.read_frame(k)
            res = run_frame(fr, seq.calibration, self.base)
            self.frames.append((fr, res.cmap, lidar_rois(fr.points, res.segments,
                                                         seq.calibration, tp),
                                res.obstacle_points))
        self.label = self.frames[-1][0].label
        self._zoom_arg = zoom
        self._init_display()

    # ------------------------------------------------------------------ computation
    def _aggregate(self, history: int, threshold: float):
        from ..maps.temporal import TemporalAggregator

        ta = TemporalAggregator(self.seq.calibration, self.base.temporal, history=history,
                                threshold=threshold)
        for fr, cm, rois, pts in self.frames:
            out = ta.step(fr.image, cm, rois, fr.pose, fr.index, pts)
        return out, ta.last_matches

    @classmethod
    def reason(cls, match: dict, threshold: float) -> str:
        """Why a tried match was pasted or not: one of :attr:`REASONS`."""
        if match["accepted"]:
            return "accepted"
        if match["score"] is None or match["score"] < threshold:
            return "score too low"
        return "current map strong"

    def recompute(self, **params):
        """Aggregate with the given history and threshold; store the map and the
        matches (each with its ``reason``)."""
        t0 = time.perf_counter()
        self.params.update(params)
        th = float(self.params["threshold"])
        out, matches = self._aggregate(int(self.params["history"]), th)
        self.current_map = self.frames[-1][1]
        self.aggregated = out
        self.matches = [dict(m, reason=self.reason(m, th)) for m in matches]
        self.counts = {r: sum(m["reason"] == r for m in self.matches) for r in self.REASONS}
        self.timings["recompute"].append(time.perf_counter() - t0)
        return out

    def zoom_box(self):
        """The displayed box (x0, y0, x1, y1) [px], or None for the whole image."""
        if not (isinstance(self._zoom_arg, str) and self._zoom_arg == "auto"):
            return self._zoom_arg
        from .plotting import zoom_box

        current = self.frames[-1][1]
        # Every match any history could produce: the location of a (past frame, ROI)
        # match does not depend on the history length or the threshold.
        _, every = self._aggregate(max(1, len(self.frames) - 1), 1.0)
        pts = np.array([m["match"] for m in every if m["match"] is not None],
                       dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0 and not (current > 0.05).any():
            # Nothing matched and nothing detected: frame the obstacles, if any.
            return None if self.label is None else zoom_box(
                label=self.label, pad=50, min_size=(320, 180), aspect=16 / 9)
        # The matches and the current map (the obstacles near them fall inside; an
        # obstacle far from every match would only widen the view).
        return zoom_box(current, pad=60, min_size=(320, 180), points=pts,
                        aspect=16 / 9)

    # ------------------------------------------------------------------ drawing
    def figure(self):
        """Build the figure once (image with matches, aggregated map) and return it."""
        if self._fig is not None:
            return self._fig
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize
        from matplotlib.lines import Line2D

        from .plotting import outline_legend_handles, outline_obstacles, overlay_rgba

        self.recompute()
        calib = self.seq.calibration
        box = self.box = self.zoom_box()
        x0, y0, x1, y1 = (0, 0, calib.width - 1, calib.height - 1) if box is None else box
        # The whole image is shown at half resolution (it looks the same and draws twice
        # as fast); a zoomed crop at full resolution.
        step = 2 if box is None else 1
        self._rs, self._cs = slice(y0, y1 + 1, step), slice(x0, x1 + 1, step)
        extent = (x0 - 0.5, x1 + 0.5, y1 + 0.5, y0 - 0.5)
        fig = _agg_figure((11, 4.3))
        gs = fig.add_gridspec(1, 3, width_ratios=[1, 1, 0.035], left=0.035, right=0.95,
                              top=0.86, bottom=0.15, wspace=0.12)
        self._ax_i = fig.add_subplot(gs[0, 0])
        self._ax_m = fig.add_subplot(gs[0, 1])
        image = self.frames[-1][0].image[self._rs, self._cs]
        for ax in (self._ax_i, self._ax_m):
            ax.imshow(image, extent=extent, interpolation="nearest")
            if self.label is not None:
                outline_obstacles(ax, self.label, box)
        self._ov = self._ax_m.imshow(overlay_rgba(self.aggregated[self._rs, self._cs]),
                                     extent=extent, interpolation="nearest")
        self._markers = {r: self._ax_i.scatter([], [], **st) for r, st in self._STYLE.items()}
        self._texts = []
        for ax in (self._ax_i, self._ax_m):
            ax.set_xlim(extent[0], extent[1])
            ax.set_ylim(extent[2], extent[3])
            ax.tick_params(labelsize=7)
            if box is None:
                ax.axis("off")
        fig.colorbar(ScalarMappable(norm=Normalize(0, 1), cmap="magma"),
                     cax=fig.add_subplot(gs[0, 2]), label="confidence")
        handles = [Line2D([], [], ls="none", marker=st["marker"], ms=8, mew=1.6,
                          mfc="none", mec=st.get("edgecolors", st.get("c")),
                          label=self._LEGEND[r]) for r, st in self._STYLE.items()]
        if self.label is not None:
            handles += outline_legend_handles(self._ax_i)
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
                   frameon=False)
        self._fig = fig
        self._update_artists()
        return fig

    #: Where else a score label may go [points from the marker] when its kind's place is
    #: taken by another label.
    _TEXT_ALSO = ((8, 6), (8, -13), (-30, 6), (-30, -13), (8, 19), (8, -26), (-30, 19),
                  (-30, -26))
    #: A label's size [points] at fontsize 7 with its box, for telling overlaps.
    _TEXT_SIZE = (24.0, 11.0)

    def _label_offset(self, xy_px, preferred, placed: list) -> tuple[int, int]:
        """The first offset (the kind's own, then :attr:`_TEXT_ALSO`) whose label box
        overlaps no label placed before; the box is appended to ``placed``."""
        scale = self._fig.dpi / 72.0  # points -> display pixels
        w, h = self._TEXT_SIZE[0] * scale, self._TEXT_SIZE[1] * scale
        for dx, dy in (preferred, *self._TEXT_ALSO):
            x0, y0 = xy_px[0] + dx * scale, xy_px[1] + dy * scale
            if all(abs(x0 - px) >= w or abs(y0 - py) >= h for px, py in placed):
                placed.append((x0, y0))
                return dx, dy
        placed.append((xy_px[0] + preferred[0] * scale, xy_px[1] + preferred[1] * scale))
        return preferred

    def _update_artists(self):
        from .plotting import overlay_rgba

        for t in self._texts:
            t.remove()
        self._texts = []
        placed: list[tuple[float, float]] = []  # label corners in display pixels
        self._ax_i.apply_aspect()  # the equal-aspect box a draw would give, before one
        to_px = self._ax_i.transData.transform
        for r, sc in self._markers.items():
            ms = [m for m in self.matches if m["reason"] == r and m["match"] is not None]
            sc.set_offsets(np.array([m["match"] for m in ms], dtype=np.float64).reshape(-1, 2))
            for m in ms:
                if m["score"] is not None:
                    at = self._label_offset(to_px(m["match"]), self._TEXT_AT[r], placed)
                    self._texts.append(self._ax_i.annotate(
                        f"{m['score']:.2f}", m["match"], xytext=at,
                        textcoords="offset points", fontsize=7, color="white",
                        bbox=dict(boxstyle="round,pad=0.15", fc="black", alpha=0.5,
                                  lw=0)))
        self._ov.set_data(overlay_rgba(self.aggregated[self._rs, self._cs]))
        p, n = self.params, self.counts
        nomatch = sum(m["match"] is None for m in self.matches)
        self._ax_i.set_title(
            f"frame {self.index}: {len(self.matches)} templates of the last {p['history']} "
            f"frames\n{n['accepted']} accepted, {n['score too low']} score < "
            f"{p['threshold']:.2f}" + (f" ({nomatch} without a match)" if nomatch else "")
            + f", {n['current map strong']} skipped (map strong)", fontsize=9)
        gain = float(self.aggregated.sum() - self.current_map.sum())
        self._ax_m.set_title(f"aggregated map\n(+{gain:.0f} confidence over the current "
                             "scan's map)", fontsize=9)

    def show(self):
        """The ipywidgets panel: the two sliders above the figure."""
        import ipywidgets as W

        style = {"description_width": "130px"}
        tp = self.base.temporal
        self.sliders = {
            "history": _slider(W, tp, "history", self.params["history"], style=style),
            "threshold": _slider(W, tp, "threshold", self.params["threshold"],
                                 description="acceptance score", style=style),
        }
        image = self._connect(self.sliders)
        self.widget = W.VBox([W.HBox(list(self.sliders.values())), image])
        return self.widget
