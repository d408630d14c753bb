"""The method on one frame (:func:`run_frame`) and on a sequence (:class:`Pipeline`).

One frame: breakpoints on each ring -> ground plane and road estimate -> small-obstacle
segments -> confidence map of the obstacle points (paper §III-B). A sequence adds temporal
propagation (§III-C): the :class:`Pipeline` object holds the history of past frames, so
frames must come in order; nothing is kept anywhere else (no module state).

Every stage takes its parameter object from :class:`smallobs_lite.params.MethodParams`;
the :class:`FrameResult` records them and each stage's time.

Explained in ``notebooks/02_breakpoint_geometry.ipynb`` (one frame) and
``notebooks/04_temporal_matching.ipynb`` (a sequence).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .data.camera import Calibration
from .data.truth import true_pose
from .lidar.breakpoints import RingScan, ring_scan, scan_heights
from .lidar.road import ROAD_METHODS, isolate_road, plane_needed
from .lidar.segments import Segments, mask_segments, obstacle_segments
from .maps.confidence import confidence_map
from .maps.temporal import PROPAGATORS
from .params import MethodParams, resolve

__all__ = ["FrameResult", "run_frame", "diagnose", "Pipeline", "MAP_KINDS"]

#: How a :class:`Pipeline` builds each frame's map: this scan only ("current"), or one of
#: the temporal propagations of :data:`smallobs_lite.maps.temporal.PROPAGATORS`: forward
#: projection of past detections by odometry (Table 5's baseline), template-matching
#: aggregation (the paper's).
MAP_KINDS = ("current",) + tuple(PROPAGATORS)


@dataclass
class FrameResult:
    """What :func:`run_frame` computes for one scan.

    Attributes
    ----------
    points : (N, 5) float32 the scan.
    obstacle_mask : (N,) bool the obstacle points.
    scan, plane, road, segments : the stages' outputs:
        :class:`~smallobs_lite.lidar.breakpoints.RingScan`, ground plane ``(a, b, c, d)``
        or None, (N,) bool road estimate, :class:`~smallobs_lite.lidar.segments.Segments`.
        For a mask-only ``detector``: plane and road None, the segments its mask's runs
        (:func:`~smallobs_lite.lidar.segments.mask_segments`).
    cmap : (H, W) float32 confidence map of this scan, or None without a calibration.
    temporal_map : (H, W) float32 after temporal propagation (set by :class:`Pipeline`
        for ``kind`` "forward" / "aggregation"), else None.
    params : the :class:`~smallobs_lite.params.MethodParams` used.
    timings : milliseconds per stage (``breakpoints``, ``plane``, ``road``, ``segments``,
        ``confidence``, ``temporal``) and ``total``.
    diagnostics : what to check before trusting the result (:func:`diagnose`): the ground
        plane's tilt [deg] and the sensor's height above it [m], ground points and the
        share of them the road estimate covers, the share of points in the camera's view,
        and ``warnings`` in words.
    """

    points: np.ndarray
    obstacle_mask: np.ndarray
    scan: RingScan | None
    plane: np.ndarray | None
    road: np.ndarray | None
    segments: Segments | None
    cmap: np.ndarray | None
    params: MethodParams
    timings: dict = field(default_factory=dict)
    temporal_map: np.ndarray | None = None
    diagnostics: dict = field(default_factory=dict)

    @property
    def obstacle_points(self) -> np.ndarray:
        """(K, 5) the points flagged as obstacle."""
        return self.points[self.obstacle_mask]

    @property
    def map(self) -> np.ndarray | None:
        """The map a network input uses: the propagated one when there is one."""
        return self.temporal_map if self.temporal_map is not None else self.cmap

    def summary(self) -> dict:
        """JSON-safe counts, timings and parameters (what the CLI prints and saves)."""
        out = {"points": int(len(self.points)),
               "obstacle_points": int(self.obstacle_mask.sum()),
               "segments": None if self.segments is None else len(self.segments),
               "road_points": None if self.road is None else int(self.road.sum()),
               "ground_plane": None if self.plane is None else [float(v) for v in self.plane],
               "timings_ms": {k: round(float(v), 3) for k, v in self.timings.items()},
               "diagnostics": self.diagnostics, "params": self.params.to_dict()}
        if self.cmap is not None:
            out["map_pixels_above_0.5"] = int((self.map > 0.5).sum())
        return out


#: Below this share of the ground points, the road estimate is reported as covering too
#: little road to trust "no obstacle found" (ground points include the flat off-road
#: ground: on the synthetic samples the road is 11-20 % of them).
MIN_ROAD_SHARE = 0.05
#: Below this share of the scan in the camera's view, the extrinsics are suspect.
MIN_IN_VIEW_SHARE = 0.01


_PLANE_REFUSED = "no plausible ground plane"


def diagnose(points, params: MethodParams, plane, road, calib=None, T_cam_lidar=None,
             fitted: bool = True, rs: RingScan | None = None) -> dict:
    """The checks :func:`run_frame` reports with every result (JSON-safe).

    * ``plane_tilt_deg``, ``sensor_height_m``: the ground plane (None when refused);
    * ``ground_points``: returns within ``plane_distance`` of it; ``road_share_of_ground``:
      the share of those the road estimate keeps (low: "no obstacle" means "no road");
    * ``in_view_share``: the share of the scan that projects into the image (with a
      calibration; near 0: wrong extrinsics or axis convention);
    * ``fitted``: False for a user detector (no plane was fitted, none is reported);
    * ``warnings``: each problem in words, with its likely cause
      (:func:`smallobs_lite.data.scan_problems` and
      :func:`smallobs_lite.lidar.road.check_ground_plane` included).

    ``rs``: the scan's ring scan, when one was made; where it holds every row, the heights
    the road estimate computed (:func:`~smallobs_lite.lidar.breakpoints.scan_heights`) are
    counted instead of computed again.

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    from .data.sequence import scan_problems
    from .geometry import project
    from .lidar.road import MIN_PLANE_POINTS, check_ground_plane, plane_candidates, plane_tilt_deg

    lp = params.lidar
    P = np.asarray(points)
    # A ring scan that holds every row: its float32 ranges bound every range, and the
    # road estimate's heights cover every point.
    whole = rs is not None and rs.index.size == len(P) > 0
    warn = scan_problems(P, "scan", range_bound=float(rs.range.max()) if whole else None)
    out = {"plane_tilt_deg": None, "sensor_height_m": None, "ground_points": None,
           "road_share_of_ground": None, "in_view_share": None}
    if plane is not None:
        out["plane_tilt_deg"] = round(plane_tilt_deg(plane), 3)
        out["sensor_height_m"] = round(float(plane[3]), 3)
        if whole:
            ground = np.zeros(len(P), bool)
            ground[rs.index] = np.abs(scan_heights(points, rs, plane)) < lp.plane_distance
        else:
            h = np.asarray(P[:, :3], np.float64) @ plane[:3] + plane[3]
            ground = np.abs(h) < lp.plane_distance
        out["ground_points"] = int(ground.sum())
        if road is not None and ground.any() and lp.road != "none":
            share = float((road & ground).sum() / ground.sum())
            out["road_share_of_ground"] = round(share, 4)
            if share < MIN_ROAD_SHARE:
                warn.append(f"the road estimate ({lp.road}) covers {share:.0%} of the ground "
                            "points: with so little road, few obstacles can be found (try "
                            "another LidarParams.road)")
    elif fitted and plane_needed(lp):
        few = plane_candidates(P, lp)[1].sum() < MIN_PLANE_POINTS
        warn += check_ground_plane(None, lp) if few else [
            _PLANE_REFUSED + " (see the ground_plane warning): no height gate, and the "
            "plane-based road estimates find no road"]
    if calib is not None and len(P):
        share = float(project(P, calib, T_cam_lidar=T_cam_lidar).valid.mean())
        out["in_view_share"] = round(share, 4)
        if share < MIN_IN_VIEW_SHARE:
            warn.append(f"only {share:.1%} of the points project into the image: check the "
                        "extrinsics and the axis convention (Calibration.from_K_R_t)")
    out["warnings"] = warn
    return out


