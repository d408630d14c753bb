"""The LiDAR stage under each sensor profile on the HDL-64E fixture: false obstacle points
per scan and box returns found.

The fixture (``smallobs_lite.synth.fixtures.hdl64_scan(boxes=True)``) is a KITTI-style
64-laser sweep with a real unit's per-laser offsets, on a flat road with walls 6-28 m
away, 8 parked cars and 20 boxes 20-40 cm wide, 5-25 m away, all around the car (many
of them off the road the stage isolates, so not every box can be found). Rings come from
the scan order, as ``read_kitti_velodyne`` recovers them. A false obstacle point is one
flagged anywhere off the boxes (road, walls, cars).

    python tests/bench/sensor_profiles.py [--seeds 5]
"""

from __future__ import annotations

import argparse

import numpy as np

import smallobs_lite as sol
from smallobs_lite.data.rings import rings_from_scan_order
from smallobs_lite.lidar.sensors import apply_profile, sensor_profile
from smallobs_lite.synth.fixtures import hdl64_scan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="fixture scans (seeds 0..N-1)")
    args = ap.parse_args(argv)
    rows = {}
    for seed in range(args.seeds):
        xyzr, truth, _, on_box = hdl64_scan(seed=seed, boxes=True)
        ring, why = rings_from_scan_order(xyzr)
        if why is not None:
            raise SystemExit(f"seed {seed}: rings from scan order refused: {why}")
        pts = np.column_stack([xyzr, ring]).astype(np.float32)
        for name in ("hdl64", "hdl64-as-vlp16"):
            prof, _ = sensor_profile(name, pts)
            run, note = apply_profile(pts, prof)
            keep = np.ones(len(pts), bool) if note is None else np.isin(ring,
                                                                        prof.kept_rings())
            m = sol.run_frame(run).obstacle_mask
            box = on_box[keep]
            r = rows.setdefault(name, {"false": [], "found": 0, "box": 0, "points": [],
                                       "rings_right": []})
            r["false"].append(int((m & ~box).sum()))
            r["found"] += int((m & box).sum())
            r["box"] += int(box.sum())
            r["points"].append(int(keep.sum()))
        rows.setdefault("rings", []).append(float(np.mean(ring == truth)))
    print(f"HDL-64E fixture, {args.seeds} scans; rings from scan order right: "
          + ", ".join(f"{v:.2%}" for v in rows.pop("rings")))
    print(f"{'profile':<16} {'points/scan':>12} {'false obstacle points/scan':>28} "
          f"{'box returns flagged':>20}")
    for name, r in rows.items():
        print(f"{name:<16} {np.mean(r['points']):>12.0f} "
              f"{np.mean(r['false']):>10.2f} (max {max(r['false'])}){'':>8} "
              f"{r['found']:>7} of {r['box']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
