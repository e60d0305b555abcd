"""Cage operations (section 4.1, Figure 3): cut, merge, append, crop and conversion.

Every operation is a pure function: it reads cages and arrays, never changes them, and
returns new cages built by :func:`.cage_build.make_cage` (one path from a region and
its points to an evenly resampled boundary, a CDT, MVC and padding).  Bad input raises
:class:`CageError` with a one-line message and creates nothing.

Conventions
-----------
``locations (P, 2)``
    Every path point's location in the cage's space and frame: ``Scene.points`` for
    a spatial cage, ``track_locations(times, offsets, cage.rows)`` for a temporal one
    -- the rows it was built with, so a cage made before the tracks were re-sorted
    stays consistent.  Lassos and cutting lines are read in that frame too.  A
    temporal cage refuses locations on other rows.
``**params``
    ``margin``, ``max_vertices``, ``concavity``, ``scale``, ``padding_depth``
    (:func:`.cage_build.cage_params`).  By default a result keeps the parameters of
    the cage it replaces (the first one for a merge); :func:`convert` uses the target
    space's defaults instead, since margins and depths do not carry over between
    metres and seconds.
Edited cages
    A cage that has been dragged (``Cage.deformed``) is taken as it is now: its
    region is ``cage.current_boundary`` and its points are where the edits moved
    them (``locations``).  The results are new, undeformed cages whose rest shape is
    that current state.
Ownership
    A path point belongs to at most one cage.  Cut, merge and crop only regroup the
    points they are given; :func:`append` takes free points only (``taken``), and so
    does the lasso (:func:`.cage_build.build_cage`).

Cut semantics
-------------
The cutting line is a polyline in the cage's frame.  An end inside the cage is
extended straight along its end segment to the cage boundary, so a short stroke across
the middle cuts the whole cage; the line must not cross itself.  The cage polygon is
split by the line (shapely) and every piece is put on the side of the line it lies on:
the first new cage gets the left side (walking along the line as drawn), the second
the right.  Each of the cage's points goes to the piece that holds it, a point exactly
on the line to the left side.  Pieces without points are dropped.  A side whose pieces
with points are apart (a line across both arms of a U-shaped cage) is joined across
the gap by its convex hull minus the other side; when the other side still separates
them the cut is refused.  Each side's region becomes a cage whose boundary follows the
region and bulges out only where a point is nearer to the cut than
:data:`CUT_CLEARANCE` times the margin, so the two regions may overlap in a narrow band
along the cut (points belong by index, never by region).  The padding of each half
ramps to 0 at its last point before a path crosses into the other half.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
import shapely.ops

from ..scene.model import Cage, Scene
from .cage_build import (_offsets, cage_params, cage_region, free_points, make_cage,
                         select_points)
from .cage_outline import CageError, _xy, point_hull
from .tracks import space_locations

# Along a cut the halves keep their points this fraction of the margin inside: a full
# margin would make them overlap in a band two margins wide wherever paths cross it.
CUT_CLEARANCE = 0.25
# Geometric tolerance of the cut, relative to the size of the cage and line: how far
# an extended end reaches past the boundary and how wide the strips that tell the two
# sides of the line apart are.
_CUT_TOL = 1e-7


def cut(cage: Cage, polyline: np.ndarray, locations: np.ndarray, offsets: np.ndarray, *,
        new_ids: tuple[str, str], **params: Any) -> tuple[Cage, Cage]:
    """Cut a cage in two along a polyline (see "Cut semantics" in the module docstring).

    Parameters
    ----------
    cage : Cage
    polyline : (q, 2) float64
        The cutting line in the cage's frame, q >= 2 distinct points.
    locations : (P, 2) float64
        See the module docstring.
    offsets : (N + 1,) int64
    new_ids : (str, str)
        Ids of the left and the right half.
    **params
        Build parameters; default those of ``cage``.

    Returns
    -------
    (Cage, Cage)
        The left and right halves: their ``point_indices`` are disjoint and together
        those of ``cage``.
    """
    if len(new_ids) != 2 or new_ids[0] == new_ids[1]:
        raise CageError(f"cut: needs two different ids for the halves, got {new_ids!r}")
    locations, offsets = _frame(cage, locations, offsets)
    params = cage_params(cage.space, base=cage.params, **params)
    region = cage_region(cage)
    line = _cutting_line(polyline, region)
    pieces = shapely.get_parts(shapely.ops.split(region, line))
    pieces = pieces[shapely.area(pieces) > 0]
    if len(pieces) < 2:
        raise CageError(f"cut: the line does not cross cage {cage.id!r}")
    left = _left_of(line, pieces)
    piece_of = _piece_of(pieces, left, locations[cage.point_indices])
    on_left = left[piece_of]
    if on_left.all() or not on_left.any():
        raise CageError(f"cut: every point of cage {cage.id!r} lies on one side of the line")
    sides = [shapely.union_all(pieces[np.unique(piece_of[mine])])
             for mine in (on_left, ~on_left)]
    tol = _CUT_TOL * _size(region, line)
    halves = []
    for k, (cage_id, mine) in enumerate(zip(new_ids, (on_left, ~on_left))):
        area = _connected(sides[k], sides[1 - k], tol)
        if area is None:
            raise CageError(f"cut: the line divides cage {cage.id!r} into more than two parts "
                            f"that hold points; cut one part at a time")
        halves.append(make_cage(cage_id, cage.space, locations, cage.point_indices[mine],
                                offsets=offsets, rows=_rows(cage), region=area,
                                clearance=CUT_CLEARANCE * params["margin"], **params))
    return halves[0], halves[1]


def merge(a: Cage, b: Cage, locations: np.ndarray, offsets: np.ndarray, *, new_id: str,
          **params: Any) -> Cage:
    """One cage holding the points of two.

    The region is the union of the two cage polygons when they overlap or touch, else
    a hull around both point sets with the margin (as a lasso around both would give).

    Parameters
    ----------
    a, b : Cage
        Two different cages of the same space (and for temporal cages the same rows).
    locations : (P, 2) float64
        See the module docstring.
    offsets : (N + 1,) int64
    new_id : str
    **params
        Build parameters; default those of ``a``.

    Returns
    -------
    Cage
        ``point_indices`` the union of both.
    """
    if a is b or a.id == b.id:
        raise CageError(f"merge: cannot merge cage {a.id!r} with itself")
    if a.space != b.space:
        raise CageError(f"merge: cage {a.id!r} is {a.space} and cage {b.id!r} is {b.space}; "
                        f"convert one of them first")
    if a.space == "temporal" and not np.array_equal(a.rows, b.rows):
        raise CageError(f"merge: temporal cages {a.id!r} and {b.id!r} were made with "
                        f"different track orders")
    locations, offsets = _frame(a, locations, offsets)
    _frame(b, locations, offsets)   # b's points must be rows of the same locations
    index = np.union1d(a.point_indices, b.point_indices)
    return _join(new_id, a, cage_region(b), index, locations, offsets,
                 cage_params(a.space, base=a.params, **params))


def append(cage: Cage, lasso: np.ndarray, locations: np.ndarray, offsets: np.ndarray, *,
           taken: Any = None, **params: Any) -> Cage:
    """The cage grown by the free points inside a lasso.

    The region is the union of the old region and the margin hull around the new
    points; when the two do not touch, a hull around all points with the margin.

    Parameters
    ----------
    cage : Cage
    lasso : (q, 2) float64
        In the cage's frame (:func:`.cage_build.select_points`).
    locations : (P, 2) float64
        See the module docstring.
    offsets : (N + 1,) int64
    taken : None, (P,) bool, (t,) int64 or sequence of Cage
        Points held by other cages (:func:`.cage_build.free_points`); ``cage``'s own
        points do not count, so the scene's whole cage list may be passed.
    **params
        Build parameters; default those of ``cage``.

    Returns
    -------
    Cage
        Same id, the old points plus the new ones.
    """
    locations, offsets = _frame(cage, locations, offsets)
    chosen = select_points(lasso, locations)
    if len(chosen) == 0:
        raise CageError("append: the lasso encloses no path point")
    new = np.setdiff1d(chosen, cage.point_indices)
    if len(new) == 0:
        raise CageError(f"append: every point inside the lasso is already in cage {cage.id!r}")
    new = free_points(new, taken, len(locations), exclude=cage.id)
    params = cage_params(cage.space, base=cage.params, **params)
    scale = np.array(params["scale"])
    # The margin hull around the new points, built in scaled units like every cage.
    hull, _, slack = point_hull(locations[new] / scale, params["margin"], params["concavity"])
    around = shapely.transform(shapely.buffer(hull, params["margin"] + slack),
                               lambda c: c * scale)
    return _join(cage.id, cage, around, np.union1d(cage.point_indices, new), locations,
                 offsets, params)


def crop(cage: Cage, lasso: np.ndarray, locations: np.ndarray, offsets: np.ndarray,
         **params: Any) -> Cage:
    """The cage reduced to its points inside a lasso.

    The region is the margin hull of the kept points, its hull clipped to the old
    region first, so it does not bridge a gap the old cage went around.

    Parameters
    ----------
    cage : Cage
    lasso : (q, 2) float64
        In the cage's frame.
    locations : (P, 2) float64
        See the module docstring.
    offsets : (N + 1,) int64
    **params
        Build parameters; default those of ``cage``.

    Returns
    -------
    Cage
        Same id, the kept points.
    """
    locations, offsets = _frame(cage, locations, offsets)
    keep = cage.point_indices[select_points(lasso, locations[cage.point_indices])]
    if len(keep) == 0:
        raise CageError(f"crop: the lasso keeps no point of cage {cage.id!r}")
    return make_cage(cage.id, cage.space, locations, keep, offsets=offsets, rows=_rows(cage),
                     within=cage_region(cage),
                     **cage_params(cage.space, base=cage.params, **params))


def convert(cage: Cage, scene: Scene, *, new_id: str, **params: Any) -> Cage:
    """A temporal cage enclosing the same path points as a spatial one, or back (Figure 3).

    Parameters
    ----------
    cage : Cage
        A cage of ``scene``.
    scene : Scene
        Read only; a new temporal cage takes the current ``scene.track_rows``.
    new_id : str
    **params
        Build parameters; default the target space's (not ``cage``'s: margins and
        depths do not carry over between metres and seconds).

    Returns
    -------
    Cage
        In the other space, the same ``point_indices``, a margin hull around them.
    """
    if cage.space not in Cage.SPACES:
        raise CageError(f"convert: cage {cage.id!r} has unknown space {cage.space!r}")
    target = "temporal" if cage.space == "spatial" else "spatial"
    locations = space_locations(scene, target)
    rows = scene.track_rows.astype(np.float64) if target == "temporal" else None
    return make_cage(new_id, target, locations, cage.point_indices, offsets=scene.offsets,
                     rows=rows, **cage_params(target, **params))


def _join(cage_id: str, base: Cage, other: shapely.Geometry, index: np.ndarray,
          locations: np.ndarray, offsets: np.ndarray, params: dict[str, Any]) -> Cage:
    """A cage over ``base``'s region and ``other`` if they meet, else a hull of ``index``."""
    mine = cage_region(base)
    region = shapely.union(mine, other) if shapely.intersects(mine, other) else None
    return make_cage(cage_id, base.space, locations, index, offsets=offsets, rows=_rows(base),
                     region=region, **params)


