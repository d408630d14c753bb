"""glibc's allocator kept from unmapping numpy's temporaries: imported first by the
package (``smallobs_lite/__init__.py``), like :mod:`smallobs_lite._blas`.

glibc's ``malloc`` gives a block above its mmap threshold (128 KiB at start) a mapping of
its own, unmapped again on ``free``, and hands the top of its heap back to the system
whenever more than its trim threshold (128 KiB) lies free there. The package's stages make
and drop numpy temporaries of 100 KiB to a few MiB thousands of times a second (one
float64 column of a 28,800-point sweep is 225 KiB; a training step's activations are
MiBs), so their memory went back to the system and returned page by page, each page a
fault. The package raises the mmap threshold to glibc's largest, :data:`MMAP_THRESHOLD`,
and the trim threshold to :data:`TRIM_THRESHOLD`, with ``mallopt``. Timed in pairs
against glibc's settings (``python tests/bench/allocator_pairs.py``, figures in the
README's "The course", beside the BLAS threads): ``run_frame`` on a KITTI-size scan,
``predict()`` and a training step take 0.64-0.86x the time; the full VLP-16 sweep, whose
temporaries glibc's raised thresholds already kept, the same.

It changes where memory comes from, never what is computed (the committed stage outputs
are checked bit for bit with it, ``tests/test_stage_outputs.py``). The cost: up to
:data:`TRIM_THRESHOLD` of freed memory stays with the process for its next arrays, instead
of going back to the system at once.

Left alone: a C library other than glibc (macOS, Windows, musl: their allocators keep
their own policies), an allocator preloaded in its place (``LD_PRELOAD`` naming one),
and a choice of the user's: ``SMALLOBS_MALLOC=system``, any of glibc's ``MALLOC_*_``
variables, or ``GLIBC_TUNABLES`` with a ``glibc.malloc`` setting.
"""

from __future__ import annotations

import os
import platform

#: Blocks up to this size come from the heap (glibc's maximum on 64-bit systems).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at the heap's top kept for reuse, up to this size.
TRIM_THRESHOLD = 256 * 1024 * 1024
# mallopt's parameter numbers (glibc's malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: glibc's variables through which a user sets the allocator.
USER_VARIABLES = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_",
                  "MALLOC_MMAP_MAX_", "MALLOC_ARENA_MAX")


def _users_choice(environ) -> str | None:
    """Why the allocator is the user's to set (None: it is not)."""
    if environ.get("SMALLOBS_MALLOC", "").strip().lower() == "system":
        return "SMALLOBS_MALLOC=system"
    for v in USER_VARIABLES:
        if v in environ:
            return f"{v} is set"
    if "glibc.malloc." in environ.get("GLIBC_TUNABLES", ""):
        return "GLIBC_TUNABLES sets glibc.malloc"
    if "malloc" in os.path.basename(environ.get("LD_PRELOAD", "")).lower():
        return "another allocator is preloaded (LD_PRELOAD)"
    return None


def configure(environ=None) -> str:
    """Raise glibc's mmap and trim thresholds, unless left alone (see the module).

    Parameters
    ----------
    environ : mapping of the variables to read (default ``os.environ``).

    Returns
    -------
    str : what was done, as :data:`STATE` records it (``bench`` and ``sol.setup()``
    print it).
    """
    env = os.environ if environ is None else environ
    why = _users_choice(env)
    if why is not None:
        return f"the C library's settings ({why})"
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return "the C library's own (not glibc)"
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return "the C library's own (mallopt not found)"
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # the mmap threshold first: setting either fixes both (no more dynamic raising)
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    ok = (mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1) and ok
    if not ok:
        return "glibc's defaults (mallopt refused the thresholds)"
    return (f"glibc, mmap threshold {MMAP_THRESHOLD >> 20} MiB, trim threshold "
            f"{TRIM_THRESHOLD >> 20} MiB (set by the package; SMALLOBS_MALLOC=system "
            "before the import keeps glibc's)")


#: What :func:`configure` did at import.
STATE = configure()
