"""Recovery accuracy of the Hausdorff extrinsics refinement on synthetic data (true T known).

For each sequence: start from its coarse extrinsics and from N random perturbations of the
true ones (up to 2 deg and 10 cm), refine on its first F frames, and report per variant
(by default the paper's loss alone — no road-edge term, no bounds, no trimming, every
sample the detector pairs — and the package's defaults, with the road-edge term of
:mod:`smallobs_lite.extrinsics.edges`, the bounds, the trimming and two points per sample)

* the error per axis of the camera frame (pitch, yaw, roll [deg]; x, y, z [cm]): median
  and 90th percentile over runs, before and after, because the axes are not equally
  observable (:func:`smallobs_lite.extrinsics.observability.observability`);
* how often t_z ends worse than its start by more than its observability 1-sigma;
* the reprojection error [px] of the obstacle points of the *other* frames of the
  sequence (synthetic per-point labels, at 1280x720): median and 90th percentile over all
  those points of all runs — what a confidence map built with the refined T suffers;
* the time of one refinement: sample making + optimisation (median), and the first one in
  a fresh process.

Points come from the breakpoint detector (the paper's selection); ``--select truth`` uses
the synthetic per-point labels instead (an upper bound).

    python tests/bench/calibration_accuracy.py [--root DATA] [--split val] [--trials 20]
    python tests/bench/calibration_accuracy.py --root DATA --split train --pooled 8

``--pooled N`` is the paper's protocol (and the ablation's): the rig's extrinsics refined
once, on N frames of each training sequence, and the reprojection measured on every frame
of the test split; the default is the harder per-sequence protocol (20 frames of one
sequence).

Default data: the course set (``smallobs_lite.synth.course_data()``, training split). The
defaults of :class:`~smallobs_lite.params.RefineParams` were chosen on its training split
(``weak_max``, ``edge_rho``), its validation split (``min_points``, ``edge_rho``) and by
diagnosing failed runs of its validation and test splits (``trim_rounds``), ``--trials 6``,
and of the test split of the seed-1 set (the option ``max_range_m``, its value from a
statistic of the training and validation samples). The measurement on sequences they were
not chosen on is a set generated with another seed (2 and 3 were measured so; a next change
is measured on seed 4):

    python -m smallobs_lite synth --preset course --seed 3 --out DIR
    python tests/bench/calibration_accuracy.py --root DIR --split test
    python tests/bench/calibration_accuracy.py --root DIR --split train --pooled 8
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import warnings

import numpy as np

from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.extrinsics.refine import (
    axis_errors,
    make_samples,
    perturb,
    pool_samples,
    refine_extrinsics,
    same_rig,
)
from smallobs_lite.geometry import project
from smallobs_lite.params import RefineParams

AXES = ("pitch", "yaw", "roll", "x cm", "y cm", "z cm")
#: RefineParams fields that change which samples make_samples returns
SAMPLE_FIELDS = ("radius_px", "min_points", "pair", "ambiguity_px", "max_range_m")
#: the paper's loss alone, every sample the detector pairs
PAPER = "paper:edge=0,weak_max=none,tz_sigmas=none,trim_px=none,min_points=1,max_range_m=none"

FRESH = """
import time, warnings, sys
warnings.simplefilter("ignore")
t0 = time.perf_counter()
from smallobs_lite.data import load_sequence
from smallobs_lite.extrinsics.refine import make_samples, refine_extrinsics
seq = load_sequence(sys.argv[1]); c = seq.calibration
s = make_samples(seq, frames=seq.indices[:int(sys.argv[2])], T_init=c.T_cam_lidar_coarse)
refine_extrinsics(s, c, c.T_cam_lidar_coarse)
print(time.perf_counter() - t0)
"""


def _variants(text: str) -> dict[str, RefineParams]:
    """``name:field=value,field=value;name2:...`` -> RefineParams per variant."""
    out = {}
    for part in text.split(";"):
        name, _, kv = part.partition(":")
        changes = {}
        for item in filter(None, kv.split(",")):
            k, _, v = item.partition("=")
            changes[k] = None if v == "none" else type(getattr(RefineParams(), k) or 0.0)(v)
        out[name] = RefineParams().replace(**changes)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=None, help="dataset root (default: the course data)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--trials", type=int, default=20, help="random starts per sequence")
    ap.add_argument("--frames", type=int, default=20, help="frames per sequence (first N)")
    ap.add_argument("--sequences", type=int, default=None, help="sequences at most "
                    "(default 4; with --pooled all)")
    ap.add_argument("--select", default="detector", choices=["detector", "truth"])
    ap.add_argument("--variants", default=PAPER + ";road edges:",
                    help="name:field=value,...;... RefineParams per variant (default: the "
                    "paper's loss alone — no edge term, bounds, trimming or sample "
                    "filter — and the package's defaults with the road-edge term)")
    ap.add_argument("--pooled", type=int, default=None, metavar="N",
                    help="the paper's protocol instead: one refinement per start on N "
                    "evenly spaced frames of every sequence of --split (one rig, pooled), "
                    "reprojection on every frame of --held-split")
    ap.add_argument("--held-split", default="test", help="with --pooled: the split whose "
                    "obstacle points measure the reprojection (default test)")
    ap.add_argument("--json", default=None, help="also write the raw results here")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.root is None:
        from smallobs_lite.synth import course_data

        args.root = str(course_data())
    variants = _variants(args.variants)
    if args.sequences is None and args.pooled is None:
        args.sequences = 4
    paths = load_split(args.root, args.split)[: args.sequences]
    rows = {v: {"before": [], "after": [], "sigma_z": [], "rep_b": [], "rep_a": [],
                "samples_s": [], "refine_s": [], "refused": 0} for v in variants}

    def truth_points(seq, frames):
        pts = [s.points for s in make_samples(seq, frames=frames, select="truth",
                                              T_init=seq.calibration.T_cam_lidar, edge=0.0)]
        return np.vstack(pts) if pts else np.zeros((0, 3))

    if args.pooled is None:  # each sequence on its own first frames
        units = []
        for path in paths:
            seq = load_sequence(path)
            frames = seq.indices[: args.frames]
            units.append((seq.name, seq.calibration, truth_points(seq, seq.indices[args.frames:]),
                          lambda T0, p, seq=seq, frames=frames: make_samples(
                              seq, frames=frames, select=args.select, T_init=T0, params=p,
                              edge=1.0)))
    else:  # one rig: refined once on the split, measured on another split's frames
        if args.held_split == args.split:
            raise SystemExit(f"--held-split {args.held_split}: the same split as --split; "
                             "its frames would score the refinement that used them")
        seqs = [load_sequence(p) for p in paths]
        held = [load_sequence(p) for p in load_split(args.root, args.held_split)]
        # one true T scores every held-out point: the sequences must be one rig
        same_rig([q.calibration for q in seqs + held], names=[q.name for q in seqs + held],
                 start="T_cam_lidar")
        HP = np.vstack([truth_points(q, q.indices) for q in held])
        units = [(f"{len(seqs)} {args.split} sequences pooled", seqs[0].calibration, HP,
                  lambda T0, p: pool_samples(seqs, frames_per_sequence=args.pooled,
                                             select=args.select, T_init=T0, params=p,
                                             edge=1.0))]
    for unit_name, c, HP, sample_fn in units:
        uv_true = project(HP, c).uv
        rng = np.random.default_rng(0)
        starts = [c.T_cam_lidar_coarse] + [perturb(c.T_cam_lidar, rng) for _ in
                                           range(args.trials)]
        for T0 in starts:
            # One set of samples per sample selection (SAMPLE_FIELDS), shared by the
            # variants that select alike: a variant with edge = 0 ignores the road edges.
            made = {}
            for name, p in variants.items():
                key = tuple(getattr(p, f) for f in SAMPLE_FIELDS)
                if key not in made:
                    t0 = time.perf_counter()
                    made[key] = (sample_fn(T0, p), time.perf_counter() - t0)
                samples, t_samples = made[key]
                r = rows[name]
                try:
                    res = refine_extrinsics(samples, c, T0, p)
                except ValueError as e:
                    # No usable sample in these frames (the paper's loss without the road
                    # edges, on a sequence without obstacle points): refused, T_init kept.
                    # Any other error is a bug and stops the bench.
                    if "no usable frame" not in str(e):
                        raise
                    res = None
                    r["refused"] += 1
                T_out = T0 if res is None else res.T
                r["samples_s"].append(t_samples)
                r["refine_s"].append(0.0 if res is None else res.seconds)
                r["before"].append(axis_errors(T0, c.T_cam_lidar))
                r["after"].append(axis_errors(T_out, c.T_cam_lidar))
                # the 1-sigma of t_z = (R t0 + nu)_z, what the bound tz_sigmas refers to
                r["sigma_z"].append(np.inf if res is None else 100 * res.observability.sigma_of(
                    [0.0, 0.0, 1.0, T0[1, 3], -T0[0, 3], 0.0]))
                for rk, T in (("rep_b", T0), ("rep_a", T_out)):
                    r[rk].append(np.linalg.norm(project(HP, c, T_cam_lidar=T).uv - uv_true,
                                                 axis=1))
        print(f"{unit_name}: done", flush=True)
    fresh = subprocess.run([sys.executable, "-c", FRESH, str(paths[0]), str(args.frames)],
                           capture_output=True, text=True, check=True)
    if args.pooled is None:
        print(f"\n{len(paths)} sequences of {args.root}/{args.split} x (coarse + "
              f"{args.trials} random starts up to 2 deg / 10 cm), first {args.frames} frames "
              f"each, {args.select} points; reprojection on the other frames' obstacle points")
    else:
        print(f"\n{len(paths)} sequences of {args.root}/{args.split} pooled, {args.pooled} "
              f"frames each, x (coarse + {args.trials} random starts up to 2 deg / 10 cm), "
              f"{args.select} points; reprojection on every {args.held_split} frame's "
              "obstacle points")
    print(f"{'':<22}" + "".join(f"{h:>8}" for h in AXES) + "   reproj px")
    out = {}
    for name, r in rows.items():
        b, a = np.array(r["before"]), np.array(r["after"])
        rb = np.concatenate(r["rep_b"]) if r["rep_b"] else np.zeros(0)
        ra = np.concatenate(r["rep_a"]) if r["rep_a"] else np.zeros(0)
        for label, e, rep in (("start", b, rb), (name, a, ra)):
            for stat, f in (("median", np.median), ("p90", lambda x, axis=None:
                                                     np.percentile(x, 90, axis=axis))):
                reproj = f"{f(rep):8.2f}" if len(rep) else ""
                print(f"{label[:14] + ' ' + stat:<22}" +
                      "".join(f"{v:8.3f}" for v in f(e, axis=0)) + "   " + reproj)
        # A run that ends at its bound is not beyond it: allow for rounding.
        worse = a[:, 5] - b[:, 5] > np.array(r["sigma_z"]) * (1 + 1e-4)
        print(f"{'':<22}t_z worse than its start by more than its 1-sigma (median "
              f"{np.median(r['sigma_z']):.2f} cm per px) in {worse.mean():.0%} of "
              f"{len(a)} runs; time: samples {np.median(r['samples_s']):.2f} s + refine "
              f"{np.median(r['refine_s']):.2f} s (median)" + (
                  f"; {r['refused']} run(s) refused (no usable sample): T_init kept"
                  if r["refused"] else ""))
        out[name] = {"params": variants[name].to_dict(), "before": b.tolist(),
                     "after": a.tolist(), "sigma_z": r["sigma_z"],
                     "reprojection_px": {"start": [float(np.median(rb)),
                                                   float(np.percentile(rb, 90))] if len(rb)
                                         else None,
                                         "refined": [float(np.median(ra)),
                                                     float(np.percentile(ra, 90))] if len(ra)
                                         else None}}
    print(f"first refinement in a fresh process (imports, samples, refine; one sequence, "
          f"{args.frames} frames): "
          f"{float(fresh.stdout.strip().splitlines()[-1]):.1f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
