"""The editor driven as an animator drives it: real mouse events, shortcuts and menus.

Mouse events go to the views' viewports (see ``test_ui_widgets``); keys go to the
window, whose actions carry the shortcuts.  Each edit is checked in the scene, in the
undo history and in what the views draw.
"""

import json
import re
import threading

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from conftest import SAMPLE_SCENES  # noqa: E402
from crowdcage_app.edit import quality  # noqa: E402
from crowdcage_app.edit import session as session_module  # noqa: E402
from crowdcage_app.edit.script import run_script  # noqa: E402
from crowdcage_app.edit.session import EditSession  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene, save_scene  # noqa: E402
from crowdcage_app.scene.model import records_equal  # noqa: E402
from crowdcage_app.scene.sampling import positions_at  # noqa: E402
from crowdcage_app.ui.main_window import MainWindow  # noqa: E402
from crowdcage_app.ui.script_runner import apply_script  # noqa: E402
from crowdcage_app.ui.cage_item import INTERIOR, Handle as CageHandle  # noqa: E402
from test_ui_widgets import click, move, press, release, to_pixel  # noqa: E402

MARCH = SAMPLE_SCENES / "march.crowd"
Key = QtCore.Qt.Key
SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier
CTRL = QtCore.Qt.KeyboardModifier.ControlModifier


# -- helpers -----------------------------------------------------------------------------------
def key(window, k, modifiers=QtCore.Qt.KeyboardModifier.NoModifier):
    QTest.keyClick(window, k, modifiers)
    QtWidgets.QApplication.processEvents()


def stroke(view, points, closed=True, steps=6):
    """Draw a lasso (or an open line) through data ``points`` with the left button held."""
    pts = [to_pixel(view, x, y) for x, y in points]
    if closed:
        pts.append(pts[0])
    move(view, pts[0], buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, pts[0])
    for a, b in zip(pts[:-1], pts[1:]):
        for k in range(1, steps + 1):
            move(view, a + (b - a) * (k / steps))
    release(view, pts[-1])


