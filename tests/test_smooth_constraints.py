"""Block-bounded constraint checks against evaluating every constraint."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdcage_app.solve.smooth_constraints import SmoothConstraints


def smooth_rows(rng, q, n, tracks, roughness):
    """``(q, n)`` rows drifting along ``tracks`` runs, plus ``roughness`` noise; consts."""
    k = np.arange(q)
    run = np.array_split(k, min(tracks, q))
    rows = np.zeros((q, n))
    for part in run:
        phase = rng.uniform(0, 2 * np.pi, n)
        rows[part] = 0.2 * np.sin(phase + 0.01 * (part - part[0])[:, None])
    rows += roughness * rng.standard_normal((q, n))
    return rows, rng.uniform(0.5, 1.0, q)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), q=st.integers(1, 700), n=st.integers(3, 12),
       block=st.sampled_from([2, 5, 16]), tracks=st.integers(1, 9),
       roughness=st.sampled_from([0.0, 1e-3, 0.3]), scale=st.sampled_from([0.01, 1.0, 30.0]),
       level=st.sampled_from([0.0, -1e-6, 0.4]))
def test_below_and_minimum_are_exact(seed, q, n, block, tracks, roughness, scale, level):
    rng = np.random.default_rng(seed)
    rows, consts = smooth_rows(rng, q, n, tracks, roughness)
    origin = rng.uniform(-5, 5, n)
    checks = SmoothConstraints(rows, consts, origin, block)
    # A large common shift, as a temporal drag gives, plus a smaller deformation.
    x = origin + scale * (rng.uniform(-1, 1) + 0.3 * rng.standard_normal(n))
    every = rows @ x + consts
    index, values = checks.below(x, level)
    np.testing.assert_array_equal(index, np.flatnonzero(every < level))
    np.testing.assert_allclose(values, every[index], rtol=1e-9, atol=1e-9 * (1 + scale))
    assert checks.minimum(x) == pytest.approx(every.min(), rel=1e-9, abs=1e-9 * (1 + scale))
    np.testing.assert_allclose(checks.values(x, np.arange(q)), every, rtol=1e-9,
                               atol=1e-9 * (1 + scale))
    np.testing.assert_allclose(checks.rows(np.arange(q)), rows, atol=1e-12)
    # Bounds at x bound every point between the origin and x.
    bounds = checks.bounds(x)
    for fraction in (0.0, 0.3, 1.0):
        between = origin + fraction * (x - origin)
        value = rows @ between + consts
        lower = np.repeat(checks.toward_origin(bounds, fraction), block)[:q]
        assert (lower <= value + 1e-9 * (1 + scale)).all()
        assert checks.minimum(between, checks.toward_origin(bounds, fraction)) == pytest.approx(
            value.min(), rel=1e-9, abs=1e-9 * (1 + scale))


def test_smooth_rows_are_mostly_certified_without_evaluation():
    rng = np.random.default_rng(1)
    rows, consts = smooth_rows(rng, 19_200, 40, 100, 0.0)
    checks = SmoothConstraints(rows, consts, np.zeros(40))
    x = 0.5 * rng.standard_normal(40)
    every = rows @ x + consts
    lowest = every.reshape(-1, 16).min(axis=1)
    uncertain = checks.bounds(x) < 0
    assert uncertain[lowest < 0].all()
    clear = lowest > 0.1       # blocks well above their floor need no evaluation
    assert clear.sum() > 0.3 * len(lowest) and uncertain[clear].mean() < 0.02
    np.testing.assert_array_equal(checks.below(x)[0], np.flatnonzero(every < 0))


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="consts"):
        SmoothConstraints(np.zeros((4, 3)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="block"):
        SmoothConstraints(np.zeros((4, 3)), np.zeros(4), np.zeros(3), block=1)


def test_uncertain_blocks_lowest_first_and_evaluated_in_any_order():
    rng = np.random.default_rng(2)
    rows, consts = smooth_rows(rng, 1024, 8, 7, 1e-3)
    checks = SmoothConstraints(rows, consts, np.zeros(8))
    x = 3.0 * rng.standard_normal(8)
    bounds = checks.bounds(x)
    order = checks.uncertain(bounds, first=5)
    assert len(order) > 5
    np.testing.assert_array_equal(np.sort(order), np.flatnonzero(bounds < 0))
    lowest, rest = bounds[order[:5]], bounds[order[5:]]
    assert (np.diff(lowest) >= 0).all() and lowest.max() <= rest.min()
    index, values = checks.evaluate(x, order)
    np.testing.assert_array_equal(index // 16, np.repeat(order, 16))
    np.testing.assert_allclose(values, rows[index] @ x + consts[index], atol=1e-9)


def test_likely_lowest_points_into_each_block_near_its_least_value():
    rng = np.random.default_rng(3)
    rows, consts = smooth_rows(rng, 1600, 12, 10, 0.0)
    checks = SmoothConstraints(rows, consts, np.zeros(12))
    x = rng.standard_normal(12)
    blocks = np.arange(checks.n_blocks)[::-1]
    index = checks.likely_lowest(x, blocks)
    np.testing.assert_array_equal(index // 16, blocks)
    every = (rows @ x + consts).reshape(-1, 16)
    # Smooth rows: the parabola's pick is the block's least value, or within rounding.
    picked = every.reshape(-1)[index]
    np.testing.assert_allclose(picked, every.min(axis=1)[blocks], atol=1e-3)
