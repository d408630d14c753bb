"""Validation curves of training recipes over seeds: which one settles?

    python tests/bench/recipe_curves.py --seeds 0 1 --threads 2 --out results/recipe_curves.json

Stage 1 trains each seed's RGB base network from scratch with every ``--base`` variant;
stage 2 fine-tunes the 4-channel Image + CM row from the first variant's base with every
``--finetune`` variant (modality dropout against none). Every iterate is scored as the
ablation scores it: on the validation split, at the operating point chosen there (full
resolution, the false-component budget), every ``--eval-every`` iterations. No test frame
is read. Per variant it prints the validation IDR of the kept iterate and how much the
curve still moves over its second half (the standard deviation of the validation IDR
across those evaluations, and the largest step between two of them), mean over seeds.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from smallobs_lite.ablation import (
    CONFIGS,
    AblationSettings,
    config_inputs,
    refine_pooled_extrinsics,
)
from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.files import atomic_write_bytes
from smallobs_lite.segmenter.model import widen_first_conv
from smallobs_lite.segmenter.train import train_segmenter
from smallobs_lite.synth.course import course_data


def _variants(text: str) -> list[tuple[str, dict]]:
    """'name:field=value,field=value;name2:' -> [(name, overrides), ...]"""
    out = []
    for part in text.split(";"):
        name, _, rest = part.partition(":")
        kw = {}
        for item in filter(None, rest.split(",")):
            k, _, v = item.partition("=")
            kw[k.strip()] = float(v) if "." in v or "e" in v else int(v)
        out.append((name.strip(), kw))
    return out


def _curve(hist: dict) -> dict:
    val = [(i, r["idr"], r["false_per_frame"], r["operating_point"]["threshold"])
           for i, r in hist["val"]]
    idr = np.array([v[1] for v in val])
    second = idr[len(idr) // 2:]
    return {"val": val, "best_iteration": hist["best_iteration"],
            "kept_val_idr": float(dict((v[0], v[1]) for v in val)[hist["best_iteration"]]),
            "second_half_std": float(second.std()),
            "second_half_max_step": float(np.abs(np.diff(second)).max()) if len(second) > 1
            else 0.0, "seconds": hist["seconds"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--base", default="current:;ema:ema=0.995;ema-lr1e-3:ema=0.995,lr=0.001",
                    help="base variants, 'name:field=value,...;name:...'")
    ap.add_argument("--finetune", default="none:;dropout-0.3:map_dropout=0.3")
    ap.add_argument("--eval-every", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None, help="JSON record of every curve")
    args = ap.parse_args()
    s = AblationSettings()
    root = course_data(progress=False)
    splits = {sp: [load_sequence(p) for p in load_split(root, sp)] for sp in ("train", "val")}
    refined = refine_pooled_extrinsics(splits["train"], [q for v in splits.values() for q in v],
                                       s.calib_frames, s.refine, s.method.lidar)
    rec: dict = {"settings": {"base": s.base.to_dict(), "train": s.train.to_dict(),
                              "eval_every": args.eval_every, "threads": args.threads,
                              "seeds": args.seeds}, "base": {}, "finetune": {}}

    def save():
        if args.out:
            atomic_write_bytes(Path(args.out), (json.dumps(rec, indent=1) + "\n").encode())

    cache: dict = {}
    rgb = {sp: config_inputs(CONFIGS["rgb"], q, s, refined, cache, validation=sp == "val")
           for sp, q in splits.items()}
    bases = {}
    for name, kw in _variants(args.base):
        rec["base"][name] = {"overrides": kw, "runs": []}
        for seed in args.seeds:
            t0 = time.perf_counter()
            model, hist = train_segmenter(rgb["train"], rgb["val"], s.base, seed=seed,
                                          eval_every=args.eval_every, threads=args.threads,
                                          **kw)
            c = _curve(hist)
            rec["base"][name]["runs"].append({"seed": seed, **c})
            bases.setdefault(name, {})[seed] = model
            print(f"base {name:<12} seed {seed}: kept {c['best_iteration']:>4} val IDR "
                  f"{c['kept_val_idr']:.3f}; second half std {c['second_half_std']:.3f}, "
                  f"max step {c['second_half_max_step']:.3f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            save()
    first = _variants(args.base)[0][0]
    cm = {sp: config_inputs(CONFIGS["rgb+cm"], q, s, refined, cache, validation=sp == "val")
          for sp, q in splits.items()}
    for name, kw in _variants(args.finetune):
        rec["finetune"][name] = {"overrides": kw, "from": first, "runs": []}
        for seed in args.seeds:
            t0 = time.perf_counter()
            model, hist = train_segmenter(cm["train"], cm["val"], s.train, seed=seed,
                                          init_model=widen_first_conv(bases[first][seed]),
                                          eval_every=args.eval_every, threads=args.threads,
                                          **kw)
            c = _curve(hist)
            rec["finetune"][name]["runs"].append({"seed": seed, **c})
            print(f"finetune {name:<12} seed {seed}: kept {c['best_iteration']:>4} val IDR "
                  f"{c['kept_val_idr']:.3f}; second half std {c['second_half_std']:.3f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            save()
    for stage in ("base", "finetune"):
        print(f"\n{stage}: variant, kept val IDR, second-half std, max step (mean over seeds)")
        for name, e in rec[stage].items():
            r = e["runs"]
            print(f"  {name:<14} {np.mean([x['kept_val_idr'] for x in r]):.3f}  "
                  f"{np.mean([x['second_half_std'] for x in r]):.3f}  "
                  f"{np.mean([x['second_half_max_step'] for x in r]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
