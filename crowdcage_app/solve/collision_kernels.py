"""Inner loops of collision avoidance, compiled: interpolating tracks, and the walkers' plans.

:func:`interpolate` is :meth:`.collision_detect.Tracks.at`: every query is a binary
search and a handful of scalar operations, which numpy spreads over a dozen passes
and temporaries.  A walker's plan (:mod:`.collision_zipper`) is a dynamic programme over about two hundred steps of a hundred
levels, and its cost compares every level with every neighbour at every step.  Both
loops are sequential over the steps or too small per step for numpy to pay its call
overhead, and every walker plans a few times per sweep, so they are compiled with
numba (``cache=True``: compiled once per installation, loaded from ``__pycache__``
after that).  They compute exactly what the array expressions they replace did, in
the same order of operations.  Import this module where it is used: numba takes half
a second to import, and only collision avoidance needs it.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def interpolate(points: np.ndarray, times: np.ndarray, offsets: np.ndarray, key: np.ndarray,
                base: float, span: float, chars: np.ndarray, t: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Positions of characters ``chars`` at times ``t``, linear between frames.

    Parameters
    ----------
    points : (P, 2) float64
    times, key : (P,) float64
    offsets : (N + 1,) int64
    base, span : float
        The tracks' search key is ``(times - base) + character * span``.
    chars : (q,) int64
    t : (q,) float64

    Returns
    -------
    positions : (q, 2) float64
        The end frames beyond the ends.
    present : (q,) bool
    """
    out = np.empty((len(t), 2))
    present = np.empty(len(t), dtype=np.bool_)
    for i in range(len(t)):
        c = chars[i]
        start, end = offsets[c], offsets[c + 1] - 1
        # Within the character's own rows: the same frame as a search of all of them
        # once clipped to the track, and a search that stays in cache.
        k = start + np.searchsorted(key[start:end + 1], (t[i] - base) + c * span,
                                    side="right") - 1
        k = min(max(k, start), max(end - 1, start))
        k1 = min(k + 1, end)
        t0 = times[k]
        dt = times[k1] - t0
        w = min(max((t[i] - t0) / dt if dt > 0 else 0.0, 0.0), 1.0)
        for axis in range(2):
            p0 = points[k, axis]
            out[i, axis] = p0 + w * (points[k1, axis] - p0)
        present[i] = times[start] <= t[i] <= times[end]
    return out, present


@numba.njit(cache=True)
def best_path(cost: np.ndarray, moves: np.ndarray, change: float, start: int,
              final: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Least-cost walk over levels, one move per step, moves changing one level at a time.

    Parameters
    ----------
    cost : (T, V) float64
        Cost of being at each level at each step (step 0 is the start).
    moves : (m,) int64
        Level changes per step, in order (a move may only follow itself or a neighbour
        in this list); one of them is 0.
    change : float
        Cost per position in ``moves`` changed between consecutive steps.
    start : int
        Level at step 0 (with the move 0).
    final : (V,) float64
        Cost of ending at each level.
    allowed : (T, m) bool
        Which moves may be made into each step.

    Returns
    -------
    (T,) int64
        Level at each step; ties go to the earliest source move, and at the end to
        the first (move, level) in row-major order.
    """
    steps, levels = cost.shape
    m = len(moves)
    total = np.full((m, levels), np.inf)
    new = np.empty((m, levels))
    for j in range(m):
        if moves[j] == 0:
            total[j, start] = 0.0
            break
    back = np.zeros((steps, m, levels), dtype=np.int8)
    for k in range(1, steps):
        for j in range(m):
            for v in range(levels):
                # State (j, v) comes from move j - 1, j or j + 1 at level v - moves[j].
                best, pick = np.inf, 0
                source = v - moves[j]
                if 0 <= source < levels:
                    for q in range(3):
                        p = j - 1 + q
                        option = np.inf
                        if 0 <= p < m:
                            option = total[p, source] + (0.0 if q == 1 else change)
                        if q == 0:
                            best = option
                        elif option < best:
                            best, pick = option, q
                new[j, v] = best + cost[k, v] if allowed[k, j] else np.inf
                back[k, j, v] = pick
        total, new = new, total
    j, level, least = 0, 0, np.inf
    for jj in range(m):
        for v in range(levels):
            if total[jj, v] + final[v] < least:
                j, level, least = jj, v, total[jj, v] + final[v]
    out = np.empty(steps, dtype=np.int64)
    for k in range(steps - 1, 0, -1):
        out[k] = level
        level, j = level - moves[j], j - 1 + back[k, j, level]
    out[0] = level
    return out


@numba.njit(cache=True)
def shortfall(mine: np.ndarray, theirs: np.ndarray, count: np.ndarray, keep: float,
              pieces: int, bend: float) -> np.ndarray:
    """Clearance missed below ``keep`` at every step and level, summed over the others.

    Parameters
    ----------
    mine : (T, V, 2) float64
        Where the planning character would be at each step, at each level (the levels
        trace a curve: along its path for lags, across it for lanes).
    theirs : (T, M, 2) float64
    count : (T, M) bool
        The others that count at each step.
    keep : float
    pieces, bend : int, float
        Only others within ``keep + bend`` of a ``pieces``-segment polyline through the
        levels are measured (the curve bends less than ``bend`` from it).

    Returns
    -------
    (T, V) float64
        Metres, summed over the others in their order.
    """
    steps, levels = mine.shape[0], mine.shape[1]
    others = theirs.shape[1]
    out = np.zeros((steps, levels))
    reach = keep + bend
    knots = np.empty(pieces + 1, dtype=np.int64)
    for q in range(pieces + 1):
        knots[q] = round(q * ((levels - 1) / pieces))     # as np.linspace(...).round()
    for t in range(steps):
        x0, y0 = mine[t, :, 0].min() - reach, mine[t, :, 1].min() - reach
        x1, y1 = mine[t, :, 0].max() + reach, mine[t, :, 1].max() + reach
        for o in range(others):
            px, py = theirs[t, o, 0], theirs[t, o, 1]
            if not (count[t, o] and x0 <= px <= x1 and y0 <= py <= y1):
                continue
            nearest = np.inf
            for q in range(pieces):
                ax, ay = mine[t, knots[q], 0], mine[t, knots[q], 1]
                ex, ey = mine[t, knots[q + 1], 0] - ax, mine[t, knots[q + 1], 1] - ay
                ee = ex * ex + ey * ey
                s = ((px - ax) * ex + (py - ay) * ey) / ee if ee > 0 else 0.0
                s = min(max(s, 0.0), 1.0)
                nearest = min(nearest, np.hypot(px - (ax + s * ex), py - (ay + s * ey)))
            if nearest >= reach:
                continue
            for v in range(levels):
                gap = np.hypot(mine[t, v, 0] - px, mine[t, v, 1] - py)
                out[t, v] += max(0.0, keep - gap)
    return out
