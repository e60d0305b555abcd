"""Points and constraint terms of a spatial cage as affine functions of its unknowns.

The cage solver (:mod:`crowdcage_app.solve.arap`) has ``u`` unknown vertices ``X (u, 2)``,
flattened as ``x = X.reshape(-1) = [x0, y0, x1, y1, ...]``.  Every path point it cares
about is an affine function of them (eq. 4 with the padding blend of section 4.2):

    p_hat_k = rows[k] @ X + offsets[k],

with ``rows[k] = gamma_k * mvc_k @ basis[:m]`` and ``offsets[k] = (1 - gamma_k) p_k``
inside the cage, ``rows[k] = 0`` and ``offsets[k] = p_k`` outside it.  The motion
constraints of eq. (1) and the distance constraints of eq. (7) are then built from such
maps without knowing whether a point is inside, in the padding or fixed outside.

Tangents follow :mod:`crowdcage_app.scene.paths`: ``p[j + 1] - p[j - 1]``, with the
missing neighbour at a path end extrapolated linearly (end tangent ``2 (p1 - p0)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class AffinePoints:
    """``K`` points that are affine in the unknowns: ``p_k = rows[k] @ X + offsets[k]``.

    Attributes
    ----------
    rows : (K, u) float64
    offsets : (K, 2) float64
    """

    rows: np.ndarray
    offsets: np.ndarray

    def __call__(self, unknowns: np.ndarray) -> np.ndarray:
        """Positions ``(K, 2)`` for unknowns ``(u, 2)``."""
        return self.rows @ unknowns + self.offsets

    def __add__(self, other: "AffinePoints") -> "AffinePoints":
        return AffinePoints(self.rows + other.rows, self.offsets + other.offsets)

    def __sub__(self, other: "AffinePoints") -> "AffinePoints":
        return AffinePoints(self.rows - other.rows, self.offsets - other.offsets)

    def __rmul__(self, scale: float) -> "AffinePoints":
        return AffinePoints(scale * self.rows, scale * self.offsets)

    def take(self, index: np.ndarray) -> "AffinePoints":
        """The points ``index`` (an integer or boolean index over ``K``)."""
        return AffinePoints(self.rows[index], self.offsets[index])

    @staticmethod
    def where(mask: np.ndarray, yes: "AffinePoints", no: "AffinePoints") -> "AffinePoints":
        """Point-wise choice: ``yes`` where ``mask (K,)`` is true, else ``no``."""
        m = mask[:, None]
        return AffinePoints(np.where(m, yes.rows, no.rows), np.where(m, yes.offsets, no.offsets))


@dataclass(frozen=True)
class LinearTerm:
    """A least-squares term ``||matrix @ x - target||^2`` over the flattened unknowns.

    Attributes
    ----------
    matrix : (r, 2u) float64
        Columns in the order ``[x0, y0, x1, y1, ...]``.
    target : (r,) float64
    """

    matrix: np.ndarray
    target: np.ndarray


@dataclass(frozen=True)
class DistancePairs:
    """Pairs whose distance eq. (7) preserves: ``difference = p_hat_a - p_hat_b``.

    Attributes
    ----------
    difference : AffinePoints, K points
    rest_length : (K,) float64
        ``|p_a - p_b|`` before the edit.
    """

    difference: AffinePoints
    rest_length: np.ndarray


def handle_rows(mvc: np.ndarray, basis: np.ndarray | sp.spmatrix) -> np.ndarray:
    """Rows in unknown space of points given by their MVC: ``mvc @ basis[:m]``.

    Parameters
    ----------
    mvc : (k, m) float64
        Mean value coordinates w.r.t. the cage boundary (the first ``m`` mesh vertices).
    basis : (n, u) float64 array or sparse matrix
        Mesh vertices as functions of the unknowns, see :mod:`crowdcage_app.solve.arap`.

    Returns
    -------
    (k, u) float64
    """
    boundary = basis[:mvc.shape[1]]
    # mvc @ sparse would give an np.matrix; go through the sparse side instead.
    return np.asarray((boundary.T @ mvc.T).T) if sp.issparse(boundary) else mvc @ boundary


def enclosed_points(points: np.ndarray, mvc: np.ndarray, padding: np.ndarray,
                    basis: np.ndarray | sp.spmatrix) -> AffinePoints:
    """Affine maps of points inside a cage (eq. 4 with the padding blend).

    Parameters
    ----------
    points : (k, 2) float64
        Rest positions.
    mvc : (k, m) float64
    padding : (k,) float64
        Blend weight ``gamma`` in [0, 1]: 1 follows the cage, 0 stays put.
    basis : (n, u) float64 array or sparse matrix

    Returns
    -------
    AffinePoints, k points
    """
    gamma = np.asarray(padding, dtype=np.float64)[:, None]
    return AffinePoints(gamma * handle_rows(mvc, basis), (1.0 - gamma) * points)


def fixed_points(points: np.ndarray, n_unknowns: int) -> AffinePoints:
    """Points that do not depend on the unknowns (outside the cage), ``points (K, 2)``."""
    return AffinePoints(np.zeros((len(points), n_unknowns)), np.asarray(points, dtype=np.float64))


def path_points(points: np.ndarray, path_offsets: np.ndarray, point_indices: np.ndarray,
                enclosed: AffinePoints, character: np.ndarray, frame: np.ndarray
                ) -> tuple[AffinePoints, AffinePoints, AffinePoints]:
    """Affine maps of path points and of their two neighbours along the path.

    Parameters
    ----------
    points : (P, 2) float64
        All path points of the scene (rest positions).
    path_offsets : (N + 1,) int64
        CSR offsets of the characters' paths.
    point_indices : (k,) int64
        Points inside the cage (rows of ``points``), ascending.
    enclosed : AffinePoints or EnclosedUpdate, k points
        Their maps, from :func:`enclosed_points` or a gesture's update (only ``take``
        is used).
    character, frame : (K,) int64
        The points asked for.

    Returns
    -------
    previous, here, following : AffinePoints, K points each
        At a path end the missing neighbour is extrapolated, ``2 here - other``, so that
        ``following - previous`` is the tangent of :func:`crowdcage_app.scene.paths.tangents`;
        a path of one point gets itself as both neighbours (zero tangent).
    """
    start, end = path_offsets[character], path_offsets[character + 1] - 1
    g = start + frame
    has_prev, has_next = g > start, g < end
    here = _lookup(points, point_indices, enclosed, g)
    prev = _lookup(points, point_indices, enclosed, np.where(has_prev, g - 1, g))
    nxt = _lookup(points, point_indices, enclosed, np.where(has_next, g + 1, g))
    prev = AffinePoints.where(~has_prev & has_next, 2.0 * here - nxt, prev)
    nxt = AffinePoints.where(has_prev & ~has_next, 2.0 * here - prev, nxt)
    return prev, here, nxt


def _lookup(points: np.ndarray, point_indices: np.ndarray, enclosed: AffinePoints,
            g: np.ndarray) -> AffinePoints:
    """Maps of global points ``g (K,)``: the enclosed map inside, fixed outside."""
    u = enclosed.take(np.zeros(0, dtype=np.int64)).rows.shape[1]
    if len(point_indices) == 0:
        return fixed_points(points[g], u)
    pos = np.minimum(np.searchsorted(point_indices, g), len(point_indices) - 1)
    inside = point_indices[pos] == g
    return AffinePoints.where(inside, enclosed.take(pos), fixed_points(points[g], u))


def motion_constraints(pa: AffinePoints, pb: AffinePoints,
                       pa_prev: AffinePoints, pa_next: AffinePoints,
                       pb_prev: AffinePoints, pb_next: AffinePoints,
                       c: np.ndarray, d: np.ndarray) -> LinearTerm:
    """Motion constraints ``E_M`` of eq. (1) for ``K`` interactions.

    Both lines of eq. (1) are kept: ``p_a - p_b - cx t_b - cy R t_b = 0`` with
    ``t_b = pb_next - pb_prev``, and the same with ``a`` and ``b`` swapped and ``d``.
    Tangents are not normalised, so the residual is linear in the unknowns.

    Parameters
    ----------
    pa, pb, pa_prev, pa_next, pb_prev, pb_next : AffinePoints, K points each
        ``p_a_i``, ``p_b_j`` and their neighbours along their paths (see
        :func:`path_points`).
    c, d : (K, 2) float64
        ``(cx, cy)`` and ``(dx, dy)`` of eq. (1).

    Returns
    -------
    LinearTerm with ``4 K`` rows: for interaction ``k`` the rows ``4k, 4k + 1`` are the
    x, y residual of the ``c`` line, ``4k + 2, 4k + 3`` those of the ``d`` line.
    """
    side_c = _motion_side(pa - pb, pb_next - pb_prev, c)
    side_d = _motion_side(pb - pa, pa_next - pa_prev, d)
    k, u = len(c), pa.rows.shape[1]
    matrix = np.stack([side_c[0], side_d[0]], axis=1).reshape(4 * k, 2 * u)
    target = np.stack([side_c[1], side_d[1]], axis=1).reshape(4 * k)
    return LinearTerm(matrix, target)


def _motion_side(delta: AffinePoints, tangent: AffinePoints, coords: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``delta - (cx I + cy R) tangent`` as ``(K, 2, 2u)`` rows and ``(K, 2)`` targets."""
    cx, cy = coords[:, 0], coords[:, 1]
    # cx I + cy R, with R the rotation by +90 degrees.
    frame = np.stack([np.stack([cx, -cy], -1), np.stack([cy, cx], -1)], axis=1)   # (K, 2, 2)
    # Row k, component r, unknown v, coordinate s (the flattening of X (u, 2)).
    rows = (np.einsum("kv,rs->krvs", delta.rows, np.eye(2))
            - np.einsum("kv,krs->krvs", tangent.rows, frame))
    constant = delta.offsets - np.einsum("krs,ks->kr", frame, tangent.offsets)
    # Explicit sizes: with K = 0 a -1 in reshape would be ambiguous.
    return rows.reshape(len(coords), 2, 2 * delta.rows.shape[1]), -constant


