"""Obstacle polygons from the user and from files, checked, moved, added and removed.

An obstacle is one open ring (:class:`.model.Obstacles`): at least 3 distinct vertices,
simple, with a positive area, inside the coordinate range.  :func:`check_polygon` is the
one place that rule lives; everything that makes an obstacle passes through it, so a
bow-tie or a NaN is refused in one line naming the polygon instead of breaking the
collision solver later.  :func:`walkable_obstacles` turns a walkable area (JuPedSim's
geometry, or an area read from a file) into obstacles: its holes, and walls along its
outline so that collision avoidance keeps characters inside.

:func:`read_obstacles` reads WKT (``.wkt``, ``.txt``) and GeoJSON (``.geojson``,
``.json``); its docstring gives the rules that tell a walkable area from obstacles.
The editing functions return new :class:`.model.Obstacles` values and never change
their input, so that an undo step can keep the value before.
"""

from __future__ import annotations

import json
import operator
import re
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from .limits import COORDINATE_LIMIT, InputError, check_coordinates, json_loads
from .model import Obstacles

#: Vertices an obstacle polygon may have (the closing repeat not counted).
MAX_POLYGON_VERTICES = 10_000
#: Bytes an obstacle file may hold.
MAX_FILE_BYTES = 50_000_000
#: Thickness of the walls along a walkable area's outline, metres.
WALL = 0.2
#: An area at most this fraction of the polygon's squared extent is zero: it is what
#: rounding leaves of vertices on one line.
ZERO_AREA = 1e-12
#: File suffixes (lower case) read as WKT and as GeoJSON.
WKT_SUFFIXES = (".wkt", ".txt")
GEOJSON_SUFFIXES = (".geojson", ".json")
#: Values of a GeoJSON feature's ``"kind"`` property (None: the property is absent).
KINDS = (None, "walkable", "obstacle")


def check_polygon(points: Any, what: str = "polygon") -> np.ndarray:
    """The vertices of an obstacle polygon, checked and open.

    Parameters
    ----------
    points : (q, 2) array_like
        ``[x, y]`` vertices in metres, open or closed (the first vertex repeated at
        the end), in either orientation.
    what : str
        Names the polygon in the messages.

    Returns
    -------
    (q', 2) float64
        A new array: the vertices with every vertex equal to the one before it dropped
        (the closing repeat among them), in the given order.

    Raises
    ------
    InputError
        One line naming ``what``: not a (q, 2) array of numbers; a value not finite or
        outside +-:data:`.limits.COORDINATE_LIMIT`; fewer than 3 or more than
        :data:`MAX_POLYGON_VERTICES` distinct vertices; edges that cross or touch; a
        zero area.
    """
    array = _numbers(points, what)
    if array.ndim != 2 or array.shape[1] != 2:
        raise InputError(f"{what}: shape {array.shape}; an obstacle is a (q, 2) array of "
                         f"[x, y] vertices")
    check_coordinates(what, array)
    # A vertex equal to the next one (cyclically, so the closing repeat too) adds no
    # edge, only a zero-length one that has no normal.
    keep = (array != np.roll(array, -1, axis=0)).any(axis=1)
    ring = array[keep] if keep.any() else array[:1]
    if len(ring) < 3:
        raise InputError(f"{what}: {len(ring)} distinct vertices; an obstacle needs at least 3")
    if len(ring) > MAX_POLYGON_VERTICES:
        raise InputError(f"{what}: {len(ring):,} vertices; an obstacle may have at most "
                         f"{MAX_POLYGON_VERTICES:,}")
    polygon = shapely.Polygon(ring)
    extent = float(np.ptp(ring, axis=0).max())
    if not polygon.is_valid:
        # GEOS reports vertices on one line as a self-intersection; say what it is.
        if shapely.MultiPoint(ring).convex_hull.area <= ZERO_AREA * extent ** 2:
            raise InputError(f"{what}: all {len(ring)} vertices lie on one line; an obstacle "
                             f"needs a positive area")
        raise InputError(f"{what}: its edges cross ({shapely.is_valid_reason(polygon)}); an "
                         f"obstacle's edges may meet only at the vertices they share")
    if polygon.area <= ZERO_AREA * extent ** 2:
        raise InputError(f"{what}: area {polygon.area:g} m^2 is zero to rounding (at most "
                         f"{ZERO_AREA:g} of its extent squared); an obstacle needs a "
                         f"positive area")
    return ring


