"""Temporal propagation of confidences (paper §III-C): template-matching aggregation, and
the odometry forward-projection baseline of the paper's Table 5.

A sparse LiDAR misses most small obstacles in any one scan (chapter 01), but a recent
scan may have hit them. **Temporal aggregation** takes ROIs around each of the last ``k``
frames' LiDAR obstacle detections, finds them in the current RGB image by template matching
(OpenCV ``TM_CCOEFF_NORMED``), and where a match scores above the acceptance threshold and
the current map is weak there, pastes that frame's confidence patch at the match.
Odometry narrows the search: the ROI's LiDAR point, moved by the relative pose and
projected, predicts where the ROI lands; without odometry the search is centred on the
ROI's old pixel. **Forward projection** instead moves the old detections' 3D points with
the odometry and projects them: exact with perfect poses, smeared by real odometry noise.

Defined behaviour at the edges (each tested):

* first frame, or just after a reset: no history, the current map is returned unchanged;
* a frame without odometry: its search falls back to the wide window around the old pixel
  (aggregation), or it contributes nothing (forward projection needs a pose);
* a template cut by the image border: the ROI is skipped (a partial template would be
  compared with a differently-shaped window);
* a flat template (variance ~0 makes the normalised score undefined): skipped, and any
  non-finite score is treated as no match — NaN never reaches a map;
* a jump (relative motion above ``max_jump_m`` or ``max_jump_deg``, or a gap in frame
  numbers above ``max_frame_gap``): the history is cleared.

Explained in ``notebooks/04_temporal_matching.ipynb``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..data.camera import Calibration
from ..geometry import pixel_index, project, se3_inverse, so3_log
from ..params import ConfidenceParams, TemporalParams, resolve
from .confidence import splat_gaussians

__all__ = [
    "ROI", "HistoryFrame", "lidar_rois", "match_template", "TemporalAggregator",
    "ForwardProjector", "PROPAGATORS",
]


@dataclass
class ROI:
    """A region of interest around one LiDAR obstacle segment of a past frame."""

    uv: np.ndarray  # (2,) pixel centre (col, row) in that frame's image
    xyz: np.ndarray  # (3,) LiDAR-frame point [m] of the segment (its centroid)


@dataclass
class HistoryFrame:
    """What the aggregator keeps of a past frame."""

    index: int
    image: np.ndarray  # (H, W, 3) uint8
    cmap: np.ndarray  # (H, W) float32, that frame's own LiDAR confidence map
    rois: list[ROI]
    pose: np.ndarray | None  # T_world_lidar (odometry), or None
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # obstacle points


def lidar_rois(points: np.ndarray, segments, calib: Calibration,
               params: TemporalParams | None = None, *, T_cam_lidar=None) -> list[ROI]:
    """One ROI per obstacle segment that projects into the image (nearby ones merged).

    Parameters
    ----------
    points : (N, 5) the scan; segments : its :class:`~smallobs_lite.lidar.segments.Segments`.
    params : :class:`~smallobs_lite.params.TemporalParams`; segments whose centres are
        closer than ``merge_px`` [px] share one ROI.
    """
    merge_px = resolve(TemporalParams, params, {}).merge_px
    rois: list[ROI] = []
    if len(segments) == 0:
        return rois
    P = np.asarray(points, dtype=np.float64)
    # A segment's centre: midway between its first and last return (both on the obstacle).
    centres = (P[segments.first, :3] + P[segments.last, :3]) / 2.0
    pr = project(centres, calib, T_cam_lidar=T_cam_lidar)
    for c, uv, ok in zip(centres, pr.uv, pr.valid, strict=True):
        if not ok:
            continue
        if any(np.hypot(*(uv - r.uv)) < merge_px for r in rois):
            continue
        rois.append(ROI(uv=uv, xyz=c))
    return rois


def match_template(image: np.ndarray, template: np.ndarray, centre, radius: int,
                   min_std: float = TemporalParams.min_std):
    """Best ``TM_CCOEFF_NORMED`` match of ``template`` within ``radius`` px of ``centre``.

    Parameters
    ----------
    image : (H, W, 3) uint8 current image.
    template : (h, w, 3) uint8 with odd h, w.
    centre : (col, row) predicted centre [px]; radius : search half-width [px].
    min_std : templates flatter than this (grey-level std) have no defined normalised
        score and are refused.

    Returns
    -------
    (score, (col, row)) of the best match's centre, or (None, None) when the template is
    flat, the window is empty, or no finite score exists. Also returns the score map as a
    third element (for the notebook).
    """
    import cv2

    th, tw = template.shape[:2]
    if float(template.std()) < min_std:
        return None, None, None
    H, W = image.shape[:2]
    c, r = int(round(float(centre[0]))), int(round(float(centre[1])))
    hh, hw = th // 2, tw // 2
    r0, r1 = max(r - radius - hh, 0), min(r + radius + hh + 1, H)
    c0, c1 = max(c - radius - hw, 0), min(c + radius + hw + 1, W)
    if r1 - r0 < th or c1 - c0 < tw:
        return None, None, None
    window = image[r0:r1, c0:c1]
    scores = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
    scores = np.where(np.isfinite(scores), scores, -1.0).astype(np.float32)
    j = int(np.argmax(scores))
    y, x = divmod(j, scores.shape[1])
    best = float(scores[y, x])
    if best <= -1.0:
        return None, None, scores
    return best, (c0 + x + hw, r0 + y + hh), scores


def _relative(T_world_cur, T_world_past):
    """T_cur_past: maps points of the past LiDAR frame into the current one."""
    return se3_inverse(T_world_cur) @ T_world_past


def _is_jump(T_rel, max_m: float, max_deg: float) -> bool:
    return bool(np.linalg.norm(T_rel[:3, 3]) > max_m
                or np.degrees(np.linalg.norm(so3_log(T_rel[:3, :3]))) > max_deg)


class _History:
    def __init__(self, params: TemporalParams):
        self.history = int(params.history)
        self.buf: deque[HistoryFrame] = deque(maxlen=max(1, self.history))
        self.max_jump_m, self.max_jump_deg = params.max_jump_m, params.max_jump_deg
        self.max_frame_gap = params.max_frame_gap
        self.resets = 0

    def check(self, index: int, pose) -> None:
        """Clear the history on a jump in frame numbers or in pose."""
        if not self.buf:
            return
        last = self.buf[-1]
        jump = index - last.index > self.max_frame_gap or index <= last.index
        if not jump and pose is not None and last.pose is not None:
            jump = _is_jump(_relative(pose, last.pose), self.max_jump_m, self.max_jump_deg)
        if jump:
            self.buf.clear()
            self.resets += 1


class TemporalAggregator:
    """Streaming temporal aggregation: call :meth:`step` once per frame, in order.

    Parameters
    ----------
    calib : the sequence Calibration (T_cam_lidar is used to place ROIs).
    params : :class:`~smallobs_lite.params.TemporalParams` (defaults from the authors'
        code where the paper gives none): ``history`` past frames searched (paper: 4),
        ``half`` the template half-size [px] (41 px square), ``threshold`` the acceptance
        score (TM_CCOEFF_NORMED), ``radius_odometry`` / ``radius_no_odometry`` the search
        half-widths [px] around the odometry prediction / the old pixel (pose missing or
        ``use_odometry`` off), ``weak`` (paste only where the current confidence at the
        match centre is below it); ``**overrides`` change fields.
    T_cam_lidar : extrinsics overriding ``calib.T_cam_lidar``.
    """

    def __init__(self, calib: Calibration, params: TemporalParams | None = None, *,
                 T_cam_lidar=None, **overrides):
        p = resolve(TemporalParams, params, overrides)
        self.params = p
        self.calib = calib
        self.T = calib.T_cam_lidar if T_cam_lidar is None else T_cam_lidar
        self.half, self.threshold, self.weak = int(p.half), float(p.threshold), float(p.weak)
        self.radius_odometry, self.radius_no_odometry = int(p.radius_odometry), int(
            p.radius_no_odometry)
        self.use_odometry, self.min_std = p.use_odometry, p.min_std
        self._h = _History(p)
        self.last_matches: list[dict] = []

    @classmethod
    def from_params(cls, calib: Calibration, params) -> TemporalAggregator:
        """Built from a :class:`~smallobs_lite.params.MethodParams` (its ``temporal``):
        the constructor every propagator of :data:`PROPAGATORS` shares."""
        return cls(calib, params.temporal)

    @property
    def resets(self) -> int:
        return self._h.resets

    def reset(self) -> None:
        self._h.buf.clear()

    def propagate(self, lidar, image: np.ndarray, pose=None,
                  index: int | None = None) -> np.ndarray:
        """The interface every propagator shares: this frame's map from its LiDAR result.

        Parameters
        ----------
        lidar : the frame's :class:`~smallobs_lite.pipeline.FrameResult` (its ``cmap``,
            ``points``, ``segments`` and obstacle points are used).
        image : (H, W, 3) uint8 the frame's image; pose : T_world_lidar or None;
        index : frame number.

        Returns
        -------
        (H, W) float32 the propagated map (:meth:`step`, ROIs from :func:`lidar_rois`).
        """
        rois = lidar_rois(lidar.points, lidar.segments, self.calib, self.params)
        return self.step(image, lidar.cmap, rois, pose, index, lidar.obstacle_points)

    def _predict(self, roi: ROI, past: HistoryFrame, pose):
        """Predicted centre in the current image and the search radius."""
        if self.use_odometry and pose is not None and past.pose is not None:
            T_rel = _relative(pose, past.pose)
            x = T_rel[:3, :3] @ roi.xyz + T_rel[:3, 3]
            pr = project(x[None], self.calib, T_cam_lidar=self.T)
            if pr.valid[0]:
                return pr.uv[0], self.radius_odometry, True
        return roi.uv, self.radius_no_odometry, False

    def step(self, image: np.ndarray, cmap: np.ndarray, rois: list[ROI], pose=None,
             index: int | None = None, points=None) -> np.ndarray:
        """Aggregate the past into the current map, then remember this frame.

        Parameters
        ----------
        image : (H, W, 3) uint8 current image; cmap : (H, W) its LiDAR confidence map.
        rois : the current frame's ROIs (:func:`lidar_rois`), kept for later frames.
        pose : T_world_lidar from odometry, or None.
        index : frame number (for gap detection); defaults to last + 1.

        Returns
        -------
        (H, W) float32 in [0, 1], never NaN.
        """
        H, W = cmap.shape
        if image.shape[:2] != (H, W):
            raise ValueError(f"image {image.shape[:2]} and cmap {cmap.shape} differ in size")
        if index is None:
            index = self._h.buf[-1].index + 1 if self._h.buf else 0
        self._h.check(index, pose)
        out = np.array(cmap, dtype=np.float32, copy=True)
        np.nan_to_num(out, copy=False, nan=0.0, posinf=1.0, neginf=0.0)
        h = self.half
        self.last_matches = []
        for past in list(self._h.buf)[::-1][: self._h.history]:
            for roi in past.rois:
                c, r = pixel_index(roi.uv[None])[0]
                if r - h < 0 or c - h < 0 or r + h >= H or c + h >= W:
                    continue  # template cut by the border: skipped
                template = past.image[r - h:r + h + 1, c - h:c + h + 1]
                centre, radius, with_odo = self._predict(roi, past, pose)
                score, loc, _ = match_template(image, template, centre, radius, self.min_std)
                rec = {"frame": past.index, "roi": (int(c), int(r)), "score": score,
                       "match": loc, "odometry": with_odo, "accepted": False}
                self.last_matches.append(rec)
                if score is None or score < self.threshold:
                    continue
                mc, mr = loc
                if out[mr, mc] >= self.weak:
                    continue  # the current map is not weak here
                patch = past.cmap[r - h:r + h + 1, c - h:c + h + 1]
                r0, c0 = mr - h, mc - h
                rr0, cc0 = max(r0, 0), max(c0, 0)
                rr1, cc1 = min(r0 + 2 * h + 1, H), min(c0 + 2 * h + 1, W)
                view = out[rr0:rr1, cc0:cc1]
                np.maximum(view, patch[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0], out=view)
                rec["accepted"] = True
        np.clip(out, 0.0, 1.0, out=out)
        if self._h.history > 0:
            self._h.buf.append(HistoryFrame(index=index, image=image, cmap=np.asarray(cmap),
                                            rois=list(rois), pose=pose,
                                            points=np.zeros((0, 3)) if points is None
                                            else np.asarray(points)[:, :3]))
        return out


class ForwardProjector:
    """The Table 5 baseline: move the last frames' obstacle points with odometry, project.

    Parameters
    ----------
    calib : Calibration.
    params : :class:`~smallobs_lite.params.TemporalParams` (``history``: past frames used,
        and the jump rules); ``**overrides`` change fields.
    confidence : :class:`~smallobs_lite.params.ConfidenceParams` of the splats (``sigma``).
    T_cam_lidar : extrinsics overriding ``calib.T_cam_lidar``.
    """

    def __init__(self, calib: Calibration, params: TemporalParams | None = None,
                 confidence: ConfidenceParams | None = None, *, T_cam_lidar=None,
                 **overrides):
        self.params = resolve(TemporalParams, params, overrides)
        self.confidence = resolve(ConfidenceParams, confidence, {})
        self.calib = calib
        self.T = calib.T_cam_lidar if T_cam_lidar is None else T_cam_lidar
        self._h = _History(self.params)

    @classmethod
    def from_params(cls, calib: Calibration, params) -> ForwardProjector:
        """Built from a :class:`~smallobs_lite.params.MethodParams` (its ``temporal`` and
        ``confidence``), as every propagator of :data:`PROPAGATORS`."""
        return cls(calib, params.temporal, params.confidence)

    def reset(self) -> None:
        self._h.buf.clear()

    def propagate(self, lidar, image: np.ndarray | None = None, pose=None,
                  index: int | None = None) -> np.ndarray:
        """The interface every propagator shares (:meth:`TemporalAggregator.propagate`):
        :meth:`step` with the frame's map and obstacle points; the image is not used."""
        return self.step(lidar.cmap, lidar.obstacle_points, pose, index)

    def step(self, cmap: np.ndarray, points: np.ndarray, pose=None,
             index: int | None = None) -> np.ndarray:
        """Current map plus the projections of the past frames' obstacle points."""
        if index is None:
            index = self._h.buf[-1].index + 1 if self._h.buf else 0
        self._h.check(index, pose)
        out = np.nan_to_num(np.array(cmap, dtype=np.float32, copy=True), nan=0.0)
        if pose is not None:
            moved = []
            for past in self._h.buf:
                if past.pose is None or len(past.points) == 0:
                    continue
                T_rel = _relative(pose, past.pose)
                moved.append(past.points @ T_rel[:3, :3].T + T_rel[:3, 3])
            if moved:
                P = np.vstack(moved)
                pr = project(P, self.calib, T_cam_lidar=self.T)
                ij = pixel_index(pr.uv[pr.valid])
                fwd = splat_gaussians(ij[:, 0], ij[:, 1], self.calib.width, self.calib.height,
                                      self.confidence)
                np.maximum(out, fwd, out=out)
        if self._h.history > 0:
            self._h.buf.append(HistoryFrame(index=index, image=np.zeros((0, 0, 3), np.uint8),
                                            cmap=np.zeros((0, 0), np.float32), rois=[],
                                            pose=pose, points=np.asarray(points)[:, :3]))
        return out


#: The temporal propagations, name -> class: each is built by ``from_params(calib,
#: method_params)`` and called once per frame, in order, by ``propagate(lidar, image, pose,
#: index) -> map``. :class:`~smallobs_lite.pipeline.Pipeline` adds "current" (no
#: propagation) to make its ``MAP_KINDS``.
PROPAGATORS = {"forward": ForwardProjector, "aggregation": TemporalAggregator}
