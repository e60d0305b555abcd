"""Lasso -> cage (section 4.1): selection, even boundary with a margin, CDT, on real data."""

from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.geometry.cage_build import (SPACE_DEFAULTS, CageError, build_cage,
                                               cage_boundary, cage_params, make_cage,
                                               point_owners, select_points, triangulate)
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import SceneError
from crowdcage_app.scene.validate import check_cage

TRAJECTORIES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "trajectories"


@pytest.fixture(scope="module")
def zara():
    return import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt", format="obsmat").scene


@pytest.fixture(scope="module")
def univ():
    return import_trajectories(TRAJECTORIES / "ucy_univ" / "students003.txt",
                               format="trajnet").scene


@pytest.fixture(scope="module")
def hermes():
    """92,200 points at 16 fps: enough to take the thinned hull path."""
    return import_trajectories(TRAJECTORIES / "hermes_juelich" / "bo-360-160-160.txt",
                               format="hermes").scene


def even_odd(lasso: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Independent point-in-polygon: count the lasso edges a ray to +x crosses."""
    a, b = lasso, np.roll(lasso, -1, axis=0)
    x, y = points[:, None, 0], points[:, None, 1]
    straddle = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return ((straddle & (x < cross_x)).sum(axis=1) % 2).astype(bool)


def clearance(boundary: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance of each point to the boundary, negative outside."""
    d = shapely.distance(shapely.LinearRing(boundary), shapely.points(points))
    inside = shapely.contains_xy(shapely.Polygon(boundary), points[:, 0], points[:, 1])
    return np.where(inside, d, -d)


def signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def edge_lengths(ring: np.ndarray) -> np.ndarray:
    return np.hypot(*(np.roll(ring, -1, axis=0) - ring).T)


def assert_one_line_cage_error(excinfo):
    assert isinstance(excinfo.value, SceneError) and "\n" not in str(excinfo.value)


# -- select_points --------------------------------------------------------------------

def test_select_matches_an_even_odd_test_on_real_points(univ):
    lasso = np.array([[2, 2], [9, 3], [8, 9], [5, 6], [2, 9]], float)   # concave
    got = select_points(lasso, univ.points)
    assert got.dtype == np.int64 and (np.diff(got) > 0).all()
    assert np.array_equal(got, np.flatnonzero(even_odd(lasso, univ.points)))


def test_select_is_closed_and_ignores_repeated_and_closing_points():
    grid = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0)), -1).reshape(-1, 2)
    square = np.array([[1, 1], [1, 1], [3, 1], [3, 3], [1, 3], [1, 1]], float)
    got = select_points(square, grid)
    assert np.array_equal(got, np.flatnonzero((grid >= 1).all(1) & (grid <= 3).all(1)))


def test_self_intersecting_lassos_are_repaired():
    grid = np.stack(np.meshgrid(np.linspace(-9, 9, 37), np.linspace(-9, 9, 37)), -1).reshape(-1, 2)
    eight = np.array([[0, 0], [4, 4], [4, 0], [0, 4]], float)   # a bow tie
    chosen = grid[select_points(eight, grid)]
    assert ((chosen[:, 0] < 2) & (np.abs(chosen[:, 1] - 2) < 1.5)).any()   # left lobe
    assert ((chosen[:, 0] > 2) & (np.abs(chosen[:, 1] - 2) < 1.5)).any()   # right lobe
    assert not ((np.abs(chosen[:, 0] - 2) < 1) & (chosen[:, 1] < 1)).any()  # between lobes
    # A loop drawn twice round: everything it winds around, the centre too.
    t = np.linspace(0, 4 * np.pi, 80, endpoint=False)
    spiral = np.c_[np.cos(t), np.sin(t)] * (5 + t / 2)[:, None]
    chosen = select_points(spiral, grid)
    assert np.flatnonzero((grid == 0).all(1))[0] in chosen


