"""Padding blend weights (section 4.2, Figure 4).

A point whose path leaves the cage within arc length ``L`` of it moves only partly:
``p_hat = gamma * deformed + (1 - gamma) * original`` with ``gamma`` an ease-in/ease-out
(smoothstep, C1) of ``L' / L``, where ``L'`` is the arc length along the path from the
point to the nearest place where the path leaves the cage.  The paper usually sets
``L`` to half of each path's arc length.

The cage boundary is not needed: the enclosed points of a path form runs of
consecutive frames, and the path leaves the cage right after the last point of a run
(or right before its first).  We put the crossing *at* that last enclosed point, so
its weight is 0 and the displacement reaches zero with zero slope exactly where the
untouched part of the path begins: the edited path stays C1 there (discretely, no
kink).  A run that contains the path's first (last) frame does not leave the cage at
that end, and a path enclosed from end to end keeps ``gamma = 1``.
"""

from __future__ import annotations

import numpy as np


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3 x^2 - 2 x^3`` of ``x`` clipped to [0, 1]: 0 and 1 with zero slope at the ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def padding_weights(points: np.ndarray, offsets: np.ndarray, point_indices: np.ndarray,
                    depth: float | None = None) -> np.ndarray:
    """Blend weight ``gamma`` of every enclosed point.

    Parameters
    ----------
    points : (P, 2) float64
        All path points (or time-track points), CSR by ``offsets``.
    offsets : (N + 1,) int64
        Character ``c`` owns rows ``offsets[c]:offsets[c + 1]``.
    point_indices : (k,) int64
        The enclosed points, ascending rows of ``points``.
    depth : float, optional
        Padding depth L in the units of ``points`` (>= 0; 0 means no padding).
        Default: half of each path's arc length.

    Returns
    -------
    (k,) float64
        ``gamma`` in [0, 1]: 1 at least L along the path from where it leaves the
        selection (and everywhere on a path that never leaves it), 0 at the last
        enclosed point before it leaves.
    """
    points = np.asarray(points, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    index = np.asarray(point_indices, dtype=np.int64)
    n_points = len(points)
    if (points.ndim != 2 or points.shape[1] != 2 or offsets.ndim != 1 or len(offsets) == 0
            or offsets[0] != 0 or offsets[-1] != n_points or (np.diff(offsets) < 0).any()):
        raise ValueError("points and offsets: expected (P, 2) points and CSR offsets "
                         "from 0 to P")
    if len(index) and (index[0] < 0 or index[-1] >= n_points or (np.diff(index) <= 0).any()):
        raise ValueError(f"point_indices: must be ascending rows of the {n_points} points")
    if depth is not None and not (np.isfinite(depth) and depth >= 0):
        raise ValueError(f"depth: must be a distance >= 0, got {depth!r}")
    if len(index) == 0:
        return np.zeros(0)
    return run_padding(points[index], offsets, index, run_depths(points, offsets, index, depth))


def _runs(offsets: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each enclosed point's character ``(k,)`` and whether it starts a run ``(k,)`` (a
    run: consecutive frames of one character)."""
    char = np.searchsorted(offsets, index, side="right") - 1
    new_run = np.ones(len(index), dtype=bool)
    new_run[1:] = (np.diff(index) != 1) | (np.diff(char) != 0)
    return char, new_run


def run_depths(points: np.ndarray, offsets: np.ndarray, point_indices: np.ndarray,
               depth: float | None = None) -> np.ndarray:
    """The padding depth ``(r,)`` of each run of enclosed frames: ``depth``, or by
    default half the arc length of the run's whole path (arguments as
    :func:`padding_weights`)."""
    index = np.asarray(point_indices, dtype=np.int64)
    char, new_run = _runs(offsets, index)
    owner = char[new_run]
    if depth is not None:
        return np.full(len(owner), float(depth))
    step = np.hypot(*np.diff(points, axis=0).T)
    ends = offsets[1:-1]
    step[ends[(ends > 0) & (ends < len(points))] - 1] = 0.0   # no length between characters
    arc = np.concatenate([[0.0], np.cumsum(step)])
    return 0.5 * (arc[offsets[owner + 1] - 1] - arc[offsets[owner]])


def run_padding(rest: np.ndarray, offsets: np.ndarray, point_indices: np.ndarray,
                depths: np.ndarray) -> np.ndarray:
    """:func:`padding_weights` from the enclosed points alone.

    Parameters
    ----------
    rest : (k, 2) float64
        The enclosed points' locations.
    offsets : (N + 1,) int64
    point_indices : (k,) int64
        Ascending.
    depths : (r,) float64
        :func:`run_depths`.

    Returns
    -------
    (k,) float64

    The arc lengths are sums over the enclosed points only, so a cage that keeps its
    points' rest locations and run depths gets the same weights back, bit for bit.
    """
    index = np.asarray(point_indices, dtype=np.int64)
    rest = np.asarray(rest, dtype=np.float64)
    char, new_run = _runs(offsets, index)
    depths = np.asarray(depths, dtype=np.float64)
    if len(depths) != int(new_run.sum()):
        raise ValueError(f"depths: expected one per run of enclosed frames "
                         f"({int(new_run.sum())}), got {len(depths)}")
    run = np.cumsum(new_run) - 1
    step = np.hypot(*np.diff(rest, axis=0).T)
    step[new_run[1:]] = 0.0                          # no length between runs
    arc = np.concatenate([[0.0], np.cumsum(step)])
    first = np.flatnonzero(new_run)
    last = np.r_[first[1:] - 1, len(index) - 1]
    owner = char[first]
    leaves_before = index[first] > offsets[owner]
    leaves_after = index[last] < offsets[owner + 1] - 1
    to_crossing = np.minimum(
        np.where(leaves_before[run], arc - arc[first[run]], np.inf),
        np.where(leaves_after[run], arc[last[run]] - arc, np.inf))
    depth = depths[run]
    inside = to_crossing >= depth   # also every point when the depth is 0
    ratio = np.divide(to_crossing, depth, out=np.ones(len(index)), where=~inside)
    return np.where(inside, 1.0, smoothstep(ratio))