def rect(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def settle(window, qtbot):
    """Wait for running jobs and drags, then let queued redraws happen."""
    qtbot.waitUntil(lambda: not window.busy, timeout=30_000)
    QtWidgets.QApplication.processEvents()


def handle_drag(window, qtbot, cage_id, vertex, delta_px, steps=10):
    view = window.spatial
    item = window.editor.layers["spatial"].items[cage_id]
    start = to_pixel(view, *item.vertices[vertex])
    end = start + QtCore.QPointF(*delta_px)
    move(view, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, start)
    for k in range(1, steps + 1):
        move(view, start + (end - start) * (k / steps))
    release(view, end)
    settle(window, qtbot)


@pytest.fixture
def messages(monkeypatch):
    """Message boxes answered without a person: warnings collected, questions 'Discard'."""
    shown = {"warning": [], "question": []}
    monkeypatch.setattr(QtWidgets.QMessageBox, "warning",
                        lambda parent, title, text: shown["warning"].append(text))
    answer = {"value": QtWidgets.QMessageBox.StandardButton.Discard}

    def question(parent, title, text, *args):
        shown["question"].append(text)
        return answer["value"]
    monkeypatch.setattr(QtWidgets.QMessageBox, "question", question)
    shown["answer"] = answer
    return shown


def show_window(qtbot, scene, path, state):
    """A 1280x860 editor window on ``scene``, exposed and active."""
    win = MainWindow(scene, path, state=state)
    qtbot.addWidget(win)
    win.resize(1280, 860)
    win.show()
    qtbot.waitExposed(win)
    win.activateWindow()
    QtWidgets.QApplication.processEvents()
    return win


@pytest.fixture
def window(qtbot, tmp_path, messages):
    path = tmp_path / "march.crowd"
    path.write_bytes(MARCH.read_bytes())
    win = show_window(qtbot, load_scene(path), path, tmp_path / "state")
    yield win
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Discard
    win.close()


def lasso(window, qtbot, polygon):
    """Lasso (L) ``polygon`` in the spatial view; returns the new cage's id."""
    key(window, Key.Key_L)
    stroke(window.spatial, polygon)
    settle(window, qtbot)
    return window.editor.selected_cages[0]


def lasso_block(window, qtbot, x0=10.0, x1=30.0):
    """Lasso the march between x0 and x1; returns the cage id."""
    return lasso(window, qtbot, rect(x0, -4.5, x1, 4.5))


def temporal_lasso(window, qtbot):
    """Lasso (L) rows 5..20 between 5 s and 12 s in the track view: a temporal cage."""
    key(window, Key.Key_L)
    window.track.setRange(xRange=(0, 20), yRange=(-0.5, 40.5), padding=0)
    QtWidgets.QApplication.processEvents()
    stroke(window.track, rect(5.0, 4.5, 12.0, 20.5))
    settle(window, qtbot)


# -- tests --------------------------------------------------------------------------------------
def test_lasso_in_the_spatial_view_makes_a_cage(window, qtbot):
    scene = window.scene_data
    cage_id = lasso_block(window, qtbot)
    assert window.tools.tool == "lasso" and len(scene.cages) == 1
    cage = scene.cages[0]
    x = scene.points[cage.point_indices, 0]
    assert cage.space == "spatial" and 9.9 <= x.min() and x.max() <= 30.1
    inside = (scene.points[:, 0] > 10.5) & (scene.points[:, 0] < 29.5)
    assert np.isin(np.flatnonzero(inside), cage.point_indices).all()
    assert window.editor.layers["spatial"].items[cage_id].selected
    assert window.windowTitle().endswith("march.crowd*")
    # The caged paths are a curve of their own, in the cage's colour.
    curve = window.spatial.layers.cages[0]
    assert len(curve.getData()[0]) > 0


def test_dragging_a_handle_moves_the_paths_and_release_snaps_back(window, qtbot):
    scene = window.scene_data
    before = scene.points.copy()
    cage_id = lasso_block(window, qtbot, 20.0, 40.0)
    key(window, Key.Key_V)
    cage = window.session.cage(cage_id)
    m = len(cage.boundary)
    top = int(np.argmax(cage.boundary[:, 1]))
    ruler = to_pixel(window.spatial, 0, 0) - to_pixel(window.spatial, 0, 1)   # px per metre (y)
    handle_drag(window, qtbot, cage_id, top, (0, -12 * ruler.y()))           # 12 m up
    moved = np.abs(scene.points - before).max(axis=1) > 1e-9
    assert moved.any() and np.isin(np.flatnonzero(moved), cage.point_indices).all()
    assert scene.points[:, 1].max() > before[:, 1].max() + 1.0
    # Released: snapped back into the edge ratio range (the drag stretched far beyond it).
    ratios = quality.edge_ratios(window.session.cage(cage_id))
    assert ratios.min() >= 0.5 - 1e-6 and ratios.max() <= 2.0 + 1e-6
    assert "snapback" in window.stats_label.text()
    assert window.session.history.labels() == ["lasso", "drag"]      # one drag, one step
    # The cage item shows the committed cage.
    item = window.editor.layers["spatial"].items[cage_id]
    assert np.allclose(item.vertices[:m], window.session.cage(cage_id).current_boundary)
    # The time cursor shows the characters where the edited paths are at that time.
    window.track.cursor.setValue(12.0)          # as a drag of the cursor does
    pos, _, present = positions_at(scene, window.current_time)
    x, y = window.spatial.characters.getData()
    assert window.current_time == pytest.approx(12.0)
    assert np.allclose(np.c_[x, y], pos[present])
    # Undo restores the scene bit for bit, redo brings the drag back.
    edited = scene.points.copy()
    key(window, Key.Key_Z, CTRL)
    assert np.array_equal(scene.points, before)
    key(window, Key.Key_Z, CTRL | SHIFT)
    assert np.array_equal(scene.points, edited)


def drawn_curves(view):
    """Rows and ``(r, 2)`` positions that the spatial view's path curves draw now."""
    return view.layers.rows, np.concatenate([np.c_[c.getData()] for c in view.layers.curves])


def drag_top_vertex(window, qtbot, cage_id):
    """Press the cage's top vertex and move it 70 px up in 7 moves, until the preview
    of the last move is shown; returns the pixel pressed."""
    view, item = window.spatial, window.editor.layers["spatial"].items[cage_id]
    cage = window.session.cage(cage_id)
    start = to_pixel(view, *item.vertices[int(np.argmax(cage.boundary[:, 1]))])
    move(view, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, start)
    for k in range(1, 8):
        move(view, start + QtCore.QPointF(0, -10 * k))
    # The preview of the last move (an earlier one may be shown first when the solver
    # is quick enough to answer a move before the next arrives).
    drags = window.drags
    qtbot.waitUntil(lambda: drags._shown_request == drags.last_request > 0, timeout=10_000)
    return start


def test_a_drag_preview_draws_the_moved_paths_and_release_all_of_them(window, qtbot):
    scene = window.scene_data
    before = scene.points.copy()
    cage_id = lasso_block(window, qtbot, 20.0, 40.0)
    key(window, Key.Key_V)
    view, item = window.spatial, window.editor.layers["spatial"].items[cage_id]
    cage = window.session.cage(cage_id)
    still, _ = drawn_curves(view)
    start = drag_top_vertex(window, qtbot, cage_id)
    # The paths drawn are the cage's map of the boundary on screen (eq. 3 with the
    # padding blend), every other frame of the still picture; the scene is untouched.
    boundary = item.vertices[:len(cage.boundary)]
    moved = before.copy()
    weights = cage.padding[:, None] * cage.mvc
    moved[cage.point_indices] += weights @ (boundary - cage.current_boundary)
    rows, xy = drawn_curves(view)
    assert np.isin(rows, still).all() and len(rows) < 0.6 * len(still)
    assert np.abs(xy - moved[rows]).max() < 1e-9
    assert np.abs(xy - before[rows]).max() > 1.0 and np.array_equal(scene.points, before)
    release(view, start + QtCore.QPointF(0, -70))
    settle(window, qtbot)
    # Released: the committed paths at the full detail of the still picture.
    rows, xy = drawn_curves(view)
    assert np.array_equal(rows, still) and np.array_equal(xy, scene.points[rows])
    assert not np.array_equal(scene.points, before)


def test_escape_cancels_a_drag_and_leaves_the_scene(window, qtbot):
    cage_id = lasso_block(window, qtbot)
    key(window, Key.Key_V)
    snapshot = window.scene_data.copy()
    view, item = window.spatial, window.editor.layers["spatial"].items[cage_id]
    start = to_pixel(view, *item.vertices[0])
    move(view, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, start)
    for k in range(1, 8):
        move(view, start + QtCore.QPointF(8 * k, 0))
    qtbot.waitUntil(lambda: window.drags._shown > 0, timeout=10_000)
    QTest.keyClick(view, Key.Key_Escape)
    release(view, start + QtCore.QPointF(60, 0))
    settle(window, qtbot)
    assert records_equal(window.scene_data, snapshot)
    assert np.allclose(item.vertices, window.session.cage(cage_id).current_vertices)
    assert np.array_equal(window.spatial.drawn_points, snapshot.points)


def test_cut_merge_crop_append_convert_delete_from_shortcuts_and_menus(window, qtbot, messages):
    scene, editor = window.scene_data, window.editor
    cage_id = lasso_block(window, qtbot, 10.0, 40.0)
    n_points = len(window.session.cage(cage_id).point_indices)
    key(window, Key.Key_C)                                  # cut tool: a line across
    stroke(window.spatial, [(25.0, -6.0), (25.0, 6.0)], closed=False)
    settle(window, qtbot)
    halves = [c.id for c in scene.cages]
    assert len(halves) == 2 and sum(len(c.point_indices) for c in scene.cages) == n_points
    key(window, Key.Key_V)                                  # select both halves, merge (M)
    click(window.spatial, to_pixel(window.spatial, 15.0, 0.3))
    second = to_pixel(window.spatial, 35.0, 0.3)
    move(window.spatial, second, buttons=QtCore.Qt.MouseButton.NoButton)
    press(window.spatial, second, SHIFT)                    # Shift+click adds to the selection
    release(window.spatial, second, SHIFT)
    assert sorted(editor.selected_cages) == sorted(halves)
    key(window, Key.Key_M)
    settle(window, qtbot)
    assert messages["warning"] == []
    assert len(scene.cages) == 1 and len(scene.cages[0].point_indices) == n_points
    merged = scene.cages[0].id
    key(window, Key.Key_X)                                  # crop to x < 20
    stroke(window.spatial, rect(8.0, -5.0, 20.0, 5.0))
    settle(window, qtbot)
    assert scene.points[scene.cages[0].point_indices, 0].max() <= 20.1
    key(window, Key.Key_L, SHIFT)                           # append x in 50..60
    assert window.tools.tool == "append"
    stroke(window.spatial, rect(50.0, -5.0, 60.0, 5.0))
    settle(window, qtbot)
    assert scene.points[scene.cages[0].point_indices, 0].max() >= 59.0
    menu_action(window, "&Cage", "Convert Space / &Time").trigger()   # the menu item
    settle(window, qtbot)
    assert scene.cages[0].space == "temporal" and editor.layers["temporal"].items
    key(window, Key.Key_Delete)
    assert scene.cages == []
    assert window.session.history.labels() == [
        "lasso", "cut", "merge", "crop", "append", "convert", "delete cage"]
    for _ in range(6):
        key(window, Key.Key_Z, CTRL)
    assert [c.id for c in scene.cages] == [cage_id]
    assert window.session.history.labels() == ["lasso"]
    key(window, Key.Key_Z, CTRL | SHIFT)
    key(window, Key.Key_Z, CTRL | SHIFT)
    assert [c.id for c in scene.cages] == [merged]


def menu_action(window, menu_title, text):
    menu = next(a.menu() for a in window.menuBar().actions() if a.text() == menu_title)
    return next(a for a in menu.actions() if a.text() == text)


def test_lasso_in_the_track_view_makes_a_temporal_cage_and_sorting_is_undoable(window, qtbot):
    scene, track = window.scene_data, window.track
    temporal_lasso(window, qtbot)
    assert len(scene.cages) == 1 and scene.cages[0].space == "temporal"
    rows = scene.track_rows[np.searchsorted(scene.offsets, scene.cages[0].point_indices, "right") - 1]
    assert rows.min() >= 5 and rows.max() <= 20
    assert window.editor.layers["temporal"].items
    rows_before = scene.track_rows.copy()
    menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "T&racks")
    sort = next(a.menu() for a in menu.actions() if a.menu() is not None)
    messages_seen = []
    window.editor.message.connect(messages_seen.append)
    next(a for a in sort.actions() if a.text() == "by &y").trigger()
    assert not np.array_equal(scene.track_rows, rows_before)
    assert track.row_order() == list(np.argsort(scene.track_rows))
    # The cage is drawn over its tracks at their new rows (sorting by y spreads them:
    # the cage is made anew there, and the status bar says so).
    cage = scene.cages[0]
    item = window.editor.layers["temporal"].items[cage.id]
    new_rows = scene.track_rows[np.searchsorted(scene.offsets, cage.point_indices, "right") - 1]
    assert item.vertices[:, 1].min() < new_rows.min() and new_rows.max() < item.vertices[:, 1].max()
    assert "made anew" in messages_seen[-1]
    key(window, Key.Key_Z, CTRL)
    assert np.array_equal(scene.track_rows, rows_before)
    item = window.editor.layers["temporal"].items[scene.cages[0].id]
    assert item.vertices[:, 1].min() > 4 and item.vertices[:, 1].max() < 21


