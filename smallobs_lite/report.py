"""One recording through the method, written as files you can look at: what
``python -m smallobs_lite frame`` does.

For a single frame (a PCD file, a KITTI frame, a Small Obstacle Dataset frame) it writes

* ``overlay.png``: the image with the LiDAR points by range, the road estimate (green)
  and the obstacle points (magenta, large);
* ``confidence.png``: the confidence map laid over the image;
* ``segmentation.png`` (with a checkpoint): the network's classes over the image, and
  ``classes.png``, the classes themselves (uint8: 0 off-road, 1 road, 2 obstacle), both at
  the checkpoint's operating point;
* ``frame.json``: counts, diagnostics, timings, every parameter used and, with a
  checkpoint, the detected obstacles (box, pixels, mean probability, LiDAR returns on
  them and their range).

Images are drawn with OpenCV (no plotting library needed). The folder is written to a
temporary sibling and renamed when complete: a failure leaves nothing half-written.

Explained in ``notebooks/08_your_own_data.ipynb``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .data.labels import CLASS_COLOURS
from .geometry import pixel_index, project
from .params import LidarParams, MethodParams
from .pipeline import FrameResult, Pipeline, run_frame

__all__ = ["overlay_image", "confidence_image", "segmentation_image", "write_frame_report",
           "detected_obstacles"]

_CLASS_BGR = np.round(np.array(CLASS_COLOURS)[:, ::-1] * 255).astype(np.uint8)


def _bgr(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2BGR)


def overlay_image(image: np.ndarray, res: FrameResult, calib,
                  max_range: float = LidarParams.max_range) -> np.ndarray:
    """(H, W, 3) BGR uint8: points by range (turbo colours up to ``max_range`` m), road
    points ringed green, obstacle points as large magenta dots."""
    import cv2

    out = _bgr(image).copy()
    pr = project(res.points, calib)
    ij = pixel_index(pr.uv[pr.valid])
    rng = np.linalg.norm(res.points[pr.valid, :3].astype(np.float64), axis=1)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0]
    col = lut[np.clip(rng / max_range * 255, 0, 255).astype(np.uint8)]
    road = res.road[pr.valid] if res.road is not None else np.zeros(len(ij), bool)
    obst = res.obstacle_mask[pr.valid]
    for (c, r), bgr, on_road in zip(ij, col, road, strict=True):
        cv2.circle(out, (int(c), int(r)), 1, tuple(int(v) for v in bgr), -1)
        if on_road:
            cv2.circle(out, (int(c), int(r)), 3, (80, 200, 80), 1)
    for c, r in ij[obst]:
        cv2.circle(out, (int(c), int(r)), 5, (255, 0, 255), -1)
    n_obst = int(res.obstacle_mask.sum())
    _caption(out, f"{int(pr.valid.sum())} points in view, {n_obst} obstacle points "
                  f"(magenta), road estimate ringed green")
    return out


def _caption(img: np.ndarray, text: str) -> None:
    """White text on a dark band across the top: readable on a white sky too."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    width = img.shape[1]
    # As large as fits the width (up to 1.1 at 1280 px): a figure that shows the image at
    # half its size still shows a legible line.
    w1 = cv2.getTextSize(text, font, 1.0, 2)[0][0]
    scale = max(0.4, min(1.1 * width / 1280, 0.97 * (width - 20) / max(w1, 1)))
    thick = 2 if scale >= 0.5 else 1
    (w, h), base = cv2.getTextSize(text, font, scale, thick)
    band = img[:h + base + 14]
    band[:] = (band.astype(np.float32) * 0.35).astype(np.uint8)
    cv2.putText(img, text, (10, h + 7), font, scale, (255, 255, 255), thick, cv2.LINE_AA)


def confidence_image(image: np.ndarray, cmap: np.ndarray) -> np.ndarray:
    """(H, W, 3) BGR uint8: the map in the 'magma' colours, blended where it is > 0."""
    import cv2

    base = _bgr(image).astype(np.float32) * 0.55
    heat = cv2.applyColorMap((np.clip(cmap, 0, 1) * 255).astype(np.uint8),
                             cv2.COLORMAP_MAGMA).astype(np.float32)
    a = np.clip(cmap, 0, 1)[..., None]
    return (base * (1 - a) + heat * a).astype(np.uint8)


