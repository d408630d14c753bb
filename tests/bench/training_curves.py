"""Validation curves of the training recipe on the course data: does it converge, and
which class rebalancing does it need?

    python tests/bench/training_curves.py --iters 1500 --weighting none log --input rgb+cm

Prints, per recipe, the validation IDR, obstacle IoU, mIoU and iFDR every ``eval_every``
iterations and the seconds per iteration. The inputs are built as the ablation builds them
(extrinsics refined per sequence on its first 8 labelled frames); no test frame is used.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from smallobs_lite.ablation import CONFIGS, AblationSettings, config_inputs, refine_split_extrinsics
from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.segmenter.train import selection_score, train_segmenter
from smallobs_lite.synth.course import course_data


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=1500)
    ap.add_argument("--eval-every", type=int, default=100)
    ap.add_argument("--weighting", nargs="+", default=["none", "log"])
    ap.add_argument("--input", default="rgb+cm", choices=list(CONFIGS))
    ap.add_argument("--obstacle-share", type=float, nargs="+", default=None,
                    help="share of obstacle-centred crops, one per --weighting")
    ap.add_argument("--crop", default=None, help="HxW training crops (default the recipe's)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    s = AblationSettings()
    if args.crop:
        s = AblationSettings(train=s.train.replace(
            crop=tuple(int(v) for v in args.crop.lower().split("x"))))
    root = course_data(progress=False)
    splits = {sp: [load_sequence(p) for p in load_split(root, sp)] for sp in ("train", "val")}
    refined = refine_split_extrinsics([q for v in splits.values() for q in v], s.calib_frames,
                                      s.refine, s.method.lidar)
    sets = {sp: config_inputs(CONFIGS[args.input], seqs, s, refined, {}, validation=sp == "val")
            for sp, seqs in splits.items()}
    print(f"{args.input}: {len(sets['train'])} train, {len(sets['val'])} val frames")
    shares = args.obstacle_share or [s.train.obstacle_share] * len(args.weighting)
    if len(shares) != len(args.weighting):
        ap.error("--obstacle-share: give one share per --weighting")
    for w, share in zip(args.weighting, shares, strict=True):
        t0 = time.perf_counter()
        _, hist = train_segmenter(sets["train"], sets["val"], s.train, seed=args.seed,
                                  iters=args.iters, eval_every=args.eval_every, weighting=w,
                                  obstacle_share=share)
        sec = (time.perf_counter() - t0) / args.iters
        print(f"\nweighting={w}, obstacle_share={share}: {sec * 1e3:.0f} ms/iteration "
              f"(incl. validation), kept iteration {hist['best_iteration']}")
        print("  iter   loss    IDR  IoU(obs)  mIoU  iFDR  select")
        for i, r in hist["val"]:
            loss = float(np.mean(hist["loss"][max(0, i - args.eval_every):i]))
            print(f"  {i:>5} {loss:6.3f}  {r['idr']:.3f}  {r['iou']['obstacle']:.3f}    "
                  f"{r['miou']:.3f}  {r['ifdr']:.3f}  {selection_score(r):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