def test_pin_tool_pins_handles_and_adds_point_handles(window, qtbot):
    cage_id = lasso_block(window, qtbot)
    key(window, Key.Key_P)
    layer = window.editor.layers["spatial"]
    item = layer.items[cage_id]
    click(window.spatial, to_pixel(window.spatial, *item.vertices[3]))
    assert list(item.pinned) == [3]
    click(window.spatial, to_pixel(window.spatial, 20.0, 0.2))
    assert len(item.interior_points) == 1
    handles, pins = layer.handle_specs(cage_id, item.handle_at(
        item.mapFromScene(window.spatial.getViewBox().mapViewToScene(
            QtCore.QPointF(*item.vertices[5])))), (0.0, 0.0))
    assert handles == [{"vertex": 5, "to": [0.0, 0.0]}] and pins[0] == {"vertex": 3}
    click(window.spatial, to_pixel(window.spatial, *item.vertices[3]))
    assert list(item.pinned) == []


def test_save_close_and_reopen_gives_the_same_scene(window, qtbot, tmp_path, messages):
    lasso_block(window, qtbot)
    edited = window.scene_data.copy()
    key(window, Key.Key_S, CTRL)
    settle(window, qtbot)
    assert not window.windowTitle().endswith("*")
    assert not (tmp_path / "march.crowd.saving").exists()
    assert window.close()
    assert messages["question"] == []                      # nothing unsaved: no question
    again = MainWindow(load_scene(tmp_path / "march.crowd"), tmp_path / "march.crowd",
                       state=tmp_path / "state")
    qtbot.addWidget(again)
    assert records_equal(again.scene_data, edited)
    assert again.recent_files()[0] == (tmp_path / "march.crowd").resolve()
    again.close()


