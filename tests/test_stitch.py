"""Stitching paths: end-to-start matching, the C1 bridge, and the joined scene."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.edit.quality import spatial_residuals
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.limits import InputError
from crowdcage_app.scene.model import (Cage, Clip, Obstacles, Scene, SceneError,
                                       SpatialInteractions, TemporalInteractions, records_equal)
from crowdcage_app.scene.paths import interaction_coordinates
from crowdcage_app.scene.stitch import (bridge, bridge_frames, pair_ends, path_ends, stitch)
from crowdcage_app.scene.validate import validate

from strategies import scenes

vec = st.tuples(st.floats(-5, 5), st.floats(-5, 5)).map(np.array)
SLACK = 1e-9  # float rounding in a curve of coordinates up to ~100 m


# -- helpers ------------------------------------------------------------------------------
def walkers(n: int = 5, fps: float = 10.0) -> Scene:
    """Straight walkers along +x, one per lane, with different speeds, lengths and starts;
    spatial and temporal interactions between several of them (one a == b already)."""
    sizes = [15 + 3 * c for c in range(n)]
    parts, times = [], []
    for c, size in enumerate(sizes):
        k = np.arange(size) / fps
        parts.append(np.stack([(1.0 + 0.1 * c) * k, np.full(size, 2.0 * c)], axis=1))
        times.append(0.3 * c + k)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    points, t = np.concatenate(parts), np.concatenate(times)
    a, i, b, j = (np.array(v, dtype=np.int64) for v in (
        [3, 0, 2, 3, 1, 4, 0], [2, 5, 1, 14, 0, 3, 2], [1, 3, 4, 4, 1, 0, 1], [2, 4, 7, 1, 9, 14, 0]))
    c, d = interaction_coordinates(points, offsets, a, i, b, j)
    g = t[offsets[a] + i] - t[offsets[b] + j]
    square = np.array([[20.0, -1.0], [21.0, -1.0], [21.0, 0.0], [20.0, 0.0]])
    cage = Cage(id="lasso", space="spatial", boundary=square, vertices=square.copy(),
                triangles=np.array([[0, 1, 2], [0, 2, 3]]), point_indices=np.array([0, 1]),
                mvc=np.full((2, 4), 0.25), padding=np.ones(2))
    return validate(Scene(
        names=[f"ped {c}" for c in range(n)], ids=np.arange(100, 100 + n, dtype=np.int64),
        fps=np.full(n, fps), offsets=offsets, points=points, times=t,
        spatial=SpatialInteractions(a=a, i=i, b=b, j=j, c=c, d=d),
        temporal=TemporalInteractions(a=a.copy(), i=i.copy(), b=b.copy(), j=j.copy(), g=g),
        obstacles=Obstacles.from_polygons([square]),
        clips=[Clip(name="walk", arrays={"motion": np.ones((2, 3))})],
        clip_index=np.array([0, -1, 0, 0, -1]), clip_phase=np.array([0.5, 0, 0, 1.0, 0]),
        cages=[cage], track_rows=np.array([4, 2, 0, 3, 1]), metadata={"source": "test"}))


def segment_velocities(points: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Finite-difference velocities ``(q - 1, 2)`` of a sampled path."""
    return np.diff(points, axis=0) / np.diff(times)[:, None]


def speed_bounds(p0, v0, t0, p1, v1, t1) -> tuple[float, float]:
    """The bounds :func:`bridge` documents: [min |v| cos(theta / 2) - 1.5 |e|,
    max |v| + 1.5 |e|] with ``e = (p1 - p0) / T - (v0 + v1) / 2``."""
    e = float(np.linalg.norm((p1 - p0) / (t1 - t0) - (v0 + v1) / 2))
    r0, r1 = float(np.linalg.norm(v0)), float(np.linalg.norm(v1))
    cos_half = 0.0
    if r0 > 0 and r1 > 0:
        theta = math.atan2(abs(v0[0] * v1[1] - v0[1] * v1[0]), float(v0 @ v1))
        cos_half = math.cos(theta / 2)
    return min(r0, r1) * cos_half - 1.5 * e, max(r0, r1) + 1.5 * e


