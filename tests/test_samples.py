"""The committed sample data: complete, readable, exactly regenerable, and as sparse as
a real VLP-16 at distance."""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smallobs_lite.cpu import NARROW_OPENBLAS_CORE, narrowed_dispatch_env
from smallobs_lite.data import SPLITS, load_sequence, load_split
from smallobs_lite.data.paths import samples_root
from smallobs_lite.files import load_npy
from smallobs_lite.synth import generate, verify_manifest
from smallobs_lite.synth.compare import compare_data
from smallobs_lite.synth.stats import obstacle_visibility, summarise_visibility

ROOT = samples_root()
SEQS = [p for split in SPLITS for p in load_split(ROOT, split)]


def test_manifest_matches_files():
    assert verify_manifest(ROOT) == []
    size = sum(p.stat().st_size for p in ROOT.rglob("*") if p.is_file())
    assert size <= 40 * 2**20


def test_regenerates_the_same_data(tmp_path):
    """Regenerated on this machine, the samples are the committed ones by the cross-CPU
    rule of smallobs_lite.synth.compare (they may have been made on another CPU): labels,
    instances, LiDAR labels and scans identical, images, poses and odometry within their
    bounds. A changed generator fails here (the MANIFEST only says the files are intact)."""
    generate(tmp_path / "again", preset="samples", progress=False)
    cmp = compare_data(ROOT, tmp_path / "again")
    assert cmp.files == len((ROOT / "MANIFEST.sha256").read_text().splitlines())
    assert not cmp.violations, cmp.summary()


def test_regenerates_the_same_data_under_narrowed_dispatch(tmp_path):
    """The same, in a child process whose numpy, OpenBLAS, torch, MKL, OpenCV and numba
    use their plainest kernels: another CPU's roundings, met on this one."""
    code = ("import json, sys; from smallobs_lite.cpu import dispatch_report; "
            "from smallobs_lite.synth import generate; "
            "generate(sys.argv[1], preset='samples', progress=False); "
            "print(json.dumps(dispatch_report()))")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "narrow")],
                       env=narrowed_dispatch_env(), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    used = json.loads(r.stdout.strip().splitlines()[-1])
    assert used["numpy"] == [] and used["openblas"] == NARROW_OPENBLAS_CORE
    assert used["torch"] == "DEFAULT" and used["opencv"] == [] and used["numba"] == "generic"
    cmp = compare_data(ROOT, tmp_path / "narrow")
    assert not cmp.violations, cmp.summary()


_MATH = ("sin", "cos", "tan", "arctan2", "arcsin", "arccos", "arctan", "exp", "log",
         "power", "hypot")


def test_the_generators_decisions_survive_last_bit_changes(tmp_path, monkeypatch):
    """On an AVX-512 CPU numpy computes sin, cos, exp, power ... with Intel's SVML
    kernels, whose last bit differs from the C library's that an AVX2 CPU uses; the
    narrowed run cannot reach that path from an AVX2 machine. Emulated here: every
    result of these functions moved one float step up or down at random. Nothing that a
    ray hits may change."""
    generate(tmp_path / "plain", preset="tiny", progress=False)
    noise = np.random.default_rng(12345)  # not the generator's streams
    for name in _MATH:
        real = getattr(np, name)

        def moved(*a, _real=real, **k):
            y = _real(*a, **k)
            if not np.issubdtype(np.asarray(y).dtype, np.floating):
                return y
            up = noise.random(np.shape(y)) < 0.5
            return np.nextafter(y, np.where(up, np.inf, -np.inf)).astype(np.asarray(y).dtype)

        monkeypatch.setattr(np, name, moved)
    generate(tmp_path / "moved", preset="tiny", progress=False)
    monkeypatch.undo()
    cmp = compare_data(tmp_path / "plain", tmp_path / "moved")
    assert not cmp.violations, cmp.summary()
    # The floats did move: poses and odometry come out of the moved sines and cosines.
    assert any("/poses/" in d.path or "/odometry/" in d.path for d in cmp.differences)


# ------------------------------------------------------------------ the rule itself


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny") / "set"
    generate(root, preset="tiny", frames=2, progress=False)
    return root


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst / "test" / "syn_tiny"


def _violations(ref, other) -> list[str]:
    return [f"{d.path.split('/', 2)[-1]}: {d.measure}" for d in
            compare_data(ref, other).violations]


