"""Figures used across the chapters: labels, LiDAR overlays, bird's-eye views, 3D views,
ring range profiles, confidence maps over the image and template-matching scores. Each
returns the figure (or axes) so a notebook can adjust it.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..data.camera import Calibration
from ..data.labels import CLASS_COLOURS as DATA_CLASS_COLOURS
from ..data.rings import ring_profile
from ..geometry import project
from ..params import TemporalParams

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


def projection_before_after(image: np.ndarray, label: np.ndarray, points: np.ndarray,
                            calib: Calibration, extrinsics: dict, params=None):
    """One panel per named ``T_cam_lidar`` in ``extrinsics``: the confidence map of
    ``points`` projected with it over the image (:func:`map_overlay`, the obstacles
    outlined), all panels zoomed on the same box around the maps and the obstacles;
    ``params`` the map's :class:`~smallobs_lite.params.ConfidenceParams` (the paper's by
    default). Returns the figure.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ..maps.confidence import confidence_map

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



# ------------------------------------------------------------ segmenter (chapters 06-07)


def show_network_input(x: np.ndarray, y: np.ndarray | None = None, figsize=(15, 3.4)):
    """The channels a segmenter sees: RGB, the confidence map (4-channel inputs) and the
    3-class target. ``x`` is (C, h, w) float in [0, 1], ``y`` (h, w) in {0, 1, 2}.

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """
    plt = _plt()
    n = 1 + (x.shape[0] == 4) + (y is not None)
    fig, axes = plt.subplots(1, n, figsize=figsize, squeeze=False)
    axes = axes[0]
    axes[0].imshow(np.clip(x[:3].transpose(1, 2, 0), 0, 1))
    axes[0].set_title(f"RGB channels ({x.shape[2]}x{x.shape[1]})")
    i = 1
    if x.shape[0] == 4:
        im = axes[i].imshow(x[3], cmap="magma", vmin=0, vmax=1)
        axes[i].set_title("channel 4: confidence map")
        fig.colorbar(im, ax=axes[i], fraction=0.03)
        i += 1
    if y is not None:
        axes[i].imshow(CLASS_COLOURS[np.asarray(y)])
        axes[i].set_title("target: off-road (grey), road (purple), small obstacle (yellow)")
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    return fig


