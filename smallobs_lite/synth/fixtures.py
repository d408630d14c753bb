"""Test fixtures in other sensors' layouts, made here (no download): a KITTI-style HDL-64E
scan stored laser by laser, and PCD files with and without a ring field.

They let the readers, ring recovery and 16-ring emulation be tested on realistic layouts:
a room with a flat floor 1.73 m below the sensor (KITTI's mount height), walls 6-28 m
away and small boxes on the floor; each of the 64 lasers has its own elevation, azimuth offset and
position offset from the sensor's origin, as a real unit's calibration has, and returns
drop out at random.

Explained in ``notebooks/08_your_own_data.ipynb``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.rings import HDL64E_ELEVATIONS_DEG

__all__ = ["hdl64_scan", "write_kitti_bin", "write_pcd_fixtures"]


def _room_ranges(dirs: np.ndarray, height: float, boxes, origin_z: float = 0.0,
                 wall=(17.0, 11.0, 0.0), cars=()) -> tuple[np.ndarray, np.ndarray]:
    """Ranges [m] along unit rays from ``origin_z`` above the sensor origin, in a room with
    a floor ``height`` below the origin, a wall whose distance varies with azimuth
    (``wall`` = mean, amplitude [m], phase: 6-28 m, as a street's buildings) and small
    ``boxes`` (azimuth, distance, half width) 25 cm tall on the floor; and which rays hit
    a box. ``cars`` (azimuth, distance, half width) are 1.5 m tall blocks near the sensor,
    which put a row's returns at a few metres."""
    horiz = np.hypot(dirs[:, 0], dirs[:, 1])
    az = np.arctan2(dirs[:, 1], dirs[:, 0])
    radius = wall[0] + wall[1] * np.sin(3 * az + wall[2])
    t = radius / np.maximum(horiz, 1e-9)
    t = np.minimum(t, np.where(dirs[:, 2] < 0, (height + origin_z) /
                               np.maximum(-dirs[:, 2], 1e-9), np.inf))
    for a0, dist, half in cars:
        near = np.abs(np.angle(np.exp(1j * (az - a0)))) < half / dist
        z_at = origin_z + dirs[:, 2] * dist / np.maximum(horiz, 1e-9)
        hit = near & (t * horiz > dist) & (z_at <= -height + 1.5) & (z_at >= -height)
        t = np.where(hit, dist / horiz, t)
    on_box = np.zeros(len(dirs), bool)
    for a0, dist, half in boxes:
        near = np.abs(np.angle(np.exp(1j * (az - a0)))) < half / dist
        z_at = origin_z + dirs[:, 2] * dist / np.maximum(horiz, 1e-9)
        hit = near & (t * horiz > dist) & (z_at <= -height + 0.25) & (z_at >= -height)
        t = np.where(hit, dist / horiz, t)
        on_box |= hit
    return t, on_box


def hdl64_scan(seed: int = 0, azimuth_step_deg: float = 0.17, dropout: float = 0.03,
               height: float = 1.73, offsets: bool = True, boxes: bool = False):
    """A KITTI-style HDL-64E sweep, stored laser after laser.

    A real unit's lasers do not start at the sensor's origin: its calibration holds, per
    laser, a vertical offset of about 20 cm and a horizontal one of about 2.6 cm. Seen
    from the origin, a laser's returns then climb in elevation as they come nearer (by
    about 2 degrees at 5 m, 0.4 at 30 m): ``offsets=True`` (default) draws them so.

    Returns
    -------
    xyzr : (N, 4) float32 x, y, z [m], reflectance in [0, 1], in file order (each laser one
        clockwise 360-degree sweep from behind the car, as KITTI stores them);
    ring : (N,) int64 the true ring of each point (0 = lowest laser);
    elevations : (64,) the unit's laser elevations [deg] (nominal table + offsets);
    on_box : (N,) bool, the returns on a box (only with ``boxes=True``).
    """
    rng = np.random.default_rng(seed)
    # A unit's lasers sit a few tenths of a degree off the nominal table; ring ids follow
    # the unit's own elevation order (0 = lowest).
    elev = HDL64E_ELEVATIONS_DEG + rng.normal(0, 0.2, 64)
    rank = np.argsort(np.argsort(elev, kind="stable"), kind="stable")
    az_off = rng.uniform(-3, 3, 64)
    # KITTI's files list the upper block first, each block top down (nominal order).
    order = np.concatenate([np.arange(63, 31, -1), np.arange(31, -1, -1)])
    vert = rng.uniform(0.18, 0.22, 64) if offsets else np.zeros(64)  # [m]
    horiz = rng.uniform(-0.026, 0.026, 64) if offsets else np.zeros(64)  # [m]
    # 20 boxes 20-40 cm wide, 5-25 m away; the wall's phase.
    box_list = [(rng.uniform(-np.pi, np.pi), rng.uniform(5, 25), rng.uniform(0.1, 0.2))
                for _ in range(20)]
    wall = (17.0, 11.0, rng.uniform(0, 2 * np.pi))
    cars = [(rng.uniform(-np.pi, np.pi), rng.uniform(3, 8), 2.0) for _ in range(8)]
    steps = int(round(360.0 / azimuth_step_deg))
    parts, rings, box = [], [], []
    for laser in order:
        a = np.radians(180.0 + az_off[laser] - azimuth_step_deg * np.arange(steps))
        e = np.radians(elev[laser])
        d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a),
                      np.full(steps, np.sin(e))], axis=1)
        # The beam starts at the laser: vert above the origin, horiz across the beam.
        o = np.stack([-np.sin(a) * horiz[laser], np.cos(a) * horiz[laser],
                      np.full(steps, vert[laser])], axis=1)
        t, on = _room_ranges(d, height, box_list, origin_z=vert[laser], wall=wall, cars=cars)
        t = t + rng.normal(0, 0.01, steps)
        keep = rng.random(steps) >= dropout
        refl = np.clip(0.3 + 0.1 * rng.normal(size=steps), 0, 1)
        parts.append(np.column_stack([o + d * t[:, None], refl])[keep])
        rings.append(np.full(int(keep.sum()), rank[laser]))
        box.append(on[keep])
    out = (np.concatenate(parts).astype(np.float32), np.concatenate(rings).astype(np.int64),
           np.sort(elev))
    return out + (np.concatenate(box),) if boxes else out


def write_kitti_bin(path, xyzr) -> Path:
    """Write a KITTI ``.bin`` scan (little-endian float32, 4 per point)."""
    from ..files import atomic_write_bytes

    path = Path(path).expanduser().resolve()
    arr = np.ascontiguousarray(np.asarray(xyzr, dtype="<f4"))
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"xyzr: expected shape (N, 4) x,y,z,reflectance, got {arr.shape}")
    atomic_write_bytes(path, arr.tobytes())
    return path


def write_pcd_fixtures(folder, points) -> dict[str, Path]:
    """A scan as two PCD files: ``with_ring.pcd`` (x y z intensity ring) and
    ``no_ring.pcd`` (x y z intensity: rings must then be recovered from elevation)."""
    from ..data.pcd import write_pcd

    folder = Path(folder).expanduser().resolve()
    P = np.asarray(points, np.float32)
    return {"with_ring": write_pcd(folder / "with_ring.pcd", P, encoding="binary"),
            "no_ring": write_pcd(folder / "no_ring.pcd", P[:, :4], encoding="binary")}
