"""What an ablation run does: its configurations, the tables they make, the paper's
numbers, and the settings of one run (recorded in its JSON); and the record's bit encoding.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..params import BaselineParams, MethodParams, RefineParams, TrainParams

__all__ = ["CONFIGS", "TABLES", "PAPER", "METRICS", "SPLIT_METRICS", "AblationSettings",
           "unpack_bits"]

#: Input configurations: name -> build_set arguments (extrinsics "refined": the run's
#: refinement, one T per sequence name; pooled, the same T for all).
CONFIGS: dict[str, dict] = {
    "rgb": {"input": "rgb"},
    "rgb+cm": {"input": "rgb+cm", "extrinsics": "refined"},
    "rgb+cm+tp": {"input": "rgb+cm+tp", "extrinsics": "refined", "temporal": "aggregation"},
    "cm/ransac": {"input": "rgb+cm", "extrinsics": "refined", "detector": "ransac"},
    "cm/conv1d": {"input": "rgb+cm", "extrinsics": "refined", "detector": "conv1d"},
    "tp/forward": {"input": "rgb+cm+tp", "extrinsics": "refined", "temporal": "forward"},
    # Table 6 compares sigma 5 and 7 px: those rows fix sigma; the others take the run's.
    "cm/coarse-s5": {"input": "rgb+cm", "extrinsics": "coarse", "sigma": 5.0},
    "cm/coarse-s7": {"input": "rgb+cm", "extrinsics": "coarse", "sigma": 7.0},
    "cm/refined-s7": {"input": "rgb+cm", "extrinsics": "refined", "sigma": 7.0},
    # The synthetic world knows the true extrinsics (calib.json): the refinement's ceiling.
    "cm/true-s5": {"input": "rgb+cm", "extrinsics": "calib", "sigma": 5.0},
}

#: Table -> rows (label, configuration).
TABLES: dict[str, list[tuple[str, str]]] = {
    "Table 1 (inputs)": [("Image", "rgb"), ("Image + CM", "rgb+cm"),
                         ("Image + CM + TP", "rgb+cm+tp")],
    "Table 4 (LiDAR detector of the CM)": [("RANSAC", "cm/ransac"), ("Conv-1D", "cm/conv1d"),
                                           ("Geometric", "rgb+cm")],
    "Table 5 (temporal propagation)": [("Forward projection", "tp/forward"),
                                       ("Temporal aggregation", "rgb+cm+tp")],
    "Table 6 (extrinsics, sigma)": [("Coarse, σ 5", "cm/coarse-s5"),
                                    ("Coarse, σ 7", "cm/coarse-s7"),
                                    ("Refined, σ 5", "rgb+cm"),
                                    ("Refined, σ 7", "cm/refined-s7"),
                                    ("calib.json (synthetic: true), σ 5", "cm/true-s5")],
}

#: The paper's numbers (DeepLabV3+) for the same rows: IDR, iFDR, PDR, mIoU (None: not
#: reported).
PAPER: dict[str, tuple] = {
    "rgb": (0.39, 0.28, 0.37, 0.73), "rgb+cm": (0.50, 0.26, 0.45, 0.74),
    "rgb+cm+tp": (0.60, 0.18, 0.60, 0.76), "cm/ransac": (0.424, None, 0.43, None),
    "cm/conv1d": (0.421, None, 0.373, None), "tp/forward": (0.52, 0.23, 0.43, None),
    "cm/coarse-s5": (0.412, 0.263, 0.363, None), "cm/coarse-s7": (0.426, 0.217, 0.36, None),
    "cm/refined-s7": (0.49, 0.22, 0.464, None), "cm/true-s5": (None, None, None, None),
}

METRICS = ("idr", "ifdr", "pdr", "miou")
#: Also summarised over seeds when present: false components per frame at the operating
#: point, IDR beyond the LiDAR's reach and on every instance, on the in-range instances
#: the LiDAR map covers or not and on camouflaged or visible ones.
SPLIT_METRICS = ("false_per_frame", "idr_beyond", "idr_all", "idr_covered", "idr_uncovered",
                 "idr_camouflaged", "idr_visible")


@dataclass(frozen=True)
class AblationSettings:
    """What one ablation run does (all recorded in the JSON).

    ``train``, ``method`` and ``refine`` are the parameter objects of the training, of the
    map-building stages (each configuration changes only what its row names, e.g. σ) and
    of the extrinsics refinement (pooled by default, ``calibration``); ``conv1d_epochs`` /
    ``conv1d_sequences`` size the Conv-1D baseline's training. The reduced CI run shortens
    every stage.
    """

    seeds: int = 3
    #: Seeds of Table 1's rows (the course's central comparison), when more than ``seeds``:
    #: their intervals must hold the seed-to-seed spread. None: ``seeds``.
    table1_seeds: int | None = None
    #: "pooled": one refinement on the training split (``calib_frames`` frames of each
    #: training sequence, evenly spaced), the paper's protocol; "per-sequence": each
    #: sequence on its own first ``calib_frames`` labelled frames.
    calibration: str = "pooled"
    calib_frames: int = 8
    configs: tuple = tuple(CONFIGS)
    max_frames: int | None = None  # per sequence, for the reduced CI run
    #: Each seed's RGB network, trained once from scratch (``TrainParams``' recipe); every
    #: row then fine-tunes it with ``train`` (4-channel rows widened with zero weights on
    #: the map), as the paper adapted its pretrained RGB networks. None: every row trains
    #: from scratch with ``train``.
    base: TrainParams | None = field(default_factory=TrainParams)
    train: TrainParams = field(default_factory=lambda: TrainParams(iters=300, lr=1e-3))
    method: MethodParams = field(default_factory=MethodParams)
    refine: RefineParams = field(default_factory=RefineParams)
    conv1d_epochs: int = BaselineParams.conv1d_epochs
    conv1d_sequences: int = 6
    #: Configurations whose seed-0 network is saved as a reference checkpoint (with its
    #: validation curve) under ``<out>/checkpoints/`` when the run has them (chapters 07
    #: and 08 load them).
    checkpoints: tuple = ("rgb", "rgb+cm", "rgb+cm+tp")

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if hasattr(v, "to_dict") else (
                list(v) if isinstance(v, tuple) else v)
        return out


def _bits(flags) -> str:
    return np.packbits(np.asarray(flags, bool)).tobytes().hex()


def unpack_bits(text: str, n: int) -> np.ndarray:
    """The (n,) bool flags that the record stores as hex (``detected_at``)."""
    return np.unpackbits(np.frombuffer(bytes.fromhex(text), np.uint8))[:n].astype(bool)