def training_curves(history: dict, figsize=(12, 3.6)):
    """Training loss (raw and smoothed) and the validation IDR / iFDR / obstacle IoU of a
    :func:`smallobs_lite.segmenter.train.train_segmenter` history; the kept iterate is marked.

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=figsize)
    loss = np.asarray(history["loss"], dtype=np.float64)
    it = np.arange(1, len(loss) + 1)
    a.plot(it, loss, color="0.75", lw=0.8, label="per iteration")
    if len(loss) >= 10:
        k = max(5, len(loss) // 20)
        a.plot(it[k - 1:], np.convolve(loss, np.ones(k) / k, mode="valid"), color="C0",
               label=f"mean of {k}")
    a.set_xlabel("iteration")
    a.set_ylabel("weighted cross-entropy")
    a.set_title("training loss")
    a.legend()
    val = history.get("val", [])
    if val:
        vi = [i for i, _ in val]
        for name, get, c in (("IDR", lambda r: r["idr"], "C2"),
                             ("iFDR", lambda r: r["ifdr"], "C3"),
                             ("obstacle IoU", lambda r: (r.get("iou") or {}).get("obstacle"),
                              "C1")):
            ys = [get(r) for _, r in val]
            if all(y is not None for y in ys):
                b.plot(vi, ys, "o-", color=c, label=name)
        if all("false_per_frame" in r for _, r in val):
            b.plot(vi, [min(r["false_per_frame"], 5.0) / 5.0 for _, r in val], "s--",
                   color="C4", ms=3, label="false components / frame ÷ 5")
        best = history.get("best_iteration")
        if best:
            why = {"operating_point": "best IDR at its validation operating point",
                   "idr_iou": "best harmonic mean of IDR and obstacle IoU",
                   "f1": "best harmonic mean of IDR and 1 - iFDR",
                   "idr": "best IDR"}.get(history.get("select"), "best score")
            b.axvline(best, color="k", ls=":", label=f"kept ({best}: {why})")
        b.set_ylim(-0.02, 1.02)
        b.set_ylabel("rate")
        b.set_xlabel("iteration")
        b.set_title("validation split")
        b.legend()
    fig.tight_layout()
    return fig


def _dilation_px(shape) -> int:
    """Odd kernel size [px] that makes a map's anchors visible at a grid panel's size."""
    return max(3, 2 * int(round(shape[1] / 160)) + 1)


def prediction_grid(images, maps, preds, labels, titles=None, figsize=None):
    """The paper's qualitative figure: one row per frame with image, confidence map,
    prediction and ground truth (3-class colours). A map or label may be None.

    The map is drawn over the dimmed image, grey-dilated for display (a Gaussian of a few
    pixels is a speck at the panel's size; the kernel is in the column title), with the
    true obstacles outlined (cyan) where the label is given. Each row's image (float in
    [0, 1] or uint8), map, prediction and label share one resolution.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    import cv2

    plt = _plt()
    n = len(images)
    fig, axes = plt.subplots(n, 4, figsize=figsize or (16, 2.6 * n), squeeze=False)
    kernel = next((_dilation_px(np.shape(m)) for m in maps if m is not None), 3)
    for r in range(n):
        gt = None if labels[r] is None else CLASS_COLOURS[np.minimum(np.asarray(labels[r]), 2)]
        cols = [(images[r], "image"), (maps[r], f"confidence map (dilated {kernel} px)"),
                (CLASS_COLOURS[np.asarray(preds[r])], "prediction"), (gt, "ground truth")]
        for c, (img, name) in enumerate(cols):
            ax = axes[r, c]
            if img is None:
                ax.text(0.5, 0.5, "no map (RGB input)" if c == 1 else "no label",
                        ha="center", va="center", transform=ax.transAxes)
            elif c == 1:
                m = np.clip(np.asarray(img, np.float32), 0, 1)
                h, w = m.shape
                im = np.asarray(images[r])
                im = im / 255.0 if np.issubdtype(im.dtype, np.integer) else im
                ax.imshow(0.35 * np.clip(im.astype(np.float32), 0, 1),
                          extent=(-0.5, w - 0.5, h - 0.5, -0.5))
                ax.imshow(overlay_rgba(cv2.dilate(m, np.ones((kernel, kernel), np.uint8))))
                if labels[r] is not None:
                    outline_obstacles(ax, np.asarray(labels[r]), lw=0.6)
                ax.set_xlim(-0.5, w - 0.5)
                ax.set_ylim(h - 0.5, -0.5)
            else:
                ax.imshow(img)
            if r == 0:
                ax.set_title(name)
            if c == 0 and titles is not None:
                ax.set_ylabel(titles[r])
            ax.set_xticks([])
            ax.set_yticks([])
    outlined = [axes[r, 1] for r in range(n) if labels[r] is not None and maps[r] is not None]
    if outlined:
        ringed = next((a for a in outlined if any(ln.get_gid() == RING_GID for ln in a.lines)),
                      outlined[0])
        fig.legend(handles=outline_legend_handles(ringed, lw=0.6), loc="lower center",
                   ncol=2, fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.3 / (2.6 * n), 1, 1))
    else:
        fig.tight_layout()
    return fig


