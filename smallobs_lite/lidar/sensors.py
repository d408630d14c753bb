"""Sensor profiles: what the LiDAR stage assumes of the sensor, said with every result.

The paper's detector (§III-B) was set for a Velodyne VLP-16: 16 rings 2 degrees apart,
a breakpoint threshold ``d_th`` of 0.4 m, a small obstacle narrower than 2 degrees. Its
values are range steps and angles, not ring counts, so they carry over to a denser
sensor: on the HDL-64E fixture (``smallobs_lite.synth.fixtures.hdl64_scan``, 64 lasers
with a real unit's per-laser offsets, walls, parked cars and 20 boxes) the stage run
with them flags no point off the boxes on any of five scans, with all 64 rings and with
the 9 VLP-16 rings that the HDL-64E covers (``python tests/bench/sensor_profiles.py``).
What a profile fixes is what differs between sensors:

* the ring count the data must have (a 64-ring file read as a VLP-16 is refused);
* the elevation table that recovers rings for a file without a ring field;
* ``hdl64-as-vlp16``: an emulation that keeps only the HDL-64E rings nearest the
  VLP-16's elevations (9 of 16 fall inside its field of view, +2 to -24.3 deg), to see
  the method with the paper's ring density on denser data.

``auto`` chooses from the data's ring count (the highest ring id + 1): 13 to 16 is a
VLP-16 (its top rings can be empty under open sky), 49 to 64 an HDL-64E, any other count
the ``generic`` profile (the file's own rings, no table). A named profile refuses a scan
with more rings than its sensor has.

Explained in ``notebooks/08_your_own_data.ipynb``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..data.rings import (
    HDL64E_ELEVATIONS_DEG,
    VLP16_ELEVATIONS_DEG,
    keep_rings,
    rings_closest_to,
)

__all__ = ["SensorProfile", "PROFILES", "SENSOR_CHOICES", "ring_count", "sensor_profile",
           "apply_profile"]


@dataclass(frozen=True)
class SensorProfile:
    """One sensor's facts as the LiDAR stage uses them.

    ``rings``: the ring count the data must have (None: any); ``elevations_deg``: the
    laser table [deg], lowest first, for rings recovered from elevation (None: none
    known); ``azimuth_step_deg``: the nominal step at 10 Hz [deg] (the stage measures
    its own from the scan); ``emulate_vlp16``: keep only the rings nearest the VLP-16's.
    """

    name: str
    label: str
    rings: int | None
    elevations_deg: tuple | None
    azimuth_step_deg: float | None
    emulate_vlp16: bool = False

    def kept_rings(self) -> np.ndarray | None:
        """The ring ids the emulation keeps, (K,) int64 ascending (None: all rings)."""
        if not self.emulate_vlp16:
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # apply_profile says what was left out
            return rings_closest_to(self.elevations_deg, VLP16_ELEVATIONS_DEG)

    def to_dict(self) -> dict:
        kept = self.kept_rings()
        return {"name": self.name, "label": self.label, "rings": self.rings,
                "azimuth_step_deg": self.azimuth_step_deg,
                "emulate_vlp16": self.emulate_vlp16,
                "kept_rings": None if kept is None else kept.tolist()}


#: The profiles by name. Azimuth steps: VLP-16 0.2 deg at 10 Hz (its manual); HDL-64E
#: about 0.17 deg (KITTI's 10 Hz files hold about 2,080 returns per laser and turn).
PROFILES = {
    "vlp16": SensorProfile("vlp16", "Velodyne VLP-16 (the paper's sensor)", 16,
                           tuple(VLP16_ELEVATIONS_DEG.tolist()), 0.2),
    "hdl64": SensorProfile("hdl64", "Velodyne HDL-64E (KITTI)", 64,
                           tuple(HDL64E_ELEVATIONS_DEG.tolist()), 0.17),
    "hdl64-as-vlp16": SensorProfile(
        "hdl64-as-vlp16", "Velodyne HDL-64E, emulating a VLP-16's rings", 64,
        tuple(HDL64E_ELEVATIONS_DEG.tolist()), 0.17, emulate_vlp16=True),
}
#: What ``--sensor`` accepts.
SENSOR_CHOICES = ("auto", *PROFILES, "generic")


def ring_count(points) -> int:
    """Number of rings of a scan: the highest ring id + 1 (0 for no points).

    Parameters
    ----------
    points : (N, 5) array_like, x, y, z, intensity, ring.
    """
    P = np.asarray(points)
    if P.ndim != 2 or P.shape[1] < 5:
        raise ValueError(f"points: expected shape (N, 5) with a ring column, got {P.shape}")
    return int(P[:, 4].max()) + 1 if len(P) else 0


def _generic(n: int) -> SensorProfile:
    return SensorProfile("generic", f"generic {n}-ring sensor (the file's rings, no "
                         "elevation table)", n, None, None)


def sensor_profile(name: str = "auto", points=None) -> tuple[SensorProfile, str]:
    """The profile ``name`` for a scan, and how it was chosen.

    Parameters
    ----------
    name : one of :data:`SENSOR_CHOICES`; ``auto`` chooses from the ring count of
        ``points``.
    points : (N, 5) the scan (needed by ``auto`` and ``generic``; with a named profile,
        its ring count is checked).

    Returns
    -------
    (SensorProfile, str): the profile and a phrase saying why it was chosen.
    """
    if name not in SENSOR_CHOICES:
        raise ValueError(f"--sensor: expected one of {', '.join(SENSOR_CHOICES)}, got "
                         f"{name!r}")
    n = None if points is None else ring_count(points)
    if name in ("auto", "generic"):
        if n is None:
            raise ValueError(f"sensor_profile({name!r}): give the scan's points to count "
                             "its rings")
        if name == "auto" and (12 < n <= 16 or 48 < n <= 64):
            prof = PROFILES["vlp16" if n <= 16 else "hdl64"]
            return prof, f"chosen from the data's {n} rings"
        return _generic(n), (f"chosen from the data's {n} rings" if name == "auto"
                             else "--sensor generic")
    prof = PROFILES[name]
    if n is not None and n > prof.rings:
        hint = (" (--sensor hdl64-as-vlp16 keeps the rings nearest a VLP-16's)"
                if n == 64 and name == "vlp16" else "")
        raise ValueError(f"--sensor {name}: the {prof.label} has {prof.rings} rings but "
                         f"the scan has {n}{hint}; use --sensor auto or generic")
    return prof, f"--sensor {name}"


def apply_profile(points, profile: SensorProfile) -> tuple[np.ndarray, str | None]:
    """The scan as the profile runs it, and a note when it changed.

    Only the emulation changes points: it keeps the rings nearest the VLP-16's
    elevations (by the profile's table) and renumbers them 0..K-1.

    Returns
    -------
    ((M, 5) float32 points, str or None): the note says how many rings were kept.
    """
    P = np.asarray(points, np.float32)
    if not profile.emulate_vlp16:
        return P, None
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        keep = rings_closest_to(profile.elevations_deg, VLP16_ELEVATIONS_DEG)
    out = keep_rings(P, keep)
    why = f" ({got[0].message})" if got else ""
    return out, (f"emulating a VLP-16: kept {keep.size} of {profile.rings} rings, "
                 f"{len(out)} of {len(P)} points{why}")
