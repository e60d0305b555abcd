"""Laying out a shot in the editor with real keys, menus and mouse: copy, paste (the group
follows the mouse, R turns it, a click drops it), duplicate, transform and retime by
dialog, insert a crowd, obstacles."""

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from conftest import SAMPLE_SCENES, TRAJECTORIES  # noqa: E402
from crowdcage_app.edit.script import run_script  # noqa: E402
from crowdcage_app.edit.session import EditSession  # noqa: E402
from crowdcage_app.geometry.placement import similarity  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from crowdcage_app.scene.model import records_equal  # noqa: E402
from crowdcage_app.scene.validate import validate  # noqa: E402
from crowdcage_app.ui.script_runner import apply_script  # noqa: E402
from shapely import Polygon  # noqa: E402
from test_ui_editor import (CTRL, SHIFT, Key, key, lasso, messages, rect, settle,  # noqa: E402,F401
                            stroke, window)
from test_ui_widgets import click, drag, move, press, release, to_pixel  # noqa: E402

NO_BUTTON = QtCore.Qt.MouseButton.NoButton
FRONT = rect(-1.0, -4.0, 12.0, 4.0)      # march.crowd: the block's first 12 m


def front_cage(window, qtbot):
    cage_id = lasso(window, qtbot, FRONT)
    assert window.editor.selected_cages == [cage_id]
    return cage_id


def test_copy_then_paste_follows_the_mouse_turns_with_r_and_drops_on_click(window, qtbot,
                                                                           messages):
    scene = window.session.scene
    cage_id = front_cage(window, qtbot)
    source = scene.points[window.session.cage(cage_id).point_indices].copy()
    n = scene.n_characters
    key(window, Key.Key_C, CTRL)
    assert window.session.history.labels() == ["lasso"]      # copy is no undo step
    key(window, Key.Key_V, CTRL)
    placing = window.layout_actions.placement
    assert placing.active
    view = window.spatial
    target = to_pixel(view, 40.0, 10.0)
    move(view, target, buttons=NO_BUTTON)
    key(window, Key.Key_R)
    key(window, Key.Key_R)
    assert placing.rotate == 30.0
    assert scene.n_characters == n                            # nothing until the click
    click(view, target)
    settle(window, qtbot)
    assert messages["warning"] == []
    assert not placing.active
    validate(scene)
    pasted = scene.n_characters - n
    assert pasted > 0 and window.session.history.labels() == ["lasso", "paste"]
    new_cage = window.session.cage(window.editor.selected_cages[0])
    moved = scene.points[new_cage.point_indices]
    centre = source.mean(axis=0)
    # Where the click landed, in data coordinates, is the group's new centre.
    box = view.getViewBox()
    drop = box.mapSceneToView(view.mapToScene(target.toPoint()))
    expected = similarity(source, np.array([drop.x(), drop.y()]) - centre, 30.0, 1.0, centre)
    assert np.abs(moved - expected).max() < 1e-9
    assert all(name.endswith(" copy") for name in scene.names[n:])
    assert len(set(scene.ids.tolist())) == scene.n_characters
    key(window, Key.Key_Z, CTRL)
    assert scene.n_characters == n


def test_esc_cancels_a_paste_and_paste_without_copy_says_why(window, qtbot, messages):
    key(window, Key.Key_V, CTRL)
    assert messages["warning"] == ["paste: nothing copied yet (select a cage, then Ctrl+C)"]
    front_cage(window, qtbot)
    key(window, Key.Key_C, CTRL)
    before = window.session.scene.copy()
    key(window, Key.Key_V, CTRL)
    key(window, Key.Key_Escape)
    assert not window.layout_actions.placement.active
    assert records_equal(window.session.scene, before)


def test_duplicate_puts_the_copy_beside_the_original(window, qtbot, messages):
    scene = window.session.scene
    cage_id = front_cage(window, qtbot)
    source = scene.points[window.session.cage(cage_id).point_indices].copy()
    key(window, Key.Key_D, CTRL)
    settle(window, qtbot)
    new_cage = window.session.cage(window.editor.selected_cages[0])
    assert new_cage.id != cage_id
    copy = scene.points[new_cage.point_indices]
    shift = copy - source
    assert np.allclose(shift[:, 1], 0.0) and np.allclose(shift[:, 0], shift[0, 0])
    assert shift[0, 0] > np.ptp(source[:, 0])                # beside, not on top