@pytest.mark.parametrize("lasso, message", [
    (np.array([[0, 0], [1, 1]], float), "at least 3 distinct points"),
    (np.array([[0, 0], [1, 1], [1, 1], [0, 0]], float), "at least 3 distinct points"),
    (np.array([[0, 0], [1, 1], [2, 2], [3, 3]], float), "encloses no area"),
    (np.array([[0, 0], [2, 2], [1, 1], [3, 3]], float), "crosses itself and encloses no area"),
    (np.array([[0, 0], [1, np.nan], [2, 0]], float), "NaN"),
    (np.zeros((4, 3)), "shape"),
])
def test_bad_lassos_are_refused(lasso, message):
    with pytest.raises(CageError, match=message) as excinfo:
        select_points(lasso, np.zeros((3, 2)))
    assert_one_line_cage_error(excinfo)


# -- cage_boundary --------------------------------------------------------------------

@pytest.mark.parametrize("scene_name, lasso, margin, m", [
    ("zara", [[-4, 6], [4, 6], [5, 12], [0, 16], [-5, 12]], 1.0, 40),
    ("zara", [[-8, 4], [7, 4], [7, 21], [-8, 21]], 1.0, 40),         # the whole scene
    ("zara", [[-8, 4], [7, 4], [7, 21], [-8, 21]], 0.3, 8),
    ("univ", [[2, 2], [9, 3], [8, 9], [5, 6], [2, 9]], 0.5, 40),
    ("univ", [[2, 2], [9, 3], [8, 9], [5, 6], [2, 9]], 0.5, 6),
])
def test_boundary_is_even_and_keeps_every_point_margin_inside(request, scene_name, lasso,
                                                              margin, m):
    scene = request.getfixturevalue(scene_name)
    inner = scene.points[select_points(np.array(lasso, float), scene.points)]
    ring = cage_boundary(inner, margin=margin, max_vertices=m)
    assert ring.shape == (m, 2) and ring.dtype == np.float64
    assert signed_area(ring) > 0 and shapely.Polygon(ring).is_valid
    assert clearance(ring, inner).min() >= margin * (1 - 1e-9)
    edges = edge_lengths(ring)
    # Even spacing: no edge much longer than its share of the perimeter.
    assert edges.max() <= 1.25 * edges.mean() and edges.min() >= 0.5 * edges.mean()


def test_resampling_that_cuts_corners_is_compensated(zara):
    """A naive resample of the offset hull cuts corners so points end up too close."""
    inner = zara.points[select_points(np.array([[-8, 4], [7, 4], [7, 21], [-8, 21]], float),
                                      zara.points)]
    margin, m = 1.0, 6
    offset_hull = shapely.concave_hull(shapely.multipoints(inner), ratio=0.3).buffer(margin)
    naive = np.array([offset_hull.exterior.interpolate(i / m, normalized=True).coords[0]
                      for i in range(m)])
    assert clearance(naive, inner).min() < 0.5 * margin
    assert clearance(cage_boundary(inner, margin, m), inner).min() >= margin * (1 - 1e-9)


def test_large_selections_are_thinned_but_still_enclosed(hermes):
    x0, y0, x1, y1 = hermes.extent()
    lasso = np.array([[x0 - 1, y0 - 1], [x1 + 1, y0 - 1], [x1 + 1, 0.5 * (y0 + y1)],
                      [x0 - 1, 0.5 * (y0 + y1)]])
    inner = hermes.points[select_points(lasso, hermes.points)]
    assert len(inner) > 40000
    ring = cage_boundary(inner, margin=0.5)
    assert clearance(ring, inner).min() >= 0.5 * (1 - 1e-9)
    # Thinning may widen the cage by at most the thinning cell's diagonal (margin / 8).
    assert clearance(ring, inner).min() <= 0.5 * (1 + np.sqrt(2) / 8) + 0.1


