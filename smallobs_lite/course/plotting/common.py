"""What every chapter's figures share: label colours and names, zooming on the obstacles,
map overlays, obstacle outlines and rings.

Explained in ``notebooks/01_tour_of_the_data.ipynb`` and
``notebooks/03_confidence_maps.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ...data.labels import CLASS_COLOURS as DATA_CLASS_COLOURS

__all__ = [
    "LABEL_NAMES", "LABEL_COLOURS", "CLASS_COLOURS", "colour_labels", "OUTLINE_COLOUR", "zoom_box",
    "overlay_rgba", "RING_BELOW", "RING_GID", "outline_obstacles", "outline_legend_handles"
]


#: Display names of the label values 0..9 (2..9 are the synthetic obstacle kinds; the real
#: dataset's kinds differ, and the 3-class task merges them into "small obstacle").
LABEL_NAMES = ("off-road", "road", "stone", "brick", "plastic", "cardboard", "wood",
               "animal", "tyre", "cone")


#: RGB colours (0..1) for label values 0..9: off-road grey, road purple, obstacles warm.
LABEL_COLOURS = np.array([
    *DATA_CLASS_COLOURS, [0.95, 0.35, 0.10],
    [0.10, 0.80, 0.95], [0.85, 0.60, 0.30], [0.55, 0.85, 0.25], [1.00, 0.40, 0.70],
    [0.95, 0.95, 0.95], [1.00, 0.55, 0.00],
])


#: Colours of the three training classes 0 off-road, 1 road, 2 small obstacle.
CLASS_COLOURS = LABEL_COLOURS[:3]


def _plt():
    import matplotlib.pyplot as plt

    return plt


def colour_labels(label: np.ndarray) -> np.ndarray:
    """(H, W) label values -> (H, W, 3) float RGB with :data:`LABEL_COLOURS`."""
    lab = np.asarray(label)
    if lab.size and lab.max() >= len(LABEL_COLOURS):
        raise ValueError(f"label values must be 0..{len(LABEL_COLOURS) - 1}, got {lab.max()}")
    return LABEL_COLOURS[lab]


def _dilation_px(shape) -> int:
    """Odd kernel size [px] that makes a map's anchors visible at a grid panel's size."""
    return max(3, 2 * int(round(shape[1] / 160)) + 1)


#: Colour of the ground-truth obstacle outlines: cyan stands out against the image and
#: against the magma colours of a confidence map.
OUTLINE_COLOUR = "#00e5ff"


def zoom_box(cmap: np.ndarray | None = None, label: np.ndarray | None = None, pad: int = 40,
             level: float = 0.05, min_size=(200, 120), points=None,
             aspect: float | None = None):
    """A box (x0, y0, x1, y1) [px, inclusive] around a map's support and the obstacles.

    Parameters
    ----------
    cmap : (H, W) confidence map; its pixels above ``level`` count as its support.
    label : (H, W) label image; values >= 2 (the obstacle kinds) are included.
    pad : margin [px] added on every side.
    level : the confidence that counts as support.
    min_size : (width, height) [px] the box is widened to at least (around its centre).
    points : optional (N, 2) extra pixel positions (col, row) to include, e.g. matches.
    aspect : optional width / height ratio the box is widened to (as far as the image
        allows), so that side-by-side panels fill their space.

    Returns
    -------
    (x0, y0, x1, y1) ints clipped to the image, or None when there is nothing to frame
    (show the whole image).

    Explained in ``notebooks/03_confidence_maps.ipynb`` and
    ``notebooks/04_temporal_matching.ipynb``.
    """
    shape, cols, rows = None, [], []
    for img, sel in ((cmap, lambda a: a > level), (label, lambda a: a >= 2)):
        if img is None:
            continue
        shape = np.shape(img)[:2]
        r, c = np.nonzero(sel(np.asarray(img)))
        rows.append(r)
        cols.append(c)
    if shape is None:
        raise ValueError("zoom_box: give a confidence map, a label image or both")
    if points is not None and len(points):
        P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        cols.append(P[:, 0])
        rows.append(P[:, 1])
    cols, rows = np.concatenate(cols), np.concatenate(rows)
    if cols.size == 0:
        return None
    H, W = shape
    box = [float(cols.min()) - pad, float(rows.min()) - pad, float(cols.max()) + pad,
           float(rows.max()) + pad]
    min_w, min_h = float(min_size[0]), float(min_size[1])
    if aspect:
        w, h = box[2] - box[0] + 1, box[3] - box[1] + 1
        min_w, min_h = max(min_w, h * aspect), max(min_h, w / aspect)
    for lo, hi, size, limit in ((0, 2, min_w, W), (1, 3, min_h, H)):
        grow = max(0.0, min(size, limit) - (box[hi] - box[lo] + 1)) / 2
        box[lo] -= grow
        box[hi] += grow
        if box[lo] < 0:  # shift back inside the image, keeping the size
            box[hi], box[lo] = box[hi] - box[lo], 0.0
        if box[hi] > limit - 1:
            box[lo], box[hi] = max(0.0, box[lo] - (box[hi] - limit + 1)), limit - 1.0
    return tuple(int(round(v)) for v in box)


def _crop(zoom, shape):
    """(row slice, col slice, extent) of a zoom box, or the whole image for None."""
    H, W = shape[:2]
    x0, y0, x1, y1 = (0, 0, W - 1, H - 1) if zoom is None else zoom
    x0, y0 = max(int(x0), 0), max(int(y0), 0)
    x1, y1 = min(int(x1), W - 1), min(int(y1), H - 1)
    return (slice(y0, y1 + 1), slice(x0, x1 + 1),
            (x0 - 0.5, x1 + 0.5, y1 + 0.5, y0 - 0.5))


def overlay_rgba(cmap: np.ndarray, colormap: str = "magma") -> np.ndarray:
    """(H, W, 4) float RGBA of a confidence map for drawing over an image: the colour of
    ``colormap`` at the confidence, and opacity equal to the confidence (0 transparent).

    Explained in ``notebooks/03_confidence_maps.ipynb``.
    """
    import matplotlib

    m = np.clip(np.nan_to_num(np.asarray(cmap, dtype=np.float32)), 0.0, 1.0)
    rgba = matplotlib.colormaps[colormap](m)
    rgba[..., 3] = m
    return rgba


#: An obstacle smaller than this share of the shown box's larger side is also ringed
#: (its outline alone would be a dot at the figure's size).
RING_BELOW = 1 / 60


#: The ``gid`` of those rings, so that a legend can say what they are.
RING_GID = "small-obstacle-ring"


def outline_obstacles(ax, label: np.ndarray, zoom=None, colour: str = OUTLINE_COLOUR,
                      lw: float = 1.3, ring_below: float | None = RING_BELOW):
    """Draw the outline of the ground-truth obstacles on ``ax``.

    ``label`` is an (H, W) label image (obstacles: values >= 2) or a boolean obstacle
    mask, e.g. ``instance_image(seq, k) > 0``. ``zoom`` (x0, y0, x1, y1) limits the drawing
    to that box. An obstacle whose extent is below ``ring_below`` of the box's larger side
    (of the image without a box) is also marked by an open ring of fixed size around it,
    so that far obstacles of a few pixels stay visible; ``None`` draws outlines only.
    Returns the contour set (None when no obstacle is in the box).

    Explained in ``notebooks/03_confidence_maps.ipynb``.
    """
    import cv2

    if ring_below is not None and not (np.isfinite(ring_below) and 0 < ring_below <= 1):
        raise ValueError(f"ring_below: expected a share of the box in (0, 1] or None, got "
                         f"{ring_below!r}")
    lab = np.asarray(label)
    rs, cs, _ = _crop(zoom, lab.shape)
    mask = (lab[rs, cs] >= 2) if lab.dtype != bool else lab[rs, cs]
    if not mask.any():
        return None
    # Pad by one pixel so outlines touching the box edge close; level 0.5 runs along the
    # pixel edges between obstacle and background pixels.
    m = np.pad(mask.astype(np.float32), 1)
    x = np.arange(cs.start - 1, cs.start - 1 + m.shape[1])
    y = np.arange(rs.start - 1, rs.start - 1 + m.shape[0])
    cs_set = ax.contour(x, y, m, levels=[0.5], colors=[colour], linewidths=lw)
    if ring_below is not None:
        limit = ring_below * max(mask.shape)
        n, _, stats, centres = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
        small = [k for k in range(1, n)
                 if max(stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]) < limit]
        if small:
            ax.plot(centres[small, 0] + cs.start, centres[small, 1] + rs.start, "o",
                    mfc="none", mec=colour, ms=11, mew=max(lw, 1.0), ls="none", gid=RING_GID)
    return cs_set


def outline_legend_handles(ax, lw: float = 1.3) -> list:
    """Legend handles for what :func:`outline_obstacles` drew on ``ax``: the outline, and
    the ring of small obstacles where it drew one.

    Explained in ``notebooks/03_confidence_maps.ipynb``.
    """
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=OUTLINE_COLOUR, lw=lw, label="obstacle (ground truth)")]
    if any(line.get_gid() == RING_GID for line in ax.lines):
        handles.append(Line2D([], [], marker="o", mfc="none", mec=OUTLINE_COLOUR, ms=8,
                              ls="none", label="small obstacle, ringed"))
    return handles
