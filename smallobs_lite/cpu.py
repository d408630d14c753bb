"""Which CPU kernels the libraries pick on this machine, and how to narrow them.

numpy, OpenBLAS, torch (and the MKL inside it), OpenCV and numba each choose their
vectorised kernels at run time from the CPU's instruction sets. Kernels for other
instruction sets round the last bit of a float differently: numpy's AVX-512 builds of
``sin``, ``cos``, ``exp``, ``power`` (Intel's SVML) are not its AVX2 or C-library ones,
OpenBLAS has a kernel per CPU family, torch one per capability. So a float computed on
an AVX-512 Intel machine can differ in its last bit from the same float computed on an
AVX2-only AMD one, and a decision taken on such a float (which triangle a ray hits) can
flip. What the package promises across CPUs is stated in the README ("Same results on
another CPU"); the tests check it by running the same work in a child process whose
libraries are narrowed to their plainest kernels (:func:`narrowed_dispatch_env`), so that
a CPU dependence shows on the developers' own machine before a user meets it.

The ray caster (Open3D's Embree) is the exception: its kernels cannot be chosen, and
Open3D 0.20's build holds only SSE, AVX and AVX2 ones, so every x86-64 CPU with AVX2
runs the same one.

Explained in ``notebooks/00_setup_check.ipynb``.
"""

from __future__ import annotations

import ctypes
import glob
import os

__all__ = ["narrowed_dispatch_env", "dispatch_report"]

#: OpenBLAS kernel family of the narrowed run: a pre-AVX one (SSE4.2, like MKL's setting
#: below) that no current CPU selects by itself.
NARROW_OPENBLAS_CORE = "Nehalem"


def _opencv_dispatched() -> list[str]:
    """OpenCV's dispatched instruction sets that this CPU has (``*NAME`` without ``?``)."""
    import cv2

    return [w[1:] for w in cv2.getCPUFeaturesLine().split()
            if w.startswith("*") and not w.endswith("?")]


def narrowed_dispatch_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """An environment for a child process whose libraries use their plainest kernels.

    numpy: every dispatch target above its baseline disabled (``NPY_DISABLE_CPU_FEATURES``);
    OpenBLAS: the :data:`NARROW_OPENBLAS_CORE` kernels (``OPENBLAS_CORETYPE``); torch:
    its default, non-vectorised-capability kernels (``ATEN_CPU_CAPABILITY=default``) and
    MKL at SSE4.2 (``MKL_ENABLE_INSTRUCTIONS``); OpenCV: every dispatched instruction
    set this CPU has disabled (``OPENCV_CPU_DISABLE``); numba: a generic x86-64 target
    (``NUMBA_CPU_NAME``).

    Parameters
    ----------
    base : the environment to start from (default ``os.environ``).

    Returns
    -------
    dict of str: a copy of ``base`` with the switches set.
    """
    import numpy._core._multiarray_umath as umath

    env = dict(os.environ if base is None else base)
    env["NPY_DISABLE_CPU_FEATURES"] = " ".join(umath.__cpu_dispatch__)
    env["OPENBLAS_CORETYPE"] = NARROW_OPENBLAS_CORE
    env["ATEN_CPU_CAPABILITY"] = "default"
    env["MKL_ENABLE_INSTRUCTIONS"] = "SSE4_2"
    env["NUMBA_CPU_NAME"] = "generic"
    try:
        env["OPENCV_CPU_DISABLE"] = ",".join(_opencv_dispatched())
    except ImportError:
        pass
    return env


def _openblas_core() -> str | None:
    """The kernel family numpy's OpenBLAS picked (None where it cannot be asked)."""
    import numpy as np

    libs = glob.glob(os.path.join(os.path.dirname(np.__file__) + ".libs", "*openblas*.so*"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                     "openblas_get_corename64_", "openblas_get_corename"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return None


def dispatch_report() -> dict[str, object]:
    """What each library dispatches to in this process.

    Returns
    -------
    dict: ``numpy`` (the dispatch targets in use), ``openblas`` (kernel family),
    ``torch`` (CPU capability), ``opencv`` (dispatched instruction sets in use),
    ``numba`` (target CPU name); a library that is not installed is left out.
    """
    import numpy._core._multiarray_umath as umath

    out: dict[str, object] = {
        "numpy": [t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)],
        "openblas": _openblas_core(),
    }
    try:
        import torch

        out["torch"] = torch.backends.cpu.get_cpu_capability()
    except ImportError:
        pass
    try:
        out["opencv"] = _opencv_dispatched()
    except ImportError:
        pass
    try:
        import numba

        out["numba"] = numba.config.CPU_NAME or "host"
    except ImportError:
        pass
    return out