def test_the_rule_allows_float_noise_and_refuses_a_changed_label(tiny_set, tmp_path):
    import cv2

    from smallobs_lite.files import save_npy

    seq = _copy(tiny_set, tmp_path / "b")
    assert _violations(tiny_set, tmp_path / "b") == []
    img = cv2.imread(str(seq / "image" / "0000000000.png"))
    img[10, 10] = np.clip(img[10, 10].astype(int) + 40, 0, 255)  # one pixel, any amount
    cv2.imwrite(str(seq / "image" / "0000000000.png"), img)
    pose = load_npy(seq / "ground_truth" / "poses" / "0000000001.npy")
    save_npy(seq / "ground_truth" / "poses" / "0000000001.npy", pose + 1e-12)
    pts = load_npy(seq / "velodyne" / "0000000000.npy")
    pts[5, 0] += 5e-6  # a float32 rounding
    save_npy(seq / "velodyne" / "0000000000.npy", pts)
    scene = seq / "ground_truth" / "scene.json"
    js = json.loads(scene.read_text())
    js["curb_height_m"] = round(js["curb_height_m"] + 1e-4, 4)  # rounded the other way
    scene.write_text(json.dumps(js, indent=1) + "\n")
    cmp = compare_data(tiny_set, tmp_path / "b")
    assert cmp.violations == [] and len(cmp.differences) == 4, cmp.summary()

    lab = cv2.imread(str(seq / "labels" / "0000000001.png"), cv2.IMREAD_UNCHANGED)
    lab[300, 600] = 2 if lab[300, 600] != 2 else 1  # one label pixel
    cv2.imwrite(str(seq / "labels" / "0000000001.png"), lab)
    assert _violations(tiny_set, tmp_path / "b") == [
        "labels/0000000001.png: 1 of 921600 values differ"]


@pytest.mark.parametrize("change, expect", [
    ("image", "pixels (0.0109%) differ"),
    ("ring", "1 rings or intensities differ"),
    ("intensity", "1 rings or intensities differ"),
    ("point", "xyz up to 2.000 mm"),
    ("drop", "shape"),
    ("instance", "1 of 921600 values differ"),
    ("lidar_label", "1 of"),
    ("pose", "up to 1.00e-06 apart"),
    ("json", "values differ"),
    ("missing", "only in reference"),
])
def test_the_rule_refuses_what_changes_the_data(tiny_set, tmp_path, change, expect):
    import cv2

    from smallobs_lite.files import save_npy

    seq = _copy(tiny_set, tmp_path / "b")
    scan = seq / "velodyne" / "0000000001.npy"
    if change == "image":
        path = seq / "image" / "0000000001.png"
        img = cv2.imread(str(path))
        img[:10, :10] ^= 1  # 100 pixels: 0.0109 % of the frame
        cv2.imwrite(str(path), img)
    elif change in ("ring", "intensity", "point", "drop"):
        pts = load_npy(scan)
        if change == "ring":
            pts[7, 4] = (pts[7, 4] + 1) % 16
        elif change == "intensity":
            pts[7, 3] += 1
        elif change == "point":
            pts[7, 2] += 0.002  # one range quantum
        else:
            pts = pts[1:]
        save_npy(scan, pts)
    elif change == "instance":
        path = seq / "ground_truth" / "instances" / "0000000000.png"
        inst = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        inst[0, 0] += 1
        cv2.imwrite(str(path), inst)
    elif change == "lidar_label":
        path = seq / "ground_truth" / "lidar_labels" / "0000000000.npy"
        lab = load_npy(path)
        lab[3, 0] += 1
        save_npy(path, lab)
    elif change == "pose":
        path = seq / "odometry" / "0000000001.npy"
        save_npy(path, load_npy(path) + 1e-6)
    elif change == "json":
        path = seq / "ground_truth" / "obstacles.json"
        js = json.loads(path.read_text())
        js[0]["position"][0] += 0.01
        path.write_text(json.dumps(js, indent=1) + "\n")
    else:
        (seq / "odometry" / "0000000001.npy").unlink()
    bad = _violations(tiny_set, tmp_path / "b")
    assert len(bad) == 1 and expect in bad[0], bad


QEMU = shutil.which("qemu-x86_64")


