"""Many affine constraints with slowly varying rows, checked exactly at a fraction of the cost.

Temporal snapback keeps time running forwards on every pair of consecutive frames a
cage encloses: ``10^5`` constraints ``s_k(x) = rows_k @ x + consts_k >= 0`` over
``n ~ 40`` unknowns.  Evaluating all of them is a ``(q, n)`` product, memory bound
(2-3 ms for Table 2 row d, several times the QP it guards).  But consecutive pairs of
one track have nearly equal rows, so split them into blocks of ``b`` consecutive
constraints and write, with ``d = x - origin`` and ``d' = d - mean(d)``,

    s_k(x) = s_k(origin) + g_k mean(d) + (a_B + tau_k b_B + e_k) @ d'

where ``g_k`` is the row's sum, ``a_B + tau_k b_B`` the least-squares line through
the block's centred rows over their positions ``tau_k`` in the block (centred: the
rows drift smoothly along a track) and ``e_k`` what is left (``|e_k @ d'| <= |e_k|
|d'|``).  Centring matters: a temporal
drag shifts every vertex by a similar amount, ``mean(d)`` is large and ``g_k`` (the
change of the padding weight between two frames) is zero inside the cage.  A block's
lower bound costs one ``(2 blocks, n)`` product for all blocks (in float32, with its
rounding allowed for); only the blocks whose bound does not clear the level are
evaluated, exactly.  Which rows are certified depends on how smooth they are; the
answers never do.  Bounds at ``x`` also bound every point between ``origin`` and
``x`` (:meth:`SmoothConstraints.toward_origin`), so a pull-back towards the origin
needs no new product.

A constraint's exact value is ``s_k(origin) + g_k mean(d) + rows'_k @ d'`` (the
same affine function, rounded differently from ``rows_k @ x + consts_k``: about
``1e-16`` of the terms).
"""

from __future__ import annotations

import numpy as np

#: Relative allowance for float64 rounding in a block's bound, of the bound's terms.
ROUNDING = 1e-9
#: Allowance for the float32 product ``a_B @ d'``, relative to ``|a_B| |d'|``.
ROUNDING_32 = 1e-5


