"""Recovery accuracy of the Hausdorff extrinsics refinement on synthetic data (true T known).

For each sequence: start from its coarse extrinsics and from N random perturbations of the
true ones (up to 2 deg and 10 cm), refine, and report rotation [deg] and translation [cm]
errors before and after (median and 90th percentile) and the refinement time. Points come
from the breakpoint detector (the paper's selection) and, as an upper bound, from the
synthetic per-point labels.

    python tests/bench/calibration_accuracy.py [--root DATA] [--trials 20] [--frames 20]

Default data: the committed samples (all splits). Pass --root to a generated course set
(``smallobs_lite.datasets.course_data()``) for longer sequences.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from smallobs_lite.calibration import extrinsic_error, make_samples, perturb, refine_extrinsics
from smallobs_lite.data import SPLITS, load_sequence, load_split
from smallobs_lite.datasets import samples_root


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=None, help="dataset root (default: data_samples)")
    ap.add_argument("--trials", type=int, default=20, help="random starts per sequence")
    ap.add_argument("--frames", type=int, default=20, help="frames per sequence (first N)")
    ap.add_argument("--loss", default="smooth", choices=["hard", "smooth", "mean"])
    ap.add_argument("--sequences", type=int, default=4, help="sequences at most")
    args = ap.parse_args()
    root = args.root or samples_root()
    paths = [p for s in SPLITS for p in load_split(root, s)][: args.sequences]
    rows = {sel: {"before": [], "after": [], "seconds": []} for sel in ("detector", "truth")}
    for path in paths:
        seq = load_sequence(path)
        c = seq.calibration
        frames = seq.indices[: args.frames]
        rng = np.random.default_rng(0)
        starts = [c.T_cam_lidar_coarse] + [perturb(c.T_cam_lidar, rng) for _ in
                                           range(args.trials)]
        for sel in rows:
            for T0 in starts:
                samples = make_samples(seq, frames=frames, select=sel, T_init=T0)
                if not samples:
                    continue
                t0 = time.perf_counter()
                res = refine_extrinsics(samples, c.K, T0, c.width, c.height, loss=args.loss)
                rows[sel]["seconds"].append(time.perf_counter() - t0)
                rows[sel]["before"].append(extrinsic_error(T0, c.T_cam_lidar))
                rows[sel]["after"].append(extrinsic_error(res.T, c.T_cam_lidar))
        print(f"{seq.name}: done", flush=True)
    print(f"\nloss={args.loss}, {len(paths)} sequences x (coarse + {args.trials} perturbations), "
          f"first {args.frames} frames each")
    print(f"{'points':<10}{'':>8}{'rot med':>9}{'rot p90':>9}{'cm med':>9}{'cm p90':>9}")
    for sel, r in rows.items():
        if not r["before"]:
            print(f"{sel:<10} no samples")
            continue
        for when in ("before", "after"):
            e = np.array(r[when])
            print(f"{sel:<10}{when:>8}{np.median(e[:, 0]):>9.3f}{np.percentile(e[:, 0], 90):>9.3f}"
                  f"{np.median(e[:, 1]):>9.2f}{np.percentile(e[:, 1], 90):>9.2f}")
        print(f"{'':<10}{'time':>8} median {np.median(r['seconds']):.2f} s per refinement "
              f"({len(r['seconds'])} runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
