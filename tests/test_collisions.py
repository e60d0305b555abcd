"""Collision avoidance (section 6): detection at the frame rate, local cages, obstacles,
overlapping cages, time warps, the report, and clear refusals."""

import numpy as np
import pytest
import shapely

from crowdcage_app.edit.collision_edit import (Cancelled, CollisionError,
                                               avoid_collisions, bench_collisions,
                                               resolve_cage_overlap, summary)
from crowdcage_app.edit.commands import ReplacePaths
from crowdcage_app.edit.history import History
from crowdcage_app.edit.session import EditSession
from crowdcage_app.geometry.cage_build import make_cage
from crowdcage_app.geometry.mvc import mean_value_coordinates
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import Obstacles, Scene, SceneError, records_equal
from crowdcage_app.scene.validate import first_time_reversal, validate
from crowdcage_app.solve.collision_detect import (ObstacleField, Tracks, closest_approach,
                                                  detect_collisions)
from crowdcage_app.solve.collision_cages import CagePlan, RelaxParams, cage_displacement

from conftest import SAMPLE_SCENES, TRAJECTORIES

CROSSING = SAMPLE_SCENES / "crossing.crowd"


# -- helpers ------------------------------------------------------------------------------
def make_scene(paths, fps=10.0, obstacles=()):
    """A scene from ``(p(s), duration, t0)`` per character, sampled at ``fps``."""
    points, times, sizes = [], [], []
    for path, duration, t0 in paths:
        s = np.arange(int(round(duration * fps)) + 1) / fps
        points.append(path(s))
        times.append(t0 + s)
        sizes.append(len(s))
    n = len(paths)
    return validate(Scene(names=[f"w{k}" for k in range(n)], ids=np.arange(100, 100 + n),
                          fps=np.full(n, float(fps)),
                          offsets=np.r_[0, np.cumsum(sizes)].astype(np.int64),
                          points=np.concatenate(points), times=np.concatenate(times),
                          obstacles=Obstacles.from_polygons([np.asarray(o, float) for o in obstacles])))


def straight(start, velocity, duration, t0=0.0):
    start, velocity = np.asarray(start, float), np.asarray(velocity, float)
    return (lambda s: start + s[:, None] * velocity), duration, t0


def close_pairs(scene, points, times, radius):
    """Pairs closer than ``radius`` at some frame time of either, found without the module under test.

    Every frame of each character is checked against every other character linearly
    interpolated onto its time (while present): exactly the frame times of each pair,
    also once time warps have taken the characters off a shared clock.
    """
    frames = [np.arange(scene.offsets[c], scene.offsets[c + 1]) for c in range(scene.n_characters)]
    pairs = set()
    for c, fc in enumerate(frames):
        t = times[fc]
        for d, fd in enumerate(frames):
            if d == c or times[fd[-1]] < t[0] or times[fd[0]] > t[-1]:
                continue
            present = (t >= times[fd[0]]) & (t <= times[fd[-1]])
            x = np.interp(t[present], times[fd], points[fd, 0])
            y = np.interp(t[present], times[fd], points[fd, 1])
            if (np.hypot(points[fc[present], 0] - x, points[fc[present], 1] - y) < radius).any():
                pairs.add((min(c, d), max(c, d)))
    return pairs


def turning_change(scene, points):
    """Per character, the largest change of turning angle between consecutive segments."""
    out = []
    for c in range(scene.n_characters):
        step = np.diff(points[scene.frames(c)], axis=0)
        heading = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
        out.append(np.abs(np.diff(np.diff(heading))).max())
    return np.array(out)


def one_line(excinfo):
    message = str(excinfo.value)
    assert message and "\n" not in message


@pytest.fixture(scope="module")
def crossing():
    return load_scene(CROSSING)