def accept_dialog(window, qtbot, values):
    qtbot.waitUntil(lambda: window.op_dialog is not None and window.op_dialog.isVisible())
    dialog = window.op_dialog
    for name, value in values.items():
        dialog.findChild(QtWidgets.QDoubleSpinBox, name).setValue(value)
    dialog.accept()
    settle(window, qtbot)
    window.activateWindow()        # offscreen, the closed dialog stays the active window
    QtWidgets.QApplication.processEvents()


def test_transform_and_retime_by_their_dialogs_are_exact_and_one_step_each(window, qtbot,
                                                                          messages):
    scene = window.session.scene
    cage_id = lasso(window, qtbot, rect(-1.0, -4.0, 77.0, 4.0))     # the whole march
    cage = window.session.cage(cage_id)
    whole = cage.padding == 1.0
    assert whole.all()
    before = scene.copy()
    key(window, Key.Key_T, CTRL)
    accept_dialog(window, qtbot, {"translate_x": 5.0, "translate_y": -2.0, "rotate": 90.0})
    index = cage.point_indices
    centre = before.points[index].mean(axis=0)
    expected = similarity(before.points[index], (5.0, -2.0), 90.0, 1.0, centre)
    assert np.abs(scene.points[index][whole] - expected[whole]).max() < 1e-9
    key(window, Key.Key_R, CTRL)
    accept_dialog(window, qtbot, {"shift": 1.5, "speed": 2.0})
    t0 = before.times[index].min()
    assert np.abs(scene.times[index][whole]
                  - (t0 + (before.times[index][whole] - t0) / 2.0 + 1.5)).max() < 1e-9
    assert window.session.history.labels() == ["lasso", "transform", "retime"]
    key(window, Key.Key_Z, CTRL)
    key(window, Key.Key_Z, CTRL)
    assert records_equal(scene.points, before.points) and records_equal(scene.times, before.times)
    assert messages["warning"] == []


def test_insert_a_real_crowd_placed_with_the_mouse(window, qtbot, messages):
    scene = window.session.scene
    n, obstacles = scene.n_characters, len(scene.obstacles)
    path = str(TRAJECTORIES / "ucy_zara01" / "obsmat.txt")
    assert window.layout_actions.insert(path)
    assert window.layout_actions.placement.active
    view = window.spatial
    target = to_pixel(view, 30.0, -20.0)
    move(view, target, buttons=NO_BUTTON)
    click(view, target)
    settle(window, qtbot)
    assert messages["warning"] == []
    validate(scene)
    assert scene.n_characters > n + 100 and len(set(scene.ids.tolist())) == scene.n_characters
    assert len(scene.obstacles) >= obstacles
    assert window.session.history.labels() == ["insert"]
    key(window, Key.Key_Z, CTRL)
    assert scene.n_characters == n


def test_delete_characters_from_the_menu(window, qtbot, messages):
    scene = window.session.scene
    n = scene.n_characters
    front_cage(window, qtbot)
    key(window, Key.Key_Delete, SHIFT)
    settle(window, qtbot)
    assert scene.n_characters < n and scene.cages == []
    validate(scene)
    key(window, Key.Key_Z, CTRL)
    assert scene.n_characters == n


def gizmo_drag(window, start_xy, end_px, modifiers=QtCore.Qt.KeyboardModifier.NoModifier):
    view = window.spatial
    start = to_pixel(view, *start_xy)
    drag(view, start, end_px, modifiers=modifiers)
    QtWidgets.QApplication.processEvents()


def test_the_gizmo_moves_turns_and_scales_the_selected_group(window, qtbot, messages):
    scene = window.session.scene
    cage_id = lasso(window, qtbot, rect(-1.0, -4.0, 77.0, 4.0))
    key(window, Key.Key_V)
    index = window.session.cage(cage_id).point_indices
    gizmo = window.tools.gizmo
    assert gizmo.cage_id == cage_id
    before = scene.points[index].copy()
    centre = before.mean(axis=0)
    view = window.spatial
    # Move: the centre square, dragged; the group lands where the mouse went.
    end = to_pixel(view, *(centre + (3.0, 5.0)))
    gizmo_drag(window, centre, end)
    assert window.session.history.labels() == ["lasso", "transform"]
    shift = scene.points[index] - before
    assert np.ptp(shift, axis=0).max() < 1e-9 and np.abs(shift[0] - (3.0, 5.0)).max() < 0.2
    # Turn: the knob, dragged a quarter round the ring.
    moved = scene.points[index].copy()
    centre = moved.mean(axis=0)
    knob = gizmo._knob(gizmo.centre, 0.0, gizmo.radius)
    quarter = gizmo._knob(gizmo.centre, 90.0, gizmo.radius)
    gizmo_drag(window, knob, to_pixel(view, *quarter))
    turned = scene.points[index]
    a, b = moved[-1] - centre, turned[-1] - centre
    angle = np.degrees(np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])) % 360
    assert abs(angle - 90.0) < 2.0
    d0 = np.hypot(*(moved[1:] - moved[:-1]).T)
    assert np.abs(np.hypot(*(turned[1:] - turned[:-1]).T) - d0).max() < 1e-9   # rigid
    # Shift on the knob scales: half way to the centre halves the group.
    knob = gizmo._knob(gizmo.centre, 0.0, gizmo.radius)
    gizmo_drag(window, knob, to_pixel(view, *(gizmo.centre + 0.5 * (knob - gizmo.centre))),
               modifiers=SHIFT)
    scaled = scene.points[index]
    assert abs(np.hypot(*(scaled[1:] - scaled[:-1]).T).sum() / d0.sum() - 0.5) < 0.02
    assert window.session.history.labels() == ["lasso", "transform", "transform", "transform"]
    assert messages["warning"] == []


