"""Mean value coordinates (eq. 3): properties, boundary limits, a slow reference."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.geometry.mvc import mean_value_coordinates

SETTINGS = settings(max_examples=60, deadline=None)


def reference_mvc(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Eq. (3) written out: signed angles from arctan2, one point and vertex at a time."""
    m = len(polygon)
    out = np.empty((len(points), m))
    for k, p in enumerate(points):
        s = polygon - p
        r = np.hypot(s[:, 0], s[:, 1])
        phi = np.empty(m)
        for i in range(m):
            a, b = s[i], s[(i + 1) % m]
            phi[i] = np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)
        w = np.array([(np.tan(phi[i - 1] / 2) + np.tan(phi[i] / 2)) / r[i] for i in range(m)])
        out[k] = w / w.sum()
    return out


@st.composite
def polygons(draw, max_vertices: int = 14):
    """Star-shaped (so simple, often concave) polygons, rotated, scaled and moved."""
    m = draw(st.integers(3, max_vertices))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=m, max_size=m)))
    angles = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    radii = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=m, max_size=m)))
    unit = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    if draw(st.booleans()):
        unit = unit[::-1]          # clockwise
    turn = draw(st.floats(0, 2 * np.pi))
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    scale = draw(st.sampled_from([1e-3, 1.0, 37.0, 1e3]))
    shift = np.array([draw(st.floats(-1e3, 1e3)), draw(st.floats(-1e3, 1e3))])
    return unit @ rot.T * scale + shift, scale


def _points_around(draw, polygon, scale, n=12):
    lo, hi = polygon.min(axis=0) - 0.5 * scale, polygon.max(axis=0) + 0.5 * scale
    u = np.array(draw(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=n,
                               max_size=n)))
    return lo + u * (hi - lo)


def _linear_on_edges(polygon, edge, t):
    m = len(polygon)
    want = np.zeros((len(edge), m))
    want[np.arange(len(edge)), edge] = 1 - t
    want[np.arange(len(edge)), (edge + 1) % m] += t
    return want


@SETTINGS
@given(polygons(), st.data())
def test_sum_to_one_and_reproduce_affine_maps(poly, data):
    polygon, scale = poly
    points = _points_around(data.draw, polygon, scale)
    a = np.array(data.draw(st.lists(st.floats(-3, 3), min_size=4, max_size=4))).reshape(2, 2)
    b = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2)))
    coords = mean_value_coordinates(points, polygon)
    assert coords.shape == (len(points), len(polygon))
    assert np.isfinite(coords).all()
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    size = np.abs(points @ a.T + b).max() + 1.0
    np.testing.assert_allclose(coords @ (polygon @ a.T + b), points @ a.T + b, rtol=0,
                               atol=1e-9 * size)


@SETTINGS
@given(polygons(), st.data())
def test_agree_with_the_arctan2_reference_off_the_boundary(poly, data):
    polygon, scale = poly
    points = _points_around(data.draw, polygon, scale)
    # The reference's tan(phi / 2) has no stable form near the boundary.
    points = points[shapely.distance(shapely.LinearRing(polygon), shapely.points(points))
                    > 1e-3 * scale]
    np.testing.assert_allclose(mean_value_coordinates(points, polygon),
                               reference_mvc(points, polygon), rtol=0, atol=1e-9)


@SETTINGS
@given(polygons(), st.data())
def test_interpolate_linearly_on_edges_and_at_vertices(poly, data):
    polygon, _ = poly
    m = len(polygon)
    edge = np.array(data.draw(st.lists(st.integers(0, m - 1), min_size=1, max_size=10)))
    t = np.array(data.draw(st.lists(st.floats(0, 1), min_size=len(edge), max_size=len(edge))))
    nxt = polygon[(edge + 1) % m]
    on_edge = polygon[edge] + t[:, None] * (nxt - polygon[edge])
    np.testing.assert_allclose(mean_value_coordinates(on_edge, polygon),
                               _linear_on_edges(polygon, edge, t), rtol=0, atol=1e-9)
    assert np.array_equal(mean_value_coordinates(polygon, polygon), np.eye(m))


@SETTINGS
@given(polygons(), st.data(), st.sampled_from([1e-14, 1e-12, 1e-9, 1e-6]))
def test_finite_and_continuous_extremely_close_to_the_boundary(poly, data, offset):
    polygon, scale = poly
    m = len(polygon)
    edge = np.array(data.draw(st.lists(st.integers(0, m - 1), min_size=1, max_size=10)))
    t = np.array(data.draw(st.lists(st.floats(0.01, 0.99), min_size=len(edge),
                                    max_size=len(edge))))
    side = np.array(data.draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=len(edge),
                                       max_size=len(edge))))
    d = polygon[(edge + 1) % m] - polygon[edge]
    normal = np.c_[-d[:, 1], d[:, 0]] / np.hypot(d[:, 0], d[:, 1])[:, None]
    points = (polygon[edge] + t[:, None] * d
              + (side * offset * scale)[:, None] * normal)
    coords = mean_value_coordinates(points, polygon)
    assert np.isfinite(coords).all()
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(coords @ polygon, points, rtol=0, atol=1e-9 * max(scale, 1.0)
                               + 1e-12 * np.abs(polygon).max())
    # Within 1e-6 of the edge's size, the coordinates are those of the edge to ~1e-4.
    np.testing.assert_allclose(coords, _linear_on_edges(polygon, edge, t), rtol=0,
                               atol=1e-4)


