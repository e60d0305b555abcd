"""One drag gesture on a spatial cage: handles -> ARAP solve -> enclosed points -> snapback.

The unknowns are the cage's boundary vertices (the reduced basis: interior mesh vertices
follow them by mean value coordinates), so each drag frame solves a ``2m x 2m`` system
that is factorised once per gesture.  Enclosed points are affine in the boundary:

    p_new = p_now + gamma * mvc @ (boundary_new - boundary_now),

which is eq. (4) with the padding blend of section 4.2 applied to the edit so far; the
whole update is one ``(k, m) @ (m, 2)`` product
(:class:`~crowdcage_app.solve.enclosed_update.EnclosedUpdate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage, Scene, SceneError
from ..solve.arap import CageSolver, SolveError, reduced_basis
from ..solve.cage_terms import AffinePoints, interaction_terms, relative_constraint_pins
from ..solve.enclosed_update import EnclosedUpdate
from ..solve.snapback import SnapbackError, polygon_edges, snapback


class EditError(SceneError):
    """An edit cannot be carried out; the scene is unchanged."""


@dataclass(frozen=True)
class Handle:
    """A user handle on a cage: a boundary ``vertex`` index or a ``point`` inside it.

    ``to`` is the target for a dragged handle and None for a pin (which holds the
    handle where it is now).
    """

    vertex: int | None = None
    point: tuple[float, float] | None = None
    to: tuple[float, float] | None = None

    @classmethod
    def parse(cls, spec: dict, dragged: bool) -> "Handle":
        """From the script form ``{"vertex": 3, "to": [x, y]}`` or ``{"point": [x, y], ...}``."""
        if not isinstance(spec, dict) or ("vertex" in spec) == ("point" in spec):
            raise EditError(f"a handle needs exactly one of 'vertex' or 'point', got {spec!r}")
        if dragged and "to" not in spec:
            raise EditError(f"a dragged handle needs a target 'to', got {spec!r}")
        to = _xy(spec["to"], "to") if dragged else None
        if "vertex" in spec:
            if not isinstance(spec["vertex"], int) or isinstance(spec["vertex"], bool):
                raise EditError(f"handle vertex must be an integer index, got {spec['vertex']!r}")
            return cls(vertex=spec["vertex"], to=to)
        return cls(point=_xy(spec["point"], "point"), to=to)


def handle_row(handle: Handle, boundary: np.ndarray, cage_id: str) -> np.ndarray:
    """The handle as a ``(1, m)`` row over a cage's boundary vertices ``(m, 2)``.

    A vertex is its unit row.  A point follows the cage as it is now: its mean value
    coordinates w.r.t. the current boundary map a new boundary to its new place.
    """
    m = len(boundary)
    if handle.vertex is not None:
        if not 0 <= handle.vertex < m:
            raise EditError(f"cage {cage_id!r} has vertices 0..{m - 1}, got vertex {handle.vertex}")
        row = np.zeros((1, m))
        row[0, handle.vertex] = 1.0
        return row
    return mean_value_coordinates(np.array([handle.point]), boundary)


def _xy(value, name: str) -> tuple[float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise EditError(f"handle {name!r} must be two finite numbers, got {value!r}")
    return float(arr[0]), float(arr[1])


class SpatialGesture:
    """Precomputed solve of one cage for one gesture (one set of handles and pins).

    Parameters
    ----------
    scene : Scene
        Read for the current points and the spatial interactions.
    cage : Cage
        A spatial cage of ``scene``.
    dragged, pinned : list of Handle
        Dragged handles (with targets) and pins; at least one in total.
    weights : dict
        ``{"c": wc, "m": wm, "b": wb}`` of eq. (5).
    """

    field = "points"

    def __init__(self, scene: Scene, cage: Cage, dragged: list[Handle], pinned: list[Handle],
                 weights: dict[str, float]) -> None:
        if not dragged and not pinned:
            raise EditError(f"cage {cage.id!r}: a drag needs at least one handle")
        m = len(cage.boundary)
        self.cage = cage
        self.now = cage.current_boundary.copy()
        interior = cage.vertices[m:]
        self.basis = reduced_basis(mean_value_coordinates(interior, cage.boundary)
                                   if len(interior) else np.zeros((0, m)))
        self.values_now = scene.points[cage.point_indices]
        self.enclosed = EnclosedUpdate(cage.mvc, cage.padding, self.values_now, self.now)
        inter = scene.spatial
        motion, distance = interaction_terms(scene.points, scene.offsets, cage.point_indices,
                                             self.enclosed, inter.a, inter.i, inter.b, inter.j,
                                             inter.c, inter.d)
        relative = np.searchsorted(cage.point_indices, relative_constraint_pins(
            cage.point_indices, scene.offsets, inter.a, inter.i, inter.b, inter.j))
        handles = [self._handle_map(h) for h in dragged + pinned]
        self.n_dragged = len(dragged)
        pairs = self.enclosed.take(relative)
        self.handles = AffinePoints(np.vstack([h.rows for h in handles] + [pairs.rows]),
                                    np.vstack([h.offsets for h in handles] + [pairs.offsets]))
        self.fixed_targets = np.vstack(
            [h(self.now) for h in handles[self.n_dragged:]] + [self.values_now[relative]])
        self.dragged_start = np.array([h(self.now)[0] for h in handles[:self.n_dragged]]
                                      ).reshape(-1, 2)
        try:
            self.solver = CageSolver(cage.vertices, cage.triangles, self.basis, self.handles,
                                     motion=motion, distance=distance,
                                     wc=weights["c"], wm=weights["m"], wb=weights["b"])
        except (SolveError, ValueError) as exc:
            raise EditError(f"cage {cage.id!r}: cannot set up the solve ({exc})") from None
        self.solution = self.now.copy()
        self._started = False

    def _handle_map(self, handle: Handle) -> AffinePoints:
        return AffinePoints(handle_row(handle, self.now, self.cage.id), np.zeros((1, 2)))

    def solve(self, dragged_targets: np.ndarray, iterations: int = 5) -> np.ndarray:
        """Boundary ``(m, 2)`` for dragged handle targets ``(h, 2)``, warm-started."""
        targets = np.vstack([np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2),
                             self.fixed_targets])
        try:
            result = self.solver.solve(targets, iterations=iterations,
                                       initial=None if self._started else self.now)
        except SolveError as exc:
            raise EditError(f"cage {self.cage.id!r}: solve failed ({exc}); scene unchanged") from None
        self._started = True
        self.solution = result.unknowns.copy()
        return self.solution

    def snapback(self, ratio: tuple[float, float], dragged_scale: float = 0.1) -> np.ndarray:
        """Release: pull every boundary edge's length ratio into ``ratio``.

        The dragged handles' weight is scaled by ``dragged_scale`` as the paper does, so
        the cage may leave them to get back into range.
        """
        scale = np.ones(len(self.handles.rows))
        scale[:self.n_dragged] = dragged_scale
        H, g, _ = self.solver.quadratic_form(scale)
        try:
            boundary, self.snap_result = snapback(H, g, self.cage.boundary, self.solution,
                                                  edges=polygon_edges(len(self.now)), tau=ratio)
        except SnapbackError as exc:
            raise EditError(f"cage {self.cage.id!r}: snapback failed ({exc})") from None
        self.solution = np.asarray(boundary, dtype=np.float64).copy()
        return self.solution

    def values(self, boundary: np.ndarray) -> np.ndarray:
        """Enclosed points ``(k, 2)`` for a boundary ``(m, 2)``: the update product
        (float32 weights on the boundary's displacement, see
        :mod:`crowdcage_app.solve.enclosed_update`)."""
        return self.enclosed(boundary)

    def mesh(self, boundary: np.ndarray) -> np.ndarray:
        """All mesh vertices ``(n, 2)`` for a boundary ``(m, 2)``."""
        return self.basis @ boundary