@pytest.fixture(scope="module", params=["spatial", "auto"])
def crossing_resolved(crossing, request):
    before = crossing.copy()
    points, times, report = avoid_collisions(crossing, 0.3, strategy=request.param)
    assert records_equal(crossing, before), "the input scene must not change"
    return points, times, report


@pytest.fixture(scope="module")
def hermes():
    return import_trajectories(TRAJECTORIES / "hermes_juelich" / "bo-360-160-160.txt").scene


@pytest.fixture(scope="module")
def students():
    return import_trajectories(TRAJECTORIES / "ucy_univ" / "students003.txt").scene


# -- detection ----------------------------------------------------------------------------
def test_closest_approach_is_the_papers_t_min_with_the_per_vertex_fallback():
    # Crossing at t = 0.5 (inside the segments): distance 0 there.
    t, d = closest_approach(np.array([[0.0, -1.0]]), np.array([[0.0, 2.0]]),
                            np.array([[-1.0, 0.0]]), np.array([[2.0, 0.0]]))
    assert t[0] == pytest.approx(0.5) and d[0] == pytest.approx(0.0)
    # Moving apart: the minimiser is at t < 0, so the nearer vertex (t = 0) decides.
    t, d = closest_approach(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]),
                            np.array([[-0.5, 0.0]]), np.array([[-1.0, 0.0]]))
    assert t[0] == 0.0 and d[0] == pytest.approx(0.5)


def test_detection_finds_exactly_the_pairs_closer_than_r_at_the_frame_rate(students):
    tracks = Tracks.build(students.points, students.times, students.offsets)
    for radius in (0.3, 0.5):
        found = detect_collisions(tracks, radius)
        pairs = {tuple(p) for p in found.pairs().tolist()}
        assert pairs == close_pairs(students, students.points, students.times, radius)
        assert (found.d_min < radius).all() and (found.t_start <= found.t_min).all()
        assert (found.t_min <= found.t_end).all()


def test_detection_sees_tracks_that_meet_only_at_one_instant_on_a_clock_tick():
    # One walker ends at t = 5 s exactly where the other starts then.
    scene = make_scene([straight((0, 0), (1, 0), 5.0), straight((5.1, 0), (0, 1), 5.0, t0=5.0)])
    found = detect_collisions(Tracks.build(scene.points, scene.times, scene.offsets), 0.5)
    assert len(found) == 1 and found.t_min[0] == pytest.approx(5.0)
    assert found.d_min[0] == pytest.approx(0.1)


# -- the crossing sample (Figure 8) --------------------------------------------------------
def test_crossing_sample_ends_collision_free_at_the_frame_rate(crossing, crossing_resolved):
    points, times, report = crossing_resolved
    assert len(close_pairs(crossing, crossing.points, crossing.times, 0.3)) == 422
    assert close_pairs(crossing, points, times, 0.3) == set()
    assert report["converged"] and report["collisions"]["left"] == 0
    assert report["collisions"]["found"] == report["collisions"]["fixed"] == 422
    assert report["pairs_closer_than_r_after"] == 0


def test_crossing_paths_stay_smooth_and_timing_is_unchanged(crossing, crossing_resolved):
    points, times, report = crossing_resolved
    if report["strategy"] == "spatial":
        assert np.array_equal(times, crossing.times)
    else:
        assert first_time_reversal(times, crossing.offsets) is None
        ratio = np.delete(np.diff(times) / np.diff(crossing.times), crossing.offsets[1:-1] - 1)
        assert ratio.min() >= 0.3 and ratio.max() <= 3.0    # the temporal snapback range
    before, after = turning_change(crossing, crossing.points), turning_change(crossing, points)
    # No kink: the turning angle changes by at most ~4 degrees from one frame to the next
    # (before: 0.3 degrees), and for a typical character about as little as before.
    assert after.max() < 0.07 and after.max() < 10 * before.max()
    assert np.median(after / before) < 2.0
    # Nobody stops or turns back in space: every frame step keeps most of its length.
    ratio = min((np.hypot(*np.diff(points[crossing.frames(c)], axis=0).T)
                 / np.hypot(*np.diff(crossing.points[crossing.frames(c)], axis=0).T)).min()
                for c in range(crossing.n_characters))
    assert ratio > 0.4
    # And nobody walks through the walls.
    walls = shapely.union_all([shapely.Polygon(crossing.obstacles.polygon(o))
                               for o in range(len(crossing.obstacles))])
    assert not shapely.contains_xy(walls, points[:, 0], points[:, 1]).any()
    assert report["deviation"]["max_m"] < 2.0 and report["deviation"]["mean_m"] < 0.2


