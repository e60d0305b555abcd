"""The crowd model: CSR layout, local frames of section 3, eq. (1) coordinates, validation."""

import numpy as np
import pytest

from crowdcage_app.scene import paths
from crowdcage_app.scene.model import Obstacles, SceneError, SpatialInteractions, records_equal
from crowdcage_app.scene.validate import validate

from strategies import simple_scene


def test_slices_and_point_character():
    scene = simple_scene(3, 4)
    assert scene.n_characters == 3 and scene.n_points == 12
    assert np.array_equal(scene.path(1), [[0, 1], [1, 1], [2, 1], [3, 1]])
    assert np.array_equal(scene.point_character(), np.repeat([0, 1, 2], 4))
    assert scene.extent() == (0.0, 0.0, 3.0, 2.0)
    assert scene.duration() == 3.0
    assert scene.describe(2) == "character 2 (id 2, 'walker 2')"


def test_copy_is_independent():
    scene = simple_scene()
    dup = scene.copy()
    dup.points[0] = 99.0
    assert scene.points[0, 0] == 0.0


def test_tangents_are_central_differences_with_extrapolated_ends():
    pts = np.array([[0, 0], [1, 0], [3, 1], [6, 3], [10, 10], [11, 10]], dtype=float)
    offsets = np.array([0, 4, 5, 6])  # a 4-point path, then two single points
    t = paths.tangents(pts, offsets)
    assert np.array_equal(t[1], pts[2] - pts[0])
    assert np.array_equal(t[2], pts[3] - pts[1])
    assert np.array_equal(t[0], 2 * (pts[1] - pts[0]))
    assert np.array_equal(t[3], 2 * (pts[3] - pts[2]))
    assert np.array_equal(t[4:], np.zeros((2, 2)))
    n = paths.normals(pts, offsets)
    assert np.allclose(np.einsum("ij,ij->i", t, n), 0)
    assert np.array_equal(n[1], [-1, 3])  # R(90) (3, 1)


def test_interaction_coordinates_reproduce_eq1():
    rng = np.random.default_rng(3)
    scene = simple_scene(4, 9)
    scene.points += rng.normal(scale=0.2, size=scene.points.shape)
    a, i, b, j = (np.array(v) for v in ([0, 1, 3], [0, 4, 8], [2, 3, 0], [5, 8, 2]))
    c, d = paths.interaction_coordinates(scene.points, scene.offsets, a, i, b, j)
    t = paths.tangents(scene.points, scene.offsets)
    pa, pb = scene.offsets[a] + i, scene.offsets[b] + j
    assert np.allclose(scene.points[pa], scene.points[pb] + paths.from_local(c, t[pb]), atol=1e-12)
    assert np.allclose(scene.points[pb], scene.points[pa] + paths.from_local(d, t[pa]), atol=1e-12)


@pytest.mark.parametrize("breaker, message", [
    (lambda s: setattr(s, "ids", np.array([0, 1, 1])), "character id 1 is used more than once"),
    (lambda s: setattr(s, "fps", np.array([1.0, 0.0, 1.0])), "fps: character 1"),
    (lambda s: setattr(s, "offsets", np.array([0, 5, 5, 15])), "part 1 has fewer than 1"),
    (lambda s: setattr(s, "names", ["a", "b"]), "expected 2 rows, got 3"),
    (lambda s: s.times.__setitem__(slice(5, 10), s.times[5:10][::-1].copy()),
     "times: character 1 .* does not increase at frame 1"),
    (lambda s: setattr(s, "spatial", SpatialInteractions(
        np.array([0]), np.array([5]), np.array([1]), np.array([0]),
        np.zeros((1, 2)), np.zeros((1, 2)))), "names frame 5 of character 0"),
    (lambda s: setattr(s, "obstacles", Obstacles.from_polygons([np.zeros((2, 2))])),
     "obstacles.offsets: part 0 has fewer than 3"),
    (lambda s: setattr(s, "clip_index", np.array([0, -1, -1])), "refers to clip 0"),
])
def test_validation_names_what_is_wrong(breaker, message):
    scene = simple_scene(3, 5)
    validate(scene)
    breaker(scene)
    with pytest.raises(SceneError, match=message):
        validate(scene)


def test_notify_bumps_revision_and_emits():
    scene = simple_scene()
    seen = []
    scene.changed.connect(seen.append)
    scene.notify("points")
    assert scene.revision == 1 and seen == ["points"]


def test_a_snapshot_copies_the_arrays_and_shares_the_cages():
    """What autosave writes from while editing goes on (cages are never changed once
    built, so sharing them saves copying their coordinates on the UI thread)."""
    from crowdcage_app.edit.session import EditSession
    from crowdcage_app.scene.samples import march

    session = EditSession(march())
    session.lasso([[0, -10], [20, -10], [20, 10], [0, 10]])
    scene = session.scene
    snap = scene.snapshot()
    assert records_equal(snap, scene)
    assert snap.cages[0] is scene.cages[0]
    assert not np.shares_memory(snap.points, scene.points)
    assert not np.shares_memory(snap.times, scene.times)
    scene.points[0] += 1.0
    assert not records_equal(snap, scene)
