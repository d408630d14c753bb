"""Hausdorff-distance refinement of the LiDAR-camera extrinsics (paper §IV-C).

If the extrinsics are right, LiDAR points on small obstacles project *inside* the annotated
obstacle pixels. The loss is the directed Hausdorff distance from the projected points P1
to the obstacle pixels P2, ``d(P1, P2) = max_p min_q |p - q|``, made differentiable by a
distance transform of each mask (computed once) sampled bilinearly at the projected points.
The correction ``xi = (nu, omega)`` — translation [m] and rotation vector [rad], applied on
the left in the camera frame, ``T = [R(omega) | nu] @ T_init`` — is found with Adam, with
separate step sizes for rotation and translation.

Choices stated once:

* the rotation map is the exact Rodrigues formula with a finite gradient at omega = 0
  (:func:`smallobs_lite.geometry.so3_exp_torch`); the paper prints it with typos;
* points behind the camera or outside the image are **penalised**, not dropped: outside,
  the value is the distance transform at the border plus the distance to the image;
  behind the camera, the image diagonal plus a term that pulls the point forward;
* three reductions per frame: ``"hard"`` (the max: the paper), ``"smooth"`` (a log-mean-exp
  soft maximum, the default: the hard max sends gradient to one point only) and ``"mean"``;
* the returned transform is the best one found on the full loss and never worse than
  ``T_init``; what could not be observed is reported in ``flags``
  (:func:`observability`: which directions of the correction move the points at all).

All samples are packed into flat tensors (:mod:`smallobs_lite.extrinsics.loss`), so one
step costs a few vectorised operations and every step uses every sample.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..data.camera import Calibration
from ..geometry import check_rigid, se3_inverse, so3_log, xi_to_matrix
from ..optional import import_torch
from ..params import LOSSES, LidarParams, RefineParams, resolve
from .loss import CROP_MARGIN, ROBUST, PackedSamples, distance_transform, pack
from .observability import Observability, observability

__all__ = [
    "LOSSES", "CalibSample", "RefineResult", "make_samples", "edge_sample", "pool_samples",
    "same_rig", "extrinsic_error",
    "axis_errors", "perturb", "pack_samples", "hausdorff_loss", "Objective",
    "refine_extrinsics", "refusal_of",
]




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


@dataclass
class RefineResult:
    """What :func:`refine_extrinsics` returns."""

    T: np.ndarray  # (4, 4) refined T_cam_lidar
    T_init: np.ndarray
    initial_loss: float  # full loss [px] at T_init
    final_loss: float  # full loss [px] at T (<= initial_loss)
    history: list[float] = field(default_factory=list)  # minibatch loss per iteration
    full_history: list[tuple[int, float]] = field(default_factory=list)  # (iter, full loss)
    params: list[np.ndarray] = field(default_factory=list)  # xi per iteration (6,)
    iterations: int = 0
    seconds: float = 0.0
    converged: bool = False
    flags: list[str] = field(default_factory=list)
    observability: Observability | None = None  # the analysis at T_init
    xi: np.ndarray = field(default_factory=lambda: np.zeros(6))  # the returned correction
    weak_steps: np.ndarray = field(default_factory=lambda: np.zeros(0))  # along weak dirs
    tz_bound_m: float | None = None  # the bound on the move of t_z [m] (None: unbounded)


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
    from ..data.labels import obstacle_instances
    from ..data.truth import instance_image
    from ..geometry import project
    from ..params import MethodParams
    from ..pipeline import run_frame
    from .edges import edge_points

    if select not in ("detector", "truth"):
        raise ValueError(f"select: expected 'detector' or 'truth', got {select!r}")
    p = resolve(RefineParams, params, overrides)
    radius_px, min_points, pair, ambiguity_px = p.radius_px, p.min_points, p.pair, \
        p.ambiguity_px
    method = MethodParams(lidar=resolve(LidarParams, lidar, {}))
    calib = seq.calibration
    if T_init is None:
        T_init = calib.T_cam_lidar_coarse if calib.T_cam_lidar_coarse is not None else \
            calib.T_cam_lidar
    out = []
    no_road = False
    W, H = calib.width, calib.height
    for k in (seq.indices if frames is None else frames):
        if k not in seq.indices:
            raise ValueError(f"frames: {k} is not a frame of {seq.name}")
        fr = seq.read_frame(k)
        if fr.label is None:
            continue
        mask = fr.label >= 2
        result = run_frame(fr, params=method) if select == "detector" or p.edge > 0 else None
        if p.edge > 0 and (result.road is None or result.scan is None):
            if not no_road:
                warnings.warn(f"make_samples: {seq.name}: the LiDAR stage gives no road "
                              f"estimate (LidarParams.road = {method.lidar.road!r}), so no "
                              "road-edge samples; set refine.edge = 0 to use the paper's "
                              "loss alone", stacklevel=2)
            no_road = True
        elif p.edge > 0:
            e_pts, e_rings = edge_points(result)
            e = edge_sample(e_pts, fr.label, calib, T_init, int(k), e_rings)
            if e is not None:
                out.append(e)
        if not mask.any():
            continue
        if select == "truth":
            from ..data.truth import frame_truth

            lab, _, _ = frame_truth(seq, k)
            chosen = lab[:, 0] >= 2
        else:
            chosen = result.obstacle_mask
            if p.max_range_m is not None:
                chosen = chosen & (np.linalg.norm(np.asarray(fr.points[:, :3], np.float64),
                                                  axis=1) <= p.max_range_m)
        pts = np.asarray(fr.points[chosen, :3], np.float64)
        rings = np.asarray(fr.points[chosen, 4]).astype(np.int64)
        pr = project(pts, calib, T_cam_lidar=T_init)
        ij = np.clip(np.round(pr.uv).astype(np.int64), 0, [W - 1, H - 1]) if len(pts) else \
            np.zeros((0, 2), np.int64)
        dist = distance_transform(mask)
        keep = pr.valid.copy()
        if select == "detector" and len(pts):
            keep &= dist[ij[:, 1], ij[:, 0]] <= radius_px
        if pair == "union":
            if keep.sum() >= min_points:
                out.append(CalibSample(points=pts[keep], mask=mask, dt=dist, index=int(k),
                                       rings=rings[keep]))
            continue
        if select == "truth":
            # The synthetic per-point instance ids pair each point with its own obstacle.
            inst_img = instance_image(seq, k)
            inst_pts = lab[lab[:, 0] >= 2, 1].astype(np.int64)
            for i in np.unique(inst_pts[keep]).tolist():
                sel = keep & (inst_pts == i)
                m = inst_img == i
                if sel.sum() >= min_points and m.any():
                    out.append(CalibSample(points=pts[sel], mask=m,
                                           dt=distance_transform(m, CROP_MARGIN),
                                           index=int(k), rings=rings[sel]))
            continue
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
            keep &= d2 - d1 >= ambiguity_px
        for c in range(n):
            sel = keep & (nearest == c) if len(pts) else keep
            if sel.sum() >= min_points:
                out.append(CalibSample(points=pts[sel], mask=comp == c + 1, dt=dts[c],
                                       index=int(k), rings=rings[sel]))
    for s in out:
        s.sequence = seq.name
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
    sequences : Sequences with labels, all with the same camera and coarse extrinsics
        (checked: :func:`same_rig`).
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
    seqs = list(sequences)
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


def extrinsic_error(T_est, T_true) -> tuple[float, float]:
    """Rotation error [deg] and translation error [cm] between two T_cam_lidar.

    The translation error is that of the LiDAR origin expressed in the camera frame, the
    quantity the projection depends on.
    """
    E = np.asarray(T_est) @ se3_inverse(T_true)
    rot = float(np.degrees(np.linalg.norm(so3_log(E[:3, :3]))))
    trans = float(100 * np.linalg.norm(np.asarray(T_est)[:3, 3] - np.asarray(T_true)[:3, 3]))
    return rot, trans


def axis_errors(T_est, T_true) -> np.ndarray:
    """(6,) absolute errors per axis of the camera frame: pitch, yaw, roll [deg] (the
    rotation vector of ``T_est @ inv(T_true)``) and x, y, z translation [cm]."""
    T_est, T_true = np.asarray(T_est), np.asarray(T_true)
    E = T_est @ se3_inverse(T_true)
    return np.abs(np.concatenate([np.degrees(so3_log(E[:3, :3])),
                                  100 * (T_est[:3, 3] - T_true[:3, 3])]))


def perturb(T, rng: np.random.Generator, max_deg: float = 2.0, max_cm: float = 10.0,
            min_deg: float = 0.0, min_cm: float = 0.0):
    """A random left perturbation of T: rotation of ``min_deg..max_deg``, translation of
    ``min_cm..max_cm`` (uniform magnitudes, random directions)."""
    a = rng.normal(size=3)
    t = rng.normal(size=3)
    xi = np.concatenate([t / np.linalg.norm(t) * rng.uniform(min_cm, max_cm) / 100.0,
                         a / np.linalg.norm(a) * np.radians(rng.uniform(min_deg, max_deg))])
    return xi_to_matrix(xi) @ np.asarray(T)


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



def _camera(calib) -> tuple[np.ndarray, int, int]:
    """K, width, height of a Calibration (one camera type everywhere)."""
    if not isinstance(calib, Calibration):
        raise TypeError(f"calib: expected a smallobs_lite.data.Calibration (K, image size), "
                        f"got {type(calib).__name__}")
    return np.asarray(calib.K, np.float64), int(calib.width), int(calib.height)


def _as_T(T):
    torch = import_torch()
    as_float = not torch.is_tensor(T)
    return (torch.as_tensor(np.asarray(T, dtype=np.float64)) if as_float else T), as_float


def pack_samples(samples, calib: Calibration) -> PackedSamples:
    """The obstacle samples of ``samples`` (a list of CalibSample; road-edge samples are
    left out) packed once for :func:`hausdorff_loss`: each mask's crop and distance
    transform in flat tensors. Evaluating the loss many times (a landscape, a sweep) on
    the packed samples gives the same values as on the list, without re-packing per call.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb`` (section 3).
    """
    _, width, height = _camera(calib)
    return PackedSamples([s for s in samples if s.kind != "edge"], width, height,
                         distortion=getattr(calib, "distortion", None))


def hausdorff_loss(samples, calib: Calibration, T, kind: str = "hard",
                   beta: float = RefineParams.beta):
    """Mean over samples of the per-sample reduction (``hard`` = directed Hausdorff) [px].

    ``samples`` is a list of CalibSample or a :class:`PackedSamples`; ``T`` a numpy array
    (returns a float) or a torch tensor (returns a tensor).
    """
    if kind not in LOSSES:
        raise ValueError(f"loss: expected one of {LOSSES}, got {kind!r}")
    K, _, _ = _camera(calib)
    packed = samples if isinstance(samples, PackedSamples) else pack_samples(samples, calib)
    Tt, as_float = _as_T(T)
    Kt = import_torch().as_tensor(np.asarray(K, dtype=np.float64))
    loss = packed.reduce(packed.terms(Kt, Tt, extras=False).hausdorff, kind, beta)
    return float(loss) if as_float else loss


@dataclass(frozen=True)
class Objective:
    """What the refinement minimises [px]:
    ``hausdorff(kind) + centre * mean huber(centre offsets) + slack * softmin(-slack)
    + edge * mean rho(edge distances, edge_scale)``, ``rho`` the robust cost ``edge_rho``
    (:data:`smallobs_lite.extrinsics.loss.ROBUST`).

    ``centre=0, slack=0, edge=0`` is the paper's loss alone. ``huber`` [px]: where the
    centre term turns from quadratic to linear (an occluded or truncated segment is an
    outlier). ``slack_beta`` [1/px]: sharpness of the soft minimum of the vertical slacks
    (large: the smallest slack only; small: their mean). ``edge_scale`` [px]: where the
    road-edge term saturates (:mod:`smallobs_lite.extrinsics.edges`).
    """

    kind: str = RefineParams.loss
    beta: float = RefineParams.beta
    centre: float = RefineParams.centre
    slack: float = RefineParams.slack
    huber: float = RefineParams.huber
    slack_beta: float = RefineParams.slack_beta
    edge: float = RefineParams.edge
    edge_scale: float = RefineParams.edge_scale
    edge_rho: str = RefineParams.edge_rho

    def __post_init__(self):
        if self.edge_rho not in ROBUST:
            raise ValueError(f"Objective.edge_rho: expected one of {tuple(ROBUST)}, got "
                             f"{self.edge_rho!r}")

    @classmethod
    def from_params(cls, p: RefineParams) -> Objective:
        return cls(kind=p.loss, beta=p.beta, centre=p.centre, slack=p.slack, huber=p.huber,
                   slack_beta=p.slack_beta, edge=p.edge, edge_scale=p.edge_scale,
                   edge_rho=p.edge_rho)

    def __call__(self, packed: PackedSamples | None, K, T, weights=None,
                 edges: PackedSamples | None = None):
        torch = import_torch()
        total = torch.zeros((), dtype=torch.float64)
        if packed is not None:
            total = total + self._obstacles(packed, K, T, weights)
        if self.edge and edges is not None:
            d = edges.terms(K, T, extras=False).hausdorff
            total = total + self.edge * ROBUST[self.edge_rho](d, self.edge_scale).mean()
        return total

    def _obstacles(self, packed, K, T, weights):
        torch = import_torch()
        t = packed.terms(K, T, extras=bool(self.centre or self.slack))
        total = packed.reduce(t.hausdorff, self.kind, self.beta, weights)
        if self.centre and t.centre.numel():
            c = torch.nn.functional.huber_loss(t.centre, torch.zeros_like(t.centre),
                                               reduction="none", delta=self.huber)
            if weights is not None:
                w = weights[packed.sid[packed.seg_a]]
                c_mean = (c * w).sum() / w.sum().clamp(min=1e-12)
            else:
                c_mean = c.mean()
            total = total + self.centre * c_mean
        if self.slack and t.slack.numel():
            s = -self.slack_beta * t.slack
            if weights is not None:
                keep = weights[packed.sid] > 0
                s = s[keep]
            sm = (torch.logsumexp(s, 0) - np.log(s.numel())) / self.slack_beta
            total = total + self.slack * sm
        return total


def refusal_of(res: RefineResult, refine: RefineParams) -> str | None:
    """Why a refinement result must not be used (None: it may), in words: its loss is
    above the start's, it moved further along a weak direction than ``weak_max`` allows,
    or t_z further than its ``tz_sigmas`` bound. The ``calibrate`` command writes nothing
    when this says why; call it on your own :func:`refine_extrinsics` results too.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    if not np.isfinite(res.final_loss) or res.final_loss > res.initial_loss + 1e-9:
        return (f"the refined loss {res.final_loss:.4f} px is higher than the start's "
                f"{res.initial_loss:.4f} px")
    if refine.weak_max is not None and res.weak_steps.size and \
            np.abs(res.weak_steps).max() > refine.weak_max + 1e-6:
        return (f"it moves {np.abs(res.weak_steps).max():.2f} steps along a weak direction, "
                f"more than weak_max = {refine.weak_max:g} allows")
    moved = abs(float(res.T[2, 3] - res.T_init[2, 3]))
    if res.tz_bound_m is not None and moved > res.tz_bound_m + 1e-9:
        return (f"it moves t_z by {100 * moved:.2f} cm, more than the "
                f"{100 * res.tz_bound_m:.2f} cm that tz_sigmas = {refine.tz_sigmas:g} allows")
    return None


