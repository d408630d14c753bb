"""Hausdorff-distance refinement of the LiDAR-camera extrinsics (paper §IV-C).

One module per job: :mod:`~smallobs_lite.extrinsics.samples` (which points of which
frames), :mod:`~smallobs_lite.extrinsics.edges` (road-edge points),
:mod:`~smallobs_lite.extrinsics.loss` (packed, differentiable loss terms),
:mod:`~smallobs_lite.extrinsics.objective` (the loss of a T over the samples),
:mod:`~smallobs_lite.extrinsics.observability` (which directions the points resolve),
:mod:`~smallobs_lite.extrinsics.bounds` (how far a weak direction may move),
:mod:`~smallobs_lite.extrinsics.errors` (how far an estimate is from the truth) and
:mod:`~smallobs_lite.extrinsics.refine` (the Adam loop, the refusal policy and
``refine_rig``, one rig's refinement from its sequences' frames).

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""
