"""Figures used across the chapters: labels, LiDAR overlays, bird's-eye views, 3D views and
ring range profiles. Each returns the figure (or axes) so a notebook can adjust it.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import numpy as np

from .data.calibration import Calibration
from .data.rings import ring_profile
from .geometry import project

__all__ = [
    "LABEL_NAMES",
    "LABEL_COLOURS",
    "colour_labels",
    "show_image_and_labels",
    "overlay_points",
    "birds_eye",
    "plot_points_3d",
    "plot_ring_profile",
]

#: Display names of the label values 0..9 (2..9 are the synthetic obstacle kinds; the real
#: dataset's kinds differ, and the 3-class task merges them into "small obstacle").
LABEL_NAMES = ("off-road", "road", "stone", "brick", "plastic", "cardboard", "wood",
               "animal", "tyre", "cone")
#: RGB colours (0..1) for label values 0..9: off-road grey, road purple, obstacles warm.
LABEL_COLOURS = np.array([
    [0.35, 0.35, 0.35], [0.50, 0.30, 0.65], [1.00, 0.85, 0.10], [0.95, 0.35, 0.10],
    [0.10, 0.80, 0.95], [0.85, 0.60, 0.30], [0.55, 0.85, 0.25], [1.00, 0.40, 0.70],
    [0.95, 0.95, 0.95], [1.00, 0.55, 0.00],
])


def _plt():
    import matplotlib.pyplot as plt

    return plt


def colour_labels(label: np.ndarray) -> np.ndarray:
    """(H, W) label values -> (H, W, 3) float RGB with :data:`LABEL_COLOURS`."""
    lab = np.asarray(label)
    if lab.size and lab.max() >= len(LABEL_COLOURS):
        raise ValueError(f"label values must be 0..{len(LABEL_COLOURS) - 1}, got {lab.max()}")
    return LABEL_COLOURS[lab]


def show_image_and_labels(image: np.ndarray, label: np.ndarray, alpha: float = 0.5,
                          figsize=(15, 4.5)):
    """Image, label map and their blend side by side, with a legend of the present labels."""
    plt = _plt()
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, 3, figsize=figsize)
    col = colour_labels(label)
    axes[0].imshow(image)
    axes[0].set_title("camera image")
    axes[1].imshow(col)
    axes[1].set_title("labels")
    axes[2].imshow(np.clip((1 - alpha) * image / 255.0 + alpha * col, 0, 1))
    axes[2].set_title("blend")
    for ax in axes:
        ax.axis("off")
    present = np.unique(label)
    fig.legend(handles=[Patch(color=LABEL_COLOURS[v], label=f"{v} {LABEL_NAMES[v]}")
                        for v in present], loc="lower center", ncol=len(present), frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def overlay_points(image: np.ndarray, points: np.ndarray, calib: Calibration,
                   colour_by: str | np.ndarray = "range", T_cam_lidar=None, ax=None,
                   size: float = 1.5, cmap: str | None = None, title: str | None = None):
    """Project LiDAR points onto the image, coloured by ``"range"``, ``"ring"`` or values.

    Parameters
    ----------
    image : (H, W, 3) uint8.
    points : (N, 5) float32 LiDAR points.
    calib : the sequence calibration; ``T_cam_lidar`` overrides its extrinsics.
    colour_by : "range" [m], "ring", or an (N,) array of values.
    """
    plt = _plt()
    pr = project(points, calib, T_cam_lidar=T_cam_lidar)
    uv = pr.uv[pr.valid]
    if isinstance(colour_by, str):
        if colour_by == "range":
            vals, cmap, lab = np.linalg.norm(points[pr.valid, :3], axis=1), cmap or "turbo", \
                "range [m]"
        elif colour_by == "ring":
            vals, cmap, lab = points[pr.valid, 4], cmap or "tab20", "ring"
        else:
            raise ValueError(f"colour_by: expected 'range', 'ring' or an array, got {colour_by!r}")
    else:
        vals, cmap, lab = np.asarray(colour_by)[pr.valid], cmap or "viridis", "value"
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 6.75))
    ax.imshow(image)
    sc = ax.scatter(uv[:, 0], uv[:, 1], c=vals, s=size, cmap=cmap, linewidths=0)
    ax.set_xlim(0, calib.width)
    ax.set_ylim(calib.height, 0)
    ax.axis("off")
    ax.set_title(title or f"{int(pr.valid.sum())} of {len(points)} points in the image")
    plt.colorbar(sc, ax=ax, fraction=0.025, pad=0.01, label=lab)
    return ax


def birds_eye(points: np.ndarray, point_labels: np.ndarray | None = None, extent: float = 40.0,
              ax=None, size: float = 1.0, calib: Calibration | None = None):
    """Top view of a scan in the LiDAR frame (x forward up the page, y left to the left).

    ``point_labels`` (N,) colours points by class; ``calib`` draws the camera's field of
    view.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 7))
    P = np.asarray(points)
    keep = (np.abs(P[:, 0]) < extent) & (np.abs(P[:, 1]) < extent)
    if point_labels is None:
        c = np.linalg.norm(P[keep, :3], axis=1)
        ax.scatter(-P[keep, 1], P[keep, 0], c=c, s=size, cmap="turbo", linewidths=0)
    else:
        lab = np.asarray(point_labels)[keep]
        ax.scatter(-P[keep, 1], P[keep, 0], c=LABEL_COLOURS[lab], s=size, linewidths=0)
        ob = lab >= 2
        ax.scatter(-P[keep, 1][ob], P[keep, 0][ob], c=LABEL_COLOURS[lab[ob]], s=12,
                   edgecolors="k", linewidths=0.3, label="obstacle points")
    if calib is not None:
        half = np.arctan2(calib.width / 2, calib.fx)
        for s in (-1, 1):
            ax.plot([0, -s * extent * np.tan(half)], [0, extent], "w--", lw=0.8)
    ax.set_facecolor("0.1")
    ax.set_aspect("equal")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent / 4, extent)
    ax.set_xlabel("-y (right) [m]")
    ax.set_ylabel("x (forward) [m]")
    ax.set_title("bird's-eye view (LiDAR frame)")
    return ax


