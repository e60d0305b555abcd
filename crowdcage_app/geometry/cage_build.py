"""Region + points -> cage (section 4.1): selection, even boundary with a margin, CDT, MVC.

Every cage of the editor -- from a lasso, a cut, a merge, an append, a crop or a
conversion -- comes out of one function, :func:`make_cage`: given the enclosed points
(and optionally a region the cage should cover), it

1. :func:`~.cage_outline.cage_boundary`: an even boundary around the points, with a
   margin (:mod:`.cage_outline`);
2. :func:`~.cage_outline.triangulate`: a quality mesh of its interior;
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

from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely

from ..scene.model import Cage
from .cage_outline import (DEFAULT_CONCAVITY, DEFAULT_MARGIN, DEFAULT_MAX_VERTICES, CageError,
                           _check_shape_params, _geometry, _xy, cage_boundary, triangulate)
from .mvc import mean_value_coordinates
from .padding import run_depths, run_padding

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
