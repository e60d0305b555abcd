"""Local controls (solve/local_controls.py): bumps that carry point handles and pins."""

import numpy as np
import pytest
import shapely

from crowdcage_app.solve.local_controls import RADIUS, LocalControls

# An L-shaped (concave) cage, 6 x 6 m, and three controls inside it.
BOUNDARY = np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 6], [0, 6]], dtype=np.float64)
CONTROLS = np.array([[1.0, 1.0], [4.5, 1.0], [1.0, 4.5]])


@pytest.fixture
def controls():
    return LocalControls(BOUNDARY, CONTROLS)


def inside_points(count=400, seed=3):
    rng = np.random.default_rng(seed)
    polygon = shapely.Polygon(BOUNDARY)
    points = rng.uniform(0, 6, size=(count * 3, 2))
    keep = shapely.contains_xy(polygon, points[:, 0], points[:, 1])
    return points[keep][:count]


def test_at_rest_every_point_is_where_it_is_and_controls_are_their_unknowns(controls):
    points = inside_points()
    rest = np.vstack([BOUNDARY, CONTROLS])
    np.testing.assert_allclose(controls.rows(points) @ rest, points, atol=1e-12)
    np.testing.assert_allclose(controls.rows(CONTROLS), np.c_[np.zeros((3, 6)), np.eye(3)],
                               atol=1e-12)


def test_a_rigid_move_of_every_unknown_moves_every_point_rigidly(controls):
    points = inside_points()
    angle = 0.7
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = np.vstack([BOUNDARY, CONTROLS]) @ rotation.T + [3.0, -1.0]
    np.testing.assert_allclose(controls.rows(points) @ moved, points @ rotation.T + [3.0, -1.0],
                               atol=1e-10)


def test_a_control_moves_only_what_its_bump_reaches(controls):
    points = inside_points()
    unknowns = np.vstack([BOUNDARY, CONTROLS])
    unknowns[6] += [0.5, 0.5]               # the first control, 1 m from the boundary
    moved = controls.rows(points) @ unknowns - points
    reach = RADIUS * 1.0
    far = np.hypot(*(points - CONTROLS[0]).T) >= reach
    assert np.abs(moved[far]).max() < 1e-12 and np.abs(moved[~far]).max() > 0.1
    assert controls.radius[0] == pytest.approx(reach)
    # The bumps are C1: the map's change along a line through the control is smooth.
    line = np.c_[np.linspace(0.2, 1.8, 801), np.full(801, 1.0)]
    shift = (controls.rows(line) @ unknowns - line)[:, 0]
    assert np.abs(np.diff(shift, 2)).max() < 1e-4


def test_controls_on_the_boundary_get_no_bump_and_twins_are_refused():
    near = LocalControls(BOUNDARY, np.array([[1.0, 1.0], [0.0, 3.0]]))
    assert list(near.kept) == [True, False] and near.n_controls == 1
    with pytest.raises(ValueError, match="same place"):
        LocalControls(BOUNDARY, np.array([[1.0, 1.0], [1.0, 1.0]]))


def test_gradients_give_the_jacobian_and_small_bumps_are_dropped(controls):
    points = inside_points(50)
    at_rest = np.vstack([BOUNDARY, CONTROLS])
    jx, jy = controls.gradient_rows(points, 1e-5)
    np.testing.assert_allclose(jx @ at_rest, np.tile([1.0, 0.0], (50, 1)), atol=1e-6)
    np.testing.assert_allclose(jy @ at_rest, np.tile([0.0, 1.0], (50, 1)), atol=1e-6)
    assert controls.reach(CONTROLS).all() and not controls.reach(np.array([[5.5, 1.9]])).any()
    # A bump shorter than the mesh's edges holds no point: that control gets none.
    small = LocalControls(BOUNDARY, np.array([[1.0, 1.0], [0.3, 3.0]]), min_radius=0.5)
    assert list(small.kept) == [True, False]
