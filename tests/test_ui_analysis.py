"""View > Analysis: the PedPy dock, its area and line in the spatial view, the time cursor.

Driven as a person would: the View menu's shortcut, real mouse drags of the area's
corner handles and of the time cursor, and a cage dragged with the mouse; each time the
dock's numbers must be what :func:`measure_scene` gives for the scene and the area as
they are then (measure_scene itself is checked against PedPy in test_analyze.py).
"""

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from conftest import SAMPLE_SCENES  # noqa: E402
from crowdcage_app.analysis.geometry import default_area, default_line  # noqa: E402
from crowdcage_app.analysis.measure import measure_scene  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from test_ui_editor import handle_drag, lasso, messages, rect, settle, show_window  # noqa: E402,F401
from test_ui_widgets import move, press, release, to_pixel  # noqa: E402

CROSSING = SAMPLE_SCENES / "crossing.crowd"
SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier


@pytest.fixture
def window(qtbot, tmp_path, messages):  # noqa: F811 - the fixture of test_ui_editor
    path = tmp_path / "crossing.crowd"
    path.write_bytes(CROSSING.read_bytes())
    win = show_window(qtbot, load_scene(path), path, tmp_path / "state")
    yield win
    win.analysis.wait()
    win.close()


def open_analysis(window, qtbot, voronoi=False):
    """Open the dock by its shortcut; then, unless asked for, click Voronoi (the slow
    part) off, which cancels the measurement that opening started and runs another."""
    QTest.keyClick(window, QtCore.Qt.Key.Key_A, SHIFT)
    if not voronoi:
        QTest.mouseClick(window.analysis.widget.voronoi, QtCore.Qt.MouseButton.LeftButton)
        assert not window.analysis.widget.voronoi.isChecked()
    measured(window, qtbot)
    assert "cannot measure" not in window.analysis.widget.status.text()   # a cancel is no error
    return window.analysis


def measured(window, qtbot):
    """Wait for the dock's measurement of the scene as it is now."""
    qtbot.waitUntil(lambda: not window.analysis.running, timeout=60_000)
    QtWidgets.QApplication.processEvents()
    return window.analysis.measurement


def same(shown, scene, area, line):
    voronoi = bool(np.isfinite(shown.voronoi_density).any())    # as the dock was set
    expected = measure_scene(scene, area, line, voronoi=voronoi)
    for key in ("time", "classic_density", "voronoi_density", "mean_speed", "nt", "flow"):
        np.testing.assert_array_equal(getattr(shown, key), getattr(expected, key), err_msg=key)


def test_the_shortcut_opens_the_dock_beside_the_parameters_with_the_default_area(window, qtbot):
    panel = open_analysis(window, qtbot, voronoi=True)
    assert panel.visible and window.actions["analysis"].isChecked()
    parameters = window.findChild(QtWidgets.QDockWidget, "parameters")
    assert window.tabifiedDockWidgets(parameters) == [panel.dock]
    scene = window.scene_data
    area = default_area(scene)
    np.testing.assert_allclose(panel.area(), area, atol=1e-9)
    np.testing.assert_allclose(panel.line(), default_line(scene, area), atol=1e-9)
    assert panel.area_roi.isVisible() and panel.line_roi.isVisible()
    same(panel.measurement, scene, panel.area(), panel.line())
    assert panel.measurement.nt[-1] > 0 and np.nanmax(panel.measurement.classic_density) > 0
    assert np.nanmax(panel.measurement.voronoi_density) > 0
    # What the plots hold is the measurement.
    x, y = panel.widget.classic_curve.getData()
    np.testing.assert_array_equal(x, panel.measurement.time)
    np.testing.assert_array_equal(y, panel.measurement.classic_density)
    assert "crossed the line" in panel.widget.status.text()
    # Densities below 1 /m² are shown as they are, not as "m1/m²" thousandths.
    for plot, side in ((panel.widget.density, "left"), (panel.widget.fd, "bottom")):
        axis = plot.getAxis(side)
        assert axis.autoSIPrefixScale == 1.0 and "(1/m²)" in axis.labelString()


