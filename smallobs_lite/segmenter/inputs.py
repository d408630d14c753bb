"""Network inputs for the segmenter: RGB, RGB + confidence map, RGB + temporally propagated
confidence map — all built by the project's own label-free LiDAR stage.

The labels only become the training targets (and, for evaluation, the scores): no
ground-truth road mask or obstacle mask ever enters an input (the authors' scripts leaked
them into their confidence maps).

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data.labels import to_three_classes
from ..maps.confidence import downscale_max
from ..maps.temporal import PROPAGATORS
from ..params import MethodParams, TrainParams

__all__ = ["INPUTS", "SegmentationSet", "build_set", "frame_input", "downscale_max"]

#: The input configurations of the paper's Table 1.
INPUTS = ("rgb", "rgb+cm", "rgb+cm+tp")


@dataclass
class SegmentationSet:
    """Inputs and targets of a split at training resolution.

    Attributes
    ----------
    x : (N, C, h, w) float32 in [0, 1] (C = 3 for rgb, 4 otherwise).
    y : (N, h, w) int64 in {0, 1, 2}.
    frames : list of (sequence name, frame number).
    input : the configuration (one of :data:`INPUTS`).
    params : the :class:`~smallobs_lite.params.MethodParams` that built the maps.
    detector : the LiDAR detector of the maps: "geometric" (the paper's), or the ``name``
        of the detector given to :func:`build_set` ("custom" when it has none).
    """

    x: np.ndarray
    y: np.ndarray
    frames: list
    input: str
    params: MethodParams | None = None  # what built the maps (None for rgb)
    detector: str = "geometric"
    #: (H, W) uint8 3-class labels at full resolution, one per frame (``build_set(...,
    #: full_labels=True)``): the validation split is scored at the operating point as
    #: the test split is, against these.
    labels: list | None = None
    #: Per frame, (n,) bool over the label's obstacle instances (4-connected components,
    #: in scipy's order): those that count in IDR (e.g. within the LiDAR's range); None:
    #: all of them.
    instance_select: list | None = None

    def __len__(self) -> int:
        return int(self.x.shape[0])


def network_input(image: np.ndarray, cm: np.ndarray | None, factor: int) -> np.ndarray:
    """(C, h, w) float32: RGB area-downscaled to [0, 1], plus the max-downscaled map."""
    import cv2

    H, W = image.shape[:2]
    img = cv2.resize(image, (W // factor, H // factor), interpolation=cv2.INTER_AREA)
    chans = [img.astype(np.float32).transpose(2, 0, 1) / 255]
    if cm is not None:
        chans.append(downscale_max(cm, factor)[None].astype(np.float32))
    return np.concatenate(chans, axis=0)


def build_set(sequences, input: str = "rgb+cm", params: MethodParams | None = None, *,
              factor: int = TrainParams.factor, extrinsics=None, detector=None,
              temporal: str = "aggregation", progress: bool = False,
              full_labels: bool = False) -> SegmentationSet:
    """Build the inputs of every labelled frame of ``sequences`` (frames in order).

    Parameters
    ----------
    sequences : Sequences or folders.
    input : "rgb", "rgb+cm" (current-scan confidence map) or "rgb+cm+tp" (with temporal
        propagation, :class:`smallobs_lite.pipeline.Pipeline`).
    params : :class:`~smallobs_lite.params.MethodParams` of the maps (σ, the detector's
        parameters, the temporal ones); recorded in the returned set.
    factor : downscaling factor (4: 1280x720 -> 320x180).
    extrinsics, detector : which ``T_cam_lidar`` and which LiDAR detector build the maps
        (see :class:`smallobs_lite.pipeline.Pipeline`; default: each sequence's
        calibration and the geometric detector).
    temporal : with "rgb+cm+tp", "aggregation" (the paper's template matching) or
        "forward" (forward projection of past detections by odometry, Table 5's baseline).
    full_labels : also keep each frame's full-resolution 3-class label (``labels``), for
        a validation split scored at the operating point (about 0.9 MB a frame).
    """
    from ..data import as_sequences
    from ..pipeline import Pipeline

    if input not in INPUTS:
        raise ValueError(f"--input: expected one of {', '.join(INPUTS)}, got {input!r}")
    seqs = as_sequences(sequences)
    if not seqs:
        raise ValueError("build_set: the split has no sequences")
    if temporal not in PROPAGATORS:
        raise ValueError(f"temporal: expected one of {tuple(PROPAGATORS)}, got {temporal!r}")
    prm = params if params is not None else MethodParams()
    kind = {"rgb+cm": "current", "rgb+cm+tp": temporal}.get(input)
    xs, ys, frames, full = [], [], [], []
    it = [(s, k) for s in seqs for k in s.indices]
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc=f"inputs {input}", unit="frame")
    maps = Pipeline(kind, prm, extrinsics=extrinsics, detector=detector) if kind else None
    for seq, k in it:
        fr = seq.read_frame(k)
        cm = maps(fr, seq) if maps is not None else None  # in order: the history is kept
        if fr.label is None:
            continue
        lab = to_three_classes(fr.label, str(seq.path / "labels" / f"{k:010d}.png"))
        # An obstacle pixel anywhere in a block marks the block as obstacle (max-pooling the
        # class ids 0 < 1 < 2): small obstacles do not vanish at low resolution.
        ys.append(downscale_max(lab, factor).astype(np.int64))
        if full_labels:
            full.append(lab)
        xs.append(network_input(fr.image, cm, factor))
        frames.append((seq.name, int(k)))
    if not xs:
        raise ValueError("build_set: no labelled frame in the given sequences")
    return SegmentationSet(x=np.stack(xs), y=np.stack(ys), frames=frames, input=input,
                           params=prm if kind else None, labels=full if full_labels else None,
                           detector="geometric" if detector is None or not kind else
                           str(getattr(detector, "name", "custom")))


def frame_input(frame, calib, input: str = "rgb+cm", params: MethodParams | None = None, *,
                factor: int = TrainParams.factor, detector=None) -> np.ndarray:
    """The (C, h, w) network input of one frame that has no sequence around it (a single
    PCD or KITTI frame): RGB, plus the current scan's confidence map for ``rgb+cm``
    (:func:`smallobs_lite.pipeline.run_frame`). Temporal propagation needs past frames:
    use :func:`build_set` on a sequence.

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    from ..pipeline import run_frame

    if input not in ("rgb", "rgb+cm"):
        raise ValueError(f"input: a single frame supports 'rgb' or 'rgb+cm', got {input!r} "
                         "(rgb+cm+tp needs a sequence: use build_set)")
    H, W = frame.image.shape[:2]
    if (W, H) != (calib.width, calib.height):
        raise ValueError(f"frame image is {W}x{H} px but the calibration says "
                         f"{calib.width}x{calib.height}")
    cm = run_frame(frame, calib, params, detector=detector).cmap if input == "rgb+cm" \
        else None
    return network_input(frame.image, cm, factor)