def test_esc_cancels_a_gizmo_drag(window, qtbot, messages):
    lasso(window, qtbot, rect(-1.0, -4.0, 77.0, 4.0))
    key(window, Key.Key_V)
    gizmo = window.tools.gizmo
    before = window.session.scene.copy()
    view = window.spatial
    start = to_pixel(view, *gizmo.centre)
    move(view, start, buttons=NO_BUTTON)
    press(view, start)
    move(view, start + QtCore.QPointF(60, 0))
    assert gizmo.mode == "move"
    key(window, Key.Key_Escape)
    release(view, start + QtCore.QPointF(60, 0))
    assert gizmo.mode is None and records_equal(window.session.scene, before)


def test_obstacle_tool_draws_moves_and_deletes_an_obstacle(window, qtbot, messages):
    scene = window.session.scene
    n = len(scene.obstacles)
    key(window, Key.Key_O)
    assert window.tools.tool == "obstacle"
    stroke(window.spatial, rect(30.0, -1.0, 34.0, 1.0))
    settle(window, qtbot)
    assert len(scene.obstacles) == n + 1
    polygon = scene.obstacles.polygon(n).copy()
    assert abs(Polygon(polygon).area - 8.0) < 0.5
    assert window.tools.obstacles.selected == n
    # Drag it 5 m up: a press inside moves it, it does not draw.
    inside = to_pixel(window.spatial, 32.0, 0.0)
    drag(window.spatial, inside, to_pixel(window.spatial, 32.0, 5.0))
    settle(window, qtbot)
    assert len(scene.obstacles) == n + 1
    assert np.allclose(scene.obstacles.polygon(n) - polygon, [0.0, 5.0], atol=0.1)
    key(window, Key.Key_Delete)
    assert len(scene.obstacles) == n
    assert window.session.history.labels() == ["add obstacle", "move obstacle",
                                               "delete obstacle"]
    key(window, Key.Key_Z, CTRL)
    assert len(scene.obstacles) == n + 1
    assert messages["warning"] == []


def test_a_self_crossing_obstacle_is_refused_with_one_line(window, qtbot, messages):
    n = len(window.session.scene.obstacles)
    key(window, Key.Key_O)
    stroke(window.spatial, [(30.0, -1.0), (34.0, 1.0), (34.0, -1.0), (30.0, 1.0)])
    settle(window, qtbot)
    assert len(window.session.scene.obstacles) == n
    assert len(messages["warning"]) == 1 and "cross" in messages["warning"][0]


def test_a_layout_script_in_the_editor_gives_what_the_headless_session_gives(window, qtbot,
                                                                              messages):
    """The editor's script runner and `crowdcage edit` both read the op registry."""
    ops = [{"op": "lasso", "id": "c1", "polygon": rect(-1.0, -4.0, 12.0, 4.0)},
           {"op": "transform", "cage": "c1", "rotate": 20, "translate": [1, 2]},
           {"op": "copy", "cage": "c1"},
           {"op": "paste", "translate": [0, 12], "time_offset": 3, "id": "c2",
            "jitter": {"translate": 0.3, "time": 0.5, "seed": 7}},
           {"op": "retime", "cage": "c2", "shift": 1.0, "speed": 1.25},
           {"op": "duplicate", "cage": "c2", "translate": [0, 10], "id": "c3"},
           {"op": "add_obstacle", "polygon": [[40, -1], [44, -1], [44, 1], [40, 1]]},
           {"op": "move_obstacle", "index": 0, "translate": [0, 0.5]},
           {"op": "delete_characters", "cage": "c3"}]
    headless = EditSession(load_scene(SAMPLE_SCENES / "march.crowd"))
    run_script(headless, ops)
    apply_script(window, {"ops": ops})
    settle(window, qtbot)
    assert messages["warning"] == []
    assert records_equal(window.session.scene, headless.scene)
    assert window.session.history.labels() == headless.history.labels()


