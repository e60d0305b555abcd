"""Obstacle polygons are checked, read from WKT and GeoJSON, moved and edited; every
refusal is one line that names the polygon (or file) and the allowed range."""

import json

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from crowdcage_app.scene.limits import JSON_DEPTH, InputError
from crowdcage_app.scene.model import Obstacles
from crowdcage_app.scene.obstacle_io import (MAX_FILE_BYTES, MAX_POLYGON_VERTICES, WALL,
                                             check_polygon, moved_polygon, read_obstacles,
                                             replaced_polygon, walkable_obstacles,
                                             with_polygon, without_polygon)

SQUARE = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
TRIANGLE = [[5.0, 0.0], [6.0, 0.0], [5.0, 1.0]]
BOW_TIE = [[0, 0], [2, 2], [2, 0], [0, 2]]
ROOM = shapely.Polygon([(0, 0), (20, 0), (20, 6), (0, 6)],
                       holes=[[(9, 2), (11, 2), (11, 4), (9, 4)]])


def refused(call, *args, match, **kwargs) -> str:
    """The message of the InputError ``call`` raises, checked to be one line."""
    with pytest.raises(InputError, match=match) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def areas(polygons) -> np.ndarray:
    """The polygons' areas, smallest first."""
    return np.sort([shapely.Polygon(p).area for p in polygons])


def written(tmp_path, name, content) -> str:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


def geojson_polygon(*rings):
    return {"type": "Polygon", "coordinates": [[list(p) for p in r] + [list(r[0])]
                                               for r in rings]}


def feature(geometry, **properties):
    return {"type": "Feature", "geometry": geometry, "properties": properties or None}


# check_polygon ------------------------------------------------------------------------

def test_a_good_polygon_comes_back_as_a_new_float_array():
    given_points = np.array(SQUARE)
    polygon = check_polygon(given_points)
    assert polygon.dtype == np.float64 and polygon.shape == (4, 2)
    assert np.array_equal(polygon, SQUARE)
    assert not np.shares_memory(polygon, given_points)
    assert np.array_equal(check_polygon([[0, 0], [1, 0], [0, 1]]), [[0, 0], [1, 0], [0, 1]])


def test_a_closed_ring_is_opened_and_repeated_vertices_dropped():
    assert np.array_equal(check_polygon(SQUARE + [SQUARE[0]]), SQUARE)
    doubled = [SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[2], SQUARE[3], SQUARE[0]]
    assert np.array_equal(check_polygon(doubled), SQUARE)


def test_a_bow_tie_is_refused_naming_where_its_edges_cross():
    message = refused(check_polygon, BOW_TIE, "pillar", match="^pillar: its edges cross")
    assert "Self-intersection[1 1]" in message and "meet only at the vertices" in message


def test_a_ring_touching_itself_is_refused():
    touching = [[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]]
    refused(check_polygon, touching, match="edges cross")


@pytest.mark.parametrize("points, match", [
    ([[0, 0], [1, 1]], r"^polygon: 2 distinct vertices; an obstacle needs at least 3$"),
    ([[0, 0], [1, 1], [0, 0]], "2 distinct vertices; an obstacle needs at least 3"),
    ([[3, 3]] * 5, "1 distinct vertices; an obstacle needs at least 3"),
    ([], r"shape \(0,\); an obstacle is a \(q, 2\) array"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], r"shape \(3, 3\)"),
    ([[0, 0], [1], [0, 1]], "list is not an array of numbers"),
    ("square", "str is not an array of numbers"),
    ([[0, 0], [1, 0], [np.nan, 1]], r"value nan at \[2, 0\] is outside \+-1e\+06 m"),
    ([[0, 0], [1, 0], [0, np.inf]], r"value inf at \[2, 1\] is outside \+-1e\+06 m"),
    ([[0, 0], [2e6, 0], [0, 1]], r"value 2e\+06 at \[1, 0\] is outside \+-1e\+06 m"),
    ([[0, 0], [1, 0], [2, 0]], "all 3 vertices lie on one line; an obstacle needs a positive area"),
    ([[0, 0], [1, 0], [1, 1e-14]], r"area 5e-15 m\^2 is zero to rounding .*positive area"),
])
def test_a_bad_polygon_is_refused_in_one_line_naming_the_range(points, match):
    message = refused(check_polygon, points, match=match)
    assert message.startswith("polygon: ")


