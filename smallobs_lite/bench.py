"""Benchmarks behind ``python -m smallobs_lite bench WHAT``: medians over repeated runs.

Timed unit tests are unreliable on shared machines, so performance figures come from
here, printed with the machine's core count.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

__all__ = ["run_bench", "bench_synth"]


def bench_synth(frames: int = 20, repeats: int = 3, warmup: int = 2) -> dict[str, float]:
    """Median per-frame seconds of the synthetic generator: raycast, shading, writing, total.

    Each repeat writes one ``tiny``-preset sequence of ``frames`` frames into a temporary
    folder; the first ``warmup`` frames of each repeat (scene build, caches) are excluded.
    """
    from .synth.generate import _Timing, generate

    tim = _Timing()
    for _ in range(repeats):
        out = tempfile.mkdtemp(prefix="smallobs-bench-")
        try:
            t = _Timing()
            generate(out, preset="tiny", frames=frames + warmup, progress=False, timing=t)
            for k in ("raycast", "shading", "writing", "total"):
                getattr(tim, k).extend(getattr(t, k)[warmup:])
        finally:
            shutil.rmtree(out, ignore_errors=True)
    return {k: float(np.median(getattr(tim, k))) for k in ("raycast", "shading", "writing",
                                                            "total")}


def run_bench(what: str, frames: int = 20, repeats: int = 3) -> int:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if frames < 1 or repeats < 1:
        raise ValueError("--frames and --repeats must be positive")
    if what == "synth":
        r = bench_synth(frames, repeats)
        print(f"synth, full 1280x720 frame + VLP-16 scan + labels, {cores} cores, median of "
              f"{frames * repeats} frames:")
        for k in ("raycast", "shading", "writing"):
            print(f"  {k:<8} {r[k] * 1e3:7.1f} ms")
        print(f"  total    {r['total'] * 1e3:7.1f} ms  ->  {1.0 / r['total']:.1f} frames/s")
        return 0
    raise ValueError(f"unknown benchmark {what!r}")
