"""Figures used across the chapters, one module per part of the course: :mod:`.common`
(label colours, zoom, outlines, map overlays), :mod:`.scans` (01, 02, 08), :mod:`.maps` (03,
04), :mod:`.calibration` (05) and :mod:`.training` (06, 07). Each function returns the figure
(or axes) so a notebook can adjust it; every name is importable from here.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from .calibration import (
    EXTRINSICS_COLOURS,
    observability_bars,
    projection_before_after,
    road_edges,
)
from .common import (
    CLASS_COLOURS,
    LABEL_COLOURS,
    LABEL_NAMES,
    OUTLINE_COLOUR,
    RING_BELOW,
    RING_GID,
    colour_labels,
    outline_legend_handles,
    outline_obstacles,
    overlay_rgba,
    zoom_box,
)
from .maps import (
    map_overlay,
    score_map,
    template_matching,
)
from .scans import (
    birds_eye,
    overlay_points,
    plot_points_3d,
    plot_ring_profile,
    ring_histogram,
    show_image_and_labels,
)
from .training import (
    FALSE_FLOOR,
    ablation_intervals,
    froc_curve,
    froc_curves,
    idr_by_band,
    prediction_grid,
    show_network_input,
    training_curves,
)

__all__ = [
    "LABEL_NAMES",
    "LABEL_COLOURS",
    "colour_labels",
    "show_image_and_labels",
    "overlay_points",
    "birds_eye",
    "projection_before_after",
    "froc_curve",
    "plot_points_3d",
    "plot_ring_profile",
    "show_network_input",
    "training_curves",
    "prediction_grid",
    "idr_by_band",
    "froc_curves",
    "ring_histogram",
    "CLASS_COLOURS",
    "OUTLINE_COLOUR",
    "zoom_box",
    "outline_legend_handles",
    "outline_obstacles",
    "overlay_rgba",
    "map_overlay",
    "score_map",
    "template_matching",
    "road_edges",
    "observability_bars",
    "ablation_intervals",
    "EXTRINSICS_COLOURS",
    "FALSE_FLOOR",
    "RING_BELOW",
    "RING_GID",
]
