"""How far an extrinsics estimate is from another: rotation [deg] and translation [cm],
per axis, and random perturbations to start a refinement from.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..geometry import se3_inverse, so3_log, xi_to_matrix

__all__ = ["extrinsic_error", "axis_errors", "perturb"]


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