def test_the_report_names_every_collision_and_choice(crossing, crossing_resolved):
    _, _, report = crossing_resolved
    ids = set(crossing.ids.tolist())
    assert len(report["found"]) == 422 and report["left_list"] == []
    first = report["found"][0]
    assert {first["a"], first["b"]} <= ids and first["t_start"] <= first["t_min"] <= first["t_end"]
    choices = report["choices"]
    assert {c["strategy"] for c in choices} <= {"spatial", "temporal", "cleared", "yield"}
    for outcome in ("spatial", "temporal", "cleared", "yield"):
        assert report["strategy_counts"][outcome] == sum(c["strategy"] == outcome for c in choices)
    assert all(np.asarray(c["cages"]).shape == (2, 4, 2) for c in choices if c["strategy"] == "spatial")
    assert all(c["slowed"] in ids and c["delay_s"] > 0 for c in choices
               if c["strategy"] in ("temporal", "yield"))
    # Only auto lets groups yield to each other, before any cage, and at r = 0.3 it does
    # not: pushing alone clears the crossing within 1.5 m (issue 14).
    assert report["strategy_counts"]["yield"] == 0
    if report["strategy"] == "auto":
        assert report["auto"] == {"chosen": "push", "max_push_m": 1.5, "wait_cost": 1.0,
                                  "push_trial": {"iterations": report["iterations"],
                                                 "abandoned": False}}
        assert report["waits"]["max_s"] == 0.0 and report["deviation"]["max_m"] <= 1.5
    assert 1 <= report["iterations"] <= 50 and report["wall_ms"] > 0
    warps = report["strategy_counts"]["temporal"] + report["strategy_counts"]["yield"]
    assert (report["time_shift"]["max_s"] == 0.0) == (warps == 0)


def test_a_translated_rectangle_moves_its_points_through_their_mvc_by_the_translation(
        crossing_resolved):
    # The module moves enclosed points by the cage translation directly: MVC reproduce
    # affine maps, so that is exactly what mvc @ (cage + d) gives.
    cage = np.asarray(next(c["cages"][0] for c in crossing_resolved[2]["choices"]
                           if c["strategy"] == "spatial"))
    rng = np.random.default_rng(1)
    weights = rng.dirichlet(np.ones(4), 50)
    inside = weights @ cage
    d = np.array([0.1, -0.07])
    assert np.allclose(mean_value_coordinates(inside, cage) @ (cage + d), inside + d, atol=1e-12)


