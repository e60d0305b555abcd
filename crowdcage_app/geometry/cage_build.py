"""Region + points -> cage (section 4.1): selection, even boundary with a margin, CDT, MVC.

Every cage of the editor -- from a lasso, a cut, a merge, an append, a crop or a
conversion -- comes out of one function, :func:`make_cage`: given the enclosed points
(and optionally a region the cage should cover), it

1. :func:`cage_boundary`: takes a concave hull of the points (shapely), clipped to
   ``within`` when given, offsets it outward by the margin (or a smaller clearance),
   joins it with ``region``, rounds the corners of the outline, and resamples its
   exterior to ``max_vertices`` vertices evenly spaced by arc length.  Even spacing
   matters: a hull simplified to a few long edges cannot bend with the crowd inside.
   The chords of the resampled polygon cut corners, so the offset is grown until
   every point is at least the clearance inside.
2. :func:`triangulate`: a constrained Delaunay quality mesh of the interior
   (``triangle``) whose boundary is exactly the cage boundary.
3. Mean value coordinates (:mod:`.mvc`) and padding weights (:mod:`.padding`).

:func:`build_cage` is the lasso tool: :func:`select_points`, minus the points other
cages hold (:func:`free_points`), then :func:`make_cage`.

Degenerate selections are fine: one point, two points or collinear points have a hull
that is a point or a segment, and its offset (``margin > 0`` always) is a disc or a
stadium, a perfectly good cage.  Only the input itself can be refused.

Spaces and scale
----------------
A spatial cage lives in metres.  A temporal cage lives in (reference time, track row)
where one second and one row are different units, so the boundary, the mesh and the
MVC are built on ``locations / scale`` with ``scale = (s_time, s_row)`` and multiplied
back: MVC have linear precision, so ``mvc @ boundary`` still reproduces the unscaled
points, and ``margin`` is measured in scaled units.  The defaults
(:data:`SPACE_DEFAULTS`) give temporal cages ``scale = (1 s, 1 row)`` and ``margin =
0.5``: half a row keeps the boundary between the selected tracks and their unselected
neighbours one row away, and half a second is a few frames of slack at either end.
``padding_depth`` is an arc length along the paths in the space's own units (metres or
seconds), unaffected by ``scale``.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
import triangle

from ..scene.limits import MARGIN, MAX_VERTICES, TIME_LIMIT
from ..scene.model import Cage, SceneError
from .mvc import mean_value_coordinates
from .padding import run_depths, run_padding

DEFAULT_MARGIN = 1.0
DEFAULT_MAX_VERTICES = 40
# shapely's ratio: 0 is the most concave hull, 1 the convex hull.
DEFAULT_CONCAVITY = 0.3
TEMPORAL_MARGIN = 0.5
DEFAULT_SCALE = (1.0, 1.0)
#: What a spatial cage's drags do with interactions at its boundary: ``keep`` them
#: (the paper's relative constraints pin the inside side), ``relax`` them (the drag
#: ignores them; they stay in the scene), or ``carry`` the outside partner's
#: interacting frames into the cage when it is made, so that groups move together.
BOUNDARY_INTERACTIONS = Cage.BOUNDARY_INTERACTIONS

#: Build parameters a cage gets in each space when the caller names none.
SPACE_DEFAULTS: dict[str, dict[str, Any]] = {
    "spatial": {"margin": DEFAULT_MARGIN, "max_vertices": DEFAULT_MAX_VERTICES,
                "concavity": DEFAULT_CONCAVITY, "scale": list(DEFAULT_SCALE),
                "padding_depth": None, "boundary_interactions": BOUNDARY_INTERACTIONS[0]},
    "temporal": {"margin": TEMPORAL_MARGIN, "max_vertices": DEFAULT_MAX_VERTICES,
                 "concavity": DEFAULT_CONCAVITY, "scale": list(DEFAULT_SCALE),
                 "padding_depth": None},
}

# Points go to the hull one per grid cell of _CELL times the margin: above _THIN
# points a coarse cell, since the hull's Delaunay triangulation takes a second for
# 2 10^5 points; below, a fine one that only merges near-duplicates (GEOS fails on
# points 1e-158 apart).  The thinning error (at most 0.18 margin) is added to the
# clearance the boundary keeps.  Past 20,000 points the hull still costs about 5 us per
# representative (0.1-0.5 s for the biggest selections of a 600-character crowd).
_THIN = 20000
_CELL = 1.0 / 8.0
_FINE_CELL = 1e-6
_MAX_TRIES = 40
_STARTS = 8   # starting points tried along the outline, a fraction of an edge apart


class CageError(SceneError):
    """A cage cannot be built from this input; the message names the problem (one line)."""


def cage_params(space: str, base: dict[str, Any] | None = None, **overrides: Any
                ) -> dict[str, Any]:
    """The complete, checked build parameters of a cage, as stored in ``Cage.params``.

    Parameters
    ----------
    space : {"spatial", "temporal"}
        Picks the defaults (:data:`SPACE_DEFAULTS`).
    base : dict, optional
        Parameters to start from, for example those of the cage an operation replaces;
        unknown keys are ignored.
    **overrides
        ``margin``, ``max_vertices``, ``concavity``, ``scale`` (``(s_time, s_row)``)
        and ``padding_depth``; for spatial cages also ``boundary_interactions``
        (:data:`BOUNDARY_INTERACTIONS`).  A value of None keeps the base or default.

    Returns
    -------
    dict
        JSON data: ``margin`` float, ``max_vertices`` int, ``concavity`` float,
        ``scale`` list of two floats, ``padding_depth`` float or None; spatial cages
        also ``boundary_interactions`` str.
    """
    if space not in Cage.SPACES:
        raise CageError(f"space: {space!r} is not one of {Cage.SPACES}")
    defaults = SPACE_DEFAULTS[space]
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise CageError(f"unknown cage parameter {unknown[0]!r} "
                        f"(known: {', '.join(defaults)})")
    params = dict(defaults)
    for source in (base or {}, overrides):
        params.update({k: v for k, v in source.items() if k in defaults and v is not None})
    _check_shape_params(params["margin"], params["max_vertices"], params["concavity"])
    scale = np.asarray(params["scale"], dtype=np.float64).ravel()
    if scale.shape != (2,) or not (np.isfinite(scale).all() and (scale > 0).all()):
        raise CageError(f"scale: must be two positive numbers (s_time, s_row), "
                        f"got {params['scale']!r}")
    depth = params["padding_depth"]
    if depth is not None and not (np.isfinite(depth) and depth >= 0):
        raise CageError(f"padding_depth: must be a distance >= 0, got {depth!r}")
    checked = {"margin": float(params["margin"]), "max_vertices": int(params["max_vertices"]),
               "concavity": float(params["concavity"]), "scale": [float(s) for s in scale],
               "padding_depth": None if depth is None else float(depth)}
    if "boundary_interactions" in defaults:
        mode = params["boundary_interactions"]
        if mode not in BOUNDARY_INTERACTIONS:
            raise CageError(f"boundary_interactions: {mode!r} is not one of "
                            f"{', '.join(BOUNDARY_INTERACTIONS)}")
        checked["boundary_interactions"] = mode
    return checked


def select_points(lasso: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Indices of the points inside a freehand lasso.

    Parameters
    ----------
    lasso : (q, 2) float64
        The freehand polyline, closed implicitly from its last point to its first.  A
        self-intersecting lasso is repaired: the region it winds around (every lobe of
        a figure eight, the inside of a loop drawn twice) is used.
    points : (P, 2) float64
        Candidate points, for example ``Scene.points``.

    Returns
    -------
    (k,) int64
        Ascending indices of the points inside or on the lasso.
    """
    region = lasso_region(lasso)
    points = _xy(points, "points", finite=False)
    shapely.prepare(region)
    inside = shapely.intersects_xy(region, points[:, 0], points[:, 1])
    return np.flatnonzero(inside).astype(np.int64)


