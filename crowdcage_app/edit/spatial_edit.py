"""One drag gesture on a spatial cage: handles -> ARAP solve -> bounded frame -> snapback.

The unknowns are the cage's boundary vertices (the reduced basis: interior mesh vertices
follow them by mean value coordinates), so each drag frame solves a ``2m x 2m`` system
that is factorised once per gesture.  Enclosed points are affine in the boundary:

    p_new = p_now + gamma * mvc @ (boundary_new - boundary_now),

which is eq. (4) with the padding blend of section 4.2 applied to the edit so far; the
whole update is one ``(k, m) @ (m, 2)`` product
(:class:`~crowdcage_app.solve.enclosed_update.EnclosedUpdate`).

Beyond the paper, every frame the user sees is one the release keeps: the user's
handles and pins are hard (weight ``HARD_SCALE`` times ``wc``: they land to about 1e-7
of the drag; the relative constraints of interactions cut by the boundary keep the
paper's ``wc``), and each solved frame is cut back to the bounds of
:mod:`crowdcage_app.edit.frame_bounds` (where a boundary edge stops it, the solve
projected into the range by the snapback is tried too).  The release finds the last
frame in range and keeps it: the preview is the result.  Where pins or relative
constraints hold the crowd against a point handle, the handles get local controls
(:mod:`crowdcage_app.solve.local_controls`).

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
import weakref

import numpy as np

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage, Scene
from ..solve.arap import CageSolver, SolveError, reduced_basis
from ..solve.cage_terms import (AffinePoints, cut_interactions, interaction_terms,
                                relative_constraint_pins, rigid_interactions,
                                touching_interactions)
from ..solve.enclosed_update import EnclosedUpdate, EnclosedWeights
from ..solve.local_controls import LocalControls
from ..solve.snapback import SnapbackError, polygon_edges, snapback
from .frame_bounds import MAX_AMPLIFICATION, FrameBounds
from .handles import EditError, Handle, check_apart, check_inside, check_model, handle_row

#: Gesture numbers, unique in the process: an undo step knows its gesture by number.
GESTURE_NUMBERS = itertools.count(1)
#: User handles and pins weigh this many times ``wc`` (eq. 5): hard, to ~1e-7 of a drag.
HARD_SCALE = 1000.0
#: With local controls the boundary vertices stay where they are, softly (a quarter of
#: the paper's wm): the crowd moves around the handle, not the cage around it.  Without
#: it a boundary edge reached 2 first (students003 between two pins: 70% instead of 100%).
BOUNDARY_STAY = 5.0
#: The paper's release lowers the dragged handles' weight by this factor (``paper`` model).
PAPER_DRAGGED_SCALE = 0.1
#: A handle within this fraction of its drag from the target has landed.
LANDED = 0.02
#: Iterations the snapback may take to project one drag frame into range: a count, so
#: that a drag gives the same frames however busy the machine is.
PROJECTION_ITERATIONS = 300
#: A safety net only: no projection of a frame takes longer than this.
PROJECTION_SECONDS = 2.0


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
    model : str
        One of :data:`~crowdcage_app.edit.handles.DRAG_MODELS`.
    enclosed_weights : EnclosedWeights, optional
        An earlier gesture's (``enclosed.weights``): used when they are this
        gesture's, made anew otherwise.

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
                 max_amplification: float = MAX_AMPLIFICATION, model: str = "landing",
                 enclosed_weights: EnclosedWeights | None = None) -> None:
        if not dragged and not pinned:
            raise EditError(f"cage {cage.id!r}: a drag needs at least one handle")
        if not (isinstance(max_amplification, (int, float)) and max_amplification >= 1):
            raise EditError(f"max_amplification: must be a number >= 1 (inf: no bound), "
                            f"got {max_amplification!r}")
        self.model = check_model(model)
        self.number = next(GESTURE_NUMBERS)
        self.cage = cage
        check_inside(dragged, "handle", cage.current_boundary, cage.id)
        check_inside(pinned, "pin", cage.current_boundary, cage.id)
        check_apart(dragged + pinned, cage.current_boundary, cage.id)
        self.values_now = scene.points[cage.point_indices]
        self._edges = polygon_edges(len(cage.boundary))
        use, relative = self._interactions(scene)
        # Local controls where something inside holds the crowd against a point handle.
        points = [h.point for h in dragged + pinned if h.point is not None]
        held = bool(pinned) or len(relative) > 0
        landing = self.model == "landing"
        self.controls = self._local_controls(points) if points and held and landing else None
        self._set_up_unknowns()
        rows = self._point_rows()
        if enclosed_weights is None or not enclosed_weights.for_arrays(rows, cage.padding):
            enclosed_weights = EnclosedWeights(rows, cage.padding)
        self.enclosed = EnclosedUpdate(enclosed_weights, self.values_now, self.now)
        inter = scene.spatial
        motion, distance = interaction_terms(
            scene.points, scene.offsets, cage.point_indices, self.enclosed, inter.a[use],
            inter.i[use], inter.b[use], inter.j[use], inter.c[use], inter.d[use])
        self._set_up_handles(dragged, pinned, relative)
        hard = HARD_SCALE if landing else 1.0
        handle_weights = np.r_[np.full(len(dragged) + len(pinned), weights["c"] * hard),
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
        # A weak reference: a bound method would tie the gesture to itself, and only the
        # cyclic collector would free it (1.9 GB of gestures alive after 150 drags on
        # Table 2 row d).
        mesh = weakref.WeakMethod(self.mesh)
        self.bounds = FrameBounds(cage, scene.offsets, self.enclosed, self.values_now,
                                  self.now, lambda unknowns: mesh()(unknowns),
                                  self.handles.take(slice(0, self.n_dragged)),
                                  ratio, max_amplification, self.controls)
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

        The frame is the ARAP solve cut back to the bounds (see the module docstring);
        ``limit`` says which bound held it.  ``bounded=False`` gives the bare ARAP solve, as the paper's drag does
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
        if not bounded or self.model == "paper":
            self.solution, self.limit = result.unknowns, None
            return self.solution
        targets = np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2)
        frame, self.limit = self.bounds.cut_back(self.solution, result.unknowns)
        if (self.limit is not None and self._project
                and not self.bounds.in_range(result.unknowns)):
            # The snapback's projection may get further; it may also land somewhere the
            # way to it breaks a path bound at once, so the frame that gets closer wins.
            projected, limit = self.bounds.cut_back(self.solution,
                                                    self._projected(result.unknowns))
            if self._miss(projected, targets) < self._miss(frame, targets):
                frame, self.limit = projected, limit or "edge ratio"
        self.solution = frame
        return self.solution

    @property
    def ratio(self) -> tuple[float, float]:
        """The edge-ratio range the frames keep (see :class:`FrameBounds`)."""
        return self.bounds.ratio

    def _miss(self, unknowns: np.ndarray, targets: np.ndarray) -> float:
        """The largest distance of a dragged handle from its target."""
        return float(np.hypot(*(self._dragged_points(unknowns) - targets).T).max(initial=0.0))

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

    def snapback(self, ratio: tuple[float, float], dragged_scale: float | None = None
                 ) -> np.ndarray:
        """Release: pull every boundary edge's length ratio into ``ratio``.

        Frames are kept in range while dragging, so with the same range this keeps the
        last frame (method ``"unchanged"``).  ``dragged_scale`` scales the dragged
        handles' weight; default 1, and ``PAPER_DRAGGED_SCALE`` for the ``paper`` model
        (which lowers it so that the cage may leave them).
        """
        if dragged_scale is None:
            dragged_scale = 1.0 if self.model == "landing" else PAPER_DRAGGED_SCALE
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
