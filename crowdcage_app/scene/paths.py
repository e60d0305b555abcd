"""Local frames of motion paths and the interaction coordinates of eq. (1).

Section 3 of the paper: the tangent at point ``i`` is ``p[i+1] - p[i-1]`` and the
normal is that tangent turned by +90 degrees.  Neither is normalised: eq. (1) measures
offsets in units of these vectors.  At the two ends of a path we extrapolate the
missing neighbour linearly (``p[-1] = 2 p[0] - p[1]``), so the end tangent is
``2 (p[1] - p[0])`` and keeps the length scale of the interior ones.  A path of one
point has a zero tangent.
"""

from __future__ import annotations

import numpy as np


def rotate90(v: np.ndarray) -> np.ndarray:
    """``R v`` with ``R`` the rotation by +90 degrees; ``v : (..., 2)``."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def tangents(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Unnormalised tangents of every path point.

    Parameters
    ----------
    points : (P, 2) float64
    offsets : (N + 1,) int64
        CSR offsets, every character with at least one point.

    Returns
    -------
    (P, 2) float64
    """
    t = np.zeros_like(points)
    if len(points) < 2:
        return t
    t[1:-1] = points[2:] - points[:-2]
    starts, ends = offsets[:-1], offsets[1:] - 1
    long = ends > starts
    s, e = starts[long], ends[long]
    t[s] = 2.0 * (points[s + 1] - points[s])
    t[e] = 2.0 * (points[e] - points[e - 1])
    t[starts[~long]] = 0.0
    return t


def tangents_at(points: np.ndarray, offsets: np.ndarray, character: np.ndarray,
                frame: np.ndarray) -> np.ndarray:
    """:func:`tangents` of some path points only.

    Parameters
    ----------
    points : (P, 2) float64
    offsets : (N + 1,) int64
    character, frame : (K,) int64

    Returns
    -------
    (K, 2) float64
    """
    start, end = offsets[character], offsets[character + 1] - 1
    g = start + frame
    t = points[np.minimum(g + 1, end)] - points[np.maximum(g - 1, start)]
    one_sided = (g == start) != (g == end)
    t[one_sided] *= 2.0
    return t


def normals(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """``R`` times :func:`tangents`: ``(P, 2)`` float64."""
    return rotate90(tangents(points, offsets))


def local_coordinates(delta: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Coordinates ``(cx, cy)`` with ``delta = cx t + cy R t`` (eq. 1).

    Parameters
    ----------
    delta, tangent : (K, 2) float64
        Tangents must be non-zero.

    Returns
    -------
    (K, 2) float64
    """
    norm2 = np.einsum("ij,ij->i", tangent, tangent)
    return np.stack([np.einsum("ij,ij->i", delta, tangent),
                     np.einsum("ij,ij->i", delta, rotate90(tangent))], axis=1) / norm2[:, None]


def from_local(c: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Inverse of :func:`local_coordinates`: ``cx t + cy R t`` as ``(K, 2)``."""
    return c[:, :1] * tangent + c[:, 1:] * rotate90(tangent)


def interaction_coordinates(points: np.ndarray, offsets: np.ndarray, a: np.ndarray,
                            i: np.ndarray, b: np.ndarray, j: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """The ``(cx, cy)`` and ``(dx, dy)`` of eq. (1) for interactions ``(a, i, b, j)``.

    Parameters
    ----------
    points : (P, 2) float64
    offsets : (N + 1,) int64
    a, i, b, j : (K,) int64
        Character indices and frame indices within those characters; the tangents
        at both ends must be non-zero (see :func:`tangents`).

    Returns
    -------
    c, d : (K, 2) float64
        ``p_a_i - p_b_j`` in ``b``'s frame and ``p_b_j - p_a_i`` in ``a``'s frame.
    """
    t = tangents(points, offsets)
    pa, pb = offsets[a] + i, offsets[b] + j
    delta = points[pa] - points[pb]
    return local_coordinates(delta, t[pb]), local_coordinates(-delta, t[pa])
