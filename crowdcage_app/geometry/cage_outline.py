"""Points -> an even cage boundary around them, and its mesh (section 4.1, steps 1-2).

:func:`cage_boundary` takes a concave hull of the points (shapely), clipped to
``within`` when given, offsets it outward by the margin (or a smaller clearance), joins
it with ``region``, rounds the corners of the outline, and resamples its exterior to
``max_vertices`` vertices evenly spaced by arc length.  Even spacing matters: a hull
simplified to a few long edges cannot bend with the crowd inside.  The chords of the
resampled polygon cut corners, so the offset is grown until every point is at least
the clearance inside.  :func:`triangulate` meshes the interior (a constrained Delaunay
quality mesh, ``triangle``) with the cage boundary as its boundary.

:mod:`.cage_build` puts these together with the coordinates and the padding.
"""

from __future__ import annotations

import numbers

import numpy as np
import shapely
import triangle

from ..scene.limits import MARGIN, MAX_VERTICES, TIME_LIMIT
from ..scene.model import SceneError

DEFAULT_MARGIN = 1.0
DEFAULT_MAX_VERTICES = 40
# shapely's ratio: 0 is the most concave hull, 1 the convex hull.
DEFAULT_CONCAVITY = 0.3


# Points go to the hull one per grid cell of _CELL times the margin: above _THIN
# points a coarse cell, since the hull's Delaunay triangulation takes a second for
# 2 10^5 points; below, a fine one that only merges near-duplicates (GEOS fails on
# points 1e-158 apart).  The thinning error (at most 0.18 margin) is added to the
# clearance the boundary keeps.  Past 20,000 points the hull still costs about 5 us per
# representative (0.1-0.5 s for the biggest selections of a 600-character crowd).
_THIN = 20000
_CELL = 1.0 / 8.0
#: At most this many representatives go to the hull (the grid grows coarser past it).
_MAX_REPS = 100_000
_FINE_CELL = 1e-6
_MAX_TRIES = 40
_STARTS = 8   # starting points tried along the outline, a fraction of an edge apart


class CageError(SceneError):
    """A cage cannot be built from this input; the message names the problem (one line)."""


def point_hull(points: np.ndarray, margin: float = DEFAULT_MARGIN,
               concavity: float = DEFAULT_CONCAVITY
               ) -> tuple[shapely.Geometry, shapely.Geometry, float]:
    """Concave hull of many points, thinned to a grid finer than the margin.

    Parameters
    ----------
    points : (k, 2) float64
        k >= 1, finite.
    margin : float
        Sets the thinning cell (margin / 8 above 20,000 points, else near-duplicates
        only; coarser where that leaves more than ``_MAX_REPS`` cells).
    concavity : float
        shapely's concave hull ratio.

    Returns
    -------
    hull : shapely geometry
        Polygon, or a point or segment for degenerate input.
    reps : shapely MultiPoint
        The points the hull was made of (a subset of ``points``).
    slack : float
        Largest distance from a point to its representative: offsetting ``hull`` by
        ``d + slack`` keeps every point ``d`` inside.
    """
    cell = (_CELL if len(points) > _THIN else _FINE_CELL) * margin
    reps, slack = _thin(points, cell)
    while len(reps) > _MAX_REPS:
        # A coarser grid for the biggest selections: the hull's triangulation grows
        # faster than its points (a temporal lasso of the 1.15 M middle frames of Table 2
        # row e left 9 10^5 cells: 337 s).  The representatives are thinned again, not
        # all the points (row f: 5 s a pass); a point is within the sum of the two
        # slacks of its new representative, and the slack goes into the clearance.
        cell *= 1.05 * np.sqrt(len(reps) / _MAX_REPS)
        reps, more = _thin(reps, cell)
        slack += more
    reps = shapely.multipoints(reps)
    return shapely.concave_hull(reps, ratio=float(concavity)), reps, slack


