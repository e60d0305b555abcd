"""Curves by arc length (``geometry/curves.py``): the normal-field map and its inverse,
fold radii, the centreline of a group, smoothing, and the checks."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.geometry.curves import (Curve, CurveError, CurveMap, centreline,
                                           check_fold)


def arc(radius, angle, n=181, left=True):
    a = np.linspace(0.0, angle, n)
    side = 1.0 if left else -1.0
    return Curve.from_points(np.c_[radius * np.sin(a), side * radius * (1 - np.cos(a))], "arc")


def wave(amplitude=1.0, length=20.0, n=200):
    x = np.linspace(0.0, length, n)
    return Curve.from_points(np.c_[x, amplitude * np.sin(2 * np.pi * x / length)], "wave")


def test_a_straight_line_is_its_own_frame():
    line = Curve.from_points([[0, 0], [10, 0]], "line")
    p = np.array([[3, 2], [7, -1.5], [-2, 1], [12, -3]])
    s, d = line.project(p)
    assert np.allclose(s, [3, 7, -2, 12]) and np.allclose(d, [2, -1.5, 1, -3])
    assert np.allclose(line.place(s, d), p)
    assert np.allclose(line.tangents([5.0]), [[1, 0]])


@settings(max_examples=60, deadline=None)
@given(s=st.floats(-5, 35), d=st.floats(-0.9, 0.9), curve=st.sampled_from(["wave", "arc", "zigzag"]))
def test_place_and_project_are_inverse(s, d, curve):
    c = {"wave": wave(amplitude=1.0, length=30.0), "arc": arc(12.0, 2.5),
         "zigzag": Curve.from_points([[0, 0], [8, 3], [16, 0], [24, 3], [30, 0]], "zz")}[curve]
    point = c.place([s], [d])
    s2, d2 = c.project(point)
    assert abs(s2[0] - s) < 1e-9 and abs(d2[0] - d) < 1e-9


def test_on_a_fine_circle_the_offset_is_the_distance_from_the_curve():
    c = arc(40.0, np.pi / 2)
    s = np.linspace(0.5, c.length - 0.5, 50)
    for d in (-2.0, 1.6):
        p = c.place(s, np.full(50, d))
        assert np.abs(shapely.distance(shapely.LineString(c.points), shapely.points(p))
                      - abs(d)).max() < 1e-3
        assert np.abs(np.hypot(p[:, 0], p[:, 1] - 40.0) - (40.0 - d)).max() < 1e-3


@pytest.mark.parametrize("left", [True, False])
def test_the_fold_radius_of_a_circle_is_its_radius_on_the_inside(left):
    radius = arc(10.0, np.pi, left=left).fold_radius()
    inner = radius[1:-1]
    assert np.allclose(np.abs(inner), 10.0, rtol=1e-3)
    assert (np.sign(inner) == (1 if left else -1)).all()
    assert np.isinf(Curve.from_points([[0, 0], [5, 0], [9, 0]]).fold_radius()).all()


def test_check_fold_says_where_and_how_far_the_group_reaches():
    c = arc(2.0, np.pi / 2)
    c = Curve.from_points(c.points, "to")
    s = np.linspace(0, c.length, 20)
    check_fold(c, s, np.full(20, 1.5))            # inside the radius: fine
    check_fold(c, s, np.full(20, -5.0))           # the outside never folds
    with pytest.raises(CurveError, match=r"^to: turns too tightly for the group at \d\.\d m "
                                         r"along it \(radius 2\.00 m there; the group reaches "
                                         r"1\.95 m to its left\)$"):
        check_fold(c, s, np.full(20, 1.95))


def test_inside_a_tight_turn_points_take_the_sheet_that_does_not_fold():
    """Inside a semicircle of radius 2 a point 1.5 m from the centre lies on two normals:
    0.5 m from the near side and 3.5 m from the far side, past the fold; it gets the first."""
    c = arc(2.0, np.pi)
    s, d = c.project([[1.5 * np.cos(0.3), 2 + 1.5 * np.sin(0.3)]])
    # (to the polyline's chords: 1 degree sags 8e-5 m)
    assert abs(d[0] - 0.5) < 1e-4 and abs(s[0] - 2.0 * (np.pi / 2 + 0.3)) < 1e-4


def test_the_centreline_of_a_walking_band_runs_down_its_middle_the_way_it_walks():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 50, 4000)
    y = rng.choice([-1.2, -0.4, 0.4, 1.2], 4000) + rng.normal(0, 0.05, 4000)
    turn = np.array([[np.cos(2.0), -np.sin(2.0)], [np.sin(2.0), np.cos(2.0)]])
    points = np.c_[x, y] @ turn.T + [3.0, -7.0]
    heading = turn @ [-1.0, 0.0]                  # walking towards -x of the band
    c = centreline(points, heading)
    along = (c.points[-1] - c.points[0]) / c.length
    assert along @ heading > 0.999
    back = (c.points - [3.0, -7.0]) @ turn        # in the band's own frame
    assert np.abs(back[:, 1]).max() < 0.15
    assert np.allclose(sorted(back[[0, -1], 0]), [x.min(), x.max()], atol=0.01)
    assert len(c.points) <= 400
    # Without a heading it runs towards +x.
    assert (centreline(points).points[-1] - centreline(points).points[0])[0] > 0


def test_a_centreline_needs_points_that_spread():
    with pytest.raises(CurveError, match="needs at least 2 points"):
        centreline(np.zeros((1, 2)))
    with pytest.raises(CurveError, match="do not spread"):
        centreline(np.ones((5, 2)))


def test_smoothing_keeps_the_ends_and_rounds_the_corners():
    zigzag = Curve.from_points([[0, 0], [5, 2], [10, 0], [15, 2], [20, 0]], "to")
    smooth = zigzag.smoothed(1.0)
    assert np.array_equal(smooth.points[[0, -1]], zigzag.points[[0, -1]])
    assert np.abs(smooth.turning()).max() < 0.1 < np.abs(zigzag.turning()).max()
    assert zigzag.smoothed(0.0) is zigzag
    line = Curve.from_points([[0, 0], [10, 10]]).smoothed(2.0)
    assert np.abs(line.points[:, 0] - line.points[:, 1]).max() < 1e-9


def test_resampling_spaces_the_points_evenly():
    c = wave().resampled(0.5)
    steps = c.segment_lengths
    assert steps.max() <= 0.5 and steps.max() - steps.min() < 0.02


def test_a_map_keeps_offsets_and_scales_arc_length_as_asked():
    source = Curve.from_points([[0, 0], [10, 0]], "from")
    target = arc(10.0, np.pi / 2)
    p = np.array([[0.0, 1.0], [10.0, -1.0], [5.0, 0.5]])
    proportional = CurveMap(source, target)(p)
    assert np.allclose(proportional[0], target.place([0.0], [1.0])[0])
    assert np.allclose(proportional[1], target.place([target.length], [-1.0])[0])
    s, d = target.project(proportional)
    assert np.allclose(d, [1.0, -1.0, 0.5]) and np.allclose(s, np.array([0, 10, 5]) * target.length / 10)
    length = CurveMap(source, target, "length")
    assert length.scale == 1.0 and np.allclose(target.project(length(p))[0], [0, 10, 5])
    with pytest.raises(CurveError, match="mapping: must be one of proportional, length"):
        CurveMap(source, target, "both")


@pytest.mark.parametrize("points, says", [
    ([[0, 0]], r"^to: a curve needs at least 2 points, got 1$"),
    ([[1, 1], [1, 1]], r"^to: the curve has zero length \(all its points are one\)$"),
    ([[0, 0], [np.nan, 1]], r"^to: coordinates must be finite \(a NaN or infinity at point 1\)$"),
    ([[0, 0], [4, 0], [4, 4], [2, -2]], r"^to: the curve crosses itself near \(2\.67, 0\.00\)$"),
    ([[0, 0], [4, 0], [4, 4], [0, 0]], r"^to: the curve closes on itself near \(0\.00, 0\.00\)$"),
    ([[0, 0], [4, 0], [2, 0]], r"^to: the curve crosses itself near"),
    ("nonsense", r"^to: must be a list of \[x, y\] points"),
])
def test_bad_curves_get_one_line(points, says):
    with pytest.raises(CurveError, match=says):
        Curve.from_points(points, "to")


def test_repeated_points_are_dropped():
    c = Curve.from_points([[0, 0], [0, 0], [3, 4], [3, 4], [6, 8]])
    assert len(c.points) == 3 and c.length == 10.0
