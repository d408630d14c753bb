"""glibc's allocator kept from unmapping numpy's temporaries: imported first by the
package (``smallobs_lite/__init__.py``), like :mod:`smallobs_lite._blas`.

glibc's ``malloc`` gives a block above its mmap threshold (128 KiB at start) a mapping of
its own, unmapped again on ``free``, and hands the top of its heap back to the system
whenever more than its trim threshold (128 KiB) lies free there. The package's stages make
and drop numpy temporaries of 100 KiB to a few MiB thousands of times a second (one
float64 column of a 28,800-point sweep is 225 KiB; a training step's activations are
MiBs), so their memory went back to the system and returned page by page, each page a
fault. The package raises the mmap threshold to :data:`MMAP_THRESHOLD` (the ceiling of
glibc's own dynamic threshold on 64-bit systems) and the trim threshold to
:data:`TRIM_THRESHOLD`, with ``mallopt``. Timed in pairs
against glibc's settings (``python tests/bench/allocator_pairs.py``, figures in the
README's "The course", beside the BLAS threads): ``run_frame`` on a KITTI-size scan,
``predict()`` and a training step take 0.64-0.86x the time; the full VLP-16 sweep, whose
temporaries glibc's raised thresholds already kept, the same.

It changes where memory comes from, never what is computed (the committed stage outputs
are checked bit for bit with it, ``tests/test_stage_outputs.py``). The cost: freed memory
stays with the process for its next arrays instead of going back to the system at once,
up to :data:`TRIM_THRESHOLD` at the top of each of glibc's arenas (one per thread that
allocates, at most 8 per core), and more where live blocks sit above freed ones.

Left alone: a C library other than glibc (macOS, Windows, musl: their allocators keep
their own policies), an allocator preloaded in its place (``LD_PRELOAD`` naming one),
and a choice of the user's: ``SMALLOBS_MALLOC=system``, any of glibc's variables in
:data:`USER_VARIABLES`, or ``GLIBC_TUNABLES`` with a ``glibc.malloc`` setting.
"""

from __future__ import annotations

import os
import re

#: Blocks up to this size come from the heap.
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at the top of an arena kept for reuse, up to this size.
TRIM_THRESHOLD = 256 * 1024 * 1024
# mallopt's parameter numbers (glibc's malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: glibc's variables that set its heap's thresholds and arenas: a user who set one chose.
USER_VARIABLES = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_",
                  "MALLOC_MMAP_MAX_", "MALLOC_ARENA_MAX", "MALLOC_ARENA_TEST")
# Preloaded libraries that replace malloc: jemalloc, tcmalloc, mimalloc, Hoard, ...
_ALLOCATOR = re.compile(r"malloc|hoard", re.IGNORECASE)


def users_choice(environ) -> str | None:
    """Why the allocator is left alone by the user's choice (None: it is not).

    Parameters
    ----------
    environ : mapping of environment variables.
    """
    if environ.get("SMALLOBS_MALLOC", "").strip().lower() == "system":
        return "SMALLOBS_MALLOC=system"
    for v in USER_VARIABLES:
        if v in environ:
            return f"{v} is set"
    if "glibc.malloc." in environ.get("GLIBC_TUNABLES", ""):
        return "GLIBC_TUNABLES sets glibc.malloc"
    # LD_PRELOAD: entries separated by spaces or colons
    for entry in re.split(r"[\s:]+", environ.get("LD_PRELOAD", "")):
        if entry and _ALLOCATOR.search(os.path.basename(entry)):
            return f"another allocator is preloaded (LD_PRELOAD: {os.path.basename(entry)})"
    return None


def _glibc() -> bool:
    """Whether this process runs on glibc (``confstr`` asks the running C library)."""
    try:
        return os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (AttributeError, ValueError, OSError):
        return False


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
    why = users_choice(env)
    if why is not None:
        return f"the C library's settings ({why})"
    if not _glibc():
        return "the C library's own (not glibc)"
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return "the C library's own (mallopt not found)"
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # Either call fixes both thresholds (glibc stops raising them itself): the mmap one
    # first, and the trim one only where it was taken.
    if mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) != 1:
        return "glibc's defaults (mallopt refused the mmap threshold)"
    trim = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return (f"glibc, mmap threshold {MMAP_THRESHOLD >> 20} MiB, trim threshold "
            + (f"{TRIM_THRESHOLD >> 20} MiB" if trim else "glibc's (refused)")
            + " (set by the package; SMALLOBS_MALLOC=system before the import keeps "
            "glibc's)")


#: What :func:`configure` did at import.
STATE = configure()
