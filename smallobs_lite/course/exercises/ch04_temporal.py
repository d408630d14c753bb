"""Exercises of ``notebooks/04_temporal_matching.ipynb``: ``ncc`` and ``accept_match``."""

from __future__ import annotations

import numpy as np

from .core import CheckResult, Exercise, check, register

__all__ = ["ncc", "accept_match",
           "check_ncc", "check_accept_match"]

# ----------------------------------------------------------------- reference solutions
# Plain numpy, written to be read: ``solution(name)`` prints them.


def ncc(patch, template):
    """Zero-mean normalised cross-correlation of two equal-size patches, in [-1, 1];
    NaN when either is flat (no texture to match). A colour patch (h, w, 3) has one mean
    per channel, as OpenCV's TM_CCOEFF_NORMED."""
    a = np.asarray(patch, dtype=np.float64)
    b = np.asarray(template, dtype=np.float64)
    a = a - a.mean(axis=(0, 1))
    b = b - b.mean(axis=(0, 1))
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 1e-12 else float("nan")


def accept_match(scores, threshold=0.9):
    """(row, col) of the best finite score when it reaches ``threshold``, else None."""
    s = np.asarray(scores, dtype=np.float64)
    if not np.isfinite(s).any():
        return None
    best = np.nanargmax(np.where(np.isfinite(s), s, np.nan))
    r, c = np.unravel_index(best, s.shape)
    return (int(r), int(c)) if s[r, c] >= threshold else None


# ----------------------------------------------------------------- checkers


def check_ncc(fn) -> CheckResult:
    """Check your ``ncc`` (exercise of notebooks/04_temporal_matching.ipynb)."""
    return check("ncc", fn)


def check_accept_match(fn) -> CheckResult:
    """Check your ``accept_match`` (exercise of notebooks/04_temporal_matching.ipynb)."""
    return check("accept_match", fn)


# ----------------------------------------------------------------- typical mistakes


def _no_mean(patch, template):
    a = np.asarray(patch, float).ravel()
    b = np.asarray(template, float).ravel()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 1e-12 else float("nan")


def _one_mean(patch, template):
    a = np.asarray(patch, float).ravel()
    b = np.asarray(template, float).ravel()
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 1e-12 else float("nan")


def _flat_is_zero(patch, template):
    s = ncc(patch, template)
    return 0.0 if np.isnan(s) else s


def _strict_accept(scores, threshold=0.9):
    s = np.asarray(scores, float)
    if not np.isfinite(s).any():
        return None
    r, c = np.unravel_index(np.nanargmax(np.where(np.isfinite(s), s, np.nan)), s.shape)
    return (int(r), int(c)) if s[r, c] > threshold else None


def _argmax_with_nan(scores, threshold=0.9):
    s = np.asarray(scores, float)
    r, c = np.unravel_index(np.argmax(s), s.shape)
    return (int(r), int(c)) if s[r, c] >= threshold else None


def _accept_below(scores, threshold=0.9):
    s = np.asarray(scores, float)
    if not np.isfinite(s).any():
        return None
    r, c = np.unravel_index(np.nanargmax(np.where(np.isfinite(s), s, np.nan)), s.shape)
    return (int(r), int(c))


def _xy_order(scores, threshold=0.9):
    m = accept_match(scores, threshold)
    return None if m is None else (m[1], m[0])


# ----------------------------------------------------------------- test cases


# One seeded generator, drawn in this order: the patch, the scores, then the unrelated
# patch of the ncc cases.
_rng = np.random.default_rng(7)
_PATCH = _rng.uniform(0, 255, (9, 9))
_SCORES = _rng.uniform(-0.2, 0.6, (7, 9))
_SCORES[2, 6] = 0.97
_SCORES[5, 1] = np.nan
_UNRELATED = _rng.uniform(0, 255, (9, 9))
# A colour patch and the same patch under a colour cast (each channel its own offset).
_COLOUR = _rng.uniform(0, 200, (9, 9, 3))
_CAST = _COLOUR + np.array([10.0, 60.0, -5.0])


# ----------------------------------------------------------------- registration


register(Exercise(
    "ncc", "04_temporal_matching", "(patch, template)",
    "Return the zero-mean normalised cross-correlation of two equal-size patches, a float "
    "in [-1, 1]; return NaN when either patch is flat (no texture: the score is undefined). "
    "Patches are grey (h, w) or colour (h, w, 3); a colour patch has one mean per channel, "
    "as OpenCV's TM_CCOEFF_NORMED.",
    "Subtract each patch's mean (per channel: .mean(axis=(0, 1))), then divide the sum of "
    "products by the product of the two norms; check the norms before dividing.",
    ncc,
    [("a patch and itself", (_PATCH, _PATCH)),
     ("a brighter, higher-contrast copy", (_PATCH, 2.0 * _PATCH + 40.0)),
     ("an inverted copy", (_PATCH, 255.0 - _PATCH)),
     ("a flat template", (_PATCH, np.full((9, 9), 80.0))),
     ("two unrelated patches", (_PATCH, _UNRELATED)),
     ("a colour patch under a colour cast (one offset per channel)", (_COLOUR, _CAST)),
     ("two unrelated colour patches", (_COLOUR, _CAST[::-1, :, ::-1]))],
    [(_no_mean, "the means are not subtracted: a brighter copy does not score 1"),
     (_one_mean, "a colour patch has one mean per channel (as OpenCV's TM_CCOEFF_NORMED), "
                 "not one for all three: a colour cast must not lower the score"),
     (_flat_is_zero, "a flat patch gives NaN (undefined), not 0: otherwise it can pass as a "
                     "weak match")]))

register(Exercise(
    "accept_match", "04_temporal_matching", "(scores, threshold=0.9)",
    "scores is a 2-D array of template-matching scores (NaN where undefined). Return "
    "(row, col) of the best finite score if it reaches threshold, else None.",
    "np.argmax would pick a NaN: mask them first (np.nanargmax), then turn the flat index "
    "into (row, col) with np.unravel_index.",
    accept_match,
    [("a clear peak", (_SCORES, 0.9)),
     ("no score above the threshold", (_SCORES, 0.99)),
     ("all scores NaN", (np.full((3, 3), np.nan), 0.5)),
     ("a NaN next to a peak", (np.array([[np.nan, 0.2], [0.95, 0.1]]), 0.9)),
     ("a best score exactly at the threshold (it is reached)",
      (np.array([[0.1, 0.9], [0.3, 0.2]]), 0.9))],
    [(_accept_below, "a best score below the threshold must be refused (return None)"),
     (_xy_order, "return (row, col), not (x, y)"),
     (_strict_accept, "uses > where the rule is >=: a score equal to the threshold reaches "
                      "it"),
     (_argmax_with_nan, "np.argmax picks a NaN when there is one (NaN compares as the "
                        "largest): mask the NaNs first, e.g. with np.nanargmax")]))
