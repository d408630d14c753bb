"""Camera intrinsics and LiDAR-camera extrinsics, and their ``calib.json`` file.

``calib.json`` (written by :meth:`Calibration.save`, read by :meth:`Calibration.load`)::

    {
      "format": "smallobs_lite.calib/1",
      "width": 1280,                      # image width [px]
      "height": 720,                      # image height [px]
      "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
      "distortion": [k1, k2, p1, p2, k3], # OpenCV order, or null (undistorted images)
      "T_cam_lidar": [[...4x4...]],       # LiDAR -> camera optical frame
      "T_cam_lidar_coarse": [[...]],      # optional rougher estimate (chapter 05), or null
      "source": "free text: where the numbers come from"
    }

Explained in ``notebooks/00_setup_check.ipynb``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import atomic_write_bytes
from ..geometry import check_rigid

__all__ = [
    "Calibration",
    "CALIB_FORMAT",
    "SOD_PUBLISHED_K",
    "T_CAM_LIDAR_AXES",
    "published_calibration",
    "AXIS_CONVENTIONS",
    "nearest_rotation",
]

CALIB_FORMAT = "smallobs_lite.calib/1"

#: Intrinsics of the ZED left camera hard-coded in the Small Obstacle Dataset authors'
#: scripts (the public release ships no calibration file), for 1280x720 images.
SOD_PUBLISHED_K = np.array(
    [[692.653256, 0.0, 629.321381], [0.0, 692.653256, 330.685425], [0.0, 0.0, 1.0]]
)

#: The pure axis change LiDAR (x fwd, y left, z up) -> camera optical (x right, y down,
#: z fwd): camera x = -lidar y, camera y = -lidar z, camera z = lidar x.
T_CAM_LIDAR_AXES = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


#: Axis conventions of the frame an extrinsic (R, t) maps LiDAR points into, as the
#: rotation from that frame to the camera optical frame (x right, y down, z forward):
#: ``"optical"`` — the optical frame itself (OpenCV, KITTI's Tr_velo_to_cam); ``"flu"`` —
#: a camera body frame x forward, y left, z up (ROS REP 103 ``camera_link``, many rig
#: calibration tools).
AXIS_CONVENTIONS = {"optical": np.eye(3), "flu": T_CAM_LIDAR_AXES[:3, :3].copy()}


def nearest_rotation(R, max_deviation: float = 0.05) -> np.ndarray:
    """The rotation matrix nearest ``R`` (Frobenius norm; SVD): re-orthonormalises a
    rotation whose entries were rounded. A reflection (det < 0) or a matrix farther than
    ``max_deviation`` (max |R R^T - I|) from any rotation is refused: that is not rounding.
    """
    R = np.asarray(R, dtype=np.float64)
    dev = float(np.abs(R @ R.T - np.eye(3)).max())
    if np.linalg.det(R) <= 0 or dev > max_deviation:
        raise ValueError(f"R: not a rotation with rounded entries (det {np.linalg.det(R):.3f}, "
                         f"max |R R^T - I| {dev:.3f}): check the matrix and its convention")
    U, _, Vt = np.linalg.svd(R)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _matrix(value, shape: tuple[int, int], name: str, source: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: field '{name}' is not a numeric matrix ({exc})") from None
    if arr.shape != shape:
        raise ValueError(f"{source}: field '{name}' must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{source}: field '{name}' contains NaN or inf")
    return arr


@dataclass
class Calibration:
    """Pinhole intrinsics + LiDAR->camera extrinsics for one sequence.

    Parameters
    ----------
    K : (3, 3) float64
        Intrinsic matrix [px]; ``K[2] == [0, 0, 1]``, positive focal lengths.
    T_cam_lidar : (4, 4) float64
        Rigid transform LiDAR -> camera optical frame [m].
    width, height : int
        Image size [px].
    distortion : (5,) float64 or None
        OpenCV ``k1 k2 p1 p2 k3``; None for undistorted (rectified) images.
    T_cam_lidar_coarse : (4, 4) float64 or None
        A rougher estimate of the same transform (e.g. from a marker calibration).
    source : str
        Where the numbers come from (kept in calib.json).
    """

    K: np.ndarray
    T_cam_lidar: np.ndarray
    width: int
    height: int
    distortion: np.ndarray | None = None
    T_cam_lidar_coarse: np.ndarray | None = None
    source: str = ""
    _origin: str = field(default="Calibration", repr=False, compare=False)

    def __post_init__(self) -> None:
        src = self._origin
        self.K = _matrix(self.K, (3, 3), "K", src)
        if np.abs(self.K[2] - [0.0, 0.0, 1.0]).max() > 1e-9 or abs(self.K[1, 0]) > 1e-9:
            raise ValueError(f"{src}: field 'K' must be upper triangular with last row [0, 0, 1]")
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise ValueError(f"{src}: field 'K' must have positive focal lengths fx, fy")
        for name in ("width", "height"):
            val = getattr(self, name)
            if isinstance(val, bool) or not float(val).is_integer() or val <= 0:
                raise ValueError(f"{src}: field '{name}' must be a positive integer, got {val!r}")
            setattr(self, name, int(val))
        self.T_cam_lidar = self._rigid(self.T_cam_lidar, "T_cam_lidar")
        if self.T_cam_lidar_coarse is not None:
            self.T_cam_lidar_coarse = self._rigid(self.T_cam_lidar_coarse, "T_cam_lidar_coarse")
        if self.distortion is not None:
            d = np.asarray(self.distortion, dtype=np.float64).reshape(-1)
            if d.size == 4:  # k1 k2 p1 p2 without k3 is common in ROS camera_info files
                d = np.append(d, 0.0)
            if d.size != 5:
                raise ValueError(
                    f"{src}: field 'distortion' must hold 5 values k1 k2 p1 p2 k3, got {d.size}"
                )
            if not np.all(np.isfinite(d)):
                raise ValueError(f"{src}: field 'distortion' contains NaN or inf")
            self.distortion = d

    def _rigid(self, T, name: str) -> np.ndarray:
        T = _matrix(T, (4, 4), name, self._origin)
        try:
            return check_rigid(T, name=f"{self._origin}: field '{name}'", tol=1e-4)
        except ValueError as exc:
            dev = np.abs(T[:3, :3] @ T[:3, :3].T - np.eye(3)).max()
            hint = (f"; its rotation is off orthonormal by {dev:.1e}, as rounded values are: "
                    "Calibration.from_K_R_t(..., orthonormalize=True) re-orthonormalises it"
                    if dev < 0.05 and np.linalg.det(T[:3, :3]) > 0 else "")
            raise ValueError(f"{exc} (not a rigid transform){hint}") from None

    @classmethod
    def from_K_R_t(cls, K, R, t, size: tuple[int, int], *, convention="optical",
                   inverse: bool = False, orthonormalize: bool = False,
                   **fields) -> Calibration:
        """A calibration from your own intrinsics and extrinsics.

        Parameters
        ----------
        K : (3, 3) intrinsics [px]; size : (width, height) [px].
        R, t : (3, 3) rotation and (3,) translation [m] of the extrinsics.
        convention : the frame (R, t) maps LiDAR points into: a name of
            :data:`AXIS_CONVENTIONS` (``"optical"``: x right, y down, z forward; ``"flu"``:
            x forward, y left, z up) or a (3, 3) rotation from that frame to the optical one.
        inverse : True when (R, t) map *camera* points into the LiDAR frame (the camera's
            pose in the LiDAR frame), as many calibration tools print it.
        orthonormalize : replace R by the nearest rotation (:func:`nearest_rotation`), for
            matrices whose entries were rounded; off by default, so that a wrong matrix is
            refused rather than silently changed.
        fields : ``distortion``, ``T_cam_lidar_coarse``, ``source`` (as the constructor).

        The LiDAR frame is x forward, y left, z up (the package's convention).

        Explained in ``notebooks/08_your_own_data.ipynb``.
        """
        R = _matrix(R, (3, 3), "R", "from_K_R_t")
        t = _matrix(np.ravel(t) if np.ndim(t) else t, (3,), "t", "from_K_R_t")
        if not (isinstance(size, (tuple, list)) and len(size) == 2):
            raise ValueError(f"size: expected (width, height) [px], got {size!r}")
        if orthonormalize:
            R = nearest_rotation(R)
        if isinstance(convention, str):
            if convention not in AXIS_CONVENTIONS:
                raise ValueError(f"convention: expected one of {sorted(AXIS_CONVENTIONS)} or "
                                 f"a (3, 3) rotation, got {convention!r}")
            C = AXIS_CONVENTIONS[convention]
        else:
            C = _matrix(convention, (3, 3), "convention", "from_K_R_t")
            if np.abs(C @ C.T - np.eye(3)).max() > 1e-6 or np.linalg.det(C) < 0.999:
                raise ValueError("convention: a (3, 3) convention must be a rotation (from "
                                 "your frame to the optical frame)")
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        if inverse:
            try:
                check_rigid(T, "R, t", tol=1e-4)
            except ValueError as exc:
                raise ValueError(f"{exc}; pass orthonormalize=True for rounded values") \
                    from None
            T = np.linalg.inv(T)
        A = np.eye(4)
        A[:3, :3] = C
        width, height = size
        fields.setdefault("source", f"from_K_R_t (convention {convention!r}, "
                                    f"inverse={inverse})")
        return cls(K=K, T_cam_lidar=A @ T, width=width, height=height,
                   _origin="from_K_R_t", **fields)

    # ------------------------------------------------------------------ conversions
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def coarse(self, where: str, why: str) -> np.ndarray:
        """``T_cam_lidar_coarse``, or a ``ValueError`` naming ``where`` (the calib.json)
        and ``why`` it is needed when the calibration has none."""
        if self.T_cam_lidar_coarse is None:
            raise ValueError(f"{where}: field 'T_cam_lidar_coarse' is absent{why}")
        return self.T_cam_lidar_coarse

    def with_extrinsics(self, T_cam_lidar) -> Calibration:
        """A copy with another ``T_cam_lidar`` (e.g. the coarse or a refined one)."""
        return Calibration(
            K=self.K.copy(),
            T_cam_lidar=T_cam_lidar,
            width=self.width,
            height=self.height,
            distortion=None if self.distortion is None else self.distortion.copy(),
            T_cam_lidar_coarse=self.T_cam_lidar_coarse,
            source=self.source,
        )

    def to_dict(self) -> dict:
        """The calib.json content as a plain dict."""

        def mat(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "format": CALIB_FORMAT,
            "width": self.width,
            "height": self.height,
            "K": mat(self.K),
            "distortion": mat(self.distortion),
            "T_cam_lidar": mat(self.T_cam_lidar),
            "T_cam_lidar_coarse": mat(self.T_cam_lidar_coarse),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: dict, origin: str = "calib.json") -> Calibration:
        """Build from a calib.json dict; errors name ``origin`` and the field."""
        if not isinstance(d, dict):
            raise ValueError(f"{origin}: expected a JSON object, got {type(d).__name__}")
        fmt = d.get("format", CALIB_FORMAT)
        if fmt != CALIB_FORMAT:
            raise ValueError(f"{origin}: field 'format' is {fmt!r}, expected {CALIB_FORMAT!r}")
        missing = [k for k in ("K", "T_cam_lidar", "width", "height") if k not in d]
        if missing:
            raise ValueError(f"{origin}: missing field(s) {', '.join(repr(m) for m in missing)}")
        unknown = set(d) - {
            "format", "width", "height", "K", "distortion",
            "T_cam_lidar", "T_cam_lidar_coarse", "source",
        }
        if unknown:
            raise ValueError(f"{origin}: unknown field(s) {sorted(unknown)} (typo?)")
        return cls(
            K=d["K"],
            T_cam_lidar=d["T_cam_lidar"],
            width=d["width"],
            height=d["height"],
            distortion=d.get("distortion"),
            T_cam_lidar_coarse=d.get("T_cam_lidar_coarse"),
            source=str(d.get("source", "")),
            _origin=origin,
        )

    @classmethod
    def load(cls, path) -> Calibration:
        """Read a calib.json file (format in the module docstring)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"calibration file not found: {path}")
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(d, origin=str(path))

    def save(self, path) -> Path:
        """Write calib.json atomically (temporary file, then rename)."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        atomic_write_bytes(path, text.encode("utf-8"))
        return path


def published_calibration() -> Calibration:
    """The fallback for a real Small Obstacle Dataset sequence, which has no calib.json.

    Intrinsics are the ones the dataset authors hard-coded (fx = fy = 692.65 px,
    cx = 629.32, cy = 330.69, 1280x720); the extrinsics are only the axis change
    LiDAR -> camera with zero translation, because the release publishes no extrinsics.
    Projections with it are approximate: refine it (chapter 05) before trusting overlays.
    """
    return Calibration(
        K=SOD_PUBLISHED_K.copy(),
        T_cam_lidar=T_CAM_LIDAR_AXES.copy(),
        width=1280,
        height=720,
        source="Small Obstacle Dataset published intrinsics; extrinsics = axis change only",
    )