def test_crossing_at_half_a_metre_is_cleared_once_walkers_plan_pace_and_lanes(crossing):
    # Files 1 m apart are too dense for a walker to be pushed through at r = 0.5
    # (it needs 2 r / cos 45 deg = 1.41 m): the cages alone leave collisions, auto
    # lets the walkers plan their pace and lanes first (solve/collision_zipper.py).
    points, times, report = avoid_collisions(crossing, 0.5)
    assert report["strategy"] == "auto" and report["strategy_counts"]["yield"] > 0
    assert report["converged"] and report["pairs_closer_than_r_after"] == 0
    assert close_pairs(crossing, points, times, 0.5) == set()
    assert report["collisions"]["found"] == report["collisions"]["fixed"] == 559
    assert first_time_reversal(times, crossing.offsets) is None
    ratio = np.delete(np.diff(times) / np.diff(crossing.times), crossing.offsets[1:-1] - 1)
    assert ratio.min() >= 1 / 1.3 - 1e-9 and ratio.max() <= 1 / 0.4 + 1e-9   # the plan's rates
    # Issue 14's figures (README): waits were up to 11.5 s (mean 5.3 s among those
    # who waited) and paths moved up to 3.2 m with the first-come yield stage.  Its
    # targets: every wait <= 3 s, mean <= 1.5 s and paths <= 1.5 m (waits up to 4 s
    # reached 3.96 s).
    assert report["waits"]["max_s"] <= 3.0 + 1e-9 and report["waits"]["mean_waiting_s"] <= 1.5
    assert report["deviation"]["max_m"] <= 1.5
    # Side-steps turn a heading faster than the cages' blends (0.07 rad a frame): most
    # walkers stay under 0.2, a few reach 0.58 (side-stepping while they slow down).
    turning = turning_change(crossing, points)
    assert np.median(turning) < 0.15 and turning.max() < 0.8
    walls = shapely.union_all([shapely.Polygon(crossing.obstacles.polygon(o))
                               for o in range(len(crossing.obstacles))])
    assert shapely.distance(walls, shapely.points(points)).min() >= 0.5 - 1e-9


# -- real data -----------------------------------------------------------------------------
@pytest.mark.parametrize("name, expected", [("hermes", 631), ("students", 354)])
def test_real_crowds_are_resolved_at_half_a_metre(name, expected, request):
    scene = request.getfixturevalue(name)
    before = close_pairs(scene, scene.points, scene.times, 0.5)
    points, times, report = avoid_collisions(scene, 0.5, strategy="spatial")
    assert report["collisions"]["found"] == expected
    assert report["pairs_closer_than_r_before"] == len(before) > 250
    assert close_pairs(scene, points, times, 0.5) == set()
    assert report["converged"] and report["collisions"]["left"] == 0
    # A local fix: most points stay where they were.
    assert report["deviation"]["mean_m"] < 0.2 and report["deviation"]["max_m"] < 1.0


@pytest.mark.parametrize("name", ["hermes", "students"])
def test_auto_clears_real_crowds_by_pushing_alone_so_nobody_waits(name, request):
    """Issue 14: where pushing alone clears within ``max_push`` (1.5 m), nobody waits."""
    scene = request.getfixturevalue(name)
    points, times, report = avoid_collisions(scene, 0.5, strategy="auto")
    assert report["auto"]["chosen"] == "push" and report["converged"]
    assert np.array_equal(times, scene.times) and report["waits"]["waiting"] == 0
    assert close_pairs(scene, points, times, 0.5) == set()
    assert report["deviation"]["max_m"] <= 1.5


# -- obstacles -----------------------------------------------------------------------------
WALL = [[-1.0, -1.5], [1.0, -1.5], [1.0, 1.5], [-1.0, 1.5]]


def walkers_into_a_wall():
    """Six walkers, two ranks of three, heading straight through a 2 x 3 m block."""
    return make_scene([straight((-10.0 - 1.2 * i, -1.0 + 1.0 * j), (1.3, 0.0), 16.0)
                       for i in range(2) for j in range(3)], obstacles=[WALL])


@pytest.mark.parametrize("obstacles_only", [True, False])
def test_a_crowd_walked_into_a_wall_comes_out_around_it(obstacles_only):
    scene = walkers_into_a_wall()
    wall = shapely.Polygon(WALL)
    assert shapely.contains_xy(wall, *scene.points.T).sum() > 50
    points, times, report = avoid_collisions(scene, 0.5, obstacles_only=obstacles_only)
    assert not shapely.contains_xy(wall, *points.T).any()
    assert shapely.distance(wall, shapely.points(points)).min() >= 0.5
    assert report["obstacles"]["runs_pushed"] >= 6 and report["obstacles"]["points_left"] == 0
    if not obstacles_only:
        assert close_pairs(scene, points, times, 0.5) == set()
    # Around it, not through a kink: each walker swerves smoothly and keeps walking.
    assert turning_change(scene, points).max() < 0.1
    assert np.array_equal(times, scene.times)


