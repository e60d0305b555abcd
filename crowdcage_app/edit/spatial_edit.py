"""One drag gesture on a spatial cage: handles -> ARAP solve -> bounded frame -> snapback.

The unknowns are the cage's boundary vertices (the reduced basis: interior mesh vertices
follow them by mean value coordinates), so each drag frame solves a ``2m x 2m`` system
that is factorised once per gesture.  Enclosed points are affine in the boundary:

    p_new = p_now + gamma * mvc @ (boundary_new - boundary_now),

which is eq. (4) with the padding blend of section 4.2 applied to the edit so far; the
whole update is one ``(k, m) @ (m, 2)`` product
(:class:`~crowdcage_app.solve.enclosed_update.EnclosedUpdate`).

Beyond the paper, every frame the user sees is one the release keeps:

- the user's handles and pins are hard (weight ``HARD_SCALE`` times ``wc``: they land
  to about 1e-7 of the drag), the relative constraints of interactions cut by the
  boundary keep the paper's ``wc``;
- a solved frame whose boundary edges leave the snapback range is projected back into
  it by the snapback itself (handles at full weight);
- a frame is then cut back along the way from the last shown frame until its boundary
  edges and the probed path segments (between consecutive enclosed points, all of
  them up to ``PROBES``, else an even sample; ratios to their length at the start of
  the gesture) are in the range, and no probed enclosed point moves more than
  ``max_amplification`` (default 1.5) times the dragged handle's own move;
- so the release finds the last frame in range and keeps it: the preview is the result.

The paper's snapback bounds only the boundary edges.  Inside, the mean value
coordinates can squash the mesh far more where no path runs (0.11 on zara02 against
0.68 for the paths there), so the paths themselves are what the frames are checked on.

Interactions at the boundary follow the cage's ``boundary_interactions``
(:data:`~crowdcage_app.geometry.cage_build.BOUNDARY_INTERACTIONS`): ``keep`` pins the
inside side of those the boundary cuts (section 5.1, Figure 5); ``relax`` leaves out of
the drag every interaction that does not move wholly with the cage, the cut ones and
those in the padding too (its blend moves the two sides by different amounts, so eq. 1
would fight even a translation: on zara01 a lone handle's translation was held at 0%
with them, 100% without); ``carry`` cages were made with the partners' interacting
frames inside (the interactions still cut are kept).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import shapely

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage, Scene, SceneError
from ..solve.arap import CageSolver, SolveError, reduced_basis
from ..solve.cage_terms import (AffinePoints, cut_interactions, interaction_terms,
                                relative_constraint_pins, rigid_interactions,
                                touching_interactions)
from ..solve.enclosed_update import EnclosedUpdate
from ..solve.local_controls import LocalControls
from ..solve.snapback import RATIO_TOL, SnapbackError, edge_ratios, polygon_edges, snapback

#: Gesture numbers, unique in the process: an undo step knows its gesture by number.
GESTURE_NUMBERS = itertools.count(1)
#: User handles and pins weigh this many times ``wc`` (eq. 5): hard, to ~1e-7 of a drag.
HARD_SCALE = 1000.0
#: With local controls the boundary vertices stay where they are, softly (a quarter of
#: the paper's wm): the crowd moves around the handle, not the cage around it.  Without
#: it a boundary edge reached 2 first (students003 between two pins: 70% instead of 100%).
BOUNDARY_STAY = 5.0
#: Default bound: no probed point of a frame moves more than this times the dragged
#: handle's own move.
MAX_AMPLIFICATION = 1.5
#: Most enclosed points probed for the amplification bound (an even sample beyond).
PROBES = 4096
#: Most enclosed points whose triangles the fold bound watches (an even sample beyond).
FOLD_PROBES = 50000
#: Steps shorter than this times the cage's median step are bounded as if that long.
SHORT_STEP = 0.25
#: A handle within this fraction of its drag from the target has landed.
LANDED = 0.02
#: Iterations the snapback may take to project one drag frame into range: a count, so
#: that a drag gives the same frames however busy the machine is.
PROJECTION_ITERATIONS = 300
#: A safety net only: no projection of a frame takes longer than this.
PROJECTION_SECONDS = 2.0
#: Bisection steps of the cut back along the way from the last shown frame.
_BISECTIONS = 12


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
        Dragged handles (with targets) and pins; at least one in total.  A point handle
        or pin must lie inside the cage as it is now.
    weights : dict
        ``{"c": wc, "m": wm, "b": wb}`` of eq. (5).
    ratio : (2,) float
        The snapback range of edge-length ratios every frame is kept in.
    max_amplification : float
        No probed enclosed point of a frame moves more than this times the dragged
        handle's own move (``inf``: no bound).  The default forbids swinging a group
        about a pin farther than 1.5 times the handle's distance from it.

    Attributes
    ----------
    mode : str
        The cage's ``boundary_interactions``.
    cut : (q,) int64
        Scene spatial interactions the boundary cuts.
    relaxed : (r,) int64
        Scene spatial interactions the drag leaves out (``relax`` only).
    held_by : (s, 2) float64
        Where the relative constraints hold the crowd (``keep`` / ``carry``), for the view.
    rest_is_now : bool
        The solver takes the cage's mesh as it is now for its rest (local controls, or
        a cage an earlier drag with them left), not the cage's rest mesh.
    limit : str or None
        What held the last frame back: ``"edge ratio"`` (a boundary edge), ``"fold"``
        (a mesh triangle, a path segment or the map inside a bump would turn over),
        ``"path stretch"`` (a path segment's length), ``"amplification"`` or None.
    """

    field = "points"

    def __init__(self, scene: Scene, cage: Cage, dragged: list[Handle], pinned: list[Handle],
                 weights: dict[str, float], ratio: tuple[float, float] = (0.5, 2.0),
                 max_amplification: float = MAX_AMPLIFICATION) -> None:
        if not dragged and not pinned:
            raise EditError(f"cage {cage.id!r}: a drag needs at least one handle")
        self.number = next(GESTURE_NUMBERS)
        self.cage = cage
        self.max_amplification = float(max_amplification)
        _check_inside(dragged, "handle", cage.current_boundary, cage.id)
        _check_inside(pinned, "pin", cage.current_boundary, cage.id)
        _check_apart(dragged + pinned, cage.current_boundary, cage.id)
        self.values_now = scene.points[cage.point_indices]
        self._edges = polygon_edges(len(cage.boundary))
        use, relative = self._interactions(scene)
        # Local controls where something inside holds the crowd against a point handle.
        points = [h.point for h in dragged + pinned if h.point is not None]
        held = bool(pinned) or len(relative) > 0
        self.controls = self._local_controls(points) if points and held else None
        self._set_up_unknowns()
        self.enclosed = EnclosedUpdate(self._point_rows(), cage.padding, self.values_now,
                                       self.now)
        inter = scene.spatial
        motion, distance = interaction_terms(
            scene.points, scene.offsets, cage.point_indices, self.enclosed, inter.a[use],
            inter.i[use], inter.b[use], inter.j[use], inter.c[use], inter.d[use])
        self._set_up_handles(dragged, pinned, relative)
        handle_weights = np.r_[np.full(len(dragged) + len(pinned), weights["c"] * HARD_SCALE),
                               np.full(len(relative), weights["c"]),
                               np.full(len(self.handles.rows) - len(dragged) - len(pinned)
                                       - len(relative), BOUNDARY_STAY)]
        try:
            self.solver = CageSolver(self._solver_vertices, self._solver_triangles,
                                     self._solver_basis, self.handles,
                                     handle_weights=handle_weights, motion=motion,
                                     distance=distance,
                                     wc=weights["c"], wm=weights["m"], wb=weights["b"])
        except (SolveError, ValueError) as exc:
            raise EditError(f"cage {cage.id!r}: cannot set up the solve ({exc})") from None
        self._set_up_bounds(scene.offsets, ratio)
        self.solution = self.now.copy()
        self.limit: str | None = None
        self._started = False
        self._project = True

    def _interactions(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        """Which scene interactions the drag keeps ``(K,)`` bool, and the positions in
        ``point_indices`` of the relative constraints' points ``(q,)``."""
        cage, inter = self.cage, scene.spatial
        self.mode = cage.boundary_interactions
        index, offsets = cage.point_indices, scene.offsets
        self.cut = np.flatnonzero(cut_interactions(index, offsets, inter.a, inter.i,
                                                   inter.b, inter.j))
        use = np.ones(len(inter), dtype=bool)
        if self.mode == "relax":
            use = rigid_interactions(index, cage.padding, offsets, inter.a, inter.i,
                                     inter.b, inter.j)
        touching = touching_interactions(index, offsets, inter.a, inter.i, inter.b, inter.j)
        self.relaxed = np.flatnonzero(~use & touching)
        relative = np.searchsorted(index, relative_constraint_pins(
            index, offsets, inter.a[use], inter.i[use], inter.b[use], inter.j[use]))
        self.held_by = self.values_now[relative]
        return use, relative

    def _set_up_handles(self, dragged: list[Handle], pinned: list[Handle],
                        relative: np.ndarray) -> None:
        """The handle rows (user handles, pins, the relative constraints' points, then
        the boundary's stays), the fixed targets and where the dragged handles start."""
        handles = [self._handle_map(h) for h in dragged + pinned]
        self.n_dragged = len(dragged)
        pairs = self.enclosed.take(relative)
        stays = self._boundary_stays()
        self.handles = AffinePoints(np.vstack([h.rows for h in handles] + [pairs.rows, stays.rows]),
                                    np.vstack([h.offsets for h in handles]
                                              + [pairs.offsets, stays.offsets]))
        self.fixed_targets = np.vstack(
            [h(self.now) for h in handles[self.n_dragged:]] + [self.values_now[relative],
                                                                stays(self.now)])
        self.dragged_start = np.array([h(self.now)[0] for h in handles[:self.n_dragged]]
                                      ).reshape(-1, 2)

    def _boundary_stays(self) -> AffinePoints:
        """Rows keeping the boundary vertices where they are (``BOUNDARY_STAY``), with
        local controls only; the paper's drag has none."""
        u = len(self.now)
        if self.controls is None or BOUNDARY_STAY <= 0:
            return AffinePoints(np.zeros((0, u)), np.zeros((0, 2)))
        m = len(self.cage.boundary)
        return AffinePoints(np.eye(u)[:m], np.zeros((m, 2)))

    def _set_up_bounds(self, offsets: np.ndarray, ratio: tuple[float, float]) -> None:
        """The probes of the amplification and path bounds, and the edge range.

        A cage that begins the drag outside ``ratio`` (the range was narrowed since its
        last edit) keeps the range widened to take it in: a frame that the release
        would change is no honest preview, and the drag would be held from the start.
        """
        k = len(self.cage.point_indices)
        self._probes = self.enclosed.take(np.arange(0, k, -(-k // PROBES)))
        self._probes_now = self._probes(self.now)
        self._segments, self._segment_now, self._segment_rest = self._probe_segments(offsets)
        self._segment_vectors = self._segments(self.now)
        # Folds count where paths run: triangles holding an enclosed point at rest (the
        # mean value coordinates squash empty corners of a concave cage, harmlessly),
        # and not folded before the drag (an old file).
        cage = self.cage
        rest = cage.mvc[::-(-k // FOLD_PROBES)] @ cage.boundary if k else np.zeros((0, 2))
        # Points closer than a tenth of a boundary edge count once (dense paths at
        # 30 fps give thousands a triangle).
        cell = 0.1 * float(np.hypot(*np.diff(cage.boundary, axis=0).T).mean())
        if len(rest) and cell > 0:
            ij = np.floor((rest - rest.min(axis=0)) / cell).astype(np.int64)
            _, first = np.unique(ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1],
                                 return_index=True)
            rest = rest[first]
        self._unfolded = (triangles_holding(cage.vertices, cage.triangles, rest)
                          & (signed_areas(cage.current_vertices, cage.triangles) > 0))
        self._jacobian_rows = self._bump_jacobians()
        ratios = edge_ratios(self.now, self.cage.boundary, self._edges)
        self.ratio = (min(float(ratio[0]), float(ratios.min())),
                      max(float(ratio[1]), float(ratios.max())))

    def _bump_jacobians(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Gradient rows of the map at the enclosed points a bump reaches (up to
        ``PROBES``): a bump may fold the crowd between two controls closer than a
        mesh triangle, where neither the triangles nor a path segment would show it."""
        if self.controls is None:
            return None
        near = np.flatnonzero(self.controls.reach(self.values_now))
        near = near[::-(-len(near) // PROBES)] if len(near) else near
        size = float(np.ptp(self.cage.current_boundary, axis=0).max())
        return self.controls.gradient_rows(self.values_now[near], 1e-5 * size)

    def _probe_segments(self, offsets: np.ndarray
                        ) -> tuple[AffinePoints, np.ndarray, np.ndarray]:
        """Up to ``PROBES`` path segments between consecutive enclosed points (even sample).

        Returns their difference maps, their lengths now and the lengths their ratios
        are taken to: their own, but at least ``SHORT_STEP`` times the median one.  A
        walker standing or shuffling takes steps of a few centimetres, which the
        padding's blend alone can halve (zara02: 2.4 cm steps to 0.4 cm) without any
        visible change of speed; such steps may change by as many metres as a short
        step may.  Segments of length zero are left out.
        """
        index = self.cage.point_indices
        owner = np.searchsorted(offsets, index, side="right") - 1
        pairs = np.flatnonzero((index[1:] == index[:-1] + 1) & (owner[1:] == owner[:-1]))
        pairs = pairs[::-(-len(pairs) // PROBES)] if len(pairs) else pairs
        length = np.hypot(*(self.values_now[pairs + 1] - self.values_now[pairs]).T)
        pairs, length = pairs[length > 0], length[length > 0]
        floor = SHORT_STEP * float(np.median(length)) if len(length) else 0.0
        return (self.enclosed.take(pairs + 1) - self.enclosed.take(pairs), length,
                np.maximum(length, floor))

    def _local_controls(self, points: list[tuple[float, float]]) -> LocalControls | None:
        """Bumps around the point handles as they are now (None if none gets one).

        A bump must reach at least one mesh edge: a smaller one, next to the boundary,
        would hold no point and leave its handle free to "land" while nothing moves.
        """
        cage = self.cage
        edges = np.unique(np.sort(np.r_[cage.triangles[:, [0, 1]], cage.triangles[:, [1, 2]],
                                        cage.triangles[:, [2, 0]]], axis=1), axis=0)
        mesh = cage.current_vertices
        edge = float(np.median(np.hypot(*(mesh[edges[:, 0]] - mesh[edges[:, 1]]).T)))
        try:
            controls = LocalControls(cage.current_boundary, np.array(points), min_radius=edge)
        except ValueError as exc:
            raise EditError(f"cage {cage.id!r}: {exc}") from None
        return controls if controls.n_controls else None

    def _set_up_unknowns(self) -> None:
        """The unknowns now (``self.now``), the mesh's rows over them and the solver's
        mesh: the boundary (smooth), or the boundary and then the controls.

        With controls, every map is taken in the cage as it is now, and the solver's
        rest mesh is the mesh now: the energy measures the gesture's own deformation.
        (An earlier drag with controls leaves an interior that is no function of the
        boundary, so the rest cage could not be mapped to it.)
        """
        cage, m = self.cage, len(self.cage.boundary)
        if self.controls is None:
            interior = cage.vertices[m:]
            self.now = cage.current_boundary.copy()
            self._mesh_rows = reduced_basis(mean_value_coordinates(interior, cage.boundary)
                                            if len(interior) else np.zeros((0, m)))
            self._solver_vertices, self._solver_triangles = cage.vertices, cage.triangles
            self._snap_rest = cage.boundary
            self.rest_is_now = not self._paper_state()
            if self.rest_is_now:
                # An earlier drag with local controls left an interior that is no
                # function of the boundary: solve on the mesh as it is, as they do.
                mesh = cage.current_vertices
                self._mesh_rows = reduced_basis(mean_value_coordinates(mesh[m:], self.now)
                                                if len(mesh) > m else np.zeros((0, m)))
                self._solver_vertices = mesh
            self._solver_basis = self._mesh_rows
            return
        kept = self.controls.controls[self.controls.kept]
        k = len(kept)
        mesh = cage.current_vertices
        self.rest_is_now = True
        self.now = np.vstack([cage.current_boundary, kept])
        top = np.hstack([np.eye(m), np.zeros((m, k))])
        inner = self.controls.rows(mesh[m:]) if len(mesh) > m else np.zeros((0, m + k))
        self._mesh_rows = np.vstack([top, inner])
        # The solver's mesh puts the controls (in no triangle) after the boundary, so
        # that its first m + k vertices are the unknowns.
        self._solver_vertices = np.vstack([cage.current_boundary, kept, mesh[m:]])
        self._solver_triangles = np.where(cage.triangles >= m, cage.triangles + k,
                                          cage.triangles)
        self._solver_basis = np.vstack([top, np.hstack([np.zeros((k, m)), np.eye(k)]), inner])
        # The snapback's edge range stays that of the rest boundary.
        self._snap_rest = np.vstack([cage.boundary, kept])

    def _paper_state(self) -> bool:
        """The cage's mesh now is its rest mesh's map by mean value coordinates of the
        boundary now (every drag so far was the paper's)."""
        cage, m = self.cage, len(self.cage.boundary)
        if not len(cage.deformed) or len(cage.vertices) == m:
            return True
        mapped = self._mesh_rows[m:] @ cage.current_boundary
        size = float(np.ptp(cage.current_boundary, axis=0).max())
        return bool(np.abs(mapped - cage.current_vertices[m:]).max() <= 1e-9 * size)

    def _point_rows(self) -> np.ndarray:
        """``(k, u)`` rows of the enclosed points over the unknowns."""
        if self.controls is not None:
            return self.controls.rows(self.values_now)
        if self.rest_is_now:
            return mean_value_coordinates(self.values_now, self.now)
        return self.cage.mvc

    def _handle_map(self, handle: Handle) -> AffinePoints:
        """A handle as one row over the unknowns (a vertex, or a point inside the cage)."""
        if self.controls is None:
            return AffinePoints(handle_row(handle, self.now, self.cage.id), np.zeros((1, 2)))
        m = len(self.cage.boundary)
        if handle.vertex is not None:
            row = handle_row(handle, self.now[:m], self.cage.id)
            return AffinePoints(np.pad(row, ((0, 0), (0, len(self.now) - m))), np.zeros((1, 2)))
        return AffinePoints(self.controls.rows(np.array([handle.point])), np.zeros((1, 2)))

    def _dragged_points(self, unknowns: np.ndarray) -> np.ndarray:
        """``(h, 2)`` where the dragged handles are for the unknowns."""
        return self.handles.take(slice(0, self.n_dragged))(unknowns)

    def follow(self, points: np.ndarray, unknowns: np.ndarray) -> np.ndarray:
        """Where ``points (p, 2)`` inside the cage now go for the unknowns (a handle, a
        pin or a point handle the view draws), without the padding blend."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(points):
            return points.copy()
        rows = (mean_value_coordinates(points, self.now) if self.controls is None
                else self.controls.rows(points))
        return points + rows @ (np.asarray(unknowns, dtype=np.float64) - self.now)

    def solve(self, dragged_targets: np.ndarray, iterations: int = 5,
              bounded: bool = True) -> np.ndarray:
        """The unknowns ``(u, 2)`` for dragged handle targets ``(h, 2)``, warm-started:
        the boundary, then the local controls' positions if there are any.

        The frame is the ARAP solve, projected into the edge-ratio range and cut back to
        the amplification bound (see the module docstring); ``limit`` says which bound
        held it.  ``bounded=False`` gives the bare ARAP solve, as the paper's drag does
        (the benchmark's Table 2 figures).
        """
        targets = np.vstack([np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2),
                             self.fixed_targets])
        try:
            result = self.solver.solve(targets, iterations=iterations,
                                       initial=None if self._started else self.now)
        except SolveError as exc:
            raise EditError(f"cage {self.cage.id!r}: solve failed ({exc}); scene unchanged") from None
        self._started = True
        if not bounded:
            self.solution, self.limit = result.unknowns, None
            return self.solution
        targets = np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2)
        frame, self.limit = self._cut_back(self.solution, result.unknowns)
        if self.limit is not None and self._project and not self._in_range(result.unknowns):
            # The snapback's projection may get further; it may also land somewhere the
            # way to it breaks a path bound at once, so the frame that gets closer wins.
            projected, limit = self._cut_back(self.solution, self._projected(result.unknowns))
            if self._miss(projected, targets) < self._miss(frame, targets):
                frame, self.limit = projected, limit or "edge ratio"
        self.solution = frame
        return self.solution

    def _miss(self, unknowns: np.ndarray, targets: np.ndarray) -> float:
        """The largest distance of a dragged handle from its target."""
        return float(np.hypot(*(self._dragged_points(unknowns) - targets).T).max(initial=0.0))

    def _within(self, ratios: np.ndarray) -> bool:
        """All ``ratios`` in the gesture's range, to the snapback's tolerance."""
        # The snapback's own tolerance: a frame it accepts is one the release keeps.
        return bool(ratios.min(initial=1.0) >= self.ratio[0] * (1 - RATIO_TOL)
                    and ratios.max(initial=1.0) <= self.ratio[1] * (1 + RATIO_TOL))

    def _in_range(self, boundary: np.ndarray) -> bool:
        """Every boundary edge of the unknowns in range."""
        return self._within(edge_ratios(boundary, self.cage.boundary, self._edges))

    def _projected(self, boundary: np.ndarray) -> np.ndarray:
        """The snapback of a solved boundary, handles at full weight (or it as it is)."""
        H, g, _ = self.solver.quadratic_form()
        try:
            projected, _ = snapback(H, g, self._snap_rest, boundary, edges=self._edges,
                                    tau=self.ratio, max_iter=PROJECTION_ITERATIONS,
                                    time_budget=PROJECTION_SECONDS)
        except SnapbackError:
            # The cut back keeps the frame in range; a projection that failed once in
            # this gesture would spend its iterations on every later frame as well.
            self._project = False
            return boundary
        return np.asarray(projected, dtype=np.float64)

    def _violation(self, boundary: np.ndarray) -> str | None:
        """The first bound a boundary ``(m, 2)`` breaks (see :attr:`limit`), or None."""
        if not self._in_range(boundary):
            return "edge ratio"
        # Lengths alone miss a cage turned inside out: a triangle with paths in it that
        # flips, or a path segment that turns back, is a fold.
        if (signed_areas(self.mesh(boundary), self.cage.triangles)[self._unfolded] <= 0).any():
            return "fold"
        segments = self._segments(boundary)
        if (np.einsum("ij,ij->i", segments, self._segment_vectors) <= 0).any():
            return "fold"
        if self._jacobian_rows is not None:
            change = boundary - self.now
            gx, gy = self._jacobian_rows[0] @ change, self._jacobian_rows[1] @ change
            if ((1 + gx[:, 0]) * (1 + gy[:, 1]) - gy[:, 0] * gx[:, 1] <= 0).any():
                return "fold"
        # A segment's length may change by as much as the ratio range allows of the
        # length its ratio is taken to (its own, or the floor for very short steps).
        change = (np.hypot(*segments.T) - self._segment_now) / self._segment_rest
        if not self._within(1.0 + change):
            return "path stretch"
        if self.n_dragged:
            moved = np.hypot(*(self._dragged_points(boundary) - self.dragged_start).T).max()
            probes = np.hypot(*(self._probes(boundary) - self._probes_now).T).max()
            if probes > self.max_amplification * moved + 1e-9 * (1.0 + moved):
                return "amplification"
        return None

    def _cut_back(self, shown: np.ndarray, candidate: np.ndarray
                  ) -> tuple[np.ndarray, str | None]:
        """The farthest boundary from ``shown`` towards ``candidate`` within the bounds.

        ``shown`` (the last frame, or the cage as it is) is within them; they are checked
        at ``shown + f (candidate - shown)`` by bisection on ``f``.  Returns the boundary
        and the bound ``candidate`` breaks (None when it breaks none).
        """
        limit = self._violation(candidate)
        if limit is None:
            return candidate, None
        low, high = 0.0, 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (low + high)
            if self._violation(shown + mid * (candidate - shown)) is None:
                low = mid
            else:
                high = mid
        return shown + low * (candidate - shown), limit

    def snapback(self, ratio: tuple[float, float], dragged_scale: float = 1.0) -> np.ndarray:
        """Release: pull every boundary edge's length ratio into ``ratio``.

        Frames are kept in range while dragging, so with the same range this keeps the
        last frame (method ``"unchanged"``).  ``dragged_scale`` scales the dragged
        handles' weight (the paper lowers it to 0.1 so that the cage may leave them).
        """
        scale = np.ones(len(self.handles.rows))
        scale[:self.n_dragged] = dragged_scale
        H, g, _ = self.solver.quadratic_form(scale)
        try:
            boundary, self.snap_result = snapback(H, g, self._snap_rest, self.solution,
                                                  edges=self._edges, tau=ratio)
        except SnapbackError as exc:
            raise EditError(f"cage {self.cage.id!r}: snapback failed ({exc})") from None
        self.solution = np.asarray(boundary, dtype=np.float64).copy()
        return self.solution

    def landing(self, targets: np.ndarray | None = None) -> dict:
        """How far the dragged handles got towards ``targets`` (default: the last solve's).

        Parameters
        ----------
        targets : (h, 2) float64, optional

        Returns
        -------
        dict
            ``moved_m`` and ``asked_m`` (the largest of the handles), ``fraction``
            (moved / asked, 1 without a drag), ``limit`` (what held them) and
            ``held_by`` (count, centroid and bounding box of the relative constraints).
        """
        if targets is None:
            targets = self.solver.targets[:self.n_dragged]
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        reached = self._dragged_points(self.solution)
        asked = float(np.hypot(*(targets - self.dragged_start).T).max(initial=0.0))
        moved = float(np.hypot(*(reached - self.dragged_start).T).max(initial=0.0))
        missed = float(np.hypot(*(reached - targets).T).max(initial=0.0))
        held = {"count": int(len(self.held_by))}
        if len(self.held_by):
            held["centroid"] = self.held_by.mean(axis=0).tolist()
            held["bbox"] = [*self.held_by.min(axis=0).tolist(), *self.held_by.max(axis=0).tolist()]
        landed = missed <= LANDED * asked
        # Short of the target with no bound reached: the pins pull against the handle.
        limit = None if landed else (self.limit or "pins")
        return {"asked_m": asked, "moved_m": moved, "missed_m": missed,
                "fraction": 1.0 if asked == 0 else 1.0 - missed / asked,
                "limit": limit, "held_by": held}

    def values(self, boundary: np.ndarray) -> np.ndarray:
        """Enclosed points ``(k, 2)`` for a boundary ``(m, 2)``: the update product
        (float32 weights on the boundary's displacement, see
        :mod:`crowdcage_app.solve.enclosed_update`)."""
        return self.enclosed(boundary)

    def mesh(self, unknowns: np.ndarray) -> np.ndarray:
        """All mesh vertices ``(n, 2)`` for the unknowns (see :meth:`solve`), moved from
        the cage's mesh now as the unknowns moved from :attr:`now`."""
        m = len(self.cage.boundary)
        mesh = self.cage.current_vertices + self._mesh_rows @ (unknowns - self.now)
        mesh[:m] = unknowns[:m]        # the boundary is the unknowns, bit for bit
        return mesh


def signed_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas ``(t,)`` of triangles ``(t, 3)`` over ``vertices (n, 2)``
    (positive counter-clockwise)."""
    a, b, c = vertices[triangles[:, 0]], vertices[triangles[:, 1]], vertices[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))


def triangles_holding(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray,
                      block: int = 32) -> np.ndarray:
    """Which triangles hold at least one of ``points``: ``(t,)`` bool.

    Parameters
    ----------
    vertices : (n, 2) float64
    triangles : (t, 3) int64
    points : (p, 2) float64

    Barycentric tests over blocks of triangles: large numpy products, which let the
    editor's UI thread run while a drag is set up (a spatial index held it 40 ms).
    """
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    ab, ac = b - a, c - a
    det = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    hit = np.zeros(len(triangles), dtype=bool)
    for first in range(0, len(triangles), block):
        s = slice(first, first + block)
        px = points[:, 0, None] - a[None, s, 0]                     # (p, block)
        py = points[:, 1, None] - a[None, s, 1]
        u = (px * ac[None, s, 1] - py * ac[None, s, 0]) / det[None, s]
        v = (py * ab[None, s, 0] - px * ab[None, s, 1]) / det[None, s]
        inside = (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
        hit[s] = inside.any(axis=0)
    return hit


def _check_apart(handles: list[Handle], boundary: np.ndarray, cage_id: str) -> None:
    """Refuse two handles or pins at one place (closer than 1e-3 of the cage): they
    would ask one point to be in two places, or hold it with no room to move."""
    where = np.array([boundary[h.vertex] if h.vertex is not None and 0 <= h.vertex < len(boundary)
                      else h.point if h.point is not None else (np.nan, np.nan)
                      for h in handles], dtype=np.float64).reshape(-1, 2)
    if len(where) < 2:
        return
    gap = np.hypot(*(where[:, None, :] - where[None, :, :]).transpose(2, 0, 1))
    gap[np.diag_indices(len(where))] = np.inf
    if np.nanmin(gap) < 1e-3 * float(np.ptp(boundary, axis=0).max()):
        a, _ = np.unravel_index(np.nanargmin(gap), gap.shape)
        x, y = where[a]
        raise EditError(f"cage {cage_id!r}: two handles or pins at ({x:g}, {y:g}); "
                        f"one place can be dragged or pinned, not both")


def _check_inside(handles: list[Handle], kind: str, boundary: np.ndarray, cage_id: str) -> None:
    """Refuse a point handle or pin outside the cage as it is now (one line)."""
    points = [h.point for h in handles if h.point is not None]
    if not points:
        return
    polygon = shapely.Polygon(boundary)
    # Points on the boundary itself count as inside (a tolerance of 1e-9 of the cage).
    size = float(np.ptp(boundary, axis=0).max())
    inside = shapely.dwithin(polygon, shapely.points(np.array(points)), 1e-9 * size)
    for point, ok in zip(points, inside):
        if not ok:
            raise EditError(f"{kind} point ({point[0]:g}, {point[1]:g}) is outside cage "
                            f"{cage_id!r}; put it inside the cage or on its boundary")


_LIMITS = {"edge ratio": "a cage edge at its ratio limit",
           "fold": "the cage would fold over",
           "pins": "the pins pull against the handle",
           "path stretch": "a path stretched to the ratio limit",
           "amplification": "points would outrun the handle"}


def landing_summary(report: dict) -> str:
    """One status line from a spatial release report (:meth:`EditSession.finish_drag`),
    the most important first (a status bar cuts the end)."""
    landing = report["landing"]
    if landing["limit"] is None:
        text = f"drag: landed ({landing['moved_m']:.2f} m)"
    else:
        text = (f"drag: held at {landing['fraction']:.0%} of {landing['asked_m']:.2f} m "
                f"({_LIMITS[landing['limit']]})")
        held = landing["held_by"]
        if held["count"]:
            x, y = held["centroid"]
            text += (f"; {held['count']} points of interactions cut by the cage hold it, "
                     f"around ({x:.1f}, {y:.1f}); relax them to let it go")
    if "relaxed_interactions" in report:
        text += (f"; {report['relaxed_interactions']} interactions relaxed, "
                 f"{len(report['relaxed_changed'])} changed")
    return text