def join_tolerance(p0, v0, t0, p1, v1, t1, g) -> float:
    """How far the first (or last) segment's velocity may be from ``v0`` (``v1``).

    The curve's velocity is quadratic in ``s = (t - t0) / T``: ``V(0) = v0``,
    ``V'(0) = 6 e + v1 - v0``, ``V'' = -12 e``.  A segment of ``sigma = 1 / (g + 1)``
    in ``s`` averages ``V``, which differs from ``v0`` by at most
    ``(6 |e| + |v1 - v0|) sigma / 2 + 2 |e| sigma^2``: the acceleration times half a
    step, as for any smooth path sampled at that rate, and 0 in the limit of small
    steps (C1).  The same holds at the far end.
    """
    e = float(np.linalg.norm((p1 - p0) / (t1 - t0) - (v0 + v1) / 2))
    sigma = 1.0 / (g + 1)
    return (6 * e + float(np.linalg.norm(v1 - v0))) * sigma / 2 + 2 * e * sigma ** 2


def with_ends(p0, t0, pts, t, p1, t1):
    """The bridge with the two paths' end frames around it: points and times."""
    return np.vstack([p0, pts, p1]), np.concatenate([[t0], t, [t1]])


# -- pair_ends ------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 5), st.integers(0, 5), st.floats(0, 3), st.integers(0, 2**32 - 1))
def test_pair_ends_is_the_brute_force_minimum(n_ends, n_starts, weight, seed):
    rng = np.random.default_rng(seed)
    ends, end_dirs = rng.uniform(-5, 5, (n_ends, 2)), rng.normal(size=(n_ends, 2))
    starts, start_dirs = rng.uniform(-5, 5, (n_starts, 2)), rng.normal(size=(n_starts, 2))
    pairs = pair_ends(ends, end_dirs, starts, start_dirs, heading_weight=weight)
    assert pairs.dtype == np.int64 and pairs.shape == (min(n_ends, n_starts), 2)
    assert len(set(pairs[:, 0])) == len(pairs) == len(set(pairs[:, 1]))

    def cost(e, s):
        u, v = end_dirs[e] / np.linalg.norm(end_dirs[e]), start_dirs[s] / np.linalg.norm(start_dirs[s])
        return np.linalg.norm(ends[e] - starts[s]) + weight * math.acos(np.clip(u @ v, -1, 1))

    k = min(n_ends, n_starts)
    best = min((sum(cost(e, s) for e, s in zip(es, ss))
                for es in itertools.combinations(range(n_ends), k)
                for ss in itertools.permutations(range(n_starts), k)), default=0.0)
    assert sum(cost(e, s) for e, s in pairs) == pytest.approx(best, abs=1e-9)


def test_pair_ends_weighs_heading_in_metres_per_radian():
    # One end heading +x at the origin; two starts: 1 m away heading +x, or 0.5 m away
    # heading +y (pi/2 off).  Distance alone takes the near one; 1 m/rad the aligned one.
    ends, end_dirs = np.zeros((1, 2)), np.array([[1.0, 0.0]])
    starts, start_dirs = np.array([[1.0, 0.0], [0.0, 0.5]]), np.array([[1.0, 0.0], [0.0, 1.0]])
    assert pair_ends(ends, end_dirs, starts, start_dirs, 0.0).tolist() == [[0, 1]]
    assert pair_ends(ends, end_dirs, starts, start_dirs, 1.0).tolist() == [[0, 0]]


@pytest.mark.parametrize("angle, chosen", [(1.0, 1), (2.0, 0)])
def test_a_standing_end_costs_a_right_angle(angle, chosen):
    # Two ends on the start point; end 0 stands still, end 1 is `angle` off the start's
    # heading: end 1 wins exactly when its angle is below pi/2.
    dirs = np.array([[0.0, 0.0], [math.cos(angle), math.sin(angle)]])
    pairs = pair_ends(np.zeros((2, 2)), dirs, np.zeros((1, 2)), np.array([[1.0, 0.0]]))
    assert pairs.tolist() == [[chosen, 0]]


@pytest.mark.parametrize("args, message", [
    ((np.zeros((2, 3)), np.zeros((2, 2)), np.zeros((1, 2)), np.zeros((1, 2))), "end_points"),
    ((np.zeros((2, 2)), np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2))), "end_dirs"),
    ((np.zeros((2, 2)), np.zeros((2, 2)), np.full((1, 2), np.nan), np.zeros((1, 2))), "finite"),
    ((np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((1, 2)), np.zeros((1, 2)), -1.0), "heading"),
])
def test_pair_ends_refuses_bad_arrays(args, message):
    with pytest.raises(SceneError, match=message):
        pair_ends(*args)


