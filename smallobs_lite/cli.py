"""Command-line interface: ``python -m smallobs_lite <command> ...``.

Each subcommand is a thin wrapper over a package function, so that what the CLI does
can also be done, and is explained, in a notebook.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence as Seq

import numpy as np

__all__ = ["main", "build_parser"]


def _cmd_check(args: argparse.Namespace) -> int:
    from .environment import setup

    report = setup(seed=0, verbose=True, strict=False)
    return 1 if report.problems else 0


def _cmd_info(args: argparse.Namespace) -> int:
    from .data import load_sequence

    seq = load_sequence(args.sequence)
    c = seq.calibration
    print(f"sequence   {seq.name}  ({seq.path})")
    print(f"frames     {len(seq)}  labelled {seq.num_labelled}  odometry offset "
          f"{seq.odometry_offset}")
    print(f"camera     {c.width}x{c.height}  fx {c.fx:.2f} fy {c.fy:.2f} cx {c.cx:.2f} "
          f"cy {c.cy:.2f}  distortion {'yes' if c.distortion is not None else 'no'}")
    print(f"calib      {c.source or '(no source given)'}")
    if len(seq):
        k = seq.indices[0] if args.frame is None else args.frame
        pts = seq.read_points(k)
        rings, counts = np.unique(pts[:, 4].astype(int), return_counts=True)
        rng = np.linalg.norm(pts[:, :3], axis=1)
        print(f"frame {k}: {len(pts)} points, range {rng.min():.2f}-{rng.max():.2f} m"
              if len(pts) else f"frame {k}: empty scan")
        print("rings      " + " ".join(f"{r}:{n}" for r, n in zip(rings, counts, strict=True)))
    return 0


def _cmd_synth(args: argparse.Namespace) -> int:
    from .synth import generate

    paths = generate(args.out, preset=args.preset, seed=args.seed, frames=args.frames,
                     overwrite=args.overwrite, progress=not args.quiet)
    for p in paths:
        print(p)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    return run_bench(args.what, frames=args.frames, repeats=args.repeats)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m smallobs_lite",
        description="smallobs_lite: LiDAR guided small obstacle segmentation, the course "
        "package. Run a subcommand with --help for its options.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sp = sub.add_parser("check", help="check the environment (versions, Open3D, torch device)")
    sp.set_defaults(func=_cmd_check)
    sp = sub.add_parser("info", help="summarise a sequence folder (frames, camera, rings)")
    sp.add_argument("sequence", help="a sequence folder in the Small Obstacle Dataset layout")
    sp.add_argument("--frame", type=int, default=None, help="frame number to summarise")
    sp.set_defaults(func=_cmd_info)

    from .synth.generate import PRESETS

    sp = sub.add_parser("synth", help="generate synthetic VLP-16 + camera sequences")
    sp.add_argument("--out", required=True, help="output folder (gets train/ val/ test/)")
    sp.add_argument("--preset", default="samples", help=f"one of: {', '.join(PRESETS)} "
                    "(default: samples)")
    sp.add_argument("--seed", type=int, default=0, help="random seed (default 0); the same "
                    "seed gives byte-identical files")
    sp.add_argument("--frames", type=int, default=None, help="frames per sequence "
                    "(default: the preset's)")
    sp.add_argument("--overwrite", action="store_true", help="replace existing sequences")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_synth)

    sp = sub.add_parser("bench", help="benchmarks: medians and splits on this machine")
    sp.add_argument("what", choices=["synth", "lidar", "temporal", "widgets"],
                    help="what to benchmark")
    sp.add_argument("--frames", type=int, default=20, help="frames per repeat (default 20)")
    sp.add_argument("--repeats", type=int, default=3, help="repeats (default 3)")
    sp.set_defaults(func=_cmd_bench)
    return p


def main(argv: Seq[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, FileExistsError, PermissionError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
