"""Exercises of ``notebooks/06_training_a_4_channel_segmenter.ipynb``:
``widen_weight`` and ``class_weights``.
"""

from __future__ import annotations

import numpy as np

from .core import CheckResult, Exercise, check, register

__all__ = ["widen_weight", "class_weights", "check_widen_weight", "check_class_weights"]

# ----------------------------------------------------------------- reference solutions
# Plain numpy, written to be read: ``solution(name)`` prints them.


def widen_weight(w_rgb):
    """The first convolution's weight (out, 3, kh, kw) of an RGB network, widened to
    (out, 4, kh, kw) for RGB + confidence: the RGB filters kept, the new fourth input
    channel's weights zero, so that the widened network's output is unchanged."""
    w = np.asarray(w_rgb)
    return np.concatenate([w, np.zeros_like(w[:, :1])], axis=1)


def class_weights(pixel_counts, c=1.02):
    """The authors' class weights 1 / ln(c + p), p the pixel share of each class."""
    n = np.asarray(pixel_counts, dtype=np.float64)
    return 1.0 / np.log(c + n / n.sum())


# ----------------------------------------------------------------- checkers


def check_widen_weight(fn) -> CheckResult:
    """Check your ``widen_weight`` (exercise of
    notebooks/06_training_a_4_channel_segmenter.ipynb)."""
    return check("widen_weight", fn)


def check_class_weights(fn) -> CheckResult:
    """Check your ``class_weights`` (exercise of
    notebooks/06_training_a_4_channel_segmenter.ipynb)."""
    return check("class_weights", fn)


# ----------------------------------------------------------------- typical mistakes


def _mean_channel(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([w, w.mean(axis=1, keepdims=True)], axis=1)


def _new_channel_first(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([np.zeros_like(w[:, :1]), w], axis=1)


def _output_axis(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([w, np.zeros_like(w[:1])], axis=0)


def _kernel_axis(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([w, np.zeros_like(w[..., :1])], axis=-1)


def _copied_red(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([w, w[:, :1]], axis=1)


def _rescaled(w_rgb):
    w = np.asarray(w_rgb)
    return np.concatenate([w * 0.75, np.zeros_like(w[:, :1])], axis=1)


def _inverse_frequency(pixel_counts, c=1.02):
    n = np.asarray(pixel_counts, float)
    return n.sum() / n


def _log10(pixel_counts, c=1.02):
    n = np.asarray(pixel_counts, float)
    return 1.0 / np.log10(c + n / n.sum())


def _normalised(pixel_counts, c=1.02):
    w = class_weights(pixel_counts, c)
    return w / w.sum()


def _counts_not_shares(pixel_counts, c=1.02):
    return 1.0 / np.log(c + np.asarray(pixel_counts, float))


# ----------------------------------------------------------------- test cases


_RNG = np.random.default_rng(6)
#: first-layer weights of three shapes: 8 filters of 3 x 3, one 1 x 1, 4 filters of 5 x 3
_W_SMALL = _RNG.normal(size=(8, 3, 3, 3)).astype(np.float32)
_W_POINT = _RNG.normal(size=(1, 3, 1, 1))
_W_WIDE = _RNG.normal(size=(4, 3, 5, 3)).astype(np.float32)


# ----------------------------------------------------------------- registration


register(Exercise(
    "widen_weight", "06_training_a_4_channel_segmenter", "(w_rgb)",
    "w_rgb is the first convolution's weight of an RGB network, shape (out, 3, kh, kw) "
    "(output filters, input channels R, G, B, kernel rows, kernel columns). Return the "
    "weight of the same layer for 4 input channels (R, G, B, confidence), shape "
    "(out, 4, kh, kw), such that the widened network gives exactly the RGB network's "
    "output whatever the confidence map holds.",
    "The input channels are axis 1. Which weights for the new channel make its "
    "contribution to every output zero? np.concatenate along axis 1.",
    widen_weight,
    [("8 filters of 3 x 3", (_W_SMALL,)),
     ("one 1 x 1 filter (float64)", (_W_POINT,)),
     ("4 filters of 5 x 3 (a non-square kernel)", (_W_WIDE,))],
    [(_mean_channel, "the new channel copies the mean of the RGB filters: the confidence "
                     "map then changes the output from the first step; start it at zero"),
     (_new_channel_first, "the zeros come first: the RGB filters must keep channels 0-2 "
                          "(the input is R, G, B, confidence)"),
     (_output_axis, "the zeros were added along axis 0, as a new output filter: the input "
                    "channels are axis 1 (out, in, kh, kw), so the result is (out, 4, kh, kw)"),
     (_kernel_axis, "the zeros were added along the last axis, a kernel column: the input "
                    "channels are axis 1 (out, in, kh, kw)"),
     (_copied_red, "the new channel copies a colour filter: the map then changes the output "
                   "from the first step; start it at zero"),
     (_rescaled, "the RGB filters are rescaled: keep them as they are, the new channel "
                 "adds nothing at the start")]))

register(Exercise(
    "class_weights", "06_training_a_4_channel_segmenter", "(pixel_counts, c=1.02)",
    "pixel_counts holds the number of pixels of each class in the training set. Return the "
    "weights 1 / ln(c + p) where p is each class's share of all pixels.",
    "p = counts / counts.sum(); the weights are bounded by 1 / ln(c), about 50 for 1.02.",
    class_weights,
    [("an imbalanced set", (np.array([6.0e6, 3.0e6, 9.0e3]),)),
     ("a balanced set", (np.array([100.0, 100.0, 100.0]),)),
     ("another c", (np.array([5.0e5, 4.0e5, 1.0e5]), 1.1))],
    [(_inverse_frequency, "plain inverse frequency weights obstacles a thousand times: use "
                          "1 / ln(c + p)"),
     (_counts_not_shares, "p is the share of the pixels (counts / total), not the count"),
     (_log10, "ln is the natural logarithm (np.log), not log10"),
     (_normalised, "the weights are 1 / ln(c + p) as they are, not normalised to sum to 1")]))
