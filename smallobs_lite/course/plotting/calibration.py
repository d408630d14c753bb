"""Figures of the extrinsics refinement (chapter 05): maps before and after, road edges,
observability.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ...data.camera import Calibration
from ...geometry import project
from ...params import OBSERVE_STEP_CM, OBSERVE_STEP_DEG
from .common import _crop, _plt, zoom_box
from .maps import map_overlay

__all__ = ["projection_before_after", "EXTRINSICS_COLOURS", "road_edges", "observability_bars"]


def projection_before_after(image: np.ndarray, label: np.ndarray, points: np.ndarray,
                            calib: Calibration, extrinsics: dict, params=None):
    """One panel per named ``T_cam_lidar`` in ``extrinsics``: the confidence map of
    ``points`` projected with it over the image (:func:`map_overlay`, the obstacles
    outlined), all panels zoomed on the same box around the maps and the obstacles;
    ``params`` the map's :class:`~smallobs_lite.params.ConfidenceParams` (the paper's by
    default). Returns the figure.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ...maps.confidence import confidence_map

    plt = _plt()
    if not isinstance(extrinsics, dict) or not extrinsics:
        raise ValueError("extrinsics: expected a dict of at least one name -> 4x4 "
                         f"T_cam_lidar, got {extrinsics!r:.80}")
    n = len(extrinsics)
    maps = {}
    for name, T in extrinsics.items():
        try:
            maps[name] = confidence_map(points, calib, params, T_cam_lidar=T)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"extrinsics[{name!r}]: {exc}") from exc
    box = zoom_box(np.max(list(maps.values()), axis=0), label, aspect=16 / 9)
    fig, axes = plt.subplots(1, n, figsize=(6.5 * n, 4), squeeze=False, layout="constrained")
    for j, (ax, (name, cm)) in enumerate(zip(axes[0], maps.items(), strict=True)):
        map_overlay(ax, image, cm, label, zoom=box, title=f"{name} extrinsics",
                    colorbar=j == n - 1, legend=j == 0)
    return fig


#: Colours of the extrinsics compared in chapter 05's figures.
EXTRINSICS_COLOURS = {"coarse": "tab:red", "refined": "lime", "true": "white"}


def road_edges(ax, image: np.ndarray, label: np.ndarray, points: np.ndarray,
               calib: Calibration, extrinsics: dict, zoom=None, title: str | None = None):
    """The road-edge cue: the label image's road boundary and the LiDAR road ends projected
    with each of several extrinsics.

    Parameters
    ----------
    ax : matplotlib axes.
    image : (H, W, 3) uint8; label : (H, W) label image (its road boundary is drawn cyan).
    points : (M, 3) edge points [m, LiDAR frame]
        (:func:`smallobs_lite.extrinsics.edges.edge_points`).
    calib : the camera; extrinsics : ``{name: (4, 4) T_cam_lidar}``, drawn in the order
        given ("coarse", "refined" and "true" have fixed colours).
    zoom : optional (x0, y0, x1, y1) box; title : panel title.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ...extrinsics.edges import road_boundary

    rs, cs, extent = _crop(zoom, image.shape)
    ax.imshow(image[rs, cs], extent=extent)
    road = (np.asarray(label)[rs, cs] >= 1).astype(np.float32)
    if road_boundary(label)[rs, cs].any():
        x = np.arange(cs.start, cs.stop)
        y = np.arange(rs.start, rs.stop)
        ax.contour(x, y, road, levels=[0.5], colors=["cyan"], linewidths=1.0)
        ax.plot([], [], color="cyan", lw=1.0, label="road boundary (labels)")
    for i, (name, T) in enumerate(extrinsics.items()):
        pr = project(np.asarray(points, np.float64)[:, :3], calib, T_cam_lidar=T)
        uv = pr.uv[pr.valid]
        colour = EXTRINSICS_COLOURS.get(name, f"C{i}")
        # Hollow circles for the refined points, line markers for the others: a marker
        # drawn over another stays visible.
        marker = {"refined": "o", "coarse": "x", "true": "+"}.get(name, "xd+*"[i % 4])
        kw = {"facecolors": "none", "edgecolors": colour} if marker == "o" else {"c": colour}
        ax.scatter(uv[:, 0], uv[:, 1], s=30, marker=marker, lw=1.3,
                   label=f"LiDAR road ends, {name} extrinsics", **kw)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.legend(loc="lower left", fontsize=8, framealpha=0.8, markerscale=1.0)
    if title:
        ax.set_title(title)
    return ax


def observability_bars(analyses: dict, min_shift_px: float, figsize=(12, 3.4)):
    """Chapter 05's observability figure: for each analysis (``{name: Observability}``),
    the largest point shift [px] per step (``params.OBSERVE_STEP``) along each singular direction
    (left), and the 1-sigma per pixel of noise of each axis of the correction (right, log
    scale, [deg] for rotations and [cm] for translations).

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ...extrinsics.observability import XI_NAMES

    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=figsize)
    n = len(analyses)
    width = 0.8 / max(n, 1)
    for i, (name, ob) in enumerate(analyses.items()):
        x = np.arange(6) + (i - (n - 1) / 2) * width
        a1.bar(x, ob.shifts, width, label=name, color=f"C{i}")
        sig = np.where(np.isfinite(ob.sigma), ob.sigma, np.nan)
        a2.bar(x, sig, width, label=name, color=f"C{i}")
    a1.axhline(min_shift_px, color="k", lw=0.8, ls="--", label=f"weak below {min_shift_px:g} px")
    a1.set_yscale("log")
    a1.set_xticks(range(6))
    a1.set_xlabel("singular direction (by singular value: most to least observable)")
    a1.set_ylabel(f"largest point shift [px]\nper {OBSERVE_STEP_DEG:g}° / {OBSERVE_STEP_CM:g} cm "
                  "step")
    a1.legend(fontsize=8)
    a2.set_yscale("log")
    a2.set_xticks(range(6))
    short = [n.split(" (")[0].replace("translation ", "t") for n in XI_NAMES]
    a2.set_xticklabels([f"{s}\n[{'cm' if i < 3 else 'deg'}]" for i, s in enumerate(short)],
                       fontsize=8)
    # The package's targets, each over its own axes: 2 cm for t_x and t_y (t_z has none:
    # it is bounded instead, tz_sigmas), 0.1 deg for each rotation.
    a2.hlines(OBSERVE_STEP_CM, -0.5, 1.5, color="tab:gray", lw=1.0, ls=":",
              label=f"target: {OBSERVE_STEP_CM:g} cm (tx, ty)")
    a2.hlines(OBSERVE_STEP_DEG, 2.5, 5.5, color="k", lw=1.0, ls="--",
              label=f"target: {OBSERVE_STEP_DEG:g}°")
    a2.set_ylabel("1σ per px of noise")
    a2.legend(fontsize=8)
    fig.tight_layout()
    return fig
