"""Times as affine maps of a temporal cage's unknowns (section 5.2).

A point on a time track with mean value coordinates ``mu (n,)`` and padding weight
``gamma`` gets the new time ``t_hat = gamma * (mu @ u_hat_x) + (1 - gamma) * t``, affine
in the unknowns; :func:`time_rows` writes it as ``rows @ u_hat_x + consts``, which is
how handles (:func:`vertex_rows`, or the rows of a track point), synchronisations
(:func:`sync_rows`, eq. 2) and the pairs that keep time running forwards
(:func:`track_points`) enter :class:`~crowdcage_app.solve.temporal.TemporalProblem`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TrackPoints(NamedTuple):
    """Time-track points a temporal cage moves, and the consecutive pairs among them.

    Attributes
    ----------
    mu : (k, n) float64
        Mean value coordinates w.r.t. the cage boundary (zero rows for points outside).
    gamma : (k,) float64
        Padding weights in [0, 1]; 0 for points outside the cage.
    t : (k,) float64
        Reference times.
    pairs : (q, 2) int64
        ``(p, q)`` indices of consecutive frames of one track, earlier first.
    rows : (k,) int64
        Rows of the points in the scene's arrays: ``times[rows] = new_times(...)``.
    """

    mu: np.ndarray
    gamma: np.ndarray
    t: np.ndarray
    pairs: np.ndarray
    rows: np.ndarray


def time_rows(mu: np.ndarray, gamma: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New times as affine maps of the boundary times: ``t_hat = rows @ u_hat_x + consts``.

    Parameters
    ----------
    mu : (k, n) float64
    gamma : (k,) float64
    t : (k,) float64

    Returns
    -------
    rows : (k, n) float64
        ``gamma * mu``.
    consts : (k,) float64
        ``(1 - gamma) * t``.
    """
    gamma = np.asarray(gamma, dtype=np.float64)
    return gamma[:, None] * np.asarray(mu, dtype=np.float64), (1.0 - gamma) * np.asarray(t, float)


def vertex_rows(indices: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Handles on boundary vertices as :func:`time_rows`: unit rows, zero constants.

    Returns
    -------
    rows : (h, n) float64
    consts : (h,) float64
    """
    indices = np.asarray(indices, dtype=np.int64)
    return np.eye(n)[indices], np.zeros(len(indices))


def sync_rows(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
              g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Synchronisations ``t_a = t_b + g`` (eq. 2) as ``rows @ u_hat_x = rhs``.

    Parameters
    ----------
    a, b : ((s, n), (s,)) float64
        :func:`time_rows` of the two sides (a side outside the cage: zero row, its time).
    g : (s,) float64
        Offsets in seconds.

    Returns
    -------
    rows : (s, n) float64
    rhs : (s,) float64
    """
    return a[0] - b[0], np.asarray(g, dtype=np.float64) + b[1] - a[1]


def new_times(u_hat_x: np.ndarray, mu: np.ndarray, gamma: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``gamma * (mu @ u_hat_x) + (1 - gamma) * t``: the times after a temporal edit.

    Parameters
    ----------
    u_hat_x : (n,) float64
        Boundary vertex times.
    mu : (k, n) float64
    gamma : (k,) float64
    t : (k,) float64

    Returns
    -------
    (k,) float64
    """
    return gamma * (mu @ u_hat_x) + (1.0 - gamma) * t


def interval_ratios(u_hat_x: np.ndarray, u_x: np.ndarray) -> np.ndarray:
    """Interval ratios ``(u_hat_{i+1} - u_hat_i) / (u_{i+1} - u_i)`` around the boundary.

    Parameters
    ----------
    u_hat_x, u_x : (n,) float64
        New and rest boundary times.

    Returns
    -------
    (n,) float64
        Infinite or NaN where the rest interval is zero (see ``min_interval``).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.roll(u_hat_x, -1) - u_hat_x) / (np.roll(u_x, -1) - u_x)


def track_points(point_indices: np.ndarray, mvc: np.ndarray, padding: np.ndarray,
                 offsets: np.ndarray, times: np.ndarray) -> TrackPoints:
    """The enclosed points of a temporal cage plus their outside neighbours on each track.

    A frame just outside the cage keeps its time, so the pair it forms with the first
    (last) enclosed frame must stay increasing too; it joins with ``gamma = 0``.

    Parameters
    ----------
    point_indices : (k,) int64
        Enclosed rows of the scene's points, ascending (``Cage.point_indices``).
    mvc : (k, n) float64
        ``Cage.mvc``.
    padding : (k,) float64
        ``Cage.padding``.
    offsets : (N + 1,) int64
        The scene's CSR offsets.
    times : (P,) float64
        The scene's reference times.

    Returns
    -------
    TrackPoints
    """
    inside = np.asarray(point_indices, dtype=np.int64)
    character = np.searchsorted(offsets, inside, side="right") - 1
    first, last = offsets[character], offsets[character + 1] - 1
    before = inside[inside > first] - 1
    after = inside[inside < last] + 1
    rows = np.union1d(inside, np.concatenate([before, after]))
    where = np.searchsorted(rows, inside)
    n = mvc.shape[1]
    mu = np.zeros((len(rows), n))
    gamma = np.zeros(len(rows))
    mu[where], gamma[where] = mvc, padding
    owner = np.searchsorted(offsets, rows, side="right") - 1
    consecutive = (np.diff(rows) == 1) & (np.diff(owner) == 0)
    # Two outside frames keep their times: nothing to constrain.
    pairs = np.flatnonzero(consecutive & ((gamma[:-1] > 0) | (gamma[1:] > 0)))
    return TrackPoints(mu, gamma, np.asarray(times, float)[rows],
                       np.stack([pairs, pairs + 1], axis=1), rows)
