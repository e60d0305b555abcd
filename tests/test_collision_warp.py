"""The yield stage: who waits where groups cross, found from the trajectories alone."""

import numpy as np

from crowdcage_app.solve.collision_detect import Tracks, detect_collisions
from crowdcage_app.solve.collision_warp import (YieldParams, shift_conflicts, yield_delays,
                                                yield_times)

from test_collisions import make_scene, straight

PARAMS = YieldParams()


def run(scene, radius=0.5):
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    conflicts = shift_conflicts(tracks, radius, PARAMS)
    delay = yield_delays(conflicts, np.zeros(scene.n_characters, dtype=bool), PARAMS)
    times = yield_times(tracks, delay, conflicts.z0, conflicts.z1, PARAMS)
    return conflicts, delay, Tracks.build(scene.points, times, scene.offsets)


def test_the_later_of_two_crossing_walkers_waits_just_enough_and_catches_up():
    # East and north through the origin; north arrives 0.2 s later.
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0)], fps=30.0)
    conflicts, delay, warped = run(scene)
    assert conflicts.crossing.all() and not conflicts.follows.any()
    assert delay[0] == 0.0 and 0.0 < delay[1] < 1.0
    assert len(detect_collisions(warped, 0.5)) == 0
    ratio = np.delete(np.diff(warped.times) / np.diff(scene.times), scene.offsets[1:-1] - 1)
    assert ratio.min() >= PARAMS.catch_up - 1e-9 and ratio.max() <= PARAMS.slow_down + 1e-9
    assert np.array_equal(warped.times[scene.frames(0)], scene.times[scene.frames(0)])
    assert warped.times[0] == scene.times[0]


def test_a_follower_waits_at_least_as_long_as_the_walker_ahead():
    crossing = straight((0.0, -7.7), (0.0, 1.3), 14.0)   # first at the origin
    leader = straight((-7.9, 0.0), (1.3, 0.0), 14.0)
    follower = straight((-9.1, 0.0), (1.3, 0.0), 14.0)
    scene = make_scene([crossing, leader, follower], fps=30.0)
    conflicts, delay, warped = run(scene)
    assert conflicts.follows[(conflicts.c == 2) & (conflicts.d == 1)].all()
    assert delay[1] > 0 and delay[2] >= delay[1]
    assert len(detect_collisions(warped, 0.5)) == 0


def test_head_on_walkers_are_left_to_the_cages():
    scene = make_scene([straight((-6.0, 0.0), (1.3, 0.0), 10.0),
                        straight((6.0, 0.1), (-1.3, 0.0), 10.0)], fps=30.0)
    conflicts, delay, warped = run(scene)
    assert len(conflicts.c) == 0 and np.isnan(conflicts.z0).all()
    assert (delay == 0).all() and np.array_equal(warped.times, scene.times)
