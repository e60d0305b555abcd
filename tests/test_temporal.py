"""Temporal cages: the drag (eq. 10), snapback (eq. 11) and time that never runs backwards.

``python tests/test_temporal.py`` prints cold and warm snapback timings (a benchmark,
not a timed test).
"""

import statistics
from types import SimpleNamespace

import clarabel
import cvxpy as cp
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.geometry.mvc import mean_value_coordinates
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.solve import temporal
from crowdcage_app.solve.snapback import SnapbackError
from crowdcage_app.solve.temporal import TemporalProblem
from crowdcage_app.solve.temporal_rows import (TrackPoints, interval_ratios, new_times,
                                               sync_rows, time_rows, track_points,
                                               vertex_rows)

H_RANGE = (0.3, 3.0)


# -- scenes and cages in (time, track row) space ---------------------------------------
def tracks(rng: np.random.Generator, count: int, frames=(30, 80), step=(0.02, 0.1)):
    """CSR time tracks: ``offsets (N + 1,)``, ``times (P,)``, ``rows (P,)`` (track row)."""
    sizes = rng.integers(*frames, size=count)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    times = np.concatenate([rng.uniform(0, 1) + np.cumsum(rng.uniform(*step, s)) for s in sizes])
    return offsets, times, np.repeat(np.arange(count, dtype=float), sizes)


def star_cage(rng: np.random.Generator, centre, radii, n: int, concave: float) -> np.ndarray:
    """A counter-clockwise star polygon ``(n, 2)``; ``concave`` dents it (0: nearly convex)."""
    angles = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n
    r = 1 - concave * rng.uniform(0, 1, n)
    return np.stack([centre[0] + radii[0] * r * np.cos(angles),
                     centre[1] + radii[1] * r * np.sin(angles)], axis=1)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def enclose(polygon: np.ndarray, offsets: np.ndarray, times: np.ndarray, rows: np.ndarray,
            depth: float):
    """Enclosed points, their MVC and padding weights (ease-in/out over ``depth`` seconds
    from where the track crosses into the cage, as in section 4 of the paper)."""
    inside = np.flatnonzero(shapely.contains_xy(shapely.Polygon(polygon), times, rows))
    mvc = mean_value_coordinates(np.stack([times[inside], rows[inside]], axis=1), polygon)
    is_in = np.zeros(len(times), bool)
    is_in[inside] = True
    character = np.searchsorted(offsets, np.arange(len(times)), side="right") - 1
    gap = np.full(len(inside), np.inf)
    for k, p in enumerate(inside):
        first, last = offsets[character[p]], offsets[character[p] + 1] - 1
        left, right = p, p
        while left > first and is_in[left - 1]:
            left -= 1
        while right < last and is_in[right + 1]:
            right += 1
        if left > first:
            gap[k] = times[p] - times[left - 1]
        if right < last:
            gap[k] = min(gap[k], times[right + 1] - times[p])
    return inside, mvc, smoothstep(gap / depth)


def applied(offsets, times, track: TrackPoints, u_hat_x):
    """All reference times after the edit, ``(P,)``."""
    out = times.copy()
    out[track.rows] = new_times(u_hat_x, track.mu, track.gamma, track.t)
    return out


def increasing_everywhere(offsets, times) -> bool:
    steps = np.diff(times)
    same_track = np.ones(len(steps), bool)
    same_track[offsets[1:-1] - 1] = False
    return bool((steps[same_track] > 0).all())


def setup(seed: int, count: int = 5, n: int = 12, concave: float = 0.5, depth: float = 0.5):
    rng = np.random.default_rng(seed)
    offsets, times, rows = tracks(rng, count)
    centre = (np.median(times), (count - 1) / 2)
    radii = (0.35 * np.ptp(times), count / 2 + 0.3)
    polygon = star_cage(rng, centre, radii, n, concave)
    inside, mvc, gamma = enclose(polygon, offsets, times, rows, depth)
    return rng, offsets, times, polygon, track_points(inside, mvc, gamma, offsets, times)


