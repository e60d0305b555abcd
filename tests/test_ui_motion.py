"""Full-body motion in the editor: attach a clip, skeletons at the current time, export.

The window is driven through its actions (menus and shortcuts come from the same
registry) with the file dialogs answered by monkeypatching; the skeletons are checked
in what the spatial view's skeleton layer draws.  Offscreen there is no OpenGL, so
the 3D view must fall back to the top view with a status message.
"""

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from conftest import BVH, SAMPLE_SCENES  # noqa: E402
from crowdcage_app.motion.attach import attach_clip, load_clip  # noqa: E402
from crowdcage_app.motion.follow import pose_at  # noqa: E402
from crowdcage_app.scene import samples  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from crowdcage_app.scene.sampling import positions_at  # noqa: E402
from crowdcage_app.ui import skeleton_view  # noqa: E402
from crowdcage_app.ui.main_window import MainWindow  # noqa: E402
from test_ui_editor import show_window  # noqa: E402
from crowdcage_app.ui.skeleton_view import (  # noqa: E402
    PoseRequest, bone_chains, bone_segments_3d, pose_frame, subscene, top_down_polyline,
    visible_characters)

MARCH = SAMPLE_SCENES / "march.crowd"
WALK = BVH / "cmu_scaled_131_01.bvh"
Key = QtCore.Qt.Key
CTRL = QtCore.Qt.KeyboardModifier.ControlModifier
T = 8.0


@pytest.fixture
def messages(monkeypatch):
    shown = {"warning": []}
    monkeypatch.setattr(QtWidgets.QMessageBox, "warning",
                        lambda parent, title, text: shown["warning"].append((title, text)))
    monkeypatch.setattr(QtWidgets.QMessageBox, "question",
                        lambda *args: QtWidgets.QMessageBox.StandardButton.Discard)
    return shown


@pytest.fixture
def window(qtbot, tmp_path, messages):
    win = show_window(qtbot, load_scene(MARCH), MARCH, tmp_path / "state")
    win.set_time(T)
    zoom(win, 20.0, 30.0)
    yield win
    win.dirty = False
    win.close()


def zoom(window, x0, x1, y0=-3.0, y1=3.0):
    window.spatial.setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0)
    QtWidgets.QApplication.processEvents()


def settle(window, qtbot):
    qtbot.waitUntil(lambda: not window.busy, timeout=20_000)
    QtWidgets.QApplication.processEvents()
    assert window.motion.preview.wait(20_000)
    QtWidgets.QApplication.processEvents()


def attach(window, qtbot, monkeypatch, path=WALK):
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName",
                        lambda *args, **kwargs: (str(path), ""))
    window.actions["attach_clip"].trigger()
    settle(window, qtbot)


def drawn_hips(window):
    """The first vertex of each drawn skeleton polyline is its root (the hips)."""
    layer = window.motion.preview.layer
    frame = window.motion.preview.frame
    xy = layer.points
    order, _ = bone_chains(frame.groups[0].parents)
    return xy.reshape(frame.n_characters, len(order), 2)[:, 0], frame.characters


# -- pure helpers ------------------------------------------------------------------------
def test_bone_chains_draw_every_bone_once():
    parents = np.array([-1, 0, 1, 2, 0, 4, 0, 6, 7, 7])
    order, connect = bone_chains(parents)
    bones = {(int(order[k]), int(order[k + 1])) for k in np.flatnonzero(connect[:-1])}
    assert bones == {(int(p), j) for j, p in enumerate(parents) if p >= 0}
    assert connect.sum() == len(parents) - 1 and not connect[-1]