def walkable_obstacles(area: shapely.Polygon | shapely.MultiPolygon,
                       what: str = "walkable area") -> list[np.ndarray]:
    """The obstacles that keep characters inside a walkable area.

    Each hole is an obstacle; each edge of each outer ring gets a wall, a :data:`WALL`
    thick rectangle on its outer side.

    Parameters
    ----------
    area : shapely.Polygon or shapely.MultiPolygon
        Non-empty and valid, coordinates in metres.
    what : str
        Names the area in the messages; holes are ``f"{what} hole {k}"``.

    Returns
    -------
    list of (q, 2) float64
        The holes (checked by :func:`check_polygon`), then the walls, ``(4, 2)`` each:
        an edge's two ends and their copies moved :data:`WALL` outward.

    Raises
    ------
    InputError
        ``area`` is no polygon, empty, invalid, outside the coordinate range, or has a
        hole that is no obstacle.
    """
    if not isinstance(area, (shapely.Polygon, shapely.MultiPolygon)) or area.is_empty:
        kind = getattr(area, "geom_type", type(area).__name__)
        empty = "an empty " if isinstance(area, shapely.Geometry) and area.is_empty else "a "
        raise InputError(f"{what}: {empty}{kind}; a walkable area is a non-empty Polygon or "
                         f"MultiPolygon")
    check_coordinates(what, shapely.get_coordinates(area))
    if not area.is_valid:
        raise InputError(f"{what}: not a valid area ({shapely.is_valid_reason(area)}); a "
                         f"walkable area's rings must be simple, its holes inside its "
                         f"outline and apart")
    parts = list(shapely.get_parts(area))
    holes = [check_polygon(shapely.get_coordinates(hole), f"{what} hole {k}")
             for k, hole in enumerate(h for part in parts for h in part.interiors)]
    walls = []
    for part in parts:
        ring = shapely.get_coordinates(part.exterior)
        # A repeated vertex would make an edge of no length, which has no outward side.
        ring = ring[np.r_[True, (ring[1:] != ring[:-1]).any(axis=1)]]
        a, b = ring[:-1], ring[1:]
        edge = b - a
        # Outward is to the right of a counter-clockwise ring, to the left of a clockwise one.
        right = (np.stack([edge[:, 1], -edge[:, 0]], axis=1)
                 / np.hypot(edge[:, 0], edge[:, 1])[:, None])
        out = WALL * (right if part.exterior.is_ccw else -right)
        walls.extend(np.stack([a, b, b + out, a + out], axis=1))
    # Walls are rectangles by construction; only the WALL they add can leave the range.
    if walls:
        check_coordinates(f"{what} walls", np.array(walls))
    return holes + walls


def read_obstacles(path: str | Path) -> list[np.ndarray]:
    """The obstacle polygons of a WKT or GeoJSON file.

    The suffix picks the format: ``.wkt`` or ``.txt`` is one WKT ``POLYGON`` or
    ``MULTIPOLYGON``; ``.geojson`` or ``.json`` is a GeoJSON Polygon or MultiPolygon
    geometry, a Feature, or a FeatureCollection of them (features without a geometry
    are skipped).  Coordinates are metres; a third coordinate is ignored.

    Each geometry (the WKT, the bare GeoJSON geometry, or a feature's) is either a
    walkable area or obstacles:

    - a **walkable area** when its feature has the property ``"kind": "walkable"``, or,
      with no ``"kind"``, when any of its polygons has holes (an obstacle is one ring,
      so holes can only mean an area): its holes become obstacles and its outline
      walls (:func:`walkable_obstacles`);
    - **obstacles** otherwise (``"kind": "obstacle"``, or no ``"kind"`` and no holes):
      each polygon is an obstacle itself.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of (q, 2) float64
        In file order, each checked by :func:`check_polygon`; messages name the file,
        the feature, and the polygon within a geometry (``"obstacles.geojson feature 2
        polygon 0"``).

    Raises
    ------
    InputError
        One line naming the file: an unknown suffix; unreadable; more than
        :data:`MAX_FILE_BYTES`; not UTF-8; JSON that is broken or nested deeper than
        :data:`.limits.JSON_DEPTH`; WKT or GeoJSON that shapely cannot read; another
        geometry type; a ``"kind"`` not in :data:`KINDS`; an obstacle with holes; a
        polygon :func:`check_polygon` refuses.
    """
    label = str(path)
    suffix = Path(path).suffix.lower()
    if suffix not in WKT_SUFFIXES + GEOJSON_SUFFIXES:
        raise InputError(f"{label}: unknown obstacle file type {suffix!r}; one of "
                         f"{', '.join(WKT_SUFFIXES + GEOJSON_SUFFIXES)}")
    try:
        with open(path, "rb") as fh:
            # One byte past the limit tells a file at the limit from a bigger one,
            # without reading (or trusting the size of) the rest.
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read {label}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputError(f"{label}: more than {MAX_FILE_BYTES:,} bytes; an obstacle file may "
                         f"hold at most {MAX_FILE_BYTES:,}")
    try:
        text = raw.decode("utf-8-sig")      # GIS tools on Windows write a byte-order mark
    except UnicodeDecodeError as exc:
        raise InputError(f"{label}: not UTF-8 text (byte {exc.start:,} is "
                         f"{raw[exc.start]:#04x})") from None
    if suffix in WKT_SUFFIXES:
        return _wkt_obstacles(text, label)
    return _geojson_obstacles(text, label)


