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
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..data.camera import Calibration
from ..geometry import check_rigid, xi_to_matrix
from ..optional import import_torch
from ..params import LOSSES, RefineParams, resolve
from .bounds import BOUND_TOL, Bounds
from .errors import axis_errors, extrinsic_error, perturb
from .loss import CROP_MARGIN, ROBUST, PackedSamples, distance_transform, pack
from .objective import Objective, _camera, hausdorff_loss, pack_samples
from .observability import Observability, observability
from .samples import (
    CalibSample,
    _check_samples,
    edge_sample,
    make_samples,
    pool_samples,
    same_rig,
)

# The refinement's pieces live by job (samples, errors, objective, bounds); their public
# names are importable from here too, where the chapters and the CLI take them.
__all__ = [
    "LOSSES", "CalibSample", "RefineResult", "make_samples", "edge_sample", "pool_samples",
    "same_rig", "extrinsic_error",
    "axis_errors", "perturb", "pack_samples", "hausdorff_loss", "Objective",
    "refine_extrinsics", "refusal_of", "RigRefinement", "refine_rig", "CROP_MARGIN",
    "ROBUST", "PackedSamples", "distance_transform",
]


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
    if res.tz_bound_m is not None and moved > res.tz_bound_m + BOUND_TOL:
        return (f"it moves t_z by {100 * moved:.2f} cm, more than the "
                f"{100 * res.tz_bound_m:.2f} cm that tz_sigmas = {refine.tz_sigmas:g} allows")
    return None


@dataclass
class RigRefinement:
    """What :func:`refine_rig` returns: one rig's refinement and what it was made from."""

    T_init: np.ndarray  # (4, 4) the start, T_cam_lidar
    samples: list  # the CalibSamples refined on (each names its ``sequence``)
    result: RefineResult | None  # None: no sample, so no refinement
    params: RefineParams

    @property
    def T(self) -> np.ndarray:
        """The refined T_cam_lidar, or the start when there was nothing to refine on."""
        return self.T_init if self.result is None else self.result.T

    @property
    def refusal(self) -> str | None:
        """Why ``T`` must not be used as a refinement (None: it may): :func:`refusal_of`
        the result, or that there was nothing to refine on."""
        if self.result is None:
            return "no sample: nothing was refined, T is the start"
        return refusal_of(self.result, self.params)

    @property
    def frames(self) -> dict[str, list[int]]:
        """The frames the samples came from, per sequence name."""
        used: dict[str, set[int]] = {}
        for s in self.samples:
            used.setdefault(s.sequence, set()).add(int(s.index))
        return {k: sorted(v) for k, v in used.items()}


def refine_rig(sequences, T_init=None, params: RefineParams | None = None, *, frames=None,
               frames_per_sequence: int | None = None, select: str = "detector",
               lidar=None) -> RigRefinement:
    """Refine one rig's ``T_cam_lidar`` from ``T_init`` on labelled frames of its
    sequences: samples (:func:`make_samples` for one sequence, :func:`pool_samples` for
    several or with ``frames_per_sequence``), then :func:`refine_extrinsics` with the
    first sequence's camera. What the ``calibrate`` command and the ablation run.

    Parameters
    ----------
    sequences : a Sequence or folder, or several of one rig (checked, :func:`same_rig`:
        the camera, and with ``T_init`` None the start too).
    T_init : (4, 4) the start; None: the sequences' shared coarse extrinsics when every
        one has them, else their shared ``T_cam_lidar``.
    params : :class:`~smallobs_lite.params.RefineParams` (default: its defaults).
    frames : frame numbers of a single sequence (None: all its labelled frames).
    frames_per_sequence, select, lidar : as :func:`pool_samples`.

    Returns a :class:`RigRefinement`; its ``result`` is None when no frame gave a sample.
    Check its ``refusal`` (None: ``T`` may be used) before using ``T``.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """
    import os

    from ..data import Sequence, as_sequences

    one = isinstance(sequences, (Sequence, str, os.PathLike))
    seqs = as_sequences([sequences] if one else sequences)
    p = params if params is not None else RefineParams()
    if frames is not None and frames_per_sequence is not None:
        raise ValueError("frames and frames_per_sequence: give one of them")
    if frames is not None and len(seqs) > 1:
        raise ValueError("frames: several sequences are pooled; use frames_per_sequence")
    if T_init is None:
        c = [q.calibration for q in seqs]
        start = "T_cam_lidar_coarse" if all(x.T_cam_lidar_coarse is not None for x in c) \
            else "T_cam_lidar"
        same_rig(c, "refine_rig", names=[str(q.path) for q in seqs], start=start)
        T_init = getattr(c[0], start)
    if len(seqs) > 1 or frames_per_sequence is not None:
        samples = pool_samples(seqs, frames_per_sequence=frames_per_sequence, select=select,
                               T_init=T_init, params=p, lidar=lidar)
    else:
        samples = make_samples(seqs[0], frames=frames, select=select, T_init=T_init,
                               params=p, lidar=lidar)
    result = refine_extrinsics(samples, seqs[0].calibration, T_init, p) if samples else None
    return RigRefinement(T_init=np.asarray(T_init, np.float64), samples=samples,
                         result=result, params=p)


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
    min_shift_px : directions of the correction along which one step (``params.OBSERVE_STEP``,
        0.1 deg / 2 cm) moves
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
    objective : an :class:`Objective` to minimise instead of the one of ``params`` (its
        own RefineParams decide ``loss``, ``beta``, ``centre``, ``slack``, ``huber``,
        ``slack_beta``, ``edge``, ``edge_scale``, ``edge_rho``).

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