def segmentation_image(image: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """(H, W, 3) BGR uint8: the classes in :data:`smallobs_lite.data.labels.CLASS_COLOURS`
    (off-road grey, road purple, obstacle yellow, as the course draws them), blended over
    the image."""
    out = _bgr(image).astype(np.float32)
    col = _CLASS_BGR[np.clip(classes, 0, 2)].astype(np.float32)
    return (out * 0.5 + col * 0.5).astype(np.uint8)


def _maps_extrinsics(cfg: dict, calib, sequence: str | None):
    """Which T_cam_lidar builds a checkpoint's maps on this recording, and why.

    A run records its extrinsics choice: the rig's refined ones (one per sequence of its
    data), the coarse ones, or each sequence's calib.json. A recording the run never saw
    takes its own calibration; so does one whose calibration lacks the coarse extrinsics
    a coarse-trained run asks for."""
    ext = cfg.get("refined_T_cam_lidar") if cfg.get("extrinsics") == "refined" else None
    if isinstance(ext, dict):
        if sequence is not None and sequence in ext:
            return np.asarray(ext[sequence], np.float64), (
                f"the run's refined extrinsics of sequence {sequence}")
        return None, ("the recording's own calibration (the run's refined extrinsics are "
                      "those of its rig's sequences, not of this recording)")
    if cfg.get("extrinsics") == "coarse":
        if calib.T_cam_lidar_coarse is not None:
            return "coarse", "the recording's coarse extrinsics (T_cam_lidar_coarse)"
        return None, ("the recording's own calibration (the run was trained on coarse "
                      "extrinsics, which this calibration does not hold)")
    return None, "the recording's own calibration"


def _segment(frame, calib, checkpoint: Path, history_frames, sequence: str | None = None):
    """The network's (H, W) classes for this frame, the input kind it was trained on, its
    configuration, and which extrinsics built its maps."""
    from .evaluation.operating import classes_of, obstacle_probability
    from .segmenter.inputs import network_input
    from .segmenter.model import load_checkpoint
    from .segmenter.runs import checkpoint_threads, inputs_of, operating_point
    from .segmenter.train import predict_logits

    model, cfg = load_checkpoint(checkpoint)
    kw = inputs_of(cfg, str(checkpoint))
    kind = kw["input"]
    if kind == "rgb+cm+tp" and history_frames is None:
        raise ValueError(f"{checkpoint}: trained on rgb+cm+tp (temporal propagation), which "
                         "needs the frames before this one: give a sequence frame "
                         "(SEQUENCE --frame K), or a checkpoint trained on rgb or rgb+cm")
    cm, maps = None, None
    if kind != "rgb":
        # The checkpoint's own map parameters: its inputs were built with them.
        map_kind = "current" if kind == "rgb+cm" else kw["temporal"]
        ext, maps = _maps_extrinsics(cfg, calib, sequence)
        pipe = Pipeline(map_kind, kw["params"], calib=calib, extrinsics=ext)
        for past in history_frames if map_kind != "current" else ():
            pipe(past)
        cm = pipe(frame)
    x = network_input(frame.image, cm, kw["factor"])
    logits = predict_logits(model, x[None], threads=checkpoint_threads(cfg))[0]
    # At the operating point the run was selected at (chosen on its validation split).
    size = frame.image.shape[:2]
    p_obstacle, _ = obstacle_probability(logits, size)
    return classes_of(logits, size, operating_point(cfg, str(checkpoint))), p_obstacle, \
        kind, cfg, maps


def detected_obstacles(classes: np.ndarray, p_obstacle: np.ndarray, points: np.ndarray,
                       calib) -> list[dict]:
    """The predicted obstacles of a frame as data: one dict per 4-connected obstacle
    component of ``classes`` (largest first) with its box ``[x0, y0, x1, y1]`` [px,
    inclusive], ``pixels``, ``mean_probability`` (of the obstacle class) and the LiDAR
    returns that project onto it (``lidar_points`` and their ``range_m``: median,
    nearest)."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats((classes == 2).astype(np.uint8),
                                                        connectivity=4)
    comp = np.zeros(len(points), np.int64)
    if len(points):
        pr = project(points, calib)
        ij = pixel_index(pr.uv[pr.valid])
        comp[np.flatnonzero(pr.valid)] = lab[ij[:, 1], ij[:, 0]]
    rng = np.linalg.norm(np.asarray(points)[:, :3].astype(np.float64), axis=1) \
        if len(points) else np.zeros(0)
    mean_p = np.bincount(lab.ravel(), weights=p_obstacle.ravel(), minlength=n)
    out = []
    for c in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[c])
        r = rng[comp == c]
        out.append({"box": [x, y, x + w - 1, y + h - 1], "pixels": area,
                    "mean_probability": round(float(mean_p[c] / area), 4),
                    "lidar_points": int(len(r)),
                    "range_m": None if not len(r) else {
                        "median": round(float(np.median(r)), 3),
                        "nearest": round(float(r.min()), 3)}})
    return sorted(out, key=lambda o: -o["pixels"])


def write_frame_report(frame, calib, out_dir, params: MethodParams | None = None, *,
                       checkpoint=None, history_frames=None, source: str = "",
                       overwrite: bool = False, sequence: str | None = None,
                       sensor: dict | None = None) -> dict:
    """Run the method on ``frame`` and write the report folder ``out_dir``.

    Parameters
    ----------
    frame : a Frame (with an image when ``calib`` is given).
    calib : its Calibration, or None (LiDAR only: no images are drawn).
    params : :class:`~smallobs_lite.params.MethodParams`.
    checkpoint : a ``model.pt`` from ``train``: also ``segmentation.png``, built from the
        input kind and parameters the model was trained with (rgb+cm+tp needs
        ``history_frames``, the frames before this one, oldest first).
    source : what was read (kept in frame.json).
    overwrite : replace an existing ``out_dir``.
    sequence : the name of the sequence the frame belongs to, if any (a run's refined
        extrinsics are per sequence).
    sensor : the sensor profile the points were run with
        (:func:`smallobs_lite.lidar.sensors.sensor_profile`, as a dict; kept in frame.json).

    Returns the frame.json dict.
    """
    import cv2

    from .files import atomic_write_bytes, encode_image, staged_dir

    out = Path(out_dir).expanduser().resolve()
    if out.exists() and not overwrite:
        raise FileExistsError(f"--out {out}: exists (pass --overwrite to replace it)")
    res = run_frame(frame, calib, params)
    record = {"source": source, **({"sensor": sensor} if sensor else {}), **res.summary()}
    images, raw = {}, {}
    if calib is not None:
        img = frame.image
        images["overlay.png"] = overlay_image(img, res, calib, res.params.lidar.max_range)
        images["confidence.png"] = confidence_image(img, res.cmap)
    if checkpoint is not None:
        if calib is None:
            raise ValueError("--checkpoint needs a camera image and its calibration")
        classes, p_obs, kind, cfg, maps = _segment(frame, calib, Path(checkpoint),
                                                   history_frames, sequence)
        images["segmentation.png"] = segmentation_image(frame.image, classes)
        raw["classes.png"] = classes
        record["segmentation"] = {"checkpoint": str(checkpoint), "input": kind,
                                  "operating_point": cfg.get("operating_point"),
                                  "maps_extrinsics": maps,
                                  "pixels": {n: int((classes == i).sum()) for i, n in
                                             enumerate(("off-road", "road", "obstacle"))},
                                  "params": cfg.get("method"),
                                  "obstacles": detected_obstacles(classes, p_obs,
                                                                  frame.points, calib)}
    with staged_dir(out) as tmp:
        for name, bgr in images.items():
            ok, buf = cv2.imencode(".png", bgr)
            if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
                raise RuntimeError(f"PNG encoding of {name} failed")
            atomic_write_bytes(tmp / name, buf.tobytes())
        for name, classes in raw.items():  # uint8 0 off-road, 1 road, 2 obstacle
            atomic_write_bytes(tmp / name, encode_image(classes))
        record["files"] = sorted(list(images) + list(raw)) + ["frame.json"]
        atomic_write_bytes(tmp / "frame.json", (json.dumps(record, indent=1) + "\n").encode())
    return record
