"""Refinement samples (paper §IV-C): the LiDAR points of labelled frames that should
project inside the annotated obstacles, and the road-edge samples; pooling frames of one rig.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from ..params import LidarParams, RefineParams, resolve
from .loss import CROP_MARGIN, distance_transform

__all__ = ["CalibSample", "make_samples", "edge_sample", "same_rig", "pool_samples"]


@dataclass
class CalibSample:
    """LiDAR obstacle points and the annotated obstacle pixels they should project into:
    one frame (``pair="union"``) or one obstacle of a frame (``pair="instance"``)."""

    points: np.ndarray  # (M, 3) LiDAR frame [m]
    mask: np.ndarray  # (H, W) bool, annotated obstacle pixels
    dt: np.ndarray  # (H, W) float32 distance [px] to the nearest mask pixel (0 inside)
    index: int = -1
    rings: np.ndarray | None = None  # (M,) ring of each point: groups points into segments
    #: "obstacle" (the paper's samples) or "edge": road-edge points against the road
    #: boundary (``mask``), measured along the boundary's ``normals`` (M, 2) only.
    kind: str = "obstacle"
    normals: np.ndarray | None = None
    sequence: str = ""  # the sequence's name (pooled samples come from several)


def make_samples(seq, frames=None, select: str = "detector", T_init=None,
                 params: RefineParams | None = None, lidar: LidarParams | None = None,
                 **overrides) -> list[CalibSample]:
    """Refinement samples from a labelled sequence.

    Parameters
    ----------
    seq : a Sequence with labels.
    frames : frame numbers to use (default: all labelled frames).
    select : ``"detector"`` — points of the breakpoint detector's segments whose projection
        with ``T_init`` lies within ``radius_px`` of an annotated obstacle (the paper's
        selection; label-free LiDAR stage), or ``"truth"`` — the synthetic per-point
        obstacle labels (an upper bound; needs ``ground_truth/``).
    T_init : extrinsics used to pre-select points (default: the coarse ones if present).
    params : :class:`~smallobs_lite.params.RefineParams` (the sample-selection fields
        below); ``**overrides`` change fields.
    lidar : :class:`~smallobs_lite.params.LidarParams` of the detector
        (:func:`smallobs_lite.pipeline.run_frame`).
    radius_px : how far from an annotated obstacle a detector point may project [px].
    pair : ``"instance"`` (default) — each point is paired with the annotated obstacle
        (connected component of the mask) nearest to its projection with ``T_init``, one
        sample per obstacle, so that the optimiser cannot satisfy the loss by sliding a
        point onto a *different* obstacle; ``"union"`` — the paper's literal form, one
        sample per frame against all obstacle pixels. With ``select="truth"`` the pairing
        uses the synthetic instance ids.
    ambiguity_px : with ``pair="instance"``, a detector point is kept only when its nearest
        obstacle is this much closer [px] than the second nearest.
    max_range_m : with ``select="detector"``, points farther than this from the LiDAR [m]
        are left out (None: none is): far breakpoints come from the one ring that grazes
        the road there, and the masks they would be paired with are a few pixels wide.
        The synthetic labels (``select="truth"``) have no false points and are not cut.

    edge : when > 0, each labelled frame also gives one road-edge sample
        (``kind="edge"``, :mod:`smallobs_lite.extrinsics.edges`): the ends of the LiDAR road
        estimate on each ring that project into the image with ``T_init``, against the
        label image's road boundary. From the detector's road estimate with either
        ``select``.

    Frames whose mask is empty give no obstacle sample; samples with fewer than
    ``min_points`` points are left out.
    """
    from ..params import MethodParams
    from ..pipeline import run_frame
    from .edges import edge_points

    if select not in ("detector", "truth"):
        raise ValueError(f"select: expected 'detector' or 'truth', got {select!r}")
    p = resolve(RefineParams, params, overrides)
    method = MethodParams(lidar=resolve(LidarParams, lidar, {}))
    calib = seq.calibration
    if T_init is None:
        T_init = calib.T_cam_lidar_coarse if calib.T_cam_lidar_coarse is not None else \
            calib.T_cam_lidar
    out = []
    no_road = False
    for k in (seq.indices if frames is None else frames):
        if k not in seq.indices:
            raise ValueError(f"frames: {k} is not a frame of {seq.name}")
        label = seq.read_label(k)  # the image is not needed: not decoded
        if label is None:
            continue
        points = seq.read_points(k)
        mask = label >= 2
        result = run_frame(points, params=method) if select == "detector" or p.edge > 0 \
            else None
        if p.edge > 0 and (result.road is None or result.scan is None):
            if not no_road:
                warnings.warn(f"make_samples: {seq.name}: the LiDAR stage gives no road "
                              f"estimate (LidarParams.road = {method.lidar.road!r}), so no "
                              "road-edge samples; set refine.edge = 0 to use the paper's "
                              "loss alone", stacklevel=2)
            no_road = True
        elif p.edge > 0:
            e_pts, e_rings = edge_points(result)
            e = edge_sample(e_pts, label, calib, T_init, int(k), e_rings)
            if e is not None:
                out.append(e)
        if not mask.any():
            continue
        out += _obstacle_samples(seq, int(k), points, mask, result, select, T_init, p)
    for s in out:
        s.sequence = seq.name
    return out


def _obstacle_samples(seq, k: int, points, mask, result, select: str, T_init,
                      p: RefineParams) -> list[CalibSample]:
    """One labelled frame's obstacle samples (:func:`make_samples`): its chosen points
    near an annotated obstacle with ``T_init``, paired with their obstacle."""
    from ..data.labels import obstacle_instances
    from ..data.truth import instance_image
    from ..geometry import project

    calib = seq.calibration
    W, H = calib.width, calib.height
    if select == "truth":
        from ..data.truth import frame_truth

        lab, _, _ = frame_truth(seq, k)
        chosen = lab[:, 0] >= 2
    else:
        chosen = result.obstacle_mask
        if p.max_range_m is not None:
            chosen = chosen & (np.linalg.norm(np.asarray(points[:, :3], np.float64),
                                              axis=1) <= p.max_range_m)
    pts = np.asarray(points[chosen, :3], np.float64)
    rings = np.asarray(points[chosen, 4]).astype(np.int64)
    pr = project(pts, calib, T_cam_lidar=T_init)
    ij = np.clip(np.round(pr.uv).astype(np.int64), 0, [W - 1, H - 1]) if len(pts) else \
        np.zeros((0, 2), np.int64)
    dist = distance_transform(mask)
    keep = pr.valid.copy()
    if select == "detector" and len(pts):
        keep &= dist[ij[:, 1], ij[:, 0]] <= p.radius_px
    if p.pair == "union":
        if keep.sum() >= p.min_points:
            return [CalibSample(points=pts[keep], mask=mask, dt=dist, index=k,
                                rings=rings[keep])]
        return []
    out = []
    if select == "truth":
        # The synthetic per-point instance ids pair each point with its own obstacle.
        inst_img = instance_image(seq, k)
        inst_pts = lab[lab[:, 0] >= 2, 1].astype(np.int64)
        for i in np.unique(inst_pts[keep]).tolist():
            sel = keep & (inst_pts == i)
            m = inst_img == i
            if sel.sum() >= p.min_points and m.any():
                out.append(CalibSample(points=pts[sel], mask=m,
                                       dt=distance_transform(m, CROP_MARGIN),
                                       index=k, rings=rings[sel]))
        return out
    comp, n = obstacle_instances(mask)  # the metrics' instances (4-connectivity)
    # Exact within CROP_MARGIN of each obstacle (all that is packed), and every point
    # kept lies within radius_px < CROP_MARGIN of some obstacle.
    dts = [distance_transform(comp == c, CROP_MARGIN) for c in range(1, n + 1)]
    if len(pts):
        d_all = np.stack([d[ij[:, 1], ij[:, 0]] for d in dts], axis=1)
        order = np.argsort(d_all, axis=1)
        nearest = order[:, 0]
        d1 = d_all[np.arange(len(pts)), nearest]
        d2 = d_all[np.arange(len(pts)), order[:, 1]] if n > 1 else np.full(len(pts),
                                                                            np.inf)
        # A point is paired only when one obstacle is clearly the nearest: with a
        # coarse calibration off by ~15 px, two obstacles closer than that to each
        # other cannot be told apart.
        keep &= d2 - d1 >= p.ambiguity_px
    for c in range(n):
        sel = keep & (nearest == c) if len(pts) else keep
        if sel.sum() >= p.min_points:
            out.append(CalibSample(points=pts[sel], mask=comp == c + 1, dt=dts[c],
                                   index=k, rings=rings[sel]))
    return out


def edge_sample(points, label, calib, T_init, index: int = -1, rings=None,
                margin: int = CROP_MARGIN) -> CalibSample | None:
    """A road-edge sample: LiDAR points where the road ends (``points`` (M, 3) [m],
    :func:`smallobs_lite.extrinsics.edges.edge_points`) against the road boundary of the
    label image ``label`` (H, W). Points that do not project into the image with ``T_init``
    are left out; None when none is left or the label has no road boundary.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    from ..geometry import project
    from .edges import boundary_normals, road_boundary

    pts = np.asarray(points, np.float64).reshape(-1, 3)
    boundary = road_boundary(label)
    if not boundary.any() or not len(pts):
        return None
    pr = project(pts, calib, T_cam_lidar=T_init)
    keep = pr.valid
    if not keep.any():
        return None
    uv = pr.uv[keep]
    # Only the boundary near the projected points is kept: the loss is robust, so what
    # lies farther than the trust region's reach changes nothing, and a full-image crop
    # per frame would cost 3.7 MB.
    H, W = boundary.shape
    x0, y0 = np.maximum(np.floor(uv.min(0)).astype(int) - margin, 0)
    x1, y1 = np.minimum(np.ceil(uv.max(0)).astype(int) + margin, [W - 1, H - 1])
    near = np.zeros_like(boundary)
    near[y0:y1 + 1, x0:x1 + 1] = boundary[y0:y1 + 1, x0:x1 + 1]
    if not near.any():
        return None
    return CalibSample(points=pts[keep], mask=near, dt=distance_transform(near, margin),
                       index=index, rings=None if rings is None else np.asarray(rings)[keep],
                       kind="edge", normals=boundary_normals(label, boundary, uv,
                                                             margin=margin))