def test_unsaved_changes_ask_before_closing_and_a_broken_file_keeps_the_scene(
        window, qtbot, tmp_path, messages):
    lasso_block(window, qtbot)
    bad = tmp_path / "broken.crowd"
    bad.write_bytes(b"\x00garbage")
    cages = list(window.scene_data.cages)
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Cancel
    assert not window.open_path(bad)                        # cancelled at the question
    assert len(messages["question"]) == 1
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Discard
    assert not window.open_path(bad)
    assert window.scene_data.cages == cages and window.windowTitle().endswith("*")
    assert len(messages["warning"]) == 1 and "broken.crowd" in messages["warning"][0]
    assert "\n" not in messages["warning"][0]
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Cancel
    assert not window.close()                               # Cancel keeps the window open
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Discard


def test_an_internal_error_autosaves_shows_a_dialog_and_keeps_the_scene(window, qtbot,
                                                                       monkeypatch):
    import sys

    from crowdcage_app.ui.app import install_error_dialog

    monkeypatch.setattr(sys, "excepthook", sys.excepthook)    # restored afterwards
    shown = []
    monkeypatch.setattr(QtWidgets.QMessageBox, "critical",
                        lambda parent, title, text: shown.append((title, text)))
    lasso_block(window, qtbot)
    kept = window.scene_data.copy()
    install_error_dialog(window)
    # What PySide6 does with an exception escaping a slot.
    sys.excepthook(RuntimeError, RuntimeError("boom"), None)
    assert shown and shown[0][0] == "Internal error" and "RuntimeError: boom" in shown[0][1]
    assert "recovery copy was saved" in shown[0][1]
    copy = window.recovery.copy_path(window.path)
    assert copy.is_file() and records_equal(load_scene(copy), kept)
    assert records_equal(window.scene_data, kept) and window.session.history.labels() == ["lasso"]