def cage_boundary(points: np.ndarray, margin: float = DEFAULT_MARGIN,
                  max_vertices: int = DEFAULT_MAX_VERTICES,
                  concavity: float = DEFAULT_CONCAVITY, *,
                  region: shapely.Geometry | np.ndarray | None = None,
                  within: shapely.Geometry | np.ndarray | None = None,
                  clearance: float | None = None) -> np.ndarray:
    """The cage boundary around ``points``: concave hull, offset, region, even resampling.

    Parameters
    ----------
    points : (k, 2) float64
        The points to enclose, k >= 1.
    margin : float
        Every point ends up at least this far inside the boundary (> 0).  The boundary
        is the hull offset by a little more, as much as the chords between the evenly
        spaced vertices cut into the offset curve.  Concavities narrower than one
        boundary edge are filled: a coarse polygon cannot follow them.
    max_vertices : int
        Number of boundary vertices m (>= 3); edges are about perimeter / m long.
    concavity : float
        shapely's concave hull ratio in [0, 1]: 0 follows the points most closely,
        1 is the convex hull.
    region : shapely geometry or (r, 2) float64, optional
        An area the cage covers as well, for example one side of a cut cage: the
        outline is that of ``region`` (its corners rounded) joined with the offset
        hull, so the boundary follows the region and bulges out only where a point is
        nearer than the clearance to its edge.
    within : shapely geometry or (r, 2) float64, optional
        Clip the hull to this area before the offset (default: ``region``), so a
        cage does not bridge a gap its region goes around.  Ignored where clipping
        would drop a point or, without a region to join them, split the hull.
    clearance : float, optional
        Keep the points only this far inside (0 < clearance <= margin) where the
        region does not keep them farther; default ``margin``.  The margin still sets
        how finely large point sets are thinned.

    Returns
    -------
    (m, 2) float64
        Counter-clockwise, open, m = ``max_vertices`` vertices evenly spaced by arc
        length along the outline.
    """
    points = _xy(points, "points")
    if len(points) == 0:
        raise CageError("cage: there are no points to enclose")
    _check_shape_params(margin, max_vertices, concavity)
    clearance = margin if clearance is None else clearance
    if not (np.isfinite(clearance) and 0 < clearance <= margin):
        raise CageError(f"clearance: must lie in (0, margin], got {clearance!r}")
    region = _geometry(region, "region")
    within = region if within is None else _geometry(within, "within")
    m = int(max_vertices)
    core, reps, slack = point_hull(points, margin, concavity)
    if within is not None:
        clipped = shapely.intersection(core, within)
        if shapely.covers(clipped, reps) and (
                region is not None or shapely.get_num_geometries(clipped) == 1):
            core = clipped
    target = clearance + slack
    offset = target
    # Concavities narrower than an edge would make chords cross: close them first.
    outline = shapely.buffer(core, offset)
    close = (outline if region is None else shapely.union(outline, region)).length / (2 * m)
    slope, last = 1.0, None
    for _ in range(_MAX_TRIES):
        ring, achieved = _resampled_outline(core, region, offset, close, m)
        if ring is None:
            close *= 1.5
            continue
        if achieved >= target:
            break
        if last is not None and offset != last[0]:
            # Secant step; clearance grows at most as fast as the offset.
            slope = float(np.clip((achieved - last[1]) / (offset - last[0]), 0.01, 1.0))
        last = (offset, achieved)
        # Aim a little above the target so that the loop ends on this side of it.
        offset += (target + 1e-3 * clearance - achieved) / slope
    else:
        raise CageError(f"cage: no {m}-vertex boundary keeps the points {clearance} inside; "
                        f"use more vertices")
    if not shapely.contains_xy(shapely.Polygon(ring), points[:, 0], points[:, 1]).all():
        raise CageError("cage: the boundary does not enclose every selected point")
    return ring


