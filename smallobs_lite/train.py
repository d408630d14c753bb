"""Training the compact segmenter, with model selection on the validation split only.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb`` (issue 7, in progress).
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch

from .metrics import SegmentationMetrics
from .model import CompactSegmenter, class_weights, train_step
from .segdata import SegmentationSet

__all__ = ["predict", "evaluate_set", "train_segmenter"]


def predict(model, x: np.ndarray, batch: int = 8, device: str = "cpu") -> np.ndarray:
    """Class predictions (N, h, w) uint8 for inputs (N, C, h, w)."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(x), batch):
            logits = model(torch.from_numpy(x[i:i + batch]).to(device))
            out.append(logits.argmax(1).to(torch.uint8).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0,) + x.shape[2:], np.uint8)


def evaluate_set(model, data: SegmentationSet, device: str = "cpu") -> dict:
    """The paper's metrics of ``model`` on a set (at the set's resolution)."""
    m = SegmentationMetrics()
    for p, y in zip(predict(model, data.x, device=device), data.y, strict=True):
        m.add(p, y)
    return m.result()


def train_segmenter(train: SegmentationSet, val: SegmentationSet, iters: int = 400,
                    batch: int = 6, lr: float = 2e-3, seed: int = 0, eval_every: int = 50,
                    widths=(16, 32, 64, 96), device: str | None = None,
                    progress: bool = False, init_model: CompactSegmenter | None = None):
    """Train from scratch (or from ``init_model``) and keep the iterate with the best
    validation IDR (ties: lower validation loss is not used; the earlier one wins).

    Returns (model, history) where history has "loss" per iteration and "val" entries
    ``(iteration, metrics dict)``. Deterministic for a seed on the CPU.
    """
    from .environment import torch_device

    if train.input != val.input:
        raise ValueError(f"train input {train.input!r} and val input {val.input!r} differ")
    if len(train) == 0 or len(val) == 0:
        raise ValueError("train_segmenter: empty training or validation set")
    device = device or torch_device()
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    model = copy.deepcopy(init_model) if init_model is not None else CompactSegmenter(
        train.x.shape[1], widths)
    model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    w = class_weights(np.bincount(train.y.ravel(), minlength=3)).to(device)
    X = torch.from_numpy(train.x)
    Y = torch.from_numpy(train.y)
    history = {"loss": [], "val": [], "seconds": 0.0}
    best = (-1.0, None, 0)
    t0 = time.perf_counter()
    it = range(1, iters + 1)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(it, desc=f"train {train.input}", unit="it")
        it = bar
    for i in it:
        idx = torch.randint(0, len(train), (min(batch, len(train)),), generator=gen)
        loss = train_step(model, opt, X[idx].to(device), Y[idx].to(device), w, generator=gen)
        history["loss"].append(loss)
        if i % eval_every == 0 or i == iters:
            r = evaluate_set(model, val, device)
            history["val"].append((i, r))
            idr = r["idr"] if np.isfinite(r["idr"]) else 0.0
            if idr > best[0]:
                best = (idr, copy.deepcopy(model.state_dict()), i)
            if bar is not None:
                bar.set_postfix(loss=f"{loss:.3f}", val_idr=f"{idr:.2f}")
    model.load_state_dict(best[1])
    history["best_iteration"] = best[2]
    history["seconds"] = time.perf_counter() - t0
    return model.cpu(), history