def test_autosave_and_recovery_after_a_crash(window, qtbot, tmp_path, messages):
    lasso_block(window, qtbot)
    window.autosave()
    window.recovery.wait()
    copy = window.recovery.copy_path(window.path)
    assert copy.is_file()
    edited = window.scene_data.copy()
    # A crash: the window never closes; the next start finds the copy and offers it.
    again = MainWindow(load_scene(window.path), window.path, state=tmp_path / "state")
    qtbot.addWidget(again)
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Yes
    assert again.offer_recovery()
    assert records_equal(again.scene_data, edited) and again.windowTitle().endswith("*")
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Discard
    again.close()
    assert not copy.exists()


def test_a_cancelled_long_edit_leaves_the_scene_and_the_history(window, qtbot, monkeypatch):
    scene = window.scene_data
    first = lasso_block(window, qtbot, 10.0, 30.0)
    kept = window.session.cage(first)
    key(window, Key.Key_Z, CTRL)                            # undone: Redo brings it back
    assert scene.cages == [] and window.actions["redo"].isEnabled()
    revision, labels = scene.revision, window.session.history.labels()
    # The next cage takes until the test lets it finish: the progress dialog shows.
    go_on, build_cage = threading.Event(), session_module.build_cage
    monkeypatch.setattr(session_module, "build_cage",
                        lambda *args, **kwargs: go_on.wait(10) and build_cage(*args, **kwargs))
    changes = []
    scene.changed.connect(changes.append)
    key(window, Key.Key_L)
    stroke(window.spatial, rect(40.0, -4.5, 60.0, 4.5))
    dialog = window.findChild(QtWidgets.QProgressDialog)
    qtbot.waitUntil(lambda: dialog.isVisible(), timeout=5_000)
    QTest.mouseClick(dialog.findChild(QtWidgets.QPushButton), QtCore.Qt.MouseButton.LeftButton)
    go_on.set()
    settle(window, qtbot)
    scene.changed.disconnect(changes.append)
    assert changes == [] and scene.revision == revision and scene.cages == []
    assert window.session.history.labels() == labels and window.actions["redo"].isEnabled()
    key(window, Key.Key_Z, CTRL | SHIFT)                    # Redo: the first lasso, as before
    assert [c.id for c in scene.cages] == [first]
    assert np.array_equal(scene.cages[0].point_indices, kept.point_indices)
    assert not window.actions["redo"].isEnabled()