@pytest.mark.parametrize("points", [
    [[3.0, 4.0]],
    [[0.0, 0.0], [5.0, 1.0]],
    [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [7.0, 7.0]],
], ids=["one point", "two points", "collinear"])
@pytest.mark.parametrize("m", [3, 4, 40])
def test_degenerate_selections_get_a_disc_or_stadium(points, m):
    points = np.array(points)
    ring = cage_boundary(points, margin=1.0, max_vertices=m)
    assert ring.shape == (m, 2) and signed_area(ring) > 0
    assert clearance(ring, points).min() >= 1.0 - 1e-9


def test_long_thin_selection_gets_vertices_at_its_tips():
    points = np.c_[np.linspace(0, 5000, 50), np.zeros(50)]     # 5 km, margin 1 m
    ring = cage_boundary(points, margin=1.0, max_vertices=8)
    assert clearance(ring, points).min() >= 1.0 - 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=60),
       st.floats(0.05, 5.0), st.integers(3, 48), st.floats(0.0, 1.0))
def test_any_point_set_is_enclosed_with_its_margin(points, margin, m, concavity):
    points = np.array(points)
    ring = cage_boundary(points, margin=margin, max_vertices=m, concavity=concavity)
    assert ring.shape == (m, 2) and signed_area(ring) > 0 and shapely.Polygon(ring).is_valid
    assert clearance(ring, points).min() >= margin * (1 - 1e-9)


@pytest.mark.parametrize("kwargs, message", [
    ({"margin": 0.0}, "margin"), ({"margin": -1.0}, "margin"), ({"margin": np.nan}, "margin"),
    ({"max_vertices": 2}, "max_vertices"), ({"max_vertices": 4.5}, "max_vertices"),
    ({"max_vertices": np.nan}, "max_vertices"), ({"concavity": 1.5}, "concavity"),
    ({"concavity": np.nan}, "concavity"),
])
def test_bad_parameters_are_refused(kwargs, message):
    with pytest.raises(CageError, match=message) as excinfo:
        cage_boundary(np.array([[0.0, 0.0], [1.0, 2.0]]), **kwargs)
    assert_one_line_cage_error(excinfo)


def test_bad_point_sets_are_refused():
    with pytest.raises(CageError, match="no points"):
        cage_boundary(np.zeros((0, 2)))
    with pytest.raises(CageError, match="NaN"):
        cage_boundary(np.array([[0.0, np.nan]]))


# -- triangulate ----------------------------------------------------------------------

def mesh_edges(triangles: np.ndarray) -> np.ndarray:
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.sort(e, axis=1)


def triangle_areas(vertices, triangles):
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    return 0.5 * ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])


@pytest.mark.parametrize("max_vertices", [3, 12, 40])
def test_mesh_boundary_is_the_cage_boundary(zara, max_vertices):
    inner = zara.points[select_points(np.array([[-4, 6], [4, 6], [5, 12], [0, 16], [-5, 12]],
                                               float), zara.points)]
    ring = cage_boundary(inner, max_vertices=max_vertices)
    vertices, triangles = triangulate(ring)
    m = len(ring)
    assert vertices.dtype == np.float64 and triangles.dtype == np.int64
    assert vertices[:m].tobytes() == ring.tobytes()
    edges, counts = np.unique(mesh_edges(triangles), axis=0, return_counts=True)
    boundary = np.sort(np.c_[np.arange(m), (np.arange(m) + 1) % m], axis=1)
    edge_count = dict(zip(map(tuple, edges), counts))
    assert all(edge_count.get(tuple(e)) == 1 for e in boundary)   # each on one triangle
    # Every other edge is interior (two triangles): no Steiner point on the boundary.
    assert sum(edge_count[tuple(e)] == 1 for e in edges) == m
    areas = triangle_areas(vertices, triangles)
    assert (areas > 0).all()
    np.testing.assert_allclose(areas.sum(), shapely.Polygon(ring).area, rtol=1e-12)
    inner_vertices = vertices[m:]
    assert shapely.contains_xy(shapely.Polygon(ring), inner_vertices[:, 0],
                               inner_vertices[:, 1]).all()