def test_box_distance_is_a_lower_bound_of_the_obstacle_distance():
    field = ObstacleField.build(np.array(WALL + [[3.0, 0.0], [5.0, 0.0], [4.0, 2.0]]),
                                np.array([0, 4, 7]), 0.5)
    p = np.random.default_rng(3).uniform(-4.0, 7.0, (2000, 2))
    walls = shapely.union_all([shapely.Polygon(WALL), shapely.Polygon([[3, 0], [5, 0], [4, 2]])])
    exact = shapely.distance(walls, shapely.points(p))
    bound = field.box_distance(p)
    assert (bound <= exact + 1e-12).all()
    assert (bound[shapely.contains_xy(walls, p[:, 0], p[:, 1])] == 0.0).all()
    assert bound[exact > 2.0].min() > 0.5        # far points are told apart cheaply


def one_cage(members, delta, t0=4.0, t1=5.0, ramp=0.5):
    """A CagePlan of one cage holding ``members`` and translating by ``delta``."""
    k = len(members)
    return CagePlan(char=np.asarray(members), cage=np.zeros(k, dtype=np.int64),
                    delta=np.array([delta], float), axis=np.array([[1.0, 0.0]]),
                    t0=np.array([t0]), t1=np.array([t1]), ramp=np.array([ramp]),
                    members=np.array([k]))


def displacement(tracks, *args, **kwargs):
    """:func:`cage_displacement` of every path point, ``(P, 2)``: zero where no cage holds it."""
    rows, shift, _ = cage_displacement(tracks, *args, **kwargs)
    out = np.zeros_like(tracks.points)
    out[rows] = shift
    return out


def test_a_push_back_along_the_walk_is_cut_so_the_walker_keeps_half_its_speed():
    scene = make_scene([straight((0.0, 0.0), (1.3, 0.0), 10.0)], fps=30.0)
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    plan = one_cage([0], (-0.3, 0.2))
    free = displacement(tracks, plan)
    held = displacement(tracks, plan, walk=tracks, progress=0.5)
    inside = (scene.times >= 4.0) & (scene.times <= 5.0)
    assert np.allclose(free[inside], [-0.3, 0.2])
    # Half of the push along the walk would still slow it below half its speed: a
    # quarter of it, and all of the sideways part.
    assert np.allclose(held[inside], [-0.075, 0.2])
    speed = np.diff(scene.points[:, 0] + held[:, 0]) / np.diff(scene.times)
    assert speed.min() >= 0.5 * 1.3 - 1e-9 and np.diff(scene.points[:, 0] + free[:, 0]).min() < 0


def test_a_push_towards_a_wall_is_cut_so_no_frame_comes_too_near():
    wall = [[-2.0, -2.0], [12.0, -2.0], [12.0, 0.0], [-2.0, 0.0]]
    scene = make_scene([straight((0.0, 1.0), (1.3, 0.0), 8.0), straight((0.0, 9.0), (1.3, 0.0), 8.0)],
                       obstacles=[wall])
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    field = ObstacleField.build(scene.obstacles.points, scene.obstacles.offsets, 0.5)
    shift = displacement(tracks, one_cage([0, 1], (0.0, -0.8)), field=field)
    near, far = scene.frames(0), scene.frames(1)
    inside = (scene.times[near] >= 4.0) & (scene.times[near] <= 5.0)
    assert np.allclose(shift[near][inside], [0.0, -0.4])       # half keeps 0.5 m from the wall
    assert np.allclose(shift[far][inside], [0.0, -0.8])        # nothing near: the whole push
    moved = scene.points + shift
    assert shapely.distance(shapely.Polygon(wall), shapely.points(moved)).min() >= 0.5 - 1e-9


