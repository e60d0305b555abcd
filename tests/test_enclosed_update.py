"""The update product of a drag (float32 on the displacement, threaded) against float64."""

import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import crowdcage_app.solve.enclosed_update as enclosed_update
from crowdcage_app.edit.session import EditSession
from crowdcage_app.solve.enclosed_update import EnclosedUpdate, EnclosedWeights


def exact(gesture, boundary):
    """eq. (4) with the padding blend, all in float64, from the cage's own arrays."""
    cage = gesture.cage
    return gesture.values_now + cage.padding[:, None] * (cage.mvc @ (boundary - gesture.now))


@pytest.fixture(scope="module")
def zara_gesture(zara):
    """A concave (L-shaped) cage over part of the real zara01 crowd, one vertex dragged."""
    x0, y0, x1, y1 = zara.extent()
    xm, ym = (x0 + x1) / 2, (y0 + y1) / 2
    session = EditSession(zara.copy())
    cage = session.lasso([[x0, y0], [x1, y0], [x1, ym], [xm, ym], [xm, y1], [x0, y1]],
                         margin=0.5)
    boundary = session.cage(cage).boundary
    gesture = session.begin_drag(cage, [{"vertex": 0, "to": (boundary[0] + 1.0).tolist()}])
    return gesture


def test_update_matches_float64_within_its_bound_on_real_data(zara_gesture, monkeypatch):
    gesture = zara_gesture
    rng = np.random.default_rng(1)
    k, m = gesture.enclosed.shape
    monkeypatch.setattr(enclosed_update, "BLOCK", 256)
    monkeypatch.setattr(enclosed_update, "BLOCKS_PER_THREAD", 2)
    assert k > 4 * enclosed_update.BLOCK      # several blocks on both threads
    assert gesture.enclosed.relative_error < 1e-5
    for scale in (0.01, 1.0, 30.0):
        boundary = gesture.now + scale * rng.standard_normal((m, 2))
        got = gesture.values(boundary)
        want = exact(gesture, boundary)
        assert got.shape == (k, 2) and got.dtype == np.float64
        largest = np.abs(boundary - gesture.now).max()
        error = np.abs(got - want).max()
        assert error <= gesture.enclosed.relative_error * largest, (scale, error)
        assert error > 0 or scale == 0     # really float32: the bound is what is tested


def test_points_that_do_not_move_keep_their_position_bit_for_bit(zara_gesture):
    gesture = zara_gesture
    np.testing.assert_array_equal(gesture.values(gesture.now), gesture.values_now)
    still = gesture.cage.padding == 0
    assert still.any()
    moved = gesture.values(gesture.now + 3.0)
    np.testing.assert_array_equal(moved[still], gesture.values_now[still])


def test_take_is_the_exact_float64_map(zara_gesture):
    gesture = zara_gesture
    index = np.arange(0, gesture.enclosed.shape[0], 97)
    boundary = gesture.now + np.random.default_rng(2).standard_normal(gesture.now.shape)
    maps = gesture.enclosed.take(index)
    np.testing.assert_allclose(maps(boundary), exact(gesture, boundary)[index],
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("k", [0, 1, 5, 64, 3 * 64 + 7, 40 * 64 + 1])
def test_every_block_size_and_split(k, monkeypatch):
    monkeypatch.setattr(enclosed_update, "BLOCK", 64)
    rng = np.random.default_rng(k)
    m = 7
    mvc = rng.random((k, m))
    mvc /= mvc.sum(axis=1, keepdims=True) if k else 1.0
    padding, values, boundary = rng.random(k), rng.standard_normal((k, 2)), rng.random((m, 2))
    update = EnclosedUpdate(EnclosedWeights(mvc, padding), values, boundary)
    target = boundary + rng.standard_normal((m, 2))
    want = values + padding[:, None] * (mvc @ (target - boundary))
    np.testing.assert_allclose(update(target), want, rtol=0,
                               atol=update.relative_error * np.abs(target - boundary).max())
    with pytest.raises(ValueError, match="boundary: expected shape"):
        update(target[:-1])
    # The bound's weight sums, summed in float32, still bound the float64 ones.
    assert update.weights.weight_sum >= np.abs(padding[:, None] * mvc).sum(axis=1).max(initial=0)


def test_a_second_drag_of_a_cage_uses_its_weights_again_and_lands_the_same(zara):
    x0, y0, x1, y1 = zara.extent()
    xm = (x0 + x1) / 2
    left, right = [[x0, y0], [xm, y0], [xm, y1], [x0, y1]], [[xm, y0], [x1, y0], [x1, y1], [xm, y1]]
    session, fresh = EditSession(zara.copy()), EditSession(zara.copy())
    first, second = session.lasso(left, margin=0.5), session.lasso(right, margin=0.5)
    fresh.lasso(left, margin=0.5), fresh.lasso(right, margin=0.5)
    shared = np.intersect1d(session.cage(first).point_indices, session.cage(second).point_indices)
    assert len(shared) == 0

    def drag(session, cage_id, dy):
        """Drag + release vertex 0 by ``dy``; the weights the drag's update used."""
        if session is fresh:
            session._enclosed_weights = None          # every drag makes its own
        boundary = session.cage(cage_id).current_boundary
        session.drag(cage_id, [{"vertex": 0, "to": [boundary[0, 0], boundary[0, 1] + dy]}])
        weights = session._gesture.enclosed.weights
        session.release(cage_id)
        return weights

    weights = drag(session, first, 1.0)
    assert drag(session, first, -0.5) is weights          # made once for both drags
    assert drag(session, second, 1.0) is not weights      # another cage: its own
    assert drag(session, first, 0.5) is not weights       # ... and the first's anew
    for cage_id, dy in ((first, 1.0), (first, -0.5), (second, 1.0), (first, 0.5)):
        drag(fresh, cage_id, dy)
    assert np.array_equal(session.scene.points, fresh.scene.points)
    assert not np.array_equal(session.scene.points, zara.points)


def test_blas_runs_on_one_thread_in_every_thread():
    """Set once at import (crowdcage_app.threads), so a worker thread sees it too."""
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, loaded after the package)

    seen = {}
    worker = threading.Thread(target=lambda: seen.update(
        {info["filepath"]: info["num_threads"] for info in threadpool_info()
         if info["user_api"] == "blas"}))
    worker.start()
    worker.join()
    assert len(seen) >= 1 and set(seen.values()) == {1}, seen
