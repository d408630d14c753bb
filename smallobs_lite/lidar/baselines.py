"""The two LiDAR baselines of the paper's Table 4: a RANSAC road plane and a Conv-1D
per-point classifier over ring range profiles.

Both produce a per-point obstacle mask like :func:`smallobs_lite.lidar.segments.obstacle_segments`
so the three detectors can feed the same confidence maps.

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..optional import check_threads, import_torch, torch_threads
from ..params import BaselineParams, LidarParams, resolve
from .breakpoints import ring_scan
from .road import fit_plane_ransac, isolate_road

__all__ = [
    "ransac_obstacles",
    "RansacDetector",
    "RANGE_IMAGE_COLUMNS",
    "range_image",
    "RingConv1D",
    "Conv1DDetector",
    "train_conv1d",
]


def ransac_obstacles(points, params: LidarParams | None = None, *,
                     distance: float = BaselineParams.ransac_distance,
                     min_height: float = BaselineParams.ransac_min_height, label=None,
                     calib=None, **overrides) -> np.ndarray:
    """Obstacle points as the outliers of a RANSAC plane fitted to the road points.

    Parameters
    ----------
    points : (N, 5) array_like.
    params : :class:`~smallobs_lite.params.LidarParams` shared with the geometric
        detector: ``road`` (the road estimate, :func:`smallobs_lite.lidar.road.road_mask`,
        label-free by default), ``max_height`` and ``max_range`` [m] (farther points are
        ignored); ``**overrides`` change fields.
    distance : inlier distance of this baseline's plane fit [m]
        (:func:`smallobs_lite.lidar.road.fit_plane_ransac`, with
        ``BaselineParams.ransac_iterations`` hypotheses).
    min_height : an outlier counts as an obstacle point between ``min_height`` and
        ``params.max_height`` above the fitted plane [m].
    label, calib : only for ``road="labels"`` (the oracle).

    Returns
    -------
    (N,) bool obstacle mask.
    """
    prm = resolve(LidarParams, params, overrides)
    max_range = prm.max_range
    max_height = np.inf if prm.max_height is None else prm.max_height
    P = np.asarray(points)
    out = np.zeros(P.shape[0], bool)
    _, on_road = isolate_road(P, prm, rs=ring_scan(P, prm), label=label, calib=calib)
    xyz = np.asarray(P[:, :3], dtype=np.float64)
    fin = np.all(np.isfinite(xyz), axis=1)
    cand = on_road & fin & (np.linalg.norm(np.where(fin[:, None], xyz, 0), axis=1) <= max_range)
    if cand.sum() < 10:
        return out
    fit, inl = fit_plane_ransac(xyz[cand], distance, BaselineParams.ransac_iterations)
    h = xyz[cand] @ fit[:3] + fit[3]
    idx = np.nonzero(cand)[0]
    out[idx] = ~inl & (h > min_height) & (h <= max_height)
    return out


@dataclass(frozen=True)
class RansacDetector:
    """:func:`ransac_obstacles` with fixed parameters, as a detector: ``points -> (N,)
    bool``, the contract :func:`~smallobs_lite.pipeline.run_frame`, the
    :class:`~smallobs_lite.pipeline.Pipeline` and :func:`~smallobs_lite.evaluation.lidar.
    evaluate_lidar` take; ``name`` is what a run's configuration records."""

    params: LidarParams | None = None
    name: ClassVar[str] = "ransac"

    def __call__(self, points) -> np.ndarray:
        return ransac_obstacles(points, self.params)


# ------------------------------------------------------------------------- Conv-1D

#: Azimuth bins of the range image: one per 0.2 deg firing of a VLP-16 at 10 Hz.
RANGE_IMAGE_COLUMNS = 1800


