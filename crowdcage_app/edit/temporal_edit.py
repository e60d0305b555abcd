"""One drag gesture on a temporal cage: vertices move along time only (section 5.2).

A temporal cage encloses frames of time tracks in (time, track row) space.  The paper's
unknowns are its boundary times ``u_hat (m,)``; an enclosed frame's time is

    t_hat = gamma * mu @ u_hat + (1 - gamma) * t_rest,

with ``t_rest`` its time when the cage was made.  The scene only keeps current times,
so ``t_rest`` of a padded frame is recovered from the current state (for ``gamma = 1``
it is ``mu @ u_rest``, the rest cage reproducing the frame exactly).

Beyond the paper, as in a spatial drag (:mod:`crowdcage_app.edit.spatial_edit`):

* a point handle over a track is the frame under it, padding included: the dragged
  frame's own time reaches the target, not a point of the cage that the padding then
  moves by a fraction (a 3 s drag in the middle of a 20 s cage moved its frame 2.2 s);
* handles and pins are hard (``HARD_SCALE`` times ``wc'``);
* where pins or synchronisations with frames outside the cage hold the crowd, point
  handles and pins get local controls
  (:class:`~crowdcage_app.solve.local_controls.LocalControls`, bumps in (seconds, rows))
  and the boundary stays where it is (softly, ``BOUNDARY_STAY``).  With the boundary
  alone, an interior handle between pins on its own track can only be met by moving
  the boundary *more* than the handle (mean value coordinates average the boundary's
  moves): the tracks at the cage's edge moved 5.2 s for a 3 s drag;
* every frame keeps the interval range and time order (eq. 11's constraints): a solve
  that breaks one is projected into them (the QP with the handles at full weight) or
  cut back along the way from the last frame, whichever leaves the handle nearer its
  target.  The release then keeps the last frame: the preview is the result.
"""

from __future__ import annotations

import numpy as np

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage, Scene
from ..solve.local_controls import LocalControls
from ..solve.snapback import SnapbackError
from ..solve.temporal import TemporalProblem
from ..solve.temporal_rows import sync_rows, time_rows, track_points
from .handles import EditError, Handle, check_apart, check_inside, check_model, handle_row
from .spatial_edit import BOUNDARY_STAY, GESTURE_NUMBERS, HARD_SCALE, LANDED

#: A track row counts as this many seconds in a bump's reach.  A temporal cage hugs
#: its tracks across rows (half a row of margin) but not along time, so round bumps in
#: (seconds, rows) reached 1.6 s on zara01 and a 2 s drag between pins folded time; a
#: bump 9 s long reaches 2 rows either side.
ROW_SECONDS = 4.0
#: A bump must reach this many frame steps (median over the enclosed frames).
MIN_BUMP_FRAMES = 2.0
#: A local control's unknown is kept where it is with this weight, so that a control
#: whose handle sits where the padding is 0 leaves the solve well posed.
CONTROL_STAY = 1e-3


def _bump_space(points: np.ndarray) -> np.ndarray:
    """``(p, 2)`` (time, row) points in the space where bumps are round: rows stretched
    by :data:`ROW_SECONDS`.  Any linear map keeps the coordinates' reproduction of
    times, so only the bumps' reach changes."""
    return np.asarray(points, dtype=np.float64).reshape(-1, 2) * (1.0, ROW_SECONDS)