def point_owners(cages: Sequence[Cage], n_points: int) -> np.ndarray:
    """Which cage holds each path point.

    Parameters
    ----------
    cages : sequence of Cage
        Spatial and temporal alike: a point belongs to at most one cage of a scene.
    n_points : int
        P, the number of path points.

    Returns
    -------
    (P,) int64
        Position in ``cages`` of the cage holding each point, -1 for a free point.

    Raises
    ------
    CageError
        A point is in two cages (the invariant of the edit session is broken).
    """
    owner = np.full(n_points, -1, dtype=np.int64)
    for k, cage in enumerate(cages):
        index = np.asarray(cage.point_indices, dtype=np.int64)
        if len(index) and (index.min() < 0 or index.max() >= n_points):
            raise CageError(f"cage {cage.id!r}: point_indices out of range of {n_points} points")
        clash = index[owner[index] >= 0]
        if len(clash):
            other = cages[int(owner[clash[0]])].id
            raise CageError(f"point {int(clash[0])} belongs to both cage {other!r} and "
                            f"cage {cage.id!r}")
        owner[index] = k
    return owner


def free_points(index: np.ndarray, taken: Any, n_points: int, *,
                exclude: str | None = None) -> np.ndarray:
    """The points of ``index`` that no other cage holds.

    Parameters
    ----------
    index : (k,) int64
        Candidate points, ascending, k >= 1 (for example a lasso's selection).
    taken : None, (P,) bool, (t,) int64 or sequence of Cage
        Points already in other cages: a mask, their indices, or the cages themselves
        (then the refusal names them).  None: nothing is taken.
    n_points : int
        P.
    exclude : str, optional
        Id of a cage in ``taken`` whose points do not count (the cage being grown).

    Returns
    -------
    (f,) int64
        ``index`` without the taken points, f >= 1.

    Raises
    ------
    CageError
        Every candidate is taken: "every point inside the lasso already belongs to
        cage 'c1'".
    """
    index = np.asarray(index, dtype=np.int64)
    if taken is None:
        return index
    if isinstance(taken, Sequence) and len(taken) and isinstance(taken[0], Cage):
        cages = [c for c in taken if c.id != exclude]
        owner = point_owners(cages, n_points)[index]
        free = index[owner < 0]
        names = [repr(cages[k].id) for k in np.unique(owner[owner >= 0])]
        who = (f"cage {names[0]}" if len(names) == 1 else f"cages {', '.join(names)}")
    else:
        mask = np.asarray(taken)
        if mask.dtype != bool:
            picked = mask.astype(np.int64).ravel() if mask.size else np.zeros(0, np.int64)
            if len(picked) and (picked.min() < 0 or picked.max() >= n_points):
                raise CageError(f"taken: indices must be rows of the {n_points} points")
            mask = np.zeros(n_points, dtype=bool)
            mask[picked] = True
        elif mask.shape != (n_points,):
            raise CageError(f"taken: expected a mask of {n_points} points, got shape "
                            f"{mask.shape}")
        free = index[~mask[index]]
        who = "another cage"
    if len(free) == 0:
        raise CageError(f"lasso: every point inside the lasso already belongs to {who}")
    return free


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
        only).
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
    reps, slack = _thin(points, (_CELL if len(points) > _THIN else _FINE_CELL) * margin)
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