def test_area_bound_follows_the_boundary_edges_or_the_caller():
    ring = cage_boundary(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0]]))
    vertices, triangles = triangulate(ring)
    edge = edge_lengths(ring).mean()
    assert triangle_areas(vertices, triangles).max() <= np.sqrt(3) / 4 * edge ** 2 * (1 + 1e-9)
    fine_vertices, fine = triangulate(ring, max_area=0.1)
    assert len(fine) > 2 * len(triangles)
    # 'Y' keeps boundary edges whole, so a bound far below their size is only met away
    # from them.
    centroids = fine_vertices[fine].mean(axis=1)
    off = shapely.distance(shapely.LinearRing(ring), shapely.points(centroids)) > edge
    assert off.mean() > 0.5
    assert triangle_areas(fine_vertices, fine[off]).max() <= 0.1 * (1 + 1e-9)


def test_bad_boundaries_are_refused():
    for bad in (np.array([[0, 0], [2, 2], [2, 0], [0, 2]], float),          # bow tie
                np.array([[0, 0], [1, 0], [1, 0], [0, 1]], float),          # repeated vertex
                np.array([[0, 0], [1, 0]], float)):
        with pytest.raises(CageError, match="boundary") as excinfo:
            triangulate(bad)
        assert_one_line_cage_error(excinfo)
    with pytest.raises(CageError, match="max_area"):
        triangulate(np.array([[0, 0], [1, 0], [0, 1]], float), max_area=-1.0)


# -- build_cage -----------------------------------------------------------------------

def test_spatial_cage_on_real_data(zara):
    lasso = np.array([[-4, 6], [4, 6], [5, 12], [0, 16], [-5, 12]], float)
    before = zara.points.copy()
    cage = build_cage("c1", "spatial", lasso, zara.points, offsets=zara.offsets)
    assert np.array_equal(zara.points, before)
    check_cage(cage, zara.n_points, zara.n_characters)
    assert np.array_equal(cage.point_indices, select_points(lasso, zara.points))
    inner = zara.points[cage.point_indices]
    np.testing.assert_allclose(cage.mvc @ cage.boundary, inner, atol=1e-9)
    np.testing.assert_allclose(cage.mvc.sum(axis=1), 1.0, atol=1e-12)
    assert cage.boundary.shape == (40, 2) and cage.rows.shape == (0,)
    assert cage.padding.min() == 0.0 and cage.padding.max() <= 1.0
    assert cage.params == {"margin": 1.0, "max_vertices": 40, "concavity": 0.3,
                           "scale": [1.0, 1.0], "padding_depth": None,
                           "boundary_interactions": "keep"}
    # Paths that stay inside from end to end are not blended.
    everything = build_cage("c2", "spatial", np.array([[-8, 4], [7, 4], [7, 21], [-8, 21]],
                                                      float), zara.points, offsets=zara.offsets)
    assert len(everything.point_indices) == zara.n_points and (everything.padding == 1).all()


def test_cage_without_paths_has_no_padding_and_depth_is_recorded(univ):
    lasso = np.array([[2, 2], [9, 3], [8, 9], [5, 6], [2, 9]], float)
    plain = build_cage("p", "spatial", lasso, univ.points, margin=0.5, max_vertices=24)
    assert (plain.padding == 1).all() and plain.boundary.shape == (24, 2)
    deep = build_cage("d", "spatial", lasso, univ.points, margin=0.5, offsets=univ.offsets,
                      padding_depth=2.0)
    assert deep.params["padding_depth"] == 2.0 and 0 < (deep.padding < 1).mean() < 1
    check_cage(deep, univ.n_points, univ.n_characters)


