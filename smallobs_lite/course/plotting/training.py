"""Figures of training and evaluation (chapters 06 and 07): the network's input, training
curves, predictions, IDR by distance band, ablation intervals and FROC curves.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb`` and
``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

import numpy as np

from .common import (
    CLASS_COLOURS,
    RING_GID,
    _dilation_px,
    _plt,
    outline_legend_handles,
    outline_obstacles,
    overlay_rgba,
)

__all__ = [
    "show_network_input", "training_curves", "prediction_grid", "idr_by_band",
    "ablation_intervals", "froc_curves", "FALSE_FLOOR", "froc_curve"
]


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
    from ...ablation import SUBSETS, row_interval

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
    from ...ablation import CURVE_LEVELS, curve_thresholds, row_interval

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
                  + (")" if floor is None else f"; 0 false components drawn at {floor:.2g})"))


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