def make_cage(cage_id: str, space: str, locations: np.ndarray, point_indices: np.ndarray, *,
              offsets: np.ndarray | None = None, rows: np.ndarray | None = None,
              region: shapely.Geometry | np.ndarray | None = None,
              within: shapely.Geometry | np.ndarray | None = None,
              clearance: float | None = None, **params: Any) -> Cage:
    """A cage enclosing given points (and a region), with its coordinates and padding.

    The one path from points to a cage: every operation of :mod:`.cage_ops` ends here.

    Parameters
    ----------
    cage_id : str
    space : {"spatial", "temporal"}
    locations : (P, 2) float64
        Every path point's location in the cage's space: ``Scene.points``, or for a
        temporal cage ``(time, rows[character])`` (:func:`.tracks.track_locations`).
    point_indices : (k,) int64
        The points to enclose, ascending rows of ``locations``, k >= 1.
    offsets : (N + 1,) int64, optional
        CSR offsets of the characters; needed for padding and for temporal cages.
        Without them every padding weight is 1 (no blend).
    rows : (N,) float64, optional
        Temporal cages only, required: the track row of each character in
        ``locations``, kept as ``Cage.rows``.
    region, within : shapely geometry or (r, 2) float64, optional
        In the unscaled units of ``locations``; see :func:`cage_boundary`.
    clearance : float, optional
        See :func:`cage_boundary` (scaled units).
    **params
        ``margin``, ``max_vertices``, ``concavity``, ``scale``, ``padding_depth``
        (:func:`cage_params`; defaults per space).

    Returns
    -------
    Cage
        ``boundary (m, 2)``, ``vertices``/``triangles`` of its CDT, ``mvc (k, m)`` with
        ``mvc @ boundary == locations[point_indices]``, ``padding (k,)`` in [0, 1],
        ``params`` as :func:`cage_params` returns them.
    """
    params = cage_params(space, **params)
    if offsets is None and (space == "temporal" or params["padding_depth"] is not None):
        need = "a temporal cage" if space == "temporal" else "padding"
        raise CageError(f"offsets: needed for {need}")
    locations = _xy(locations, "locations")
    index = _point_indices(point_indices, len(locations))
    if offsets is not None:
        offsets = _offsets(offsets, len(locations))
    if space == "temporal":
        rows = np.array(rows if rows is not None else [], dtype=np.float64)
        if rows.shape != (len(offsets) - 1,) or not np.isfinite(rows).all():
            raise CageError(f"rows: a temporal cage needs one finite row per character "
                            f"({len(offsets) - 1}), got shape {rows.shape}")
    else:
        rows = np.zeros(0, dtype=np.float64)
    scale = np.array(params["scale"])
    inner = locations[index] / scale
    boundary = cage_boundary(inner, params["margin"], params["max_vertices"], params["concavity"],
                             region=_scaled(_geometry(region, "region"), scale),
                             within=_scaled(_geometry(within, "within"), scale),
                             clearance=clearance)
    vertices, triangles = triangulate(boundary)
    mvc = mean_value_coordinates(inner, boundary)
    if offsets is None:
        padding, depths = np.ones(len(index)), np.zeros(0)
    else:
        depths = run_depths(locations, offsets, index, params["padding_depth"])
        padding = run_padding(locations[index], offsets, index, depths)
    # The same product for both keeps vertices[:m] == boundary bit for bit.
    return Cage(id=cage_id, space=space, boundary=boundary * scale, vertices=vertices * scale,
                triangles=triangles, point_indices=index, mvc=mvc, padding=padding, rows=rows,
                params=params, rest=locations[index], padding_depths=depths)