def _frame(cage: Cage, locations: np.ndarray, offsets: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Checked ``locations (P, 2)`` and ``offsets (N + 1,)`` in the frame of ``cage``."""
    locations = _xy(locations, "locations")
    offsets = _offsets(offsets, len(locations))
    if cage.space not in Cage.SPACES:
        raise CageError(f"cage {cage.id!r} has unknown space {cage.space!r}")
    index = np.asarray(cage.point_indices)
    if len(index) == 0 or index.min() < 0 or index.max() >= len(locations):
        raise CageError(f"cage {cage.id!r}: point_indices are not rows of the "
                        f"{len(locations)} points")
    if cage.space == "temporal":
        n = len(offsets) - 1
        has = np.diff(offsets) > 0
        if len(cage.rows) != n or not np.array_equal(
                locations[offsets[:-1][has], 1], np.asarray(cage.rows)[has]):
            raise CageError(f"locations: not on the track rows cage {cage.id!r} was made with; "
                            f"pass track_locations(times, offsets, cage.rows)")
    return locations, offsets


def _rows(cage: Cage) -> np.ndarray | None:
    return cage.rows if cage.space == "temporal" else None


def _size(*geometries: shapely.Geometry) -> float:
    """Diagonal of the bounding box of ``geometries``."""
    bounds = np.array([shapely.bounds(g) for g in geometries])
    lo, hi = bounds[:, :2].min(axis=0), bounds[:, 2:].max(axis=0)
    return float(np.hypot(*(hi - lo)))


def _cutting_line(polyline: np.ndarray, region: shapely.Geometry) -> shapely.LineString:
    """The polyline with repeated points dropped and ends inside ``region`` extended.

    An end inside is extended along its end segment to just past the first boundary
    crossing; an end on the boundary is nudged just past it.
    """
    line = np.asarray(polyline, dtype=np.float64)
    if line.ndim != 2 or line.shape[1] != 2:
        raise CageError(f"cut: the cutting line must have shape (q, 2), got {line.shape}")
    if not np.isfinite(line).all():
        raise CageError("cut: the cutting line contains NaN or infinity")
    line = line[np.r_[True, (np.diff(line, axis=0) != 0).any(axis=1)]]
    if len(line) < 2:
        raise CageError("cut: the cutting line needs at least 2 distinct points")
    size = _size(region, shapely.LineString(line))
    tol = _CUT_TOL * size
    for end, before in ((0, 1), (-1, -2)):
        tip = line[end]
        if not shapely.intersects_xy(region, *tip):
            continue
        direction = (tip - line[before]) / np.hypot(*(tip - line[before]))
        if shapely.contains_xy(region, *(tip + tol * direction)):
            ray = shapely.LineString([tip, tip + 2 * size * direction])
            hits = shapely.get_coordinates(shapely.intersection(ray, shapely.boundary(region)))
            reach = (hits - tip) @ direction
            tip = tip + (reach[reach > tol].min() + tol) * direction
        else:
            tip = tip + tol * direction
        line = np.concatenate([[tip], line[1:]]) if end == 0 else np.concatenate([line[:-1], [tip]])
    result = shapely.LineString(line)
    if not result.is_simple:
        raise CageError("cut: the cutting line (its ends extended to the cage boundary) "
                        "crosses itself")
    return result


def _left_of(line: shapely.LineString, pieces: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: which pieces lie left of ``line`` (more area in its left strip)."""
    width = _CUT_TOL * _size(line, *pieces)
    left = shapely.buffer(line, width, single_sided=True)
    right = shapely.buffer(line, -width, single_sided=True)
    return (shapely.area(shapely.intersection(pieces, left))
            > shapely.area(shapely.intersection(pieces, right)))


def _connected(side: shapely.Geometry, other: shapely.Geometry, tol: float
               ) -> shapely.Geometry | None:
    """``side`` as one area: its parts joined across the gaps between them, or None.

    A line that weaves through a concave cage leaves one side in several parts; they
    are joined by their convex hull minus the other side (the gap is outside the old
    cage).  None when the other side still separates them.
    """
    if shapely.get_num_geometries(shapely.buffer(side, tol)) == 1:
        return side
    bridge = shapely.difference(shapely.convex_hull(side), shapely.buffer(other, tol))
    joined = shapely.union(side, bridge)
    return joined if shapely.get_num_geometries(shapely.buffer(joined, tol)) == 1 else None


def _piece_of(pieces: np.ndarray, left: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(k,)`` int64: the piece holding each point, left pieces first for points on a cut.

    A point in no piece (rounding along the cut) goes to the nearest one.
    """
    owner = np.full(len(points), -1, dtype=np.int64)
    for p in np.argsort(~left, kind="stable"):
        todo = np.flatnonzero(owner < 0)
        if len(todo) == 0:
            break
        shapely.prepare(pieces[p])
        owner[todo[shapely.intersects_xy(pieces[p], points[todo, 0], points[todo, 1])]] = p
    stray = np.flatnonzero(owner < 0)
    if len(stray):
        gaps = shapely.distance(pieces[None, :], shapely.points(points[stray])[:, None])
        owner[stray] = gaps.argmin(axis=1)
    return owner