def energy(polygon, F, f0, weights, u_hat_x, targets):
    """Eq. (10) without synchronisations, written out: an independent check."""
    u = polygon[:, 0]
    d, h = np.roll(u_hat_x, -1) - u_hat_x, np.roll(u, -1) - u
    return np.sum((d - h) ** 2) + np.sum(weights ** 2 * (F @ u_hat_x + f0 - targets) ** 2)


def check_snapped(problem: TemporalProblem, offsets, times, track, u_hat_x, h_range=H_RANGE):
    u = problem.u
    assert np.isfinite(u_hat_x).all()
    assert increasing_everywhere(offsets, applied(offsets, times, track, u_hat_x))
    steps, rest = np.roll(u_hat_x, -1) - u_hat_x, np.roll(u, -1) - u
    long = np.abs(rest) >= problem.min_interval
    ratios = interval_ratios(u_hat_x, u)[long]
    assert (ratios >= h_range[0] * (1 - 1e-9)).all() and (ratios <= h_range[1] * (1 + 1e-9)).all()
    assert (np.abs(steps[~long]) <= h_range[1] * problem.min_interval * (1 + 1e-9)).all()


# -- building blocks ---------------------------------------------------------------
def test_time_rows_new_times_and_mvc_agree():
    _, offsets, times, polygon, track = setup(0)
    rows, consts = time_rows(track.mu, track.gamma, track.t)
    u_hat = polygon[:, 0] + np.random.default_rng(1).normal(size=len(polygon))
    np.testing.assert_allclose(rows @ u_hat + consts,
                               new_times(u_hat, track.mu, track.gamma, track.t))
    # MVC reproduce the time coordinate, so the rest cage moves nothing.
    np.testing.assert_allclose(new_times(polygon[:, 0], track.mu, track.gamma, track.t), track.t,
                               atol=1e-9)


def test_track_points_adds_the_outside_neighbours():
    offsets = np.array([0, 5, 9])
    times = np.array([0.0, 1, 2, 3, 4, 10, 11, 12, 13])
    inside = np.array([2, 3, 5])        # character 0 frames 2-3, character 1 frame 0
    mvc = np.full((3, 4), 0.25)
    track = track_points(inside, mvc, np.array([0.5, 1.0, 0.7]), offsets, times)
    np.testing.assert_array_equal(track.rows, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(track.gamma, [0, 0.5, 1.0, 0, 0.7, 0])
    np.testing.assert_array_equal(track.pairs, [[0, 1], [1, 2], [2, 3], [4, 5]])
    np.testing.assert_array_equal(track.t, times[track.rows])
    assert (track.mu[track.gamma == 0] == 0).all()


# -- the drag (eq. 10) ----------------------------------------------------------------
def test_drag_without_pins_is_a_pure_time_shift():
    _, _, _, polygon, _ = setup(2)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([3], n))
    u_hat = problem.solve([polygon[3, 0] + 1.5])
    np.testing.assert_allclose(u_hat, polygon[:, 0] + 1.5, atol=1e-6)


