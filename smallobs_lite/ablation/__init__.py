"""The analogues of the paper's Tables 1, 4, 5 and 6 on the synthetic course data.

One *configuration* is one way to build the network's input (which LiDAR detector, which
temporal propagation, which extrinsics, which σ); each is trained with several seeds and
scored on the test split. The tables are views on the configurations:

=========  ==============================================================================
Table 1    rgb / rgb+cm / rgb+cm+tp (refined extrinsics, σ = 5 px, geometric detector)
Table 4    the map's LiDAR detector: RANSAC / Conv-1D / geometric (rgb+cm)
Table 5    temporal propagation: forward projection by odometry / template aggregation
Table 6    extrinsics coarse / refined, σ = 5 and 7 px (rgb+cm)
=========  ==============================================================================

Protocol, chosen so that no test label builds a test input:

* The extrinsics are refined once, as in the paper: all sequences were recorded with one
  rig (one camera, one coarse calibration), and the Hausdorff refinement (chapter 05, with
  its road-edge term) is run on ``calib_frames`` labelled frames of each *training*
  sequence, pooled, from the coarse extrinsics. No validation or test label enters it, and
  every test frame is scored. ``calibration="per-sequence"`` (the earlier protocol, for
  data whose sequences have rigs of their own) refines each sequence on its own first
  ``calib_frames`` labelled frames; test frames used so are **never scored**, in any
  table: their inputs were built with their own labels.
* Model selection (the kept iterate) uses the validation split only
  (:func:`smallobs_lite.segmenter.train.selection_score`).
* Training: each seed's RGB network is trained once from scratch (``settings.base``) and
  every row fine-tunes it (``settings.train``), the 4-channel rows widened with zero
  weights on the map, as the paper adapted its pretrained RGB networks: rows of one seed
  share everything but what their input adds.
* Test metrics are computed at full resolution against the label PNGs (predictions
  upsampled, nearest), dataset-wide as the paper defines them.

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from .report import (
    CURVE_LEVELS,
    SUBSETS,
    curve_thresholds,
    format_tables,
    row_interval,
    seed_std,
)
from .run import (
    BANDS,
    CALIBRATIONS,
    DETECTORS,
    build_detector,
    config_inputs,
    config_params,
    instance_distance,
    instance_identity,
    instance_meta,
    reference_coverage,
    refine_pooled_extrinsics,
    refine_split_extrinsics,
    run_ablation,
)
from .settings import (
    CONFIGS,
    METRICS,
    PAPER,
    SPLIT_METRICS,
    TABLES,
    AblationSettings,
    unpack_bits,
)

__all__ = ["CONFIGS", "TABLES", "PAPER", "AblationSettings", "run_ablation",
           "format_tables", "refine_split_extrinsics", "refine_pooled_extrinsics",
           "CALIBRATIONS", "instance_distance", "config_params", "config_inputs",
           "instance_meta", "instance_identity", "reference_coverage", "row_interval", "seed_std",
           "curve_thresholds", "SUBSETS", "CURVE_LEVELS", "BANDS", "unpack_bits", "METRICS",
           "SPLIT_METRICS", "DETECTORS", "build_detector"]
