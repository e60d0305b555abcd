"""Smooth local controls: a cage's boundary unknowns plus one unknown per point handle.

With the boundary alone (the paper's reduced basis), a point handle and pins a few
metres from it can only be met by swinging the whole boundary: on zara01, moving a
handle 0.7 m between two pins 2 m away moved enclosed points 4 times as far.  Here
each point handle or pin ``c_k`` (``K`` of them) gets its own unknown, its position, and
a smooth bump around it that carries it there:

    p(X) = Lambda(p) B + Phi(p) (C - Lambda_C B),

``Lambda`` the mean value coordinates w.r.t. the rest boundary, ``B (m, 2)`` the
boundary and ``C (K, 2)`` the controls, ``Lambda_C`` the controls' own coordinates and
``Phi (., K)`` Wendland C2 bumps ``(1 - r/R)^4 (4 r/R + 1)``, made to interpolate (``Phi``
is the identity at the controls).  The bump of ``c_k`` reaches ``RADIUS`` of the way
to the boundary, so the boundary vertices stay functions of ``B`` alone.  At rest
``C = Lambda_C B`` and ``p = Lambda(p) B``: nothing moves until a control does, and a
rigid move of all unknowns moves every point rigidly.  Every point is affine in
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
        The rest boundary.
    controls : (K, 2) float64
        Rest positions of the point handles and pins, inside ``boundary``.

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

    def __init__(self, boundary: np.ndarray, controls: np.ndarray) -> None:
        self.boundary = np.asarray(boundary, dtype=np.float64)
        self.controls = np.asarray(controls, dtype=np.float64).reshape(-1, 2)
        outline = shapely.Polygon(self.boundary).exterior
        distance = shapely.distance(outline, shapely.points(self.controls))
        size = float(np.ptp(self.boundary, axis=0).max())
        self.kept = distance > _NEAR_BOUNDARY * size
        self.radius = RADIUS * distance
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

    def rows(self, points: np.ndarray, mvc: np.ndarray | None = None) -> np.ndarray:
        """``(p, m + K)`` rows over ``[B; C]`` of rest ``points (p, 2)``.

        ``mvc (p, m)``: their mean value coordinates when known (the cage keeps them
        for its enclosed points).
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if mvc is None:
            mvc = mean_value_coordinates(points, self.boundary)
        phi = self._bumps(points) @ self._inverse
        return np.hstack([mvc - phi @ self._control_mvc, phi])


def rest_positions(points: np.ndarray, rest: np.ndarray, now: np.ndarray,
                   iterations: int = 20) -> np.ndarray:
    """Where ``points (p, 2)`` sit in the rest cage ``rest (m, 2)``, given the cage is
    now ``now (m, 2)``: ``x`` with ``mvc(x, rest) @ now == points``, by fixed point
    iteration from ``points`` (exact when ``now == rest``)."""
    x = np.array(points, dtype=np.float64, copy=True)
    if np.array_equal(rest, now):
        return x
    for _ in range(iterations):
        miss = points - mean_value_coordinates(x, rest) @ now
        x += miss
        if np.abs(miss).max(initial=0.0) < 1e-12 * (1.0 + np.abs(points).max()):
            break
    return x