def test_temporal_cage_over_time_tracks(univ):
    # Time-track points: (reference time, track row), one row per character.
    rows = univ.track_rows.astype(np.float64)
    track_points = np.c_[univ.times, np.repeat(rows, np.diff(univ.offsets))]
    lasso = np.array([[20, 10], [60, 10], [60, 80], [20, 80]], float)
    cage = build_cage("t", "temporal", lasso, track_points, margin=0.5,
                      offsets=univ.offsets)
    check_cage(cage, univ.n_points, univ.n_characters)
    assert np.array_equal(cage.rows, rows)
    inner = track_points[cage.point_indices]
    assert clearance(cage.boundary, inner).min() >= 0.5 * (1 - 1e-9)
    np.testing.assert_allclose(cage.mvc @ cage.boundary, inner, atol=1e-9)


@pytest.mark.parametrize("args, kwargs, message", [
    (("sideways",), {}, "space"),
    (("temporal",), {}, "offsets: needed for a temporal cage"),
    (("spatial",), {"padding_depth": 1.0}, "offsets: needed for padding"),
    (("spatial",), {"lasso": [[100, 100], [101, 100], [101, 101]]}, "encloses no path point"),
    (("spatial",), {"margin": 0.0}, "margin"),
    (("spatial",), {"lasso": [[0, 0], [1, np.nan], [1, 1]]}, "NaN"),
])
def test_build_refuses_bad_input_in_one_line(zara, args, kwargs, message):
    lasso = np.array(kwargs.pop("lasso", [[-4, 6], [4, 6], [5, 12]]), float)
    with pytest.raises(CageError, match=message) as excinfo:
        build_cage("x", *args, lasso, zara.points, **kwargs)
    assert_one_line_cage_error(excinfo)


def test_temporal_cages_default_to_half_a_row_of_margin(univ):
    track_points = np.c_[univ.times, np.repeat(univ.track_rows.astype(float),
                                               np.diff(univ.offsets))]
    lasso = np.array([[20, 10], [60, 10], [60, 80], [20, 80]], float)
    cage = build_cage("t", "temporal", lasso, track_points, offsets=univ.offsets)
    assert cage.params == SPACE_DEFAULTS["temporal"] == {
        "margin": 0.5, "max_vertices": 40, "concavity": 0.3, "scale": [1.0, 1.0],
        "padding_depth": None}
    assert clearance(cage.boundary, track_points[cage.point_indices]).min() >= 0.5 * (1 - 1e-9)


# -- ownership: a point belongs to at most one cage ------------------------------------

def test_lasso_never_takes_points_of_other_cages(zara):
    first = build_cage("c1", "spatial", np.array([[-4, 6], [4, 6], [4, 12], [-4, 12]], float),
                       zara.points, offsets=zara.offsets)
    lasso = np.array([[-6, 4], [6, 4], [6, 16], [-6, 16]], float)   # covers c1 and more
    second = build_cage("c2", "spatial", lasso, zara.points, offsets=zara.offsets,
                        taken=[first])
    assert len(np.intersect1d(first.point_indices, second.point_indices)) == 0
    assert np.array_equal(np.union1d(first.point_indices, second.point_indices),
                          select_points(lasso, zara.points))
    owner = point_owners([first, second], zara.n_points)
    assert (owner[first.point_indices] == 0).all() and (owner[second.point_indices] == 1).all()
    # A mask or the indices of the taken points do the same.
    mask = np.zeros(zara.n_points, bool)
    mask[first.point_indices] = True
    for taken in (mask, first.point_indices):
        again = build_cage("c2", "spatial", lasso, zara.points, offsets=zara.offsets, taken=taken)
        assert np.array_equal(again.point_indices, second.point_indices)
    with pytest.raises(CageError, match="every point inside the lasso already belongs to "
                                        "cage 'c1'") as excinfo:
        build_cage("c3", "spatial", np.array([[-1, 8], [1, 8], [1, 10], [-1, 10]], float),
                   zara.points, taken=[first, second])
    assert_one_line_cage_error(excinfo)
    with pytest.raises(CageError, match="already belongs to another cage"):
        build_cage("c3", "spatial", np.array([[-1, 8], [1, 8], [1, 10], [-1, 10]], float),
                   zara.points, taken=mask)
    with pytest.raises(CageError, match="point .* belongs to both cage 'c1' and cage 'x'"):
        point_owners([first, build_cage("x", "spatial", lasso, zara.points)], zara.n_points)
    with pytest.raises(CageError, match="taken: expected a mask"):
        build_cage("c3", "spatial", lasso, zara.points, taken=mask[:10])


