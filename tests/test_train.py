"""The segmenter's inputs and a short training run on the sample data."""

from __future__ import annotations

import os

import numpy as np
import pytest

from smallobs_lite.data import load_split
from smallobs_lite.data.paths import samples_root
from smallobs_lite.segmenter.inputs import build_set, downscale_max
from smallobs_lite.segmenter.train import evaluate_set, train_segmenter


def test_downscale_keeps_single_pixel_anchors():
    m = np.zeros((8, 8), np.float32)
    m[5, 2] = 1.0
    assert downscale_max(m, 4)[1, 0] == 1.0 and downscale_max(m, 4).sum() == 1.0


@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_downscale_max_is_the_block_maximum(dtype):
    """Each output pixel is the maximum of its factor x factor block (NaN wins, as in
    numpy's max); the rows and columns beyond the last whole block are dropped."""
    rng = np.random.default_rng(3)
    m = (rng.random((37, 53)) * 200).astype(dtype)
    if dtype == np.float32:
        m[5, 7] = np.nan
    for f in (1, 2, 3, 4, 5):
        h, w = 37 // f, 53 // f
        want = np.array([[m[r * f:(r + 1) * f, c * f:(c + 1) * f].max() for c in range(w)]
                         for r in range(h)], dtype=dtype)
        got = downscale_max(m, f)
        assert got.dtype == m.dtype and got.shape == (h, w)
        assert got.tobytes() == want.tobytes(), f
    assert not np.shares_memory(downscale_max(m, 1), m)  # a new map, as for any factor
    with pytest.raises(ValueError, match="factor"):
        downscale_max(m, 0)
    with pytest.raises(ValueError, match="2-D"):
        downscale_max(m[None], 2)


def test_inputs_are_label_free_and_shaped():
    train = build_set(load_split(samples_root(), "train"), "rgb+cm", factor=8)
    assert train.x.shape[1:] == (4, 90, 160) and train.y.shape[1:] == (90, 160)
    assert set(np.unique(train.y).tolist()) <= {0, 1, 2} and 0 <= train.x.min()
    assert train.x.max() <= 1.0
    rgb = build_set(load_split(samples_root(), "train"), "rgb", factor=8)
    assert rgb.x.shape[1] == 3
    np.testing.assert_array_equal(rgb.x, train.x[:, :3])
    with pytest.raises(ValueError, match="--input"):
        build_set(load_split(samples_root(), "train"), "rgb+depth")


def test_short_training_run_selects_on_validation():
    train = build_set(load_split(samples_root(), "train"), "rgb+cm", factor=8)
    val = build_set(load_split(samples_root(), "val"), "rgb+cm", factor=8, full_labels=True)
    seen = []
    model, hist = train_segmenter(train, val, iters=30, batch=4, eval_every=10,
                                  widths=(8, 16, 16, 16), device="cpu", crop=(48, 96),
                                  select_after=0.0,
                                  on_eval=lambda i, m, r: seen.append((i, r["idr"])))
    assert np.mean(hist["loss"][-5:]) < np.mean(hist["loss"][:5])
    assert [i for i, _ in hist["val"]] == [10, 20, 30] == [i for i, _ in seen]
    assert hist["best_iteration"] in (10, 20, 30)
    # By default only the settled end of the schedule is validated and eligible.
    _, late = train_segmenter(train, val, iters=20, batch=2, eval_every=4,
                              widths=(8, 8, 8, 8), crop=(32, 64))
    assert [i for i, _ in late["val"]] == [16, 20] and late["best_iteration"] in (16, 20)
    r = evaluate_set(model, val)
    assert {"idr", "ifdr", "pdr", "miou"} <= set(r)
    with pytest.raises(ValueError, match="differ"):
        train_segmenter(train, build_set(load_split(samples_root(), "val"), "rgb", factor=8))

    for bad, match in (({"select": "miou"}, "select"), ({"schedule": "step"}, "schedule"),
                       ({"weighting": "inverse"}, "weighting")):
        with pytest.raises(ValueError, match=match):
            train_segmenter(train, val, iters=1, **bad)