@pytest.mark.skipif(platform.machine() != "x86_64", reason="emulates an x86-64 CPU")
def test_regenerates_the_same_data_on_an_emulated_cpu_without_avx2(tiny_set, tmp_path):
    """Another CPU for real: qemu's user-mode emulation of a Sandy Bridge (AVX, no AVX2,
    no FMA) makes every library, the ray caster's Embree included, run other kernels
    than this machine's. Before the generator snapped the caster's inputs and recomputed
    the LiDAR's hit distances, its scans had returns a range quantum (2 mm) apart here
    (Embree's float32 distance, rounded otherwise without FMA)."""
    if QEMU is None:
        pytest.fail("qemu-x86_64 is needed to emulate another CPU: sudo apt-get install -y "
                    "qemu-user (bash setup.sh test does it as root)")
    code = ("import json, sys; from smallobs_lite.cpu import dispatch_report; "
            "from smallobs_lite.synth import generate; "
            "generate(sys.argv[1], preset='tiny', frames=2, progress=False); "
            "print(json.dumps(dispatch_report()))")
    python = str(Path(sys.prefix) / "bin" / "python")  # the venv's, not its target
    # OpenBLAS is told the emulated CPU's kernel family: under qemu-user its own detection
    # can follow the host (on an AMD Zen 5 host OpenBLAS 0.3.31 picked Haswell, whose FMA
    # kernels qemu 7.2 cannot run: SIGILL), while on an AVX2 host it found Sandybridge.
    env = dict(os.environ, OPENBLAS_CORETYPE="Sandybridge")
    r = subprocess.run([QEMU, "-cpu", "SandyBridge", python, "-c", code,
                        str(tmp_path / "emulated")], capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    used = json.loads(r.stdout.strip().splitlines()[-1])
    assert used["numpy"] == [] and used["torch"] == "DEFAULT", used
    assert used["openblas"] == "Sandybridge" and "AVX2" not in used["opencv"], used
    cmp = compare_data(tiny_set, tmp_path / "emulated")
    assert not cmp.violations, cmp.summary()


def test_compare_data_command(tiny_set, tmp_path, capsys):
    from smallobs_lite.cli import main

    seq = _copy(tiny_set, tmp_path / "b")
    assert main(["compare-data", str(tiny_set), str(tmp_path / "b")]) == 0
    assert "0 beyond it" in capsys.readouterr().out
    (seq / "labels" / "0000000000.png").write_bytes(
        (seq / "labels" / "0000000001.png").read_bytes())
    assert main(["compare-data", str(tiny_set), str(tmp_path / "b")]) == 1
    assert "BEYOND  test/syn_tiny/labels/0000000000.png" in capsys.readouterr().out
    assert main(["compare-data", str(tiny_set), str(tmp_path / "nowhere")]) == 2
    assert "other" in capsys.readouterr().err


@pytest.mark.parametrize("path", SEQS, ids=lambda p: p.name)
def test_every_sample_sequence_loads(path):
    seq = load_sequence(path)
    assert len(seq) >= 8 and seq.num_labelled == len(seq)
    for f in seq:
        assert f.image.shape == (720, 1280, 3)
        assert set(np.unique(f.label).tolist()) <= set(range(10))
        assert f.points.shape[1] == 5 and f.pose is not None


def test_splits_and_obstacle_kinds():
    assert {p.parent.name for p in SEQS} == set(SPLITS)
    kinds = set()
    for p in SEQS:
        kinds |= {o["kind"] for o in json.loads((p / "ground_truth" / "obstacles.json")
                                               .read_text())}
    assert len(kinds) >= 7  # of the 8 kinds, in 40 frames


def test_sparse_like_a_vlp16():
    rows = [r for p in SEQS for r in obstacle_visibility(p)]
    bands = {b["band"]: b for b in summarise_visibility(rows)}
    # Near obstacles are often hit; from 20 m on most are missed in any one scan.
    assert bands["0-10 m"]["fraction_hit"] > 0.4
    assert bands["20-30 m"]["fraction_hit"] < 0.4 and bands["30-40 m"]["fraction_hit"] < 0.4
    # An obstacle around 30 m is crossed by one or two rings at most.
    for p in SEQS:
        for r in obstacle_visibility(p):
            if 25 <= r["distance"] < 35 and r["lidar_points"]:
                lab = load_npy(p / "ground_truth" / "lidar_labels" / f"{r['frame']:010d}.npy")
                pts = load_npy(p / "velodyne" / f"{r['frame']:010d}.npy")
                rings = np.unique(pts[lab[:, 1] == r["instance"], 4])
                assert len(rings) <= 2