def same_rig(calibs, what: str = "sequences", names=None,
             start: str = "T_cam_lidar_coarse") -> None:
    """Raise ``ValueError`` unless the calibrations describe one rig: the same camera
    matrix, image size and starting extrinsics (``start``: the field a pooled refinement
    starts from, ``T_cam_lidar_coarse`` or ``T_cam_lidar``). ``names``: what to call each
    calibration in the message (default: its source)."""
    calibs = list(calibs)
    if not calibs:
        raise ValueError(f"{what}: nothing to pool")
    names = [c.source for c in calibs] if names is None else list(names)
    c0 = calibs[0]
    for c, name in zip(calibs[1:], names[1:], strict=True):
        for field_name, a, b in (("K", c0.K, c.K), ("image size", (c0.width, c0.height),
                                                    (c.width, c.height)),
                                 (start, getattr(c0, start), getattr(c, start))):
            if (a is None) != (b is None) or (a is not None and not np.allclose(
                    np.asarray(a, np.float64), np.asarray(b, np.float64), atol=1e-9)):
                raise ValueError(f"{what}: {names[0]!r} and {name!r} differ in "
                                 f"{field_name}: they are not one rig, so one refinement "
                                 "cannot serve both (refine each sequence on its own)")


def pool_samples(sequences, frames_per_sequence: int | None = None, select: str = "detector",
                 T_init=None, params: RefineParams | None = None,
                 lidar: LidarParams | None = None, **overrides) -> list[CalibSample]:
    """Samples of several sequences recorded with one rig, for one refinement: the
    paper's protocol (the extrinsics refined once, on the training split's frames).

    Parameters
    ----------
    sequences : Sequences (or their folders) with labels, all with the same camera and
        coarse extrinsics (checked: :func:`same_rig`).
    frames_per_sequence : labelled frames taken from each sequence, evenly spaced over it
        (None: all). Memory grows with the frames: a road-edge sample keeps a crop of
        most of the image (about 2 MB).
    select, T_init, params, lidar, **overrides : as :func:`make_samples`.

    Each sample's ``sequence`` names where it came from.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    if frames_per_sequence is not None and (isinstance(frames_per_sequence, bool) or not
                                            isinstance(frames_per_sequence, int) or
                                            frames_per_sequence < 1):
        raise ValueError(f"frames_per_sequence: expected a positive integer or None, got "
                         f"{frames_per_sequence!r}")
    from ..data import as_sequences

    seqs = as_sequences(sequences)
    # What every sequence's samples are selected with must be one T.
    if T_init is not None:  # an explicit start: the sequences need only share the camera
        start = "K"
    elif all(s.calibration.T_cam_lidar_coarse is not None for s in seqs):
        start = "T_cam_lidar_coarse"
    else:
        start = "T_cam_lidar"
    same_rig([s.calibration for s in seqs], names=[str(s.path) for s in seqs], start=start)
    out = []
    for seq in seqs:
        labelled = seq.labelled_frames  # frame numbers: a recording may start at 100
        if frames_per_sequence is not None and len(labelled) > frames_per_sequence:
            pick = np.linspace(0, len(labelled) - 1, frames_per_sequence).round().astype(int)
            labelled = [labelled[i] for i in pick]
        out += make_samples(seq, frames=labelled, select=select, T_init=T_init,
                            params=params, lidar=lidar, **overrides)
    return out


def _check_samples(samples) -> tuple[list, list[str]]:
    flags, good = [], []
    for s in samples:
        where = f"{s.sequence + ' ' if s.sequence else ''}frame {s.index} ({s.kind} sample)"
        if s.points is None or len(s.points) == 0:
            flags.append(f"{where}: no points, skipped")
            continue
        if not np.asarray(s.mask).any():
            flags.append(f"{where}: empty mask, skipped")
            continue
        if not np.all(np.isfinite(s.points)):
            flags.append(f"{where}: non-finite points removed")
            ok = np.all(np.isfinite(s.points), axis=1)
            s = dataclasses.replace(
                s, points=s.points[ok],
                rings=None if s.rings is None else np.asarray(s.rings)[ok],
                normals=None if s.normals is None else np.asarray(s.normals)[ok])
            if len(s.points) == 0:
                continue
        good.append(s)
    return good, flags