def distance_pairs(pa: AffinePoints, pb: AffinePoints, rest_a: np.ndarray,
                   rest_b: np.ndarray) -> DistancePairs:
    """Distance constraints ``E_B`` (eq. 7) between ``pa`` and ``pb``.

    Parameters
    ----------
    pa, pb : AffinePoints, K points each
    rest_a, rest_b : (K, 2) float64
        Their positions before the edit.
    """
    return DistancePairs(pa - pb, np.linalg.norm(rest_a - rest_b, axis=1))


def interaction_terms(points: np.ndarray, path_offsets: np.ndarray, point_indices: np.ndarray,
                      enclosed: AffinePoints, a: np.ndarray, i: np.ndarray, b: np.ndarray,
                      j: np.ndarray, c: np.ndarray, d: np.ndarray
                      ) -> tuple[LinearTerm, DistancePairs]:
    """``E_M`` and ``E_B`` of the interactions ``(a, i, b, j)`` that touch the cage.

    Interactions whose points (and neighbours) are all outside the cage only add a
    constant, so they are left out; that keeps the rows to what one cage sees in a
    scene of hundreds of thousands of points.

    Parameters
    ----------
    points : (P, 2) float64
    path_offsets : (N + 1,) int64
    point_indices : (k,) int64
        Points inside the cage, ascending.
    enclosed : AffinePoints or EnclosedUpdate, k points
    a, i, b, j : (K,) int64
        Character and frame indices as in :class:`crowdcage_app.scene.model.SpatialInteractions`.
    c, d : (K, 2) float64

    Returns
    -------
    motion : LinearTerm
    distance : DistancePairs
    """
    a_prev, pa, a_next = path_points(points, path_offsets, point_indices, enclosed, a, i)
    b_prev, pb, b_next = path_points(points, path_offsets, point_indices, enclosed, b, j)
    moving = [(p.rows != 0).any(axis=1) for p in (pa, pb, a_prev, a_next, b_prev, b_next)]
    m = np.logical_or.reduce(moving)
    motion = motion_constraints(pa.take(m), pb.take(m), a_prev.take(m), a_next.take(m),
                                b_prev.take(m), b_next.take(m), c[m], d[m])
    near = moving[0] | moving[1]
    ga, gb = path_offsets[a[near]] + i[near], path_offsets[b[near]] + j[near]
    return motion, distance_pairs(pa.take(near), pb.take(near), points[ga], points[gb])