def _points_of(frame) -> np.ndarray:
    pts = frame.points if hasattr(frame, "points") else frame
    P = np.asarray(pts)
    if P.ndim != 2 or P.shape[1] != 5:
        raise ValueError(f"frame: expected a Frame or (N, 5) points x,y,z,intensity,ring, got "
                         f"shape {P.shape}")
    return P


def _check_params(params) -> MethodParams:
    if params is None:
        return resolve(MethodParams, None, {})  # the shared (frozen) default: built once
    if not isinstance(params, MethodParams):
        raise TypeError(f"params: expected a MethodParams, got {type(params).__name__} (wrap "
                        "a stage's parameters: MethodParams(lidar=LidarParams(d_th=0.3)))")
    return params


def run_frame(frame, calib: Calibration | None = None, params: MethodParams | None = None, *,
              T_cam_lidar=None, detector=None, label=None) -> FrameResult:
    """The LiDAR stage and the confidence map of one frame.

    Parameters
    ----------
    frame : a :class:`~smallobs_lite.data.Frame` (from a sequence, a PCD or KITTI file) or
        an (N, 5) array of points.
    calib : the camera calibration; without it no map is made (``cmap`` is None).
    params : :class:`~smallobs_lite.params.MethodParams` (the paper's values by default).
    T_cam_lidar : extrinsics overriding ``calib.T_cam_lidar`` (e.g. refined ones).
    detector : None (the geometric detector of the paper) or a callable
        ``points -> (N,) bool`` obstacle mask (e.g. the RANSAC or Conv-1D baselines of
        :mod:`smallobs_lite.lidar.baselines`).
    label : the ground-truth label image, only for a road method that needs it
        (``params.lidar.road == "labels"``: an oracle for teaching; never for reported
        figures).

    Returns
    -------
    FrameResult. Identical to calling the stages one by one (``ring_scan``,
    ``isolate_road`` — the ground plane where the road method or the height gate needs it,
    then ``road_mask`` —, ``obstacle_segments``, ``confidence_map``) with the same
    parameters.

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    prm = _check_params(params)
    P = _points_of(frame)
    lp = prm.lidar
    t = {}
    t0 = time.perf_counter()
    if detector is None:
        rs = ring_scan(P, lp)
        t["breakpoints"] = (time.perf_counter() - t0) * 1e3
        cam = calib if calib is None or T_cam_lidar is None else \
            calib.with_extrinsics(T_cam_lidar)
        # plane None: refused, or not needed by this road method and height gate
        plane, road = isolate_road(P, lp, rs=rs, label=label, calib=cam, timings=t)
        t3 = time.perf_counter()
        seg = obstacle_segments(P, lp, rs=rs, road=road, plane=plane)
        t4 = time.perf_counter()
        mask = seg.mask
        t["segments"] = (t4 - t3) * 1e3
    else:
        plane = road = None
        mask = np.asarray(detector(P), dtype=bool)
        if mask.shape != (len(P),):
            raise ValueError(f"detector: expected a ({len(P)},) obstacle mask, got shape "
                             f"{mask.shape}")
        t1 = time.perf_counter()
        # The mask's runs give temporal propagation the segment ends it places ROIs at.
        rs = ring_scan(P, lp)
        seg = mask_segments(P, mask, lp, rs=rs)
        t4 = time.perf_counter()
        t.update(detector=(t1 - t0) * 1e3, segments=(t4 - t1) * 1e3)
    cmap = None
    if calib is not None:
        cmap = confidence_map(P[mask], calib, prm.confidence, T_cam_lidar=T_cam_lidar)
        t["confidence"] = (time.perf_counter() - t4) * 1e3
    t["total"] = (time.perf_counter() - t0) * 1e3
    diag = diagnose(P, prm, plane, road, calib, T_cam_lidar, rs=rs) if detector is None else \
        diagnose(P, prm, None, None, calib, T_cam_lidar, fitted=False) | {"detector": "user"}
    rs.memo.clear()  # the shared coordinates and heights: not kept with the result
    for w in diag["warnings"]:  # nothing silent (a refused plane has warned already)
        if not w.startswith(_PLANE_REFUSED):
            warnings.warn(f"run_frame: {w}", stacklevel=2)
    return FrameResult(points=P, obstacle_mask=mask, scan=rs, plane=plane, road=road,
                       segments=seg, cmap=cmap, params=prm, timings=t, diagnostics=diag)


class Pipeline:
    """The method on a sequence, frame after frame: ``pipe(frame, seq)`` -> the map.

    Parameters
    ----------
    kind : one of :data:`MAP_KINDS`: "current" (this scan only), "forward" (forward
        projection of past detections by odometry, :class:`ForwardProjector`) or
        "aggregation" (template matching, :class:`TemporalAggregator`; the paper's).
    params : :class:`~smallobs_lite.params.MethodParams`.
    calib : the calibration for frames given without a sequence; with a sequence, its
        own ``calib.json`` is used (and the extrinsics choice below).
    extrinsics : None (each sequence's ``T_cam_lidar``), ``"coarse"`` (its
        ``T_cam_lidar_coarse``), a (4, 4) array, or a dict ``{sequence name: (4, 4)}``
        (e.g. refined ones).
    detector : None (the geometric detector) or a callable ``points -> (N,) bool``, with
        every kind (its mask's runs are its segments: :func:`~smallobs_lite.lidar.
        segments.mask_segments`).
    poses : "odometry" (each frame's odometry) or "true" (the synthetic ground-truth
        poses, an upper bound for forward projection).

    The history of past frames lives in this object and is reset when the sequence
    changes (or by :meth:`reset`). Frames must come in order.

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """

    def __init__(self, kind: str = "current", params: MethodParams | None = None, *,
                 calib: Calibration | None = None, extrinsics=None, detector=None,
                 poses: str = "odometry"):
        if kind not in MAP_KINDS:
            raise ValueError(f"kind: expected one of {MAP_KINDS}, got {kind!r}")
        if poses not in ("odometry", "true"):
            raise ValueError(f"poses: expected 'odometry' or 'true', got {poses!r}")
        if not (extrinsics is None or (isinstance(extrinsics, str) and extrinsics == "coarse")
                or isinstance(extrinsics, dict) or np.shape(extrinsics) == (4, 4)):
            raise ValueError("extrinsics: expected None, 'coarse', a (4, 4) T_cam_lidar or a "
                             f"dict {{sequence name: T_cam_lidar}}, got {extrinsics!r}")
        self.kind, self.params, self.poses = kind, _check_params(params), poses
        self.extrinsics, self.detector = extrinsics, detector
        self.base_calib = calib
        self.calib = None if calib is None else self._with_extrinsics(calib, None)
        self.seq_path = None
        self.state = None
        if self.calib is not None:
            self._new_state()

    def _with_extrinsics(self, c: Calibration, seq) -> Calibration:
        ext = self.extrinsics
        where = f"{seq.path / 'calib.json'}" if seq is not None else "calib"
        if ext is None:
            return c
        if isinstance(ext, str):
            return c.with_extrinsics(c.coarse(where, " (extrinsics='coarse')"))
        if isinstance(ext, dict):
            if seq is None or seq.name not in ext:
                name = "(no sequence)" if seq is None else repr(seq.name)
                raise KeyError(f"extrinsics: no T_cam_lidar for sequence {name}"
                               + ("" if seq is None else f" ({seq.path})"))
            return c.with_extrinsics(np.asarray(ext[seq.name], dtype=np.float64))
        return c.with_extrinsics(np.asarray(ext, dtype=np.float64))

    def _new_state(self) -> None:
        propagator = PROPAGATORS.get(self.kind)  # "current": none
        self.state = None if propagator is None else \
            propagator.from_params(self.calib, self.params)

    def reset(self) -> None:
        """Forget the history (the next frame starts afresh)."""
        if self.state is not None:
            self._new_state()

    def _pose(self, frame, seq):
        if self.poses == "odometry":
            return getattr(frame, "pose", None)
        if seq is None:
            raise ValueError("poses='true' needs the sequence (its ground_truth/ folder)")
        return true_pose(seq, frame.index)

    def run(self, frame, seq=None, lidar: FrameResult | None = None) -> FrameResult:
        """The frame's :class:`FrameResult`, with ``temporal_map`` set for the temporal
        kinds. ``lidar``: this frame's :func:`run_frame` result with the same calibration
        and parameters, when it was already computed (several pipelines scored on the
        same frames share it)."""
        if seq is not None and self.seq_path != seq.path:
            self.seq_path = seq.path
            self.calib = self._with_extrinsics(seq.calibration, seq)
            self._new_state()
        if self.calib is None:
            raise ValueError("Pipeline: no calibration: pass calib= or the frame's sequence")
        if lidar is None:
            # The oracle road reads the frame's ground-truth label (teaching only).
            label = getattr(frame, "label", None) if \
                ROAD_METHODS[self.params.lidar.road].needs_label else None
            lidar = run_frame(frame, self.calib, self.params, detector=self.detector,
                              label=label)
        elif lidar.params != self.params:
            raise ValueError("lidar: that FrameResult was made with other parameters")
        if self.state is None:  # "current"
            return lidar
        t0 = time.perf_counter()
        tmap = self.state.propagate(lidar, frame.image, self._pose(frame, seq), frame.index)
        timings = dict(lidar.timings, temporal=(time.perf_counter() - t0) * 1e3)
        return FrameResult(points=lidar.points, obstacle_mask=lidar.obstacle_mask,
                           scan=lidar.scan, plane=lidar.plane, road=lidar.road,
                           segments=lidar.segments, cmap=lidar.cmap, params=lidar.params,
                           timings=timings, temporal_map=tmap,
                           diagnostics=lidar.diagnostics)

    def __call__(self, frame, seq=None) -> np.ndarray:
        """The frame's map (propagated for the temporal kinds)."""
        return self.run(frame, seq).map
