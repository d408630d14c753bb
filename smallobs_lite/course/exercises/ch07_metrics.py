"""Exercise of ``notebooks/07_evaluation_and_ablations.ipynb``:
``instance_detection_rate``, the paper's headline metric, after the chapter defines it.
"""

from __future__ import annotations

import numpy as np

from .core import CheckResult, Exercise, check, register

__all__ = ["instance_detection_rate", "check_instance_detection_rate"]

# ----------------------------------------------------------------- reference solution
# Plain numpy, written to be read: ``solution(name)`` prints it.


def instance_detection_rate(pred, label, min_overlap=0.2):
    """Detected share of the obstacle instances (4-connected components of label == 2)
    of one frame: an instance is detected when ≥ min_overlap of its pixels are predicted
    obstacle (pred == 2). NaN when the frame has no instance."""
    from scipy.ndimage import label as components

    ids, n = components(np.asarray(label) == 2, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    if n == 0:
        return float("nan")
    hit = np.asarray(pred) == 2
    detected = sum((hit[ids == i].mean() >= min_overlap) for i in range(1, n + 1))
    return detected / n


# ----------------------------------------------------------------- checker


def check_instance_detection_rate(fn) -> CheckResult:
    """Check your ``instance_detection_rate`` (exercise of
    notebooks/07_evaluation_and_ablations.ipynb)."""
    return check("instance_detection_rate", fn)


# ----------------------------------------------------------------- typical mistakes


def _pixel_rate(pred, label, min_overlap=0.2):
    gt = np.asarray(label) == 2
    if not gt.any():
        return float("nan")
    return float((np.asarray(pred)[gt] == 2).mean())


def _any_overlap(pred, label, min_overlap=0.2):
    return instance_detection_rate(pred, label, min_overlap=1e-9)


def _paper_reading(pred, label, min_overlap=0.2):
    """The paper's wording: detected when more than min_overlap of the pixels of a
    *predicted* obstacle component lie on the instance."""
    from scipy.ndimage import label as components

    four = [[0, 1, 0], [1, 1, 1], [0, 1, 0]]
    ids, n = components(np.asarray(label) == 2, structure=four)
    if n == 0:
        return float("nan")
    comp, m = components(np.asarray(pred) == 2, structure=four)
    detected = 0
    for i in range(1, n + 1):
        on = comp[(ids == i) & (comp > 0)]
        detected += any((on == c).sum() / (comp == c).sum() > min_overlap
                        for c in np.unique(on))
    return detected / n


def _strict_overlap(pred, label, min_overlap=0.2):
    from scipy.ndimage import label as components

    ids, n = components(np.asarray(label) == 2, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    if n == 0:
        return float("nan")
    hit = np.asarray(pred) == 2
    return sum((hit[ids == i].mean() > min_overlap) for i in range(1, n + 1)) / n


def _eight_connected(pred, label, min_overlap=0.2):
    from scipy.ndimage import label as components

    ids, n = components(np.asarray(label) == 2, structure=np.ones((3, 3)))
    if n == 0:
        return float("nan")
    hit = np.asarray(pred) == 2
    return sum((hit[ids == i].mean() >= min_overlap) for i in range(1, n + 1)) / n


# ----------------------------------------------------------------- test cases


_LABEL = np.ones((30, 40), np.uint8)
_LABEL[:8] = 0
_LABEL[10:14, 5:9] = 2       # instance A: 16 px
_LABEL[20:22, 30:35] = 2     # instance B: 10 px
_LABEL[25:30, 15:20] = 2     # instance C: 25 px
_PRED = np.ones_like(_LABEL)
_PRED[10:12, 5:9] = 2        # A: 8/16 -> detected
_PRED[20, 30] = 2            # B: 1/10 -> missed
_PRED[0:3, 0:3] = 2          # a false positive
_PRED[25:27, 15:17] = 2      # C: 4/25 = 16 % -> missed

#: Instances on the boundary: 4/20 and 2/10 pixels predicted are exactly 20 % (4/20 and
#: 0.2 * 20 round to 0.2 and 4.0, so ratio and count forms agree), 1/10 is below.
_LABEL_EDGE = np.ones((20, 30), np.uint8)
_LABEL_EDGE[2:4, 2:12] = 2       # instance D: 20 px
_LABEL_EDGE[8:10, 20:25] = 2     # instance E: 10 px
_LABEL_EDGE[15:17, 5:10] = 2     # instance F: 10 px
_PRED_EDGE = np.ones_like(_LABEL_EDGE)
_PRED_EDGE[2:4, 2:4] = 2         # D: 4/20 = 20 % -> detected
_PRED_EDGE[8:10, 20] = 2         # E: 2/10 = 20 % -> detected
_PRED_EDGE[15, 5] = 2            # F: 1/10 -> missed

#: A small obstacle wholly inside a large predicted blob: every pixel of the instance is
#: predicted (detected), but only 9 of the blob's 100 pixels lie on it.
_LABEL_BLOB = np.ones((20, 20), np.uint8)
_LABEL_BLOB[8:11, 8:11] = 2      # instance I: 9 px
_PRED_BLOB = np.ones_like(_LABEL_BLOB)
_PRED_BLOB[5:15, 5:15] = 2       # a 100 px blob over it

#: Two obstacles touching only at a corner: two 4-connected instances (one 8-connected).
_LABEL_DIAG = np.ones((12, 12), np.uint8)
_LABEL_DIAG[2:4, 2:4] = 2        # G: 4 px
_LABEL_DIAG[4:6, 4:6] = 2        # H: 4 px, diagonal to G
_PRED_DIAG = np.ones_like(_LABEL_DIAG)
_PRED_DIAG[2:4, 2:4] = 2         # G found, H not: 1 of 2 (8-connected: 1 of 1)


# ----------------------------------------------------------------- registration


register(Exercise(
    "instance_detection_rate", "07_evaluation_and_ablations",
    "(pred, label, min_overlap=0.2)",
    "pred and label are (H, W) class images (2 = small obstacle). The obstacle instances "
    "are the 4-connected components of label == 2; one is detected when at least "
    "min_overlap of its pixels are predicted 2. Return detected / instances (NaN without "
    "instances).",
    "scipy.ndimage.label(mask, structure=[[0,1,0],[1,1,1],[0,1,0]]) gives the instances; "
    "count each one's predicted share separately.",
    instance_detection_rate,
    [("three instances, one detected", (_PRED, _LABEL)),
     ("a stricter overlap", (_PRED, _LABEL, 0.6)),
     ("a perfect prediction", (_LABEL, _LABEL)),
     ("a frame without obstacles", (_PRED, np.ones_like(_LABEL))),
     ("instances with exactly min_overlap predicted (the boundary counts)",
      (_PRED_EDGE, _LABEL_EDGE)),
     ("two obstacles touching at a corner", (_PRED_DIAG, _LABEL_DIAG)),
     ("a small obstacle inside a large predicted blob", (_PRED_BLOB, _LABEL_BLOB))],
    [(_pixel_rate, "that is the pixel detection rate (PDR) of the frame: count instances"),
     (_paper_reading, "that is the paper's own wording (Sec. V-A: detected when more than "
                      "20 % of the pixels of a *predicted* obstacle overlap the instance), "
                      "a fair reading of it; this exercise asks for the course's reading, "
                      "as the authors' evaluation code: at least min_overlap of the "
                      "*instance's* pixels predicted (see 'Which 20 %?' in this chapter: a "
                      "blob much larger than the obstacle still detects it, one pixel does "
                      "not)"),
     (_any_overlap, "an instance needs at least min_overlap of its pixels predicted, not one "
                    "pixel"),
     (_strict_overlap, "uses > where the rule is >= (the boundary case counts)"),
     (_eight_connected, "instances are 4-connected components (structure [[0,1,0],[1,1,1],"
                        "[0,1,0]]): two obstacles touching only at a corner are two")]))