def test_a_polygon_of_too_many_vertices_is_refused():
    angles = np.linspace(0, 2 * np.pi, MAX_POLYGON_VERTICES + 1, endpoint=False)
    circle = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    assert len(check_polygon(circle[:-1])) == MAX_POLYGON_VERTICES
    refused(check_polygon, circle, "wall",
            match=r"^wall: 10,001 vertices; an obstacle may have at most 10,000$")


# walkable_obstacles -------------------------------------------------------------------

def test_a_walkable_areas_hole_is_an_obstacle_and_its_outline_walls():
    polygons = walkable_obstacles(ROOM)
    assert np.array_equal(polygons[0], [[9, 2], [11, 2], [11, 4], [9, 4]])
    walls = polygons[1:]
    assert len(walls) == 4 and all(w.shape == (4, 2) for w in walls)
    assert np.allclose(areas(walls), [6 * WALL, 6 * WALL, 20 * WALL, 20 * WALL])
    # Each wall lies outside along its edge: the outline's band, not the room.
    band = ROOM.exterior.buffer(WALL, cap_style="flat", join_style="mitre").difference(
        shapely.Polygon(ROOM.exterior))
    union = shapely.union_all([shapely.Polygon(w) for w in walls])
    assert union.intersection(shapely.Polygon(ROOM.exterior)).area == 0
    assert np.isclose(union.area, band.area - 4 * WALL ** 2)  # the corner squares stay open


def test_the_walls_lie_outside_whichever_way_the_outline_runs():
    clockwise = shapely.Polygon(ROOM.exterior.coords[::-1], holes=[ROOM.interiors[0]])
    assert not clockwise.exterior.is_ccw
    walls = shapely.union_all([shapely.Polygon(w) for w in walkable_obstacles(clockwise)[1:]])
    expected = shapely.union_all([shapely.Polygon(w) for w in walkable_obstacles(ROOM)[1:]])
    assert walls.symmetric_difference(expected).area < 1e-9


def test_every_part_of_a_walkable_multipolygon_has_its_holes_and_walls():
    second = shapely.Polygon([(30, 0), (33, 0), (33, 3)])
    polygons = walkable_obstacles(shapely.MultiPolygon([ROOM, second]))
    assert len(polygons) == 1 + 4 + 3
    assert np.isclose(shapely.Polygon(polygons[0]).area, 4.0)


@pytest.mark.parametrize("area, match", [
    (shapely.LineString([(0, 0), (1, 1)]), "^walkable area: a LineString; a walkable area is"),
    (shapely.Polygon(), "^walkable area: an empty Polygon"),
    (None, "^walkable area: a NoneType"),
    (shapely.Polygon(BOW_TIE), r"^walkable area: not a valid area \(Self-intersection"),
    (shapely.Polygon([(0, 0), (2e6, 0), (0, 1)]), r"outside \+-1e\+06 m"),
    (shapely.Polygon([(0, 0), (1e6, 0), (1e6, 1), (0, 1)]), r"^walkable area walls: .*outside"),
])
def test_an_area_that_is_not_walkable_is_refused_in_one_line(area, match):
    refused(walkable_obstacles, area, match=match)


# read_obstacles -----------------------------------------------------------------------

def test_a_wkt_polygon_is_one_obstacle(tmp_path):
    path = written(tmp_path, "pillar.wkt", "POLYGON ((0 0, 2 0, 2 2, 0 2, 0 0))\n")
    (polygon,) = read_obstacles(path)
    assert polygon.dtype == np.float64 and np.array_equal(polygon, SQUARE)