def test_dragging_a_corner_of_the_area_measures_it_again(window, qtbot):
    panel = open_analysis(window, qtbot)
    before = panel.measurement
    corner = panel.area()[2]
    start = to_pixel(window.spatial, *corner)
    end = start + QtCore.QPointF(60, -40)
    move(window.spatial, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(window.spatial, start)
    for k in range(1, 9):
        move(window.spatial, start + (end - start) * (k / 8))
    release(window.spatial, end)
    shown = measured(window, qtbot)
    moved = panel.area()[2]
    target = to_pixel(window.spatial, *moved)
    assert abs(target.x() - end.x()) < 1.5 and abs(target.y() - end.y()) < 1.5
    assert moved[0] > corner[0] and moved[1] > corner[1]
    assert shown is not before
    np.testing.assert_allclose(shown.area, panel.area())
    same(shown, window.scene_data, panel.area(), panel.line())
    assert not window.actions["undo"].isEnabled()      # measuring is not an edit


def test_an_edit_is_measured_again(window, qtbot):
    panel = open_analysis(window, qtbot)
    before = panel.measurement
    cage = lasso(window, qtbot, rect(-12, -12, 12, 12))
    lassoed = measured(window, qtbot)
    points = window.scene_data.points.copy()
    QTest.keyClick(window, QtCore.Qt.Key.Key_V)                 # Select / Drag
    handle_drag(window, qtbot, cage, 0, (80, 0))
    shown = measured(window, qtbot)
    assert np.abs(window.scene_data.points - points).max() > 0.5   # the drag moved paths
    assert shown is not lassoed
    assert not np.array_equal(shown.classic_density, before.classic_density)
    same(shown, window.scene_data, panel.area(), panel.line())
    # Undo measures again too: back to the first figures.
    QTest.keyClick(window, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    settle(window, qtbot)
    QTest.keyClick(window, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    settle(window, qtbot)
    undone = measured(window, qtbot)
    np.testing.assert_array_equal(undone.classic_density, before.classic_density)


def test_the_time_cursor_is_shared(window, qtbot):
    panel = open_analysis(window, qtbot)
    window.set_time(12.0)
    assert all(c.value() == pytest.approx(12.0) for c in panel.widget.cursors)
    plot = panel.widget.density
    box = plot.getViewBox()
    view = panel.widget.graphs

    def pixel(t, level):
        return QtCore.QPointF(view.mapFromScene(box.mapViewToScene(QtCore.QPointF(t, level))))

    level = float(np.nanmax(panel.measurement.classic_density)) / 2
    start, end = pixel(12.0, level), pixel(20.0, level)
    move(view, start, buttons=QtCore.Qt.MouseButton.NoButton)
    press(view, start)
    for k in range(1, 9):
        move(view, start + (end - start) * (k / 8))
    release(view, end)
    QtWidgets.QApplication.processEvents()
    assert window.current_time == pytest.approx(20.0, abs=0.5)
    assert all(c.value() == pytest.approx(window.current_time) for c in panel.widget.cursors)


def test_an_area_that_cannot_be_measured_says_why_and_keeps_the_plots(window, qtbot):
    panel = open_analysis(window, qtbot)
    before = panel.measurement
    scene_before = window.scene_data.points.copy()
    panel.set_area(np.array([[0, 0], [4, 0], [1, 1], [0, 4]], float), panel.line())
    measured(window, qtbot)
    assert panel.measurement is before
    text = panel.widget.status.text()
    assert text.startswith("cannot measure: ") and "convex" in text and "\n" not in text
    np.testing.assert_array_equal(window.scene_data.points, scene_before)
    panel.widget.reset.click()
    assert measured(window, qtbot) is not before
    np.testing.assert_allclose(panel.area(), default_area(window.scene_data))


def test_closing_the_dock_hides_the_area_and_unchecks_the_menu(window, qtbot):
    panel = open_analysis(window, qtbot)
    panel.dock.close()
    QtWidgets.QApplication.processEvents()
    assert not window.actions["analysis"].isChecked()
    assert not panel.area_roi.isVisible() and not panel.line_roi.isVisible()
    # Edits while it is closed measure nothing.
    window.set_time(5.0)
    panel.schedule()
    assert not panel.running


def test_a_new_scene_gets_its_own_default_area(window, qtbot, tmp_path):
    panel = open_analysis(window, qtbot)
    march = tmp_path / "march.crowd"
    march.write_bytes((SAMPLE_SCENES / "march.crowd").read_bytes())
    assert window.open_path(march)
    shown = measured(window, qtbot)
    np.testing.assert_allclose(panel.area(), default_area(window.scene_data))
    same(shown, window.scene_data, panel.area(), panel.line())