def range_image(points, n_rings: int = 16, columns: int = RANGE_IMAGE_COLUMNS):
    """Organise a scan as a (C, rings, columns) feature image over azimuth bins.

    Channels: range / 50 m, range minus the ring's running median (a local step), z [m],
    intensity / 100, and a validity flag. Returns the features (float32) and, per point,
    its (ring, column) cell (-1 for invalid points); a cell keeps its nearest return.
    """
    from scipy.ndimage import median_filter

    P = np.asarray(points, dtype=np.float64)
    n = P.shape[0]
    feat = np.zeros((5, n_rings, columns), np.float32)
    cell = np.full((n, 2), -1, np.int64)
    if n == 0:
        return feat, cell
    fin = np.all(np.isfinite(P[:, :3]), axis=1)
    ring = np.where(fin, P[:, 4], -1).astype(np.int64)
    ok = fin & (ring >= 0) & (ring < n_rings)
    az = np.arctan2(P[:, 1], P[:, 0])
    # Nearest bin centre: firings at exact multiples of the step do not share a cell.
    col = np.floor((az + np.pi) / (2 * np.pi) * columns + 0.5).astype(np.int64) % columns
    rng = np.linalg.norm(np.where(fin[:, None], P[:, :3], 0), axis=1)
    idx = np.nonzero(ok)[0]
    # Nearest return wins a cell: write far to near so the near one is written last.
    order = idx[np.argsort(-rng[idx], kind="stable")]
    r_img = np.zeros((n_rings, columns))
    r_img[ring[order], col[order]] = rng[order]
    feat[2, ring[order], col[order]] = P[order, 2]
    feat[3, ring[order], col[order]] = P[order, 3] / 100.0
    valid = r_img > 0
    # Fill holes with the previous valid range along the ring for the median filter only.
    filled = r_img.copy()
    for r in range(n_rings):
        v = np.nonzero(valid[r])[0]
        if v.size:
            filled[r] = np.interp(np.arange(columns), v, r_img[r, v], period=columns)
    med = median_filter(filled, size=(1, 9), mode="wrap")
    feat[0] = r_img / 50.0
    feat[1] = np.where(valid, r_img - med, 0.0)
    feat[4] = valid
    cell[ok, 0], cell[ok, 1] = ring[ok], col[ok]
    return feat, cell


class RingConv1D:
    """Factory for the small 1-D CNN: each ring is a circular sequence of azimuth bins."""

    @staticmethod
    def build(channels: int = 5, width: int = BaselineParams.conv1d_width):
        torch = import_torch()
        nn = torch.nn

        class Net(nn.Module):
            def __init__(self):
                super().__init__()
                self.body = nn.Sequential(
                    nn.Conv1d(channels, width, 7, padding=3, padding_mode="circular"),
                    nn.ReLU(),
                    nn.Conv1d(width, width, 7, padding=6, dilation=2, padding_mode="circular"),
                    nn.ReLU(),
                    nn.Conv1d(width, width, 5, padding=2, padding_mode="circular"),
                    nn.ReLU(),
                    nn.Conv1d(width, 1, 1),
                )

            def forward(self, x):  # x: (B, C, L) -> logits (B, L)
                return self.body(x)[:, 0]

        return Net()


@dataclass
class Conv1DDetector:
    """A trained Conv-1D point classifier; call it on a scan to get the obstacle mask (a
    detector, as :class:`RansacDetector`)."""

    name: ClassVar[str] = "conv1d"

    model: object
    #: Probability from which a point is an obstacle (``train_conv1d`` chooses it on its
    #: held-out scans).
    threshold: float
    max_range: float = LidarParams.max_range
    #: torch's CPU threads (None: ``optional.TORCH_THREADS``), fixed so that a scan gets
    #: the same probabilities on every machine.
    threads: int | None = None

    def __post_init__(self):
        if self.threads is not None:
            self.threads = check_threads(self.threads, "Conv1DDetector.threads")

    def probabilities(self, points) -> np.ndarray:
        torch = import_torch()
        feat, cell = range_image(points)
        with torch.no_grad(), torch_threads(self.threads):
            x = torch.from_numpy(feat).permute(1, 0, 2)  # (rings, C, L)
            p = torch.sigmoid(self.model(x)).numpy()
        out = np.zeros(len(cell), np.float32)
        ok = cell[:, 0] >= 0
        out[ok] = p[cell[ok, 0], cell[ok, 1]]
        return out

    def __call__(self, points) -> np.ndarray:
        P = np.asarray(points)
        prob = self.probabilities(P)
        rng = np.linalg.norm(np.nan_to_num(P[:, :3].astype(np.float64)), axis=1)
        return (prob >= self.threshold) & (rng <= self.max_range) & (P[:, 2] < 0)


