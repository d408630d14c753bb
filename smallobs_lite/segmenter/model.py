"""The compact 4-channel (RGB + confidence) segmentation network, in plain torch.

A small U-Net-style encoder-decoder: three 2x poolings, skip connections, 3 classes
(off-road, road, small obstacle), about 0.23 M parameters so that it trains on a laptop CPU
(the paper used DeepLabV3+ and HRNet, ~40-60 M parameters, on GPUs). It accepts 3 input
channels (RGB) or 4 (RGB + confidence map); :func:`widen_first_conv` turns a trained
3-channel model into a 4-channel one the way the paper adapted its pretrained networks.

Also here: the class weights, checkpoints (saved with their configuration, loaded with
``torch.load(..., weights_only=True)``) and one training step.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..params import TrainParams

__all__ = [
    "CompactSegmenter",
    "build_model",
    "model_from_config",
    "widen_first_conv",
    "class_weights",
    "train_step",
    "save_checkpoint",
    "load_checkpoint",
    "NUM_CLASSES",
]

NUM_CLASSES = 3


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(True),
    )


class CompactSegmenter(nn.Module):
    """U-Net-style segmenter for (B, in_channels, H, W) -> (B, 3, H, W) logits.

    Parameters
    ----------
    in_channels : 3 (RGB) or 4 (RGB + confidence map).
    widths : channels of the four resolution levels (``TrainParams.widths``).

    The package builds every network through :func:`model_from_config` (a checkpoint's
    configuration) or :func:`build_model` (a training's parameters).
    """

    def __init__(self, in_channels: int = 4, widths=TrainParams.widths):
        super().__init__()
        if in_channels not in (3, 4):
            raise ValueError(f"in_channels: expected 3 (RGB) or 4 (RGB + CM), got "
                             f"{in_channels}")
        w = tuple(int(v) for v in widths)
        self.config = {"in_channels": int(in_channels), "widths": list(w)}
        self.enc = nn.ModuleList([_block(in_channels, w[0]), _block(w[0], w[1]),
                                  _block(w[1], w[2]), _block(w[2], w[3])])
        self.dec = nn.ModuleList([_block(w[3] + w[2], w[2]), _block(w[2] + w[1], w[1]),
                                  _block(w[1] + w[0], w[0])])
        self.head = nn.Conv2d(w[0], NUM_CLASSES, 1)

    @property
    def first_conv(self) -> nn.Conv2d:
        return self.enc[0][0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, block in enumerate(self.enc):
            x = block(x)
            if i < len(self.enc) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2)
        for block, skip in zip(self.dec, reversed(skips), strict=True):
            # Upsample to the skip's own size: any input size works, not only multiples of 8.
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, skip], dim=1))
        return self.head(x)


def model_from_config(config: dict, source: str = "config") -> CompactSegmenter:
    """The network a configuration describes: ``{"in_channels": 3 or 4, "widths": [4
    ints]}`` (a model's ``config``, saved in every checkpoint; other keys are ignored).
    The one place the package builds a :class:`CompactSegmenter`; ``source`` names the
    configuration in errors (a checkpoint's path).

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """
    if not isinstance(config, dict):
        raise ValueError(f"{source}: expected a dict, got {type(config).__name__}")
    missing = [k for k in ("in_channels", "widths") if k not in config]
    if missing:
        raise ValueError(f"{source}: the network configuration lacks {missing}")
    widths = config["widths"]
    if not (isinstance(widths, (list, tuple)) and len(widths) == 4 and all(
            isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in widths)):
        raise ValueError(f"{source}: widths: expected 4 positive integers, got {widths!r}")
    if config["in_channels"] not in (3, 4) or isinstance(config["in_channels"], bool):
        raise ValueError(f"{source}: in_channels: expected 3 (RGB) or 4 (RGB + CM), got "
                         f"{config['in_channels']!r}")
    return CompactSegmenter(int(config["in_channels"]), tuple(widths))


def build_model(in_channels: int, params: TrainParams | None = None) -> CompactSegmenter:
    """A new network for ``in_channels`` inputs with the widths of ``params`` (a
    :class:`~smallobs_lite.params.TrainParams`; the recipe's by default), initialised
    from torch's current seed."""
    widths = (params if params is not None else TrainParams()).widths
    return model_from_config({"in_channels": in_channels, "widths": list(widths)},
                             "train (TrainParams.widths, in_channels)")


def widen_first_conv(model: CompactSegmenter, init: str = "zero") -> CompactSegmenter:
    """Turn a trained 3-channel model into a 4-channel one (RGB + confidence map).

    The first convolution's RGB filters are kept; the new channel's weights are initialised
    with zeros (``init="zero"``, the default: the widened network computes exactly what the
    3-channel one did, and training then learns how much to use the map) or with the mean of
    the RGB weights (``init="mean"``, the usual choice when adapting pretrained networks to
    extra channels). Returns a new model; the argument is not modified.
    """
    if model.config["in_channels"] != 3:
        raise ValueError(f"widen_first_conv: expected a 3-channel model, got "
                         f"{model.config['in_channels']} channels")
    if init not in ("zero", "mean"):
        raise ValueError(f"init: expected 'zero' or 'mean', got {init!r}")
    wide = model_from_config({**model.config, "in_channels": 4})
    state = {k: v.clone() for k, v in model.state_dict().items()}
    old = state["enc.0.0.weight"]  # (out, 3, 3, 3)
    extra = torch.zeros_like(old[:, :1]) if init == "zero" else old.mean(1, keepdim=True)
    state["enc.0.0.weight"] = torch.cat([old, extra], dim=1)
    wide.load_state_dict(state)
    return wide


def class_weights(pixel_counts, c: float = 1.02) -> torch.Tensor:
    """Class weights ``1 / ln(c + p)`` from per-class pixel counts (the authors' choice,
    after ENet). Plain inverse frequency would weight obstacles (~0.1 % of pixels) about a
    thousand times the road and make training unstable; this weighting is bounded by
    ``1 / ln(c)`` (about 50).
    """
    counts = np.asarray(pixel_counts, dtype=np.float64)
    if counts.shape != (NUM_CLASSES,) or np.any(counts < 0) or counts.sum() <= 0:
        raise ValueError(f"pixel_counts: expected {NUM_CLASSES} non-negative counts, got "
                         f"{pixel_counts}")
    p = counts / counts.sum()
    return torch.tensor(1.0 / np.log(c + p), dtype=torch.float32)


def train_step(model: nn.Module, optimizer, images: torch.Tensor, labels: torch.Tensor,
               weights: torch.Tensor | None = None, flip: bool = True,
               generator: torch.Generator | None = None) -> float:
    """One optimisation step with random horizontal flips; returns the loss.

    Parameters
    ----------
    images : (B, C, H, W) float in [0, 1]; labels : (B, H, W) int64 in {0, 1, 2}.
    weights : (3,) class weights for the cross-entropy.
    """
    model.train()
    if flip:
        mask = torch.rand(images.shape[0], generator=generator) < 0.5
        images = torch.where(mask[:, None, None, None], images.flip(-1), images)
        labels = torch.where(mask[:, None, None], labels.flip(-1), labels)
    logits = model(images)
    loss = F.cross_entropy(logits, labels, weight=weights)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def save_checkpoint(path, model: CompactSegmenter, extra: dict | None = None) -> Path:
    """Save weights and configuration (JSON-serialisable ``extra`` too) atomically."""
    import io

    from ..files import atomic_write_bytes

    path = Path(path)
    buf = io.BytesIO()
    torch.save({"state_dict": model.state_dict(),
                "config_json": json.dumps({**model.config, **(extra or {})})}, buf)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_checkpoint(path, in_channels: int | None = None) -> tuple[CompactSegmenter, dict]:
    """Load a checkpoint (``weights_only=True``); refuse one built for other inputs.

    Parameters
    ----------
    in_channels : when given, the checkpoint must have been trained with that many input
        channels (3 for ``rgb``, 4 for ``rgb+cm`` / ``rgb+cm+tp``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        config = json.loads(ckpt["config_json"])
    except Exception as exc:
        raise ValueError(f"{path}: not a smallobs_lite checkpoint ({exc})") from None
    if in_channels is not None and config.get("in_channels") != in_channels:
        raise ValueError(f"{path}: checkpoint has {config.get('in_channels')} input channels "
                         f"({config.get('input', 'unknown input')}), expected {in_channels}")
    model = model_from_config(config, str(path))
    model.load_state_dict(ckpt["state_dict"])
    return model, config
