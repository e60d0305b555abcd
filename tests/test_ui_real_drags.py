"""Real mouse drags on real data (issue 18): zara01, a lasso that cuts groups.

The Boundary Interactions menu sets the cage's mode; the points the cut interactions
hold show while dragging; every preview the view draws is in range and is what the
release commits; the status bar says where the handle landed and what held it.
"""

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from conftest import TRAJECTORIES  # noqa: E402
from crowdcage_app.scene.importers import import_trajectories  # noqa: E402
from crowdcage_app.solve.snapback import edge_ratios, polygon_edges  # noqa: E402
from test_ui_editor import Key, key, lasso, messages, rect, settle, show_window  # noqa: E402,F401
from crowdcage_app.ui.cage_item import INTERIOR, Handle  # noqa: E402
from test_ui_widgets import click, move, press, release, to_pixel  # noqa: E402


@pytest.fixture
def zara01(qtbot, tmp_path, messages):  # noqa: F811 - the fixture imported above
    scene = import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt").scene
    win = show_window(qtbot, scene, None, tmp_path / "state")
    yield win
    messages["answer"]["value"] = QtWidgets.QMessageBox.StandardButton.Discard
    win.close()


def boundary_menu(window):
    cage = next(a.menu() for a in window.menuBar().actions() if a.text() == "&Cage")
    sub = next(a.menu() for a in cage.actions()
               if a.menu() is not None and a.text() == "&Boundary Interactions")
    return {a.text(): a for a in sub.actions()}


def drag_from(window, qtbot, start_xy, end_xy, while_held=None, steps=10):
    """Press at ``start_xy`` (data), move in steps to ``end_xy``, release;
    ``while_held()`` runs before the release."""
    view = window.spatial
    start, end = to_pixel(view, *start_xy), to_pixel(view, *end_xy)
    move(view, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, start)
    for k in range(1, steps + 1):
        move(view, start + (end - start) * (k / steps))
        if window.drags.active:     # past the drag threshold: wait for the set-up
            qtbot.waitUntil(lambda: window.drags.start is not None, timeout=30_000)
        qtbot.wait(15)
    if while_held is not None:
        while_held()
    release(view, end)
    settle(window, qtbot)