def cut_interactions(point_indices: np.ndarray, path_offsets: np.ndarray, a: np.ndarray,
                     i: np.ndarray, b: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Which interactions the cage boundary cuts: one side inside, the other outside.

    Parameters
    ----------
    point_indices : (k,) int64
        Points inside the cage, ascending.
    path_offsets : (N + 1,) int64
    a, i, b, j : (K,) int64

    Returns
    -------
    (K,) bool
    """
    inside = _inside(point_indices, path_offsets)
    return inside[path_offsets[a] + i] != inside[path_offsets[b] + j]


def touching_interactions(point_indices: np.ndarray, path_offsets: np.ndarray,
                          a: np.ndarray, i: np.ndarray, b: np.ndarray, j: np.ndarray
                          ) -> np.ndarray:
    """Which interactions have at least one side inside the cage: ``(K,)`` bool.

    Parameters as for :func:`cut_interactions`.
    """
    inside = _inside(point_indices, path_offsets)
    return inside[path_offsets[a] + i] | inside[path_offsets[b] + j]


def rigid_interactions(point_indices: np.ndarray, padding: np.ndarray,
                       path_offsets: np.ndarray, a: np.ndarray, i: np.ndarray, b: np.ndarray,
                       j: np.ndarray) -> np.ndarray:
    """Which interactions move wholly with the cage: both sides and their neighbours
    along their paths (the tangents of eq. 1) inside it with padding weight 1.

    Parameters
    ----------
    point_indices : (k,) int64
        Points inside the cage, ascending.
    padding : (k,) float64
        Their blend weights.
    path_offsets : (N + 1,) int64
    a, i, b, j : (K,) int64

    Returns
    -------
    (K,) bool
    """
    full = np.zeros(int(path_offsets[-1]), dtype=bool)
    full[point_indices[padding == 1.0]] = True
    ok = np.ones(len(a), dtype=bool)
    for character, frame in ((a, i), (b, j)):
        g = path_offsets[character] + frame
        start, end = path_offsets[character], path_offsets[character + 1] - 1
        ok &= full[g] & full[np.maximum(g - 1, start)] & full[np.minimum(g + 1, end)]
    return ok


def relative_constraint_pins(point_indices: np.ndarray, path_offsets: np.ndarray,
                             a: np.ndarray, i: np.ndarray, b: np.ndarray, j: np.ndarray
                             ) -> np.ndarray:
    """Points to pin for interactions cut by the cage boundary (section 5.1, Figure 5).

    When one side of an interaction is inside the cage and the other outside, the
    inside point and its two neighbours along its path are pinned, which keeps its
    position and tangent direction and so the relation to the fixed outside point.

    Parameters
    ----------
    point_indices : (k,) int64
        Points inside the cage, ascending.
    path_offsets : (N + 1,) int64
    a, i, b, j : (K,) int64

    Returns
    -------
    (q,) int64
        Global point indices (rows of the scene's points), ascending, all inside the
        cage.  Pin them with :func:`enclosed_points` maps and their rest positions as
        targets.
    """
    inside = _inside(point_indices, path_offsets)
    g, owner = _cut_side(inside, path_offsets, a, i, b, j, inner=True)
    return _with_neighbours(g, owner, path_offsets, inside)


def carried_points(point_indices: np.ndarray, path_offsets: np.ndarray, a: np.ndarray,
                   i: np.ndarray, b: np.ndarray, j: np.ndarray, free: np.ndarray) -> np.ndarray:
    """The outside partners' interacting frames of interactions the cage cuts.

    ``carry`` mode: these points (each partner's frame and its two neighbours along
    its path, where they are ``free``) join the cage, so that the group moves together.

    Parameters
    ----------
    point_indices : (k,) int64
        Points inside the cage, ascending.
    path_offsets : (N + 1,) int64
    a, i, b, j : (K,) int64
    free : (P,) bool
        Points no other cage holds.

    Returns
    -------
    (q,) int64
        Global point indices outside the cage, ascending.
    """
    inside = _inside(point_indices, path_offsets)
    g, owner = _cut_side(inside, path_offsets, a, i, b, j, inner=False)
    return _with_neighbours(g, owner, path_offsets, free & ~inside)


def _inside(point_indices: np.ndarray, path_offsets: np.ndarray) -> np.ndarray:
    """``(P,)`` bool: the points of a cage."""
    inside = np.zeros(int(path_offsets[-1]), dtype=bool)
    inside[point_indices] = True
    return inside


def _cut_side(inside: np.ndarray, path_offsets: np.ndarray, a: np.ndarray, i: np.ndarray,
              b: np.ndarray, j: np.ndarray, inner: bool) -> tuple[np.ndarray, np.ndarray]:
    """Of each interaction the boundary cuts, the inside (``inner``) or outside side:
    its global point index and its character."""
    ga, gb = path_offsets[a] + i, path_offsets[b] + j
    cut = inside[ga] != inside[gb]
    a_side = inside[ga] == inner
    return np.where(a_side, ga, gb)[cut], np.where(a_side, a, b)[cut]


def _with_neighbours(g: np.ndarray, owner: np.ndarray, path_offsets: np.ndarray,
                     allowed: np.ndarray) -> np.ndarray:
    """Points ``g`` and their neighbours along their paths ``owner``, where ``allowed``."""
    start, end = path_offsets[owner], path_offsets[owner + 1]
    candidates = np.concatenate([g, g - 1, g + 1])
    same_path = (candidates >= np.tile(start, 3)) & (candidates < np.tile(end, 3))
    candidates = candidates[same_path]
    return np.unique(candidates[allowed[candidates]]).astype(np.int64)