def test_parameters_panel_edits_the_session_parameters(window):
    box = window.params_panel.boxes["Cage margin (m)"]
    box.setValue(2.5)
    assert window.session.params.margin == 2.5
    window.params_panel.boxes["Edge ratio max"].setValue(3.0)
    assert window.session.params.edge_ratio == (0.5, 3.0)
    window.params_panel.boxes["Collision radius (m)"].setValue(0.4)
    assert window.session.params.collision_radius == 0.4
    strategy = window.params_panel.strategy
    strategy.setCurrentIndex(strategy.findData("spatial"))
    assert window.session.params.collision_strategy == "spatial"
    model = window.params_panel.choices["Drag model"]
    assert model.currentData() == "landing"
    model.setCurrentIndex(model.findData("paper"))
    assert window.session.params.drag_model == "paper"


def test_a_script_through_the_editor_equals_the_headless_session(window, qtbot, tmp_path):
    script = {"ops": [
        {"op": "lasso", "id": "c1", "polygon": rect(-2, -4, 40, 4)},
        {"op": "lasso", "id": "c2", "polygon": rect(40.5, -4, 78, 4)},
        {"op": "drag", "cage": "c2", "handles": [{"point": [60, 0], "to": [62, 6]}],
         "pins": [{"point": [45, 0]}]},
        {"op": "release", "cage": "c2"},
        {"op": "cut", "cage": "c1", "line": [[20, -6], [20, 6]], "ids": ["a", "b"]},
        {"op": "convert", "cage": "b", "id": "t1"},
        {"op": "undo"}, {"op": "redo"},
    ]}
    apply_script(window, script)
    headless = EditSession(load_scene(MARCH))
    run_script(headless, script["ops"])
    assert records_equal(window.scene_data, headless.scene)
    assert window.session.history.labels() == headless.history.labels()


