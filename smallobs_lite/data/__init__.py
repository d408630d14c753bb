"""The data model and readers: calibration, frames, sequences, PCD and KITTI files.

Explained in ``notebooks/00_setup_check.ipynb`` (data model) and
``notebooks/08_your_own_data.ipynb`` (real recordings).
"""

from .camera import (
    AXIS_CONVENTIONS,
    CALIB_FORMAT,
    SOD_PUBLISHED_K,
    T_CAM_LIDAR_AXES,
    Calibration,
    nearest_rotation,
    published_calibration,
)
from .kitti import KITTI_IMAGE_SIZE, read_kitti_calib, read_kitti_velodyne
from .pcd import PCD_ENCODINGS, read_pcd, write_pcd
from .rings import (
    HDL64E_ELEVATIONS_DEG,
    VLP16_ELEVATIONS_DEG,
    VLP16_FIRING_ORDER_DEG,
    VLP16_LASER_TO_RING,
    assign_rings,
    azimuth_deg,
    elevation_deg,
    keep_rings,
    ring_profile,
    rings_closest_to,
    rings_from_scan_order,
)
from .sequence import (
    SPLITS,
    Frame,
    Sequence,
    as_sequences,
    check_points,
    load_sequence,
    load_split,
    scan_problems,
    write_frame,
)

__all__ = [
    "CALIB_FORMAT", "SOD_PUBLISHED_K", "T_CAM_LIDAR_AXES", "AXIS_CONVENTIONS", "Calibration",
    "nearest_rotation",
    "published_calibration", "KITTI_IMAGE_SIZE", "read_kitti_calib", "read_kitti_velodyne",
    "PCD_ENCODINGS", "read_pcd", "write_pcd",
    "HDL64E_ELEVATIONS_DEG", "VLP16_ELEVATIONS_DEG", "VLP16_FIRING_ORDER_DEG",
    "VLP16_LASER_TO_RING", "assign_rings", "azimuth_deg", "elevation_deg", "keep_rings",
    "ring_profile", "rings_closest_to", "rings_from_scan_order",
    "SPLITS", "Frame", "Sequence", "check_points", "load_sequence", "load_split", "write_frame",
    "scan_problems", "as_sequences",
]