def idr_by_band(results: dict, ax=None):
    """Bars of IDR per distance band for one or several metric dicts
    (``{name: SegmentationMetrics.result()}``), with instance counts.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 3.6))
    names = list(results)
    width = 0.8 / max(len(names), 1)
    for j, name in enumerate(names):
        bands = results[name].get("idr_by_band") or []
        x = np.arange(len(bands)) + (j - (len(names) - 1) / 2) * width
        ax.bar(x, [b["idr"] if b["instances"] else 0 for b in bands], width, label=name)
        if j == 0:
            ax.set_xticks(np.arange(len(bands)))
            ax.set_xticklabels([f"{b['band']}\n({b['instances']} inst.)" for b in bands])
    ax.set_ylim(0, 1)
    ax.set_ylabel("IDR")
    ax.set_title("instance detection rate by distance")
    ax.legend()
    return ax


def ablation_intervals(record: dict, rows=("rgb", "rgb+cm", "rgb+cm+tp"), figsize=(13, 3.8)):
    """Table 1's rows of an ablation record: IDR with 95 % intervals (over seeds and
    physical obstacles) on the test instances (within the LiDAR's reach, for a record
    scored at operating points), on those the LiDAR map covers and on the others (left),
    and the paired difference of each row to the image-only row (right).

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..ablation import SUBSETS, row_interval

    plt = _plt()
    rows = [r for r in rows if r in record["results"]]
    inst = record.get("instances") or []
    # A record scored at operating points splits the instances within the LiDAR's reach.
    at_point = bool(inst) and "in_range" in inst[0]
    subsets = ("in range", "covered", "uncovered") if at_point else ("all", "covered",
                                                                      "uncovered")
    fig, (a, b) = plt.subplots(1, 2, figsize=figsize,
                               gridspec_kw={"width_ratios": [3, 2]})

    def bars(ax, group, minus=None):
        """One bar per subset and row of ``group``, each with its 95 % interval."""
        width = 0.8 / max(len(group), 1)
        for j, row in enumerate(group):
            est = np.array([row_interval(record, row, sub, minus=minus) for sub in subsets])
            x = np.arange(len(subsets)) + (j - (len(group) - 1) / 2) * width
            ax.bar(x, est[:, 0], width, color=f"C{rows.index(row)}",
                   label=row if minus is None else f"{row} − {minus}")
            ax.errorbar(x, est[:, 0], yerr=[est[:, 0] - est[:, 1], est[:, 2] - est[:, 0]],
                        fmt="none", ecolor="k", capsize=4, lw=1)

    bars(a, rows)
    n = {s: sum(1 for i in inst if SUBSETS[s][1](i)) for s in subsets}
    a.set_xticks(np.arange(len(subsets)))
    a.set_xticklabels([f"{s}\n({n[s]} instance-frames)" for s in subsets])
    a.set_ylim(0, 1)
    a.set_ylabel("test IDR (95 % interval)")
    a.set_title("IDR by the LiDAR map's coverage")
    a.legend(loc="upper right")
    others = [r for r in rows if r != "rgb"] if "rgb" in rows else []
    bars(b, others, minus="rgb")
    b.axhline(0, color="k", lw=0.8)
    b.set_xticks(np.arange(len(subsets)))
    b.set_xticklabels(subsets)
    b.set_ylabel("IDR difference (95 % interval)")
    b.set_title("paired difference to the image-only row" if others else
                "no image-only row in this record")
    if others:
        b.legend(loc="upper right")
    fig.tight_layout()
    return fig