# -- bridge -------------------------------------------------------------------------------
@pytest.mark.parametrize("gap_frames, expected", [
    (0.0, 0), (0.3, 0), (0.999, 0), (1.0, 0), (1.0 + 1e-12, 0), (1.001, 1), (2.0, 1),
    (2.5, 2), (10.0, 9), (36.0, 35)])
def test_bridge_cuts_the_gap_into_the_fewest_steps_of_at_most_one_frame(gap_frames, expected):
    fps, t0 = 30.0, 1234.5
    t1 = t0 + gap_frames / fps
    pts, t = bridge([0, 0], [1, 0], t0, [1, 1], [0, 1], t1, fps)
    assert len(t) == len(pts) == bridge_frames(t0, t1, fps) == expected
    assert pts.shape == (expected, 2)
    steps = np.diff(np.concatenate([[t0], t, [t1]]))
    assert (steps > 0).all() or gap_frames == 0
    assert (steps <= 1 / fps * (1 + 1e-9)).all()
    assert np.allclose(steps, steps[0], rtol=1e-6)  # evenly spaced
    if gap_frames == round(gap_frames) and gap_frames >= 2:
        assert np.allclose(steps, 1 / fps, rtol=1e-9)


@settings(max_examples=200, deadline=None)
@given(vec, vec, vec, vec, st.floats(0.2, 5), st.sampled_from([2.5, 10.0, 30.0]))
def test_bridge_is_c1_at_both_joins(p0, v0, p1, v1, span, fps):
    t0, t1 = 3.0, 3.0 + span
    pts, t = bridge(p0, v0, t0, p1, v1, t1, fps)
    if len(t) == 0:
        return
    vel = segment_velocities(*with_ends(p0, t0, pts, t, p1, t1))
    tol = join_tolerance(p0, v0, t0, p1, v1, t1, len(t)) + SLACK
    # Position: the first and last frames are one short step from the two ends.
    assert np.linalg.norm(pts[0] - p0) <= (np.linalg.norm(v0) + tol) * (t[0] - t0) + SLACK
    assert np.linalg.norm(pts[-1] - p1) <= (np.linalg.norm(v1) + tol) * (t1 - t[-1]) + SLACK
    assert np.linalg.norm(vel[0] - v0) <= tol
    assert np.linalg.norm(vel[-1] - v1) <= tol


def test_the_join_velocity_converges_where_a_straight_fill_would_not():
    p0, v0, p1, v1 = np.zeros(2), np.array([1.2, 0.0]), np.array([3.0, 1.0]), np.array([0.8, 0.6])
    misses = []
    for fps in (10.0, 100.0, 1000.0):
        pts, t = bridge(p0, v0, 0.0, p1, v1, 2.5, fps)
        vel = segment_velocities(*with_ends(p0, 0.0, pts, t, p1, 2.5))
        misses.append(max(np.linalg.norm(vel[0] - v0), np.linalg.norm(vel[-1] - v1)))
    # First order in the step: ten times the frame rate, a tenth of the miss.
    assert misses[1] < misses[0] / 8 and misses[2] < misses[1] / 8
    straight = (p1 - p0) / 2.5
    assert min(np.linalg.norm(straight - v0), np.linalg.norm(straight - v1)) > 0.3
    assert misses[0] < 0.1


@settings(max_examples=200, deadline=None)
@given(vec, vec, vec, vec, st.floats(0.05, 5), st.sampled_from([2.5, 10.0, 30.0]))
def test_bridge_speeds_stay_within_the_documented_bounds(p0, v0, p1, v1, span, fps):
    t0, t1 = -7.0, -7.0 + span
    pts, t = bridge(p0, v0, t0, p1, v1, t1, fps)
    speed = np.linalg.norm(segment_velocities(*with_ends(p0, t0, pts, t, p1, t1)), axis=1)
    lo, hi = speed_bounds(p0, v0, t0, p1, v1, t1)
    assert (speed >= lo - SLACK).all() and (speed <= hi + SLACK).all()


