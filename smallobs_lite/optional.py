"""Optional dependencies, imported in one place with the fix in the error message.

The core (readers, LiDAR stage, maps) needs numpy, scipy and OpenCV only. Open3D (the
synthetic world's ray casting), torch (extrinsics refinement, the segmenter, the Conv-1D
baseline) and numba (the compiled breakpoint engine and camera shading) are extras: see
``pyproject.toml``.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import numbers
import os

__all__ = ["import_open3d", "import_torch", "has_numba", "torch_device", "torch_threads",
           "check_threads", "TORCH_THREADS", "SEGMENTER_THREADS", "available_cores",
           "blas_threads", "allocator_state"]

#: torch's CPU threads of a notebook kernel (``sol.setup()``) and of the small networks:
#: the Conv-1D baseline and the from-scratch loops of the chapters. A convolution splits
#: its sums across threads, so the same network on the same input gives other float
#: roundings with another count (1 and 2 threads: logits 2e-8 apart, and after 3 training
#: steps weights 1e-3 apart), and training amplifies that. One fixed thread gives the
#: chapters' Conv-1D numbers on every machine of one CPU kind and torch build; these
#: networks are too small for a second thread to pay. The extrinsics refinement's tensors
#: are too small for torch to split (its result does not depend on the count).
TORCH_THREADS = 1


def _cgroup_cpus(path: str = "/sys/fs/cgroup/cpu.max") -> int | None:
    """The CPUs a cgroup v2 quota allows (``cpu.max``: "QUOTA PERIOD", or "max"), rounded
    up; None without a quota or where the file cannot be read."""
    try:
        quota, period = open(path, encoding="ascii").read().split()[:2]
        if quota == "max":
            return None
        return max(1, -(-int(quota) // int(period)))
    except (OSError, ValueError):
        return None


def available_cores() -> int:
    """The CPU cores this process may run on: its affinity mask (``os.cpu_count()`` where
    the platform has none), capped by a container's CPU quota (cgroup v2 ``cpu.max``: a
    ``--cpus=2`` container on a 64-core host has 2, not 64)."""
    if hasattr(os, "sched_getaffinity"):
        n = max(1, len(os.sched_getaffinity(0)))
    else:
        n = max(1, os.cpu_count() or 1)
    quota = _cgroup_cpus()
    return n if quota is None else min(n, quota)


#: torch's CPU threads for the segmenter's training and prediction by default: every core
#: this process may use, so that a user waits least on the machine they have (on an idle
#: 2-core machine two threads take 0.56-0.60x the time of one per training step and
#: 0.65-0.79x per prediction in two runs: ``python -m smallobs_lite bench segmenter``;
#: idle threads sleep rather than spin, ``OMP_WAIT_POLICY`` in
#: ``smallobs_lite/__init__.py``, so that a busy machine costs little: with another job on
#: one of 2 cores a step of 8 crops of 96x192, the recipe's crops then, took 707 ms on two
#: threads, 655 on one). The promise is stated for the count: **the same seed and the same
#: thread count give the same network** (on one CPU kind and torch build); another count
#: trains another, equally valid, network. The count is recorded in every checkpoint and
#: run record, ``evaluate`` predicts with it, and ``--threads N`` (``TrainParams.threads``)
#: reproduces a record made with N: the committed one was made with 2.
SEGMENTER_THREADS = available_cores()


@functools.lru_cache(maxsize=1)
def preload_libusb() -> str | None:
    """Make libusb-1.0 loadable for Open3D without a system package.

    Open3D's wheel links libusb-1.0.so.0. When the system lacks it, the copy shipped by
    the ``libusb-package`` wheel is loaded into the process with RTLD_GLOBAL, which
    satisfies Open3D's dependency. Returns the library used, or None if none was found.
    """
    if ctypes.util.find_library("usb-1.0"):
        return "system"
    try:
        import libusb_package
    except ImportError:
        return None
    path = libusb_package.get_library_path()
    if path is None:
        return None
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return str(path)


@functools.lru_cache(maxsize=1)
def import_open3d():
    """Import Open3D, first making sure libusb-1.0 can be found.

    Raises ``ImportError`` with the one command that fixes a missing library.
    """
    preload_libusb()
    # Only Open3D's ray caster is used (3D views are plotly): its Jupyter web visualiser
    # would print two log lines into every notebook's first cell and start a WebRTC server.
    os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
    try:
        import open3d
    except ImportError as exc:
        if "libusb" in str(exc):
            raise ImportError(
                "Open3D needs the system library libusb-1.0. Fix: "
                "sudo apt-get install -y libusb-1.0-0   (or: pip install libusb-package)"
            ) from exc
        raise ImportError(f"Open3D is not installed ({exc}); run: bash setup.sh test") from exc
    return open3d


def torch_device(prefer: str | None = None) -> str:
    """``"cuda"`` when a CUDA device is usable (and not overridden), else ``"cpu"``.

    ``prefer`` or the environment variable ``SMALLOBS_DEVICE`` can force a device.
    """
    import torch

    want = prefer or os.environ.get("SMALLOBS_DEVICE")
    if want:
        if want.startswith("cuda") and not torch.cuda.is_available():
            raise RuntimeError(f"device {want!r} requested but torch sees no CUDA device")
        return want
    return "cuda" if torch.cuda.is_available() else "cpu"


def check_threads(n, what: str = "threads") -> int:
    """``n`` as an int if it is a whole number of at least 1, else ``ValueError`` naming
    ``what`` (the argument or field)."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"{what}: expected a whole number of threads, at least 1, got {n!r}")
    return int(n)


@contextlib.contextmanager
def torch_threads(n: int | None = None):
    """Run torch's CPU operators on exactly ``n`` intra-op threads inside the block, then
    restore the count (default :data:`TORCH_THREADS`). torch's count is per process: two
    Python threads that train at once share it.

    Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
    """
    torch = import_torch()
    n = TORCH_THREADS if n is None else check_threads(n)
    before = torch.get_num_threads()
    if before != n:
        torch.set_num_threads(n)
    try:
        yield n
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


def import_torch():
    """Import PyTorch (extrinsics refinement, the segmenter, the Conv-1D baseline), or
    raise ``ImportError`` with the command that installs the CPU build."""
    try:
        import torch
    except ImportError as exc:
        raise ImportError(
            f"PyTorch is not installed ({exc}); it is needed for the extrinsics refinement, "
            "the segmenter and the Conv-1D baseline. Fix: pip install torch==2.13.0 "
            "(on Linux point PIP_EXTRA_INDEX_URL at PyTorch's CPU wheel index first), or "
            "bash setup.sh env") from exc
    return torch


@functools.lru_cache(maxsize=1)
def has_numba() -> bool:
    """True when numba imports (the compiled breakpoint engine and camera shading)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def blas_threads() -> tuple[int | None, bool]:
    """numpy's BLAS threads now (None without threadpoolctl) and whether the user chose
    the count (a variable the loaded BLAS reads, ``OPENBLAS_NUM_THREADS``,
    ``OMP_NUM_THREADS``, ..., set before the import) rather than the package (one thread:
    ``smallobs_lite/_blas.py`` says why).
    Reported by ``sol.setup()``."""
    from ._blas import blas_threads as counted

    return counted()


def allocator_state() -> str:
    """What the package did to glibc's allocator at import (``smallobs_lite/_malloc.py``
    says why), or why it left it alone. Reported by ``sol.setup()`` and every ``bench``."""
    from ._malloc import STATE

    return STATE
