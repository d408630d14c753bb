"""numpy's BLAS (OpenBLAS) on one thread, unless the user chose a count: imported first by
the package (``smallobs_lite/__init__.py``), before anything imports numpy.

The package's products are (N, 3) by (3, 3) and a few hundred planes by (4, N): too small
to share, and an OpenBLAS worker spins for a while after every call it shares, so a LiDAR
stage calling BLAS every millisecond kept a second core busy for nothing. Measured on 2
cores: the course's temporal pipeline took the same 13 ms a frame, with 27 against 13 ms of
CPU; chapter 05 headless 80 s either way, with 95 against 82 s of CPU. Each output element
is summed by one thread either way, so the numbers are the same (tests/test_blas_threads.py).
The variable reaches BLAS libraries loaded later (scipy's) and child processes;
threadpoolctl sets the ones already loaded (numpy imported before this package).
"""

import os
import sys


def one_thread() -> None:
    """Set ``OPENBLAS_NUM_THREADS=1`` and limit the BLAS libraries already loaded, unless
    the variable is set (the user's choice is kept)."""
    if "OPENBLAS_NUM_THREADS" in os.environ:
        return
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    if "numpy" in sys.modules:
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # a minimal install: numpy keeps its own count
            return
        threadpool_limits(1, user_api="blas")


one_thread()