@SETTINGS
@given(polygons(), st.data(), st.sampled_from([1e-14, 1e-10, 1e-6]))
def test_finite_and_continuous_extremely_close_to_a_vertex(poly, data, offset):
    polygon, scale = poly
    m = len(polygon)
    vertex = np.array(data.draw(st.lists(st.integers(0, m - 1), min_size=1, max_size=10)))
    turn = np.array(data.draw(st.lists(st.floats(0, 2 * np.pi), min_size=len(vertex),
                                       max_size=len(vertex))))
    points = polygon[vertex] + offset * scale * np.c_[np.cos(turn), np.sin(turn)]
    coords = mean_value_coordinates(points, polygon)
    assert np.isfinite(coords).all()
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(coords @ polygon, points, rtol=0, atol=1e-9 * max(scale, 1.0)
                               + 1e-12 * np.abs(polygon).max())
    np.testing.assert_allclose(coords, np.eye(m)[vertex], rtol=0, atol=1e-4)


@SETTINGS
@given(polygons(), st.data())
def test_blocks_and_threads_do_not_change_the_result(poly, data):
    polygon, scale = poly
    points = _points_around(data.draw, polygon, scale, n=50)
    one = mean_value_coordinates(points, polygon, chunk=len(points), workers=1)
    # Blocks are centred and scaled on their own, so the last bits may differ with the
    # block size: agreement to rounding relative to the weights' size.
    many = mean_value_coordinates(points, polygon, chunk=7, workers=3)
    assert np.abs(many - one).max() <= 1e-10 * max(1.0, np.abs(one).max())


def test_concave_polygon_gives_negative_weights_that_still_reproduce():
    # A U shape: from inside the left arm, the inner corner vertices are seen from behind.
    u = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], float)
    points = np.array([[0.5, 2.5], [2.5, 2.5], [1.5, 0.5]])
    coords = mean_value_coordinates(points, u)
    assert (coords < 0).any()
    np.testing.assert_allclose(coords @ u, points, atol=1e-12)
    np.testing.assert_allclose(coords, reference_mvc(points, u), atol=1e-12)


def test_points_outside_are_defined():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    points = np.array([[2.0, 0.5], [-3.0, -4.0], [0.5, 1e3], [2.0, 0.0]])  # last: edge line
    coords = mean_value_coordinates(points, square)
    np.testing.assert_allclose(coords @ square, points, atol=1e-9)
    np.testing.assert_allclose(coords, reference_mvc(points, square), atol=1e-9)


def test_many_points_including_boundary_ones():
    """A large mixed batch exercises the blocked fast path and its fallback together."""
    rng = np.random.default_rng(5)
    theta = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    polygon = np.c_[np.cos(theta), np.sin(theta)] * (8 + 3 * np.sin(3 * theta))[:, None] + 500.0
    inside = 500.0 + rng.uniform(-6, 6, (20000, 2))
    on = polygon + rng.uniform(0, 1, (40, 1)) * (np.roll(polygon, -1, axis=0) - polygon)
    points = np.concatenate([inside, on, polygon])
    coords = mean_value_coordinates(points, polygon, chunk=1000)
    assert np.isfinite(coords).all()
    np.testing.assert_allclose(coords @ polygon, points, rtol=0, atol=1e-9)
    sample = rng.choice(20000, 200, replace=False)
    far = shapely.distance(shapely.LinearRing(polygon), shapely.points(inside[sample])) > 1e-3
    np.testing.assert_allclose(coords[sample[far]], reference_mvc(inside[sample[far]], polygon),
                               atol=1e-9)


def test_empty_and_bad_input():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert mean_value_coordinates(np.zeros((0, 2)), square).shape == (0, 4)
    with pytest.raises(ValueError, match="polygon: needs at least 3"):
        mean_value_coordinates(np.zeros((1, 2)), square[:2])
    with pytest.raises(ValueError, match="points: contains NaN"):
        mean_value_coordinates(np.array([[np.nan, 0.0]]), square)
    with pytest.raises(ValueError, match="points: expected shape"):
        mean_value_coordinates(np.zeros(3), square)
    with pytest.raises(ValueError, match="coincide"):
        mean_value_coordinates(np.zeros((1, 2)), np.ones((4, 2)))


def test_warm_up_loads_the_compiled_kernel_before_the_first_lasso():
    from crowdcage_app.geometry import mvc_kernel
    from crowdcage_app.geometry.mvc import warm_up

    warm_up()
    signature = mvc_kernel.mvc_block.signatures
    assert signature
    # A lasso's call is of the same types: nothing more to load or compile.
    mean_value_coordinates(np.random.default_rng(0).random((5000, 2)),
                           np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]))
    assert mvc_kernel.mvc_block.signatures == signature