def test_subscene_poses_match_the_full_scene():
    scene = load_scene(MARCH)
    attach_clip(scene, load_clip(WALK))
    chars = visible_characters(scene, T, (20.0, -3.0, 30.0, 3.0))
    assert 0 < len(chars) < scene.n_characters
    frame = pose_frame(PoseRequest(1, (0, scene.revision), T, True, (20.0, -3.0, 30.0, 3.0), scene))
    assert np.array_equal(frame.characters, chars)
    c = int(chars[len(chars) // 2])
    k = int(np.flatnonzero(frame.characters == c)[0])
    assert np.allclose(frame.groups[0].positions[k], pose_at(scene, c, T).positions, atol=1e-6)
    sub = subscene(scene, chars)
    assert np.array_equal(sub.path(0), scene.path(int(chars[0])))
    xy, connect = top_down_polyline(frame)
    assert len(xy) == len(connect) and np.isfinite(xy).all()
    segments = bone_segments_3d(frame)
    assert segments.shape == (2 * len(chars) * (len(frame.groups[0].parents) - 1), 3)
    assert segments[:, 2].min() > -0.05          # z is up: nothing under the ground


# -- attach, draw, follow time, undo ---------------------------------------------------------
def test_attach_clip_draws_skeletons_that_follow_time_and_undo(window, qtbot, monkeypatch):
    scene = window.scene_data
    preview = window.motion.preview
    assert preview.layer.n_characters == 0 and len(preview.layer.points) == 0
    attach(window, qtbot, monkeypatch)
    assert len(scene.clips) == 1 and (scene.clip_index == 0).all()
    assert window.session.history.can_undo and window.dirty

    # Skeletons for the characters in view, each one at its path position now.
    pos, _, present = positions_at(scene, T)
    (x0, x1), (y0, y1) = window.spatial.getViewBox().viewRange()
    inside = present & (pos[:, 0] > x0) & (pos[:, 0] < x1) & (pos[:, 1] > y0) & (pos[:, 1] < y1)
    hips, chars = drawn_hips(window)
    assert set(np.flatnonzero(inside)) <= set(chars.tolist())
    assert len(chars) < scene.n_characters       # culled to the view
    assert np.hypot(*(hips - pos[chars]).T).max() < 0.25
    assert preview.frame.revision == scene.revision and preview.frame.ik
    assert preview.frame.where == "process"      # posed in the pose process, not the UI's
    bones = preview.layer.points
    assert len(bones) > 20 * len(chars)

    # The time slider moves them along their paths.
    window.slider.setValue(window.slider.value() + 50)
    settle(window, qtbot)
    t = window.current_time
    assert t > T + 0.5
    pos_t, _, _ = positions_at(scene, t)
    hips_t, chars_t = drawn_hips(window)
    assert np.hypot(*(hips_t - pos_t[chars_t]).T).max() < 0.25
    assert not np.array_equal(preview.layer.points[:10], bones[:10])

    # Undo (Ctrl+Z) takes the clip and the skeletons away; redo brings them back.
    QTest.keyClick(window, Key.Key_Z, CTRL)
    settle(window, qtbot)
    assert len(scene.clips) == 0 and (scene.clip_index < 0).all()
    assert preview.layer.n_characters == 0 and len(preview.layer.points) == 0
    QTest.keyClick(window, Key.Key_Z, CTRL | QtCore.Qt.KeyboardModifier.ShiftModifier)
    settle(window, qtbot)
    assert preview.layer.n_characters == len(chars_t)


def test_skeletons_follow_an_edit_toggle_and_level_of_detail(window, qtbot, monkeypatch):
    attach(window, qtbot, monkeypatch)
    scene = window.scene_data
    preview = window.motion.preview
    hips, chars = drawn_hips(window)
    # An edit landing (points moved, announced) re-poses: nothing stale is drawn.
    c = int(chars[0])
    scene.points[scene.frames(c)] += [0.0, 0.5]
    scene.notify("points")
    settle(window, qtbot)
    assert preview.frame.revision == scene.revision
    moved, chars2 = drawn_hips(window)
    k = int(np.flatnonzero(chars2 == c)[0])
    assert abs(moved[k, 1] - hips[0, 1] - 0.5) < 0.05

    # View > Show Skeletons (K) hides and shows them.
    QTest.keyClick(window, Key.Key_K)
    settle(window, qtbot)
    assert not window.actions["skeletons"].isChecked() and len(preview.layer.points) == 0
    QTest.keyClick(window, Key.Key_K)
    settle(window, qtbot)
    assert preview.layer.n_characters == len(chars2)

    # Zoomed out until a character is a few pixels: no bones, nothing posed.
    zoom(window, -200.0, 300.0, -100.0, 100.0)
    settle(window, qtbot)
    assert not preview.bones_in_top_view
    assert len(preview.layer.points) == 0 and preview.frame is None
    zoom(window, 20.0, 25.0, -1.0, 1.0)
    settle(window, qtbot)
    assert 0 < preview.layer.n_characters < len(chars2)


def test_playback_keeps_posing_without_blocking(window, qtbot, monkeypatch):
    attach(window, qtbot, monkeypatch)
    preview = window.motion.preview
    window.actions["play"].setChecked(True)
    seen = set()
    deadline = QtCore.QDeadlineTimer(1500)
    while not deadline.hasExpired():
        QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        if preview.frame is not None:
            seen.add(round(preview.frame.time, 3))
    window.actions["play"].setChecked(False)
    settle(window, qtbot)
    assert len(seen) >= 3                        # skeleton frames kept coming while playing
    assert preview.frame.ik and preview.frame.time == pytest.approx(window.current_time)


def test_attach_errors_show_one_line(window, qtbot, monkeypatch, messages, tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    attach(window, qtbot, monkeypatch, bad)
    assert len(messages["warning"]) == 1
    title, text = messages["warning"][0]
    assert "attach" in title.lower() and "broken.bvh" in text and "\n" not in text
    assert len(window.scene_data.clips) == 0 and not window.session.history.can_undo


def test_attach_to_the_selected_characters(window, qtbot, monkeypatch):
    window.editor.select(characters={3, 7})
    attach(window, qtbot, monkeypatch)
    assert np.flatnonzero(window.scene_data.clip_index >= 0).tolist() == [3, 7]


# -- export -------------------------------------------------------------------------------------
def test_export_bvh_and_usd_through_the_actions(window, qtbot, monkeypatch, messages, tmp_path):
    window.editor.select(characters={0, 1})       # a short export: two characters
    attach(window, qtbot, monkeypatch)
    folder = tmp_path / "bvh"
    monkeypatch.setattr(QtWidgets.QFileDialog, "getExistingDirectory",
                        lambda *args, **kwargs: str(folder))
    window.actions["export_bvh"].trigger()
    settle(window, qtbot)
    files = sorted(folder.glob("*.bvh"))
    assert len(files) == 2 and files[0].read_text().startswith("HIERARCHY")
    assert "BVH" in window.statusBar().currentMessage()

    # A refused export: one line in a message box, nothing written.
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        lambda *args, **kwargs: (str(tmp_path / "crowd.txt"), ""))
    window.actions["export_usd"].trigger()
    settle(window, qtbot)
    assert len(messages["warning"]) == 1 and "\n" not in messages["warning"][0][1]
    assert not (tmp_path / "crowd.txt").exists()

    pytest.importorskip("pxr")
    stage = tmp_path / "crowd.usda"
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        lambda *args, **kwargs: (str(stage), ""))
    window.actions["export_usd"].trigger()
    settle(window, qtbot)
    text = stage.read_text()
    assert text.count('def SkelRoot') == 2 and "SkelAnimation" in text


def test_export_menu_holds_csv_bvh_usd(window):
    menus = {m.title(): m for m in window.menuBar().findChildren(QtWidgets.QMenu)}
    export = menus["&Export"]
    assert [a.text() for a in export.actions()] == ["&CSV...", "&BVH...", "&USD..."]
    view = [a.text() for a in menus["&View"].actions()]
    assert "Show S&keletons" in view and "&3D Skeleton View" in view


# -- 3D view ------------------------------------------------------------------------------------
def test_3d_view_falls_back_to_the_top_view_offscreen(window, qtbot, monkeypatch):
    attach(window, qtbot, monkeypatch)
    window.actions["skeletons"].setChecked(False)
    reason = skeleton_view.gl_unavailable()
    window.actions["view_3d"].trigger()
    settle(window, qtbot)
    if reason is None:                            # a real display with OpenGL
        assert window.motion.view3d is not None and window.motion.view3d.valid
        assert window.motion.view3d.n_characters > 0
        return
    assert window.motion.view3d is None and window.motion.dock is None
    assert not window.actions["view_3d"].isChecked()
    assert window.actions["skeletons"].isChecked()
    assert "3D view unavailable" in window.statusBar().currentMessage()
    assert window.motion.preview.layer.n_characters > 0


def test_3d_view_construction_failure_falls_back(window, qtbot, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("no GL today")
    monkeypatch.setattr(skeleton_view, "gl_unavailable", lambda: None)
    monkeypatch.setattr("crowdcage_app.ui.motion_actions.gl_unavailable", lambda: None)
    monkeypatch.setattr("crowdcage_app.ui.motion_actions.SkeletonView3D", broken)
    window.actions["view_3d"].trigger()
    QtWidgets.QApplication.processEvents()
    assert not window.actions["view_3d"].isChecked()
    assert "no GL today" in window.statusBar().currentMessage()


# -- the big crowd ---------------------------------------------------------------------------
def test_600_character_scene_poses_only_what_is_in_view(qtbot, tmp_path, messages):
    scene = samples.table2("d")
    attach_clip(scene, load_clip(WALK))
    win = MainWindow(scene, None, state=tmp_path / "state")
    qtbot.addWidget(win)
    win.resize(1280, 860)
    win.show()
    qtbot.waitExposed(win)
    preview = win.motion.preview
    t = 0.5 * (scene.times.min() + scene.times.max())
    win.set_time(t)
    zoom(win, 30.0, 40.0, -4.0, 4.0)
    assert preview.wait(20_000)
    QtWidgets.QApplication.processEvents()
    assert 0 < preview.frame.n_characters < 600
    assert preview.stats["draw_ms"] < 50.0
    win.dirty = False
    win.close()


def test_poses_fall_back_in_process_when_the_pose_process_fails(window, qtbot, monkeypatch):
    def broken(self, request, scene_id):
        raise OSError("cannot start the pose process")
    monkeypatch.setattr(skeleton_view.PoseWorker, "_pose",
                        lambda self, request: _fail_once(self, request, broken))
    attach(window, qtbot, monkeypatch)
    preview = window.motion.preview
    assert preview.layer.n_characters > 0 and preview.frame.where == "thread"
    assert not preview.worker.use_process
    assert "posing in the editor's process" in window.statusBar().currentMessage()


def _fail_once(worker, request, broken):
    """PoseWorker._pose with the pose process failing (as a missing interpreter would)."""
    if worker.use_process:
        try:
            broken(None, request, id(worker))
        except OSError as exc:
            worker.use_process = False
            worker.fell_back.emit(f"{type(exc).__name__}: {exc}")
    return skeleton_view.safe_pose_frame(request)


def test_a_cancelled_bvh_export_leaves_nothing(window, qtbot, monkeypatch, tmp_path):
    window.editor.select(characters={0, 1, 2})
    attach(window, qtbot, monkeypatch)
    folder = tmp_path / "cancelled"
    monkeypatch.setattr(QtWidgets.QFileDialog, "getExistingDirectory",
                        lambda *args, **kwargs: str(folder))
    QtCore.QTimer.singleShot(20, window.jobs.cancel)   # the Cancel button of the progress dialog
    window.actions["export_bvh"].trigger()
    settle(window, qtbot)
    assert not folder.exists()
    assert "cancelled" in window.statusBar().currentMessage()


def test_pasted_and_deleted_characters_keep_their_skeletons(window, qtbot, monkeypatch):
    """Adding and removing characters (paste, delete characters) re-poses the new scene."""
    attach(window, qtbot, monkeypatch)
    scene = window.scene_data
    editor = window.editor
    assert editor.run_op("lasso", {"id": "c1", "polygon": [[18, -4], [32, -4], [32, 4], [18, 4]]})
    settle(window, qtbot)
    editor.run_op("copy", {"cage": "c1"})
    editor.run_op("paste", {"translate": [0, 0.5], "time_offset": 0.3, "id": "c2"})
    settle(window, qtbot)
    n = scene.n_characters
    assert (scene.clip_index[200:] == 0).all() and n > 200
    preview = window.motion.preview
    assert preview.frame.revision == scene.revision
    pos, _, _ = positions_at(scene, window.current_time)
    hips, chars = drawn_hips(window)
    assert chars.max() >= 200                     # the pasted walkers are posed too
    assert np.hypot(*(hips - pos[chars]).T).max() < 0.25
    editor.run_op("delete_characters", {"cage": "c2"})
    settle(window, qtbot)
    pos, _, _ = positions_at(scene, window.current_time)
    hips, chars = drawn_hips(window)
    assert scene.n_characters == 200 and chars.max() < 200
    assert np.hypot(*(hips - pos[chars]).T).max() < 0.25