def plot_points_3d(points: np.ndarray, point_labels: np.ndarray | None = None,
                   max_points: int = 12000, extent: float = 40.0, seed: int = 0):
    """An interactive plotly 3D scatter of a scan (works inside JupyterLab).

    Points beyond ``extent`` metres are left out and the rest thinned to ``max_points``
    (obstacle points are always kept) so the notebook stays light.
    """
    import plotly.graph_objects as go

    P = np.asarray(points)
    keep = np.nonzero(np.linalg.norm(P[:, :2], axis=1) < extent)[0]
    if point_labels is not None:
        lab = np.asarray(point_labels)
        must = keep[lab[keep] >= 2]
        rest = keep[lab[keep] < 2]
    else:
        must, rest = keep[:0], keep
    rng = np.random.default_rng(seed)
    if len(rest) + len(must) > max_points:
        rest = rng.choice(rest, max(0, max_points - len(must)), replace=False)
    sel = np.concatenate([rest, must])
    if point_labels is None:
        colour = np.linalg.norm(P[sel, :3], axis=1)
        marker = dict(size=1.5, color=colour, colorscale="Turbo", colorbar=dict(title="m"))
    else:
        rgb = (LABEL_COLOURS[lab[sel]] * 255).astype(int)
        marker = dict(size=[4 if v >= 2 else 1.5 for v in lab[sel]],
                      color=[f"rgb({r},{g},{b})" for r, g, b in rgb])
    fig = go.Figure(go.Scatter3d(x=P[sel, 0], y=P[sel, 1], z=P[sel, 2], mode="markers",
                                 marker=marker))
    fig.update_layout(scene=dict(aspectmode="data", xaxis_title="x fwd [m]",
                                 yaxis_title="y left [m]", zaxis_title="z up [m]"),
                      margin=dict(l=0, r=0, t=30, b=0), height=500,
                      title="LiDAR scan (drag to rotate)")
    return fig


def plot_ring_profile(points: np.ndarray, ring: int, azimuth_range_deg=(-30.0, 30.0),
                      point_labels: np.ndarray | None = None, ax=None):
    """Range against azimuth along one ring: small obstacles show as short dips."""
    plt = _plt()
    idx, az, rng = ring_profile(points, ring, azimuth_range_deg)
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 3.5))
    ax.plot(az, rng, "-", color="0.6", lw=0.8)
    if point_labels is None:
        ax.plot(az, rng, ".", ms=3)
    else:
        lab = np.asarray(point_labels)[idx]
        ax.scatter(az, rng, c=LABEL_COLOURS[lab], s=10, edgecolors="k", linewidths=0.2)
    ax.invert_xaxis()  # left of the vehicle (positive azimuth) on the left
    ax.set_xlabel("azimuth [deg] (positive = left)")
    ax.set_ylabel("range [m]")
    ax.set_title(f"ring {ring}: {len(idx)} points")
    return ax

