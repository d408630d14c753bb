"""The command line: help lists the subcommands; errors are one clear line."""

from __future__ import annotations

import subprocess
import sys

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
    from smallobs_lite.datasets import samples_root

    seq_dir = samples_root() / "test" / "syn_test_curb"
    out = tmp_path / "refined.json"
    assert main(["calibrate", str(seq_dir), "--frames", "0:12", "--select", "truth",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rotation error" in text and "px ->" in text and out.is_file()
    refined = Calibration.load(out)
    original = Calibration.load(seq_dir / "calib.json")
    assert not (refined.T_cam_lidar == original.T_cam_lidar_coarse).all()
    assert main(["calibrate", str(seq_dir), "--out", str(out)]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    assert main(["calibrate", str(seq_dir), "--frames", "x:y"]) == 2


def test_train_and_evaluate_cli(tmp_path, capsys):
    import json

    import numpy as np

    from smallobs_lite._io import read_label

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
    assert {"idr", "idr_per_frame", "ifdr", "pdr", "miou"} <= set(metrics)
    files = sorted(preds.rglob("*.png"))
    assert len(files) == 24  # 2 test sequences x 12 frames, named like the labels
    p = read_label(files[0])
    assert p.shape == (720, 1280) and set(np.unique(p).tolist()) <= {0, 1, 2}
    assert main(["evaluate", str(tmp_path / "nothing")]) == 2