def refine_extrinsics(samples, calib: Calibration, T_init=None,
                      params: RefineParams | None = None, *,
                      objective: Objective | None = None, **overrides) -> RefineResult:
    """Refine ``T_init`` by minimising the projection loss with Adam.

    Parameters
    ----------
    samples : list of CalibSample (LiDAR obstacle points and their obstacle masks).
    calib : the camera (``K``, ``width``, ``height``: the image size [px]).
    T_init : (4, 4) initial T_cam_lidar (checked rigid); default ``calib.T_cam_lidar``.
    params : :class:`~smallobs_lite.params.RefineParams`; ``**overrides`` change fields
        (``refine_extrinsics(samples, calib, T0, loss="hard", max_iters=300)``). The fields:

    loss : "hard" (the paper's max), "smooth" (default) or "mean": the per-sample
        reduction of the Hausdorff term.
    centre, slack : weights of the segment-centre and vertical-slack terms
        (:class:`Objective`, :mod:`smallobs_lite.extrinsics.loss`). The default ``0, 0``
        is the paper's loss alone, whose minimum is a whole region (every T that puts every
        point inside its mask), not a point. The extra terms shrink that region in the
        horizontal directions, but on the course data they did not lower the error that
        remains (roll, chapter 05), so they are off by default.
    lr_rot, lr_trans : Adam step sizes for omega [rad] and nu [m]. Adam moves each
        parameter by about ``lr`` per step: the paper's 1e-5 would need ~1,700 steps per
        degree; here 2e-3 rad (0.11 deg) and 5 mm, halved when the full loss stalls for
        ``patience`` iterations, down to ``min_lr_factor`` of the start.
    batch : samples per minibatch (drawn without replacement, seeded); ``None`` (default)
        uses all of them every step: the packed loss costs about the same either way.
    schedule : ``"rotation-first"`` (default, as the authors' code) — the first half of the
        iterations moves only the rotation, the second both; ``"joint"`` — both throughout.
        A translation error of t shifts an obstacle at depth Z by only f t / Z pixels, far
        less than a rotation error does, so optimising both at once lets translation absorb
        rotation error.
    max_rot_deg, max_trans_m : trust region of the correction (a coarse calibration is
        off by a few degrees and centimetres at most); steps are projected back into it.
    edge, edge_scale, edge_rho : weight, robust scale [px] and robust cost of the road-edge
        term; its samples (``kind="edge"``) come from :func:`make_samples` with
        ``edge > 0``. Edge samples given with ``edge = 0`` are ignored (and flagged). The
        default cost, ``"saturating-l1"``, resists a small shift of the edges with slope 1
        per point, as the obstacle term pulls; ``"geman-mcclure"`` is flat near the
        boundary, so a few mis-paired obstacle points can bend the result unopposed.
    min_shift_px : directions of the correction along which a step of 0.1 deg / 2 cm moves
        no point by this many pixels (:func:`observability` at ``T_init``, edge points
        measured along the road boundary's normal) are *weak*: the points cannot fix them
        to that tolerance (obstacles on the road ahead leave roll about the optical axis
        and translation along it nearly free). They are named in ``flags``.
    weak_max : the correction is projected, every step, so that it moves at most this many
        tolerance steps along each weak direction (0: weak directions stay at ``T_init``;
        None: unbounded, the loss alone decides).
    prior : weight [px per step squared] of a quadratic pull towards ``T_init`` along the
        weak directions: a prior that the start is right where the data cannot tell.
    trim_px : after a first pass, obstacle points farther than this [px] from their mask
        are taken for mis-paired (a detector segment near a different obstacle at the
        coarse start) and a second pass runs without them, from ``T_init`` again, so that
        every bound and the never-worse rule still refer to ``T_init``. None: one pass.
    trim_rounds : at most this many trimming passes, each at half the previous threshold
        (10, 5, then 2.5 px): the first pass bends towards the mis-paired points, so after
        it they lie nearer their mask than they do at the truth.
    tz_sigmas : the camera-frame translation along the optical axis (t_z) moves at most
        this many of its observability 1-sigma (per px of noise, ``observability.sigma``)
        from ``T_init``, so that it never ends farther from the truth than the start by
        more than that. A shift along the optical axis scales the image about the
        principal point by ``t_z / Z``: every point moves by a fraction of a pixel, and
        systematic errors of a pixel (rasterised masks, road ends) pull t_z by
        centimetres (chapter 05). None: unbounded.
    objective : an :class:`Objective` overriding ``loss``, ``beta``, ``centre``, ``slack``,
        ``edge``, ``edge_scale``, ``edge_rho``.

    Returns
    -------
    RefineResult; its ``T`` never has a higher objective than ``T_init`` (``initial_loss``
    and ``final_loss`` are that objective, prior included: 0 at ``T_init``; after a
    trimming pass, the objective of the points kept), never moves along a weak direction
    by more than ``weak_max`` steps (``weak_steps``) nor t_z by more than ``tz_bound_m``,
    and stays in the trust region: only iterates inside every bound are candidates.
    ``iterations`` and ``seconds`` count every pass; ``history`` is the last pass's.
    ``flags`` lists skipped samples and weak directions (e.g. collinear points:
    translation along their line cannot be recovered); ``observability`` is the analysis
    at ``T_init``.
    """
    p = resolve(RefineParams, params, overrides)
    obj = objective or Objective.from_params(p)
    _camera(calib)
    T_init = calib.T_cam_lidar if T_init is None else T_init
    T0 = check_rigid(T_init, "T_init", tol=1e-4)
    good, flags = _check_samples(list(samples))
    if not obj.edge and any(s.kind == "edge" for s in good):
        flags.append("road-edge samples ignored: the edge weight is 0")
        good = [s for s in good if s.kind != "edge"]
    if not good:
        raise ValueError("refine_extrinsics: no usable frame (every frame had no points or "
                         "an empty mask)")
    for f in flags:
        warnings.warn(f"refine_extrinsics: {f}", stacklevel=2)
    allp = np.vstack([s.points for s in good])
    sv = np.linalg.svd(allp - allp.mean(0), compute_uv=False) if len(allp) > 1 else np.zeros(3)
    if len(allp) < 3 or sv[1] < 1e-3 * max(sv[0], 1e-12):
        flags.append("points are collinear (or fewer than 3): translation along their line "
                     "and rotation about it are unobservable")
    res = _refine(good, calib, T0, p, obj, list(flags))
    if p.trim_px is None:
        return res
    n_pts = sum(len(s.points) for s in good if s.kind != "edge")
    kept, notes, iterations, seconds, passes = good, [], res.iterations, res.seconds, 1
    for k in range(p.trim_rounds):
        limit = p.trim_px / 2 ** k
        trimmed, dropped = _trim(kept, calib, res.T, limit)
        if not trimmed:
            break
        if not dropped:  # the same result: try the next, tighter threshold on it
            continue
        kept = trimmed
        notes.append(f"trimmed: {dropped} of {n_pts} obstacle points lay more than {limit:g} "
                     f"px from their mask after pass {passes} (loss {res.final_loss:.2f} px) "
                     f"and were left out of pass {passes + 1}")
        res = _refine(kept, calib, T0, p, obj, flags + notes)
        passes += 1
        iterations += res.iterations
        seconds += res.seconds
    res.iterations, res.seconds = iterations, seconds
    return res