def test_training_is_deterministic_for_a_seed():
    train = build_set(load_split(samples_root(), "train"), "rgb", factor=8)
    val = build_set(load_split(samples_root(), "val"), "rgb", factor=8, full_labels=True)
    runs = [train_segmenter(train, val, iters=6, batch=2, eval_every=3, crop=(32, 64),
                            widths=(8, 8, 8, 8), device="cpu", seed=s)[1]["loss"]
            for s in (3, 3, 4)]
    assert runs[0] == runs[1] and runs[0] != runs[2]


def test_seeds_are_paired_across_inputs():
    """With the same seed, the 4-channel network starts as the 3-channel one with zero
    weights on the map, and sees the same crops: given an all-zero map it ends as the same
    network, so a table's rows differ only by what the map adds."""
    import torch

    from smallobs_lite.segmenter.inputs import SegmentationSet

    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, (4, 32, 48)).astype(np.int64)
    x3 = rng.random((4, 3, 32, 48)).astype(np.float32)
    x4 = np.concatenate([x3, np.zeros((4, 1, 32, 48), np.float32)], 1)
    frames = [("s", i) for i in range(4)]
    kw = dict(iters=4, eval_every=4, batch=2, crop=None, seed=3, select="idr_iou")
    a, _ = train_segmenter(SegmentationSet(x3, y, frames, "rgb"),
                           SegmentationSet(x3, y, frames, "rgb"), **kw)
    b, _ = train_segmenter(SegmentationSet(x4, y, frames, "rgb+cm"),
                           SegmentationSet(x4, y, frames, "rgb+cm"), **kw)
    c, _ = train_segmenter(SegmentationSet(x4, y, frames, "rgb+cm"),
                           SegmentationSet(x4, y, frames, "rgb+cm"), paired_init=False, **kw)
    with torch.no_grad():
        la, lb, lc = a(torch.from_numpy(x3)), b(torch.from_numpy(x4)), c(torch.from_numpy(x4))
    assert float((la - lb).abs().max()) < 1e-5
    assert float((la - lc).abs().max()) > 1e-3  # unpaired: another start


def test_a_seed_gives_the_same_network_whatever_torch_threads_the_process_has():
    """A convolution splits its sums across torch's threads, so the network depends on the
    count; training and prediction run on TrainParams.threads (by default the cores this
    process may use), whatever count the process had set. The promise is for one count
    on one machine (or one CPU kind): on another CPU the same seed trains another network,
    as the kernels round otherwise (what stays the same is tested by
    test_reference_checkpoints_classify_the_samples_alike_on_another_cpu)."""
    import torch

    from smallobs_lite.optional import SEGMENTER_THREADS, available_cores
    from smallobs_lite.segmenter.train import predict

    train = build_set(load_split(samples_root(), "train"), "rgb+cm", factor=8)
    val = build_set(load_split(samples_root(), "val"), "rgb+cm", factor=8, full_labels=True)
    kw = dict(iters=4, batch=4, eval_every=2, crop=(48, 96), widths=(8, 16, 16, 16),
              device="cpu", seed=5)
    before = torch.get_num_threads()
    runs = []
    try:
        for ambient in (1, 2):
            torch.set_num_threads(ambient)
            model, hist = train_segmenter(train, val, **kw)
            assert torch.get_num_threads() == ambient  # restored afterwards
            runs.append((hist["loss"], [v.numpy().copy() for v in model.state_dict().values()],
                         predict(model, val.x)))
    finally:
        torch.set_num_threads(before)
    (loss1, w1, p1), (loss2, w2, p2) = runs
    assert loss1 == loss2
    assert all(np.array_equal(a, b) for a, b in zip(w1, w2, strict=True))
    np.testing.assert_array_equal(p1, p2)
    assert hist["params"]["threads"] == SEGMENTER_THREADS == available_cores()


def test_thread_counts_are_checked_named_and_restored():
    import argparse

    import torch

    from smallobs_lite.cli import train_params_of
    from smallobs_lite.lidar.baselines import Conv1DDetector
    from smallobs_lite.optional import torch_threads
    from smallobs_lite.params import TrainParams

    for bad in (0, 1.5, 2.0, True, "2"):
        with pytest.raises(ValueError, match=r"train\.threads"):
            TrainParams(threads=bad)
        with pytest.raises(ValueError, match="threads"), torch_threads(bad):
            pass
        with pytest.raises(ValueError, match=r"Conv1DDetector\.threads"):
            Conv1DDetector(model=None, threshold=0.5, threads=bad)
    with torch_threads(np.int64(1)) as n:  # a numpy integer is a whole number too
        assert n == 1 and torch.get_num_threads() == 1
    before = torch.get_num_threads()
    other = 2 if before == 1 else 1
    with pytest.raises(RuntimeError, match="inside"), torch_threads(other):
        assert torch.get_num_threads() == other
        raise RuntimeError("inside")
    assert torch.get_num_threads() == before  # restored after an error too
    args = argparse.Namespace(params=None, iters=None, eval_every=None, threads=3)
    assert train_params_of(args).threads == 3  # --threads reaches the training


