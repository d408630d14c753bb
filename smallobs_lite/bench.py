"""Benchmarks behind ``python -m smallobs_lite bench WHAT``: medians over repeated runs.

Timed unit tests are unreliable on shared machines, so performance figures come from
here, printed with the machine's core count.
"""

from __future__ import annotations

import os
import platform
import shutil
import tempfile
import time
import warnings

import numpy as np

__all__ = ["run_bench", "bench_synth", "bench_lidar", "bench_temporal", "bench_widgets",
           "bench_segmenter", "bench_training_blocks", "median_time", "bench_first_call",
           "host_reference", "host_report"]

#: Steps of :func:`host_reference`'s loop: about 11 ms with Python 3.11 on the project's
#: 2-core AMD EPYC machine, and 20-22 ms in the spells when its host ran it at half speed
#: (2026-12-24).
HOST_LOOP = 200_000
#: A run whose host reference at one end is this many times the other's is flagged.
HOST_DRIFT = 1.25


def median_time(fn, repeats: int = 30, warmup: int = 3) -> float:
    """Median wall time of ``fn()`` [s] over ``repeats`` calls after ``warmup`` calls."""
    import time

    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def bench_lidar(repeats: int = 30) -> dict[str, float]:
    """Breakpoints + segments (vectorised vs the plain loop), run_frame on the sample, the full
    sweep and a KITTI-size scan, RANSAC and confidence maps."""
    from .data.paths import sample_sequence
    from .lidar import ring_kernel
    from .lidar.baselines import ransac_obstacles
    from .lidar.breakpoints import breakpoints_loop, detect_breakpoints
    from .lidar.segments import obstacle_segments
    from .maps.confidence import confidence_map
    from .synth.fixtures import hdl64_scan
    from .synth.sensors import full_sweep

    out: dict[str, float] = {}
    full = full_sweep()
    seq = sample_sequence("test", 0)
    sample = seq.read_points(seq.indices[5])
    engines = ("numba", "numpy") if ring_kernel.available() else ("numpy",)
    for name, pts in (("full", full), ("sample", sample)):
        G = breakpoints_loop(pts)
        for eng in engines:
            if not np.array_equal(detect_breakpoints(pts, engine=eng), G):
                raise AssertionError(f"{eng} and loop breakpoints differ on the {name} scan")
        out[f"{name}_points"] = float(len(pts))
        for eng in engines:
            sfx = "" if eng == engines[0] else f"_{eng}"
            out[f"{name}_breakpoints{sfx}"] = median_time(
                lambda p=pts, e=eng: detect_breakpoints(p, engine=e), repeats)
            out[f"{name}_bp_segments{sfx}"] = median_time(
                lambda p=pts, e=eng: obstacle_segments(
                    p, road=np.ones(len(p), bool), plane=None, max_height=None, engine=e),
                repeats)
        # The path users run by default: ground plane, road estimate and all (the full
        # sweep's room has no asphalt, and run_frame says so: not what is timed here).
        out[f"{name}_run_frame"], stages = _run_frame_medians(pts, repeats, warmup=3)
        for k, v in stages.items():
            out[f"{name}_stage_{k}"] = v
        out[f"{name}_loop"] = median_time(lambda p=pts: breakpoints_loop(p), 5, 1)
        out[f"{name}_ransac"] = median_time(lambda p=pts: ransac_obstacles(p, road="none"),
                                            max(3, repeats // 5), 1)
    # A KITTI-size scan (the 120k-point row): the HDL-64E fixture of chapter 08,
    # made here (no real KITTI scan ships), through the default path.
    xyzr, ring, _ = hdl64_scan(0)
    kitti = np.column_stack([xyzr, ring.astype(np.float32)])
    out["kitti_run_frame"], stages = _run_frame_medians(kitti, max(3, repeats // 2), warmup=1)
    out["kitti_points"] = float(len(kitti))
    out["kitti_plane"] = stages["plane"]
    rng = np.random.default_rng(0)
    anchors = np.stack([rng.uniform(5, 50, 300), rng.uniform(-8, 8, 300),
                        rng.uniform(-1.7, -1.3, 300)], 1)
    for sigma in (5.0, 7.0):
        out[f"cmap_300_sigma{sigma:.0f}"] = median_time(
            lambda s=sigma: confidence_map(anchors, seq.calibration, sigma=s), repeats)
    return out


def _run_frame_medians(points, repeats: int, warmup: int) -> tuple[float, dict[str, float]]:
    """Median seconds of ``run_frame(points)`` (the default path) and, over the same calls,
    of each of its own stage timings; the ``warmup`` calls count in neither."""
    from .pipeline import run_frame

    stages: dict[str, list[float]] = {}

    def timed():
        for k, v in run_frame(points).timings.items():
            stages.setdefault(k, []).append(v * 1e-3)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(warmup):
            timed()
        stages.clear()
        total = median_time(timed, repeats, warmup=0)
    return total, {k: float(np.median(v)) for k, v in stages.items() if k != "total"}


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import smallobs_lite as sol
from smallobs_lite.data.paths import sample_sequence
t1 = time.perf_counter()
seq = sample_sequence("test", 0)
fr = seq.read_frame(seq.indices[5])
t2 = time.perf_counter()
sol.run_frame(fr, seq.calibration)
t3 = time.perf_counter()
sol.run_frame(fr, seq.calibration)
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


_FIRST_PREDICT = """
import time
t0 = time.perf_counter()
import numpy as np
import torch
from smallobs_lite.segmenter.model import build_model
from smallobs_lite.segmenter.train import predict
t1 = time.perf_counter()
torch.manual_seed(0)
model = build_model(4)
x = np.random.default_rng(0).random((1, 4, 180, 320), dtype=np.float32)
t2 = time.perf_counter()
predict(model, x)
t3 = time.perf_counter()
predict(model, x)
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


def _fresh_medians(script: str, repeats: int) -> np.ndarray:
    """Run ``script`` in ``repeats`` fresh interpreters; the median of each number it
    prints."""
    import subprocess
    import sys

    rows = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", script], capture_output=True,
                             text=True, timeout=300, check=True).stdout.split()
        rows.append([float(v) for v in out])
    return np.median(np.array(rows), axis=0)


def bench_first_call(repeats: int = 3) -> dict[str, float]:
    """The default stage's first call in a fresh process (what a one-off user waits for):
    import time, first ``run_frame`` (frame read excluded) and the second one; medians
    over ``repeats`` processes."""
    med = _fresh_medians(_FIRST_CALL, repeats)
    return {"import": float(med[0]), "first_run_frame": float(med[1]),
            "second_run_frame": float(med[2])}


def bench_first_predict(repeats: int = 3) -> dict[str, float]:
    """The segmenter's first ``predict`` in a fresh process (default path, one 4 x 180 x
    320 frame): import time (torch included), first and second call; medians over
    ``repeats`` processes."""
    med = _fresh_medians(_FIRST_PREDICT, repeats)
    return {"import": float(med[0]), "first_predict": float(med[1]),
            "second_predict": float(med[2])}


def bench_temporal(repeats: int = 3) -> dict[str, float]:
    """Per-frame time of temporal aggregation (the default TemporalParams: history 4,
    1280x720) over the sample test sequences, LiDAR stage excluded; also the ROI count
    searched per frame."""
    import time

    from .data import load_sequence, load_split
    from .data.paths import samples_root
    from .maps.temporal import ForwardProjector, TemporalAggregator, lidar_rois
    from .pipeline import run_frame

    frames = []
    for path in load_split(samples_root(), "test"):
        seq = load_sequence(path)
        for k in seq.indices:
            fr = seq.read_frame(k)
            res = run_frame(fr, seq.calibration)
            frames.append((seq, fr, res.cmap, lidar_rois(fr.points, res.segments,
                                                         seq.calibration),
                           res.obstacle_points))
    ta_t, fp_t, n_roi = [], [], []
    for _ in range(repeats):
        ta = fp = None
        last = None
        for seq, fr, cm, rois, pts in frames:
            if last is not seq:
                ta = TemporalAggregator(seq.calibration)
                fp = ForwardProjector(seq.calibration)
                last = seq
            t0 = time.perf_counter()
            ta.step(fr.image, cm, rois, fr.pose, fr.index)
            ta_t.append(time.perf_counter() - t0)
            n_roi.append(len(ta.last_matches))
            t0 = time.perf_counter()
            fp.step(cm, pts, fr.pose, fr.index)
            fp_t.append(time.perf_counter() - t0)
    return {"aggregation": float(np.median(ta_t)), "aggregation_p90": float(
        np.percentile(ta_t, 90)), "forward": float(np.median(fp_t)),
        "templates_per_frame": float(np.mean(n_roi))}


def bench_widgets(updates: int = 12) -> dict[str, float]:
    """One slider update of the chapter-02 explorer at 1280x720: recompute, and recompute
    plus redraw (the changed artists drawn over the saved rest of the figure, and the PNG
    the notebook shows encoded: the default path); the same updates drawing the whole
    figure each time (the baseline, in the same run); the first update after the ring
    slider moves (the profile's axes change, so the whole figure is drawn)."""
    from .course.widgets import BreakpointExplorer
    from .data.paths import sample_sequence

    seq = sample_sequence("test", 0)

    def run(full: bool) -> tuple[np.ndarray, np.ndarray]:
        ex = BreakpointExplorer(seq.read_frame(seq.indices[10]), seq.calibration)
        if full:
            ex._dynamic = lambda: None
        ex.update()
        ex.timings = {"recompute": [], "redraw": []}
        for v in np.linspace(0.2, 0.8, updates):
            ex.update(d_th=float(v))
        r = np.asarray(ex.timings["recompute"])
        d = np.asarray(ex.timings["redraw"])
        ring = []
        for k in (2, 3, 4, 5):
            t0 = time.perf_counter()
            ex.update(ring=k)
            ring.append(time.perf_counter() - t0)
        return r + d, r, np.asarray(ring)

    blit, rec, ring = run(False)
    full, _, _ = run(True)
    return {"recompute": float(np.median(rec)), "recompute_redraw": float(np.median(blit)),
            "full_redraw": float(np.median(full)), "ring_change": float(np.median(ring))}


def bench_segmenter(frames: int = 20, repeats: int = 3,
                    threads: int | None = None) -> dict[str, float]:
    """Inference of the compact segmenter at the training resolution (4 x 180 x 320, batch
    1 and batch 8), and one training step of the recipe (``TrainParams``: its batch of
    crops, its widths), on the CPU with ``threads`` torch threads (default
    ``optional.SEGMENTER_THREADS``, every core this process may use: the path users run)."""
    from .optional import SEGMENTER_THREADS, torch_threads

    with torch_threads(SEGMENTER_THREADS if threads is None else threads) as n:
        return _bench_segmenter(frames, repeats, n)


def _training_batch(tp):
    """A training step's inputs as the recipe ``tp`` (a ``TrainParams``) shapes them:
    ``tp.batch`` random crops (4 channels), their random classes and class weights."""
    import torch

    from .segmenter.model import class_weights

    ch, cw = tp.crop or (180, 320)
    xb, yb = torch.rand(tp.batch, 4, ch, cw), torch.randint(0, 3, (tp.batch, ch, cw))
    return xb, yb, class_weights(np.array([60.0, 40.0, 0.1]))


def _bench_segmenter(frames: int, repeats: int, threads: int) -> dict[str, float]:
    import torch

    from .params import TrainParams
    from .segmenter.model import build_model, train_step

    tp = TrainParams()
    torch.manual_seed(0)
    model = build_model(4, tp).eval()
    x = torch.rand(max(frames, 8), 4, 180, 320)
    out = {"parameters": float(sum(p.numel() for p in model.parameters())),
           "threads": float(torch.get_num_threads())}
    with torch.no_grad():
        one = median_time(lambda: model(x[:1]), repeats * frames, 3)
        eight = median_time(lambda: model(x[:8]), repeats * 3, 1)
    out["infer_batch1"] = one
    out["infer_batch8_per_frame"] = eight / 8
    from .segmenter.train import predict

    xs = x.numpy()
    out["predict_per_frame"] = median_time(lambda: predict(model, xs, threads=threads),
                                           repeats, 1) / len(xs)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    xb, yb, w = _training_batch(tp)
    out["train_step"] = median_time(lambda: train_step(model, opt, xb, yb, w),
                                    repeats * 3, 2)
    out["train_batch"], out["crop_h"], out["crop_w"] = map(float, xb.shape[:1] + xb.shape[2:])
    out["iters"] = float(tp.iters)
    return out


def bench_training_blocks(repeats: int = 5, threads: int | None = None
                          ) -> list[tuple[str, str, float]]:
    """Where one training step of the recipe goes, block by block: the forward and
    backward pass of each block of the network (``enc0`` .. ``enc3``, ``dec0`` .. ``dec2``,
    ``head``) on the input it gets in the recipe's step (``TrainParams``: its batch of
    crops, its widths), then ``between blocks`` (pooling, upsampling, concatenation, the
    loss and the optimiser: the step's median less the blocks', negative if the blocks
    alone take longer than inside the step), then the whole ``step``.

    Parameters
    ----------
    repeats : rounds timed (after one of warm-up); each round times every row once.
    threads : torch threads (default ``optional.SEGMENTER_THREADS``, the path users run).

    Returns
    -------
    list of ``(name, shape, seconds)``: ``shape`` is the block's input ``CxHxW`` (empty for
    the last two rows), ``seconds`` the median over the rounds.
    """
    import torch

    from .optional import SEGMENTER_THREADS, torch_threads
    from .params import TrainParams
    from .segmenter.model import build_model, train_step

    tp = TrainParams()
    with torch_threads(SEGMENTER_THREADS if threads is None else threads):
        torch.manual_seed(0)
        model = build_model(4, tp).train()
        xb, yb, w = _training_batch(tp)
        blocks = [(f"enc{i}", b) for i, b in enumerate(model.enc)] + [
            (f"dec{i}", b) for i, b in enumerate(model.dec)] + [("head", model.head)]
        shapes: dict[str, tuple] = {}

        def keep_shape(name):
            def hook(module, inputs, output):  # returns None: the output is unchanged
                shapes[name] = tuple(inputs[0].shape)
            return hook

        hooks = [b.register_forward_hook(keep_shape(n)) for n, b in blocks]
        model(xb)
        for h in hooks:
            h.remove()
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        calls = {"step": lambda: train_step(model, opt, xb, yb, w)}
        for n, b in blocks:
            # The network's input needs no gradient; every later block's input does.
            x = torch.rand(shapes[n], requires_grad=n != "enc0")

            def fwd_bwd(b=b, x=x):
                y = b(x)
                y.backward(torch.ones_like(y))

            calls[n] = fwd_bwd
        # In rounds, each block and the step once per round: a machine whose speed drifts
        # (a shared host) then slows every row alike.
        times: dict[str, list[float]] = {n: [] for n in calls}
        for r in range(repeats + 1):
            for n, fn in calls.items():
                t0 = time.perf_counter()
                fn()
                if r:  # round 0 warms up
                    times[n].append(time.perf_counter() - t0)
        med = {n: float(np.median(v)) for n, v in times.items()}
    rows = [(n, "x".join(map(str, shapes[n][1:])), med[n]) for n, _ in blocks]
    step = med["step"]
    rows.append(("between blocks", "", step - sum(r[2] for r in rows)))
    rows.append(("step", "", step))
    return rows


def bench_synth(frames: int = 20, repeats: int = 3, warmup: int = 2) -> dict[str, float]:
    """Median per-frame seconds of the synthetic generator: raycast, shading, writing, total.

    ``total`` is the main thread's time per frame, waits for the writer included; writing
    runs on a second thread beside the next frame's rendering, so it is not part of the sum.

    Each repeat writes one ``tiny``-preset sequence of ``frames`` frames into a temporary
    folder; the first ``warmup`` frames of each repeat (scene build, caches) are excluded.
    """
    from .synth.generate import SynthTiming, generate

    tim = SynthTiming()
    for _ in range(repeats):
        out = tempfile.mkdtemp(prefix="smallobs-bench-")
        try:
            t = SynthTiming()
            generate(out, preset="tiny", frames=frames + warmup, progress=False, timing=t)
            for k in ("raycast", "shading", "writing", "total"):
                getattr(tim, k).extend(getattr(t, k)[warmup:])
        finally:
            shutil.rmtree(out, ignore_errors=True)
    return {k: float(np.median(getattr(tim, k))) for k in ("raycast", "shading", "writing",
                                                            "total")}


def host_reference(repeats: int = 5) -> float:
    """Median seconds of a fixed pure-Python loop (:data:`HOST_LOOP` steps, one core).

    The yardstick of every ``bench`` report: timed before and after the benchmark, and
    printed at its end (:func:`host_report`). It needs no library, so it changes with the
    machine's single-core speed and the Python build only: two reports whose references
    agree ran at the same host speed, and a report whose two ends disagree ran while the
    machine changed speed (another job, power saving, a shared host's neighbours). It says
    nothing about memory bandwidth, SIMD or the second core, which numpy, numba and torch
    figures also depend on.

    Parameters
    ----------
    repeats : int
        Timed runs of the loop (after one untimed run); at least 1.

    Returns
    -------
    float
        The median of the timed runs [s].

    Explained in the README ("For developers").
    """
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")

    def loop() -> int:
        s = 0
        for i in range(HOST_LOOP):
            s += i * i
        return s

    return median_time(loop, repeats, 1)


def host_report(before: float, after: float) -> str:
    """The last lines of a ``bench`` report: the host reference at both ends of the run,
    and a warning when one is more than :data:`HOST_DRIFT` times the other.

    Only the two ends are compared: a slowdown that came and went inside the run is not
    seen, so a report without the warning may still mix two speeds.

    Parameters
    ----------
    before, after : float
        :func:`host_reference` before and after the benchmark [s], finite and positive.

    Returns
    -------
    str
        One line, or two with the warning.

    Explained in the README ("For developers").
    """
    for name, v in (("before", before), ("after", after)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: a host reference is a positive time in seconds, "
                             f"got {v!r}")
    line = (f"host reference (a fixed pure-Python loop, one core, Python "
            f"{platform.python_version()}): {before * 1e3:.1f} ms before, "
            f"{after * 1e3:.1f} ms after")
    ratio = max(before, after) / min(before, after)
    if ratio > HOST_DRIFT:
        line += (f"\n  warning: the machine ran {ratio:.2f}x slower at one end of this run "
                 "than at the other (another job, power saving or a shared host): these "
                 "figures may mix two speeds; run it again when the machine is quiet")
    return line


def run_bench(what: str, frames: int = 20, repeats: int = 3) -> int:
    """Run and print the benchmark ``what`` (a key of ``BENCHES``), then the host
    reference timed before and after it (:func:`host_report`). Returns the exit code, 0.

    Explained in the README ("For developers").
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if frames < 1 or repeats < 1:
        raise ValueError("--frames and --repeats must be positive")
    if what not in BENCHES:
        raise ValueError(f"unknown benchmark {what!r}")
    from .optional import allocator_state

    before = host_reference()
    BENCHES[what](frames, repeats, cores)
    print(host_report(before, host_reference()))
    print(f"memory allocator: {allocator_state()}")
    return 0


def _report_synth(frames: int, repeats: int, cores: int) -> None:
    """Run and print ``bench synth``."""
    r = bench_synth(frames, repeats)
    from .synth.sensors import shading_engine

    engine = shading_engine()
    print(f"synth, full 1280x720 frame + VLP-16 scan + labels, {cores} cores, median of "
          f"{frames * repeats} frames (shading engine {engine}):")
    for k in ("raycast", "shading"):
        print(f"  {k:<8} {r[k] * 1e3:7.1f} ms")
    print(f"  writing  {r['writing'] * 1e3:7.1f} ms  (on a second thread, beside the next "
          "frame's rendering)")
    print(f"  total    {r['total'] * 1e3:7.1f} ms  ->  {1.0 / r['total']:.1f} frames/s")


def _report_lidar(frames: int, repeats: int, cores: int) -> None:
    """Run and print ``bench lidar``."""
    r = bench_lidar(repeats=max(10, repeats * 10))
    from .lidar import ring_kernel

    eng = "numba" if ring_kernel.available() else "numpy"
    print(f"LiDAR stage, {cores} cores, medians (engine {eng}; the numpy engine, numba "
          "and the loop give identical flags, checked):")
    for name in ("full", "sample"):
        n = int(r[f"{name}_points"])
        print(f"  {name} scan ({n} points):")
        print(f"    breakpoints            {r[f'{name}_breakpoints'] * 1e3:8.2f} ms")
        print(f"    breakpoints + segments {r[f'{name}_bp_segments'] * 1e3:8.2f} ms")
        if f"{name}_breakpoints_numpy" in r:
            print(f"    numpy engine           {r[f'{name}_breakpoints_numpy'] * 1e3:8.2f} ms"
                  f"  (+ segments {r[f'{name}_bp_segments_numpy'] * 1e3:.2f} ms)")
        print(f"    plain Python loop      {r[f'{name}_loop'] * 1e3:8.2f} ms  "
              f"({r[f'{name}_loop'] / r[f'{name}_breakpoints']:.0f}x slower)")
        print(f"    RANSAC baseline        {r[f'{name}_ransac'] * 1e3:8.2f} ms")
        print(f"    run_frame (default)    {r[f'{name}_run_frame'] * 1e3:8.2f} ms  "
              "(ground plane + road estimate + segments: what users run)")
        head = f"{name}_stage_"
        parts = [(k[len(head):], v) for k, v in r.items() if k.startswith(head)]
        print("      its stages (medians of run_frame's timings): " + ", ".join(
            f"{k} {v * 1e3:.2f}" for k, v in parts) + " ms")
    print(f"  KITTI-size scan (HDL-64E fixture, {int(r['kitti_points'])} points): ground plane "
          f"{r['kitti_plane'] * 1e3:.2f} ms, run_frame {r['kitti_run_frame'] * 1e3:.2f} ms")
    for sigma in (5, 7):
        print(f"  confidence map, 300 points, sigma {sigma} px: "
              f"{r[f'cmap_300_sigma{sigma}'] * 1e3:.2f} ms")
    f = bench_first_call()
    print(f"  a fresh process (median of 3): import smallobs_lite {f['import'] * 1e3:.0f} ms,"
          f" first run_frame {f['first_run_frame'] * 1e3:.0f} ms, second "
          f"{f['second_run_frame'] * 1e3:.0f} ms")


def _report_temporal(frames: int, repeats: int, cores: int) -> None:
    """Run and print ``bench temporal``."""
    from .params import TemporalParams

    r = bench_temporal(repeats=repeats)
    print(f"temporal propagation, history {TemporalParams().history}, 1280x720, {cores} "
          "cores (LiDAR stage excluded):")
    print(f"  template-matching aggregation  median {r['aggregation'] * 1e3:6.1f} ms, "
          f"90th percentile {r['aggregation_p90'] * 1e3:6.1f} ms, "
          f"{r['templates_per_frame']:.1f} templates per frame")
    print(f"  odometry forward projection    median {r['forward'] * 1e3:6.1f} ms")


def _report_widgets(frames: int, repeats: int, cores: int) -> None:
    """Run and print ``bench widgets``."""
    r = bench_widgets()
    print(f"chapter-02 sliders at 1280x720, {cores} cores, median of 12 updates:")
    print(f"  recompute           {r['recompute'] * 1e3:7.1f} ms")
    print(f"  recompute + redraw  {r['recompute_redraw'] * 1e3:7.1f} ms (changed artists "
          f"only; the default)")
    print(f"  whole-figure redraw {r['full_redraw'] * 1e3:7.1f} ms (baseline, same run: "
          f"{r['full_redraw'] / r['recompute_redraw']:.1f}x)")
    print(f"  ring slider         {r['ring_change'] * 1e3:7.1f} ms (new axis limits: the "
          "whole figure)")


def _report_segmenter(frames: int, repeats: int, cores: int) -> None:
    """Run and print ``bench segmenter``."""
    from .optional import SEGMENTER_THREADS

    # The default path (every core this process may use), then one thread, in the
    # same run: the ratio is what the default saves here now.
    counts = [SEGMENTER_THREADS] + ([1] if SEGMENTER_THREADS != 1 else [])
    rs = {n: bench_segmenter(frames, repeats, threads=n) for n in counts}
    r = rs[SEGMENTER_THREADS]
    print(f"compact segmenter ({int(r['parameters']):,} parameters), CPU, {cores} cores, "
          f"medians; torch threads {' | '.join(map(str, counts))} (the default, every "
          "core this process may use, first; then one):")
    rows = (("inference 320x180, batch 1", "infer_batch1", "frame"),
            ("inference 320x180, batch 8", "infer_batch8_per_frame", "frame"),
            ("predict() (numpy in, classes out)", "predict_per_frame", "frame"),
            (f"training step, {r['train_batch']:.0f} crops {r['crop_h']:.0f}x"
             f"{r['crop_w']:.0f}", "train_step", "step"))
    for label, key, per in rows:
        cells = " | ".join(f"{rs[n][key] * 1e3:7.1f}" for n in counts)
        ratio = (f"   (the default takes {r[key] / rs[counts[1]][key]:.2f}x one thread's)"
                 if len(counts) > 1 else "")
        print(f"  {label:<36} {cells} ms per {per}{ratio}")
    print(f"  -> the recipe's {r['iters']:.0f} steps in "
          f"{r['iters'] * r['train_step'] / 60:.1f} min (+ validation) by default")
    blocks = bench_training_blocks(repeats=max(3, repeats + 2))
    step = blocks[-1][2]
    print(f"  where a training step goes ({SEGMENTER_THREADS} threads; forward + backward "
          "of each block on its input in the step):")
    for name, shape, sec in blocks[:-1]:
        print(f"    {name:<15} {shape:>12} {sec * 1e3:7.1f} ms  {100 * sec / step:4.0f} %")
    print(f"    {'step':<15} {'':>12} {step * 1e3:7.1f} ms")
    f = bench_first_predict()
    print(f"  a fresh process (median of 3): imports (torch included) "
          f"{f['import'] * 1e3:.0f} ms, first predict() of one frame "
          f"{f['first_predict'] * 1e3:.0f} ms, second {f['second_predict'] * 1e3:.0f} ms")


#: What ``python -m smallobs_lite bench WHAT`` runs.
BENCHES = {"synth": _report_synth, "lidar": _report_lidar, "temporal": _report_temporal,
           "widgets": _report_widgets, "segmenter": _report_segmenter}
