"""What a roof-mounted 16-ring LiDAR can see of small obstacles on a flat road: the
geometry behind the course's choice of rig.

A ring of elevation e on a sensor h metres above a flat road, tilted t degrees (positive
up), meets the road at ``h / tan(-(e + t))`` and passes ``h + D tan(e + t)`` above the road
at horizontal distance D. An obstacle of height H at distance D is hittable when one ring
passes between 0 and H there. At a 1.75 m roof mount the lowest VLP-16 ring that is still
above the road at 50 m (-1 deg) passes 0.88 m over it, so no small obstacle beyond about
35 m can be hit: the paper's obstacles found at 50 m need a lower mount, a downward tilt
or a road that rises.

Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
"""

from __future__ import annotations

import numpy as np

from ..data.rings import VLP16_ELEVATIONS_DEG

__all__ = ["RIGS", "COURSE_RIG", "RIG_HEIGHT_SPREAD", "ring_ground_distances", "ring_heights",
           "hittable_rings", "hit_fraction"]

#: Sensor rigs: (mount height above the road [m], tilt [deg], positive = nose up). "roof"
#: is a level roof mount like the paper's vehicle; "low" and "tilted" are where a 15 cm
#: obstacle at 40-50 m can be hit by some ring. The generator draws each sequence's
#: height within +-RIG_HEIGHT_SPREAD of the rig's.
RIGS = {"roof": (1.75, 0.0), "low": (1.0, 0.0), "tilted": (1.75, -1.0)}
RIG_HEIGHT_SPREAD = 0.075  # [m]

#: The rig of the synthetic course (samples and course data): the roof mount pitched 1 deg
#: nose-down, the one rig of the three that can hit a 15 cm obstacle both at 0-30 m and at
#: 40-50 m, where the paper reports detections (chapter 02, section 8, gives the table).
#: The camera is fixed to the LiDAR, so it looks down by the same degree.
COURSE_RIG = "tilted"


def ring_ground_distances(height: float, tilt_deg: float = 0.0,
                          elevations_deg=VLP16_ELEVATIONS_DEG) -> np.ndarray:
    """Horizontal distance [m] at which each ring meets a flat road (inf: never)."""
    e = np.radians(np.asarray(elevations_deg, np.float64) + tilt_deg)
    with np.errstate(divide="ignore"):
        return np.where(e < 0, height / np.tan(-e), np.inf)


def ring_heights(distance, height: float, tilt_deg: float = 0.0,
                 elevations_deg=VLP16_ELEVATIONS_DEG) -> np.ndarray:
    """(D, R) height [m] of each ring above the road at horizontal distances ``distance``."""
    d = np.atleast_1d(np.asarray(distance, np.float64))[:, None]
    e = np.radians(np.asarray(elevations_deg, np.float64) + tilt_deg)[None, :]
    return height + d * np.tan(e)


def hittable_rings(obstacle_height: float, distance, height: float, tilt_deg: float = 0.0,
                   elevations_deg=VLP16_ELEVATIONS_DEG) -> np.ndarray:
    """(D,) how many rings pass between the road and ``obstacle_height`` [m] at each
    horizontal distance: 0 means no ring can hit the obstacle there."""
    h = ring_heights(distance, height, tilt_deg, elevations_deg)
    return ((h >= 0) & (h <= obstacle_height)).sum(axis=1)


def hit_fraction(obstacle_height: float, band: tuple[float, float], height: float,
                 tilt_deg: float = 0.0, step: float = 0.05,
                 elevations_deg=VLP16_ELEVATIONS_DEG) -> float:
    """Share of the positions in a distance band [m] (sampled every ``step`` m) where at
    least one ring can hit an obstacle of ``obstacle_height`` [m]: the best a detector
    can do there, before any dropout or rule."""
    d = np.arange(band[0], band[1], step)
    return float(np.mean(hittable_rings(obstacle_height, d, height, tilt_deg,
                                        elevations_deg) > 0))
