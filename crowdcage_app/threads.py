"""Threads: BLAS runs on one thread, and the few big products are split by hand.

OpenBLAS splits even a ``(14400, 40) @ (40,)`` product over its threads.  When the
other core is busy (the UI thread painting, another process), the second thread waits
for the scheduler: such a product took 75 us median but 12 ms at worst here, against
150 us and 0.5 ms on one thread.  A drag frame or a snapback is a chain of such
products.  Switching the thread count per call (threadpoolctl) is process-wide and
raced between Python threads (a stress test left BLAS on the wrong count), so the
count is set once, when :mod:`crowdcage_app` is imported: one thread, for every
OpenBLAS loaded now (numpy's) or later (scipy's reads the environment variable when
it loads).  The one product big enough to want both cores, the update of every
enclosed point, runs on :func:`worker_pool` threads over blocks of points instead
(:mod:`crowdcage_app.solve.enclosed_update`).
"""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from typing import Iterator


def usable_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def use_one_blas_thread() -> None:
    """Put every OpenBLAS of the process, loaded or still to load, on one thread."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from threadpoolctl import threadpool_limits
    threadpool_limits(limits=1, user_api="blas")


@contextlib.contextmanager
def all_blas_threads() -> Iterator[None]:
    """Run the block with BLAS on every CPU: only for the benchmark's bare products,
    from a thread that is the only one using BLAS at the time."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=usable_cpus(), user_api="blas"):
        yield


@lru_cache(maxsize=1)
def worker_pool() -> ThreadPoolExecutor:
    """The process's threads for work split by hand, one per CPU (made on first use)."""
    return ThreadPoolExecutor(usable_cpus(), thread_name_prefix="crowdcage-worker")