def test_a_wkt_multipolygon_is_one_obstacle_per_polygon(tmp_path):
    text = "MULTIPOLYGON (((0 0, 2 0, 2 2, 0 2, 0 0)), ((5 0, 6 0, 5 1, 5 0)))"
    polygons = read_obstacles(written(tmp_path, "obstacles.txt", text))
    assert np.allclose(areas(polygons), [0.5, 4.0])


def test_a_wkt_polygon_with_holes_is_a_walkable_area(tmp_path):
    polygons = read_obstacles(written(tmp_path, "room.WKT", ROOM.wkt))
    assert len(polygons) == 5
    assert all(np.array_equal(a, b) for a, b in zip(polygons, walkable_obstacles(ROOM)))


def test_a_geojson_geometry_feature_and_collection_read_alike(tmp_path):
    geometry = geojson_polygon(SQUARE)
    for content in (geometry, feature(geometry), feature(geometry, kind="obstacle"),
                    {"type": "FeatureCollection", "features": [feature(geometry)]}):
        (polygon,) = read_obstacles(written(tmp_path, "pillar.geojson", content))
        assert np.array_equal(polygon, SQUARE)


def test_a_feature_collection_holds_obstacles_and_walkable_areas(tmp_path):
    collection = {"type": "FeatureCollection", "features": [
        feature({"type": "MultiPolygon",
                 "coordinates": [geojson_polygon(SQUARE)["coordinates"],
                                 geojson_polygon(TRIANGLE)["coordinates"]]}, name="stalls"),
        feature(None, name="a note without a place"),
        feature(json.loads(shapely.to_geojson(ROOM))),
        feature(geojson_polygon([[0, 0], [3, 0], [3, 1], [0, 1]]), kind="walkable"),
    ]}
    polygons = read_obstacles(written(tmp_path, "site.json", collection))
    # Two stalls; the room's pillar and four walls; the marked area's four walls only.
    assert len(polygons) == 2 + 5 + 4
    assert np.allclose(areas(polygons[:2]), [0.5, 4.0])
    assert np.allclose(areas(polygons[2:3]), shapely.Polygon(ROOM.interiors[0]).area)
    assert np.allclose(areas(polygons[7:]), [WALL, WALL, 3 * WALL, 3 * WALL])


def test_a_third_coordinate_and_a_byte_order_mark_are_ignored(tmp_path):
    geometry = {"type": "Polygon", "coordinates": [[[x, y, 7.0] for x, y in SQUARE + SQUARE[:1]]]}
    path = written(tmp_path, "pillar.geojson", b"\xef\xbb\xbf" + json.dumps(geometry).encode())
    (polygon,) = read_obstacles(path)
    assert np.array_equal(polygon, SQUARE)


def deep_json(levels):
    return "[" * levels + "]" * levels


