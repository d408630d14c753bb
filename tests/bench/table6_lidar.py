"""The paper's Table 6 at the LiDAR level: how many test obstacles the confidence map
covers with the coarse, the refined and the true extrinsics, at sigma 5 and 7.

The extrinsics are refined as the ablation refines them (``python -m smallobs_lite
ablate``, the paper's protocol): once, from the coarse ones, on ``--frames-per-sequence``
evenly spaced labelled frames of every training sequence, pooled, with the package's
defaults. The maps of the test split are built from the LiDAR alone (``run_frame``, the
label-free road estimate); the synthetic per-pixel instances only score them. An instance
is covered when one of its pixels has confidence above 0.5
(:mod:`smallobs_lite.evaluation.maps`); the off-obstacle mass is the share of the map's
confidence outside every obstacle. The network-level Table 6 is the ablation's.

    python tests/bench/table6_lidar.py [--root DATA] [--frames-per-sequence 8]

Default data: the course set (``smallobs_lite.synth.course_data()``).
"""

from __future__ import annotations

import argparse
import time
import warnings

from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.evaluation.maps import coverage_by_band, format_coverage
from smallobs_lite.extrinsics.refine import axis_errors, pool_samples, refine_extrinsics
from smallobs_lite.params import ConfidenceParams, MethodParams
from smallobs_lite.pipeline import run_frame

AXES = ("pitch deg", "yaw deg", "roll deg", "x cm", "y cm", "z cm")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=None, help="dataset root (default: the course data)")
    ap.add_argument("--frames-per-sequence", type=int, default=8)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.root is None:
        from smallobs_lite.synth import course_data

        args.root = str(course_data())
    train = [load_sequence(p) for p in load_split(args.root, "train")]
    c = train[0].calibration
    t0 = time.perf_counter()
    samples = pool_samples(train, frames_per_sequence=args.frames_per_sequence)
    res = refine_extrinsics(samples, c, c.T_cam_lidar_coarse)
    print(f"refined once on {args.frames_per_sequence} frames of each of {len(train)} "
          f"training sequences ({len(samples)} samples, {time.perf_counter() - t0:.1f} s)")
    T = {"coarse": c.T_cam_lidar_coarse, "refined": res.T, "true": c.T_cam_lidar}
    print(f"{'error':<10}" + "".join(f"{a:>11}" for a in AXES))
    for name in ("coarse", "refined"):
        e = axis_errors(T[name], c.T_cam_lidar)
        print(f"{name:<10}" + "".join(f"{abs(v):>11.3f}" for v in e))

    def lidar_map(which: str, sigma: float):
        params = MethodParams(confidence=ConfidenceParams(sigma=sigma))
        return lambda fr, s: run_frame(fr, s.calibration, params, T_cam_lidar=T[which]).cmap

    maps = {f"{which}, sigma {s}": lidar_map(which, float(s))
            for which in ("coarse", "refined", "true") for s in (5, 7)}
    test = [load_sequence(p) for p in load_split(args.root, "test")]
    print(f"\ntest split: {len(test)} sequences, {sum(len(q) for q in test)} frames; "
          "share of visible obstacle instances covered, by distance band")
    print(format_coverage(coverage_by_band(test, maps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