def test_drag_minimises_eq_10_with_pins_points_and_syncs():
    rng, offsets, times, polygon, track = setup(3)
    n = len(polygon)
    u = polygon[:, 0]
    inside = np.flatnonzero(track.gamma > 0.5)
    a, b = inside[:2], inside[-2:]
    point_rows, point_consts = time_rows(track.mu[a[:1]], track.gamma[a[:1]], track.t[a[:1]])
    pin_rows, pin_consts = vertex_rows([0, n // 2], n)
    F, f0 = np.vstack([point_rows, pin_rows]), np.concatenate([point_consts, pin_consts])
    # Synchronise two inside points: one with another inside point, one with a frame
    # outside the cage (a constant, gamma = 0) at 33 s.
    side_a = time_rows(track.mu[a], track.gamma[a], track.t[a])
    side_b = time_rows(np.vstack([track.mu[b[0]], np.zeros(n)]),
                       np.array([track.gamma[b[0]], 0.0]), np.array([track.t[b[0]], 33.0]))
    G, g = sync_rows(side_a, side_b, track.t[a] - np.array([track.t[b[0]], 33.0]))
    problem = TemporalProblem(polygon, F, f0, sync=(G, g), wc=100.0, wm=20.0)
    targets = np.array([track.t[a[0]] + 0.8, u[0], u[n // 2]])
    u_hat = problem.solve(targets)
    # Least squares of the stacked, weighted system.
    D = np.roll(np.eye(n), 1, axis=1) - np.eye(n)
    A = np.vstack([D, 100.0 * F, 20.0 * G])
    rhs = np.concatenate([D @ u, 100.0 * (targets - f0), 20.0 * g])
    expected = np.linalg.lstsq(A, rhs, rcond=None)[0]
    np.testing.assert_allclose(u_hat, expected, atol=1e-6)
    # The handle (weight 100) wins over the synchronisations (weight 20) it conflicts with.
    moved = new_times(u_hat, track.mu[a[:1]], track.gamma[a[:1]], track.t[a[:1]])[0]
    assert moved - track.t[a[0]] >= 0.9 * 0.8


# -- snapback (eq. 11) ----------------------------------------------------------------
def test_snapback_leaves_a_drag_within_range_alone():
    _, offsets, times, polygon, track = setup(4)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0)
    targets = np.array([polygon[0, 0] + 0.01, polygon[n // 2, 0]])
    drag = problem.solve(targets)
    u_hat, result = problem.snapback(targets, drag)
    np.testing.assert_array_equal(u_hat, drag)
    assert (result.method, result.iterations, result.rounds) == ("unchanged", 0, 0)


@pytest.mark.parametrize("delta", [-40.0, -3.0, 0.7, 3.0, 40.0])
def test_snapback_restores_range_and_monotonic_time(delta):
    _, offsets, times, polygon, track = setup(5)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0)
    targets = np.array([polygon[0, 0] + delta, polygon[n // 2, 0]])
    drag = problem.solve(targets)
    assert not increasing_everywhere(offsets, applied(offsets, times, track, drag))
    u_hat, result = problem.snapback(targets)
    assert result.method == "qp" and result.success
    check_snapped(problem, offsets, times, track, u_hat)
    assert result.rate_min >= 0.1 * (1 - 1e-6)


def optimum(polygon, F, f0, weights, track, targets) -> float:
    """Eq. (11)'s least energy with every pair, by cvxpy: the reference."""
    n = len(polygon)
    x = cp.Variable(n)
    rows, consts = time_rows(track.mu, track.gamma, track.t)
    p, q = track.pairs[:, 0], track.pairs[:, 1]
    d = np.roll(np.eye(n), 1, axis=1) - np.eye(n)
    h = d @ polygon[:, 0]
    # Signed ratio bounds; intervals under 1% of the time extent bounded absolutely.
    short = 0.01 * np.ptp(polygon[:, 0])
    lo = np.where(np.abs(h) >= short, np.minimum(0.3 * h, 3 * h), -3 * short)
    hi = np.where(np.abs(h) >= short, np.maximum(0.3 * h, 3 * h), 3 * short)
    objective = (cp.sum_squares(d @ x - h)
                 + cp.sum_squares(cp.multiply(weights, F @ x + f0 - targets)))
    reference = cp.Problem(cp.Minimize(objective), [
        d @ x >= lo, d @ x <= hi,
        (rows[q] - rows[p]) @ x + consts[q] - consts[p] >= 0.1 * (track.t[q] - track.t[p])])
    reference.solve(solver="CLARABEL")
    return reference.value


def test_snapback_is_the_optimum_of_the_full_qp():
    # Cutting planes and pull-back give the optimum of eq. (11) with every pair
    # (measured over 120 drags: relative gap median 1.5e-9, max 3e-5).
    for seed, delta in ((6, -3.0), (7, 2.5), (8, 9.0), (13, -40.0)):
        _, offsets, times, polygon, track = setup(seed)
        n = len(polygon)
        F, f0 = vertex_rows([0, n // 2], n)
        problem = TemporalProblem(polygon, F, f0, track=track, active=0)
        targets = np.array([polygon[0, 0] + delta, polygon[n // 2, 0]])
        u_hat, result = problem.snapback(targets)
        assert result.method == "qp"
        weights = np.array([10.0, 100.0])   # the active handle's weight reduced to 10
        best = optimum(polygon, F, f0, weights, track, targets)
        assert energy(polygon, F, f0, weights, u_hat, targets) == pytest.approx(best, rel=1e-4)
        assert result.monotone_rows < len(track.pairs)   # only some pairs were needed


def test_interval_signs_and_vertical_edges():
    # A box cage: bottom edges run forwards in time, top edges backwards, and the
    # two sides are vertical (zero rest interval).
    rng = np.random.default_rng(9)
    offsets, times, rows = tracks(rng, 4)
    t0, t1 = np.quantile(times, [0.3, 0.7])
    bottom = np.linspace(t0, t1, 5)
    polygon = np.array([*[(t, -0.5) for t in bottom], *[(t, 3.5) for t in bottom[::-1]]])
    inside, mvc, gamma = enclose(polygon, offsets, times, rows, 0.4)
    track = track_points(inside, mvc, gamma, offsets, times)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([1, 7], n), track=track, active=0)
    rest = interval_ratios(polygon[:, 0], polygon[:, 0])
    assert np.isnan(rest[[4, 9]]).all()          # the vertical sides
    assert (np.diff(polygon[5:, 0]) < 0).all()   # the top runs backwards
    for delta in (-5.0, 5.0):
        targets = np.array([polygon[1, 0] + delta, polygon[7, 0]])
        u_hat, result = problem.snapback(targets)
        check_snapped(problem, offsets, times, track, u_hat)
        steps = np.roll(u_hat, -1) - u_hat
        assert (np.sign(steps[[0, 1, 2, 3]]) > 0).all() and (np.sign(steps[[5, 6, 7, 8]]) < 0).all()


def test_warm_snapbacks_reuse_the_solver():
    _, offsets, times, polygon, track = setup(10)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0)
    results = []
    for delta in (2.0, 2.1, 2.2, 1.9):
        targets = np.array([polygon[0, 0] + delta, polygon[n // 2, 0]])
        u_hat, result = problem.snapback(targets)
        check_snapped(problem, offsets, times, track, u_hat)
        results.append(result)
    assert results[0].rebuilt
    assert not any(r.rebuilt for r in results[1:])


def test_clarabel_finishes_what_osqp_cannot():
    # New rows go to Clarabel; a later call on the same rows to OSQP, warm-started from
    # Clarabel's answer, and back to Clarabel when OSQP stops short (here: at once).
    _, offsets, times, polygon, track = setup(11)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0,
                              max_iter=1)
    _, result = problem.snapback([polygon[0, 0] - 3.0, polygon[n // 2, 0]])
    assert result.rebuilt and result.fallbacks == 0 and result.rounds >= 1
    u_hat, result = problem.snapback([polygon[0, 0] - 3.3, polygon[n // 2, 0]])
    assert not result.rebuilt and result.fallbacks == result.rounds == 1
    check_snapped(problem, offsets, times, track, u_hat)


def test_a_cold_snapback_lands_where_a_warm_one_does():
    # The first call builds its rows from nothing, round by round; a warm call starts
    # from all of them; a problem that met other drags first starts from other rows.
    # All are the same optimum (pull-backs aside), and every pair holds.
    _, offsets, times, polygon, track = setup(7, n=24)
    n = len(polygon)
    rows = vertex_rows([0, n // 2], n)
    targets = np.array([polygon[0, 0] + 6.0, polygon[n // 2, 0]])
    cold_problem = TemporalProblem(polygon, *rows, track=track, active=0)
    cold, cold_result = cold_problem.snapback(targets)
    warm, warm_result = cold_problem.snapback(targets)
    seasoned = TemporalProblem(polygon, *rows, track=track, active=0)
    for delta in (-4.0, 2.0, 9.0):
        seasoned.snapback(np.array([polygon[0, 0] + delta, polygon[n // 2, 0]]))
    other, _ = seasoned.snapback(targets)
    assert cold_result.method == "qp" and cold_result.rounds > warm_result.rounds == 1
    weights = np.array([10.0, 100.0])
    best = energy(polygon, *rows, weights, cold, targets)
    for u_hat in (cold, warm, other):
        check_snapped(cold_problem, offsets, times, track, u_hat)
        assert energy(polygon, *rows, weights, u_hat, targets) == pytest.approx(best, rel=1e-4)


def test_candidates_from_a_few_blocks_never_end_the_rounds_early(monkeypatch):
    # A round first looks among the blocks of lowest bound; with one block only, most
    # rounds add from a partial look, and only a complete check may end them.
    monkeypatch.setattr(temporal, "FIRST_BLOCKS", 1)
    for seed, delta in ((8, 9.0), (13, -40.0)):
        _, offsets, times, polygon, track = setup(seed, n=24)
        n = len(polygon)
        F, f0 = vertex_rows([0, n // 2], n)
        problem = TemporalProblem(polygon, F, f0, track=track, active=0)
        targets = np.array([polygon[0, 0] + delta, polygon[n // 2, 0]])
        u_hat, result = problem.snapback(targets)
        assert result.method == "qp" and result.rounds > 1
        check_snapped(problem, offsets, times, track, u_hat)
        weights = np.array([10.0, 100.0])
        assert energy(polygon, F, f0, weights, u_hat, targets) == pytest.approx(
            optimum(polygon, F, f0, weights, track, targets), rel=1e-4)


def test_solver_failure_raises_snapback_error(monkeypatch):
    class Failing:
        def __init__(self, *args):
            pass

        def solve(self):
            return SimpleNamespace(x=[np.nan] * n, status="NumericalError", iterations=0,
                                   solve_time=0.0)

    _, offsets, times, polygon, track = setup(11)
    n = len(polygon)
    monkeypatch.setattr(clarabel, "DefaultSolver", Failing)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0,
                              max_iter=1)
    with pytest.raises(SnapbackError, match="temporal snapback failed") as error:
        problem.snapback([polygon[0, 0] - 3.0, polygon[n // 2, 0]])
    assert not error.value.result.success and error.value.result.message


@pytest.mark.parametrize("kwargs, message", [
    ({"h_range": (0.0, 3.0)}, "h_range"),
    ({"min_rate": 1.0}, "min_rate"),
    ({"active": 5}, "active"),
])
def test_bad_parameters_are_refused(kwargs, message):
    _, _, _, polygon, track = setup(12)
    with pytest.raises(ValueError, match=message):
        TemporalProblem(polygon, *vertex_rows([0], len(polygon)), track=track, **kwargs)


def test_bad_targets_are_refused():
    _, _, _, polygon, _ = setup(12)
    problem = TemporalProblem(polygon, *vertex_rows([0], len(polygon)))
    with pytest.raises(ValueError, match="targets: expected 1"):
        problem.solve([1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        problem.snapback([np.nan])


# -- time never runs backwards ---------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 6), n=st.integers(4, 16),
       concave=st.floats(0.0, 0.8), depth=st.floats(0.05, 2.0),
       handle=st.sampled_from(["vertex", "point", "vertex+pin", "point+pin"]),
       drag=st.one_of(st.floats(-5.0, 5.0), st.sampled_from([-1e3, -60.0, 60.0, 1e3])),
       min_rate=st.sampled_from([0.05, 0.1, 0.3]))
def test_time_never_runs_backwards(seed, count, n, concave, depth, handle, drag, min_rate):
    _, offsets, times, polygon, track = setup(seed, count, n, concave, depth)
    u = polygon[:, 0]
    inner = np.flatnonzero(track.gamma > 0)
    if handle.startswith("point") and len(inner):
        k = inner[len(inner) // 2]
        F, f0 = time_rows(track.mu[k:k + 1], track.gamma[k:k + 1], track.t[k:k + 1])
        grab = track.t[k]
    else:
        F, f0 = vertex_rows([0], n)
        grab = u[0]
    targets = [grab + drag]
    if handle.endswith("pin"):
        pin_rows, pin_consts = vertex_rows([n // 2], n)
        F, f0 = np.vstack([F, pin_rows]), np.concatenate([f0, pin_consts])
        targets.append(u[n // 2])
    problem = TemporalProblem(polygon, F, f0, track=track, active=0, min_rate=min_rate)
    u_hat, result = problem.snapback(targets)
    check_snapped(problem, offsets, times, track, u_hat)
    assert result.rate_min >= min_rate * (1 - 1e-6)


def test_real_pedestrian_tracks_keep_their_time_order(trajectories):
    scene = import_trajectories(trajectories / "ucy_univ" / "students003.txt").scene
    row = scene.track_rows[scene.point_character()].astype(float)
    # A concave temporal cage over 18 s of the students sequence, cutting through
    # tracks (each ~14 s long) on both sides, so the padding blends matter.
    polygon = np.array([[97.0, 140], [106, 175], [115, 135], [114, 320], [105, 270], [96, 325]])
    inside, mvc, gamma = enclose(polygon, scene.offsets, scene.times, row, 2.0)
    track = track_points(inside, mvc, gamma, scene.offsets, scene.times)
    assert len(inside) > 500 and len(np.unique(row[inside])) > 30 and (track.gamma < 1).any()
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([1, 4], n), track=track, active=0)
    for delta in (-25.0, -8.0, 8.0, 80.0):
        targets = [polygon[1, 0] + delta, polygon[4, 0]]
        drag = problem.solve(targets)
        assert not increasing_everywhere(scene.offsets, applied(scene.offsets, scene.times, track,
                                                                drag))
        u_hat, result = problem.snapback(targets, drag)
        check_snapped(problem, scene.offsets, scene.times, track, u_hat)
        assert result.rate_min >= 0.1 * (1 - 1e-6)


def benchmark(repeat: int = 20) -> None:
    """Cold (first) and warm (next, nearby target) snapback times on 12- and 40-gons."""
    for n in (12, 40):
        cold, warm, cold_qp, warm_qp = [], [], [], []
        for seed in range(repeat):
            rng, offsets, times, polygon, track = setup(seed, n=n)
            problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track,
                                      active=0)
            delta = rng.choice([-3.0, -1.0, 1.0, 3.0])
            for k in range(6):
                targets = [polygon[0, 0] + delta + 0.1 * rng.normal() * (k > 0), polygon[n // 2, 0]]
                _, result = problem.snapback(targets)
                if result.method == "qp":
                    (warm if k else cold).append(result.seconds)
                    (warm_qp if k else cold_qp).append(result.qp_seconds)
        ms = lambda xs: f"{statistics.median(xs) * 1e3:.2f} ms"  # noqa: E731
        print(f"n = {n}: cold {ms(cold)} (OSQP {ms(cold_qp)}), warm {ms(warm)} "
              f"(OSQP {ms(warm_qp)}), {len(cold)} cold and {len(warm)} warm QP solves")


if __name__ == "__main__":
    benchmark()


def test_a_round_adds_the_most_violated_rows_of_distinct_directions():
    _, offsets, times, polygon, track = setup(6)
    n = len(polygon)
    problem = TemporalProblem(polygon, *vertex_rows([0, n // 2], n), track=track, active=0)
    candidates = np.arange(len(problem.pairs))[::-1]
    added = problem._distinct(candidates, n)
    assert added[0] == candidates[0] and 1 < len(added) <= n
    rows = problem._rates.rows(added)
    unit = rows / np.linalg.norm(rows, axis=1, keepdims=True)
    cos = np.abs(unit @ unit.T)[np.triu_indices(len(added), 1)]
    assert cos.max() <= temporal.DISTINCT_COS
    # Consecutive frames of one track are nearly parallel: the plain n most violated
    # would have taken some such pairs.
    plain = problem._rates.rows(candidates[:n])
    plain = plain / np.linalg.norm(plain, axis=1, keepdims=True)
    assert np.abs(plain @ plain.T)[np.triu_indices(n, 1)].max() > temporal.DISTINCT_COS
