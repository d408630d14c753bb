"""The command line: help lists the subcommands; errors are one clear line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from smallobs_lite.cli import main


def test_help_lists_subcommands():
    out = subprocess.run([sys.executable, "-m", "smallobs_lite", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for cmd in ("check", "info"):
        assert f"    {cmd} " in out


def test_info_on_a_sequence(make_sequence, capsys):
    path = make_sequence(frames=2)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "frames     2" in out and "200 points" in out


def test_info_missing_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["info", str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: sequence folder not found") and "absent" in err


def test_check_passes_here(capsys):
    assert main(["check"]) == 0
    assert "All checks passed." in capsys.readouterr().out


def test_calibrate_cli(tmp_path, capsys):
    from smallobs_lite.data import Calibration
    from smallobs_lite.data.paths import samples_root

    seq_dir = samples_root() / "test" / "syn_test_curb"
    out = tmp_path / "refined.json"
    assert main(["calibrate", str(seq_dir), "--frames", "0:12", "--select", "truth",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "refined    error per axis" in text and "px ->" in text and out.is_file()
    assert "sigma      1-sigma per px of noise" in text and "observe" in text
    refined = Calibration.load(out)
    original = Calibration.load(seq_dir / "calib.json")
    assert not (refined.T_cam_lidar == original.T_cam_lidar_coarse).all()
    assert main(["calibrate", str(seq_dir), "--out", str(out)]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    assert main(["calibrate", str(seq_dir), "--frames", "x:y"]) == 2
    assert main(["calibrate", str(seq_dir), "--weak-max", "lots"]) == 2
    assert "--weak-max: expected a number or 'none'" in capsys.readouterr().err


def test_calibrate_pools_a_split_and_refuses_a_worse_result(tmp_path, capsys, monkeypatch):
    """Several sequences of one rig are pooled (a split folder expands to its sequences);
    a result with a higher loss, or a larger move along a weak direction than --weak-max,
    is refused and nothing is written."""
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.extrinsics import refine as refine_mod

    test_split = samples_root() / "test"
    assert main(["calibrate", str(test_split), "--frames-per-sequence", "3", "--edge", "1",
                 "--select", "truth"]) == 0
    text = capsys.readouterr().out
    assert "2 sequences pooled" in text and "road-edge points" in text
    assert main(["calibrate", str(test_split), "--frames", "0:3"]) == 2
    assert "--frames-per-sequence" in capsys.readouterr().err

    real = refine_mod.refine_extrinsics
    seq_dir = test_split / "syn_test_curb"
    out = tmp_path / "refined.json"
    for worse, message in (({"final_loss": 1e9}, "is higher than the start's"),
                           ({"weak_steps": np.array([3.0])}, "more than weak_max = 1")):
        def bad(*a, worse=worse, **k):
            res = real(*a, **k)
            for key, v in worse.items():
                setattr(res, key, v)
            return res

        monkeypatch.setattr(refine_mod, "refine_extrinsics", bad)
        assert main(["calibrate", str(seq_dir), "--frames", "0:4", "--select", "truth",
                     "--weak-max", "1", "--out", str(out)]) == 1
        assert message in capsys.readouterr().err and not out.exists()


def test_train_and_evaluate_cli(tmp_path, capsys):
    import json

    import numpy as np

    from smallobs_lite.files import read_label

    run = tmp_path / "runs" / "tiny"
    assert main(["train", "--input", "rgb+cm", "--data", "samples", "--out", str(run),
                 "--iters", "4", "--batch", "2", "--factor", "8", "--eval-every", "2"]) == 0
    assert (run / "model.pt").is_file() and (run / "history.json").is_file()
    assert main(["train", "--data", "samples", "--out", str(run), "--iters", "1"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["train", "--data", "samples", "--out", str(tmp_path / "r2"), "--crop",
                 "96by192"]) == 2
    assert "--crop: expected HxW" in capsys.readouterr().err
    preds = tmp_path / "preds"
    assert main(["evaluate", str(run), "--split", "test", "--save-predictions",
                 str(preds)]) == 0
    metrics = json.loads((run / "metrics_test.json").read_text())
    assert {"idr", "false_per_frame", "ifdr", "pdr", "miou", "operating_point"} <= set(metrics)
    files = sorted(preds.rglob("*.png"))
    assert len(files) == 24  # 2 test sequences x 12 frames, named like the labels
    p = read_label(files[0])
    assert p.shape == (720, 1280) and set(np.unique(p).tolist()) <= {0, 1, 2}
    assert main(["evaluate", str(tmp_path / "nothing")]) == 2


def test_a_checkpoint_is_evaluated_with_the_parameters_it_was_trained_with(tmp_path,
                                                                           monkeypatch):
    """Train with sigma 7 and d_th 0.3; evaluate rebuilds the inputs with 7 and 0.3 (the old
    CLI stored neither, and evaluate silently used the defaults)."""
    import json

    import numpy as np

    from smallobs_lite.data import load_sequence, load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.params import ConfidenceParams, LidarParams, MethodParams
    from smallobs_lite.segmenter import inputs, runs
    from smallobs_lite.segmenter.model import load_checkpoint

    run = tmp_path / "s7"
    assert main(["train", "--input", "rgb+cm", "--data", "samples", "--out", str(run),
                 "--iters", "2", "--batch", "2", "--factor", "8", "--eval-every", "2",
                 "--sigma", "7", "--d-th", "0.3", "--extrinsics", "coarse"]) == 0
    _, cfg = load_checkpoint(run / "model.pt")
    assert cfg["method"]["confidence"]["sigma"] == 7.0 and cfg["train"]["factor"] == 8
    assert cfg["method"]["lidar"]["d_th"] == 0.3 and cfg["extrinsics"] == "coarse"
    built = []

    def spy(sequences, input, params=None, **kw):
        out = inputs.build_set(sequences, input, params, **kw)
        built.append((params, kw, out))
        return out

    monkeypatch.setattr(runs, "build_set", spy)
    assert main(["evaluate", str(run), "--split", "test"]) == 0
    (params, kw, data), = built
    want = MethodParams(lidar=LidarParams(d_th=0.3), confidence=ConfidenceParams(sigma=7.0))
    assert params == want and kw["factor"] == 8 and kw["extrinsics"] == "coarse"
    metrics = json.loads((run / "metrics_test.json").read_text())
    assert metrics["params"]["method"]["confidence"]["sigma"] == 7.0
    # ... and those inputs differ from the default ones: the check could fail
    seqs = [load_sequence(p) for p in load_split(samples_root(), "test")]
    default = inputs.build_set(seqs, "rgb+cm", factor=8, extrinsics="coarse")
    assert not np.array_equal(default.x[:, 3], data.x[:, 3])
    np.testing.assert_array_equal(default.x[:, :3], data.x[:, :3])


def test_params_command_and_a_params_file(tmp_path, capsys):
    import json

    assert main(["params", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"]["confidence"]["sigma"] == 5.0 and d["train"]["iters"] == 1000
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"method": {"confidence": {"sigma": -1}}}))
    assert main(["train", "--data", "samples", "--out", str(tmp_path / "r"), "--params",
                 str(bad)]) == 2
    err = capsys.readouterr().err
    assert "--params method" in err and "confidence.sigma" in err
    assert main(["params"]) == 0
    assert "lidar.d_th" in capsys.readouterr().out


def test_ablate_settings_from_the_command_line(tmp_path):
    """A --params file's train section lands on top of the ablation's fine-tune recipe,
    --from-scratch trains every row with the package's recipe, and the flags that
    contradict each other are refused."""
    from smallobs_lite.cli import ablate_settings_of, build_parser
    from smallobs_lite.params import TrainParams

    def settings(*argv):
        return ablate_settings_of(build_parser().parse_args(["ablate", *argv]))

    d = settings()
    assert d.base == TrainParams() and (d.train.iters, d.train.lr) == (300, 1e-3)
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"train": {"batch": 4}, "base": {"iters": 50}}))
    s = settings("--params", str(f), "--iters", "20")
    assert (s.train.batch, s.train.iters, s.train.lr) == (4, 20, 1e-3)
    assert s.base.iters == 50 and s.base.batch == TrainParams().batch
    assert settings("--base-iters", "70").base.iters == 70
    scratch = settings("--from-scratch")
    assert scratch.base is None and scratch.train == TrainParams()
    with pytest.raises(ValueError, match="--base-iters: there is no base network"):
        settings("--from-scratch", "--base-iters", "5")
    f.write_text(json.dumps({"train": [1]}))
    with pytest.raises(ValueError, match="--params train: expected an object"):
        settings("--params", str(f))


def test_the_checkpoints_operating_point_reaches_evaluate_and_frame(tmp_path):
    """train records the operating point its validation chose; evaluate and frame classify
    with exactly that threshold and minimum size (edited here to two extremes)."""
    import json

    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.segmenter.model import load_checkpoint, save_checkpoint

    run = tmp_path / "run"
    assert main(["train", "--input", "rgb", "--data", "samples", "--out", str(run),
                 "--iters", "2", "--batch", "2", "--factor", "8", "--eval-every", "2"]) == 0
    model, cfg = load_checkpoint(run / "model.pt")
    assert 0 < cfg["operating_point"]["threshold"] < 1
    seq = sample_sequence("test", 0)
    obstacle = {}
    for name, point in (("never", {"threshold": 0.999, "min_pixels": 10 ** 7}),
                        ("always", {"threshold": 0.001, "min_pixels": 1})):
        save_checkpoint(run / "model.pt", model, {**cfg, "operating_point": point})
        assert main(["evaluate", str(run), "--split", "test"]) == 0
        metrics = json.loads((run / "metrics_test.json").read_text())
        assert metrics["operating_point"]["threshold"] == point["threshold"]
        assert metrics["operating_point"]["min_pixels"] == point["min_pixels"]
        out = tmp_path / name
        assert main(["frame", str(seq.path), "--frame", str(seq.indices[3]), "--out",
                     str(out), "--checkpoint", str(run / "model.pt")]) == 0
        rec = json.loads((out / "frame.json").read_text())["segmentation"]
        assert rec["operating_point"] == point
        obstacle[name] = (metrics["pdr"], rec["pixels"]["obstacle"])
    assert obstacle["never"] == (0.0, 0)
    assert obstacle["always"][0] > 0.5 and obstacle["always"][1] > 1000


def test_a_recording_numbered_from_100_goes_through_calibrate_and_pooling(tmp_path, capsys):
    """Real recordings rarely start at frame 0: frame numbers, not positions, choose the
    labelled frames of the pooled refinement (it raised IndexError from 100 on)."""
    import shutil

    from smallobs_lite.data import load_sequence, write_frame
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.extrinsics.refine import pool_samples
    from smallobs_lite.files import load_npy

    split = tmp_path / "rig"
    for src in sorted((samples_root() / "test").iterdir()):
        seq = load_sequence(src)
        dst = split / src.name
        for k in seq.indices[:6]:
            fr = seq.read_frame(k)
            write_frame(dst, k + 100, fr.image, fr.points, label=fr.label)
            (dst / "odometry").mkdir(parents=True, exist_ok=True)
            shutil.copy(src / "odometry" / f"{k:010d}.npy",
                        dst / "odometry" / f"{k + 100:010d}.npy")
        shutil.copy(src / "calib.json", dst / "calib.json")
        assert load_npy(dst / "odometry" / "0000000100.npy").shape == (7,)
    seqs = [load_sequence(p) for p in sorted(split.iterdir())]
    assert seqs[0].indices[0] == 100 and seqs[0].labelled_frames[:2] == [100, 101]
    samples = pool_samples(seqs, frames_per_sequence=3)
    assert {s.index for s in samples} <= set(range(100, 106))
    assert main(["calibrate", str(split), "--frames-per-sequence", "3"]) in (0, 1)
    assert "2 sequences pooled" in capsys.readouterr().out
    assert main(["calibrate", str(seqs[0].path), "--frames", "100:104"]) in (0, 1)
    assert f"{seqs[0].name}: 4 frames" in capsys.readouterr().out


def test_what_params_json_prints_is_what_params_takes(tmp_path, capsys):
    """`params --json` is the documented starting point for --params FILE.json: the file
    it prints must be accepted as it is (a section it printed once was refused)."""
    from smallobs_lite.cli import build_parser, main, train_params_of
    from smallobs_lite.params import TrainParams

    assert main(["params", "--json"]) == 0
    f = tmp_path / "params.json"
    f.write_text(capsys.readouterr().out)
    args = build_parser().parse_args(["train", "--out", str(tmp_path / "run"),
                                      "--params", str(f)])
    assert train_params_of(args) == TrainParams()
    assert main(["params"]) == 0
    assert "baselines.ransac_distance" in capsys.readouterr().out  # the table lists them
