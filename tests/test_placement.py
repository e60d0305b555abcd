"""Placement edits of a cage's content: similarity, blend, retime, jitter, per character."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.geometry.padding import padding_weights
from crowdcage_app.geometry.placement import (RetimeError, blended, jitter, per_character,
                                              retimed, similarity)
from crowdcage_app.scene.fileformat import load_scene

from conftest import SAMPLE_SCENES


@pytest.fixture(scope="module")
def crossing():
    """The sample crossing: 100 walkers, 661 frames each at 30 fps."""
    return load_scene(SAMPLE_SCENES / "crossing.crowd")


def disc(scene, radius: float = 6.0) -> np.ndarray:
    """The points within ``radius`` of the origin: a round cage every walker crosses."""
    return np.flatnonzero(np.hypot(*scene.points.T) < radius)


def owners(offsets: np.ndarray, index: np.ndarray) -> np.ndarray:
    return np.searchsorted(offsets, index, side="right") - 1


def rotation(degrees: float) -> np.ndarray:
    a = np.deg2rad(degrees)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def first_break(times: np.ndarray, offsets: np.ndarray):
    """``(character, frame)`` of the first frame not after its predecessor, or None."""
    for c in range(len(offsets) - 1):
        steps = np.diff(times[offsets[c]:offsets[c + 1]])
        if (steps <= 0).any():
            return c, int(np.argmax(steps <= 0)) + 1
    return None


# -- similarity --------------------------------------------------------------------------

coordinate = st.floats(-100, 100)


def distances(a: np.ndarray) -> np.ndarray:
    """All pairwise distances ``(k, k)`` of ``a (k, 2)``."""
    return np.hypot(*(a[:, None] - a[None]).transpose(2, 0, 1))


def signed_angles(w: np.ndarray) -> np.ndarray:
    """Signed angles from ``w[0]`` to each of ``w[1:]``: signed, so a reflection shows."""
    return np.arctan2(w[1:, 1] * w[0, 0] - w[1:, 0] * w[0, 1], w[1:] @ w[0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate), min_size=3, max_size=8),
       st.tuples(coordinate, coordinate), st.floats(-360, 360), st.floats(0.1, 10),
       st.tuples(coordinate, coordinate))
def test_similarity_scales_every_distance_by_the_same_factor_and_keeps_angles(
        points, translate, rotate, scale, about):
    p = np.array(points)
    q = similarity(p, translate, rotate, scale, about)
    np.testing.assert_allclose(distances(q), scale * distances(p), rtol=1e-9, atol=1e-9)
    u, v = p[1:] - p[0], q[1:] - q[0]
    if (np.hypot(*u.T) > 1e-3).all():
        np.testing.assert_allclose(np.cos(signed_angles(v) - signed_angles(u)), 1, atol=1e-9)


def test_a_quarter_turn_about_a_point_then_a_translation():
    p = np.array([[2.0, 1.0], [1.0, 1.0], [1.0, 3.0]])
    q = similarity(p, translate=(10, 0), rotate=90, about=(1, 1))
    np.testing.assert_allclose(q, [[11, 2], [11, 1], [9, 1]], atol=1e-12)
    assert np.array_equal(q[1], [11, 1])   # the fixed point moves by the translation only
    np.testing.assert_allclose(similarity(p, scale=2, about=(1, 1)), [[3, 1], [1, 1], [1, 5]])


def test_identity_and_pure_translation_are_exact(crossing):
    p = crossing.points[:500]
    assert np.array_equal(similarity(p, about=(3.3, -7.1)), p)
    assert np.array_equal(similarity(p, translate=(0.1, 100000.1), about=(3.3, -7.1)),
                          p + [0.1, 100000.1])


@pytest.mark.parametrize("kwargs, message", [
    ({"scale": 0.0}, "scale: must be a finite factor > 0"),
    ({"scale": np.inf}, "scale: must be a finite factor > 0"),
    ({"rotate": np.nan}, "rotate: must be a finite number"),
    ({"translate": (1, 2, 3)}, "translate: expected two finite numbers"),
    ({"about": (0, np.inf)}, "about: expected two finite numbers"),
])
def test_similarity_refuses_bad_parameters_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        similarity(np.zeros((3, 2)), **kwargs)
    assert "\n" not in str(err.value)


# -- blended -----------------------------------------------------------------------------

def test_blend_is_bit_exact_at_the_ends_where_the_formula_alone_rounds():
    # 3.3 + (0.7 - 3.3) is 0.7000000000000002 and 100000.1 + (0.1 - 100000.1) misses too.
    before = np.array([3.3, 100000.1, 3.3, 100000.1, 3.3])
    after = np.array([0.7, 0.1, 0.7, 0.1, 0.7])
    gamma = np.array([1.0, 1.0, 0.0, 0.0, 0.25])
    assert before[0] + (after[0] - before[0]) != after[0]
    mixed = blended(before, after, gamma)
    assert np.array_equal(mixed[:2], after[:2]) and np.array_equal(mixed[2:4], before[2:4])
    assert mixed[4] == pytest.approx(3.3 + 0.25 * (0.7 - 3.3), abs=1e-15)


def test_blend_of_a_real_move_with_its_padding(crossing):
    index = disc(crossing)
    gamma = padding_weights(crossing.points, crossing.offsets, index, depth=1.0)
    before = crossing.points[index]
    after = similarity(before, translate=(0.3, -1.7), rotate=17, scale=1.1, about=(0.5, 0.5))
    mixed = blended(before, after, gamma)
    assert mixed.shape == before.shape
    ones, zeros = gamma == 1, gamma == 0
    assert ones.any() and zeros.any() and (~ones & ~zeros).any()
    assert np.array_equal(mixed[ones], after[ones]) and np.array_equal(mixed[zeros], before[zeros])
    np.testing.assert_allclose(mixed, before + gamma[:, None] * (after - before), atol=1e-12)


def test_blend_refuses_mismatched_shapes_and_weights_out_of_range():
    with pytest.raises(ValueError, match=r"before and after: expected the same shape"):
        blended(np.zeros((3, 2)), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match=r"gamma: expected \(3,\) padding weights in \[0, 1\]"):
        blended(np.zeros(3), np.zeros(3), [0, 0.5, 1.5])


# -- retimed -----------------------------------------------------------------------------

def test_a_wholly_enclosed_character_is_retimed_exactly(crossing):
    o = crossing.offsets
    index = np.arange(o[3], o[8])                       # characters 3 to 7 from end to end
    gamma = padding_weights(crossing.points, o, index)
    assert (gamma == 1).all()
    t = crossing.times[index]
    new = retimed(crossing.times, o, index, gamma, shift=1.5, speed=1.7)
    assert new.dtype == np.float64 and new.shape == t.shape
    np.testing.assert_allclose(new, t.min() + (t - t.min()) / 1.7 + 1.5, rtol=0, atol=1e-12)
    new = retimed(crossing.times, o, index, gamma, shift=-2.0, speed=0.5, t0=10.0)
    np.testing.assert_allclose(new, 10.0 + (t - 10.0) / 0.5 - 2.0, rtol=0, atol=1e-12)


def test_speed_one_and_no_shift_leave_every_time_bit_for_bit(crossing):
    index = disc(crossing)
    gamma = padding_weights(crossing.points, crossing.offsets, index)
    assert np.array_equal(retimed(crossing.times, crossing.offsets, index, gamma, 0.0, 1.0),
                          crossing.times[index])


@pytest.mark.parametrize("speed, shift", [(0.8, 0.0), (0.8, 2.0), (1.25, 0.0), (1.25, -2.0)])
def test_partly_enclosed_tracks_stay_increasing_under_a_moderate_retime(crossing, speed, shift):
    o, index = crossing.offsets, disc(crossing)
    gamma = padding_weights(crossing.points, o, index)     # half of each path, smoothstep
    assert len(np.unique(owners(o, index))) == crossing.n_characters and (gamma < 1).any()
    new = retimed(crossing.times, o, index, gamma, shift, speed)
    t = crossing.times[index]
    t1 = t.min() + (t - t.min()) / speed + shift
    np.testing.assert_allclose(new, t + gamma * (t1 - t), atol=1e-12)
    times = crossing.times.copy()
    times[index] = new
    assert first_break(times, o) is None
    # Where the weight is 0 the track joins its untouched frames without a jump.
    assert np.array_equal(new[gamma == 0], t[gamma == 0])


def test_an_extreme_slow_down_is_refused_naming_the_first_broken_track(crossing):
    o, index = crossing.offsets, disc(crossing)
    gamma = padding_weights(crossing.points, o, index)
    t = crossing.times[index]
    # The padding ramps from the slowed times (about 100 times later) back to the old
    # ones, so near the exit the times fall.
    times = crossing.times.copy()
    times[index] = t + gamma * (t.min() + (t - t.min()) / 0.01 - t)
    expected = first_break(times, o)
    assert expected is not None
    with pytest.raises(RetimeError) as err:
        retimed(crossing.times, o, index, gamma, 0.0, 0.01)
    assert (err.value.character, err.value.frame) == expected
    c, f = expected
    assert re.fullmatch(rf"track of character {c}: time would run backwards at frame {f} "
                        r"\(t [0-9.]+ s after [0-9.]+ s\)", str(err.value))
    assert isinstance(err.value, ValueError)


def test_a_short_ramp_breaks_even_a_mild_speed_up(crossing):
    # With 0.3 m of padding the ramp lasts a fraction of a second, less than what a
    # 25 % speed-up takes off a late frame.
    o, index = crossing.offsets, disc(crossing)
    gamma = padding_weights(crossing.points, o, index, depth=0.3)
    with pytest.raises(RetimeError, match=r"^track of character \d+: time would run backwards"):
        retimed(crossing.times, o, index, gamma, 0.0, 1.25)


def three_tracks():
    """Tracks of 6, 10 and 10 frames one second apart, all starting at 0."""
    times = np.r_[np.arange(6.0), np.arange(10.0), np.arange(10.0)]
    return times, np.array([0, 6, 16, 26])


def test_the_message_gives_the_track_the_frame_and_both_times():
    times, offsets = three_tracks()
    # Character 0 wholly enclosed; 1 and 2 leave after frame 5 through a steep ramp.
    ramp = [1, 1, 1, 0.5, 0.2, 0]
    index = np.r_[0:6, 6:12, 16:22]
    gamma = np.r_[np.ones(6), ramp, ramp]
    # speed 0.25 with t0 = 0: t' = 4 t, so frame 2 goes to 8 s and frame 3 to
    # 3 + 0.5 * (12 - 3) = 7.5 s.
    with pytest.raises(RetimeError) as err:
        retimed(times, offsets, index, gamma, 0.0, 0.25)
    assert str(err.value) == ("track of character 1: time would run backwards at frame 3 "
                              "(t 7.5 s after 8 s)")
    assert (err.value.character, err.value.frame) == (1, 3)
    new = retimed(times, offsets, index, gamma, 0.0, 0.8)   # t' = 1.25 t: still rising
    np.testing.assert_allclose(new[6:12], [0, 1.25, 2.5, 3.375, 4.2, 5])


def test_equal_times_are_refused_too():
    times, offsets = three_tracks()
    # Frames 0 and 1 of character 2 shifted by one second land on frame 2's time.
    with pytest.raises(RetimeError) as err:
        retimed(times, offsets, np.array([16, 17]), np.ones(2), 1.0, 1.0)
    assert str(err.value) == ("track of character 2: time would stand still at frame 2 "
                              "(t 2 s after 2 s)")


def test_times_that_differ_by_little_are_printed_apart():
    times, offsets = three_tracks()
    with pytest.raises(RetimeError) as err:
        retimed(times, offsets, np.array([6]), np.ones(1), 1.0 + 1e-9, 1.0)
    assert str(err.value) == ("track of character 1: time would run backwards at frame 1 "
                              "(t 1 s after 1.000000001 s)")


@pytest.mark.parametrize("shift, speed, message", [
    (0.0, 0.0, "speed: must be a factor in [0.01, 100], got 0.0"),
    (0.0, -1.0, "speed: must be a factor in [0.01, 100], got -1.0"),
    (0.0, 0.001, "speed: must be a factor in [0.01, 100], got 0.001"),
    (0.0, 101.0, "speed: must be a factor in [0.01, 100], got 101.0"),
    (0.0, np.inf, "speed: must be a factor in [0.01, 100], got inf"),
    (0.0, np.nan, "speed: must be a factor in [0.01, 100], got nan"),
    (np.inf, 1.0, "shift: must be seconds in [-1e+06, 1e+06], got inf"),
    (-2e6, 1.0, "shift: must be seconds in [-1e+06, 1e+06], got -2000000.0"),
    (np.nan, 1.0, "shift: must be seconds in [-1e+06, 1e+06], got nan"),
])
def test_retime_refuses_speeds_and_shifts_out_of_range(shift, speed, message):
    times, offsets = three_tracks()
    with pytest.raises(ValueError) as err:
        retimed(times, offsets, np.arange(6), np.ones(6), shift, speed)
    assert type(err.value) is ValueError and str(err.value) == message


def test_retime_checks_its_arrays():
    times, offsets = three_tracks()
    with pytest.raises(ValueError, match=r"point_indices: must be ascending indices below 26"):
        retimed(times, offsets, np.array([3, 2]), np.ones(2), 0.0, 1.0)
    with pytest.raises(ValueError, match=r"offsets: expected CSR offsets from 0 to 26"):
        retimed(times, offsets[:-1], np.arange(2), np.ones(2), 0.0, 1.0)
    with pytest.raises(ValueError, match=r"t0: must be a finite number"):
        retimed(times, offsets, np.arange(2), np.ones(2), 0.0, 1.0, t0=np.nan)
    assert retimed(times, offsets, np.zeros(0, np.int64), np.zeros(0), 0.0, 2.0).shape == (0,)


# -- jitter ------------------------------------------------------------------------------

def test_jitter_is_reproducible_for_a_seed_and_differs_for_another():
    a = jitter(50, translate=2.0, rotate=30.0, time=1.5, seed=7)
    b = jitter(50, translate=2.0, rotate=30.0, time=1.5, seed=7)
    c = jitter(50, translate=2.0, rotate=30.0, time=1.5, seed=8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not any(np.array_equal(x, y) for x, y in zip(a, c))
    offsets, angles, shifts = a
    assert offsets.shape == (50, 2) and angles.shape == (50,) and shifts.shape == (50,)
    assert (np.abs(offsets) <= 2).all() and (np.abs(angles) <= 30).all()
    assert (np.abs(shifts) <= 1.5).all()
    # Spread over the whole square, both signs on both axes.
    assert (offsets.min(axis=0) < -1).all() and (offsets.max(axis=0) > 1).all()


def test_jitter_keeps_its_pattern_when_an_amplitude_or_the_count_changes():
    offsets, angles, shifts = jitter(40, translate=1.0, rotate=10.0, time=0.0, seed=3)
    more = jitter(60, translate=4.0, rotate=10.0, time=2.0, seed=3)
    assert np.array_equal(more[0][:40], 4.0 * offsets)
    assert np.array_equal(more[1][:40], angles)
    assert np.array_equal(shifts, np.zeros(40))
    zero = jitter(5)
    assert all(not x.any() for x in zero)


@pytest.mark.parametrize("kwargs, message", [
    ({"translate": -0.1}, "translate: must be metres in [0, 100], got -0.1"),
    ({"translate": 101}, "translate: must be metres in [0, 100], got 101"),
    ({"rotate": 181}, "rotate: must be degrees in [0, 180], got 181"),
    ({"time": 3601.0}, "time: must be seconds in [0, 3600], got 3601.0"),
    ({"time": np.nan}, "time: must be seconds in [0, 3600], got nan"),
    ({"seed": -1}, "seed: must be an integer >= 0, got -1"),
    ({"seed": 1.5}, "seed: must be an integer >= 0, got 1.5"),
    ({"seed": True}, "seed: must be an integer >= 0, got True"),
    ({"n": -3}, "n: must be an integer >= 0, got -3"),
])
def test_jitter_refuses_amplitudes_out_of_range(kwargs, message):
    args = {"n": 4, **kwargs}
    with pytest.raises(ValueError) as err:
        jitter(**args)
    assert str(err.value) == message


# -- per_character -----------------------------------------------------------------------

def test_per_character_moves_each_enclosed_part_rigidly_about_its_own_centroid(crossing):
    o, index = crossing.offsets, disc(crossing, radius=3.0)
    offsets, angles, _ = jitter(crossing.n_characters, translate=1.0, rotate=45.0, seed=11)
    moved = per_character(crossing.points, o, index, offsets, angles)
    assert moved.shape == (len(index), 2)
    char = owners(o, index)
    for c in np.unique(char):
        mine = char == c
        p, q = crossing.points[index[mine]], moved[mine]
        centre = p.mean(axis=0)
        np.testing.assert_allclose(q, centre + offsets[c] + (p - centre) @ rotation(angles[c]).T,
                                   atol=1e-9)
        np.testing.assert_allclose(q.mean(axis=0), centre + offsets[c], atol=1e-9)


def test_per_character_leaves_characters_without_jitter_exact(crossing):
    o, index = crossing.offsets, disc(crossing)
    offsets, angles, _ = jitter(crossing.n_characters, translate=0.5, rotate=20.0, seed=2)
    still = np.arange(crossing.n_characters) % 3 == 0
    offsets[still], angles[still] = 0.0, 0.0
    moved = per_character(crossing.points, o, index, offsets, angles)
    kept = still[owners(o, index)]
    assert np.array_equal(moved[kept], crossing.points[index[kept]])
    assert not np.isclose(moved[~kept], crossing.points[index[~kept]]).all(axis=1).any()


def test_per_character_ignores_characters_with_no_enclosed_points():
    points = np.c_[np.arange(9.0), np.zeros(9)]
    offsets = np.array([0, 3, 6, 9])
    index = np.array([0, 1, 2, 6, 7])                  # character 1 has none
    moved = per_character(points, offsets, index, [[0, 0], [5, 5], [0, 1]], [90, 0, 0])
    np.testing.assert_allclose(moved, [[1, -1], [1, 0], [1, 1], [6, 1], [7, 1]], atol=1e-12)
    assert per_character(points, offsets, np.zeros(0, np.int64), np.zeros((3, 2)),
                         np.zeros(3)).shape == (0, 2)
    with pytest.raises(ValueError, match=r"translate and rotate: expected \(3, 2\) and \(3,\)"):
        per_character(points, offsets, index, np.zeros((2, 2)), np.zeros(3))