# -- overlapping cages ---------------------------------------------------------------------
def test_two_groups_laid_over_each_other_end_collision_free():
    east = [straight((-10.4 - i, -1.0 + j), (1.3, 0.0), 16.0) for i in range(3) for j in range(3)]
    north = [straight((-1.0 + j, -10.4 - i), (0.0, 1.3), 16.0) for i in range(3) for j in range(3)]
    scene = make_scene(east + north + [straight((30.0, 30.0), (1.0, 0.0), 16.0)])
    owner = scene.point_character()
    for name, group in (("east", range(9)), ("north", range(9, 18))):
        points = np.flatnonzero(np.isin(owner, list(group)))
        scene.cages.append(make_cage(name, "spatial", scene.points, points, offsets=scene.offsets))
    assert len(close_pairs(scene, scene.points, scene.times, 0.5)) > 10
    before = scene.copy()
    points, times, report = resolve_cage_overlap(scene, ["east", "north"], 0.5, keep="merged")
    assert records_equal(scene, before)
    assert close_pairs(scene, points, times, 0.5) == set()
    assert np.array_equal(points[scene.frames(18)], scene.points[scene.frames(18)])
    assert report["cages"]["keep"] == "merged" and report["cages"]["cage_ids"] == ["east", "north"]
    assert report["cages"]["point_indices"] == np.flatnonzero(owner < 18).tolist()
    assert set(report["stale_cages"]) == {"east", "north"}
    _, _, kept = resolve_cage_overlap(scene, ["east", "north"], 0.5)
    assert kept["cages"]["keep"] == "original"


@pytest.mark.parametrize("ids, message", [(["east"], "at least two"), (["east", "nope"], "no cage"),
                                          (["east", "east"], "at least two")])
def test_bad_overlaps_are_refused(ids, message):
    scene = make_scene([straight((0, 0), (1, 0), 2.0), straight((0, 1), (1, 0), 2.0)])
    scene.cages.append(make_cage("east", "spatial", scene.points, np.arange(5), offsets=scene.offsets))
    with pytest.raises(CollisionError, match=message) as excinfo:
        resolve_cage_overlap(scene, ids, 0.5)
    one_line(excinfo)


# -- time warps ----------------------------------------------------------------------------
def head_on_pair():
    """a walks east along y = 0; b comes west along y = 0.1 and turns north at x = 0."""
    turn_at = 6.0 / 1.3

    def b(s):
        return np.c_[np.where(s < turn_at, 6.0 - 1.3 * s, 0.0),
                     0.1 + np.where(s < turn_at, 0.0, 1.3 * (s - turn_at))]

    return make_scene([straight((-6.0, 0.0), (1.3, 0.0), 10.0), (b, 10.0, 0.0)], fps=30.0)


def test_a_head_on_pair_is_resolved_by_slowing_one_down():
    scene = head_on_pair()
    assert len(close_pairs(scene, scene.points, scene.times, 0.5)) == 1
    points, times, report = avoid_collisions(scene, 0.5, strategy="temporal")
    assert close_pairs(scene, points, times, 0.5) == set()
    assert np.array_equal(points, scene.points)          # paths as they were
    assert first_time_reversal(times, scene.offsets) is None
    ratio = np.delete(np.diff(times) / np.diff(scene.times), scene.offsets[1:-1] - 1)
    assert ratio.min() >= 0.3 and ratio.max() <= 3.0    # the temporal snapback range
    slowed = [c for c in report["choices"] if c["strategy"] == "temporal"]
    assert slowed and slowed[0]["slowed"] in (100, 101) and slowed[0]["delay_s"] > 0
    assert report["time_shift"]["warped_characters"] == 1
    # Local: before the slow-down and after catching up, the timing is the input's.
    assert times[0] == scene.times[0] and times[scene.offsets[1] - 1] == scene.times[scene.offsets[1] - 1]


