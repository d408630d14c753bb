"""The paper's Table 6 at the LiDAR level: confidence-map coverage with coarse, refined and
true extrinsics, sigma 5 and 7 px, on the test split.

``--calibration pooled`` (default, the paper's protocol and the ablation's): the rig's
extrinsics are refined once, on ``--calib-frames`` labelled frames of each training
sequence (detector points near the annotated obstacles, plus the road-edge term), and
every test frame is scored. ``per-sequence``: each test sequence is refined on the first
half of its frames and scored on the second half, so the frames that calibrate are never
the frames that are scored.

    python tests/bench/table6_coverage.py [--root DATA] [--calibration pooled|per-sequence]

Default data: the course set (``smallobs_lite.synth.course_data()``).
"""

from __future__ import annotations

import argparse

from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.evaluation.maps import coverage_by_band, format_coverage
from smallobs_lite.extrinsics.refine import (
    axis_errors,
    extrinsic_error,
    make_samples,
    refine_extrinsics,
)
from smallobs_lite.params import ConfidenceParams, MethodParams
from smallobs_lite.pipeline import run_frame


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--select", default="detector", choices=["detector", "truth"])
    ap.add_argument("--root", default=None, help="dataset root (default: the course data)")
    ap.add_argument("--calibration", default="pooled", choices=["pooled", "per-sequence"])
    ap.add_argument("--calib-frames", type=int, default=8,
                    help="pooled: labelled frames per training sequence")
    args = ap.parse_args()
    if args.root is None:
        from smallobs_lite.synth import course_data

        args.root = str(course_data())
    test = [load_sequence(p) for p in load_split(args.root, "test")]
    refined, scored = {}, []
    if args.calibration == "pooled":
        from smallobs_lite.ablation import refine_pooled_extrinsics

        train = [load_sequence(p) for p in load_split(args.root, "train")]
        out = refine_pooled_extrinsics(train, test, args.calib_frames)
        refined = {n: e["T"] for n, e in out.items()}
        pooled = next(iter(out.values()))["pooled"]
        print(f"refined once on {pooled['frames']} training frames ({pooled['samples']} "
              "samples); error per axis (pitch yaw roll deg, x y z cm):")
        for when in ("before", "after"):
            print(f"  {when:<7}" + " ".join(f"{v:7.3f}" for v in
                                           pooled[f"axis_error_{when}"]))
        scored = test
    else:
        for seq in test:
            c = seq.calibration
            half = len(seq) // 2
            samples = make_samples(seq, frames=seq.indices[:half], select=args.select)
            res = refine_extrinsics(samples, c, c.T_cam_lidar_coarse)
            refined[seq.name] = res.T
            b = extrinsic_error(c.T_cam_lidar_coarse, c.T_cam_lidar)
            a = extrinsic_error(res.T, c.T_cam_lidar)
            print(f"{seq.name}: refined on frames {seq.indices[:half]} ({len(samples)} "
                  f"samples): {b[0]:.2f} deg / {b[1]:.1f} cm -> {a[0]:.2f} deg / {a[1]:.1f} "
                  f"cm; per axis " + " ".join(f"{v:.2f}" for v in
                                               axis_errors(res.T, c.T_cam_lidar)))
            scored.append(seq[half:])

    def build(which, sigma):
        def fn(frame, seq):
            T = {"coarse": seq.calibration.T_cam_lidar_coarse, "refined": refined[seq.name],
                 "true": seq.calibration.T_cam_lidar}[which]
            params = MethodParams(confidence=ConfidenceParams(sigma=sigma))
            return run_frame(frame, seq.calibration, params, T_cam_lidar=T).cmap

        return fn

    maps = {f"{w}, sigma {s}": build(w, float(s)) for w in ("coarse", "refined", "true")
            for s in (5, 7)}
    print(format_coverage(coverage_by_band(scored, maps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