def _trim(samples, calib, T, trim_px: float):
    """The samples without the obstacle points farther than ``trim_px`` from their mask at
    ``T`` (samples left empty are dropped; road-edge samples are kept: their cost is
    robust already), and how many points were dropped."""
    torch = import_torch()
    obs = [s for s in samples if s.kind != "edge"]
    if not obs:
        return list(samples), 0
    K, width, height = _camera(calib)
    packed = PackedSamples(obs, width, height, distortion=getattr(calib, "distortion", None))
    with torch.no_grad():
        hd = packed.terms(torch.as_tensor(K), torch.as_tensor(np.asarray(T, np.float64)),
                          extras=False).hausdorff.numpy()
    sid = packed.sid.numpy()
    out, dropped = [s for s in samples if s.kind == "edge"], 0
    for i, s in enumerate(obs):
        ok = hd[sid == i] <= trim_px
        dropped += int((~ok).sum())
        if ok.all():
            out.append(s)
        elif ok.any():
            out.append(dataclasses.replace(
                s, points=s.points[ok],
                rings=None if s.rings is None else np.asarray(s.rings)[ok]))
    return out, dropped


class _Bounds:
    """The set a correction xi must stay in: along each weak direction (columns of
    ``weak``, scaled units) at most ``weak_max`` steps; t_z of ``[R | nu] T0`` within
    ``tz_bound`` [m] of T0's; the trust region ``|omega| <= max_rot`` [rad],
    ``|nu| <= max_trans`` [m]. Each is convex and holds 0 (the start)."""

    def __init__(self, weak, weak_max, scale, tz_bound, t0, max_rot, max_trans,
                 tol: float = 1e-7):
        self.weak = np.asarray(weak, np.float64) if weak_max is not None else np.zeros((6, 0))
        self.weak_max, self.scale, self.tz_bound = weak_max, np.asarray(scale), tz_bound
        self.t0, self.max_rot, self.max_trans, self.tol = np.asarray(t0), max_rot, max_trans, tol

    def tz_move(self, xi) -> float:
        from ..geometry import so3_exp

        return float((so3_exp(xi[3:]) @ self.t0)[2] - self.t0[2] + xi[2])

    def inside(self, xi) -> bool:
        a = xi / self.scale
        return bool((np.abs(self.weak.T @ a) <= (self.weak_max or 0.0) + self.tol).all()
                    and (self.tz_bound is None or abs(self.tz_move(xi)) <=
                         self.tz_bound + self.tol)
                    and np.linalg.norm(xi[3:]) <= self.max_rot + self.tol
                    and np.linalg.norm(xi[:3]) <= self.max_trans + self.tol)

    def _tz_gradient(self, xi) -> np.ndarray:
        """d t_z / d xi at xi: 1 along nu_z, numerically along omega (R(omega) t0)."""
        g = np.zeros(6)
        g[2] = 1.0
        for k in range(3, 6):
            h = np.zeros(6)
            h[k] = 1e-6
            g[k] = (self.tz_move(xi + h) - self.tz_move(xi - h)) / 2e-6
        return g

    def _slabs(self, xi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows C (scaled units) and limits lo <= C a <= hi of the linear bounds: each weak
        direction, and t_z linearised at xi (exact in nu, first order in omega)."""
        rows, lo, hi = [], [], []
        for w in self.weak.T:
            rows.append(w)
            lo.append(-self.weak_max)
            hi.append(self.weak_max)
        if self.tz_bound is not None:
            g = self._tz_gradient(xi)
            off = self.tz_move(xi) - g @ xi
            rows.append(g * self.scale)
            lo.append(-self.tz_bound - off)
            hi.append(self.tz_bound - off)
        return np.array(rows).reshape(-1, 6), np.array(lo), np.array(hi)

    @staticmethod
    def _nearest(a0, C, lo, hi) -> np.ndarray:
        """The point of {a : lo <= C a <= hi} nearest to a0 (Euclidean): the best of the
        KKT candidates of every active set (a handful of rows: weak directions + t_z)."""
        best, best_d = np.zeros_like(a0), np.inf  # 0 (the start) is always feasible
        for sides in itertools.product((0, -1, 1), repeat=len(C)):
            act = [j for j, sd in enumerate(sides) if sd]
            a = a0
            if act:
                A = C[act]
                d = np.array([lo[j] if sides[j] < 0 else hi[j] for j in act])
                a = a0 - A.T @ (np.linalg.pinv(A @ A.T) @ (A @ a0 - d))
            v = C @ a
            if (v >= lo - 1e-9).all() and (v <= hi + 1e-9).all():
                dist = float(np.sum((a - a0) ** 2))
                if dist < best_d:
                    best, best_d = a, dist
        return best

    def project(self, xi, rounds: int = 4) -> tuple[np.ndarray, bool]:
        """xi moved into the set, and whether it got there.

        The linear bounds are met together by an exact projection (the weak directions and
        t_z are nearly parallel: projecting onto one after the other zigzags and need not
        arrive), t_z re-linearised ``rounds`` times; then one factor for all of xi meets the
        trust region (it keeps every slab, which holds 0); a last shrink towards 0 absorbs
        what the linearisation missed.
        """
        xi = np.array(xi, np.float64)
        if self.inside(xi):
            return xi, True
        a0, x = xi / self.scale, xi.copy()
        for _ in range(rounds):
            C, lo, hi = self._slabs(x)
            if not len(C):
                break
            x = self._nearest(a0, C, lo, hi) * self.scale
        f = min(1.0, self.max_rot / max(np.linalg.norm(x[3:]), 1e-300),
                self.max_trans / max(np.linalg.norm(x[:3]), 1e-300))
        x = x * f
        if not self.inside(x):  # the start is inside: bisect on the segment towards it
            t_in, t_out = 0.0, 1.0
            for _ in range(40):
                t = 0.5 * (t_in + t_out)
                t_in, t_out = (t, t_out) if self.inside(t * x) else (t_in, t)
            x = t_in * x
        return x, self.inside(x)


def _refine(good, calib, T0, p: RefineParams, obj: Objective, flags: list) -> RefineResult:
    """One pass of :func:`refine_extrinsics` on checked samples."""
    torch = import_torch()
    batch, seed, schedule = p.batch, p.seed, p.schedule
    lr_rot, lr_trans, max_iters, eval_every = p.lr_rot, p.lr_trans, p.max_iters, p.eval_every
    K, width, height = _camera(calib)
    t_start = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    packed, edges = pack(good, width, height, getattr(calib, "distortion", None))
    ob = observability(packed, calib, T0, min_shift_px=p.min_shift_px, edges=edges)
    how = "left free" if p.weak_max is None else \
        "kept at T_init" if p.weak_max == 0 else f"within {p.weak_max:g} steps of T_init"
    flags += [f"unobservable ({how}): {d}" for d in ob.unobservable]
    scale = torch.as_tensor(ob.scale)
    weak_all = torch.as_tensor(ob.weak)
    t0 = T0[:3, 3]
    # t_z of T = [R | nu] T0 is (R t0 + nu)_z: near xi = 0 its gradient in xi is g.
    sigma_tz = ob.sigma_of([0.0, 0.0, 1.0, t0[1], -t0[0], 0.0])
    tz_bound = None if p.tz_sigmas is None else p.tz_sigmas * min(sigma_tz, 100.0)
    if tz_bound is not None:
        flags.append(f"t_z (along the optical axis) kept within {100 * tz_bound:.2f} cm of "
                     f"T_init ({p.tz_sigmas:g} x its 1-sigma of {100 * sigma_tz:.2f} cm per "
                     "px)")
    bounds = _Bounds(ob.weak, p.weak_max, ob.scale, tz_bound, t0, np.radians(p.max_rot_deg),
                     p.max_trans_m)
    Kt = torch.as_tensor(K)
    T0t = torch.as_tensor(T0)
    nu = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([{"params": [omega], "lr": lr_rot},
                            {"params": [nu], "lr": lr_trans}])
    from ..geometry import xi_to_matrix_torch

    def objective_at(xi, weights=None):
        val = obj(packed, Kt, xi_to_matrix_torch(xi) @ T0t, weights, edges)
        if p.prior and weak_all.shape[1]:
            val = val + p.prior * ((weak_all.T @ (xi / scale)) ** 2).sum()
        return val

    def full_loss(xi):
        with torch.no_grad():
            return float(objective_at(torch.as_tensor(xi)))

    init_loss = full_loss(np.zeros(6))
    res = RefineResult(T=T0.copy(), T_init=T0.copy(), initial_loss=init_loss,
                       final_loss=init_loss, flags=flags, observability=ob,
                       tz_bound_m=tz_bound,
                       weak_steps=np.zeros(ob.weak.shape[1]))
    best_loss, best_xi = init_loss, np.zeros(6)
    since_best = 0
    order: list[int] = []
    switch = max_iters // 2 if schedule == "rotation-first" else 0
    patience = p.patience
    n = packed.n if packed is not None else 0
    for it in range(1, max_iters + 1):
        opt.param_groups[1]["lr"] = 0.0 if it <= switch else opt.param_groups[1].get(
            "lr_on", lr_trans)
        weights = None
        if batch is not None and batch < n:
            if len(order) < batch:
                order = list(rng.permutation(n))
            weights = torch.zeros(n, dtype=torch.float64)
            weights[[order.pop() for _ in range(batch)]] = 1.0
        batch_loss = objective_at(torch.cat([nu, omega]), weights)
        opt.zero_grad()
        batch_loss.backward()
        if not (torch.isfinite(nu.grad).all() and torch.isfinite(omega.grad).all()):
            flags.append(f"iteration {it}: non-finite gradient, stopped")
            break
        opt.step()
        with torch.no_grad():  # back into the trust region and the bounds, jointly
            xi_now, feasible = bounds.project(torch.cat([nu, omega]).numpy())
            nu.copy_(torch.as_tensor(xi_now[:3]))
            omega.copy_(torch.as_tensor(xi_now[3:]))
        res.history.append(float(batch_loss.detach()))
        res.params.append(xi_now)
        if it % eval_every == 0 or it == max_iters:
            fl = full_loss(xi_now)
            res.full_history.append((it, fl))
            # Only an iterate inside every bound may be returned (0, the start, is).
            if feasible and fl < best_loss - 1e-6:
                best_loss, best_xi, since_best = fl, xi_now, 0
            else:
                since_best += eval_every
            if since_best >= patience:
                opt.param_groups[0]["lr"] *= 0.5
                g1 = opt.param_groups[1]
                g1["lr_on"] = g1.get("lr_on", lr_trans) * 0.5
                since_best = 0
                if opt.param_groups[0]["lr"] < lr_rot * p.min_lr_factor:
                    if it <= switch:  # rotation phase done: start the joint phase
                        switch = it
                        opt.param_groups[0]["lr"] = lr_rot * 0.25
                        continue
                    res.converged = True
                    break
    res.iterations = len(res.history)
    res.T = xi_to_matrix(best_xi) @ T0
    res.xi = best_xi
    res.weak_steps = ob.weak_steps(best_xi)
    res.final_loss = best_loss
    res.seconds = time.perf_counter() - t_start
    if best_loss >= init_loss:
        res.flags.append("no improvement over T_init: T_init returned")
    return res
