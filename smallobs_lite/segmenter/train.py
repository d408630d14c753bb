"""Training the compact segmenter, with model selection on the validation split only.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch

from ..evaluation.segmentation import SegmentationMetrics
from ..params import TrainParams, resolve
from .inputs import SegmentationSet
from .model import CompactSegmenter, build_model, class_weights, train_step, widen_first_conv

__all__ = ["predict", "predict_logits", "evaluate_set", "validate_at_point",
           "score_full_resolution", "selection_score", "SELECTION", "train_segmenter",
           "CropSampler"]


SELECTION = TrainParams.__dataclass_fields__["select"].metadata["choices"]


def selection_score(metrics: dict, criterion: str = TrainParams.select) -> float:
    """The validation score that picks the kept iterate (NaN counts as 0).

    * ``"operating_point"`` (default): the validation IDR at the operating point chosen
      on the same validation frames (:func:`validate_at_point`, full resolution, within
      the false-component budget), as the test split is scored: ``metrics["idr"]`` there.
    * ``"idr_iou"``: the harmonic mean of IDR and the obstacle class's IoU at the arg-max
      (network resolution). IDR
      is the paper's headline; the IoU falls when obstacle is painted where there is none,
      so neither an all-obstacle prediction (IDR 1, IoU ~0.001) nor an all-road one (0, 0)
      can win.
    * ``"f1"``: the harmonic mean of IDR and 1 - iFDR. **Gameable**: iFDR counts predicted
      components, and one blob over the whole image is a single "true" component, so an
      all-obstacle prediction scores 1.0 (kept for comparison).
    * ``"idr"``: IDR alone; an all-obstacle prediction scores 1.0.

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """
    def num(v) -> float:
        v = float(v) if v is not None else float("nan")
        return v if np.isfinite(v) else 0.0

    if criterion not in SELECTION:
        raise ValueError(f"select: expected one of {SELECTION}, got {criterion!r}")
    idr = num(metrics.get("idr"))
    if criterion in ("idr", "operating_point"):
        return idr
    other = num((metrics.get("iou") or {}).get("obstacle")) if criterion == "idr_iou" else \
        1.0 - num(metrics.get("ifdr", 0.0))
    return 2 * idr * other / (idr + other) if idr + other > 0 else 0.0


class CropSampler:
    """Random training crops, uniform by default; a share of them (``obstacle_share``)
    may instead be centred on an obstacle pixel.

    Small obstacles cover about 0.1 % of the pixels, so uniform crops rarely contain one;
    ``obstacle_share`` > 0 centres that share of the crops on a random obstacle pixel of
    its image (when it has any), the usual class-balanced sampling. The recipe's default
    is 0 (``TrainParams.obstacle_share``: uniform crops). Crops are 3-4x cheaper than
    whole frames, and the fully convolutional network runs on whole frames afterwards.

    Parameters
    ----------
    y : (N, h, w) labels; size : (crop_h, crop_w) or None for whole frames.
    seed : seed of the crops' draw; obstacle_share : in [0, 1].
    """

    def __init__(self, y: np.ndarray, size, seed: int = 0,
                 obstacle_share: float = TrainParams.obstacle_share):
        self.h, self.w = y.shape[1:]
        if size is None:
            size = (self.h, self.w)
        self.ch, self.cw = min(int(size[0]), self.h), min(int(size[1]), self.w)
        if self.ch < 8 or self.cw < 8:
            raise ValueError(f"crop: expected at least 8x8 pixels, got {size}")
        self.rng = np.random.default_rng(seed)
        self.share = obstacle_share
        self.obstacles = [np.argwhere(lab == 2) for lab in y]

    def __call__(self, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image indices (B,) and crop corners (B,) rows, (B,) columns."""
        idx = self.rng.integers(0, len(self.obstacles), batch)
        r0 = self.rng.integers(0, self.h - self.ch + 1, batch)
        c0 = self.rng.integers(0, self.w - self.cw + 1, batch)
        for b, i in enumerate(idx):
            ob = self.obstacles[i]
            if len(ob) and self.rng.random() < self.share:
                r, c = ob[self.rng.integers(len(ob))]
                r0[b] = np.clip(r - self.ch // 2, 0, self.h - self.ch)
                c0[b] = np.clip(c - self.cw // 2, 0, self.w - self.cw)
        return idx, r0, c0

    def take(self, x: np.ndarray, y: np.ndarray, batch: int):
        idx, r0, c0 = self(batch)
        xs = np.stack([x[i, :, r:r + self.ch, c:c + self.cw] for i, r, c in zip(idx, r0, c0,
                                                                              strict=True)])
        ys = np.stack([y[i, r:r + self.ch, c:c + self.cw] for i, r, c in zip(idx, r0, c0,
                                                                           strict=True)])
        return torch.from_numpy(xs), torch.from_numpy(ys)


def predict(model, x: np.ndarray, batch: int = 1, device: str = "cpu",
            threads: int | None = None, point=None,
            size: tuple[int, int] | None = None) -> np.ndarray:
    """Class predictions for inputs (N, C, h, w).

    Without ``point``: the arg-max of the logits, (N, h, w) uint8 at the network's
    resolution. With ``point`` (an :class:`~smallobs_lite.evaluation.operating.OperatingPoint`,
    e.g. ``runs.operating_point(cfg)`` of a checkpoint): (N, H, W) uint8 classes decided at
    full resolution ``size`` (H, W) [px] at that threshold and minimum component size, as
    ``evaluate`` and ``frame`` decide them.

    One frame at a time by default: single frames run faster than batches of 8 on a 2-core
    machine (``python -m smallobs_lite bench segmenter``). ``threads``: torch's CPU threads
    (default :data:`smallobs_lite.optional.SEGMENTER_THREADS`, every core this process may
    use). The logits depend on the count in their last bits (1 and 2 threads: 2e-8
    apart), so a class can flip where a probability sits on the threshold; ``evaluate``
    and ``frame`` predict with the count the checkpoint was trained with.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``."""
    if point is not None:
        from ..evaluation.operating import classes_of

        if size is None or len(size) != 2 or min(int(v) for v in size) < 1:
            raise ValueError(f"predict: point= decides classes at full resolution; give "
                             f"size=(H, W) in pixels (got size={size!r})")
        out = [classes_of(z, size, point) for zb in _forward(model, x, batch, device, threads)
               for z in zb.numpy()]
        return np.stack(out) if out else np.zeros((0,) + tuple(int(v) for v in size), np.uint8)
    out = [z.argmax(1).to(torch.uint8).numpy()
           for z in _forward(model, x, batch, device, threads)]
    return np.concatenate(out) if out else np.zeros((0,) + x.shape[2:], np.uint8)


def _forward(model, x: np.ndarray, batch: int, device: str, threads: int | None):
    """The model's logits on ``x``, ``batch`` frames at a time, as CPU tensors. On the CPU
    the network runs in the channels-last memory format (a copy: the model passed is left
    as it is), which oneDNN's convolutions take about 1.4x faster for inference."""
    from ..optional import SEGMENTER_THREADS, torch_threads

    threads = SEGMENTER_THREADS if threads is None else threads
    net = model
    if str(device) == "cpu":
        net = copy.deepcopy(model).to(memory_format=torch.channels_last)
    net.eval()
    with torch.no_grad(), torch_threads(threads):
        for i in range(0, len(x), batch):
            xb = torch.from_numpy(x[i:i + batch]).to(device)
            if str(device) == "cpu":
                xb = xb.contiguous(memory_format=torch.channels_last)
            yield net(xb).float().cpu()


def predict_logits(model, x: np.ndarray, batch: int = 1, device: str = "cpu",
                   threads: int | None = None) -> np.ndarray:
    """The network's (N, 3, h, w) float32 logits for inputs (N, C, h, w); ``batch`` and
    ``threads`` as in :func:`predict`. The operating point decides classes from them at
    full resolution (:mod:`smallobs_lite.evaluation.operating`)."""
    out = [np.ascontiguousarray(z.numpy()) for z in _forward(model, x, batch, device, threads)]
    return np.concatenate(out) if out else np.zeros((0, 3) + x.shape[2:], np.float32)


def validate_at_point(model, data: SegmentationSet, device: str = "cpu",
                      threads: int | None = None, budget: float = TrainParams.budget,
                      logits: np.ndarray | None = None) -> dict:
    """Choose the operating point on a (validation) set and score the set there.

    The set needs its full-resolution labels (``build_set(..., full_labels=True)``); the
    instances its ``instance_select`` marks are those that count. Returns the metrics of
    :meth:`~smallobs_lite.evaluation.operating.PointScore.result` (without the per-instance
    records) with the point under ``"operating_point"``.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..evaluation.operating import SELECT_THRESHOLDS, PointScore

    if data.labels is None:
        raise ValueError("validate_at_point: the set has no full-resolution labels (build "
                         "it with build_set(..., full_labels=True))")
    z = predict_logits(model, data.x, device=device, threads=threads) if logits is None \
        else logits
    sel = data.instance_select
    keep = None
    sweep = PointScore(thresholds=SELECT_THRESHOLDS)
    sweep.add_frames(z, data.labels, None if sel is None else
                     [[{"counted": bool(v)} for v in s] for s in sel])
    if sel is not None:
        def keep(m):
            return m["counted"]
    point = sweep.choose(budget, keep)
    out = sweep.at_point(point, z, data.labels).result(keep)
    out.pop("records")
    return out


def evaluate_set(model, data: SegmentationSet, device: str = "cpu",
                 threads: int | None = None) -> dict:
    """The paper's metrics of ``model`` on a set (at the set's resolution); ``threads`` as
    in :func:`predict`."""
    m = SegmentationMetrics()
    for p, y in zip(predict(model, data.x, device=device, threads=threads), data.y,
                    strict=True):
        m.add(p, y)
    return m.result()


def score_full_resolution(preds, frames, truth: dict, on_frame=None) -> dict:
    """The paper's metrics of low-resolution predictions against full-resolution labels.

    Parameters
    ----------
    preds : (N, h, w) class predictions; frames : their N ``(sequence name, frame)`` keys.
    truth : ``{key: (label (H, W), instance_distance or None[, covered (H, W) bool or None[,
        instance_key or None]])}`` (see :meth:`SegmentationMetrics.add`); frames without an
        entry are not scored.
    on_frame : optional ``f(key, upsampled prediction)`` (e.g. to save it).

    Predictions are upsampled to the label's size with nearest-neighbour interpolation.
    """
    import cv2

    m = SegmentationMetrics()
    for key, p in zip(frames, preds, strict=True):
        if key not in truth:
            continue
        label, dist, covered, inst_key = (tuple(truth[key]) + (None, None))[:4]
        full = cv2.resize(p, (label.shape[1], label.shape[0]), interpolation=cv2.INTER_NEAREST)
        m.add(full, label, instance_distance=dist, covered=covered, instance_key=inst_key)
        if on_frame is not None:
            on_frame(key, full)
    out = m.result()
    # Per ground-truth instance, in scoring order: what paired comparisons need.
    out["instance_detected"] = [int(r[4]) for r in m.records]
    out["instance_records"] = [{"key": None if r[1] is None else list(r[1]),
                                "distance": r[2], "covered": r[3]} for r in m.records]
    return out


def train_segmenter(train: SegmentationSet, val: SegmentationSet,
                    params: TrainParams | None = None, *, seed: int = 0,
                    device: str | None = None, progress: bool = False,
                    init_model: CompactSegmenter | None = None, on_eval=None,
                    **overrides):
    """Train from scratch (or from ``init_model``) and keep the iterate with the best
    validation score (:func:`selection_score`; ties: the earlier one wins).

    Parameters
    ----------
    train, val : :class:`~smallobs_lite.segmenter.inputs.SegmentationSet` of one input kind.
    params : :class:`~smallobs_lite.params.TrainParams` — ``iters``, ``batch``, ``lr``
        (Adam steps, crops per step, learning rate), ``crop`` (training crops,
        :class:`CropSampler`, or None for whole frames), ``select`` (the validation
        criterion, :data:`SELECTION`; the default scores each iterate at the operating
        point chosen on validation within ``budget`` false components per frame, which
        needs ``val`` built with ``full_labels=True``), ``obstacle_share``, ``weighting``
        ("log": the authors' 1 / ln(1.02 + p) class weights, or "none"), ``schedule``
        ("cosine", from ``lr`` down to 0 at ``iters``, so short runs end on a settled
        network; or "constant"), ``warmup``, ``ema`` (validate and keep an average of the
        weights), ``map_dropout`` (crops trained without the map), ``eval_every`` and
        ``select_after`` (validated every ``eval_every`` steps from that share of the
        schedule on, and at the last step),
        ``widths``, ``threads`` (torch's CPU threads, by default every core this process
        may use: the same seed and the same count give the same network); ``**overrides``
        change fields
        (``train_segmenter(tr, va, iters=30)``).
    seed : torch and crop-sampler seed; device : "cpu", "cuda" or None (auto).
    init_model : start from this network (copied) instead of a new one.
    on_eval : optional ``f(iteration, model, val_metrics)`` called at each validation.

    Returns (model, history) where history has "loss" per iteration, "val" entries
    ``(iteration, metrics dict)``, "best_iteration", "operating_point" (the kept
    iterate's, as a dict; None with the arg-max criteria) and "params" (with the thread
    count used). Deterministic on the CPU for a seed and a thread count, under any load.
    """
    from ..optional import torch_threads

    p = resolve(TrainParams, params, overrides)
    with torch_threads(p.threads):
        return _train(train, val, p, seed, device, progress, init_model, on_eval)


def _start_model(in_channels: int, p: TrainParams, init_model):
    """The network training starts from (built after the seed is set)."""
    if init_model is not None:
        return copy.deepcopy(init_model)
    if in_channels == 4 and p.paired_init:
        # The same start as the RGB network of this seed, with the map's weights at 0:
        # rows of a table differ only by what the map adds (paired comparison).
        return widen_first_conv(build_model(3, p), "zero")
    return build_model(in_channels, p)


def _rate(i: int, p: TrainParams) -> float:
    """The learning rate of iteration ``i`` (from 1): cosine or constant, after a linear
    warm-up."""
    rate = 0.5 * p.lr * (1.0 + np.cos(np.pi * (i - 1) / p.iters)) if p.schedule == "cosine" \
        else p.lr
    if i <= p.warmup:
        rate *= i / p.warmup
    return rate


def _train(train, val, p: TrainParams, seed, device, progress, init_model, on_eval):
    from ..optional import torch_device

    iters, batch, lr, crop = p.iters, p.batch, p.lr, p.crop
    if train.input != val.input:
        raise ValueError(f"train input {train.input!r} and val input {val.input!r} differ")
    if len(train) == 0 or len(val) == 0:
        raise ValueError("train_segmenter: empty training or validation set")
    device = device or torch_device()
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    model = _start_model(train.x.shape[1], p, init_model).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    w = class_weights(np.bincount(train.y.ravel(), minlength=3)).to(device) \
        if p.weighting == "log" else None
    sampler = CropSampler(train.y, crop, seed=seed, obstacle_share=p.obstacle_share)
    if p.select == "operating_point" and val.labels is None:
        raise ValueError("train_segmenter: select='operating_point' scores the validation "
                         "split at full resolution: build it with build_set(..., "
                         "full_labels=True)")
    drop_rng = np.random.default_rng([seed, 7])  # the map dropout's own stream
    ema = copy.deepcopy(model) if p.ema > 0 else None
    history = {"loss": [], "val": [], "seconds": 0.0}
    best = (-1.0, None, 0, None)
    t0 = time.perf_counter()
    it = range(1, iters + 1)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(it, desc=f"train {train.input}", unit="it")
        it = bar
    for i in it:
        for g in opt.param_groups:
            g["lr"] = _rate(i, p)
        xb, yb = sampler.take(train.x, train.y, batch)
        if p.map_dropout and xb.shape[1] == 4:
            # Modality dropout: some crops train without the map, so that the image path
            # keeps working where the map is empty.
            drop = torch.from_numpy(drop_rng.random(len(xb)) < p.map_dropout)
            xb[drop, 3] = 0.0
        loss = train_step(model, opt, xb.to(device), yb.to(device), w, generator=gen)
        if ema is not None:
            _ema_update(ema, model, p.ema)
        history["loss"].append(loss)
        # Validated (and eligible) only once the schedule has settled: earlier iterates
        # swing from one check to the next, and keeping the luckiest is a lottery.
        if (i % p.eval_every == 0 and i >= p.select_after * iters) or i == iters:
            net = ema if ema is not None else model
            if p.select == "operating_point":
                r = validate_at_point(net, val, device, threads=p.threads, budget=p.budget)
            else:
                r = evaluate_set(net, val, device, threads=p.threads)
            history["val"].append((i, r))
            if on_eval is not None:
                on_eval(i, net, r)
            score = selection_score(r, p.select)
            if score > best[0]:
                best = (score, copy.deepcopy(net.state_dict()), i, r.get("operating_point"))
            if bar is not None:
                bar.set_postfix(loss=f"{loss:.3f}", val_idr=f"{r['idr']:.2f}",
                                val_ifdr=f"{r['ifdr']:.2f}")
    model.load_state_dict(best[1])
    history["best_iteration"] = best[2]
    history["operating_point"] = best[3]
    history["select"] = p.select
    history["params"] = p.to_dict()
    history["seconds"] = time.perf_counter() - t0
    return model.cpu(), history


def _ema_update(ema: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    """ema <- decay * ema + (1 - decay) * model, for every float weight and statistic."""
    with torch.no_grad():
        for a, b in zip(ema.state_dict().values(), model.state_dict().values(),
                        strict=True):
            if a.dtype.is_floating_point:
                a.mul_(decay).add_(b, alpha=1.0 - decay)
            else:
                a.copy_(b)
