"""The refinement's objective: samples packed once (:mod:`.loss`), the Hausdorff loss of a
``T_cam_lidar`` over them, and the weighted sum of its terms that the loop minimises.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..data.camera import Calibration
from ..optional import import_torch
from ..params import LOSSES, RefineParams
from .loss import ROBUST, PackedSamples

__all__ = ["pack_samples", "hausdorff_loss", "Objective"]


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

    Every weight and shape is a field of ``params`` (:class:`~smallobs_lite.params.
    RefineParams`: ``loss``, ``beta``, ``centre``, ``slack``, ``huber``, ``slack_beta``,
    ``edge``, ``edge_scale``, ``edge_rho``), read where it is used: a new term is a field
    there and its lines here.
    """

    params: RefineParams = field(default_factory=RefineParams)

    @classmethod
    def from_params(cls, p: RefineParams) -> Objective:
        return cls(p)

    @property
    def edge(self) -> float:
        """The road-edge term's weight (0: the term is off)."""
        return self.params.edge

    def __call__(self, packed: PackedSamples | None, K, T, weights=None,
                 edges: PackedSamples | None = None):
        torch = import_torch()
        total = torch.zeros((), dtype=torch.float64)
        if packed is not None:
            total = total + self._obstacles(packed, K, T, weights)
        p = self.params
        if p.edge and edges is not None:
            d = edges.terms(K, T, extras=False).hausdorff
            total = total + p.edge * ROBUST[p.edge_rho](d, p.edge_scale).mean()
        return total

    def _obstacles(self, packed, K, T, weights):
        torch = import_torch()
        p = self.params
        t = packed.terms(K, T, extras=bool(p.centre or p.slack))
        total = packed.reduce(t.hausdorff, p.loss, p.beta, weights)
        if p.centre and t.centre.numel():
            c = torch.nn.functional.huber_loss(t.centre, torch.zeros_like(t.centre),
                                               reduction="none", delta=p.huber)
            if weights is not None:
                w = weights[packed.sid[packed.seg_a]]
                c_mean = (c * w).sum() / w.sum().clamp(min=1e-12)
            else:
                c_mean = c.mean()
            total = total + p.centre * c_mean
        if p.slack and t.slack.numel():
            s = -p.slack_beta * t.slack
            if weights is not None:
                keep = weights[packed.sid] > 0
                s = s[keep]
            sm = (torch.logsumexp(s, 0) - np.log(s.numel())) / p.slack_beta
            total = total + p.slack * sm
        return total
