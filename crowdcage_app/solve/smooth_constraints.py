"""Many affine constraints with slowly varying rows, checked exactly at a fraction of the cost.

Temporal snapback keeps time running forwards on every pair of consecutive frames a
cage encloses: ``10^5`` constraints ``s_k(x) = rows_k @ x + consts_k >= 0`` over
``n ~ 40`` unknowns.  Evaluating all of them is a ``(q, n)`` product, memory bound
(2-3 ms for Table 2 row d, several times the QP it guards).  But consecutive pairs of
one track have nearly equal rows, so split them into blocks of ``b`` consecutive
constraints and write, with ``d = x - origin`` and ``d' = d - mean(d)``,

    s_k(x) = s_k(origin) + g_k mean(d) + (a_B + tau_k b_B + tau_k^2 c_B + e_k) @ d'

where ``g_k`` is the row's sum, ``a_B + tau_k b_B + tau_k^2 c_B`` the least-squares
parabola through the block's centred rows over their positions ``tau_k`` in the block
(centred: the rows drift smoothly along a track) and ``e_k`` what is left, bounded
both as ``|e_k @ d'| <= |e_k| |d'|`` and as ``<= max_k |e_k| @ |d'|`` (per vertex: a
drag moves a few vertices most).  Centring matters: a temporal drag shifts every
vertex by a similar amount, ``mean(d)`` is large and ``g_k`` (the change of the
padding weight between two frames) is zero inside the cage.  A block's lower bound
costs one ``(4 blocks, n)`` product for all blocks (in float32, with its rounding
allowed for) and the parabola's minimum over the block; only the blocks whose bound
does not clear the level are evaluated, exactly.  A line instead of the parabola
left 8,100 of Table 2 row (e)'s 72,000 blocks uncertified at its snapback's answer,
7,400 of them with every value above ``1e-3``; the parabola about 1,400.  Which
rows are certified depends on how smooth they are; the answers never do.  Bounds at
``x`` also bound every point between ``origin`` and ``x``
(:meth:`SmoothConstraints.toward_origin`), so a pull-back towards the origin needs no
new product.

A constraint's exact value is ``s_k(origin) + g_k mean(d) + rows'_k @ d'`` (the
same affine function, rounded differently from ``rows_k @ x + consts_k``: about
``1e-16`` of the terms).
"""

from __future__ import annotations

import numpy as np

