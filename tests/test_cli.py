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