def test_auto_plans_first_and_says_what_each_collision_got():
    scene = head_on_pair()
    # max_push 0: pushing alone is never enough, so the walkers plan pace and lanes.
    points, times, report = avoid_collisions(scene, 0.5, strategy="auto", max_push=0.0)
    assert report["auto"]["chosen"] == "wait" and report["auto"]["push_trial"]["abandoned"]
    first = report["choices"][0]
    assert first["strategy"] == "yield" and first["spatial_cost_m"] > 0
    assert report["collisions"]["left"] == 0 and close_pairs(scene, points, times, 0.5) == set()
    # Later iterations choose per collision (push or warp) by the stated rule.
    rule = RelaxParams().prefer_space
    for choice in report["choices"]:
        if choice["strategy"] in ("spatial", "temporal"):
            cheaper = ("temporal" if choice["temporal_cost_m"] < rule * choice["spatial_cost_m"]
                       else "spatial")
            assert choice["strategy"] == cheaper


# -- refusals, cancel, undo -------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    ({"radius": 0.0}, "radius"), ({"radius": -1.0}, "radius"), ({"radius": float("nan")}, "radius"),
    ({"radius": float("inf")}, "radius"), ({"radius": True}, "radius"),
    ({"radius": 0.5, "max_iterations": 0}, "max_iterations"),
    ({"radius": 0.5, "max_iterations": 2.5}, "max_iterations"),
    ({"radius": 0.5, "strategy": "magic"}, "strategy"),
    ({"radius": 0.5, "max_push": -1.0}, "max_push"), ({"radius": 0.5, "max_push": float("nan")}, "max_push"),
    ({"radius": 0.5, "wait_cost": 0.0}, r"wait_cost: must be a number in \[0\.01, 100\]"),
    ({"radius": 0.5, "wait_cost": float("inf")}, "wait_cost"), ({"radius": 0.5, "wait_cost": "1"}, "wait_cost"),
])
def test_bad_parameters_are_refused_in_one_line(kwargs, message):
    scene = head_on_pair()
    with pytest.raises(CollisionError, match=message) as excinfo:
        avoid_collisions(scene, **kwargs)
    assert issubclass(excinfo.type, SceneError)
    one_line(excinfo)


def test_a_scene_without_characters_is_refused():
    empty = Scene(names=[], ids=np.zeros(0, np.int64), fps=np.zeros(0), offsets=np.zeros(1, np.int64),
                  points=np.zeros((0, 2)), times=np.zeros(0))
    with pytest.raises(CollisionError, match="no characters") as excinfo:
        avoid_collisions(empty, 0.5)
    one_line(excinfo)


def test_cancel_stops_with_everything_unchanged_and_progress_is_reported():
    scene = walkers_into_a_wall()
    before = scene.copy()
    calls = []
    with pytest.raises(Cancelled):
        avoid_collisions(scene, 0.5, progress=lambda done, total: calls.append((done, total)),
                         cancel=lambda: len(calls) >= 2)
    # auto has four stages of 50 steps: pushing alone, the walkers' plans, iterations,
    # and plans with longer waits when collisions are left.
    assert records_equal(scene, before) and len(calls) == 2 and calls[0] == (0, 200)
    assert all(total == 200 for _, total in calls)
    for strategy, total in (("auto", 200), ("spatial", 50)):
        calls.clear()
        avoid_collisions(scene, 0.5, strategy=strategy,
                         progress=lambda done, total: calls.append((done, total)))
        done = [d for d, _ in calls]
        assert calls[-1] == (total, total) and done == sorted(done)


