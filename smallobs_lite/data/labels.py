"""Label images: the three classes and the obstacle instances the metrics count.

Label values: 0 off-road, 1 road, 2-9 small-obstacle kinds (merged into class 2).
Instances are the connected components (4-connectivity, as the authors' code) of the
obstacle mask.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["to_three_classes", "obstacle_instances", "CLASS_COLOURS"]

#: RGB colours (0..1) of the three classes 0 off-road (grey), 1 road (purple), 2 small
#: obstacle (yellow): the one scheme the course's figures and the ``frame`` report's
#: ``segmentation.png`` draw with.
CLASS_COLOURS = ((0.35, 0.35, 0.35), (0.50, 0.30, 0.65), (1.00, 0.85, 0.10))


_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])


def to_three_classes(label: np.ndarray, source: str = "label") -> np.ndarray:
    """Merge label values 2-9 into 2; raise ``ValueError`` for values above 9."""
    lab = np.asarray(label)
    if lab.size and int(lab.max()) > 9:
        raise ValueError(f"{source}: label values must be 0-9, found {int(lab.max())}")
    return np.minimum(lab, 2).astype(np.uint8)


def obstacle_instances(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected components (4-connectivity) of a boolean mask: (ids image, count)."""
    from scipy.ndimage import label as cc_label

    ids, n = cc_label(np.asarray(mask, dtype=bool), structure=_FOUR)
    return ids, int(n)
