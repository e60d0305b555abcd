"""The measurement area and line: checks, and the defaults when none is given.

PedPy measures densities and speeds in a *convex* polygon and counts crossings of a
*two-point* line; :func:`check_area` and :func:`check_line` hold a user's input to
that and to the scene's extent, raising a one-line :class:`SceneError` otherwise.

Defaults
--------
* Area (:func:`default_area`): the box spanning the middle half of all path points
  in x and in y (25th to 75th percentile of each coordinate), at least 1 m on a
  side.  It is where the crowd is, not where stragglers or long approaches are:
  the central square of ``crossing``, the middle half of ``march``'s block.
* Line (:func:`default_line`): the chord of the area through its centroid,
  perpendicular to the main walking direction, which is the principal axis of all
  steps between consecutive path points (a step and its reverse count alike, so a
  bidirectional flow has the same axis as a one-way one).
"""

from __future__ import annotations

import numpy as np
import shapely

from ..scene.model import Scene, SceneError

#: Smallest side of the default area (metres), for crowds walking in single file.
MIN_AREA_SIDE = 1.0


def check_area(points: np.ndarray, extent: tuple[float, float, float, float],
               label: str = "area") -> shapely.Polygon:
    """The measurement area as a polygon, once it is one PedPy can measure in.

    Parameters
    ----------
    points : (m, 2) float64
        Corners in order around the polygon, open or closed.
    extent : (4,) float
        ``(xmin, ymin, xmax, ymax)`` of the scene's paths; the area must overlap it.
    label : str
        How messages name the area (the CLI passes ``"--area"``).

    Raises
    ------
    SceneError
        Fewer than 3 corners, a coordinate that is not finite, a polygon that
        crosses itself, is not convex or has no area, or one outside the scene.
    """
    points = _corners(points, label, at_least=3, ring=True)
    if not shapely.LinearRing(points).is_simple:
        raise SceneError(f"{label}: the polygon crosses itself; give its corners in order "
                         f"around it")
    polygon = shapely.Polygon(points)
    if polygon.area <= 0:
        raise SceneError(f"{label}: the polygon has no area; give at least 3 corners not "
                         f"on one line")
    if shapely.difference(polygon.convex_hull, polygon).area != 0:  # PedPy's own test
        raise SceneError(f"{label}: the polygon must be convex (PedPy measures in convex "
                         f"areas)")
    if polygon.intersection(_extent_box(extent)).area <= 0:
        raise SceneError(f"{label}: the polygon lies outside the scene, whose paths span "
                         f"{_describe(extent)}")
    return polygon


def check_line(points: np.ndarray, extent: tuple[float, float, float, float],
               label: str = "line") -> shapely.LineString:
    """The measurement line, once it is one PedPy can count crossings of.

    Parameters
    ----------
    points : (2, 2) float64
        Its two end points.
    extent : (4,) float
        ``(xmin, ymin, xmax, ymax)`` of the scene's paths; the line must cross it.
    label : str
        How messages name the line.

    Raises
    ------
    SceneError
        Not exactly 2 points, a coordinate that is not finite, equal end points,
        or a line that misses the scene.
    """
    points = _corners(points, label, at_least=2, ring=False)
    if len(points) != 2:
        raise SceneError(f"{label}: needs exactly 2 [x, y] points (PedPy counts crossings "
                         f"of a straight segment), got {len(points)}")
    if np.array_equal(points[0], points[1]):
        raise SceneError(f"{label}: its two end points are the same point")
    line = shapely.LineString(points)
    if not line.intersects(_extent_box(extent)):
        raise SceneError(f"{label}: the line lies outside the scene, whose paths span "
                         f"{_describe(extent)}")
    return line


def _corners(points, label: str, at_least: int, ring: bool) -> np.ndarray:
    """``points`` as an ``(m, 2)`` float64 array of at least ``at_least`` points.

    A ``ring`` (a polygon's corners) is returned open: a last corner repeating the
    first is dropped.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise SceneError(f"{label}: expected a list of [x, y] points, got an array of "
                         f"shape {points.shape}")
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if len(bad):
        raise SceneError(f"{label}: coordinates must be finite numbers, point {bad[0]} is "
                         f"{points[bad[0]].tolist()}")
    if ring and len(points) > 1 and np.array_equal(points[0], points[-1]):
        points = points[:-1]
    if len(points) < at_least:
        raise SceneError(f"{label}: needs at least {at_least} [x, y] points, got "
                         f"{len(points)}")
    return points


def _extent_box(extent: tuple[float, float, float, float]) -> shapely.Polygon:
    # A scene in single file has a flat extent; a millimetre keeps the box a polygon.
    return shapely.box(*extent).buffer(1e-3, join_style="mitre")


def _describe(extent: tuple[float, float, float, float]) -> str:
    x0, y0, x1, y1 = extent
    return f"x {x0:.2f} .. {x1:.2f} m, y {y0:.2f} .. {y1:.2f} m"


def default_area(scene: Scene) -> np.ndarray:
    """The box over the middle half of the path points, see the module docstring.

    Returns
    -------
    (4, 2) float64
        Corners counter-clockwise from ``(xmin, ymin)``.
    """
    if scene.n_points == 0:
        raise SceneError("the scene has no path points to analyse")
    lo, hi = np.percentile(scene.points, [25.0, 75.0], axis=0)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2, MIN_AREA_SIDE / 2)
    (x0, y0), (x1, y1) = centre - half, centre + half
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def main_direction(scene: Scene) -> np.ndarray:
    """Unit vector along the principal axis of all steps, ``(2,)`` float64.

    ``(1, 0)`` when nobody moves.
    """
    steps = np.diff(scene.points, axis=0)[np.diff(scene.point_character()) == 0]
    moment = steps.T @ steps
    if not np.any(moment):
        return np.array([1.0, 0.0])
    _, vectors = np.linalg.eigh(moment)
    return vectors[:, -1]  # the eigenvector of the largest eigenvalue


def default_line(scene: Scene, area: np.ndarray) -> np.ndarray:
    """The area's chord through its centroid, across the main walking direction.

    Parameters
    ----------
    area : (m, 2) float64
        A convex measurement area.

    Returns
    -------
    (2, 2) float64
        The chord's end points on the area's boundary.
    """
    polygon = shapely.Polygon(area)
    centre = np.asarray(polygon.centroid.coords[0])
    forward = main_direction(scene)
    across = np.array([-forward[1], forward[0]])
    reach = 2 * float(np.hypot(*(np.ptp(area, axis=0))))  # longer than any chord
    chord = polygon.intersection(shapely.LineString([centre - reach * across,
                                                     centre + reach * across]))
    return np.asarray(chord.coords, dtype=np.float64)[[0, -1]]