@settings(max_examples=100, deadline=None)
@given(st.floats(0.1, 3), st.floats(0.1, 3), st.floats(-math.pi, math.pi), st.floats(0.2, 5),
       vec)
def test_a_gap_the_end_velocities_agree_with_keeps_the_speed_between_theirs(
        s0, s1, heading, span, p0):
    direction = np.array([math.cos(heading), math.sin(heading)])
    v0, v1 = s0 * direction, s1 * direction
    p1 = p0 + span * (v0 + v1) / 2          # e = 0, theta = 0
    pts, t = bridge(p0, v0, 0.0, p1, v1, span, 30.0)
    speed = np.linalg.norm(segment_velocities(*with_ends(p0, 0.0, pts, t, p1, span)), axis=1)
    assert (speed >= min(s0, s1) - SLACK).all() and (speed <= max(s0, s1) + SLACK).all()


@pytest.mark.parametrize("args, message", [
    (([0, 0], [1, 0], 1.0, [1, 0], [1, 0], 0.5, 10.0), "t1 >= t0"),
    (([0, 0], [1, 0], 0.0, [1, 0], [1, 0], math.inf, 10.0), "finite times"),
    (([0, 0], [1, 0], 0.0, [1, 0], [1, 0], 1.0, 0.0), "fps"),
    (([0, 0, 0], [1, 0], 0.0, [1, 0], [1, 0], 1.0, 10.0), "p0"),
    (([0, 0], [1, np.nan], 0.0, [1, 0], [1, 0], 1.0, 10.0), "v0"),
])
def test_bridge_refuses_bad_input(args, message):
    with pytest.raises(SceneError, match=message):
        bridge(*args)


# -- stitch, synthetic ----------------------------------------------------------------------
def check_stitched(before: Scene, after: Scene, report: dict, pairs: np.ndarray, blend: float):
    """Everything a stitch promises, for any scene and pairs."""
    validate(after)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    b_of = pairs[:, 1]
    old_to_new = report["old_to_new"]
    gone = np.zeros(before.n_characters, dtype=bool)
    gone[b_of] = True
    assert report["joined"] == len(pairs)
    assert after.n_characters == before.n_characters - len(pairs)
    assert after.n_points == before.n_points + report["bridge_frames"]
    assert after.cages == []
    # Every old point survives at its own coordinates; only b's times move.
    assert old_to_new.dtype == np.int64 and old_to_new.shape == (before.n_points,)
    assert len(np.unique(old_to_new)) == before.n_points
    assert np.array_equal(after.points[old_to_new], before.points)
    owner = before.point_character()
    shift = np.zeros(before.n_characters)
    shift[b_of] = report["shift_s"]
    assert np.allclose(after.times[old_to_new], before.times + shift[owner], rtol=0, atol=1e-9)
    kept = np.flatnonzero(~gone)
    for field in ("ids", "fps", "clip_index", "clip_phase"):
        assert np.array_equal(getattr(after, field), getattr(before, field)[kept])
    assert after.names == [before.names[c] for c in kept]
    assert np.array_equal(np.argsort(after.track_rows), np.argsort(before.track_rows[kept]))
    # Each joined character: a, then the bridge, then b starting `blend` after a ends.
    new_of = np.cumsum(~gone) - 1
    for a, b in pairs.tolist():
        t_end = before.track(a)[-1]
        g = bridge_frames(t_end, t_end + blend, before.fps[a])
        joined = after.frames(int(new_of[a]))
        assert joined.stop - joined.start == before.track(a).size + g + before.track(b).size
        assert old_to_new[before.offsets[a]] == joined.start
        assert old_to_new[before.offsets[b]] == joined.start + before.track(a).size + g
        b_first = old_to_new[before.offsets[b]]
        assert after.times[b_first] == pytest.approx(t_end + blend, abs=1e-9)
    # Interactions name the same points (same coordinates) as before.
    for kind in ("spatial", "temporal"):
        old, new = getattr(before, kind), getattr(after, kind)
        assert len(new) == len(old)
        for who, frame in (("a", "i"), ("b", "j")):
            old_rows = before.offsets[getattr(old, who)] + getattr(old, frame)
            new_rows = after.offsets[getattr(new, who)] + getattr(new, frame)
            assert np.array_equal(new_rows, old_to_new[old_rows])
            assert np.array_equal(after.points[new_rows], before.points[old_rows])
    # Eq. (1) residuals stay (c, d re-expressed only at join frames); g is kept as is.
    assert records_equal(after.temporal.g, before.temporal.g)
    old = before.spatial
    at_join = np.zeros(before.n_points, dtype=bool)
    at_join[before.offsets[pairs[:, 0] + 1] - 1] = True
    at_join[before.offsets[b_of]] = True
    far = ~at_join[before.offsets[old.a] + old.i] & ~at_join[before.offsets[old.b] + old.j]
    assert np.array_equal(after.spatial.c[far], old.c[far])
    assert np.array_equal(after.spatial.d[far], old.d[far])
    assert report["spatial_at_joins"] == int((~far).sum())
    if len(old):
        r_before = spatial_residuals(before.points, before.offsets, old)
        r_after = spatial_residuals(after.points, after.offsets, after.spatial)
        gaps = before.points[before.offsets[old.a] + old.i] - before.points[before.offsets[old.b] + old.j]
        scale = 1.0 + np.abs(gaps).max() + r_before.max()
        assert np.allclose(r_after, r_before, rtol=0, atol=1e-9 * scale)


