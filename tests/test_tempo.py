"""Tempo in the time-track view (issue 14): a tick every second of each track's own
time, drawn where that frame is now, and bands where an edit changed the tempo."""

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtWidgets  # noqa: E402

from crowdcage_app.edit.session import EditSession  # noqa: E402
from crowdcage_app.scene.model import Scene  # noqa: E402
from crowdcage_app.ui import tempo_layer  # noqa: E402
from crowdcage_app.ui.tempo_layer import (interval_ratios, own_seconds, second_ticks,  # noqa: E402
                                          tempo_runs)
from crowdcage_app.ui.track_view import TrackView  # noqa: E402
from test_ui_editor import messages, window  # noqa: E402,F401


def two_tracks(fps=10.0, frames=51):
    """Two walkers recorded at ``fps`` for 5 s; the second one's time warped: its third
    second slowed to take 1.5 s."""
    t = np.arange(frames) / fps
    warped = t.copy()
    slow = (t >= 2.0) & (t < 3.0)
    warped[slow] = 2.0 + 1.5 * (t[slow] - 2.0)
    warped[t >= 3.0] += 0.5
    return Scene(names=["a", "b"], ids=np.arange(2), fps=np.full(2, fps),
                 offsets=np.array([0, frames, 2 * frames]), points=np.zeros((2 * frames, 2)),
                 times=np.r_[t, warped])


def test_second_ticks_follow_each_tracks_own_clock():
    scene = two_tracks()
    assert np.allclose(own_seconds(scene)[[0, 10, 51, 61]], [0.0, 1.0, 0.0, 1.0])
    ticks = second_ticks(scene)
    # Every whole second of own time, on both tracks: frames 0, 10, ..., 50.
    assert list(ticks) == [0, 10, 20, 30, 40, 50, 51, 61, 71, 81, 91, 101]
    # Where they are drawn: the warped track's third second lasts 1.5 s of scene time.
    assert np.allclose(np.diff(scene.times[ticks[6:]]), [1, 1, 1.5, 1, 1])
    assert list(second_ticks(scene, 2.0)) == [0, 20, 40, 51, 71, 91]


def test_interval_ratios_and_runs_find_the_slowed_second():
    scene = two_tracks()
    ratio = interval_ratios(scene)
    assert np.isnan(ratio[[50, 101]]).all()             # last frames have no interval
    assert np.allclose(ratio[:50], 1.0)
    first, last = tempo_runs(ratio, 1.1, np.inf)
    assert list(first) == [71] and list(last) == [81]   # frames of own seconds 2..3
    assert scene.times[first[0]] == pytest.approx(2.0) and scene.times[last[0]] == pytest.approx(3.5)
    assert tempo_runs(ratio, 0.0, 1 / 1.1)[0].size == 0


def test_the_track_view_draws_second_ticks_and_tempo_bands(qtbot):
    view = TrackView()
    qtbot.addWidget(view)
    view.resize(800, 300)
    view.show()
    qtbot.waitExposed(view)
    view.set_scene(two_tracks())
    view.setRange(xRange=(0, 6), yRange=(-0.5, 1.5), padding=0)
    QtWidgets.QApplication.processEvents()
    assert view.tempo.tick_count == 12
    slower = view.tempo.bands[2]                         # TEMPO_BINS: "slower"
    x, y = slower.getData()
    assert np.allclose(x, [2.0, 3.5]) and np.allclose(y, [1.0, 1.0])
    assert not slower.isVisible()
    view.tempo.show_tempo(True)
    assert slower.isVisible() and view.tempo.legend.isVisible()
    # A second narrower than the tick spacing: every 2nd, 5th, 10th... second.
    view.tempo.update_lod(px_per_s=2.0, row_px=20.0, show_ticks=True)
    assert view.tempo.tick_count == 4                    # own seconds 0 and 5 of both
    view.tempo.update_lod(px_per_s=2.0, row_px=2.0, show_ticks=False)
    assert view.tempo.tick_count == 0


def test_show_tempo_after_a_temporal_drag_marks_the_dragged_track(window):  # noqa: F811
    window.actions["tempo"].trigger()
    assert window.track.tempo.shown and window.actions["tempo"].isChecked()
    session: EditSession = window.session
    cage = session.lasso([[5, 4.5], [12, 4.5], [12, 20.5], [5, 20.5]], space="temporal")
    session.drag(cage, [{"point": [8.5, 12.0], "to": [9.5, 12.0]}],
                 pins=[{"point": [6.0, 12.0]}, {"point": [11.0, 12.0]}])
    session.release(cage)
    QtWidgets.QApplication.processEvents()
    scene = window.scene_data
    rows = {}
    for band, (_, _, label, _) in zip(window.track.tempo.bands, tempo_layer.TEMPO_BINS):
        x, y = band.getData()
        rows[label] = set(np.unique(y).astype(int)) if x is not None and len(x) else set()
    row = int(scene.track_rows[12])
    assert rows["slower"] == {row} and row in rows["faster"] | rows["over 2x faster"]
    window.actions["tempo"].trigger()
    assert not window.track.tempo.legend.isVisible()
