"""Temporal cages through the EditSession: time warps, synchronisation, monotonic time."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdcage_app.edit.quality import edge_ratios, interaction_residuals, time_monotonic
from crowdcage_app.edit.session import EditSession
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.model import records_equal

from conftest import SAMPLE_SCENES

MARCH = SAMPLE_SCENES / "march.crowd"
HOPPING = SAMPLE_SCENES / "hopping.crowd"
BAND = [[2.0, 9.5], [12.0, 9.5], [12.0, 60.5], [2.0, 60.5]]  # t 2..12 s, rows 10..60


def test_time_warp_slows_the_enclosed_frames_and_undoes_bit_for_bit():
    original = load_scene(MARCH)
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(BAND, space="temporal")
    caged = session.scene.copy()
    c = session.cage(cage)
    assert c.space == "temporal" and len(c.rows) == original.n_characters
    session.drag(cage, [{"point": [7.0, 35.0], "to": [9.0, 35.0]}],
                 pins=[{"point": [3.0, 35.0]}])
    result = session.release(cage)
    lo, hi = result["interval_ratio_range"]
    assert 0.3 - 1e-9 <= lo and hi <= 3.0 + 1e-9
    scene = session.scene
    assert time_monotonic(scene)
    assert np.array_equal(scene.points, original.points)  # a temporal edit moves no path
    changed = np.flatnonzero(scene.times != original.times)
    assert len(changed) > 1000 and np.isin(changed, c.point_indices).all()
    # A frame in the middle of the dragged region now happens later.
    middle = original.offsets[35] + int(np.searchsorted(original.track(35), 7.0))
    assert scene.times[middle] > original.times[middle] + 0.5
    ratios = edge_ratios(session.cage(cage))
    assert ratios.min() >= 0.3 - 1e-6 and ratios.max() <= 3.0 + 1e-6
    assert session.undo()
    assert records_equal(session.scene, caged)
    assert session.redo() and time_monotonic(session.scene)


def test_synchronised_interactions_inside_the_cage_stay_in_sync():
    scene = load_scene(HOPPING)
    session = EditSession(scene)
    t0, t1 = scene.times.min(), scene.times.max()
    n = scene.n_characters
    cage = session.lasso([[t0 - 1, -0.5], [t1 + 1, -0.5], [t1 + 1, n - 0.5], [t0 - 1, n - 0.5]],
                         space="temporal")
    before = interaction_residuals(scene)["temporal_max_s"]
    mid = (t0 + t1) / 2
    session.drag(cage, [{"point": [mid, n / 2], "to": [mid + 2.0, n / 2]}])
    session.release(cage)
    assert time_monotonic(session.scene)
    assert interaction_residuals(session.scene)["temporal_max_s"] < before + 0.05


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shift=st.floats(-30.0, 30.0), at=st.floats(3.0, 11.0), row=st.floats(12.0, 58.0),
       pin=st.booleans())
def test_time_never_runs_backwards_after_any_temporal_drag(shift, at, row, pin):
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(BAND, space="temporal")
    pins = [{"vertex": 0}] if pin else []
    session.drag(cage, [{"point": [at, row], "to": [at + shift, row]}], pins=pins)
    session.release(cage)
    assert time_monotonic(session.scene)
    session.scene.copy()  # still a valid scene


def test_temporal_lasso_around_nothing_is_refused():
    session = EditSession(load_scene(MARCH))
    before = session.scene.copy()
    with pytest.raises(Exception, match="no"):
        session.lasso([[100.0, 1.0], [110.0, 1.0], [110.0, 5.0]], space="temporal")
    assert records_equal(session.scene, before)


def test_a_temporal_cage_follows_its_tracks_when_they_are_sorted():
    """Issue 14: temporal cages sit at the rows of the current sort, one undo step."""
    session = EditSession(load_scene(MARCH))
    cage_id = session.lasso(BAND, space="temporal")
    caged = session.scene.copy()
    before = session.cage(cage_id)
    n = session.scene.n_characters
    # Track 0 to the bottom: every other track one row up, the cage with them, exactly.
    assert session.sort_tracks("explicit", order=list(range(1, n)) + [0]) == []
    moved = session.cage(cage_id)
    assert np.array_equal(moved.boundary, before.boundary - [0.0, 1.0])
    assert np.allclose(moved.mvc, before.mvc, atol=1e-12) and np.array_equal(moved.padding, before.padding)
    assert np.array_equal(moved.rest, before.rest - [0.0, 1.0])
    assert np.array_equal(moved.rows, session.scene.track_rows.astype(float))
    assert session.history.labels()[-1] == "sort tracks"
    # A drag there moves the frames of the tracks now under it.
    session.drag(cage_id, [{"point": [7.0, 34.0], "to": [8.0, 34.0]}])
    session.release(cage_id)
    assert time_monotonic(session.scene)
    session.undo()
    # Reversed: the tracks of the cage are reordered, so it is made anew around them.
    assert session.sort_tracks("explicit", order=list(range(n))[::-1]) == [cage_id]
    remade = session.cage(cage_id)
    assert np.array_equal(remade.point_indices, before.point_indices)
    rows = session.scene.track_rows[np.unique(np.searchsorted(
        session.scene.offsets, remade.point_indices, side="right") - 1)]
    assert remade.boundary[:, 1].min() < rows.min() and rows.max() < remade.boundary[:, 1].max()
    assert remade.boundary[:, 1].max() - remade.boundary[:, 1].min() < np.ptp(rows) + 3
    assert session.undo() and session.undo()
    assert records_equal(session.scene, caged)