def test_the_walkers_plans_report_progress_and_can_be_cancelled():
    scene = head_on_pair()
    before = scene.copy()
    calls = []
    avoid_collisions(scene, 0.5, max_push=0.0, progress=lambda d, t: calls.append((d, t)))
    planning = [d for d, _ in calls if 50 <= d < 100]
    assert planning and planning == sorted(planning)
    calls.clear()
    with pytest.raises(Cancelled, match="walkers planned their pace and lanes") as info:
        avoid_collisions(scene, 0.5, max_push=0.0, progress=lambda d, t: calls.append((d, t)),
                         cancel=lambda: bool(calls) and calls[-1][0] >= 50)
    assert "\n" not in str(info.value) and records_equal(scene, before)


def test_the_result_is_one_undoable_step_bit_for_bit():
    scene = walkers_into_a_wall()
    scene.cages.append(make_cage("all", "spatial", scene.points, np.arange(scene.n_points),
                                 offsets=scene.offsets))
    before = scene.copy()
    points, times, report = avoid_collisions(scene, 0.5)
    assert report["stale_cages"] == ["all"]
    rebuilt = make_cage("all", "spatial", points, np.arange(scene.n_points), offsets=scene.offsets)
    history = History(scene)
    history.push(ReplacePaths("avoid collisions", (scene.points, scene.times), (points, times),
                              cages=(scene.cages, [rebuilt])))
    assert np.array_equal(scene.points, points) and scene.cages == [rebuilt]
    history.undo()
    assert records_equal(scene, before)


def test_bench_reports_time_and_pairs_left():
    result = bench_collisions(CROSSING, radius=0.3)
    assert result["pairs_closer_than_r_before"] == 422 and result["pairs_closer_than_r_after"] == 0
    assert result["collision_ms"] > 0 and result["characters"] == 100
    assert result["strategy"] == "auto"     # what an animator gets by default


@pytest.mark.parametrize("keep", ["original", "merged"])
def test_the_session_resolves_an_overlap_in_one_step_and_keeps_or_merges_the_cages(keep):
    east = [straight((-10.4 - i, -1.0 + j), (1.3, 0.0), 16.0) for i in range(3) for j in range(3)]
    north = [straight((-1.0 + j, -10.4 - i), (0.0, 1.3), 16.0) for i in range(3) for j in range(3)]
    session = EditSession(make_scene(east + north))
    scene = session.scene
    owner = scene.point_character()
    for name, group in (("east", range(9)), ("north", range(9, 18))):
        points = np.flatnonzero(np.isin(owner, list(group)))
        scene.cages.append(make_cage(name, "spatial", scene.points, points, offsets=scene.offsets))
    before = scene.copy()
    report = session.resolve_overlap(["east", "north"], radius=0.5, keep=keep)
    assert close_pairs(scene, scene.points, scene.times, 0.5) == set()
    ids = [c.id for c in scene.cages]
    if keep == "merged":
        assert ids == [report["cages"]["id"]]
        assert scene.cages[0].point_indices.tolist() == np.flatnonzero(owner < 18).tolist()
    else:
        assert ids == ["east", "north"]
    for cage in scene.cages:      # every cage encloses its points where they are now
        np.testing.assert_allclose(cage.mvc @ cage.boundary, scene.points[cage.point_indices],
                                   atol=1e-9)
    assert session.history.labels() == ["resolve overlap"] and session.undo()
    assert records_equal(session.scene, before)


def test_a_crowd_too_dense_to_plan_is_left_to_the_cages_in_bounded_time():
    """Hopping at r = 1.3 m (a fuzz case): the first sweep of plans leaves more
    collisions than half the input's, so auto gives the plans up (it took 63 s and left
    444 pairs planning on)."""
    scene = load_scene(SAMPLE_SCENES / "hopping.crowd")
    before = scene.copy()
    _, _, report = avoid_collisions(scene, 1.3, max_iterations=1)
    assert report["auto"]["chosen"] == "wait" and report["auto"]["planned"] is False
    assert report["strategy_counts"]["yield"] == 0
    assert summary(report).endswith("; too dense to plan walker by walker")
    assert records_equal(scene, before)