@pytest.mark.parametrize("name, content, match", [
    ("o.geojson", '{"type": "Polygon", "coordinates": [[[0, 0], [1,',
     r"o.geojson: not valid JSON \(Expecting value at line 1 column 49\)$"),
    ("o.geojson", deep_json(200), f"o.geojson: JSON nested {JSON_DEPTH + 1} deep; at most "
                                  f"{JSON_DEPTH} levels allowed"),
    ("o.geojson", {"type": "Polygon", "coordinates": "abc"},
     r"o.geojson: not a valid GeoJSON Polygon \(ParseException: "),
    ("o.geojson", {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1]]]},
     "o.geojson: not a valid GeoJSON Polygon .*closed linestring"),
    ("o.geojson", {"type": "LineString", "coordinates": [[0, 0], [1, 1]]},
     r"o.geojson: GeoJSON type 'LineString', not a Polygon or MultiPolygon \(or a Feature"),
    ("o.geojson", [1, 2], "o.geojson: a JSON list, not a Polygon or MultiPolygon"),
    ("o.geojson", {"type": "FeatureCollection", "features": {}},
     "o.geojson: the FeatureCollection's features are not a list"),
    ("o.geojson", {"type": "FeatureCollection", "features": [feature(geojson_polygon(SQUARE)), 3]},
     "o.geojson feature 1: not a GeoJSON Feature object"),
    ("o.geojson", feature(geojson_polygon(SQUARE), kind="walkabel"),
     "\"kind\" is 'walkabel'; it may be \"walkable\" or \"obstacle\", or left out"),
    ("o.geojson", feature(json.loads(shapely.to_geojson(ROOM)), kind="obstacle"),
     "o.geojson: an obstacle with 1 holes; an obstacle is one ring"),
    ("o.geojson", {"type": "FeatureCollection", "features": [
        feature(geojson_polygon(SQUARE)), feature(geojson_polygon(BOW_TIE))]},
     r"^.*o.geojson feature 1 polygon 0: its edges cross \(Self-intersection\[1 1\]\)"),
    ("o.wkt", "garbage, not WKT at all",
     "o.wkt: WKT starting 'garbage,'; expected one POLYGON or MULTIPOLYGON"),
    ("o.wkt", "", "o.wkt: WKT starting ''"),
    ("o.wkt", "POLYGON ((0 0, 1 0, 1 1, 0",
     r"o.wkt: not valid WKT \(ParseException: Expected number but encountered end of stream\)"),
    ("o.wkt", "POLYGON ((0 0, 1 0, 1 1, 0 0)) POLYGON ((5 5, 6 5, 6 6, 5 5))",
     "Unexpected text after end of geometry"),
    # GEOS parses these recursively and would crash the process; the reader never asks it.
    ("o.wkt", "GEOMETRYCOLLECTION(" * 200_000, "o.wkt: WKT starting 'GEOMETRYCOLLECTION"),
    ("o.wkt", "POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))", "o.wkt polygon 0: its edges cross"),
    ("o.wkt", "POLYGON ((0 0, 1 0, 1 1, 0 3e6, 0 0))", r"o.wkt polygon 0: value 3e\+06"),
    ("o.wkt", b"POLYGON ((0 0, 1 0, \xff 1, 0 0))", "o.wkt: not UTF-8 text [(]byte 20 is 0xff[)]"),
    ("o.shp", "POLYGON ((0 0, 1 0, 1 1, 0 0))",
     "o.shp: unknown obstacle file type '.shp'; one of .wkt, .txt, .geojson, .json"),
])
def test_a_broken_file_gets_one_line_naming_it(tmp_path, name, content, match):
    path = written(tmp_path, name, content)
    message = refused(read_obstacles, path, match=match)
    assert message.startswith(str(tmp_path))


def test_a_huge_file_is_refused_before_it_is_parsed(tmp_path):
    path = tmp_path / "huge.geojson"
    with open(path, "wb") as fh:            # sparse: nothing is written to disk
        fh.truncate(MAX_FILE_BYTES + 1)
    refused(read_obstacles, path,
            match=r"huge.geojson: more than 50,000,000 bytes; an obstacle file may hold at most")


def test_a_missing_or_unreadable_file_gets_one_line(tmp_path):
    refused(read_obstacles, tmp_path / "missing.wkt",
            match=r"^cannot read .*missing.wkt: No such file or directory$")
    (tmp_path / "folder.json").mkdir()
    refused(read_obstacles, tmp_path / "folder.json", match=r"^cannot read .*folder.json: ")


# moved_polygon ------------------------------------------------------------------------

def test_a_translation_moves_every_vertex_exactly():
    moved = moved_polygon(np.array(SQUARE) + 0.1, translate=(0.3, -0.7))
    assert np.array_equal(moved, np.array(SQUARE) + 0.1 + np.array([0.3, -0.7]))


def test_a_rotation_is_counter_clockwise_about_the_centroid_or_the_given_point():
    assert np.allclose(moved_polygon(SQUARE, rotate=90), [[2, 0], [2, 2], [0, 2], [0, 0]])
    assert np.allclose(moved_polygon(SQUARE, rotate=90, about=(0, 0)),
                       [[0, 0], [0, 2], [-2, 2], [-2, 0]])
    # The centroid of the area, not the mean of the vertices.
    uneven = [[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]]
    centroid = shapely.Polygon(uneven).centroid
    turned = shapely.Polygon(moved_polygon(uneven, rotate=33))
    assert np.isclose(turned.centroid.distance(centroid), 0)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-720, 720),
       st.integers(3, 12), st.floats(0.1, 50))
