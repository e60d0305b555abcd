"""One drag gesture on a temporal cage: vertices move along time only (section 5.2).

A temporal cage encloses frames of time tracks in (reference time, track row) space.
Its boundary times ``u_hat (m,)`` are the unknowns; an enclosed frame's time is

    t_hat = gamma * mu @ u_hat + (1 - gamma) * t_rest,

with ``t_rest`` its time when the cage was made.  The scene only keeps current times,
so ``t_rest`` of a padded frame is recovered from the current state (for ``gamma = 1``
it is ``mu @ u_rest``, the rest cage reproducing the frame exactly).
"""

from __future__ import annotations

import numpy as np

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage, Scene
from ..solve.snapback import SnapbackError
from ..solve.temporal import TemporalProblem, sync_rows, time_rows, track_points
from .handles import EditError, Handle, handle_row
from .spatial_edit import GESTURE_NUMBERS


class TemporalGesture:
    """Precomputed temporal solve of one cage for one gesture (same protocol as
    :class:`~crowdcage_app.edit.spatial_edit.SpatialGesture`, values are times).

    Parameters
    ----------
    scene : Scene
    cage : Cage
        A temporal cage of ``scene``.
    dragged, pinned : list of Handle
        Positions are (time, row); only the time of a target counts.
    weights : dict
        ``{"c": wc', "m": wm'}``.
    interval_ratio : (float, float)
        The snapback range of eq. (11).
    """

    field = "times"

    def __init__(self, scene: Scene, cage: Cage, dragged: list[Handle], pinned: list[Handle],
                 weights: dict[str, float], interval_ratio: tuple[float, float]) -> None:
        if not dragged and not pinned:
            raise EditError(f"cage {cage.id!r}: a drag needs at least one handle")
        self.number = next(GESTURE_NUMBERS)
        self.cage = cage
        m = len(cage.boundary)
        self.now = cage.current_boundary.copy()
        u_rest, u_now = cage.boundary[:, 0], self.now[:, 0]
        gamma, mu = cage.padding, cage.mvc
        self.values_now = scene.times[cage.point_indices].copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            t_rest = np.where(gamma < 1.0, (self.values_now - gamma * (mu @ u_now)) / (1.0 - gamma),
                              mu @ u_rest)
        self.t_rest = t_rest
        rest_times = scene.times.copy()
        rest_times[cage.point_indices] = t_rest
        track = track_points(cage.point_indices, mu, gamma, scene.offsets, rest_times)
        self.n_dragged = len(dragged)
        self.handle_rows = np.vstack([handle_row(h, self.now, cage.id) for h in dragged + pinned])
        self.handle_consts = np.zeros(len(self.handle_rows))
        self.dragged_start = np.array(
            [[float(self.handle_rows[k] @ u_now + self.handle_consts[k]), 0.0]
             for k in range(self.n_dragged)]).reshape(-1, 2)
        self.pin_targets = self.handle_rows[self.n_dragged:] @ u_now + self.handle_consts[self.n_dragged:]
        try:
            self.problem = TemporalProblem(
                cage.boundary, self.handle_rows, self.handle_consts,
                sync=self._sync(scene, t_rest), track=track, wc=weights["c"], wm=weights["m"],
                h_range=interval_ratio, active=0 if dragged else None)
        except ValueError as exc:
            raise EditError(f"cage {cage.id!r}: cannot set up the temporal solve ({exc})") from None
        interior = cage.vertices[m:]
        self.interior_mvc = (mean_value_coordinates(interior, cage.boundary) if len(interior)
                             else np.zeros((0, m)))
        self.solution = self.now.copy()
        self._targets = np.concatenate([self.dragged_start[:, 0], self.pin_targets])
        self.snap_result = None
        self.held_by = np.zeros((0, 2))    # no relative constraints in time (spatial only)

    def _sync(self, scene: Scene, t_rest: np.ndarray):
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
            mu = np.where(inside[:, None], self.cage.mvc[np.maximum(k, 0)], 0.0)
            gamma = np.where(inside, self.cage.padding[np.maximum(k, 0)], 0.0)
            t = np.where(inside, t_rest[np.maximum(k, 0)],
                         scene.times[scene.offsets[owner[touching]] + frame[touching]])
            sides.append(time_rows(mu, gamma, t))
        return sync_rows(sides[0], sides[1], inter.g[touching])

    def _boundary(self, u_hat: np.ndarray) -> np.ndarray:
        boundary = self.now.copy()
        boundary[:, 0] = u_hat
        return boundary

    def solve(self, dragged_targets: np.ndarray, iterations: int = 0) -> np.ndarray:
        """Boundary ``(m, 2)`` for dragged handle targets ``(h, 2)`` (their times count)."""
        targets = np.asarray(dragged_targets, dtype=np.float64).reshape(-1, 2)[:, 0]
        self._targets = np.concatenate([targets, self.pin_targets])
        u_hat = self.problem.solve(self._targets)
        if not np.isfinite(u_hat).all():
            raise EditError(f"cage {self.cage.id!r}: temporal solve gave non-finite times; "
                            f"scene unchanged")
        self.solution = self._boundary(u_hat)
        return self.solution

    def snapback(self, ratio: tuple[float, float]) -> np.ndarray:
        """Release: interval ratios into range and time increasing on every track.

        ``ratio`` is fixed when the gesture is set up (``interval_ratio``); the argument
        keeps the protocol of the spatial gesture.
        """
        try:
            u_hat, self.snap_result = self.problem.snapback(self._targets,
                                                            start=self.solution[:, 0])
        except SnapbackError as exc:
            raise EditError(f"cage {self.cage.id!r}: temporal snapback failed ({exc})") from None
        self.solution = self._boundary(u_hat)
        return self.solution

    def values(self, boundary: np.ndarray) -> np.ndarray:
        """Enclosed frames' times ``(k,)`` for a boundary ``(m, 2)``."""
        gamma = self.cage.padding
        return gamma * (self.cage.mvc @ boundary[:, 0]) + (1.0 - gamma) * self.t_rest

    def follow(self, points: np.ndarray, boundary: np.ndarray) -> np.ndarray:
        """Where ``points (p, 2)`` (time, row) inside the cage now go for a boundary."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(points):
            return points.copy()
        return points + mean_value_coordinates(points, self.now) @ (boundary - self.now)

    def mesh(self, boundary: np.ndarray) -> np.ndarray:
        """All mesh vertices ``(n, 2)``: interior times follow the boundary by MVC."""
        mesh = self.cage.current_vertices.copy()
        mesh[:len(boundary), 0] = boundary[:, 0]
        mesh[len(boundary):, 0] = self.interior_mvc @ boundary[:, 0]
        return mesh