def test_command_line_script_and_screenshot(tmp_path, capsys):
    from crowdcage_app.cli import main
    scene_path = tmp_path / "m.crowd"
    save_scene(load_scene(MARCH), scene_path)
    script = tmp_path / "edit.json"
    script.write_text(json.dumps({"ops": [
        {"op": "lasso", "polygon": rect(-2, -4, 40, 4)},
        {"op": "drag", "cage": "c1", "handles": [{"vertex": 0, "to": [-4.0, 8.0]}]},
        {"op": "release", "cage": "c1"}]}))
    png = tmp_path / "shot.png"
    assert main([str(scene_path), "--script", str(script), "--screenshot", str(png)]) == 0
    image = QtGui.QImage(str(png))
    assert image.width() >= 1280 and image.height() >= 800
    assert records_equal(load_scene(scene_path), load_scene(MARCH))   # the file is untouched
    script.write_text(json.dumps({"ops": [{"op": "lasso", "polygon": rect(-2, -4, 40, 4)},
                                          {"op": "crop", "cage": "c9", "polygon": rect(0, 0, 1, 1)}]}))
    capsys.readouterr()
    assert main([str(scene_path), "--script", str(script), "--screenshot", str(png)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("crowdcage: error: op 1 (crop):") and "c9" in err and "\n" not in err


def drag_latest_vertex_later(window, qtbot):
    """Drag the first temporal cage's latest vertex 80 px later in 8 moves, release."""
    track = window.track
    item = window.editor.layers["temporal"].items[window.scene_data.cages[0].id]
    right = int(np.argmax(item.vertices[:len(item.cage.boundary), 0]))
    start = to_pixel(track, *item.vertices[right])
    move(track, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(track, start)
    for k in range(1, 9):
        move(track, start + QtCore.QPointF(10 * k, 0))
    release(track, start + QtCore.QPointF(80, 0))
    settle(window, qtbot)


def test_dragging_a_temporal_handle_moves_times_forward_only(window, qtbot):
    scene = window.scene_data
    temporal_lasso(window, qtbot)
    key(window, Key.Key_V)
    before = scene.times.copy()
    drag_latest_vertex_later(window, qtbot)
    assert window.session.history.labels() == ["lasso", "drag"]
    changed = np.flatnonzero(scene.times != before)
    assert len(changed) and np.isin(changed, scene.cages[0].point_indices).all()
    assert quality.time_monotonic(scene)


def test_a_temporal_handle_between_pins_lands_under_the_cursor(window, qtbot):
    """Issue 14: the dragged frame follows the mouse, the pinned frames and the tracks
    far from the handle keep their times, and the status bar says it landed."""
    scene, track = window.scene_data, window.track
    temporal_lasso(window, qtbot)
    before = scene.times.copy()
    cage_id = scene.cages[0].id
    layer = window.editor.layers["temporal"]
    # The handle by a Pin tool click; the pins through the layer (as in the spatial test).
    key(window, Key.Key_P)
    click(track, to_pixel(track, 8.5, 12.0))
    for pin in ((6.0, 12.0), (11.0, 12.0)):
        layer.add_interior(cage_id, pin)
        layer.toggle_pin(cage_id, CageHandle(INTERIOR, len(layer.handles[cage_id].interior_pinned) - 1))
    item = layer.items[cage_id]
    handle = item.interior_points[0].copy()
    assert handle == pytest.approx((8.5, 12.0), abs=0.1)     # a pixel of rounding
    key(window, Key.Key_V)
    messages_seen = []
    window.editor.message.connect(messages_seen.append)
    start = to_pixel(track, *handle)
    end = to_pixel(track, handle[0] + 1.0, handle[1])
    move(track, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(track, start)
    for k in range(1, 11):
        move(track, start + (end - start) * (k / 10))
        if window.drags.active:
            qtbot.waitUntil(lambda: window.drags.start is not None, timeout=30_000)
        qtbot.wait(15)
    release(track, end)
    settle(window, qtbot)
    assert window.session.history.labels() == ["lasso", "drag"]
    dropped = track.getPlotItem().vb.mapSceneToView(track.mapToScene(end.toPoint())).x()
    c = int(np.flatnonzero(scene.track_rows == 12)[0])
    rows = slice(scene.offsets[c], scene.offsets[c + 1])
    moved_to = float(np.interp(handle[0], before[rows], scene.times[rows]))
    assert moved_to == pytest.approx(dropped, abs=0.02 * abs(dropped - handle[0]))
    for t in (6.0, 11.0):
        assert float(np.interp(t, before[rows], scene.times[rows])) == pytest.approx(t, abs=1e-6)
    far = int(np.flatnonzero(scene.track_rows == 5)[0])
    far_move = np.abs(scene.times - before)[scene.offsets[far]:scene.offsets[far + 1]].max()
    assert far_move <= 1e-9, far_move
    assert quality.time_monotonic(scene)
    assert messages_seen[-1].startswith("drag: landed"), messages_seen[-1]


@pytest.fixture
def crossing(qtbot, tmp_path, messages):
    """An editor window on the crossing sample, collision radius 0.3 m."""
    path = SAMPLE_SCENES / "crossing.crowd"
    win = show_window(qtbot, load_scene(path), path, tmp_path)
    win.session.params.collision_radius = 0.3
    yield win
    assert messages["warning"] == []
    win.close()


def test_resolve_collisions_from_the_menu_is_one_undo_step(crossing, qtbot):
    win = crossing
    before = win.session.scene.copy()
    assert quality.min_distance(before, step=0.1) < 0.3
    win.actions["resolve"].trigger()
    settle(win, qtbot)
    assert quality.min_distance(win.session.scene, step=0.1) > 0.29
    assert win.windowTitle().endswith("*") or "*" in win.windowTitle()
    # At r = 0.3 pushing alone clears the crossing within 1.5 m: nobody waits (issue 14).
    assert np.array_equal(win.session.scene.times, before.times)
    assert re.fullmatch(r"resolve collisions: \d+ close pairs -> 0 \(r = 0\.30 m\); paths "
                        r"moved up to [\d.]+ m; nobody waits \(pushing alone stayed within "
                        r"1\.5 m\)", win.statusBar().currentMessage())
    key(win, Key.Key_Z, CTRL)
    assert records_equal(win.session.scene, before)
    framed = win.track.viewbox.viewRange()[0]
    # With "Push alone up to" 0 walkers wait (and catch up where their tracks leave
    # time for it): playback reaches every last frame, the time-track view (framing
    # every track before) frames them still, and the status bar says what changed.
    win.params_panel.boxes["Push alone up to (m)"].setValue(0.0)
    win.actions["resolve"].trigger()
    settle(win, qtbot)
    end = float(win.session.scene.times.max())
    assert end >= before.times.max()
    assert not np.array_equal(win.session.scene.times, before.times)
    win.set_time(end + 100.0)
    assert win.current_time == end
    shown = win.track.viewbox.viewRange()[0]
    assert shown[0] <= before.times.min() and shown[1] >= end
    assert re.fullmatch(r"resolve collisions: \d+ close pairs -> 0 \(r = 0\.30 m\); .*"
                        r"\d+ walkers wait, up to [\d.]+ s \(mean [\d.]+ s\)",
                        win.statusBar().currentMessage())
    key(win, Key.Key_Z, CTRL)
    assert records_equal(win.session.scene, before)
    assert win.t1 == before.times.max()
    assert win.track.viewbox.viewRange()[0][1] == pytest.approx(framed[1])


def test_resolve_after_each_release_runs_once_the_drag_is_committed(crossing, qtbot):
    win = crossing
    win.session.params.collision_strategy = "spatial"
    menu_action(win, "&Cage", "Resolve Collisions After Each &Release").trigger()
    assert win.actions["auto_resolve"].isChecked()
    cage_id = lasso(win, qtbot, rect(-20, -3, -4, 3))
    key(win, Key.Key_V)
    handle_drag(win, qtbot, cage_id, 0, (0, -10))
    settle(win, qtbot)
    assert win.session.history.labels() == ["lasso", "drag", "avoid collisions"]
    assert quality.min_distance(win.session.scene, step=0.1) > 0.29
    key(win, Key.Key_Z, CTRL)                         # the resolve is its own step
    assert win.session.history.labels() == ["lasso", "drag"]


def test_resolve_overlap_of_two_selected_cages_merges_them_from_the_menu(crossing, qtbot):
    win = crossing
    win.session.params.collision_strategy = "spatial"
    # Cages laid over each other: the east-west lanes, then what is left of the others.
    west = lasso(win, qtbot, rect(-20, -3, 20, 3))
    south = lasso(win, qtbot, rect(-3, -20, 3, 20))
    before = win.session.scene.copy()
    win.editor.select([west, south])
    menu_action(win, "&Cage", "Resolve Overlap (Merge &Into One Cage)").trigger()
    settle(win, qtbot)
    cages = win.session.scene.cages
    assert len(cages) == 1 and win.editor.selected_cages == [cages[0].id]
    assert win.session.history.labels()[-1] == "resolve overlap"
    assert quality.min_distance(win.session.scene, step=0.1) > quality.min_distance(before, step=0.1)
    key(win, Key.Key_Z, CTRL)
    assert [c.id for c in win.session.scene.cages] == [west, south]
