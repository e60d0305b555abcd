"""One BLAS thread for the small products of an interactive solve.

OpenBLAS splits even a ``(14400, 40) @ (40,)`` product over its threads.  When the
other core is busy (the UI thread painting, another process), the second thread
waits for the scheduler: such a product took 75 us median but 12 ms at worst here,
against 150 us and 0.5 ms on one thread.  A drag frame or a snapback is a chain of
such products, so one thread makes them predictable; the big update product (the
whole MVC matrix) keeps every thread.
"""

from __future__ import annotations

import contextlib
from functools import lru_cache
from typing import Iterator

from threadpoolctl import ThreadpoolController


@lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    # Finding the loaded BLAS libraries takes milliseconds: once per process.
    return ThreadpoolController()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with BLAS on one thread (about 10 us to enter and leave)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield
