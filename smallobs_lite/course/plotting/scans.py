"""Figures of the data and the LiDAR (chapters 01, 02 and 08): image and labels, points over
the image, bird's-eye and 3D views, a ring's range profile, a scan's rings.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ...data.camera import Calibration
from ...data.rings import ring_profile
from ...geometry import project
from .common import LABEL_COLOURS, LABEL_NAMES, _crop, _plt, colour_labels, zoom_box

__all__ = [
    "show_image_and_labels", "overlay_points", "birds_eye", "plot_points_3d", "plot_ring_profile",
    "ring_histogram"
]


def show_image_and_labels(image: np.ndarray, label: np.ndarray, alpha: float = 0.5,
                          figsize=None, zoom: bool = True):
    """Image, label map and their blend side by side, with a legend of the present labels.

    ``zoom``: a second row shows the same three panels cropped around the small
    obstacles (a few pixels each at full size), the crop outlined in white above.

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    plt = _plt()
    from matplotlib.patches import Patch, Rectangle

    win = zoom_box(label=label, pad=30, aspect=16 / 9) if zoom else None
    rows = 1 if win is None else 2
    fig, axes = plt.subplots(rows, 3, figsize=figsize or (15, 4.2 * rows), squeeze=False)
    col = colour_labels(label)
    blend = np.clip((1 - alpha) * image / 255.0 + alpha * col, 0, 1)
    for j, (img, title) in enumerate(((image, "camera image"), (col, "labels"),
                                      (blend, "blend"))):
        axes[0, j].imshow(img)
        axes[0, j].set_title(title)
        if win is not None:
            rs, cs, extent = _crop(win, np.shape(img))
            axes[0, j].add_patch(Rectangle((extent[0], extent[3]), extent[1] - extent[0],
                                           extent[2] - extent[3], fill=False, ec="white",
                                           lw=1.2))
            axes[1, j].imshow(img[rs, cs], interpolation="nearest", extent=extent)
            axes[1, j].set_title(f"zoom: columns {cs.start}-{cs.stop - 1}, rows "
                                 f"{rs.start}-{rs.stop - 1}", fontsize=10)
    for ax in axes.ravel():
        ax.axis("off")
    present = np.unique(label)
    fig.legend(handles=[Patch(color=LABEL_COLOURS[v], label=f"{v} {LABEL_NAMES[v]}")
                        for v in present], loc="lower center", ncol=len(present), frameon=False)
    fig.tight_layout(rect=(0, 0.08 / rows, 1, 1))
    return fig


def overlay_points(image: np.ndarray, points: np.ndarray, calib: Calibration,
                   colour_by: str | np.ndarray = "range", ax=None, size: float = 1.5,
                   cmap: str | None = None, title: str | None = None):
    """Project LiDAR points onto the image, coloured by ``"range"``, ``"ring"`` or values.

    Parameters
    ----------
    image : (H, W, 3) uint8.
    points : (N, 5) float32 LiDAR points.
    calib : the calibration (other extrinsics: ``calib.with_extrinsics(T)``).
    colour_by : "range" [m], "ring", or an (N,) array of values.
    size : marker size [pt^2]; cmap : colour map; title : panel title.

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    plt = _plt()
    pr = project(points, calib)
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
        # Outlined in white: the background is near-black.
        ax.scatter(-P[keep, 1][ob], P[keep, 0][ob], c=LABEL_COLOURS[lab[ob]], s=12,
                   edgecolors="w", linewidths=0.4, label="obstacle points")
    if calib is not None:
        half = np.arctan2(calib.width / 2, calib.fx)
        for s in (-1, 1):
            ax.plot([0, -s * extent * np.tan(half)], [0, extent], "w--", lw=0.8)
    if point_labels is not None or calib is not None:
        from matplotlib.lines import Line2D

        handles = [] if point_labels is None else [
            Line2D([], [], ls="", marker="o", ms=5, mfc=LABEL_COLOURS[0], mec="none",
                   label="off-road"),
            Line2D([], [], ls="", marker="o", ms=5, mfc=LABEL_COLOURS[1], mec="none",
                   label="road"),
            Line2D([], [], ls="", marker="o", ms=6, mfc="0.6", mec="w",
                   label="small obstacle (its kind's colour, outlined)")]
        if point_labels is not None and not ob.any():
            handles = handles[:2]  # no obstacle point in view: no mark to explain
        if calib is not None:
            handles.append(Line2D([], [], ls="--", color="w", lw=0.8,
                                  label="camera field of view"))
        ax.legend(handles=handles, loc="lower left", fontsize=8, facecolor="0.3",
                  labelcolor="w", framealpha=0.8)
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
        # one legend entry per class present, named as in LABEL_NAMES
        for v in np.unique(lab):
            ax.scatter([], [], color=LABEL_COLOURS[v], s=18, edgecolors="k", linewidths=0.2,
                       label=LABEL_NAMES[v] if v < len(LABEL_NAMES) else f"class {v}")
        ax.legend(loc="lower right", fontsize=8, ncol=4, title="point label", title_fontsize=8)
    ax.invert_xaxis()  # left of the vehicle (positive azimuth) on the left
    ax.set_xlabel("azimuth [deg] (positive = left)")
    ax.set_ylabel("range [m]")
    ax.set_title(f"ring {ring}: {len(idx)} points")
    return ax


def ring_histogram(points: np.ndarray, ax=None, n_rings: int | None = None):
    """Points per ring: the first check on a new recording (a missing or nearly empty
    ring, or the wrong ring order, shows at once).

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3))
    ring = np.asarray(points)[:, 4].astype(np.int64)
    n = n_rings or (int(ring.max()) + 1 if ring.size else 16)
    counts = np.bincount(ring, minlength=n)
    ax.bar(np.arange(len(counts)), counts, color="C0")
    ax.set_xlabel("ring (0 = lowest laser)")
    ax.set_ylabel("points")
    ax.set_title(f"{len(ring)} points in {int((counts > 0).sum())} rings")
    return ax