def test_a_moved_polygon_keeps_its_shape_and_moves_back(x, y, degrees, n, radius):
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    polygon = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1) + [x, -y]
    moved = moved_polygon(polygon, translate=(y, x), rotate=degrees)
    assert np.isclose(shapely.Polygon(moved).area, shapely.Polygon(polygon).area)
    back = moved_polygon(moved - [y, x], rotate=-degrees)
    assert np.allclose(back, polygon, atol=1e-9 * (1 + abs(x) + abs(y)))


@pytest.mark.parametrize("kwargs, match", [
    ({"rotate": float("nan")}, r"^rotate: nan; a rotation is one finite number of degrees$"),
    ({"rotate": [1, 2]}, "^rotate: .*one finite number"),
    ({"translate": (1, 2, 3)}, r"^translate: shape \(3,\); expected two numbers \[x, y\]$"),
    ({"translate": (np.inf, 0)}, r"^translate: value inf at \[0\] is outside \+-2e\+06 m$"),
    ({"rotate": 10, "about": "centre"}, "^about: str is not an array of numbers$"),
    ({"translate": (1.5e6, 0)}, r"^polygon: value 1\.5e\+06 at \[0, 0\] is outside \+-1e\+06 m$"),
])
def test_a_bad_move_is_refused_in_one_line(kwargs, match):
    refused(moved_polygon, SQUARE, match=match, **kwargs)


# with_polygon, without_polygon, replaced_polygon ------------------------------------

def test_adding_removing_and_replacing_make_new_obstacles():
    before = Obstacles.from_polygons([np.array(SQUARE), np.array(TRIANGLE)])
    points, offsets = before.points.copy(), before.offsets.copy()
    added = with_polygon(before, TRIANGLE + [TRIANGLE[0]])
    assert len(added) == 3 and np.array_equal(added.polygon(2), TRIANGLE)
    removed = without_polygon(before, 0)
    assert len(removed) == 1 and np.array_equal(removed.polygon(0), TRIANGLE)
    assert removed.offsets.tolist() == [0, 3]
    replaced = replaced_polygon(before, 0, [[0, 0], [1, 0], [1, 1], [0, 1], [-1, 0.5]])
    assert replaced.offsets.tolist() == [0, 5, 8]
    assert np.array_equal(replaced.polygon(1), TRIANGLE)
    assert np.array_equal(before.points, points) and np.array_equal(before.offsets, offsets)
    for after in (added, removed, replaced):
        assert after.points.dtype == np.float64 and after.offsets.dtype == np.int64
        assert not np.shares_memory(after.points, before.points)
    assert len(without_polygon(without_polygon(before, 1), 0)) == 0
    assert np.array_equal(with_polygon(Obstacles(), SQUARE).points, SQUARE)


def test_an_index_out_of_range_is_refused_naming_the_range():
    two = Obstacles.from_polygons([np.array(SQUARE), np.array(TRIANGLE)])
    refused(without_polygon, two, 2, match=r"^obstacle index 2 is out of range; allowed: 0\.\.1$")
    refused(replaced_polygon, two, -1, SQUARE, match=r"index -1 is out of range; allowed: 0\.\.1")
    refused(without_polygon, two, 1.0, match=r"index 1\.0 is not an integer; allowed: 0\.\.1")
    refused(without_polygon, Obstacles(), 0, match="allowed: none: there are no obstacles$")
    assert len(without_polygon(two, np.int64(1))) == 1


def test_a_bad_polygon_is_not_added_or_swapped_in():
    two = Obstacles.from_polygons([np.array(SQUARE), np.array(TRIANGLE)])
    refused(with_polygon, two, BOW_TIE, match="^polygon: its edges cross")
    refused(replaced_polygon, two, 0, [[0, 0], [1, 0]], match="^polygon: 2 distinct vertices")