def test_a_consistent_gap_is_bridged_by_a_straight_line_at_the_walking_speed():
    # ped 0 walks 1 m/s along y = 0 and ends at x = 1.4; a copy of it starts at x = 3.4:
    # a gap of 2 m that 1 m/s covers in 2 s.  The bridge is the straight walk between.
    scene = walkers()
    scene.points[scene.frames(3)] = scene.path(0)[-1] + [2.0, 0.0] + \
        np.arange(scene.frames(3).stop - scene.frames(3).start)[:, None] * [0.1, 0.0]
    scene.spatial.c, scene.spatial.d = interaction_coordinates(
        scene.points, scene.offsets, scene.spatial.a, scene.spatial.i, scene.spatial.b,
        scene.spatial.j)
    validate(scene)
    out, report = stitch(scene, [[0, 3]], 2.0)
    assert report["bridge_frames"] == 19            # 2 s at 10 fps: 20 steps
    joined = out.path(0)
    assert np.allclose(np.diff(joined, axis=0), [0.1, 0.0], atol=1e-12)
    assert np.allclose(np.diff(out.track(0)), 0.1, atol=1e-9)
    check_stitched(scene, out, report, [[0, 3]], 2.0)


def test_stitch_keeps_a_and_drops_b():
    scene = walkers()
    before = scene.copy()
    out, report = stitch(scene, [[0, 3]], 1.5)
    assert records_equal(scene, before)          # the input is not changed
    check_stitched(scene, out, report, [[0, 3]], 1.5)
    assert out.names == ["ped 0", "ped 1", "ped 2", "ped 4"]
    assert out.ids.tolist() == [100, 101, 102, 104]
    assert out.clip_index.tolist() == [0, -1, 0, -1] and out.clip_phase[0] == 0.5
    assert out.track_rows.tolist() == [3, 2, 0, 1]   # row 3 (ped 3's) goes, order kept
    assert records_equal(out.obstacles, scene.obstacles) and records_equal(out.clips, scene.clips)
    assert out.metadata == scene.metadata and out.metadata is not scene.metadata
    a_len, g = scene.track(0).size, report["bridge_frames"]
    assert g == 14                                # 1.5 s at 10 fps: 15 steps
    assert out.track(0).size == a_len + g + scene.track(3).size
    # ped 3's interactions: (3, 2) with ped 1, (3, 14) with ped 4, ped 0 with (3, 4).
    assert out.spatial.a[[0, 3]].tolist() == [0, 0]
    assert out.spatial.i[[0, 3]].tolist() == [a_len + g + 2, a_len + g + 14]
    assert (out.spatial.b[1], out.spatial.j[1]) == (0, a_len + g + 4)
    assert out.spatial.a[1] == out.spatial.b[1] == 0          # a with b: now internal
    assert out.spatial.b[3] == 3                              # ped 4 moved up to row 3
    assert report["joined"] == 1 and report["pairs"] == [[100, 103]]
    assert report["internal_interactions"] == 2                # one spatial, one temporal
    assert report["shift_s"] == [pytest.approx(scene.track(0)[-1] + 1.5 - scene.track(3)[0])]
    # ped 3 moved and its partners did not (ped 0 is not shifted either).
    assert report["temporal_offsets_changed"] == 3
    assert report["spatial_at_joins"] == 1          # ped 4 with ped 0's last frame


