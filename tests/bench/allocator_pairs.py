"""The package's allocator settings (smallobs_lite/_malloc.py) against glibc's own, timed
in pairs:

    python tests/bench/allocator_pairs.py [--seconds 20] [kitti full train predict]

Two processes run the same work at the same time, each pinned to its own core: one with
the package's settings, one with ``SMALLOBS_MALLOC=system``; then again with the cores
swapped. A shared or throttled host changes both cores' speed at once (seen on the
project's VM: 2x, in spells of seconds), so each call is compared with the other
process's call nearest in time, and the median of those ratios is printed. Linux only
(``taskset``); one thread each (torch and BLAS).

Work: ``kitti`` run_frame on the 131,572-point HDL-64E fixture; ``full`` run_frame on the
full VLP-16 sweep; ``train`` one training step of the network on 8 crops of 64x128 (the
recipe's); ``predict`` ``predict()`` of one 320x180 frame.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

WORK = ("kitti", "full", "train", "predict")
CHILD = r"""
import json, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
import smallobs_lite as sol
import torch
from smallobs_lite import _malloc
torch.set_num_threads(1)
what, seconds = sys.argv[1], float(sys.argv[2])
if what in ("kitti", "full"):
    if what == "kitti":
        from smallobs_lite.synth.fixtures import hdl64_scan
        xyzr, ring, _ = hdl64_scan(0)
        pts = np.column_stack([xyzr, ring.astype(np.float32)])
    else:
        from smallobs_lite.synth.sensors import full_sweep
        pts = full_sweep()
    def f():
        sol.run_frame(pts)
else:
    from smallobs_lite.segmenter.model import build_model
    model = build_model(4)
    if what == "train":
        opt = torch.optim.Adam(model.parameters(), 1e-3)
        x, y = torch.randn(8, 4, 64, 128), torch.randint(0, 3, (8, 64, 128))
        def f():
            opt.zero_grad()
            torch.nn.functional.cross_entropy(model(x), y).backward()
            opt.step()
    else:
        from smallobs_lite.segmenter.train import predict
        x = np.random.default_rng(0).random((1, 4, 180, 320)).astype(np.float32)
        def f():
            predict(model, x, threads=1)
for _ in range(3):
    f()
end, ts = time.time() + seconds, []
while time.time() < end:
    t0 = time.perf_counter()
    f()
    ts.append((time.time(), time.perf_counter() - t0))
print(json.dumps({"state": _malloc.STATE, "ts": ts}))
"""


def _pair(what: str, seconds: float, cores: tuple[str, str]) -> tuple[float, float, float, int]:
    import numpy as np

    base = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    procs = [subprocess.Popen(["taskset", "-c", core, sys.executable, "-c", CHILD, what,
                               str(seconds)], env=env, stdout=subprocess.PIPE, text=True)
             for core, env in zip(cores, (base, dict(base, SMALLOBS_MALLOC="system")),
                                  strict=True)]
    outs = []
    for p in procs:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"{what}: a child process failed (exit {p.returncode})")
        outs.append(json.loads(out.strip().splitlines()[-1]))
    tuned, system = (np.array(o["ts"]) for o in outs)
    if not outs[0]["state"].startswith("glibc, mmap"):
        raise SystemExit(f"the package's settings are not in force here: {outs[0]['state']}")
    if not outs[1]["state"].startswith("the C library's settings (SMALLOBS_MALLOC"):
        raise SystemExit(f"glibc's settings are not in force in the other: {outs[1]['state']}")
    # each call of the package's against the other's call nearest in time, over the span
    # both ran (their starts differ by an import)
    both = (tuned[:, 0] >= system[0, 0]) & (tuned[:, 0] <= system[-1, 0])
    t = tuned[both]
    after = np.searchsorted(system[:, 0], t[:, 0]).clip(1, len(system) - 1)
    nearer = np.where(t[:, 0] - system[after - 1, 0] < system[after, 0] - t[:, 0],
                      after - 1, after)
    ratio = t[:, 1] / system[nearer, 1]
    return (float(np.median(t[:, 1])), float(np.median(system[:, 1])),
            float(np.median(ratio)), len(ratio))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("work", nargs="*", choices=[[], *WORK], default=[],
                    help="what to time (default: all)")
    ap.add_argument("--seconds", type=float, default=20.0)
    a = ap.parse_args(argv)
    work = a.work or list(WORK)
    if len(os.sched_getaffinity(0)) < 2:
        raise SystemExit("needs two cores to run the pair side by side")
    print(f"package settings vs SMALLOBS_MALLOC=system, {a.seconds:g} s per pair, "
          f"{time.strftime('%Y-%m-%d %H:%M')}")
    for what in work:
        for cores in (("0", "1"), ("1", "0")):
            t, s, r, n = _pair(what, a.seconds, cores)
            print(f"  {what:<8} package on core {cores[0]}: {t * 1e3:8.2f} ms, glibc's "
                  f"{s * 1e3:8.2f} ms (medians); paired ratio {r:.3f} over {n} calls")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
