"""The update of a drag frame: every enclosed point from the deformed cage boundary.

Eq. (4) with the padding blend of section 4.2, applied to the edit so far:

    p_new = p_now + gamma * mvc @ (boundary_new - boundary_now).

The ``(k, m)`` matrix ``gamma * mvc`` is the one big array of an edit (Table 2 row e:
2,306,000 x 40, 738 MB in float64) and the product is bound by the memory it reads.
So it is stored transposed, ``(m, k)``, in float32: half the bytes, in the layout that
streams (a bare product of row e's size took 68 ms row-major in float64, 36 ms
transposed, 24 ms transposed in float32 here).  Rounding stays small because the
product is of the boundary's *displacement*, not of its positions: the error is at
most ``(m + 2) 2**-24`` of the largest vertex displacement (2.5e-6 of it for 40
vertices in a convex cage; see ``EnclosedUpdate.relative_error``), whatever the scene's
coordinates, and a point that does not move (``gamma = 0``, or a boundary back where
it was) keeps its float64 position bit for bit.

The product runs over blocks of points, each added to the float64 positions while it
is still in cache, on the :func:`~crowdcage_app.threads.worker_pool` threads.  Exact
float64 maps of a few points (handles, interactions, the points a preview draws) come
from :meth:`EnclosedUpdate.take`.
"""

from __future__ import annotations

import numpy as np

from ..threads import usable_cpus, worker_pool
from .cage_terms import AffinePoints

#: Points per block of the threaded update: a block's float32 product (2 x BLOCK) and
#: its float64 positions stay in a core's cache (8192 was the fastest of 8k-128k here).
BLOCK = 8192
#: Fewest blocks per thread: below, handing work to a second thread costs more than it
#: saves (Table 2 row a, 14,040 points: 0.21 ms on two threads, 0.09 on one).
BLOCKS_PER_THREAD = 8


class EnclosedWeights:
    """The float32 weights ``gamma * mvc`` of a cage's enclosed points, transposed.

    They depend on the cage alone, not on where its points are now, so one set serves
    every gesture on the cage: the session keeps the last one (:class:`EnclosedUpdate`
    takes it), and a second drag of the same cage skips making its one big array.

    Parameters
    ----------
    mvc : (k, m) float64
        Mean value coordinates of the enclosed points w.r.t. the rest boundary.  Kept
        (not copied) for :meth:`EnclosedUpdate.take`.
    padding : (k,) float64
        Blend weights ``gamma`` in [0, 1].

    Attributes
    ----------
    mvc, padding
        The arrays given (``for_arrays`` compares them by identity).
    shape : tuple
        ``(k, m)``.
    weight_sum : float
        At least the largest ``sum_i |gamma w_i|`` of a point (1 in a convex cage, a
        little more in a concave one).
    """

    def __init__(self, mvc: np.ndarray, padding: np.ndarray) -> None:
        k, m = mvc.shape
        if padding.shape != (k,):
            raise ValueError(f"expected padding ({k},) for mvc ({k}, {m})")
        self.mvc, self.padding = mvc, np.asarray(padding, dtype=np.float64)
        self.shape = (k, m)
        self.rows_t = np.empty((m, k), dtype=np.float32)
        sums: list[float] = [0.0]

        def fill(block: slice, buffer: np.ndarray) -> None:
            rows_t = self.rows_t[:, block]
            rows_t[...] = (self.padding[block, None] * self.mvc[block]).T
            # Summed in float32 down the columns (a sum along each row's m entries is
            # several times slower), enlarged by the rounding of the entries and of
            # the m - 1 additions, so that it still bounds the float64 sums.
            sums.append(float(np.abs(rows_t).sum(axis=0).max(initial=0.0))
                        * (1.0 + (m + 2) * 2.0 ** -24))

        run_blocks(k, fill)
        self.weight_sum = max(sums)

    def for_arrays(self, mvc: np.ndarray, padding: np.ndarray) -> bool:
        """Whether these are the weights of exactly these arrays (the same objects)."""
        return self.mvc is mvc and self.padding is padding


class EnclosedUpdate:
    """Enclosed points of one cage as functions of its boundary, for one gesture.

    Parameters
    ----------
    weights : EnclosedWeights
        Of the cage's ``k`` enclosed points and ``m`` boundary vertices.
    values : (k, 2) float64
        The points now.
    boundary : (m, 2) float64
        The boundary now (``values`` belong to it).

    Attributes
    ----------
    shape : tuple
        ``(k, m)``.
    relative_error : float
        Bound on the error of :meth:`__call__` relative to the largest displacement of
        a boundary vertex: float32 rounding of the weights and of the displacement and
        float32 sums of ``m`` terms, times ``weights.weight_sum``.
    """

    def __init__(self, weights: EnclosedWeights, values: np.ndarray,
                 boundary: np.ndarray) -> None:
        k, m = weights.shape
        if values.shape != (k, 2) or boundary.shape != (m, 2):
            raise ValueError(f"expected values ({k}, 2) and boundary ({m}, 2) for weights "
                             f"({k}, {m})")
        self.weights = weights
        self._mvc, self._padding, self._rows_t = weights.mvc, weights.padding, weights.rows_t
        self._values = np.asarray(values, dtype=np.float64)
        self.boundary = np.array(boundary, dtype=np.float64)
        self.shape = (k, m)
        self._values_t = np.empty((2, k))

        def fill(block: slice, buffer: np.ndarray) -> None:
            self._values_t[:, block] = self._values[block].T

        run_blocks(k, fill)
        self.relative_error = (m + 2) * 2.0 ** -24 * weights.weight_sum

    def __call__(self, boundary: np.ndarray) -> np.ndarray:
        """Positions ``(k, 2)`` (float64, a transposed view) for a boundary ``(m, 2)``."""
        boundary = np.asarray(boundary, dtype=np.float64)
        if boundary.shape != self.boundary.shape:
            raise ValueError(f"boundary: expected shape {self.boundary.shape}, "
                             f"got {boundary.shape}")
        shift = np.ascontiguousarray((boundary - self.boundary).T, dtype=np.float32)
        out = np.empty((2, self.shape[0]))

        def update(block: slice, buffer: np.ndarray) -> None:
            part = buffer[:, :block.stop - block.start]
            np.matmul(shift, self._rows_t[:, block], out=part)
            np.add(self._values_t[:, block], part, out=out[:, block])

        run_blocks(self.shape[0], update)
        return out.T

    def take(self, index: np.ndarray) -> AffinePoints:
        """Exact float64 maps of the points ``index`` (an integer or boolean index)."""
        rows = self._padding[index, None] * self._mvc[index]
        return AffinePoints(rows, self._values[index] - rows @ self.boundary)


def run_blocks(k: int, work) -> None:
    """``work(block, buffer)`` for every block of ``k`` points, on the worker threads.

    Each thread takes a contiguous range of blocks (memory it streams through in
    order) and a ``(2, BLOCK)`` float32 buffer of its own.
    """
    starts = list(range(0, k, BLOCK))
    parts = max(1, min(usable_cpus(), len(starts) // BLOCKS_PER_THREAD))

    def run(first: int, last: int) -> None:
        buffer = np.empty((2, BLOCK), dtype=np.float32)
        for start in starts[first:last]:
            work(slice(start, min(start + BLOCK, k)), buffer)

    bounds = np.linspace(0, len(starts), parts + 1).astype(int)
    if parts == 1:
        run(0, len(starts))
        return
    futures = [worker_pool().submit(run, a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    for future in futures:
        future.result()