def _bounds_of(packed, edges, calib, T0, p: RefineParams):
    """The observability at ``T0``, the bounds it sets (weak directions, t_z, the trust
    region), the bound on t_z [m] (None: none) and a flag line naming each bound."""
    ob = observability(packed, calib, T0, min_shift_px=p.min_shift_px, edges=edges)
    how = "left free" if p.weak_max is None else \
        "kept at T_init" if p.weak_max == 0 else f"within {p.weak_max:g} steps of T_init"
    flags = [f"unobservable ({how}): {d}" for d in ob.unobservable]
    t0 = T0[:3, 3]
    # t_z of T = [R | nu] T0 is (R t0 + nu)_z: near xi = 0 its gradient in xi is g.
    sigma_tz = ob.sigma_of([0.0, 0.0, 1.0, t0[1], -t0[0], 0.0])
    tz_bound = None if p.tz_sigmas is None else p.tz_sigmas * min(sigma_tz, 100.0)
    if tz_bound is not None:
        flags.append(f"t_z (along the optical axis) kept within {100 * tz_bound:.2f} cm of "
                     f"T_init ({p.tz_sigmas:g} x its 1-sigma of {100 * sigma_tz:.2f} cm per "
                     "px)")
    bounds = Bounds(ob.weak, p.weak_max, ob.scale, tz_bound, t0, np.radians(p.max_rot_deg),
                    p.max_trans_m)
    return ob, bounds, tz_bound, flags


class _Loss:
    """The objective at the correction xi (6,) [m, rad] from ``T0``, plus the prior's pull
    towards ``T0`` along the weak directions; ``full`` is it on every sample, as a float."""

    def __init__(self, obj: Objective, packed, edges, K, T0, ob: Observability,
                 prior: float):
        torch = import_torch()
        self.obj, self.packed, self.edges, self.prior = obj, packed, edges, prior
        self.Kt, self.T0t = torch.as_tensor(K), torch.as_tensor(T0)
        self.scale, self.weak = torch.as_tensor(ob.scale), torch.as_tensor(ob.weak)

    def __call__(self, xi, weights=None):
        from ..geometry import xi_to_matrix_torch

        val = self.obj(self.packed, self.Kt, xi_to_matrix_torch(xi) @ self.T0t, weights,
                       self.edges)
        if self.prior and self.weak.shape[1]:
            val = val + self.prior * ((self.weak.T @ (xi / self.scale)) ** 2).sum()
        return val

    def full(self, xi) -> float:
        torch = import_torch()
        with torch.no_grad():
            return float(self(torch.as_tensor(xi)))


class _Minibatches:
    """Sample weights of each step: None (every sample) unless ``batch`` is smaller than
    the ``n`` samples; then 1 on ``batch`` of them, drawn without replacement from a
    shuffled order that is redrawn when it runs short."""

    def __init__(self, n: int, batch: int | None, rng: np.random.Generator):
        self.n, self.batch, self.rng = n, batch, rng
        self.order: list[int] = []

    def weights(self):
        if self.batch is None or self.batch >= self.n:
            return None
        torch = import_torch()
        if len(self.order) < self.batch:
            self.order = list(self.rng.permutation(self.n))
        weights = torch.zeros(self.n, dtype=torch.float64)
        weights[[self.order.pop() for _ in range(self.batch)]] = 1.0
        return weights


def _refine(good, calib, T0, p: RefineParams, obj: Objective, flags: list) -> RefineResult:
    """One pass of :func:`refine_extrinsics` on checked samples."""
    torch = import_torch()
    batch, schedule = p.batch, p.schedule
    lr_rot, lr_trans, max_iters, eval_every = p.lr_rot, p.lr_trans, p.max_iters, p.eval_every
    K, width, height = _camera(calib)
    t_start = time.perf_counter()
    torch.manual_seed(p.seed)
    rng = np.random.default_rng(p.seed)
    packed, edges = pack(good, width, height, getattr(calib, "distortion", None))
    ob, bounds, tz_bound, bound_flags = _bounds_of(packed, edges, calib, T0, p)
    flags += bound_flags
    objective_at = _Loss(obj, packed, edges, K, T0, ob, p.prior)
    full_loss = objective_at.full
    nu = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([{"params": [omega], "lr": lr_rot},
                            {"params": [nu], "lr": lr_trans}])
    rot_group, trans_group = opt.param_groups
    init_loss = full_loss(np.zeros(6))
    res = RefineResult(T=T0.copy(), T_init=T0.copy(), initial_loss=init_loss,
                       final_loss=init_loss, flags=flags, observability=ob,
                       tz_bound_m=tz_bound,
                       weak_steps=np.zeros(ob.weak.shape[1]))
    best_loss, best_xi = init_loss, np.zeros(6)
    since_best = 0
    minibatches = _Minibatches(packed.n if packed is not None else 0, batch, rng)
    switch = max_iters // 2 if schedule == "rotation-first" else 0
    patience = p.patience
    # The translation's step size once it moves: with schedule "rotation-first" it is held
    # at 0 for the first phase, and halved with the rotation's when the loss stalls.
    lr_trans_on = lr_trans
    for it in range(1, max_iters + 1):
        trans_group["lr"] = 0.0 if it <= switch else lr_trans_on
        batch_loss = objective_at(torch.cat([nu, omega]), minibatches.weights())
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
                rot_group["lr"] *= 0.5
                lr_trans_on *= 0.5
                since_best = 0
                if rot_group["lr"] < lr_rot * p.min_lr_factor:
                    if it <= switch:  # rotation phase done: start the joint phase
                        switch = it
                        rot_group["lr"] = lr_rot * 0.25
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