# -- make_cage: region + points -> cage --------------------------------------------------

def test_a_region_with_points_becomes_an_evenly_resampled_cage(zara):
    # An L-shaped region holding part of the crowd: the boundary follows the region.
    region = np.array([[-8, 4], [7, 4], [7, 9], [-3, 9], [-3, 21], [-8, 21]], float)
    index = np.flatnonzero(shapely.contains_xy(shapely.Polygon(region), *zara.points.T))
    cage = make_cage("L", "spatial", zara.points, index, offsets=zara.offsets, region=region,
                     max_vertices=48)
    check_cage(cage, zara.n_points, zara.n_characters)
    assert np.array_equal(cage.point_indices, index)
    np.testing.assert_allclose(cage.mvc @ cage.boundary, zara.points[index], atol=1e-9)
    edges = edge_lengths(cage.boundary)
    assert cage.boundary.shape == (48, 2) and edges.max() / edges.min() < 1.3
    assert clearance(cage.boundary, zara.points[index]).min() >= 1.0 * (1 - 1e-9)
    # Close to the region: the margin only pushes out where points are near its edge.
    outline = shapely.Polygon(cage.boundary)
    assert shapely.area(shapely.difference(shapely.Polygon(region), outline)) < 0.05 * outline.area
    # A smaller clearance keeps the boundary nearer to the region.
    tight = make_cage("L", "spatial", zara.points, index, region=region, clearance=0.25)
    assert clearance(tight.boundary, zara.points[index]).min() >= 0.25 * (1 - 1e-9)
    assert shapely.Polygon(tight.boundary).area < outline.area
    assert tight.params == cage_params("spatial")


@pytest.mark.parametrize("kwargs, message", [
    ({"colour": "red"}, "unknown cage parameter 'colour'"),
    ({"scale": (1.0, 0.0)}, "scale"), ({"scale": (1.0,)}, "scale"),
    ({"padding_depth": -1.0}, "padding_depth"), ({"margin": -1.0}, "margin"),
    ({"clearance": 2.0}, "clearance"),
    ({"point_indices": np.array([3, 1])}, "point_indices"),
    ({"point_indices": np.zeros(0, np.int64)}, "at least one point"),
    ({"space": "temporal", "rows": np.zeros(3)}, "rows"),
])
def test_make_cage_refuses_bad_input(zara, kwargs, message):
    args = {"space": "spatial", "point_indices": np.arange(10), "offsets": zara.offsets,
            "rows": None} | kwargs
    with pytest.raises(CageError, match=message) as excinfo:
        make_cage("x", args.pop("space"), zara.points, args.pop("point_indices"), **args)
    assert_one_line_cage_error(excinfo)


def test_params_of_an_older_cage_are_completed():
    assert cage_params("spatial", base={"margin": 0.7, "note": "ignored"}) == {
        "margin": 0.7, "max_vertices": 40, "concavity": 0.3, "scale": [1.0, 1.0],
        "padding_depth": None, "boundary_interactions": "keep"}
    assert cage_params("temporal", base={"margin": 0.7}, margin=0.2)["margin"] == 0.2
    assert "boundary_interactions" not in cage_params("temporal")
    with pytest.raises(CageError, match="boundary_interactions: 'glue' is not one of keep"):
        cage_params("spatial", boundary_interactions="glue")
    with pytest.raises(CageError, match="unknown cage parameter 'boundary_interactions'"):
        cage_params("temporal", boundary_interactions="keep")