def build_cage(cage_id: str, space: str, lasso: np.ndarray, points: np.ndarray, *,
               margin: float | None = None, max_vertices: int | None = None,
               concavity: float | None = None, offsets: np.ndarray | None = None,
               padding_depth: float | None = None,
               scale: tuple[float, float] | None = None, taken: Any = None,
               boundary_interactions: str | None = None) -> Cage:
    """A cage around the free points a lasso selects, with its coordinates and padding.

    Parameters
    ----------
    cage_id : str
    space : {"spatial", "temporal"}
        For "temporal", ``points`` are ``(reference time, track row)`` with one row per
        character, and ``offsets`` is required (the cage keeps each character's row).
    lasso : (q, 2) float64
        See :func:`select_points`.
    points : (P, 2) float64
        All path points (spatial) or time-track points (temporal) of the scene.
    margin, max_vertices, concavity, scale
        See :func:`cage_boundary` and the module docstring; None: the space's default
        (:data:`SPACE_DEFAULTS`).
    offsets : (N + 1,) int64, optional
        CSR offsets of the characters in ``points``.  Without them every padding weight
        is 1 (no blend).
    padding_depth : float, optional
        Padding depth L of section 4.2 (:func:`.padding.padding_weights`); default half
        of each path's arc length.  Needs ``offsets``.
    taken : None, (P,) bool, (t,) int64 or sequence of Cage
        Points already in other cages, which the lasso never takes (:func:`free_points`).
    boundary_interactions : str, optional
        Spatial cages only (:data:`BOUNDARY_INTERACTIONS`); default ``keep``.

    Returns
    -------
    Cage
        ``point_indices`` ascending, ``mvc (k, m)``, ``padding (k,)``, ``params`` with
        the build parameters.
    """
    if space not in Cage.SPACES:
        raise CageError(f"space: {space!r} is not one of {Cage.SPACES}")
    if offsets is None and (space == "temporal" or padding_depth is not None):
        need = "a temporal cage" if space == "temporal" else "padding"
        raise CageError(f"offsets: needed for {need}")
    points = _xy(points, "points")
    index = select_points(lasso, points)
    if len(index) == 0:
        raise CageError("lasso: encloses no path point")
    index = free_points(index, taken, len(points))
    rows = None
    if space == "temporal":
        offsets = _offsets(offsets, len(points))
        rows = points[offsets[:-1], 1]
    return make_cage(cage_id, space, points, index, offsets=offsets, rows=rows,
                     margin=margin, max_vertices=max_vertices, concavity=concavity,
                     scale=scale, padding_depth=padding_depth,
                     **({} if boundary_interactions is None
                        else {"boundary_interactions": boundary_interactions}))