def triangulate(boundary: np.ndarray, max_area: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Constrained Delaunay quality mesh of the cage interior.

    Parameters
    ----------
    boundary : (m, 2) float64
        Simple polygon, counter-clockwise, open.
    max_area : float, optional
        Largest triangle area; default that of an equilateral triangle on the mean
        boundary edge, so inner triangles match the boundary edges (which 'Y' forbids
        Triangle to split).

    Returns
    -------
    vertices : (n, 2) float64
        The m boundary vertices first, bit for bit, then the interior Steiner points.
    triangles : (t, 3) int64
        Counter-clockwise triangles indexing ``vertices``; every boundary edge is an
        edge of exactly one of them.
    """
    boundary = _xy(boundary, "boundary")
    m = len(boundary)
    if m < 3 or not shapely.Polygon(boundary).is_valid or len(np.unique(boundary, axis=0)) < m:
        raise CageError("boundary: must be a simple polygon of at least 3 distinct vertices")
    if max_area is None:
        edge = np.hypot(*(np.roll(boundary, -1, axis=0) - boundary).T).mean()
        max_area = np.sqrt(3) / 4 * edge ** 2
    if not (np.isfinite(max_area) and max_area > 0):
        raise CageError(f"max_area: must be a positive area, got {max_area!r}")
    segments = np.c_[np.arange(m), (np.arange(m) + 1) % m]
    # p: constrained by the segments; q: quality (angles >= 20 deg); a: area bound;
    # Y: no Steiner points on the boundary; Q: quiet.
    mesh = triangle.triangulate({"vertices": boundary, "segments": segments},
                                f"pqa{max_area:.17g}YQ")
    return (np.ascontiguousarray(mesh["vertices"], dtype=np.float64),
            np.ascontiguousarray(mesh["triangles"], dtype=np.int64))


def _check_shape_params(margin: float, max_vertices: int, concavity: float) -> None:
    if not (isinstance(margin, numbers.Real) and MARGIN[0] < margin <= MARGIN[1]):
        raise CageError(f"margin: must be a distance in ({MARGIN[0]:g}, {MARGIN[1]:g}] (metres, "
                        f"or scaled seconds and rows), got {margin!r}")
    lo, hi = MAX_VERTICES
    if (isinstance(max_vertices, bool) or not isinstance(max_vertices, numbers.Real)
            or not float(max_vertices).is_integer() or not lo <= max_vertices <= hi):
        raise CageError(f"max_vertices: must be an integer in [{lo}, {hi}], got {max_vertices!r}")
    if not 0 <= concavity <= 1:
        raise CageError(f"concavity: must lie in [0, 1], got {concavity!r}")


def _thin(points: np.ndarray, cell: float) -> tuple[np.ndarray, float]:
    """One point per occupied grid cell, and the largest distance of a point to its own.

    Returns
    -------
    reps : (r, 2) float64
    slack : float
    """
    cells = np.floor((points - points.min(axis=0)) / cell)
    span = cells.max(axis=0) + 1
    if span[0] * span[1] < 2.0 ** 62:   # one int64 key per cell: much faster to sort
        key = cells[:, 0].astype(np.int64) * int(span[1]) + cells[:, 1].astype(np.int64)
        _, first, owner = np.unique(key, return_index=True, return_inverse=True)
    else:
        _, first, owner = np.unique(cells, axis=0, return_index=True, return_inverse=True)
    reps = points[first]
    gap = points - reps[owner]
    return reps, float(np.sqrt(np.einsum("ij,ij->i", gap, gap).max()))


def _clearance(hull: shapely.Geometry, polygon: shapely.Polygon) -> float:
    """Distance from ``hull`` to the boundary of ``polygon``, negative where it sticks out."""
    if polygon.contains(hull):
        return float(shapely.distance(hull, polygon.exterior))
    outside = shapely.points(shapely.get_coordinates(shapely.difference(hull, polygon)))
    return -float(shapely.distance(outside, polygon).max(initial=0.0))


def _resampled_outline(core: shapely.Geometry, region: shapely.Geometry | None, offset: float,
                       close: float, m: int) -> tuple[np.ndarray | None, float]:
    """``m`` points evenly spaced by arc length on the exterior of the closed outline.

    The outline is ``core`` offset by ``offset``, joined with ``region``, and closed by
    ``close`` (dilated, then eroded) to fill narrow concavities.  Of a few
    starting points along it, the one whose polygon keeps ``core`` farthest inside
    wins: where a vertex falls decides which corners the chords cut (a long thin cage
    needs vertices at its two tips).

    Returns
    -------
    ring : (m, 2) float64, or None if no start gives a simple polygon
    clearance : float
        :func:`_clearance` of ``core`` in that polygon.
    """
    dilated = shapely.buffer(core, offset + close)
    if region is not None:
        # The region's corners are rounded too (an opening: eroded, then dilated), or
        # the chords across a sharp corner, where a cut meets the old boundary, are
        # much shorter than the others.  What the erosion loses near a point the
        # offset hull keeps.
        opened = shapely.buffer(shapely.buffer(region, -close), 2 * close)
        dilated = shapely.union(dilated, opened)
    outline = shapely.buffer(dilated, -close)
    parts = shapely.get_parts(outline)  # the erosion may split off a thin part
    outline = parts[np.argmax(shapely.area(parts))]
    ring = shapely.get_coordinates(outline.exterior)   # closed: last == first
    if not outline.exterior.is_ccw:
        ring = ring[::-1]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ring, axis=0).T))])
    best, best_clearance = None, -np.inf
    for start in np.arange(_STARTS) / _STARTS:
        at = (np.arange(m) + start) * (arc[-1] / m)
        candidate = np.c_[np.interp(at, arc, ring[:, 0]), np.interp(at, arc, ring[:, 1])]
        polygon = shapely.Polygon(candidate)
        if polygon.is_valid and (clearance := _clearance(core, polygon)) > best_clearance:
            best, best_clearance = candidate, clearance
    return best, best_clearance


def _geometry(value: shapely.Geometry | np.ndarray | None, name: str
              ) -> shapely.Geometry | None:
    """A polygonal area from a shapely geometry or an ``(r, 2)`` ring (None stays None)."""
    if value is None or isinstance(value, shapely.Geometry):
        return value
    ring = _xy(value, name)
    polygon = shapely.Polygon(ring) if len(ring) >= 3 else shapely.Polygon()
    if not polygon.is_valid:
        polygon = shapely.make_valid(polygon)
    if polygon.area == 0:
        raise CageError(f"{name}: encloses no area")
    return polygon


def _xy(a: np.ndarray, name: str, finite: bool = True) -> np.ndarray:
    """``(n, 2)`` float64 of ``a``; with ``finite``, every value within +-TIME_LIMIT
    (the larger of the coordinate and time ranges: a lasso may be in either space)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise CageError(f"{name}: expected shape (n, 2), got {a.shape}")
    if finite and not np.isfinite(a).all():
        raise CageError(f"{name}: contains NaN or infinity")
    if finite and not (np.abs(a) <= TIME_LIMIT).all():
        bad = a[np.argwhere(~(np.abs(a) <= TIME_LIMIT))[0][0]]
        raise CageError(f"{name}: point {bad.tolist()} is outside +-{TIME_LIMIT:g} "
                        f"(metres, or seconds and rows)")
    return a
