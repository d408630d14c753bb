"""Environment checks used by the first cell of every notebook and by
``python -m smallobs_lite check``.

Explained in ``notebooks/00_setup_check.ipynb``.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import os
import random
from dataclasses import dataclass, field

import numpy as np

from ..optional import (
    SEGMENTER_THREADS,
    TORCH_THREADS,
    allocator_state,
    blas_threads,
    import_open3d,
    preload_libusb,
    torch_device,
)

__all__ = [
    "REQUIRED", "versions", "quick_mode", "torch_device", "SetupReport", "setup",
    "configure_jupyterlab",
]


#: Minimum versions the course is tested against (see environment.txt).
REQUIRED = {
    "numpy": "1.26",
    "scipy": "1.11",
    "matplotlib": "3.8",
    "opencv-python-headless": "4.8",
    "torch": "2.2",
    "open3d": "0.18",
    "ipywidgets": "8.1",
    "plotly": "5.18",
    "tqdm": "4.66",
    "numba": "0.60",
    "threadpoolctl": "3.1",
}


_IMPORT_NAME = {"opencv-python-headless": "cv2"}


_DIST_ALTERNATIVES = {"open3d": ("open3d-cpu", "open3d"), "opencv-python-headless": (
    "opencv-python-headless", "opencv-python", "opencv-contrib-python-headless")}


def _dist_version(name: str) -> str | None:
    for dist in _DIST_ALTERNATIVES.get(name, (name,)):
        try:
            return md.version(dist)
        except md.PackageNotFoundError:
            continue
    return None


def _vtuple(v: str) -> tuple[int, ...]:
    out = []
    for part in v.split("+")[0].split("."):
        digits = "".join(ch for ch in part if ch.isdigit())
        if not digits:
            break
        out.append(int(digits))
    return tuple(out)


def versions() -> dict[str, str | None]:
    """Installed version of each required package (None when missing)."""
    return {name: _dist_version(name) for name in REQUIRED}


def quick_mode() -> bool:
    """True when ``$SMALLOBS_QUICK`` is set to 1: the chapters that train or score many
    frames (02, 05, 06, 07) then shorten their runs. The test suite sets it when it
    executes the *student copy* of the course (the teacher copy always runs in full)."""
    return os.environ.get("SMALLOBS_QUICK", "") == "1"


@dataclass
class SetupReport:
    """What :func:`setup` found."""

    versions: dict[str, str | None]
    problems: list[str] = field(default_factory=list)
    device: str = "cpu"
    seed: int = 0
    libusb: str | None = None
    samples: str | None = None
    blas_threads: int | None = None
    blas_user: bool = False

    def __repr__(self) -> str:
        state = "ok" if not self.problems else f"{len(self.problems)} problem(s)"
        return f"SetupReport({state}, device={self.device!r}, seed={self.seed})"

    def __str__(self) -> str:
        lines = [f"smallobs_lite environment (seed {self.seed}, torch device {self.device}, "
                 f"torch CPU threads {TORCH_THREADS} in this kernel, {SEGMENTER_THREADS} for the "
                 "segmenter)"]
        if self.blas_threads is not None:
            why = ("your own, from the environment" if self.blas_user else
                   "set by the package; OPENBLAS_NUM_THREADS before the import keeps yours")
            lines.append(f"numpy's BLAS threads {self.blas_threads} ({why})")
        lines.append(f"memory allocator: {allocator_state()}")
        for name, ver in self.versions.items():
            lines.append(f"  {name:<24} {ver or 'MISSING'}")
        if self.samples:
            lines.append(f"  {'sample data':<24} {self.samples}")
        if self.problems:
            lines.append("Problems:")
            lines += [f"  - {p}" for p in self.problems]
        else:
            lines.append("All checks passed.")
        return "\n".join(lines)


def _check_samples(problems: list) -> str | None:
    """Every file listed in the sample data's manifest is present (fast; the sha256
    comparison is :func:`smallobs_lite.synth.verify_manifest`, run by the test suite)."""
    from pathlib import Path

    try:
        from ..data.paths import samples_root

        root = samples_root()
    except FileNotFoundError as exc:
        problems.append(str(exc))
        return None
    missing = []
    n = 0
    for line in (root / "MANIFEST.sha256").read_text().splitlines():
        parts = line.split(None, 1)
        if len(parts) != 2:
            continue
        n += 1
        if not (root / Path(parts[1].strip())).is_file():
            missing.append(parts[1].strip())
    if missing:
        problems.append(f"{root}: {len(missing)} of {n} sample files missing (e.g. "
                        f"{missing[0]}): run `python -m smallobs_lite synth --preset samples "
                        "--out data_samples --overwrite`")
        return None
    return f"{n} files in {root}"


def setup(seed: int = 0, verbose: bool = True, strict: bool = True) -> SetupReport:
    """The one setup cell of every notebook: check versions, Open3D, torch; seed RNGs.

    Parameters
    ----------
    seed : int
        Seeds Python's ``random``, numpy's legacy global generator and torch, and fixes
        torch's CPU threads to ``optional.TORCH_THREADS`` (one) for the whole kernel: the
        small networks (Conv-1D, the chapters' from-scratch loops) round their floats by
        the count, so a chapter's numbers would otherwise differ by machine. The segmenter
        trains and predicts on its own count (``TrainParams.threads``, every core by
        default); the synthetic renderer sets its own too.
    verbose : bool
        Print the report.
    strict : bool
        Raise ``RuntimeError`` listing every problem (with the fix) instead of
        continuing with a broken environment.
    """
    vers = versions()
    problems = []
    for name, minimum in REQUIRED.items():
        have = vers[name]
        if have is None:
            problems.append(f"{name} is missing: run `bash setup.sh lab` from the repository")
        elif _vtuple(have) < _vtuple(minimum):
            problems.append(f"{name} {have} is older than {minimum}: run `bash setup.sh lab`")
    libusb = preload_libusb()
    try:
        import_open3d()
    except ImportError as exc:
        problems.append(str(exc))
    for name in REQUIRED:
        if vers[name] is not None and name != "open3d":
            importlib.import_module(_IMPORT_NAME.get(name, name))
    samples = _check_samples(problems)
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - seeds the legacy global RNG some libraries use
    device = "cpu"
    if vers["torch"] is not None:
        import torch

        torch.manual_seed(seed)
        torch.set_num_threads(TORCH_THREADS)
        device = torch_device()
    blas, blas_user = blas_threads()
    report = SetupReport(versions=vers, problems=problems, device=device, seed=seed,
                         libusb=libusb, samples=samples, blas_threads=blas,
                         blas_user=blas_user)
    if verbose:
        print(report)
    if problems and strict:
        raise RuntimeError("environment check failed:\n" + "\n".join(problems))
    return report


def configure_jupyterlab(prefix: str | None = None) -> list[str]:
    """Quiet JupyterLab's start-up dialogs in this environment (called by setup.sh).

    Open3D depends on dash, whose old-style lab extension makes JupyterLab open a "Build
    Recommended" dialog over the course at every start; the news prompt is a second one.
    Writes ``etc/jupyter/labconfig/page_config.json`` (no build check) and
    ``share/jupyter/lab/settings/overrides.json`` (no news, no update check) under the
    environment's prefix. Returns the files written. Idempotent.
    """
    import json
    import sys
    from pathlib import Path

    root = Path(prefix or sys.prefix)
    files = {
        root / "etc" / "jupyter" / "labconfig" / "page_config.json":
            {"buildCheck": False, "buildAvailable": False},
        root / "share" / "jupyter" / "lab" / "settings" / "overrides.json":
            {"@jupyterlab/apputils-extension:notification": {"fetchNews": "false",
                                                             "checkForUpdates": False}},
    }
    written = []
    for path, content in files.items():
        current = {}
        if path.is_file():
            try:
                current = json.loads(path.read_text())
            except json.JSONDecodeError:
                current = {}
        merged = {**current, **content}
        if merged != current or not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(merged, indent=2) + "\n")
            written.append(str(path))
    return written