def lasso_region(lasso: np.ndarray) -> shapely.Geometry:
    """The lasso's polygon, repaired if it crosses itself; CageError if it has no area.

    Parameters
    ----------
    lasso : (q, 2) float64

    Returns
    -------
    shapely Polygon or MultiPolygon
    """
    lasso = _xy(lasso, "lasso")
    # Repeated points (a mouse that did not move) do not count.
    distinct = len(np.unique(lasso, axis=0))
    if distinct < 3:
        raise CageError(f"lasso: needs at least 3 distinct points, got {distinct}")
    region = shapely.Polygon(lasso)
    crosses = not region.is_valid
    if crosses:
        # 'structure' keeps every area the lasso winds around (both lobes of an
        # eight), where 'linework' would alternate in and out.
        region = shapely.make_valid(region, method="structure", keep_collapsed=False)
    if region.area == 0:
        raise CageError("lasso: crosses itself and encloses no area" if crosses
                        else "lasso: encloses no area (its points are collinear)")
    return region


def cage_region(cage: Cage) -> shapely.Geometry:
    """The area a cage covers now: its current (edited) boundary, repaired if not simple."""
    polygon = shapely.Polygon(cage.current_boundary)
    return polygon if polygon.is_valid else shapely.make_valid(polygon)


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


def _scaled(geometry: shapely.Geometry | None, scale: np.ndarray) -> shapely.Geometry | None:
    return None if geometry is None else shapely.transform(geometry, lambda c: c / scale)


def _point_indices(index: np.ndarray, n_points: int) -> np.ndarray:
    index = np.asarray(index)
    if index.ndim != 1 or len(index) == 0:
        raise CageError("point_indices: a cage needs at least one point")
    if index.dtype.kind not in "iu" or index.min() < 0 or index.max() >= n_points or (
            np.diff(index) <= 0).any():
        raise CageError(f"point_indices: must be ascending rows of the {n_points} points")
    return index.astype(np.int64)


def _offsets(offsets: np.ndarray, n_points: int) -> np.ndarray:
    offsets = np.asarray(offsets)
    if (offsets.ndim != 1 or len(offsets) == 0 or offsets.dtype.kind not in "iu"
            or offsets[0] != 0 or offsets[-1] != n_points or (np.diff(offsets) < 0).any()):
        raise CageError(f"offsets: expected CSR offsets from 0 to the {n_points} points")
    return offsets.astype(np.int64)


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