def test_stitch_from_the_menu_joins_the_first_selected_cage_to_the_second(window, qtbot,
                                                                          messages):
    scene = window.session.scene
    n = scene.n_characters
    ends = lasso(window, qtbot, rect(73.0, -4.0, 77.0, 4.0))       # where the march ends
    starts = lasso(window, qtbot, rect(-1.0, -4.0, 3.0, 4.0))      # where it starts
    window.editor.select([ends, starts])
    window.actions["stitch"].trigger()
    accept_dialog(window, qtbot, {"blend": 2.0})
    assert messages["warning"] == []
    assert scene.n_characters < n and window.session.history.labels()[-1] == "stitch"
    validate(scene)
    assert "joined" in window.statusBar().currentMessage()


def test_import_obstacles_from_the_file_menu(window, qtbot, messages, tmp_path, monkeypatch):
    path = tmp_path / "plaza.wkt"
    path.write_text("MULTIPOLYGON (((30 -1, 34 -1, 34 1, 30 1, 30 -1)), "
                    "((40 -1, 44 -1, 44 1, 40 1, 40 -1)))")
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName",
                        lambda *args, **kwargs: (str(path), ""))
    n = len(window.session.scene.obstacles)
    window.actions["import_obstacles"].trigger()
    settle(window, qtbot)
    assert len(window.session.scene.obstacles) == n + 2
    assert messages["warning"] == []


def draw(view, points, modifiers=QtCore.Qt.KeyboardModifier.NoModifier, before_release=None):
    """An open stroke through data ``points``; ``before_release()`` runs before the release."""
    pts = [to_pixel(view, x, y) for x, y in points]
    move(view, pts[0], buttons=NO_BUTTON)
    press(view, pts[0], modifiers)
    for p in pts[1:]:
        move(view, p, modifiers)
    if before_release is not None:
        before_release()
    release(view, pts[-1], modifiers)


BEND = [(x, 12.0 * (x / 75.0) ** 2) for x in np.linspace(0.0, 75.0, 40)]


def test_follow_tool_previews_while_drawing_and_applies_on_release(window, qtbot, messages):
    scene = window.session.scene
    cage_id = lasso(window, qtbot, rect(-1.0, -4.0, 77.0, 4.0))
    window.spatial.setRange(xRange=(-5, 80), yRange=(-10, 20), padding=0)
    key(window, Key.Key_W)
    assert window.tools.tool == "follow"
    follow = window.tools.follow
    assert len(follow.guide.getData()[0]) > 2          # the centreline it follows now
    before = scene.copy()
    seen = []

    def previewed():
        qtbot.waitUntil(lambda: len(follow.preview.getData()[0]) > 0, timeout=10_000)
        seen.append(follow.preview.getData()[1].max())

    draw(window.spatial, BEND, SHIFT, previewed)
    settle(window, qtbot)
    assert messages["warning"] == []
    assert seen and seen[0] > 5.0                      # the preview bent up with the stroke
    assert window.session.history.labels() == ["lasso", "follow"]
    index = window.session.cage(cage_id).point_indices
    assert scene.points[index, 1].max() > 8.0 and len(follow.preview.getData()[0]) == 0
    validate(scene)
    key(window, Key.Key_Z, CTRL)
    assert records_equal(scene.points, before.points) and records_equal(scene.times, before.times)


def test_follow_tool_from_then_to_and_esc_forgets_the_from(window, qtbot, messages):
    lasso(window, qtbot, rect(-1.0, -4.0, 77.0, 4.0))
    window.spatial.setRange(xRange=(-5, 80), yRange=(-10, 20), padding=0)
    key(window, Key.Key_W)
    follow = window.tools.follow
    straight_line = [(x, 0.0) for x in np.linspace(0.0, 75.0, 20)]
    draw(window.spatial, straight_line)
    assert follow.source is not None and window.session.history.labels() == ["lasso"]
    key(window, Key.Key_Escape)
    assert follow.source is None
    draw(window.spatial, straight_line)
    draw(window.spatial, BEND)
    settle(window, qtbot)
    assert window.session.history.labels() == ["lasso", "follow"]
    assert follow.source is None and messages["warning"] == []