def _training_arrays(scans, labels, rings: int, columns: slice):
    xs, ys, ms = [], [], []
    for pts, lab in zip(scans, labels, strict=True):
        feat, cell = range_image(pts)
        y = np.zeros(feat.shape[1:], np.float32)
        ok = cell[:, 0] >= 0
        ob = ok & (np.asarray(lab) >= 2)
        y[cell[ob, 0], cell[ob, 1]] = 1.0
        xs.append(feat.transpose(1, 0, 2)[:rings, :, columns])
        ys.append(y[:rings, columns])
        ms.append(feat[4][:rings, columns])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ms)


def train_conv1d(scans, labels, epochs: int = BaselineParams.conv1d_epochs,
                 lr: float = BaselineParams.conv1d_lr, seed: int = 0,
                 width: int = BaselineParams.conv1d_width,
                 val_fraction: float = BaselineParams.conv1d_val_fraction,
                 progress: bool = False, threads: int | None = None) -> Conv1DDetector:
    """Train the Conv-1D baseline on scans with per-point labels (CPU, under a minute).

    Parameters
    ----------
    scans : list of (N_i, 5) arrays, e.g. from :func:`smallobs_lite.synth.lidar_only_scans`
        (scenes that no evaluation split contains).
    labels : list of (N_i,) class labels (obstacle = label >= 2).
    epochs, lr, seed, width : training settings (Adam, torch seed, channels; defaults in
        :class:`~smallobs_lite.params.BaselineParams`).
    threads : torch's CPU threads (default ``optional.TORCH_THREADS``): fixed, so that a
        seed gives the same detector on every machine.
    val_fraction : the last share of the scans is held out to choose the decision
        threshold (best F1); the evaluation splits are never looked at.

    Notes
    -----
    Only the lower 8 rings (negative elevations: the ones that can reach the road) and the
    front half of each ring are used for training, which halves the cost twice; the
    network is fully convolutional, so it runs on whole rings afterwards. The loss is
    binary cross-entropy with the positive class weighted by the square root of the
    negative/positive ratio (obstacle cells are about 0.1 % of a scan).
    """
    import_torch()
    if len(scans) == 0 or len(scans) != len(labels):
        raise ValueError("train_conv1d: give as many label arrays as scans (at least one)")
    if threads is not None:
        threads = check_threads(threads, "train_conv1d: threads")
    with torch_threads(threads):
        return _train_conv1d(scans, labels, epochs, lr, seed, width, val_fraction, progress,
                             threads)


def _train_conv1d(scans, labels, epochs, lr, seed, width, val_fraction, progress, threads):
    torch = import_torch()
    torch.manual_seed(seed)
    n_val = int(round(len(scans) * val_fraction)) if len(scans) > 4 else 0
    front = slice(RANGE_IMAGE_COLUMNS // 4, 3 * RANGE_IMAGE_COLUMNS // 4)
    X, Y, M = (torch.from_numpy(a) for a in _training_arrays(
        scans[:len(scans) - n_val], labels[:len(scans) - n_val], 8, front))
    pos = float((Y * M).sum())
    neg = float(M.sum()) - pos
    pos_weight = torch.tensor(float(np.sqrt(neg / max(pos, 1.0))))
    model = RingConv1D.build(X.shape[1], width)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    it = range(epochs)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="Conv-1D", unit="epoch")
    for _ in it:
        perm = torch.randperm(X.shape[0], generator=gen)
        for b in range(0, X.shape[0], 64):
            sel = perm[b:b + 64]
            logits = model(X[sel])
            loss = torch.nn.functional.binary_cross_entropy_with_logits(
                logits, Y[sel], weight=M[sel], pos_weight=pos_weight, reduction="sum"
            ) / M[sel].sum().clamp(min=1)
            opt.zero_grad()
            loss.backward()
            opt.step()
    model.eval()
    threshold = 0.5
    if n_val:
        Xv, Yv, Mv = _training_arrays(scans[-n_val:], labels[-n_val:], 8, front)
        with torch.no_grad():
            pv = torch.sigmoid(model(torch.from_numpy(Xv))).numpy()
        ok = Mv > 0
        best = -1.0
        for th in np.linspace(0.05, 0.99, 48):
            pred = (pv >= th) & ok
            tp = float((pred & (Yv > 0)).sum())
            f1 = 2 * tp / max(pred.sum() + (Yv[ok] > 0).sum(), 1)
            if f1 > best:
                best, threshold = f1, float(th)
    return Conv1DDetector(model=model, threshold=threshold, threads=threads)