def moved_polygon(points: Any, translate: Any = (0.0, 0.0), rotate: float = 0.0,
                  about: Any = None, what: str = "polygon") -> np.ndarray:
    """An obstacle polygon rotated about a point, then translated.

    Parameters
    ----------
    points : (q, 2) array_like
        An obstacle polygon (checked by :func:`check_polygon`).
    translate : (2,) array_like
        Metres, within +-2 :data:`.limits.COORDINATE_LIMIT`.
    rotate : float
        Degrees, counter-clockwise; finite.
    about : (2,) array_like, optional
        The centre of the rotation; by default the polygon's centroid (of its area,
        not the mean of its vertices).
    what : str
        Names the polygon in the messages.

    Returns
    -------
    (q', 2) float64
        A new array, vertex for vertex the checked polygon's.

    Raises
    ------
    InputError
        A refused polygon, a bad ``translate``, ``rotate`` or ``about``, or a result
        outside the coordinate range.
    """
    polygon = check_polygon(points, what)
    shift = _pair(translate, "translate", 2 * COORDINATE_LIMIT)
    angle = _numbers(rotate, "rotate")
    if angle.ndim != 0 or not np.isfinite(angle):
        raise InputError(f"rotate: {rotate!r}; a rotation is one finite number of degrees")
    moved = polygon
    # Without a rotation the vertices are only shifted, so a pure translation is exact.
    if angle != 0:
        pivot = (np.array(shapely.Polygon(polygon).centroid.coords[0]) if about is None
                 else _pair(about, "about", COORDINATE_LIMIT))
        c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        moved = (polygon - pivot) @ np.array([[c, s], [-s, c]]) + pivot
    moved = moved + shift
    check_coordinates(what, moved)
    return moved


def with_polygon(obstacles: Obstacles, polygon: Any) -> Obstacles:
    """``obstacles`` and one more polygon, checked by :func:`check_polygon`, last.

    Raises
    ------
    InputError
        The polygon is refused.
    """
    n = len(obstacles)
    return _spliced(obstacles, n, n, [check_polygon(polygon)])


def without_polygon(obstacles: Obstacles, index: int) -> Obstacles:
    """``obstacles`` without polygon ``index``; the later ones move down one.

    Raises
    ------
    InputError
        ``index`` is not an integer in ``0..len(obstacles) - 1``.
    """
    o = _index(obstacles, index)
    return _spliced(obstacles, o, o + 1, [])


def replaced_polygon(obstacles: Obstacles, index: int, polygon: Any) -> Obstacles:
    """``obstacles`` with polygon ``index`` replaced by ``polygon`` (checked).

    Raises
    ------
    InputError
        ``index`` is not an integer in ``0..len(obstacles) - 1``, or the polygon is
        refused.
    """
    o = _index(obstacles, index)
    return _spliced(obstacles, o, o + 1, [check_polygon(polygon)])


def _numbers(value: Any, what: str) -> np.ndarray:
    """``value`` as float64, or one line saying it is not numbers."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):       # ragged lists, strings, None
        raise InputError(f"{what}: {type(value).__name__} is not an array of numbers") from None


def _pair(value: Any, what: str, limit: float) -> np.ndarray:
    """``value`` as a ``(2,)`` float64 within ``+-limit``."""
    pair = _numbers(value, what)
    if pair.shape != (2,):
        raise InputError(f"{what}: shape {pair.shape}; expected two numbers [x, y]")
    check_coordinates(what, pair, limit)
    return pair


def _index(obstacles: Obstacles, index: Any) -> int:
    """``index`` as the row of an existing polygon of ``obstacles``."""
    n = len(obstacles)
    allowed = f"0..{n - 1}" if n else "none: there are no obstacles"
    try:
        o = operator.index(index)
    except TypeError:
        raise InputError(f"obstacle index {index!r} is not an integer; allowed: "
                         f"{allowed}") from None
    if not 0 <= o < n:
        raise InputError(f"obstacle index {o} is out of range; allowed: {allowed}")
    return o


def _spliced(obstacles: Obstacles, start: int, stop: int,
             polygons: list[np.ndarray]) -> Obstacles:
    """New obstacles: those of ``obstacles`` with rows ``start:stop`` replaced by ``polygons``."""
    rows = [obstacles.polygon(o) for o in range(len(obstacles))]
    rows[start:stop] = polygons
    return Obstacles.from_polygons(rows)    # concatenates: nothing shares memory with the input


def _one_line(exc: Exception) -> str:
    """A shapely message in one printable line: it may quote the file's bytes."""
    return ascii(" ".join(str(exc).split()))[1:-1][:200]