class TemporalGesture:
    """Precomputed temporal solve of one cage for one gesture (same protocol as
    :class:`~crowdcage_app.edit.spatial_edit.SpatialGesture`, values are times).

    Parameters
    ----------
    scene : Scene
    cage : Cage
        A temporal cage of ``scene``.
    dragged, pinned : list of Handle
        Positions are (time, row); only the time of a target counts.  A point handle
        or pin must lie inside the cage as it is now.
    weights : dict
        ``{"c": wc', "m": wm'}``.
    interval_ratio : (float, float)
        The range of eq. (11) every frame keeps.
    model : str
        One of :data:`~crowdcage_app.edit.handles.DRAG_MODELS`; ``paper``: cage-space
        handles at weight ``wc'`` over the boundary alone, frames unbounded.

    Attributes
    ----------
    now : (u, 2) float64
        The unknowns now, as (time, row): the boundary, then the local controls.
    controls : LocalControls or None
    limit : str or None
        What held the last frame back: ``"interval ratio"``, ``"time order"`` or None.
    """

    field = "times"

    def __init__(self, scene: Scene, cage: Cage, dragged: list[Handle], pinned: list[Handle],
                 weights: dict[str, float], interval_ratio: tuple[float, float],
                 model: str = "landing") -> None:
        self.model = check_model(model)
        landing = self.model == "landing"
        if not dragged and not pinned:
            raise EditError(f"cage {cage.id!r}: a drag needs at least one handle")
        check_inside(dragged, "handle", cage.current_boundary, cage.id)
        check_inside(pinned, "pin", cage.current_boundary, cage.id)
        check_apart(dragged + pinned, cage.current_boundary, cage.id)
        self.number = next(GESTURE_NUMBERS)
        self.cage = cage
        self.values_now = scene.times[cage.point_indices].copy()
        character = np.searchsorted(scene.offsets, cage.point_indices, side="right") - 1
        self._locations = np.c_[self.values_now, cage.rows[character]]
        frames = [self._frame_under(h, character) if landing else None for h in dragged + pinned]
        handles = [h if f is None else Handle(point=(h.point[0], float(cage.rows[f[2]])), to=h.to)
                   for h, f in zip(dragged + pinned, frames)]
        held = bool(pinned) or self._crosses(scene)
        points = [h.point for h in handles if h.point is not None]
        self.controls = self._local_controls(points) if points and held and landing else None
        self._set_up_unknowns(scene)
        self.n_dragged = len(dragged)
        rows, consts = zip(*(self._handle_map(h, f) for h, f in zip(handles, frames)))
        rows, consts = np.vstack(rows), np.concatenate(consts)
        x_now = self.now[:, 0]
        self.dragged_start = np.c_[rows[:self.n_dragged] @ x_now + consts[:self.n_dragged],
                                   [h.point[1] if h.point is not None else self.now[h.vertex, 1]
                                    for h in handles[:self.n_dragged]]].reshape(-1, 2)
        stays = self._stays()
        self._fixed = np.concatenate([rows[self.n_dragged:] @ x_now + consts[self.n_dragged:],
                                      stays @ x_now])
        handle_weights = np.r_[np.full(len(rows), weights["c"] * (HARD_SCALE if landing else 1.0)),
                               self._stay_weights]
        try:
            self.problem = TemporalProblem(
                cage.boundary, np.vstack([rows, stays]), np.r_[consts, np.zeros(len(stays))],
                sync=self._sync(scene), track=self._track, wc=weights["c"], wm=weights["m"],
                h_range=interval_ratio, active=0 if dragged else None, origin=self._origin,
                handle_weights=handle_weights,
                hard=np.r_[np.full(len(rows), landing), np.zeros(len(stays), dtype=bool)],
                held=np.r_[np.arange(len(rows)) >= self.n_dragged, np.zeros(len(stays), bool)]
                & landing)
        except ValueError as exc:
            raise EditError(f"cage {cage.id!r}: cannot set up the temporal solve ({exc})") from None
        self.solution = self.now.copy()
        self._targets = np.concatenate([self.dragged_start[:, 0], self._fixed])
        self.snap_result = None
        self.held_by = np.zeros((0, 2))    # no relative constraints in time (spatial only)
        self.limit: str | None = None
        self._project = True

    # -- set-up ---------------------------------------------------------------------------
    def _frame_under(self, handle: Handle, character: np.ndarray) -> tuple[int, int, int] | None:
        """``(k0, k1, c)`` for a point handle over a track: the enclosed frames ``k0, k1``
        (positions in ``point_indices``) of character ``c`` around the handle's time, or
        None (a vertex, or a point between tracks or beyond the enclosed frames)."""
        if handle.point is None:
            return None
        t, row = handle.point
        gap = np.abs(self.cage.rows - row)
        c = int(np.argmin(gap))
        if gap[c] > 0.5:
            return None
        own = np.flatnonzero(character == c)
        times = self.values_now[own]
        after = int(np.searchsorted(times, t, side="right"))
        if not 0 < after < len(own):
            return None
        k0, k1 = own[after - 1], own[after]
        if self.cage.point_indices[k1] != self.cage.point_indices[k0] + 1:
            return None                    # the track leaves the cage in between
        return int(k0), int(k1), c

    def _crosses(self, scene: Scene) -> bool:
        """Some synchronisation ties an enclosed frame to one outside the cage."""
        inter = scene.temporal
        if not len(inter):
            return False
        inside = np.zeros(scene.n_points, dtype=bool)
        inside[self.cage.point_indices] = True
        a = inside[scene.offsets[inter.a] + inter.i]
        b = inside[scene.offsets[inter.b] + inter.j]
        return bool((a != b).any())

    def _local_controls(self, points: list[tuple[float, float]]) -> LocalControls | None:
        """Bumps around the point handles (None if none reaches two frame steps).

        A handle here is the frame under it, so a bump need not reach a mesh edge (as a
        spatial one must, lest its handle "land" while nothing moves): a pin a few
        frames from the boundary still gets its own unknown and holds exactly where the
        dragged handle's bump reaches it.
        """
        cage = self.cage
        steps = np.diff(self.values_now)
        step = float(np.median(steps[steps > 0])) if (steps > 0).any() else 0.0
        try:
            controls = LocalControls(_bump_space(cage.current_boundary),
                                     _bump_space(np.array(points)),
                                     min_radius=MIN_BUMP_FRAMES * step)
        except ValueError as exc:
            raise EditError(f"cage {cage.id!r}: {exc}") from None
        return controls if controls.n_controls else None

    def _set_up_unknowns(self, scene: Scene) -> None:
        """The unknowns, every enclosed frame's time map ``t_hat = R x + C`` and the
        pairs that keep time running forwards.

        The paper's map is over the boundary with the rest cage's coordinates.  With
        local controls every map is taken in the cage as it is now, about the times now.
        """
        cage, m = self.cage, len(self.cage.boundary)
        gamma = cage.padding
        if self.controls is None:
            self.now = cage.current_boundary.copy()
            u_rest, u_now = cage.boundary[:, 0], self.now[:, 0]
            mu = cage.mvc
            with np.errstate(divide="ignore", invalid="ignore"):
                t_ref = np.where(gamma < 1.0,
                                 (self.values_now - gamma * (mu @ u_now)) / (1.0 - gamma),
                                 mu @ u_rest)
            interior = cage.vertices[m:]
            self._mesh_rows = (mean_value_coordinates(interior, cage.boundary) if len(interior)
                               else np.zeros((0, m)))
        else:
            kept = self.controls.controls[self.controls.kept] / (1.0, ROW_SECONDS)
            self.now = np.vstack([cage.current_boundary, kept])
            mu = self.controls.rows(_bump_space(self._locations))
            t_ref = self.values_now
            mesh = cage.current_vertices
            self._mesh_rows = (self.controls.rows(_bump_space(mesh[m:])) if len(mesh) > m
                               else np.zeros((0, len(self.now))))
        self._mu, self._t_ref = mu, t_ref
        # The landing model steps from the cage as it is, where its pins hold (the paper
        # from its rest cage).
        self._origin = self.now[:, 0].copy() if self.model == "landing" else None
        ref_times = scene.times.copy()
        ref_times[cage.point_indices] = t_ref
        self._track = track_points(cage.point_indices, mu, gamma, scene.offsets, ref_times)

    def _handle_map(self, handle: Handle, frame: tuple[int, int, int] | None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """A handle's time as ``row @ x + const``: ``(1, u)`` and ``(1,)``."""
        u, m = len(self.now), len(self.cage.boundary)
        if frame is not None:
            k0, k1, _ = frame
            t0, t1 = self.values_now[k0], self.values_now[k1]
            w = (handle.point[0] - t0) / (t1 - t0)
            rows, consts = time_rows(self._mu[[k0, k1]], self.cage.padding[[k0, k1]],
                                     self._t_ref[[k0, k1]])
            return ((1 - w) * rows[0] + w * rows[1])[None], np.array([(1 - w) * consts[0]
                                                                      + w * consts[1]])
        if handle.vertex is not None:
            row = handle_row(handle, self.now[:m], self.cage.id)
            return np.pad(row, ((0, 0), (0, u - m))), np.zeros(1)
        if self.controls is None:
            return handle_row(handle, self.now, self.cage.id), np.zeros(1)
        return self.controls.rows(_bump_space(np.array([handle.point]))), np.zeros(1)

    def _stays(self) -> np.ndarray:
        """``(s, u)`` rows keeping the boundary and the controls where they are (local
        controls only; the paper's drag has none); weights in ``_stay_weights``."""
        u, m = len(self.now), len(self.cage.boundary)
        if self.controls is None:
            self._stay_weights = np.zeros(0)
            return np.zeros((0, u))
        self._stay_weights = np.r_[np.full(m, BOUNDARY_STAY), np.full(u - m, CONTROL_STAY)]
        return np.eye(u)

    def _sync(self, scene: Scene):
        """Eq. (2) rows for the temporal interactions with at least one side inside."""
        inter = scene.temporal
        if not len(inter):
            return None
        local = np.full(scene.n_points, -1)
        local[self.cage.point_indices] = np.arange(len(self.cage.point_indices))
        ka, kb = local[scene.offsets[inter.a] + inter.i], local[scene.offsets[inter.b] + inter.j]
        touching = (ka >= 0) | (kb >= 0)
        if not touching.any():
            return None
        sides = []
        for k, owner, frame in ((ka, inter.a, inter.i), (kb, inter.b, inter.j)):
            k, inside = k[touching], k[touching] >= 0
            mu = np.where(inside[:, None], self._mu[np.maximum(k, 0)], 0.0)
            gamma = np.where(inside, self.cage.padding[np.maximum(k, 0)], 0.0)
            t = np.where(inside, self._t_ref[np.maximum(k, 0)],
                         scene.times[scene.offsets[owner[touching]] + frame[touching]])
            sides.append(time_rows(mu, gamma, t))
        return sync_rows(sides[0], sides[1], inter.g[touching])

    # -- the gesture --------------------------------------------------------------------
    def _unknowns(self, x: np.ndarray) -> np.ndarray:
        unknowns = self.now.copy()
        unknowns[:, 0] = x
        return unknowns

    def solve(self, dragged_targets: np.ndarray, iterations: int = 0,
              bounded: bool = True) -> np.ndarray:
        """The unknowns ``(u, 2)`` for dragged handle targets ``(h, 2)`` (their times count).

        The frame keeps the interval range and time order (module docstring); ``limit``
        says which held it.  ``bounded=False`` gives the paper's bare solve (the
        benchmark's snapback figures).  ``iterations`` keeps the spatial protocol.
        """
        targets = np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2)[:, 0]
        self._targets = np.concatenate([targets, self._fixed])
        x = self.problem.solve(self._targets)
        if not np.isfinite(x).all():
            raise EditError(f"cage {self.cage.id!r}: temporal solve gave non-finite times; "
                            f"scene unchanged")
        self.limit = None
        if bounded and self.model == "landing" and not self.problem.feasible(x):
            self.limit = ("interval ratio" if not self.problem.intervals_hold(x)
                          else "time order")
            x = self._bounded(x, targets)
        self.solution = self._unknowns(x)
        return self.solution

    def _bounded(self, x: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """The frame in range nearest the handles' targets: ``x`` cut back from the last
        frame, or its projection, whichever gets the dragged handles closer."""
        cut, _ = self.problem.cut_back(self.solution[:, 0], x)
        if not self._project:
            return cut
        try:
            projected, _ = self.problem.snapback(self._targets, start=x, energy="drag")
        except SnapbackError:
            # A projection that failed once would spend its time on every later frame.
            self._project = False
            return cut
        return projected if self._miss(projected, targets) < self._miss(cut, targets) else cut

    def _dragged_times(self, x: np.ndarray) -> np.ndarray:
        return self.problem.handle_times(x)[:self.n_dragged]

    def _miss(self, x: np.ndarray, targets: np.ndarray) -> float:
        return float(np.abs(self._dragged_times(x) - targets).max(initial=0.0))

    def snapback(self, ratio: tuple[float, float]) -> np.ndarray:
        """Release: interval ratios into range and time increasing on every track.

        Frames keep the range while dragging, so this keeps the last frame (method
        ``"unchanged"``).  ``ratio`` is fixed when the gesture is set up
        (``interval_ratio``); the argument keeps the protocol of the spatial gesture.
        """
        try:
            x, self.snap_result = self.problem.snapback(self._targets, start=self.solution[:, 0])
        except SnapbackError as exc:
            raise EditError(f"cage {self.cage.id!r}: temporal snapback failed ({exc})") from None
        self.solution = self._unknowns(x)
        return self.solution

    def landing(self) -> dict:
        """How far the dragged handles got towards their targets (seconds).

        Returns
        -------
        dict
            ``asked_s``, ``moved_s``, ``missed_s`` (the largest over the dragged
            handles), ``fraction`` (1 without a drag), ``limit`` and ``held_by``.
        """
        targets = self._targets[:self.n_dragged]
        reached = self._dragged_times(self.solution[:, 0])
        start = self.dragged_start[:, 0]
        asked = float(np.abs(targets - start).max(initial=0.0))
        moved = float(np.abs(reached - start).max(initial=0.0))
        missed = float(np.abs(reached - targets).max(initial=0.0))
        landed = missed <= LANDED * asked
        return {"asked_s": asked, "moved_s": moved, "missed_s": missed,
                "fraction": 1.0 if asked == 0 else 1.0 - missed / asked,
                "limit": None if landed else (self.limit or "pins"),
                "held_by": {"count": 0}}

    def values(self, unknowns: np.ndarray) -> np.ndarray:
        """Enclosed frames' times ``(k,)`` for the unknowns ``(u, 2)``."""
        gamma = self.cage.padding
        return gamma * (self._mu @ unknowns[:, 0]) + (1.0 - gamma) * self._t_ref

    def follow(self, points: np.ndarray, unknowns: np.ndarray) -> np.ndarray:
        """Where ``points (p, 2)`` (time, row) inside the cage now go for the unknowns."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(points):
            return points.copy()
        rows = (mean_value_coordinates(points, self.now) if self.controls is None
                else self.controls.rows(_bump_space(points)))
        return points + rows @ (unknowns - self.now)

    def mesh(self, unknowns: np.ndarray) -> np.ndarray:
        """All mesh vertices ``(n, 2)``: the boundary's times are the unknowns'; interior
        times follow by the paper's coordinates, or with local controls as the unknowns
        moved from :attr:`now`."""
        m = len(self.cage.boundary)
        mesh = self.cage.current_vertices.copy()
        mesh[:m, 0] = unknowns[:m, 0]
        if self.controls is None:
            mesh[m:, 0] = self._mesh_rows @ unknowns[:m, 0]
        else:
            mesh[m:, 0] += self._mesh_rows @ (unknowns[:, 0] - self.now[:, 0])
        return mesh
