"""The yield stage: walkers plan their pace and lane around each other, first come first served."""

import numpy as np
import pytest

from crowdcage_app.solve.collision_detect import Tracks, detect_collisions
from crowdcage_app.solve.collision_zipper import ZipperParams, best_path, near_pairs, zipper

from test_collisions import make_scene, straight

PARAMS = ZipperParams()


def run(scene, radius=0.5, walkers=None):
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    neighbours = near_pairs(tracks, radius, PARAMS)
    if walkers is None:
        walkers = np.flatnonzero(np.isfinite(neighbours.z0))
    plan = zipper(tracks, radius, np.asarray(walkers), neighbours, PARAMS)
    return neighbours, plan, Tracks.build(plan.points, plan.times, scene.offsets)


def most(values, scene):
    """Per character, the largest of ``values (P,)``."""
    return np.array([values[scene.frames(c)].max() for c in range(scene.n_characters)])


def rates_within_bounds(plan, scene):
    ratio = np.delete(np.diff(plan.times) / np.diff(scene.times), scene.offsets[1:-1] - 1)
    return (ratio.min() >= 1 / max(PARAMS.rates) - 1e-9 and ratio.max() <= 1 / min(PARAMS.rates) + 1e-9
            and (ratio > 0).all())


def test_the_later_of_two_crossing_walkers_waits_just_enough_and_catches_up():
    # East and north through the origin; north arrives 0.2 s later.
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0)], fps=30.0)
    neighbours, plan, after = run(scene)
    assert neighbours.z0[0] < neighbours.z0[1]            # east reaches the conflict first
    waits = most(plan.lag, scene)
    assert waits[0] == 0.0 and 0.2 < waits[1] < 1.0       # r sqrt 2 / v = 0.54 s, less the 0.2
    assert len(detect_collisions(after, 0.5)) == 0
    assert rates_within_bounds(plan, scene)
    assert np.array_equal(after.times[scene.frames(0)], scene.times[scene.frames(0)])
    # Back on time before its track ends: the last frame keeps its time.
    assert after.times[scene.offsets[2] - 1] == scene.times[scene.offsets[2] - 1]


def test_two_crossing_files_zipper_merge_instead_of_one_waiting_for_the_other():
    # Two files of six, 1.1 m apart, crossing at right angles and arriving together:
    # the crossing needs 1.41 m gaps at r = 0.5, so some must wait.
    east = [straight((-8.0 - 1.1 * k, 0.0), (1.3, 0.0), 24.0) for k in range(6)]
    north = [straight((0.0, -8.3 - 1.1 * k), (0.0, 1.3), 24.0) for k in range(6)]
    scene = make_scene(east + north, fps=30.0)
    _, plan, after = run(scene)
    assert len(detect_collisions(after, 0.5)) == 0
    assert rates_within_bounds(plan, scene)
    # Who passes the origin when: the files interleave, walker by walker.
    passing = []
    for c in range(12):
        p = after.points[scene.frames(c)]
        k = np.argmin(np.hypot(p[:, 0], p[:, 1]))
        passing.append((after.times[scene.frames(c)][k], "E" if c < 6 else "N"))
    order = "".join(side for _, side in sorted(passing))
    changes = sum(a != b for a, b in zip(order, order[1:]))
    assert changes >= 7, order                            # one file after the other: 1
    waits = most(plan.lag, scene)
    assert (waits[:6] > 0.2).sum() >= 2 and (waits[6:] > 0.2).sum() >= 2   # both share it
    assert waits.max() < 2.5


def test_an_oncoming_walker_passes_in_a_lane_on_its_right_without_waiting():
    # West-bound comes 0.1 m to the north of the east-bound one's line: keeping to its
    # right it passes to the north (its left normal points south).
    scene = make_scene([straight((-6.0, 0.0), (1.3, 0.0), 10.0),
                        straight((6.0, 0.1), (-1.3, 0.0), 10.0)], fps=30.0)
    _, plan, after = run(scene)
    assert len(detect_collisions(after, 0.5)) == 0
    assert most(plan.lag, scene).max() < 0.1
    assert np.abs(plan.lane[scene.frames(0)]).max() < 1e-9     # planned first: keeps its lane
    assert plan.lane[scene.frames(1)].min() < -0.3
    assert np.abs(plan.lane).max() <= PARAMS.max_offset + 1e-9
    # Back in their lanes at the ends of their tracks.
    assert plan.lane[scene.offsets[:-1]].tolist() == [0.0, 0.0]
    assert plan.lane[scene.offsets[1:] - 1].tolist() == [0.0, 0.0]