def polygon_from_wkt(text: str, label: str) -> shapely.Polygon | shapely.MultiPolygon:
    """The POLYGON or MULTIPOLYGON of a WKT text; :class:`InputError` naming ``label``.

    Every WKT the program reads (obstacle files, JuPedSim geometries, scenario walkable
    areas, a scene's walkable metadata) comes through here.
    """
    # GEOS parses nested GEOMETRYCOLLECTIONs recursively, and a deep one crashes the
    # process; polygons nest a fixed depth, so only they may reach the parser.
    if not isinstance(text, str) or not re.match(r"\s*(MULTI)?POLYGON\b", text, re.IGNORECASE):
        start = re.match(r"\s*(\S{0,40})", str(text)).group(1)
        raise InputError(f"{label}: WKT starting {start!r}; expected one POLYGON or "
                         f"MULTIPOLYGON")
    try:
        return shapely.from_wkt(text)
    except shapely.errors.ShapelyError as exc:
        raise InputError(f"{label}: not valid WKT ({_one_line(exc)})") from None


def _wkt_obstacles(text: str, label: str) -> list[np.ndarray]:
    """The obstacles of a WKT file's text."""
    return _geometry_obstacles(polygon_from_wkt(text, label), label, None)


def _geojson_obstacles(text: str, label: str) -> list[np.ndarray]:
    """The obstacles of a GeoJSON file's text: a geometry, a Feature or a FeatureCollection."""
    try:
        data = json_loads(text, label)
    except json.JSONDecodeError as exc:
        raise InputError(f"{label}: not valid JSON ({exc.msg} at line {exc.lineno} column "
                         f"{exc.colno})") from None
    kind = data.get("type") if isinstance(data, dict) else None
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise InputError(f"{label}: the FeatureCollection's features are not a list")
        named = [(f"{label} feature {i}", feature) for i, feature in enumerate(features)]
    elif kind == "Feature":
        named = [(label, data)]
    else:
        return _geometry_obstacles(_geojson_geometry(data, label), label, None)
    polygons = []
    for where, feature in named:
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raise InputError(f"{where}: not a GeoJSON Feature object")
        if feature.get("geometry") is None:      # GeoJSON allows features without a place
            continue
        properties = feature.get("properties")
        role = properties.get("kind") if isinstance(properties, dict) else None
        if role not in KINDS:
            raise InputError(f'{where}: "kind" is {role!r}; it may be "walkable" or '
                             f'"obstacle", or left out')
        polygons += _geometry_obstacles(_geojson_geometry(feature["geometry"], where),
                                        where, role)
    return polygons


def _geojson_geometry(geometry: Any, where: str) -> shapely.Geometry:
    """A GeoJSON Polygon or MultiPolygon object as shapely reads it."""
    kind = geometry.get("type") if isinstance(geometry, dict) else None
    if kind not in ("Polygon", "MultiPolygon"):
        found = (f"GeoJSON type {kind!r}" if isinstance(geometry, dict)
                 else f"a JSON {type(geometry).__name__}")
        raise InputError(f"{where}: {found}, not a Polygon or MultiPolygon (or a Feature or "
                         f"FeatureCollection of them)")
    try:
        return shapely.from_geojson(json.dumps(geometry))
    except shapely.errors.ShapelyError as exc:
        raise InputError(f"{where}: not a valid GeoJSON {kind} ({_one_line(exc)})") from None


def _geometry_obstacles(geometry: shapely.Geometry, where: str,
                        role: str | None) -> list[np.ndarray]:
    """The obstacles of one geometry read from a file, by the rules of :func:`read_obstacles`."""
    parts = list(shapely.get_parts(geometry))
    holes = sum(len(part.interiors) for part in parts)
    if role == "walkable" or (role is None and holes):
        return walkable_obstacles(geometry, where)
    if holes:
        raise InputError(f'{where}: an obstacle with {holes} holes; an obstacle is one ring '
                         f'(a feature with "kind": "walkable" is an area whose holes are '
                         f'obstacles)')
    return [check_polygon(shapely.get_coordinates(part.exterior), f"{where} polygon {j}")
            for j, part in enumerate(parts)]
