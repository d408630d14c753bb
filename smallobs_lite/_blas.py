"""numpy's BLAS on one thread, unless the user chose a count: imported first by the
package (``smallobs_lite/__init__.py``).

The package's BLAS calls are small matrix products ((N, 3) points by (3, 3) rotations, a
few hundred planes by (4, N) points) made every millisecond; OpenBLAS shares the larger
ones with a worker thread, which then spins for a while before it sleeps, so the worker
never slept and kept a second core busy for nothing. Measured on 2 cores: the course's
temporal pipeline took the same 13 ms a frame, with 27 against 13 ms of CPU; chapter 05
headless 80 s either way, with 95 against 82 s of CPU. Each element of a matrix product is
summed by one thread on either count, so the package's numbers are the same
(tests/test_blas_threads.py); a long 1-D dot product would not be, and the package has
none.

Your own numpy code in the same process, and the processes it starts (they inherit
``OPENBLAS_NUM_THREADS``), get one BLAS thread too. Set ``OPENBLAS_NUM_THREADS`` (or
``OMP_NUM_THREADS``, ``GOTO_NUM_THREADS``, ``MKL_NUM_THREADS``, ``BLIS_NUM_THREADS``)
before importing the package to keep a count of your own.
"""

import os

#: Variables through which a user chooses BLAS threads: any of them set, the package
#: leaves every count alone.
USER_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS",
                  "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def one_thread() -> None:
    """Set ``OPENBLAS_NUM_THREADS=1`` (read by BLAS libraries loaded later, scipy's, and by
    child processes) and limit the BLAS libraries numpy has loaded to one thread with
    threadpoolctl (whichever vendor: OpenBLAS, MKL, BLIS, FlexiBLAS), unless one of
    :data:`USER_VARIABLES` is set."""
    if any(v in os.environ for v in USER_VARIABLES):
        return
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import numpy  # noqa: F401  (loads its BLAS, so that the limit below reaches it)

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # a minimal install: a pthreads OpenBLAS still read the variable
        return
    threadpool_limits(1, user_api="blas")



def blas_threads() -> int | None:
    """The thread count of the BLAS libraries loaded now (the largest, if several), None
    without threadpoolctl; reported by ``sol.setup()``."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    counts = [lib["num_threads"] for lib in threadpool_info() if lib.get("user_api") == "blas"]
    return max(counts) if counts else None


def user_chosen() -> bool:
    """True when the user had set one of :data:`USER_VARIABLES` when the package was
    imported (it kept their count); the package's own setting does not count."""
    return _USER_SET


#: Read once, before :func:`one_thread` sets ``OPENBLAS_NUM_THREADS`` itself.
_USER_SET = any(v in os.environ for v in USER_VARIABLES)
one_thread()
