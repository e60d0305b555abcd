"""What keeps collision avoidance's cost growing with the crowd, not its square: the
compiled kernels against plain numpy, the neighbour search against looking at
everyone, in-place retiming and the speed bound, on real pedestrians and the crossing."""

import numpy as np
import pytest

from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.samples import crossing, crossing_1000
from crowdcage_app.solve import collision_kernels
from crowdcage_app.solve.collision_cages import max_speed, motion_at, near_characters
from crowdcage_app.solve.collision_detect import Tracks

from conftest import SAMPLE_SCENES, TRAJECTORIES


@pytest.fixture(scope="module")
def students():
    scene = import_trajectories(TRAJECTORIES / "ucy_univ" / "students003.txt").scene
    return Tracks.build(scene.points, scene.times, scene.offsets)


@pytest.fixture(scope="module")
def crossing_tracks():
    scene = load_scene(SAMPLE_SCENES / "crossing.crowd")
    return Tracks.build(scene.points, scene.times, scene.offsets)


def test_interpolation_is_np_interp_per_character_with_the_ends_held(students):
    rng = np.random.default_rng(0)
    chars = rng.integers(0, students.n_characters, 5000)
    t = rng.uniform(students.times.min() - 5, students.times.max() + 5, 5000)
    positions, present = students.at(chars, t)
    for c in np.unique(chars)[:60]:
        rows = slice(students.offsets[c], students.offsets[c + 1])
        mine = chars == c
        for axis in (0, 1):
            expected = np.interp(t[mine], students.times[rows], students.points[rows, axis])
            assert np.allclose(positions[mine, axis], expected, rtol=0, atol=1e-9)
        first, last = students.times[rows][[0, -1]]
        assert (present[mine] == ((t[mine] >= first) & (t[mine] <= last))).all()
    # Broadcast shapes come back as they went in.
    grid, inside = students.at(np.arange(4)[None, :], t[:3, None])
    assert grid.shape == (3, 4, 2) and inside.shape == (3, 4)


def test_retimed_tracks_find_the_same_frames_as_tracks_built_anew(crossing_tracks):
    points, times = crossing_tracks.points.copy(), crossing_tracks.times.copy()
    live = Tracks.build(points, times, crossing_tracks.offsets, headroom=3.0)
    rng = np.random.default_rng(1)
    for c in rng.choice(live.n_characters, 12, replace=False):
        rows = slice(live.offsets[c], live.offsets[c + 1])
        # A wait of up to 3 s, caught up again: later, still increasing.
        lag = 3.0 * np.sin(np.linspace(0, np.pi, rows.stop - rows.start)) ** 2
        times[rows] = times[rows] + lag * 0.9
        live.retimed(int(c))
    fresh = Tracks.build(points, times, crossing_tracks.offsets)
    chars = rng.integers(0, live.n_characters, 20000)
    t = rng.uniform(times.min() - 1, times.max() + 4, 20000)
    a, pa = live.at(chars, t)
    b, pb = fresh.at(chars, t)
    assert np.array_equal(a, b) and np.array_equal(pa, pb)


def _shortfall_everyone(mine, theirs, count, keep):
    """Clearance missed below ``keep``, every level against every other that counts."""
    gap = np.hypot(*np.moveaxis(mine[:, :, None, :] - theirs[:, None, :, :], -1, 0))
    return (np.maximum(0.0, keep - gap) * count[:, None, :]).sum(axis=2)


def test_shortfall_is_what_comparing_every_level_with_everyone_gives():
    rng = np.random.default_rng(2)
    steps, levels, others = 40, 55, 30
    # Lane levels: a straight line across the heading at each step (bends 0).
    centre = np.c_[np.linspace(0, 8, steps), np.zeros(steps)]
    across = np.linspace(-1.35, 1.35, levels)
    mine = centre[:, None, :] + across[None, :, None] * np.array([0.0, 1.0])
    theirs = centre[:, None, :] + rng.uniform(-2.0, 2.0, (steps, others, 2))
    count = rng.random((steps, others)) < 0.8
    got = collision_kernels.shortfall(mine, theirs, count, 0.55, 4, 0.2)
    assert np.allclose(got, _shortfall_everyone(mine, theirs, count, 0.55), rtol=0, atol=1e-12)
    assert (got > 0).any() and (got == 0).any()


def test_near_characters_miss_nobody_that_looking_at_everyone_finds(students, crossing_tracks):
    for tracks in (students, crossing_tracks):
        rng = np.random.default_rng(3)
        k = rng.choice(len(tracks.times), 200, replace=False)
        t, centre = tracks.times[k], tracks.points[k] + rng.normal(0, 0.5, (200, 2))
        reach, window = rng.uniform(0.5, 4.0, 200), 0.5
        event, char = near_characters(tracks, t, centre, reach, window, max_speed(tracks))
        found = set(zip(event.tolist(), char.tolist()))
        assert np.all(np.diff(event) >= 0)
        everyone = np.arange(tracks.n_characters)[None, :]
        # Every character, sampled densely over the window around each query.
        for offset in np.linspace(-window, window, 9):
            p, _ = tracks.at(everyone, (t + offset)[:, None])
            e, c = np.nonzero(np.hypot(*np.moveaxis(p - centre[:, None, :], -1, 0))
                              <= reach[:, None])
            assert set(zip(e.tolist(), c.tolist())) <= found
        # And the positions motion_at gives the cages (the window's ends clipped to
        # each track).
        p, before, after, *_ = motion_at(tracks, everyone, t[:, None], window)
        for q in (p, before, after):
            e, c = np.nonzero(np.hypot(*np.moveaxis(q - centre[:, None, :], -1, 0))
                              <= reach[:, None])
            assert set(zip(e.tolist(), c.tolist())) <= found
        # It is a short list, not everyone.
        assert len(found) < 0.2 * len(t) * tracks.n_characters


def test_the_speed_bound_updated_where_points_moved_stays_a_bound(crossing_tracks):
    points = crossing_tracks.points.copy()
    tracks = Tracks.build(points, crossing_tracks.times, crossing_tracks.offsets)
    bound = max_speed(tracks)
    steps = np.diff(points, axis=0) / np.diff(tracks.times)[:, None]
    inside = np.ones(len(steps), dtype=bool)
    inside[tracks.offsets[1:-1] - 1] = False
    assert bound == pytest.approx(np.hypot(*steps[inside].T).max())
    rng = np.random.default_rng(4)
    for _ in range(5):
        rows = np.unique(rng.choice(len(points), 300, replace=False))
        points[rows] += rng.normal(0, 0.3, (len(rows), 2))
        bound = max(bound, max_speed(tracks, rows))
        assert bound >= max_speed(tracks) - 1e-12


def test_the_1000_walker_crossing_is_the_crossing_ten_times_over():
    small, large = crossing(), crossing_1000()
    assert small.n_characters == 100 and large.n_characters == 1000
    assert large.n_points == 1000 * (46 * 30 + 1)
    sides = large.metadata["directions"]
    assert sorted(len(v) for v in sides.values()) == [250] * 4
    # Everyone walks about 60 m.
    step = np.hypot(*np.diff(large.points, axis=0).T)
    step[large.offsets[1:-1] - 1] = 0.0
    walked = np.add.reduceat(step, large.offsets[:-1])
    assert 55 < np.median(walked) < 65
    with pytest.raises(ValueError, match="per_side must be in"):
        crossing(per_side=0)