def froc_curves(record: dict, rows=("rgb", "rgb+cm", "rgb+cm+tp"), ax=None, figsize=(7, 4.2)):
    """IDR against false obstacle components per frame (an FROC curve) of each row of an
    ablation record scored at operating points: one thin line per seed (its threshold
    swept at its minimum component size), the seeds' IDR within each budget of
    ``ablation.CURVE_LEVELS`` with its 95 % interval over seeds and obstacles, and each
    seed's operating point (chosen on validation) as a dot.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..ablation import CURVE_LEVELS, curve_thresholds, row_interval

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=figsize)
    rows = [r for r in rows if r in record["results"]]
    every = [p["false_per_frame"] for row in rows for run in record["results"][row]["runs"]
             for p in [*run["curve"], run]]
    floor = _false_floor(every)
    for j, row in enumerate(rows):
        colour = f"C{j}"
        for run in record["results"][row]["runs"]:
            c = sorted(run["curve"], key=lambda p: p["false_per_frame"])
            ax.plot(_false_x([p["false_per_frame"] for p in c], floor),
                    [p["idr"] for p in c], color=colour, lw=0.7, alpha=0.45)
            ax.plot(_false_x(run["false_per_frame"], floor), run["idr"], "o", color=colour,
                    ms=4, alpha=0.8)
        pts = []
        for v in CURVE_LEVELS:
            th = curve_thresholds(record, row, v)
            if th is not None:
                pts.append((v, *row_interval(record, row, threshold=th)))
        if pts:
            x, est, lo, hi = (np.array(t) for t in zip(*pts, strict=True))
            ax.errorbar(x, est, yerr=[est - lo, hi - est], color=colour, lw=2, capsize=4,
                        marker="s", ms=5, label=f"{row} (IDR within a budget, 95 %)")
    _false_axis(ax, floor if every and min(every) <= 0 else None)
    ax.set_ylabel("IDR, obstacles within the LiDAR's reach")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title("thin: one seed's threshold sweep; dot: its operating point")
    ax.legend(loc="lower right", fontsize=8)
    return ax


#: Where a curve point with no false component is drawn on the log axis [per frame] (0
#: has no place on it; the axis label says so when a point sits there), or half the
#: smallest positive value drawn, if that is lower.
FALSE_FLOOR = 0.01


def _false_floor(values) -> float:
    v = np.asarray(values, dtype=np.float64)
    pos = v[v > 0]
    return min(FALSE_FLOOR, 0.5 * float(pos.min())) if len(pos) else FALSE_FLOOR


def _false_x(values, floor: float) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    return np.where(v > 0, v, floor)


def _false_axis(ax, floor: float | None = None) -> None:
    """A log x axis of false components per frame, labelled with plain numbers (the
    default 3x10^-1 minor labels run into each other); ``floor``: where the points with
    none were drawn (None: there were none)."""
    from matplotlib.ticker import (
        FixedLocator,
        LogLocator,
        NullFormatter,
        NullLocator,
        StrMethodFormatter,
    )

    ax.set_xscale("log")
    lo, hi = ax.get_xlim()
    ticks = [t for t in (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1, 1.5, 2, 3, 5, 10, 20, 50,
                         100, 200, 500) if lo <= t <= hi]
    # Outside that list's range (or only one of its ticks inside) matplotlib's own decades.
    ax.xaxis.set_major_locator(FixedLocator(ticks) if len(ticks) >= 2 else LogLocator())
    ax.xaxis.set_major_formatter(StrMethodFormatter("{x:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("false obstacle components per frame (test, log scale"
                  + (")" if floor is None else f"; none drawn at {floor:.2g})"))


def froc_curve(curve: list[dict], at: dict, ax=None):
    """One network's detector curve (IDR against false components per frame, log scale)
    with its operating point starred: ``curve`` as in ``PointScore.result()["curve"]``,
    ``at`` that result.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    if ax is None:
        _, ax = _plt().subplots(figsize=(6, 3.6))
    c = sorted(curve, key=lambda p: p["false_per_frame"])
    xs = [p["false_per_frame"] for p in c] + [at["false_per_frame"]]
    floor = _false_floor(xs)
    ax.plot(_false_x(xs[:-1], floor), [p["idr"] for p in c], "o-", label="threshold swept")
    ax.plot(_false_x(xs[-1], floor), at["idr"], "r*", ms=14, label="operating point")
    _false_axis(ax, floor if min(xs) <= 0 else None)
    ax.set_ylabel("IDR")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("one network, one curve (FROC)")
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


# ------------------------------------------------- confidence maps, matching (chapters 03-04)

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
    from ..extrinsics.edges import road_boundary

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
    the largest point shift [px] per 0.1 deg / 2 cm step along each singular direction
    (left), and the 1-sigma per pixel of noise of each axis of the correction (right, log
    scale, [deg] for rotations and [cm] for translations).

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ..extrinsics.observability import XI_NAMES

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
    a1.set_ylabel("largest point shift [px]\nper 0.1° / 2 cm step")
    a1.legend(fontsize=8)
    a2.set_yscale("log")
    a2.set_xticks(range(6))
    short = [n.split(" (")[0].replace("translation ", "t") for n in XI_NAMES]
    a2.set_xticklabels([f"{s}\n[{'cm' if i < 3 else 'deg'}]" for i, s in enumerate(short)],
                       fontsize=8)
    # The package's targets, each over its own axes: 2 cm for t_x and t_y (t_z has none:
    # it is bounded instead, tz_sigmas), 0.1 deg for each rotation.
    a2.hlines(2.0, -0.5, 1.5, color="tab:gray", lw=1.0, ls=":", label="target: 2 cm (tx, ty)")
    a2.hlines(0.1, 2.5, 5.5, color="k", lw=1.0, ls="--", label="target: 0.1°")
    a2.set_ylabel("1σ per px of noise")
    a2.legend(fontsize=8)
    fig.tight_layout()
    return fig