class SmoothConstraints:
    """Constraints ``rows @ x + consts >= level`` evaluated through block bounds.

    Parameters
    ----------
    rows : (q, n) float64
    consts : (q,) float64
    origin : (n,) float64
        Where the values are precomputed; bounds are tightest near it.
    block : int
        Consecutive constraints per block, >= 2 (the last block may be shorter).
        16 leaves about 100 of 7,200 blocks to evaluate after a Table 2 row (d)
        snapback, against 500 for a constant fit.
    """

    def __init__(self, rows: np.ndarray, consts: np.ndarray, origin: np.ndarray,
                 block: int = 16) -> None:
        rows = np.asarray(rows, dtype=np.float64)
        q, n = rows.shape
        if block < 2:
            raise ValueError(f"block: need at least 2 constraints to fit a line, got {block}")
        if np.shape(consts) != (q,) or np.shape(origin) != (n,):
            raise ValueError(f"consts must be ({q},) and origin ({n},), got "
                             f"{np.shape(consts)} and {np.shape(origin)}")
        self.n, self.q, self.block = n, q, int(block)
        self.origin = np.asarray(origin, dtype=np.float64).copy()
        sums = rows.sum(axis=1)
        # Per block, (blocks, b, ...); the flat views are the constraints themselves.
        self._c = c = _blocks(rows @ self.origin + consts, self.block)
        self._g = g = _blocks(sums, self.block)
        self._centred = _blocks(rows - (sums / n)[:, None], self.block)
        self.at_origin = c.reshape(-1)[:q]
        self.sums = g.reshape(-1)[:q]
        tau = np.arange(self.block) - (self.block - 1) / 2
        self._tau_max = float(tau[-1])
        nb = len(c)
        mean = self._centred.mean(axis=1)
        slope = np.einsum("k,bkn->bn", tau, self._centred) / float(tau @ tau)
        line = mean[:, None, :] + tau[None, :, None] * slope[:, None, :]
        self._rest = np.linalg.norm(self._centred - line, axis=2).max(axis=1)
        # The bounds' product reads (2 blocks, n) each call: float32 halves it.
        self._fit32 = np.stack([mean, slope], axis=1).reshape(2 * nb, n).astype(np.float32)
        # The bound's terms, each lowered by its rounding allowance (relative to the
        # term's size; the float32 product's relative to |a_B| + tau |b_B|).
        self._c_min = c.min(axis=1)
        self._c_low = self._c_min - ROUNDING * np.abs(c).max(axis=1)
        g_abs = ROUNDING * np.abs(g).max(axis=1)
        self._g_up, self._g_down = g.min(axis=1) - g_abs, g.max(axis=1) + g_abs
        fit_norm = np.linalg.norm(mean, axis=1) + self._tau_max * np.linalg.norm(slope, axis=1)
        self._spread = self._rest + ROUNDING * (self._rest + fit_norm) + ROUNDING_32 * fit_norm

    def rows(self, index: np.ndarray) -> np.ndarray:
        """Rows ``(j, n)`` of the constraints ``index``."""
        index = np.asarray(index, dtype=np.int64)
        centred = self._centred.reshape(-1, self.n)[index]
        return centred + (self.sums[index] / self.n)[:, None]

    def values(self, x: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Exact values ``(j,)`` of the constraints ``index`` at ``x (n,)``."""
        index = np.asarray(index, dtype=np.int64)
        shift, d = self._split(x)
        return (self.at_origin[index] + self.sums[index] * shift
                + self._centred.reshape(-1, self.n)[index] @ d)

    def bounds(self, x: np.ndarray) -> np.ndarray:
        """A lower bound ``(blocks,)`` on the values of each block at ``x (n,)``."""
        shift, d = self._split(x)
        fit = (self._fit32 @ d.astype(np.float32)).reshape(-1, 2)
        bound = self._c_low + shift * (self._g_up if shift >= 0 else self._g_down)
        bound += fit[:, 0]
        bound -= self._tau_max * np.abs(fit[:, 1])
        bound -= float(np.linalg.norm(d)) * self._spread
        return bound

    def toward_origin(self, bounds: np.ndarray, fraction: float) -> np.ndarray:
        """Block bounds at ``origin + fraction (x - origin)`` from ``bounds(x)``.

        Each value is affine along the segment, so it is at least the same blend of
        its value at the origin and its bound at ``x``; ``0 <= fraction <= 1``.
        """
        return (1.0 - fraction) * self._c_min + fraction * bounds

    def below(self, x: np.ndarray, level: float = 0.0, bounds: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Every constraint with value ``< level`` at ``x``, with its exact value.

        ``bounds`` are :meth:`bounds` at ``x`` when known.

        Returns
        -------
        index : (j,) int64, ascending
        values : (j,) float64
            All others are ``>= level`` (certified by their block's bound, or evaluated).
        """
        bounds = self.bounds(x) if bounds is None else bounds
        index, values = self._evaluate(x, bounds < level)
        low = values < level
        return index[low], values[low]

    def minimum(self, x: np.ndarray, bounds: np.ndarray | None = None) -> float:
        """The smallest value over all constraints at ``x`` (inf without any).

        ``bounds`` are lower bounds at ``x`` when known (:meth:`bounds`,
        :meth:`toward_origin`).
        """
        if self.q == 0:
            return np.inf
        bounds = self.bounds(x) if bounds is None else bounds
        _, first = self._evaluate(x, bounds == bounds.min())
        best = float(first.min())
        # No block whose lower bound is above the best value found can hold a lower one.
        _, values = self._evaluate(x, bounds < best)
        return min(best, float(values.min(initial=np.inf)))

    def _split(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        d = np.asarray(x, dtype=np.float64) - self.origin
        shift = float(d.mean())
        return shift, d - shift

    def _evaluate(self, x: np.ndarray, blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact values of every constraint in the blocks selected by a mask."""
        chosen = np.flatnonzero(blocks)
        if len(chosen) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        shift, d = self._split(x)
        values = self._centred[chosen] @ d + self._c[chosen] + self._g[chosen] * shift
        index = (chosen[:, None] * self.block + np.arange(self.block)).reshape(-1)
        values = values.reshape(-1)
        if chosen[-1] == len(self._c) - 1:      # drop the padded copies of the last row
            keep = index < self.q
            return index[keep], values[keep]
        return index, values


def _blocks(values: np.ndarray, block: int) -> np.ndarray:
    """``values (q, ...)`` as ``(ceil(q / block), block, ...)``, the last block padded with
    copies of the last value (which changes no bound)."""
    pad = -len(values) % block
    padded = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)])
    return padded.reshape(-1, block, *values.shape[1:])
