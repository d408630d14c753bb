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
``OMP_NUM_THREADS``; ``MKL_NUM_THREADS`` where numpy is built on MKL, ``BLIS_NUM_THREADS``
on BLIS) before importing the package to keep a count of your own.
"""

import os

#: The variables each BLAS library reads for its thread count, by threadpoolctl's
#: ``internal_api`` name (a library not listed here: ``OMP_NUM_THREADS``).
READS = {"openblas": ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS"),
         "mkl": ("MKL_NUM_THREADS", "OMP_NUM_THREADS"),
         "blis": ("BLIS_NUM_THREADS", "OMP_NUM_THREADS")}
#: Every variable through which a user chooses BLAS threads.
USER_VARIABLES = tuple(dict.fromkeys(v for names in READS.values() for v in names))


def chosen(internal_api: str, environ=None) -> bool:
    """True when the user set a variable that this BLAS library reads (its count is
    theirs, and the package leaves it alone); an ``MKL_NUM_THREADS`` does not make an
    OpenBLAS count the user's. ``environ``: the variables to look in (default: the
    user's, as they were when the package was imported)."""
    env = _USER_ENV if environ is None else environ
    return any(v in env for v in READS.get(internal_api, ("OMP_NUM_THREADS",)))


def one_thread() -> None:
    """Set ``OPENBLAS_NUM_THREADS=1`` (read by OpenBLAS libraries loaded later, scipy's,
    and by child processes) and limit each BLAS library numpy has loaded to one thread
    with threadpoolctl (whichever vendor: OpenBLAS, MKL, BLIS, FlexiBLAS), except where
    the user set a variable that the library reads (:data:`READS`)."""
    if not chosen("openblas"):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import numpy  # noqa: F401  (loads its BLAS, so that the limit below reaches it)

    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:  # a minimal install: a pthreads OpenBLAS still read the variable
        return
    limits = {lib["prefix"]: 1 for lib in threadpool_info()
              if lib.get("user_api") == "blas" and not chosen(lib["internal_api"])}
    if limits:
        threadpool_limits(limits)


def blas_threads() -> tuple[int | None, bool]:
    """The thread count of the BLAS libraries loaded now (the largest, if several; None
    without threadpoolctl) and whether it is the user's: every loaded library reads a
    variable the user had set at import (the package's own ``OPENBLAS_NUM_THREADS`` does
    not count). Reported by ``sol.setup()``."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None, False
    libs = [lib for lib in threadpool_info() if lib.get("user_api") == "blas"]
    if not libs:
        return None, False
    return (max(lib["num_threads"] for lib in libs),
            all(chosen(lib["internal_api"]) for lib in libs))


#: The user's variables, read once, before :func:`one_thread` sets its own.
_USER_ENV = {v: os.environ[v] for v in USER_VARIABLES if v in os.environ}
one_thread()