def test_a_held_drag_shows_what_holds_the_crowd_and_relaxed_drags_land(zara01, qtbot):
    window = zara01
    scene = window.scene_data
    previews = []
    window.solver.solved.connect(
        lambda r: previews.append(r.mesh.copy()) if r.kind == "drag" else None)
    messages_seen = []
    window.editor.message.connect(messages_seen.append)
    cage_id = lasso(window, qtbot, rect(-4, 5, 4, 14))
    cage = scene.cages[0]
    menu = boundary_menu(window)
    assert menu["&Keep (Pin the Inside Side)"].isChecked()

    # A point handle (Pin tool click) at (0, 9.5), dragged 3 m up: the edge range holds it.
    key(window, Key.Key_P)
    click(window.spatial, to_pixel(window.spatial, 0.0, 9.5))
    key(window, Key.Key_V)
    held_seen = []
    drag_from(window, qtbot, (0.0, 9.5), (0.0, 12.5),
              while_held=lambda: held_seen.append(len(window.spatial.held.data)))
    assert held_seen[0] > 50                      # the relative constraints' points
    assert len(window.spatial.held.data) == 0     # gone once the drag is over
    assert previews, "no preview was drawn"
    for mesh in previews:
        ratios = edge_ratios(mesh, cage.boundary, polygon_edges(len(cage.boundary)))
        assert 0.5 - 1e-5 <= ratios.min() and ratios.max() <= 2.0 + 1e-5
    # The release committed the last preview drawn.
    np.testing.assert_array_equal(scene.cages[0].current_vertices, previews[-1])
    held_message = messages_seen[-1]
    assert held_message.startswith("drag: held at")
    assert "points of interactions cut by the cage hold it" in held_message

    # Undo the drag; Cage > Boundary Interactions > Relax (one undo step); a drag lands.
    window.editor.undo()
    menu["&Relax"].trigger()
    settle(window, qtbot)
    assert scene.cages[0].params["boundary_interactions"] == "relax"
    assert boundary_menu(window)["&Relax"].isChecked()
    previews.clear()
    handle = window.editor.layers["spatial"].items[cage_id].interior_points[0]
    drag_from(window, qtbot, handle, handle + (0.5, 0.5))
    assert messages_seen[-1].startswith("drag: landed")
    assert "interactions relaxed" in messages_seen[-1]
    np.testing.assert_array_equal(scene.cages[0].current_vertices, previews[-1])
    assert window.session.history.labels() == ["lasso", "set cage", "drag"]

    # With two pins 2 m either side (added through the layer: a Pin tool click there
    # may land on a walker's glyph), the handle and the pins get local controls: it
    # lands, the pins stay, and the handles are drawn where the drag put them.
    window.editor.undo()
    layer = window.editor.layers["spatial"]
    for pin in ((-2.0, 9.5), (2.0, 9.5)):
        layer.add_interior(cage_id, pin)
        layer.toggle_pin(cage_id, Handle(INTERIOR, len(layer.handles[cage_id].interior_pinned) - 1))
    item = layer.items[cage_id]
    assert len(item.interior_points) == 3 and list(item.pinned_interior) == [1, 2]
    pins_before = item.interior_points[1:].copy()
    handle = item.interior_points[0].copy()
    drag_from(window, qtbot, handle, handle + (0.5, 0.5))
    assert messages_seen[-1].startswith("drag: landed"), messages_seen[-1]
    np.testing.assert_allclose(item.interior_points[0], handle + (0.5, 0.5), atol=0.03)
    np.testing.assert_allclose(item.interior_points[1:], pins_before, atol=1e-6)
    np.testing.assert_array_equal(scene.cages[0].current_vertices, previews[-1])
    window.editor.undo()
    window.editor.undo()
    assert scene.cages[0].params["boundary_interactions"] == "keep"


def test_a_script_with_the_setting_gives_the_headless_result(zara01, qtbot):
    """``crowdcage SCENE --script``: the lasso field and the set_cage op go through the
    editor's own tools and give what ``crowdcage edit`` gives."""
    from crowdcage_app.edit.script import run_script
    from crowdcage_app.edit.session import EditSession
    from crowdcage_app.scene.model import records_equal
    from crowdcage_app.ui.script_runner import apply_script

    ops = [{"op": "lasso", "id": "c1", "polygon": rect(-4, 5, 4, 14),
            "boundary_interactions": "relax"},
           {"op": "drag", "cage": "c1", "handles": [{"point": [0, 9.5], "to": [0.5, 10]}]},
           {"op": "release", "cage": "c1"},
           {"op": "set_cage", "cage": "c1", "boundary_interactions": "carry"}]
    window = zara01
    apply_script(window, {"ops": ops})
    headless = EditSession(import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt").scene)
    run_script(headless, ops)
    assert window.scene_data.cages[0].boundary_interactions == "carry"
    assert records_equal(window.scene_data.cages[0], headless.scene.cages[0])
    np.testing.assert_array_equal(window.scene_data.points, headless.scene.points)


def test_the_undo_budget_from_the_panel_and_the_edit_menu_says_what_went(zara01, qtbot):
    from crowdcage_app.ui.params_panel import HISTORY_STEPS

    window = zara01
    window.params_panel.boxes[HISTORY_STEPS].setValue(1)
    assert window.session.history.max_steps == 1
    lasso(window, qtbot, rect(-4, 5, 0, 14))
    assert window.actions["undo"].text() == "&Undo"
    lasso(window, qtbot, rect(0.5, 5, 4, 14))
    assert window.session.history.labels() == ["lasso"]
    assert window.actions["undo"].text() == "&Undo (1 oldest steps dropped)"
    window.editor.undo()
    assert len(window.scene_data.cages) == 1 and not window.session.history.can_undo