def test_the_setup_cell_fixes_torch_threads():
    """A chapter's numbers are the same on every machine: setup() fixes the count (in a
    child process, so that this one's torch state is left alone)."""
    import subprocess
    import sys

    code = ("import torch; torch.set_num_threads(2); import smallobs_lite as sol; "
            "r = sol.setup(seed=0, verbose=False); "
            "from smallobs_lite.optional import TORCH_THREADS; "
            "print(torch.get_num_threads(), TORCH_THREADS, 'threads' in str(r))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["1", "1", "True"]


def _reference_predictions(path) -> None:
    """Classes of the 24 sample test frames by each reference checkpoint, saved to an npz."""
    from smallobs_lite.data import load_sequence
    from smallobs_lite.segmenter.model import load_checkpoint
    from smallobs_lite.segmenter.runs import rebuild_inputs, reference_checkpoint
    from smallobs_lite.segmenter.train import predict

    seqs = [load_sequence(p) for p in load_split(samples_root(), "test")]
    out = {}
    for c in ("rgb", "rgb+cm", "rgb+cm+tp"):
        model, cfg = load_checkpoint(reference_checkpoint(c))
        out[c] = predict(model, rebuild_inputs(seqs, cfg, own_calibration=True).x)
    np.savez(path, **out)


def test_reference_checkpoints_classify_the_samples_alike_on_another_cpu(tmp_path):
    """Across CPUs a network's logits differ in their last bits (torch's and oneDNN's
    kernels per instruction set); a pixel's class can only flip where two logits tie to
    that precision. Bound: 0.01 % of the pixels of the 24 sample test frames, for each
    reference checkpoint, with torch, MKL, numpy and OpenCV on their plainest kernels in
    a child process against this one (measured: none; on an emulated CPU without AVX2,
    qemu-x86_64 -cpu SandyBridge, none either)."""
    import subprocess
    import sys
    from pathlib import Path

    from smallobs_lite.cpu import narrowed_dispatch_env

    root = Path(__file__).resolve().parent.parent
    code = ("import sys; sys.path.insert(0, sys.argv[2]); "
            "from tests.test_train import _reference_predictions as f; f(sys.argv[1])")
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "narrowed.npz"), str(root)],
                   env=narrowed_dispatch_env(), capture_output=True, text=True, timeout=600,
                   check=True)
    _reference_predictions(tmp_path / "here.npz")
    here, narrowed = np.load(tmp_path / "here.npz"), np.load(tmp_path / "narrowed.npz")
    for c in ("rgb", "rgb+cm", "rgb+cm+tp"):
        a, b = here[c], narrowed[c]
        assert a.shape == b.shape == (24, 180, 320)
        assert np.count_nonzero(a != b) <= 1e-4 * a.size, c


def test_a_containers_cpu_quota_caps_the_default_thread_count(tmp_path, monkeypatch):
    """A --cpus=2 container on a many-core host: the affinity mask shows every core, the
    cgroup's cpu.max the two the quota allows (rounded up); no quota, or no file, leaves
    the affinity count."""
    from smallobs_lite import optional

    f = tmp_path / "cpu.max"
    for text, want in (("200000 100000\n", 2), ("150000 100000\n", 2), ("50000 100000", 1),
                       ("max 100000\n", None), ("garbage", None)):
        f.write_text(text)
        assert optional._cgroup_cpus(str(f)) == want, text
    assert optional._cgroup_cpus(str(tmp_path / "absent")) is None
    monkeypatch.setattr(optional, "_cgroup_cpus", lambda: 1)
    assert optional.available_cores() == 1
    monkeypatch.setattr(optional, "_cgroup_cpus", lambda: None)
    assert optional.available_cores() == len(os.sched_getaffinity(0))
