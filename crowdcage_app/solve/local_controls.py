"""Smooth local controls: a cage's boundary unknowns plus one unknown per point handle.

With the boundary alone (the paper's reduced basis), a point handle and pins a few
metres from it can only be met by swinging the whole boundary: on zara01, moving a
handle 0.7 m between two pins 2 m away moved enclosed points 4 times as far.  Here
each point handle or pin ``c_k`` (``K`` of them) gets its own unknown, its position, and
a smooth bump around it that carries it there:

    p(X) = Lambda(p) B + Phi(p) (C - Lambda_C B),

``Lambda`` the mean value coordinates w.r.t. the cage's boundary as the gesture finds
it, ``B (m, 2)`` the boundary and ``C (K, 2)`` the controls, ``Lambda_C`` the controls'
own coordinates and
``Phi (., K)`` Wendland C2 bumps ``(1 - r/R)^4 (4 r/R + 1)``, made to interpolate (``Phi``
is the identity at the controls).  The bump of ``c_k`` reaches ``RADIUS`` of the way
to the boundary, so the boundary vertices stay functions of ``B`` alone.  At the
start ``C = Lambda_C B`` and ``p = Lambda(p) B``: nothing moves until a control does, and a
rigid move of all unknowns moves every point rigidly.  A bump that reaches less than
``min_radius`` (a control at the boundary) holds no point: that control is a plain
point of the boundary's map instead.  Every point is affine in
``[B; C]`` with a row of ``m + K`` entries, so the cage solver, the update product
and the snapback work on them unchanged.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..geometry.mvc import mean_value_coordinates

#: A control's bump reaches this fraction of its distance to the cage boundary.
RADIUS = 0.9
#: Controls closer than this fraction of the cage's size to the boundary get no bump
#: (they are as good as boundary points).
_NEAR_BOUNDARY = 1e-3


class LocalControls:
    """Bumps around ``K`` controls inside a cage's rest boundary.

    Parameters
    ----------
    boundary : (m, 2) float64
        The cage's boundary now.
    controls : (K, 2) float64
        The point handles and pins now, inside ``boundary``.
    min_radius : float
        Controls whose bump would reach less far get none.

    Attributes
    ----------
    radius : (K,) float64
        Each bump's reach.
    kept : (K,) bool
        Controls far enough from the boundary to get a bump.

    Raises
    ------
    ValueError
        Two controls at the same place (their bumps cannot interpolate).
    """

    def __init__(self, boundary: np.ndarray, controls: np.ndarray, min_radius: float = 0.0
                 ) -> None:
        self.boundary = np.asarray(boundary, dtype=np.float64)
        self.controls = np.asarray(controls, dtype=np.float64).reshape(-1, 2)
        outline = shapely.Polygon(self.boundary).exterior
        distance = shapely.distance(outline, shapely.points(self.controls))
        size = float(np.ptp(self.boundary, axis=0).max())
        self.radius = RADIUS * distance
        self.kept = (distance > _NEAR_BOUNDARY * size) & (self.radius >= min_radius)
        centres = self.controls[self.kept]
        gram = self._bumps(centres)
        if len(centres) and np.linalg.cond(gram) > 1e12:
            raise ValueError("two point handles or pins are at the same place")
        self._inverse = np.linalg.inv(gram) if len(centres) else np.zeros((0, 0))
        self._control_mvc = mean_value_coordinates(centres, self.boundary)

    @property
    def n_controls(self) -> int:
        """``K``: the controls that got a bump (their unknowns follow the boundary's)."""
        return int(self.kept.sum())

    def _bumps(self, points: np.ndarray) -> np.ndarray:
        """``(p, K)`` Wendland C2 values of every kept control's bump at ``points``."""
        centres, radius = self.controls[self.kept], self.radius[self.kept]
        r = np.hypot(points[:, None, 0] - centres[None, :, 0],
                     points[:, None, 1] - centres[None, :, 1]) / radius[None, :]
        q = np.clip(r, 0.0, 1.0)
        return (1.0 - q) ** 4 * (4.0 * q + 1.0)

    def rows(self, points: np.ndarray) -> np.ndarray:
        """``(p, m + K)`` rows over ``[B; C]`` of ``points (p, 2)`` inside the cage now."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        mvc = mean_value_coordinates(points, self.boundary)
        phi = self._bumps(points) @ self._inverse
        return np.hstack([mvc - phi @ self._control_mvc, phi])

    def gradient_rows(self, points: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """``d rows / dx`` and ``d rows / dy`` at ``points (p, 2)``, ``(p, m + K)`` each,
        by central differences of ``step`` metres: the map's Jacobian is
        ``I + [Jx @ dX, Jy @ dX]`` for a change ``dX`` of the unknowns."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        dx, dy = np.array([step, 0.0]), np.array([0.0, step])
        return ((self.rows(points + dx) - self.rows(points - dx)) / (2 * step),
                (self.rows(points + dy) - self.rows(points - dy)) / (2 * step))

    def reach(self, points: np.ndarray) -> np.ndarray:
        """``(p,)`` bool: ``points`` that some kept control's bump reaches."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return (self._bumps(points) > 0).any(axis=1)