def test_pairs_in_any_order_and_interactions_between_two_joined_characters():
    scene = walkers()
    pairs = [[3, 0], [1, 4]]       # the first pair's b comes before its a
    out, report = stitch(scene, pairs, 0.75)
    check_stitched(scene, out, report, pairs, 0.75)
    assert out.ids.tolist() == [101, 102, 103]     # joined (1, 4), ped 2, joined (3, 0)

    def lead(a):
        t_end = scene.track(a)[-1]
        return scene.track(a).size + bridge_frames(t_end, t_end + 0.75, 10.0)

    # Old interaction 6, (0, 2) with (1, 0): b of one pair with a of the other.
    assert (out.spatial.a[6], out.spatial.i[6]) == (2, lead(3) + 2)
    assert (out.spatial.b[6], out.spatial.j[6]) == (0, 0)
    # Old interaction 5, (4, 3) with (0, 14): the two b's, both renumbered.
    assert (out.spatial.a[5], out.spatial.i[5]) == (0, lead(1) + 3)
    assert (out.spatial.b[5], out.spatial.j[5]) == (2, lead(3) + 14)
    # Old interaction 1, (0, 5) with (3, 4): the first pair's a and b, now internal.
    assert out.spatial.a[1] == out.spatial.b[1] == 2
    assert report["spatial_at_joins"] == 0 and report["internal_interactions"] == 2


def test_the_bridge_is_c1_with_the_characters_end_velocities():
    scene = walkers()
    scene.points[scene.frames(2)] += np.sin(np.arange(scene.track(2).size))[:, None] * [0.0, 0.05]
    out, report = stitch(scene, [[2, 4]], 1.2)
    _, _, p0, v0 = path_ends(scene, np.array([2]))
    p1, v1, _, _ = path_ends(scene, np.array([4]))
    joined, t = out.path(2), out.track(2)
    first = scene.track(2).size
    g = report["bridge_frames"]
    vel = segment_velocities(joined, t)
    tol = join_tolerance(p0[0], v0[0], t[first - 1], p1[0], v1[0], t[first + g], g) + SLACK
    assert np.linalg.norm(vel[first - 1] - v0[0]) <= tol
    assert np.linalg.norm(vel[first + g - 1] - v1[0]) <= tol
    # The paths' own segments are unchanged on either side of the bridge.
    assert np.allclose(vel[first - 2], v0[0]) and np.allclose(vel[first + g], v1[0])


def test_no_pairs_gives_the_scene_without_its_cages():
    scene = walkers()
    out, report = stitch(scene, [], 1.0)
    assert report["joined"] == 0 and report["bridge_frames"] == 0
    assert np.array_equal(report["old_to_new"], np.arange(scene.n_points))
    assert out.cages == [] and records_equal(out.points, scene.points)
    assert records_equal(out.spatial, scene.spatial) and records_equal(out.temporal, scene.temporal)


def test_a_gap_shorter_than_a_frame_joins_without_bridge_frames():
    scene = walkers()
    out, report = stitch(scene, [[1, 2]], 0.05)     # half a frame at 10 fps
    check_stitched(scene, out, report, [[1, 2]], 0.05)
    assert report["bridge_frames"] == 0


@pytest.mark.parametrize("pairs, blend, names", [
    ([[2, 2]], 1.0, ["character 2 (id 102, 'ped 2') to itself"]),
    ([[0, 1], [0, 3]], 1.0, ["pair 1", "character 0 (id 100, 'ped 0')", "already in pair 0"]),
    ([[0, 1], [3, 1]], 1.0, ["pair 1", "character 1 (id 101, 'ped 1')", "already in pair 0"]),
    ([[0, 1], [1, 3]], 1.0, ["pair 1", "character 3 (id 103, 'ped 3')", "already in pair 0"]),
    ([[0, 1]], 0.0, ["pair 0", "character 0 (id 100, 'ped 0')",
                     "character 1 (id 101, 'ped 1')", "increasing"]),
    ([[0, 7]], 1.0, ["pair 0 [0, 7]", "0..4"]),
    ([[0, -1]], 1.0, ["pair 0 [0, -1]"]),
    ([[0, 1, 2]], 1.0, ["(p, 2)"]),
    ([[0.0, 1.0]], 1.0, ["(p, 2)"]),
])
def test_stitch_refuses_bad_pairs_in_one_line(pairs, blend, names):
    scene = walkers()
    before = scene.copy()
    with pytest.raises(SceneError) as info:
        stitch(scene, pairs, blend)
    message = str(info.value)
    assert "\n" not in message and message.startswith("stitch: ")
    for name in names:
        assert name in message
    assert records_equal(scene, before)