#: Relative allowance for float64 rounding in a block's bound, of the bound's terms.
ROUNDING = 1e-9
#: Unit roundoff of float32: the bound's products are in float32, and a product of
#: ``n`` terms is off by at most ``(n + 2)`` times this of its terms' sizes (the
#: operands' own rounding included).
UNIT_32 = 2.0 ** -24
#: Roundings of the float32 arithmetic on a block's parabola after its product (the
#: least value over the block), each relative to the parabola's terms.
ELEMENTWISE_32 = 8
#: Constraints per chunk of the set-up's fits: bounds its temporary arrays.
CHUNK = 65536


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

    Attributes
    ----------
    n_blocks : int
    at_origin : (q,) float64
        The constraints' values at ``origin``.
    sums : (q,) float64
        The rows' sums.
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
        nb = self.n_blocks = len(c)
        tau = np.arange(self.block) - (self.block - 1) / 2
        self._tau_max = t = float(tau[-1])
        # Least squares parabola per block (least norm for b = 2, where a line is exact).
        powers = tau[:, None] ** np.arange(3)
        fit_of = np.linalg.pinv(powers)                          # (3, b)
        fit = np.empty((nb, 3, n))
        self._rest = np.empty(nb)
        rest_abs = np.empty((nb, n))
        for start in range(0, nb, CHUNK // self.block):
            part = self._centred[start:start + CHUNK // self.block]
            coef = np.einsum("jk,bkn->bjn", fit_of, part)
            left = part - np.einsum("kj,bjn->bkn", powers, coef)
            end = start + len(part)
            fit[start:end] = coef
            self._rest[start:end] = np.linalg.norm(left, axis=2).max(axis=1)
            rest_abs[start:end] = np.abs(left).max(axis=1)
        # The bounds' products read (4 blocks, n) each call: float32 halves it.  The
        # residuals' sizes are rounded up, lest the cast make them smaller.
        self._r32 = (n + 2 + ELEMENTWISE_32) * UNIT_32
        self._fit32 = fit.transpose(1, 0, 2).reshape(3 * nb, n).astype(np.float32)
        self._rest_abs32 = np.nextafter(rest_abs.astype(np.float32), np.float32(np.inf))
        # The bound's terms, each lowered by its rounding allowance (relative to the
        # term's size; the float32 products' relative to |a_B| + tau |b_B| + tau^2 |c_B|
        # and to max_k |e_k| @ |d'|).
        self._c_min = c.min(axis=1)
        self._c_low = self._c_min - ROUNDING * np.abs(c).max(axis=1)
        g_abs = ROUNDING * np.abs(g).max(axis=1)
        self._g_up, self._g_down = g.min(axis=1) - g_abs, g.max(axis=1) + g_abs
        norms = np.linalg.norm(fit, axis=2)
        fit_norm = norms[:, 0] + t * norms[:, 1] + t * t * norms[:, 2]
        self._spread = ROUNDING * (self._rest + fit_norm) + self._r32 * fit_norm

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
        d32 = d.astype(np.float32)
        a, b, c = (self._fit32 @ d32).reshape(3, -1)
        t = np.float32(self._tau_max)
        # The parabola's least value over [-t, t]: at an end, less (c t - |b|/2)^2 / c
        # when its vertex lies inside (c t > |b| / 2, so c > 0).
        b = np.abs(b)
        lowest = a + (c * t - b) * t
        inside = c * t - 0.5 * b
        np.maximum(inside, 0, out=inside)
        inside *= inside
        lowest -= np.divide(inside, c, out=np.zeros_like(c), where=inside > 0)
        size = float(np.linalg.norm(d))
        rest = (self._rest_abs32 @ np.abs(d32)).astype(np.float64) * (1 + self._r32)
        bound = self._c_low + shift * (self._g_up if shift >= 0 else self._g_down)
        bound += lowest
        bound -= np.minimum(self._rest * size, rest)
        bound -= size * self._spread
        return bound

    def likely_lowest(self, x: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        """``(j,)`` in each of the blocks ``blocks (j,)`` the constraint its parabola
        puts lowest at ``x (n,)``: an estimate (the residuals left out) of where the
        block's least value is, from a ``(3 j, n)`` product."""
        blocks = np.asarray(blocks, dtype=np.int64)
        shift, d = self._split(x)
        fit = self._fit32.reshape(3, self.n_blocks, self.n)[:, blocks].reshape(-1, self.n)
        a, b, c = (fit @ d.astype(np.float32)).reshape(3, -1, 1)
        tau = np.arange(self.block) - self._tau_max
        estimate = a + tau * (b + tau * c) + self._c[blocks] + self._g[blocks] * shift
        return np.minimum(blocks * self.block + np.argmin(estimate, axis=1), self.q - 1)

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
        index, values = self.evaluate(x, np.flatnonzero(bounds < level))
        low = values < level
        return index[low], values[low]

    def uncertain(self, bounds: np.ndarray, level: float = 0.0, first: int = 0) -> np.ndarray:
        """``(j,)`` the blocks whose bound is below ``level``, the ``first`` of lowest
        bound first (in order), where the lowest values are most likely to be."""
        chosen = np.flatnonzero(bounds < level)
        if len(chosen) > first > 0:
            chosen = chosen[np.argpartition(bounds[chosen], first - 1)]
        lowest = chosen[:first]
        chosen[:first] = lowest[np.argsort(bounds[lowest], kind="stable")]
        return chosen

    def minimum(self, x: np.ndarray, bounds: np.ndarray | None = None) -> float:
        """The smallest value over all constraints at ``x`` (inf without any).

        ``bounds`` are lower bounds at ``x`` when known (:meth:`bounds`,
        :meth:`toward_origin`).
        """
        if self.q == 0:
            return np.inf
        bounds = self.bounds(x) if bounds is None else bounds
        _, first = self.evaluate(x, np.flatnonzero(bounds == bounds.min()))
        best = float(first.min())
        # No block whose lower bound is above the best value found can hold a lower one.
        _, values = self.evaluate(x, np.flatnonzero(bounds < best))
        return min(best, float(values.min(initial=np.inf)))

    def _split(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        d = np.asarray(x, dtype=np.float64) - self.origin
        shift = float(d.mean())
        return shift, d - shift

    def evaluate(self, x: np.ndarray, blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact values of every constraint in the blocks ``blocks (j,)`` at ``x (n,)``.

        Returns
        -------
        index : (k,) int64
            The constraints, block by block in the order of ``blocks``.
        values : (k,) float64
        """
        chosen = np.asarray(blocks, dtype=np.int64)
        if len(chosen) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        shift, d = self._split(x)
        # One (k b, n) product: a stack of (b, n) ones runs a loop of small products.
        values = (self._centred[chosen].reshape(-1, self.n) @ d).reshape(-1, self.block)
        values += self._c[chosen] + self._g[chosen] * shift
        index = (chosen[:, None] * self.block + np.arange(self.block)).reshape(-1)
        keep = index < self.q                   # not the padded copies of the last row
        return index[keep], values.reshape(-1)[keep]


def _blocks(values: np.ndarray, block: int) -> np.ndarray:
    """``values (q, ...)`` as ``(ceil(q / block), block, ...)``, the last block padded with
    copies of the last value (which changes no bound)."""
    pad = -len(values) % block
    padded = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)])
    return padded.reshape(-1, block, *values.shape[1:])
