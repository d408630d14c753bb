"""The method's parameters: one frozen dataclass per stage, each default written once.

Every stage function takes its parameter object whole (``params=``); keyword overrides
(``ring_scan(points, d_th=0.2)``) are checked against the fields and applied with
:meth:`Params.replace`. The objects are saved as plain dicts (:meth:`Params.to_dict`) in
every checkpoint, every ``results/*.json`` and every CLI output, and read back with
:meth:`Params.from_dict`, which names any unknown or invalid field.

==================  ==========================================================  =======
class               stage                                                       paper
==================  ==========================================================  =======
LidarParams         breakpoints, road isolation, small-obstacle segments        §III-B
ConfidenceParams    Gaussian confidence maps                                    §III-B
TemporalParams      temporal propagation (template matching, forward proj.)     §III-C
RefineParams        Hausdorff refinement of the extrinsics                      §IV-C
TrainParams         training the compact segmenter                              §IV-D
BaselineParams      the RANSAC and Conv-1D LiDAR baselines (Table 4)              §VI
MethodParams        the four map-building stages together (what a map depends on)
==================  ==========================================================  =======

Each field's metadata holds its unit, a one-line meaning, the paper section where the paper
states a value, and (for the sliders of chapters 02-04) a ``(min, max, step)`` range.

Explained in ``notebooks/02_breakpoint_geometry.ipynb`` (how the stages are configured).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

from .optional import SEGMENTER_THREADS, check_threads

__all__ = [
    "Params",
    "LidarParams",
    "ConfidenceParams",
    "TemporalParams",
    "RefineParams",
    "TrainParams",
    "MethodParams",
    "BaselineParams",
    "ROAD_METHODS",
    "ENGINES",
    "LOSSES",
    "EDGE_RHOS",
    "describe",
]

#: The road estimates, name -> :class:`smallobs_lite.lidar.road.RoadMethod`: the table
#: ``LidarParams.road`` takes its choices from. Filled where the methods are written
#: (:mod:`smallobs_lite.lidar.road`, imported with the package); a new method is one
#: function and one :func:`~smallobs_lite.lidar.road.register_road_method` call. It lives
#: here because the stages import this module, not the other way round.
ROAD_METHODS: dict = {}
#: The measured azimuth step theta (when ``LidarParams.theta_deg`` is None): the median of
#: a ring's steps below AZIMUTH_STEP_MAX_DEG (larger ones are gaps, not steps), or
#: AZIMUTH_STEP_FALLBACK_DEG (a VLP-16 at 10 Hz) when a scan has none.
AZIMUTH_STEP_MAX_DEG = 1.0
AZIMUTH_STEP_FALLBACK_DEG = 0.2
#: The extrinsics' tolerance step (chapter 05's accuracy target): the observability
#: analysis scales the correction so that one unit is this much rotation or translation,
#: and ``RefineParams.min_shift_px`` and ``weak_max`` count in these steps.
OBSERVE_STEP_DEG = 0.1
OBSERVE_STEP_CM = 2.0
OBSERVE_STEP = f"{OBSERVE_STEP_DEG:g} deg / {OBSERVE_STEP_CM:g} cm"
#: Engines of :func:`smallobs_lite.lidar.breakpoints.ring_scan`.
ENGINES = ("auto", "numpy", "numba")
#: Per-sample reductions of the Hausdorff loss.
LOSSES = ("hard", "smooth", "mean")
#: Robust costs of the road-edge term (:data:`smallobs_lite.extrinsics.loss.ROBUST`).
EDGE_RHOS = ("saturating-l1", "geman-mcclure")


def _f(default, unit: str = "", doc: str = "", paper: str = "", slider=None, choices=None):
    """A dataclass field with its documentation in the metadata."""
    md = {"unit": unit, "doc": doc, "paper": paper}
    if slider is not None:
        md["slider"] = slider
    if choices is not None:  # a dict stays live: a table filled after this module loads
        md["choices"] = choices if isinstance(choices, dict) else tuple(choices)
    if isinstance(default, (list, dict)):
        raise TypeError("mutable default")
    return field(default=default, metadata=md)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_type(stage: str, f, v) -> None:
    """The value's type against the field's annotation, so that a string or a bare number
    where a pair is meant is named, not a TypeError deep in a stage."""
    t = str(f.type)
    if isinstance(v, Params) or t.endswith("Params"):
        return
    if v is None:
        if "None" not in t:
            raise ValueError(f"{stage}.{f.name}: must not be None")
        return
    if t.startswith("bool"):
        ok = isinstance(v, bool)
    elif t.startswith(("float", "int")):
        ok = _is_number(v) and (not t.startswith("int") or float(v).is_integer())
    elif t.startswith("tuple"):
        ok = isinstance(v, (tuple, list)) and all(_is_number(x) for x in v)
    elif t.startswith("str"):
        ok = isinstance(v, str)
    else:
        ok = True
    if not ok:
        raise ValueError(f"{stage}.{f.name}: expected {t.replace(' | None', ' or None')}, got "
                         f"{type(v).__name__} {v!r}")


class Params:
    """Shared behaviour of the parameter classes (frozen dataclasses)."""

    #: Name used in error messages and in saved dicts.
    stage: ClassVar[str] = "params"

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            _check_type(self.stage, f, v)
            choices = f.metadata.get("choices")
            if choices is not None and v not in choices:
                raise ValueError(f"{self.stage}.{f.name}: expected one of {tuple(choices)}, "
                                 f"got {v!r}")
            if isinstance(v, list):  # from JSON: tuples come back as lists
                object.__setattr__(self, f.name, tuple(v))
        self.validate()

    def validate(self) -> None:
        """Range checks of the fields; raise ``ValueError`` naming the field."""

    def _positive(self, *names: str, allow_none: bool = False) -> None:
        for n in names:
            v = getattr(self, n)
            if v is None and allow_none:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"{self.stage}.{n}: must be a positive number, got {v!r}")

    def replace(self, **changes):
        """A copy with some fields changed; an unknown name raises ``TypeError`` naming it."""
        if not changes:  # every stage call resolves its parameters: keep that free
            return self
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise TypeError(f"{self.stage}: unknown parameter(s) {unknown}; the fields are "
                            f"{sorted(known)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain dict (JSON-safe: tuples become lists, nested parameters dicts)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, Params) else (
                list(v) if isinstance(v, tuple) else v)
        return out

    @classmethod
    def from_dict(cls, d: dict | None, source: str = "params"):
        """Read back :meth:`to_dict`; missing fields take their defaults, unknown ones are
        refused (naming ``source`` and the field)."""
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a dict of {cls.stage} parameters, got "
                             f"{type(d).__name__}")
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ValueError(f"{source}: unknown {cls.stage} parameter(s) {unknown}")
        kw = {}
        for name, v in d.items():
            sub = _NESTED.get((cls, name))
            kw[name] = sub.from_dict(v, f"{source}.{name}") if sub is not None else v
        try:
            return cls(**kw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from None


@dataclass(frozen=True)
class LidarParams(Params):
    """The LiDAR stage: breakpoints on each ring, the road ahead, small-obstacle segments.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """

    stage: ClassVar[str] = "lidar"

    d_th: float = _f(0.4, "m", "breakpoint threshold: |measured - predicted range|",
                     "§III-B", slider=(0.05, 1.5, 0.05))
    theta_deg: float | None = _f(None, "deg", "azimuth step of the range prediction; None: "
                                 "the median step measured in the scan (0.2 for a VLP-16 at "
                                 "10 Hz)", "§III-B", slider=(0.05, 0.6, 0.01))
    gap_factor: float = _f(1.5, "", "a triplet is evaluated only when both its azimuth "
                           "steps are at most gap_factor * theta (a gap is not a step)")
    suppress_echoes: bool = _f(True, "", "clear the opposite-sign breakpoint that a range "
                               "step throws onto the next prediction")
    engine: str = _f("numpy", "", "numpy (the code to read, ~1 ms a sweep), numba (compiled, "
                     "identical flags, ~2x faster but 2-4 s to load once per process) or "
                     "auto (numba when it imports)", choices=ENGINES)
    road: str = _f("auto", "", "road estimate: auto (ground + curbs), curbs, ground, "
                   "labels (ORACLE: ground-truth labels, teaching only) or none",
                   "§III-B", choices=ROAD_METHODS)
    max_span_deg: float = _f(2.0, "deg", "a segment is a small obstacle when its azimuth "
                             "spread is below this", "§III-B", slider=(0.5, 6.0, 0.25))
    max_width_m: float | None = _f(None, "m", "also a small obstacle when its width (range "
                                   "x spread) is below this, whatever its spread: near the "
                                   "car a 30 cm obstacle spans more than 2 deg; None: the "
                                   "paper's rule alone (0.6 m flagged 0.34 instead of 0.33 "
                                   "of the hittable 0-10 m obstacles of the course's "
                                   "training split, tests/bench/detector_recall.py: no "
                                   "gain, so off)")
    road_start: str = _f("widest", "", "ground road estimate per ring: the widest asphalt "
                         "run within max_azimuth_deg (widest; finds the road off the forward "
                         "axis on bends, where the paper is silent) or the run walked from "
                         "straight ahead (ahead)", choices=("ahead", "widest"))
    max_azimuth_deg: float = _f(90.0, "deg", "the road ahead lies within this azimuth of "
                                "straight ahead")
    curb_height: tuple = _f((0.04, 0.30), "m", "a curb breakpoint lies this high above the "
                            "ground plane (min, max)")
    plane_distance: float = _f(0.08, "m", "inlier distance of the ground-plane fit")
    plane_radius: float = _f(40.0, "m", "the ground plane is fitted to the low points "
                             "within this horizontal radius")
    plane_iterations: int = _f(200, "", "RANSAC iterations of the ground-plane fit")
    plane_max_tilt_deg: float = _f(15.0, "deg", "ground-plane hypotheses whose normal leans "
                                   "further from the sensor's z axis are rejected (a wall or "
                                   "a building face is not the ground)")
    sensor_height: tuple = _f((0.3, 4.0), "m", "plausible height of the sensor above the "
                              "ground plane (min, max); outside it the plane is refused")
    max_range: float = _f(60.0, "m", "segments farther than this are dropped (the course "
                          "scores obstacles up to 60 m)")
    max_height: float | None = _f(0.6, "m", "a small obstacle stands at most this high "
                                  "above the ground plane; None: no gate (the paper relies "
                                  "on road isolation alone)")

    def validate(self) -> None:
        self._positive("d_th", "gap_factor", "max_span_deg", "max_azimuth_deg",
                       "plane_distance", "plane_radius", "plane_iterations", "max_range")
        self._positive("max_height", allow_none=True)
        if self.theta_deg is not None and not 0 < self.theta_deg < 10:
            raise ValueError(f"lidar.theta_deg: expected an azimuth step in (0, 10) deg or "
                             f"None, got {self.theta_deg!r}")
        sh = tuple(self.sensor_height)
        if len(sh) != 2 or not 0 <= sh[0] < sh[1]:
            raise ValueError(f"lidar.sensor_height: expected (min, max) with 0 <= min < max "
                             f"[m], got {self.sensor_height!r}")
        if not 0 < self.plane_max_tilt_deg <= 90:
            raise ValueError(f"lidar.plane_max_tilt_deg: expected an angle in (0, 90] deg, "
                             f"got {self.plane_max_tilt_deg!r}")
        ch = tuple(self.curb_height)
        if len(ch) != 2 or not 0 <= ch[0] < ch[1]:
            raise ValueError(f"lidar.curb_height: expected (min, max) with 0 <= min < max "
                             f"[m], got {self.curb_height!r}")

    def scan_key(self) -> tuple:
        """The fields a ring scan depends on (a scan made with other values is refused)."""
        return (self.d_th, self.theta_deg, self.gap_factor, self.suppress_echoes)


@dataclass(frozen=True)
class ConfidenceParams(Params):
    """Gaussian confidence maps around projected obstacle points.

    Explained in ``notebooks/03_confidence_maps.ipynb``.
    """

    stage: ClassVar[str] = "confidence"

    sigma: float = _f(5.0, "px", "standard deviation of each Gaussian at 1280x720 "
                      "(the paper compares 5 and 7)", "§III-B, Table 6",
                      slider=(1.0, 15.0, 0.5))
    combine: str = _f("max", "", "overlapping Gaussians: max (anchors stay 1) or sum "
                      "(clipped, the authors' code)", choices=("max", "sum"))
    radius: int | None = _f(None, "px", "patch half-size; None: ceil(3 sigma)")

    def validate(self) -> None:
        self._positive("sigma")
        self._positive("radius", allow_none=True)


@dataclass(frozen=True)
class BaselineParams(Params):
    """The LiDAR baselines the geometric detector is compared with (the paper's Table 4):
    RANSAC road-plane outliers and the Conv-1D point classifier
    (:mod:`smallobs_lite.lidar.baselines`). The paper gives neither's settings.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """

    stage: ClassVar[str] = "baselines"

    ransac_distance: float = _f(0.05, "m", "inlier distance of the RANSAC baseline's plane "
                                "fit to the road points")
    ransac_min_height: float = _f(0.05, "m", "an outlier of that plane is an obstacle point "
                                  "from this height above it (up to LidarParams.max_height)")
    ransac_iterations: int = _f(300, "", "hypotheses of that plane fit")
    conv1d_epochs: int = _f(15, "", "training epochs of the Conv-1D baseline")
    conv1d_lr: float = _f(3e-3, "", "its Adam learning rate")
    conv1d_width: int = _f(16, "channels", "its convolutions' channels")
    conv1d_val_fraction: float = _f(0.2, "", "the last share of its training scans held out "
                                    "to choose its decision threshold (best F1)")

    def validate(self) -> None:
        self._positive("ransac_distance", "ransac_iterations", "conv1d_epochs", "conv1d_lr",
                       "conv1d_width")
        if not 0.0 <= self.ransac_min_height:
            raise ValueError(f"baselines.ransac_min_height: expected >= 0, got "
                             f"{self.ransac_min_height}")
        if not 0.0 <= self.conv1d_val_fraction < 1.0:
            raise ValueError(f"baselines.conv1d_val_fraction: expected in [0, 1), got "
                             f"{self.conv1d_val_fraction}")


@dataclass(frozen=True)
class TemporalParams(Params):
    """Temporal propagation of the confidences (template matching; odometry baseline).

    Defaults follow the authors' code where the paper gives no value.

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """

    stage: ClassVar[str] = "temporal"

    history: int = _f(4, "frames", "past frames searched", "§III-C", slider=(0, 8, 1))
    half: int = _f(20, "px", "template half-size (41 px square)")
    threshold: float = _f(0.90, "", "acceptance score (TM_CCOEFF_NORMED)", "§III-C",
                          slider=(0.5, 1.0, 0.01))
    radius_odometry: int = _f(40, "px", "search half-width around the odometry prediction")
    radius_no_odometry: int = _f(150, "px", "search half-width around the old pixel when a "
                                 "pose is missing or odometry is off")
    weak: float = _f(0.5, "", "paste only where the current confidence at the match is "
                     "below this")
    use_odometry: bool = _f(True, "", "narrow the search with the relative pose")
    merge_px: float = _f(10.0, "px", "segments whose centres are closer share one ROI")
    min_std: float = _f(2.0, "grey levels", "flatter templates are refused (the normalised "
                        "score is undefined)")
    max_jump_m: float = _f(5.0, "m", "a larger relative motion clears the history")
    max_jump_deg: float = _f(15.0, "deg", "a larger relative rotation clears the history")
    max_frame_gap: int = _f(5, "frames", "a larger gap in frame numbers clears the history")

    def validate(self) -> None:
        if isinstance(self.history, bool) or not isinstance(self.history, int) \
                or self.history < 0:
            raise ValueError(f"temporal.history: must be an integer >= 0, got "
                             f"{self.history!r}")
        if not 0 < self.threshold <= 1:
            raise ValueError(f"temporal.threshold: expected a score in (0, 1], got "
                             f"{self.threshold!r}")
        self._positive("half", "radius_odometry", "radius_no_odometry", "merge_px",
                       "max_jump_m", "max_jump_deg", "max_frame_gap")


@dataclass(frozen=True)
class RefineParams(Params):
    """Hausdorff refinement of ``T_cam_lidar`` with Adam.

    Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
    """

    stage: ClassVar[str] = "refine"

    loss: str = _f("smooth", "", "per-sample reduction: hard (the paper's max), smooth "
                   "(log-mean-exp) or mean", "§IV-C, eq. 6", choices=LOSSES)
    beta: float = _f(0.5, "1/px", "sharpness of the smooth maximum")
    centre: float = _f(0.0, "", "weight of the segment-centre term (0: the paper's loss)")
    slack: float = _f(0.0, "", "weight of the vertical-slack term (0: the paper's loss)")
    huber: float = _f(2.0, "px", "where the centre term turns linear")
    slack_beta: float = _f(1.0, "1/px", "sharpness of the slack soft minimum")
    lr_rot: float = _f(2e-3, "rad", "Adam step size of the rotation (paper: 1e-5)",
                       "§IV-C")
    lr_trans: float = _f(5e-3, "m", "Adam step size of the translation")
    max_iters: int = _f(600, "", "iterations at most")
    batch: int | None = _f(None, "samples", "minibatch size; None: all samples every step")
    patience: int = _f(40, "iterations", "halve the step sizes after this many without "
                       "improvement")
    min_lr_factor: float = _f(0.02, "", "stop when the step size falls below this share "
                              "of the start")
    eval_every: int = _f(10, "iterations", "full-loss evaluation interval")
    schedule: str = _f("rotation-first", "", "rotation-first (the authors' code) or joint",
                       choices=("rotation-first", "joint"))
    max_rot_deg: float = _f(5.0, "deg", "trust region of the rotation correction")
    max_trans_m: float = _f(0.3, "m", "trust region of the translation correction")
    min_shift_px: float = _f(0.5, "px", "directions moving no point by this much per "
                             f"{OBSERVE_STEP} step are reported weak (unobservable)")
    # 5 steps (of OBSERVE_STEP) = 10 cm / 0.5 deg: how far a coarse calibration may be off
    # along a direction the data cannot see (the accuracy bench starts up to 10 cm away).
    # 1 step kept the truth out of reach from such starts (held-out reprojection p90
    # 3.25 px against 2.73; tests/bench/calibration_accuracy.py, chapter 05, "Going
    # further").
    weak_max: float | None = _f(5.0, "steps", "the correction moves at most this many "
                                f"{OBSERVE_STEP} steps along each weak direction (0: kept at "
                                "T_init; None: unbounded)")
    tz_sigmas: float | None = _f(1.0, "sigma", "the translation along the optical axis moves "
                                 "at most this many of its observability 1-sigma (per px of "
                                 "noise) from T_init; None: unbounded")
    prior: float = _f(0.0, "px", "weight of the quadratic pull towards T_init along the weak "
                      "directions, per step squared (0: none)")
    edge: float = _f(1.0, "", "weight of the road-edge term (0: the paper's loss alone)")
    trim_px: float | None = _f(10.0, "px", "a second pass leaves out the obstacle points "
                               "farther than this from their mask after the first (None: one "
                               "pass)")
    trim_rounds: int = _f(3, "", "trimming passes at most, each at half the previous "
                          "threshold (10, 5, 2.5 px): a first pass bends towards mis-paired "
                          "points, so they end nearer their mask than they lie at the truth")
    edge_scale: float = _f(8.0, "px", "the road-edge term's robust scale: an edge point "
                           "farther than this from the road boundary pulls less and less")
    # saturating-l1 resists a small shift with slope 1 per point, as the obstacle term pulls;
    # geman-mcclure's slope 2 d / scale vanishes there, so one false sample far away bent
    # pitch and t_y together (held-out reprojection p90, --trials 6: validation 1.61 px
    # against 1.82, training 2.51 against 2.87; tests/bench/calibration_accuracy.py).
    edge_rho: str = _f("saturating-l1", "", "the road-edge term's robust cost: saturating-l1 "
                       "(scale d / (d + scale): slope 1 near the boundary) or geman-mcclure "
                       "(scale d^2 / (d^2 + scale^2): slope 0 there)", choices=EDGE_RHOS)
    seed: int = _f(0, "", "seed of the minibatch order")
    radius_px: float = _f(40.0, "px", "samples: how far from an annotated obstacle a "
                          "detector point may project with T_init")
    pair: str = _f("instance", "", "samples: pair each point with its nearest obstacle "
                   "(instance) or one sample per frame against all obstacle pixels "
                   "(union, the paper's literal form)", choices=("instance", "union"))
    ambiguity_px: float = _f(25.0, "px", "samples: keep a point only when its nearest "
                             "obstacle is this much closer than the second nearest")
    # A single return cannot be told from a false breakpoint: on 16 course sequences
    # (coarse start) 8 of the 18 one-point samples lay on no obstacle, 1 of the 70 larger
    # ones (chapter 05, "Going further").
    min_points: int = _f(2, "", "samples with fewer points are left out")
    # Course rig (1.75 m, 1 deg nose-down): beyond 25 m only the ring of -1 deg still descends
    # to the road, meeting it at 50 m at a grazing 2 deg. On the training and validation
    # splits (coarse + 2 random starts) 5 of the 11 samples of >= 2 points beyond 38 m lay on
    # no obstacle, 2 of the 234 nearer than 30 m. Off by default: 35 m lowered the held-out
    # reprojection p90 of a fresh test set (seed 2) from 7.8 to 5.7 px, changed nothing on
    # train/val, and raised the sample data's pooled one from 1.9 to 5.7 px (22 -> 19
    # samples; chapter 05 section 8).
    max_range_m: float | None = _f(None, "m", "samples: detector points farther than this "
                                   "from the LiDAR are left out (None: all)")

    def validate(self) -> None:
        self._positive("radius_px", "min_points", "trim_rounds")
        self._positive("beta", "huber", "slack_beta", "lr_rot", "lr_trans", "max_iters",
                       "patience", "min_lr_factor", "eval_every", "max_rot_deg",
                       "max_trans_m", "min_shift_px")
        self._positive("batch", allow_none=True)
        self._positive("edge_scale")
        self._positive("trim_px", allow_none=True)
        self._positive("max_range_m", allow_none=True)
        for name in ("centre", "slack", "edge", "prior"):
            if getattr(self, name) < 0:
                raise ValueError(f"refine.{name}: a weight must be >= 0, got "
                                 f"{getattr(self, name)!r}")
        for name in ("weak_max", "tz_sigmas"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise ValueError(f"refine.{name}: expected a number >= 0 or None, got {v!r}")


@dataclass(frozen=True)
class TrainParams(Params):
    """Training the compact segmenter (Adam, cosine schedule, crops, selection on val).

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """

    stage: ClassVar[str] = "train"

    iters: int = _f(1000, "", "Adam steps")
    batch: int = _f(8, "crops", "crops (or frames) per step")
    lr: float = _f(2e-3, "", "learning rate (start of the cosine schedule)")
    schedule: str = _f("cosine", "", "cosine (to 0 at iters) or constant",
                       choices=("cosine", "constant"))
    eval_every: int = _f(50, "iterations", "validation interval (each one chooses the "
                         "operating point on validation and scores the iterate there)")
    crop: tuple | None = _f((64, 128), "px", "training crops (h, w) at the training "
                            "resolution; None: whole frames (64x128: 0.42x the step "
                            "time of the earlier 96x192, timed side by side; the "
                            "README's ablation section says how it was kept)")
    obstacle_share: float = _f(0.0, "", "share of the crops centred on an obstacle pixel "
                               "(0: uniform crops; the class weights are the one "
                               "rebalancing, as in the paper)")
    weighting: str = _f("log", "", "class weights: log (1 / ln(1.02 + p), the authors' "
                        "code) or none", choices=("log", "none"))
    select: str = _f("operating_point", "", "validation criterion of the kept iterate: "
                     "operating_point (IDR at the validation-calibrated operating point, "
                     "full resolution, within the false-component budget: scored as test "
                     "is), idr_iou (arg-max at network resolution: IDR and obstacle IoU), "
                     "f1 (IDR and 1 - iFDR: gameable) or idr (gameable)",
                     choices=("operating_point", "idr_iou", "f1", "idr"))
    budget: float = _f(1.5, "false components / frame", "false obstacle components per "
                       "validation frame allowed at the operating point (argued in "
                       "evaluation.operating)")
    select_after: float = _f(0.7, "", "share of the schedule after which iterates are "
                             "validated and eligible to be kept: the cosine learning rate "
                             "has fallen below a fifth of its peak there and the validation "
                             "curve has settled (0: every eval_every steps from the start)")
    ema: float = _f(0.0, "", "decay of an exponential moving average of the weights, "
                    "which is validated and kept instead of the raw ones (0: off)")
    warmup: int = _f(0, "iterations", "linear learning-rate warm-up before the schedule")
    map_dropout: float = _f(0.0, "", "share of the training crops whose confidence map is "
                            "zeroed (modality dropout; 4-channel inputs only)")
    widths: tuple = _f((16, 32, 48, 64), "channels", "encoder widths of the network "
                       "(24 frames/s at 320x180 on 2 cores; (16, 32, 64, 96) ran at 19)")
    paired_init: bool = _f(True, "", "a 4-channel network starts as the 3-channel one of the "
                           "same seed with zero weights on the map, so rows of a table are "
                           "paired (they differ only by what the map adds)")
    factor: int = _f(4, "", "downscaling of the inputs (4: 1280x720 -> 320x180)")
    threads: int = _f(SEGMENTER_THREADS, "", "torch CPU threads while training and "
                      "validating (default: the cores this process may use). On the CPU "
                      "the network depends on the count (float sums split across threads): "
                      "the same seed and the same count give the same network on one CPU "
                      "kind; the committed record was made with 2")

    def validate(self) -> None:
        self._positive("iters", "batch", "lr", "eval_every", "factor")
        check_threads(self.threads, "train.threads")
        if self.crop is not None:
            c = tuple(self.crop)
            if len(c) != 2 or min(c) < 8:
                raise ValueError(f"train.crop: expected (h, w) of at least 8x8 px or None, "
                                 f"got {self.crop!r}")
        for name in ("obstacle_share", "map_dropout", "select_after"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"train.{name}: expected a share in [0, 1], got "
                                 f"{getattr(self, name)!r}")
        if not 0 <= self.ema < 1:
            raise ValueError(f"train.ema: expected a decay in [0, 1), got {self.ema!r}")
        if self.budget <= 0:
            raise ValueError(f"train.budget: expected a positive number of false components "
                             f"per frame, got {self.budget!r}")
        if isinstance(self.warmup, bool) or not isinstance(self.warmup, int) or \
                self.warmup < 0:
            raise ValueError(f"train.warmup: expected a non-negative number of iterations, "
                             f"got {self.warmup!r}")


@dataclass(frozen=True)
class MethodParams(Params):
    """Everything a confidence map depends on: LiDAR stage, maps, temporal propagation."""

    stage: ClassVar[str] = "method"

    lidar: LidarParams = field(default_factory=LidarParams)
    confidence: ConfidenceParams = field(default_factory=ConfidenceParams)
    temporal: TemporalParams = field(default_factory=TemporalParams)

    def validate(self) -> None:
        for name, cls in (("lidar", LidarParams), ("confidence", ConfidenceParams),
                          ("temporal", TemporalParams)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"method.{name}: expected a {cls.__name__}, got "
                                 f"{type(getattr(self, name)).__name__}")


_NESTED: dict[tuple[type, str], type] = {
    (MethodParams, "lidar"): LidarParams,
    (MethodParams, "confidence"): ConfidenceParams,
    (MethodParams, "temporal"): TemporalParams,
}


_DEFAULTS: dict[type, Params] = {}


def resolve(cls: type, params, overrides: dict[str, Any]):
    """``params`` (an instance of ``cls`` or None for the defaults) with ``overrides``
    applied; a wrong type or an unknown override name raises naming the argument."""
    if params is None:
        params = _DEFAULTS.get(cls)
        if params is None:  # frozen: one shared default instance per class
            params = _DEFAULTS[cls] = cls()
    elif not isinstance(params, cls):
        raise TypeError(f"params: expected a {cls.__name__}, got {type(params).__name__}")
    return params.replace(**overrides)


def describe(params: Params) -> str:
    """A plain-text table of the fields: value, unit, paper section, meaning."""
    rows = []
    for f in fields(params):
        v = getattr(params, f.name)
        if isinstance(v, Params):
            rows.append(describe(v))
            continue
        md = f.metadata
        rows.append(f"{params.stage + '.' + f.name:<28} {v!s:<16} {md.get('unit', ''):<10} "
                    f"{md.get('paper', ''):<16} {md.get('doc', '')}")
    return "\n".join(rows)
