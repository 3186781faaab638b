"""One BLAS thread per process: the project's parallelism is across processes (sweep points, training workers),
and its matrices are small enough that BLAS threads only compete for the cores (bottom layer).

``OPENBLAS_NUM_THREADS`` works only when it is set before NumPy is imported (OpenBLAS reads it when it loads), and
most entry points have imported NumPy long before they run. :func:`pin_threads` therefore limits the BLAS pools
already loaded (through ``threadpoolctl``) and sets the variable (unless set) for a BLAS loaded later and for child
processes. torch keeps its own pool: where torch is used, ``torch.set_num_threads(1)`` stands beside it.
"""

from __future__ import annotations

import os

BLAS_ENV = "OPENBLAS_NUM_THREADS"
THREAD_ENV = {BLAS_ENV: "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The environment of a child process that runs one point of a sweep on one CPU (BLAS, OpenMP and torch pools)."""


def pin_threads() -> None:
    """One thread for every BLAS library of this process, loaded now or later; a thread count the user set in
    ``OPENBLAS_NUM_THREADS`` wins."""
    threads = os.environ.setdefault(BLAS_ENV, THREAD_ENV[BLAS_ENV])
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=max(1, int(threads)) if threads.isdigit() else 1, user_api="blas")


__all__ = ["BLAS_ENV", "THREAD_ENV", "pin_threads"]