@pytest.mark.parametrize("blend", [math.nan, math.inf, -0.1, 3600.5, "1 s", None, True])
def test_stitch_refuses_a_blend_outside_0_to_3600_s(blend):
    with pytest.raises(InputError, match=r"^stitch: blend must be .*") as info:
        stitch(walkers(), [[0, 1]], blend)
    assert "\n" not in str(info.value)


def test_stitch_refuses_times_beyond_the_time_limit():
    scene = walkers()
    scene.times += 1e7 - 10.0
    with pytest.raises(SceneError, match=r"^stitch: pair 0 \(character 0 .* to character 1 .*"
                                         r"the joined times would leave"):
        stitch(scene, [[0, 1]], 3600.0)


@settings(max_examples=60, deadline=None)
@given(scenes().filter(lambda s: s.n_characters >= 2), st.sampled_from([1.0, 1e-6]), st.data())
def test_any_valid_scene_stitches_to_a_valid_scene_or_is_refused_in_one_line(scene, scale, data):
    # Shrunk, the random paths' speeds (up to 1e9 m/s) give bridges inside the
    # coordinate range; at full size many are refused for leaving it.
    scene.points *= scale
    validate(scene)
    n = scene.n_characters
    chosen = data.draw(st.permutations(range(n)))[:2 * data.draw(st.integers(1, n // 2))]
    pairs = np.array(chosen, dtype=np.int64).reshape(-1, 2)
    blend = data.draw(st.floats(0, 3600))
    try:
        out, report = stitch(scene, pairs, blend)
    except SceneError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("stitch: pair ")
        return
    check_stitched(scene, out, report, pairs, blend)


# -- stitch, real data ------------------------------------------------------------------------
def region_pairs(scene: Scene, ends_box, starts_box):
    """Characters ending in one box and (others) starting in another, paired by
    :func:`pair_ends` on their path ends: what the stitch op does with two cages."""
    n = np.arange(scene.n_characters)
    first, first_v, last, last_v = path_ends(scene, n)

    def inside(p, box):
        return (p[:, 0] >= box[0]) & (p[:, 0] <= box[2]) & (p[:, 1] >= box[1]) & (p[:, 1] <= box[3])

    enders = np.flatnonzero(inside(last, ends_box))
    starters = np.setdiff1d(np.flatnonzero(inside(first, starts_box)), enders)
    pairs = pair_ends(last[enders], last_v[enders], first[starters], first_v[starters])
    return np.stack([enders[pairs[:, 0]], starters[pairs[:, 1]]], axis=1)


def check_bridges_real(scene: Scene, out: Scene, report: dict, pairs: np.ndarray, blend: float):
    """C1 at both joins and the speed bounds, on every bridge of a real stitch."""
    gone = np.zeros(scene.n_characters, dtype=bool)
    gone[pairs[:, 1]] = True
    new_of = np.cumsum(~gone) - 1
    _, _, p0s, v0s = path_ends(scene, pairs[:, 0])
    p1s, v1s, _, _ = path_ends(scene, pairs[:, 1])
    for k, (a, b) in enumerate(pairs.tolist()):
        joined, t = out.path(int(new_of[a])), out.track(int(new_of[a]))
        first = scene.track(a).size
        t0, t1 = t[first - 1], t[first - 1] + blend
        g = bridge_frames(t0, t1, scene.fps[a])
        assert t[first + g] == pytest.approx(t1, abs=1e-9)
        assert np.array_equal(joined[first + g], p1s[k])
        args = (p0s[k], v0s[k], t0, p1s[k], v1s[k], t1)
        vel = segment_velocities(joined[first - 1:first + g + 1], t[first - 1:first + g + 1])
        tol = join_tolerance(*args, g) + SLACK
        assert np.linalg.norm(vel[0] - v0s[k]) <= tol
        assert np.linalg.norm(vel[-1] - v1s[k]) <= tol
        lo, hi = speed_bounds(*args)
        speed = np.linalg.norm(vel, axis=1)
        assert (speed >= lo - SLACK).all() and (speed <= hi + SLACK).all()


def test_stitching_real_pedestrians_of_zara(zara):
    scene = zara
    # zara's walkers go along y: those leaving at the top are joined to those entering
    # there, each turning back down the street after a 4 s bridge.
    lo, hi = scene.points.min(axis=0), scene.points.max(axis=0)
    top = (lo[0], hi[1] - 2.5, hi[0], hi[1])
    pairs = region_pairs(scene, top, top)
    assert len(pairs) >= 30
    touched = np.isin(scene.spatial.a, pairs[:, 1]) | np.isin(scene.spatial.b, pairs[:, 1])
    assert touched.sum() >= 10                 # b's interactions get renumbered
    out, report = stitch(scene, pairs, 4.0)
    check_stitched(scene, out, report, pairs, 4.0)
    assert report["bridge_frames"] == len(pairs) * 9     # 4 s at 2.5 fps: 10 steps
    check_bridges_real(scene, out, report, pairs, 4.0)


@pytest.mark.parametrize("dataset", ["eth_seq_hotel", "eth_seq_eth", "ucy_zara02"])
def test_stitching_the_ends_and_starts_around_where_most_paths_end(trajectories, dataset):
    scene = import_trajectories(trajectories / dataset / "obsmat.txt", format="obsmat").scene
    _, _, last, _ = path_ends(scene, np.arange(scene.n_characters))
    x, y = np.median(last, axis=0)
    pairs = region_pairs(scene, (x - 3, y - 3, x + 3, y + 3), (x - 3, y - 3, x + 3, y + 3))
    assert len(pairs) >= 50
    out, report = stitch(scene, pairs, 2.0)
    check_stitched(scene, out, report, pairs, 2.0)
    check_bridges_real(scene, out, report, pairs, 2.0)
    assert report["bridge_frames"] == 4 * len(pairs)      # 2 s at 2.5 fps: 5 steps


@pytest.mark.parametrize("blend", [0.2, 1.0, 4.0])
def test_eq1_residuals_need_the_join_frames_re_expressed(zara, blend):
    lo, hi = zara.points.min(axis=0), zara.points.max(axis=0)
    top = (lo[0], hi[1] - 2.5, hi[0], hi[1])
    out, report = stitch(zara, region_pairs(zara, top, top), blend)
    assert report["spatial_at_joins"] >= 20         # groups leave together
    before = spatial_residuals(zara.points, zara.offsets, zara.spatial)
    after = spatial_residuals(out.points, out.offsets, out.spatial)
    assert np.abs(after - before).max() < 1e-9
    # The recorded c, d taken as they were would mean other offsets at the joins.
    kept = SpatialInteractions(a=out.spatial.a, i=out.spatial.i, b=out.spatial.b,
                               j=out.spatial.j, c=zara.spatial.c, d=zara.spatial.d)
    assert np.abs(spatial_residuals(out.points, out.offsets, kept) - before).max() > 0.2


def test_stitching_the_hopping_sample_keeps_its_temporal_interactions_apart(hopping):
    scene = hopping
    lo, hi = scene.points.min(axis=0), scene.points.max(axis=0)
    left = (lo[0], lo[1], -2.0, hi[1])
    pairs = region_pairs(scene, left, left)
    assert len(pairs) >= 10
    out, report = stitch(scene, pairs, 3.0)
    check_stitched(scene, out, report, pairs, 3.0)
    check_bridges_real(scene, out, report, pairs, 3.0)
    # The recorded offsets g stay; the residual t_a - t_b - g moves by the shift difference.
    old, new = scene.temporal, out.temporal
    before = scene.times[scene.offsets[old.a] + old.i] - scene.times[scene.offsets[old.b] + old.j]
    after = out.times[out.offsets[new.a] + new.i] - out.times[out.offsets[new.b] + new.j]
    changed = ~np.isclose(before, after, rtol=0, atol=1e-9)
    assert changed.sum() == report["temporal_offsets_changed"] > 0