def test_characters_outside_the_plan_keep_their_motion_and_the_others_avoid_them():
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0)], fps=30.0)
    _, plan, after = run(scene, walkers=[0])              # the later one may not change
    frames = scene.frames(1)
    assert np.array_equal(plan.times[frames], scene.times[frames])
    assert np.array_equal(plan.points[frames], scene.points[frames])
    frames = scene.frames(0)                              # it waits or steps aside
    assert max(plan.lag[frames].max(), np.abs(plan.lane[frames]).max()) > 0.2
    assert len(detect_collisions(after, 0.5)) == 0


def test_best_path_is_the_least_cost_walk_with_its_moves_changing_one_level_at_a_time():
    rng = np.random.default_rng(3)
    steps, levels = 7, 6
    cost = rng.uniform(0, 1, (steps, levels))
    moves = np.array([-1, 0, 1])
    final = rng.uniform(0, 1, levels)
    path = best_path(cost, moves, 0.3, 2, final)

    def total(p):
        step = np.diff(p)
        return (cost[np.arange(1, steps), p[1:]].sum() + final[p[-1]]
                + 0.3 * np.abs(np.diff(np.r_[0, step])).sum())

    # Brute force over every walk from level 2 (moves in -1..1, changing by one at a time).
    best = np.inf
    for code in np.ndindex(*(3,) * (steps - 1)):
        step = np.array(code) - 1
        if np.abs(np.diff(np.r_[0, step])).max() > 1:
            continue
        p = np.r_[2, 2 + np.cumsum(step)]
        if p.min() < 0 or p.max() >= levels:
            continue
        best = min(best, total(p))
    assert path[0] == 2 and total(path) == pytest.approx(best)


@pytest.mark.parametrize("wait, waits, steps_aside", [(0.01, True, False), (100.0, False, True)])
def test_the_price_of_waiting_decides_between_waiting_and_stepping_aside(wait, waits, steps_aside):
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0)], fps=30.0)
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    params = ZipperParams(wait=wait)
    neighbours = near_pairs(tracks, 0.5, params)
    plan = zipper(tracks, 0.5, np.array([0, 1]), neighbours, params)
    assert len(detect_collisions(Tracks.build(plan.points, plan.times, scene.offsets), 0.5)) == 0
    later = scene.frames(1)
    assert (plan.lag[later].max() > 0.2) == waits
    assert (np.abs(plan.lane[later]).max() > 0.2) == steps_aside


def test_a_crowd_where_everyone_meets_everyone_is_not_planned():
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0)], fps=30.0)
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    neighbours = near_pairs(tracks, 0.5, PARAMS)
    walkers = np.array([0, 1])
    assert zipper(tracks, 0.5, walkers, neighbours, PARAMS, before=1) is not None
    assert zipper(tracks, 0.5, walkers, neighbours, PARAMS,
                  before=int(PARAMS.crowded * 2) + 1) is None


@pytest.mark.parametrize("duration", [0.0, 0.1])
def test_a_walker_present_for_a_step_or_less_plans_without_a_crash(duration):
    """One frame, or two a step apart, on a walker's path (the town's zara pieces had
    them: an IndexError, then a spline through one point).  One frame has nothing to
    plan and keeps its animation; two are planned like anyone."""
    scene = make_scene([straight((-8.0, 0.0), (1.3, 0.0), 14.0),
                        straight((0.0, -8.26), (0.0, 1.3), 14.0),
                        straight((-1.5, 0.1), (1.0, 0.0), duration, t0=5.0)], fps=10.0)
    _, plan, _ = run(scene)
    lone = scene.frames(2)
    assert (np.diff(plan.times[lone]) > 0).all()
    if duration == 0.0:
        assert np.array_equal(plan.times[lone], scene.times[lone])
        assert np.array_equal(plan.points[lone], scene.points[lone])
