"""Figures of the confidence maps and temporal propagation (chapters 03 and 04): a map over
the image, template-matching scores and matches.

Explained in ``notebooks/03_confidence_maps.ipynb`` and
``notebooks/04_temporal_matching.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ...params import TemporalParams
from .common import (
    OUTLINE_COLOUR,
    _crop,
    _plt,
    outline_legend_handles,
    outline_obstacles,
    overlay_rgba,
)

__all__ = ["map_overlay", "score_map", "template_matching"]


def map_overlay(ax, image: np.ndarray, cmap: np.ndarray, label: np.ndarray | None = None,
                zoom=None, title: str | None = None, *, colormap: str = "magma",
                colorbar: bool = True, legend: bool = True):
    """A confidence map blended over its camera image, with the obstacles outlined.

    Parameters
    ----------
    ax : matplotlib axes to draw on.
    image : (H, W, 3) uint8 camera image.
    cmap : (H, W) confidence map in [0, 1], drawn in ``colormap`` colours with opacity
        equal to the confidence (where the map is 0 the image shows unchanged).
    label : optional (H, W) label image: the ground-truth obstacles (label >= 2) are
        outlined in :data:`OUTLINE_COLOUR`.
    zoom : optional (x0, y0, x1, y1) [px, inclusive] box to show instead of the whole
        image, e.g. from :func:`zoom_box`; the axes then keep pixel ticks.
    title : panel title.
    colorbar : add a colorbar labelled "confidence"; legend : explain the outline.

    Returns
    -------
    The axes.

    Explained in ``notebooks/03_confidence_maps.ipynb`` (σ 5 vs 7, coarse vs true
    extrinsics) and ``notebooks/04_temporal_matching.ipynb`` (current scan vs temporal
    aggregation).
    """
    import matplotlib

    rs, cs, extent = _crop(zoom, np.shape(image))
    ax.imshow(np.asarray(image)[rs, cs], extent=extent, interpolation="nearest")
    ax.imshow(overlay_rgba(np.asarray(cmap)[rs, cs], colormap), extent=extent,
              interpolation="nearest")
    if label is not None:
        outline_obstacles(ax, label, zoom)
        if legend:
            ax.legend(handles=outline_legend_handles(ax), loc="lower left", fontsize=8,
                      framealpha=0.7)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    if zoom is None:
        ax.axis("off")
    else:
        ax.tick_params(labelsize=7)
    if title is not None:
        ax.set_title(title)
    if colorbar:
        sm = matplotlib.cm.ScalarMappable(norm=matplotlib.colors.Normalize(0, 1),
                                          cmap=colormap)
        ax.figure.colorbar(sm, ax=ax, fraction=0.046, pad=0.02, label="confidence")
    return ax


def _truth_ring(ax, uv) -> None:
    """The obstacle's true position (col, row) as an open red ring: drawn before the
    match markers, so that a match on it stays visible inside."""
    ax.plot(*uv, "o", mfc="none", mec="red", ms=16, mew=1.8, label="obstacle (ground truth)")


def score_map(ax, scores: np.ndarray, centre, radius: int, half: int = TemporalParams.half, *,
              truth_uv=None, best_uv=None, threshold: float | None = None,
              title: str | None = None, colorbar: bool = True):
    """A template-matching score map drawn in the current image's pixel coordinates.

    Parameters
    ----------
    ax : matplotlib axes.
    scores : (h, w) TM_CCOEFF_NORMED scores, the third result of
        :func:`smallobs_lite.maps.temporal.match_template`; score (y, x) belongs to the
        window position whose centre is pixel (c0 + x + half, r0 + y + half), c0 and r0
        the search window's top-left corner.
    centre, radius : the search centre (col, row) [px] and half-width [px] given to
        ``match_template``; half : the template half-size [px] (41 px square: 20).
    truth_uv : optional (col, row) of the obstacle in the current frame (ground truth),
        drawn as a red ring; best_uv : the best match, drawn as a magenta plus.
    threshold : optional acceptance score, drawn as a white contour (inside it the score
        reaches the threshold).
    colorbar : add a colorbar labelled with the score.

    Returns
    -------
    The axes.

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """
    c, r = int(round(float(centre[0]))), int(round(float(centre[1])))
    c0, r0 = max(c - radius - half, 0), max(r - radius - half, 0)
    h, w = np.shape(scores)
    extent = (c0 + half - 0.5, c0 + half + w - 0.5, r0 + half + h - 0.5, r0 + half - 0.5)
    im = ax.imshow(scores, cmap="viridis", vmin=-1, vmax=1, extent=extent,
                   interpolation="nearest")
    if threshold is not None and np.nanmax(scores) >= threshold:
        ax.contour(np.arange(w) + c0 + half, np.arange(h) + r0 + half, scores,
                   levels=[threshold], colors="white", linewidths=1.6)
        ax.plot([], [], color="white", lw=1.6, label=f"score >= {threshold:g}")
    if truth_uv is not None:
        _truth_ring(ax, truth_uv)
    if best_uv is not None:
        ax.plot(*best_uv, "+", color="magenta", ms=13, mew=2.2, label="best match")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.tick_params(labelsize=7)
    if title is not None:
        ax.set_title(title)
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="TM_CCOEFF_NORMED")
    return ax


def template_matching(template: np.ndarray, image: np.ndarray, searches, *,
                      truth_uv=None, label: np.ndarray | None = None,
                      threshold: float | None = None, titles=("template", "current image"),
                      figsize=(17, 4.2), template_label: np.ndarray | None = None):
    """The template, the current image with the search windows, and one score map per
    search, all score maps with a colorbar and the obstacle's true position.

    Parameters
    ----------
    template : (h, w, 3) uint8 patch of the past image (odd h = w = 2 half + 1).
    image : (H, W, 3) uint8 current image.
    searches : list of (name, centre, radius, scores, best_uv, colour): one search each —
        its name, the search centre (col, row) and half-width [px], the score map and
        best match returned by ``match_template``, and the colour of its window.
    truth_uv : (col, row) of the obstacle in the current image (ground truth).
    label : optional current label image: obstacles (label >= 2) outlined.
    threshold : the acceptance score, outlined on the score maps.
    titles : titles of the template and image panels.
    template_label : optional label patch under the template (the past frame's): its
        obstacle pixels (label >= 2) are outlined in the template panel.

    Returns
    -------
    The figure. The image panel is zoomed onto the largest search window.

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """
    plt = _plt()
    half = np.shape(template)[0] // 2
    n = len(searches)
    fig, axes = plt.subplots(1, 2 + n, figsize=figsize,
                             gridspec_kw={"width_ratios": [0.8, 1.6] + [1.25] * n})
    axes[0].imshow(template, interpolation="nearest")
    if template_label is not None and np.any(np.asarray(template_label) >= 2):
        axes[0].contour(np.asarray(template_label) >= 2, levels=[0.5], colors=OUTLINE_COLOUR,
                        linewidths=1.3)
        axes[0].plot([], [], color=OUTLINE_COLOUR, lw=1.3, label="obstacle pixels")
        axes[0].legend(loc="lower left", fontsize=7, framealpha=0.7)
    axes[0].set_title(titles[0])
    axes[0].axis("off")
    ax = axes[1]
    big = max(searches, key=lambda s: s[2])
    m = big[2] + half + 15
    zoom = (int(big[1][0]) - m, int(big[1][1]) - m, int(big[1][0]) + m, int(big[1][1]) + m)
    rs, cs, extent = _crop(zoom, np.shape(image))
    ax.imshow(np.asarray(image)[rs, cs], extent=extent, interpolation="nearest")
    if label is not None:
        outline_obstacles(ax, label, zoom)
    for name, centre, radius, _, _best, colour in searches:
        ax.add_patch(plt.Rectangle((centre[0] - radius, centre[1] - radius), 2 * radius,
                                   2 * radius, fill=False, ec=colour, lw=1.5,
                                   label=f"search window, {name}"))
    if truth_uv is not None:
        _truth_ring(ax, truth_uv)
    for name, _, _, _, best, colour in searches:
        if best is not None:
            ax.plot(*best, "+", color=colour, ms=12, mew=2, label=f"best match, {name}")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.tick_params(labelsize=7)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.7)
    ax.set_title(titles[1])
    for a, (name, centre, radius, scores, best, _) in zip(axes[2:], searches, strict=True):
        if scores is None:
            a.text(0.5, 0.5, "no score (flat template)", ha="center", va="center",
                   transform=a.transAxes)
            a.axis("off")
            continue
        best_s = np.nanmax(scores)
        score_map(a, scores, centre, radius, half, truth_uv=truth_uv, best_uv=best,
                  threshold=threshold, title=f"score, {name} (best {best_s:.2f})",
                  colorbar=True)
    if axes[2].get_legend_handles_labels()[0]:
        axes[2].legend(loc="lower left", fontsize=7, framealpha=0.7)
    fig.tight_layout()
    return fig
