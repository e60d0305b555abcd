"""The editor's widgets driven by real mouse events: lasso, cage handles, time tracks.

Events go to the plot's viewport at pixel positions mapped from data coordinates.
``QTest.mouseMove`` does not hold buttons, so moves are ``QMouseEvent``s with the
left button in ``buttons()``, sent with ``QApplication.sendEvent``; pyqtgraph drops
moves closer than 10 ms apart (``mouseRateLimit``), so moves are spaced by 12 ms.
"""

import time

import numpy as np
import pytest

pytest.importorskip("pytestqt")

import pyqtgraph as pg  # noqa: E402
from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from conftest import SAMPLE_SCENES  # noqa: E402
from crowdcage_app.geometry.cage_build import build_cage  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from crowdcage_app.ui import style  # noqa: E402
from crowdcage_app.ui.cage_item import CageItem, Handle, mesh_edges  # noqa: E402
from crowdcage_app.ui.lasso_tool import LassoTool  # noqa: E402
from crowdcage_app.ui.path_layers import coarser_run  # noqa: E402
from crowdcage_app.ui.spatial_view import SpatialView  # noqa: E402
from crowdcage_app.ui.track_view import TrackView  # noqa: E402

LEFT = QtCore.Qt.MouseButton.LeftButton
NO_BUTTON = QtCore.Qt.MouseButton.NoButton
NO_MOD = QtCore.Qt.KeyboardModifier.NoModifier
CTRL = QtCore.Qt.KeyboardModifier.ControlModifier
MOVE_GAP = 0.012


# -- real mouse events -----------------------------------------------------------------------
def to_pixel(plot: pg.PlotWidget, x: float, y: float) -> QtCore.QPointF:
    """Viewport pixel of data point ``(x, y)``."""
    scene_pos = plot.getViewBox().mapViewToScene(QtCore.QPointF(x, y))
    return QtCore.QPointF(plot.mapFromScene(scene_pos))


def to_data(plot: pg.PlotWidget, pixel: QtCore.QPointF) -> tuple[float, float]:
    p = plot.getViewBox().mapSceneToView(plot.mapToScene(pixel.toPoint()))
    return (p.x(), p.y())


def _send(plot, kind, pos, button, buttons, modifiers=NO_MOD):
    viewport = plot.viewport()
    pos = QtCore.QPointF(pos)
    event = QtGui.QMouseEvent(kind, pos, QtCore.QPointF(viewport.mapToGlobal(pos.toPoint())),
                              button, buttons, modifiers)
    QtWidgets.QApplication.sendEvent(viewport, event)


def press(plot, pos, modifiers=NO_MOD):
    _send(plot, QtCore.QEvent.Type.MouseButtonPress, pos, LEFT, LEFT, modifiers)


def move(plot, pos, modifiers=NO_MOD, buttons=LEFT):
    time.sleep(MOVE_GAP)
    _send(plot, QtCore.QEvent.Type.MouseMove, pos, NO_BUTTON, buttons, modifiers)


def release(plot, pos, modifiers=NO_MOD):
    time.sleep(MOVE_GAP)
    _send(plot, QtCore.QEvent.Type.MouseButtonRelease, pos, LEFT, NO_BUTTON, modifiers)


def drag(plot, start, end, steps=8, modifiers=NO_MOD):
    """Press at ``start``, move in ``steps`` straight steps to ``end``, release (pixels)."""
    start, end = QtCore.QPointF(start), QtCore.QPointF(end)
    move(plot, start, buttons=NO_BUTTON)          # hover first, as a real pointer does
    press(plot, start, modifiers)
    for k in range(1, steps + 1):
        move(plot, start + (end - start) * (k / steps), modifiers)
    release(plot, end, modifiers)


def click(plot, pos):
    move(plot, pos, buttons=NO_BUTTON)
    press(plot, pos)
    release(plot, pos)


def show(qtbot, widget, size=(800, 500)):
    qtbot.addWidget(widget)
    widget.resize(*size)
    widget.show()
    qtbot.waitExposed(widget)
    QtWidgets.QApplication.processEvents()
    return widget


def view_range(plot):
    return np.array(plot.getViewBox().viewRange())


# -- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def march():
    return load_scene(SAMPLE_SCENES / "march.crowd")


@pytest.fixture(scope="module")
def hopping():
    return load_scene(SAMPLE_SCENES / "hopping.crowd")


@pytest.fixture
def plot(qtbot):
    widget = pg.PlotWidget(background="w")
    widget.setRange(xRange=(0, 10), yRange=(0, 10), padding=0)
    return show(qtbot, widget)


@pytest.fixture(scope="module")
def hop_cage(hopping):
    lasso = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    return build_cage("c0", "spatial", lasso, hopping.points, offsets=hopping.offsets)


@pytest.fixture
def cage_view(qtbot, hopping, hop_cage):
    view = SpatialView()
    view.set_scene(hopping)
    item = CageItem(hop_cage, color_index=0)
    item.set_selected(True)
    view.addItem(item)
    view.setRange(xRange=(-4, 4), yRange=(-4, 4), padding=0)
    show(qtbot, view, (700, 700))
    return view, item


# -- lasso ---------------------------------------------------------------------------------------
def circle_pixels(plot, cx, cy, r, n=40):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c = to_pixel(plot, cx, cy)
    return [QtCore.QPointF(c.x() + r * np.cos(t), c.y() + r * np.sin(t)) for t in a]


def test_lasso_emits_the_drawn_polygon_in_data_coordinates_without_panning(plot, qtbot):
    tool = LassoTool(plot)
    tool.activate()
    got = []
    tool.finished.connect(got.append)
    before = view_range(plot)
    pixels = circle_pixels(plot, 5, 5, 120)
    move(plot, pixels[0], buttons=NO_BUTTON)
    press(plot, pixels[0])
    for p in pixels[1:]:
        move(plot, p)
    assert tool.drawing and len(tool._curve.getData()[0]) == len(pixels) + 1   # live, closed
    assert tool._curve.opts["pen"].style() == QtCore.Qt.PenStyle.DashLine
    release(plot, pixels[-1])
    assert len(got) == 1
    polygon = got[0]
    expected = np.array([to_data(plot, p) for p in pixels])
    assert polygon.shape == expected.shape
    assert np.abs(polygon - expected).max() < 0.05           # < 1 px of 10/800 data units
    vb = plot.getViewBox()                                   # an ellipse of 120 px radius
    rx, ry = 120 * 10 / vb.width(), 120 * 10 / vb.height()
    assert np.allclose(np.hypot((polygon[:, 0] - 5) / rx, (polygon[:, 1] - 5) / ry), 1, atol=0.02)
    assert np.array_equal(view_range(plot), before)          # the left drag did not pan
    assert not tool.drawing and tool._curve is None          # live curve removed


def test_escape_cancels_the_lasso(plot, qtbot):
    tool = LassoTool(plot)
    tool.activate()
    got, cancelled = [], []
    tool.finished.connect(got.append)
    tool.cancelled.connect(lambda: cancelled.append(True))
    pixels = circle_pixels(plot, 5, 5, 100, 12)
    press(plot, pixels[0])
    for p in pixels[1:6]:
        move(plot, p)
    other = QtWidgets.QLineEdit()       # Esc cancels wherever the keyboard focus is
    qtbot.addWidget(other)
    QTest.keyClick(other, QtCore.Qt.Key.Key_Escape)
    assert cancelled == [True] and not tool.drawing
    for p in pixels[6:]:
        move(plot, p)
    release(plot, pixels[-1])
    assert got == []


def test_click_emits_nothing_and_an_inactive_tool_lets_the_view_pan(plot, qtbot):
    tool = LassoTool(plot, closed=False)
    tool.activate()
    got = []
    tool.finished.connect(got.append)
    before = view_range(plot)
    centre = to_pixel(plot, 5, 5)
    click(plot, centre)
    drag(plot, centre, centre + QtCore.QPointF(2, 1), steps=2)   # a 2 px wobble
    assert got == []
    assert np.array_equal(view_range(plot), before)
    tool.deactivate()
    drag(plot, centre, centre + QtCore.QPointF(100, 0))
    assert got == []
    assert view_range(plot)[0, 0] < before[0, 0] - 0.5       # panned left by ~100 px


def test_cut_mode_emits_an_open_polyline(plot, qtbot):
    tool = LassoTool(plot, closed=False)
    tool.activate()
    got = []
    tool.finished.connect(got.append)
    a, b = to_pixel(plot, 1, 5), to_pixel(plot, 9, 5)
    drag(plot, a, b, steps=10, modifiers=QtCore.Qt.KeyboardModifier.ShiftModifier)
    assert len(got) == 1 and tool.modifiers & QtCore.Qt.KeyboardModifier.ShiftModifier
    line = got[0]
    assert len(line) == 11                                    # open: last != first
    assert np.allclose(line[0], (1, 5), atol=0.03) and np.allclose(line[-1], (9, 5), atol=0.03)
    assert tool._curve is None
    # A quick second gesture starts with a double-click event; it is a gesture too.
    _send(plot, QtCore.QEvent.Type.MouseButtonDblClick, b, LEFT, LEFT)
    for k in range(1, 6):
        move(plot, b + QtCore.QPointF(0, 20 * k))
    release(plot, b + QtCore.QPointF(0, 100))
    assert len(got) == 2 and np.allclose(got[1][0], (9, 5), atol=0.03)


def test_lasso_attached_to_a_viewbox_of_the_y_inverted_track_view(qtbot, hopping):
    view = TrackView()
    view.set_scene(hopping)
    view.setRange(xRange=(0, 20), yRange=(-0.5, 30.5), padding=0)
    show(qtbot, view)
    tool = LassoTool(view.getViewBox())
    tool.activate()
    got = []
    tool.finished.connect(got.append)
    corners = [(2, 2.5), (8, 2.5), (8, 10.5), (2, 10.5)]
    pixels = [to_pixel(view, *c) for c in corners]
    assert pixels[0].y() < pixels[3].y()                     # row 2.5 is above row 10.5
    press(view, pixels[0])
    for a, b in zip(pixels, pixels[1:]):
        for k in range(1, 5):
            move(view, a + (b - a) * (k / 4))
    release(view, pixels[-1])
    polygon = got[0]
    assert np.allclose(polygon[[0, 4, 8, 12]], corners, atol=0.06)
    cage = build_cage("t", "temporal", polygon, view.track_points(), offsets=hopping.offsets)
    rows = hopping.track_rows[hopping.point_character()[cage.point_indices]]
    assert set(rows) == set(range(3, 11))


def test_lasso_on_the_spatial_view_builds_a_cage_around_the_drawn_region(qtbot, hopping):
    view = SpatialView()
    view.set_scene(hopping)
    show(qtbot, view, (700, 700))
    tool = LassoTool(view)
    tool.activate()
    got = []
    tool.finished.connect(got.append)
    pixels = circle_pixels(view, 0, 0, 60, 30)
    press(view, pixels[0])
    for p in pixels[1:]:
        move(view, p)
    release(view, pixels[-1])
    cage = build_cage("c", "spatial", got[0], hopping.points, offsets=hopping.offsets)
    radius = np.hypot(*got[0].T).mean()
    inside = np.hypot(*hopping.points[cage.point_indices].T)
    assert len(cage.point_indices) > 100 and inside.max() <= radius * 1.02


# -- cage handles --------------------------------------------------------------------------------
def test_dragging_a_vertex_handle_reports_start_moves_and_finish(cage_view, qtbot):
    view, item = cage_view
    events = []
    item.drag_started.connect(lambda h: events.append(("start", h, None)))
    item.drag_moved.connect(lambda h, p: events.append(("move", h, p)))
    item.drag_finished.connect(lambda h, p: events.append(("finish", h, p)))
    item.handle_clicked.connect(lambda h: events.append(("click", h, None)))
    # The GUI previews by moving the dragged vertex (a stand-in for the solver).
    def preview(handle, pos):
        v = item.vertices
        v[handle.index] = pos
        item.set_deformed(v)
    item.drag_moved.connect(preview)
    k = 7
    hx, hy = item.handle_position(Handle("vertex", k))
    before = view_range(view)
    start = to_pixel(view, hx, hy) + QtCore.QPointF(3, -2)    # grabbed off-centre
    end = start + QtCore.QPointF(60, 40)
    drag(view, start, end, steps=10)
    kinds = [e[0] for e in events]
    assert kinds[0] == "start" and kinds[-1] == "finish" and "click" not in kinds
    assert kinds.count("start") == 1 and kinds.count("move") >= 5
    assert all(e[1] == Handle("vertex", k) for e in events)
    # Positions: where the handle should go, the press offset kept (no jump to the pointer).
    dx, dy = np.subtract(to_data(view, end), to_data(view, start))
    assert np.allclose(events[-1][2], (hx + dx, hy + dy), atol=1e-9)
    moves = np.array([e[2] for e in events if e[0] == "move"])
    assert np.all(np.diff(moves[:, 0]) > 0) and np.all(np.diff(moves[:, 1]) < 0)   # y up
    assert np.array_equal(view_range(view), before)          # the view did not pan
    assert np.allclose(item.handle_position(Handle("vertex", k)), moves[-1])
    assert np.allclose(item.handles.getData()[0][k], moves[-1][0])


def test_clicking_a_handle_emits_handle_clicked_and_far_clicks_fall_through(cage_view, qtbot):
    view, item = cage_view
    clicked, started = [], []
    item.handle_clicked.connect(clicked.append)
    item.drag_started.connect(started.append)
    hx, hy = item.handle_position(Handle("vertex", 3))
    click(view, to_pixel(view, hx, hy) + QtCore.QPointF(-4, 4))
    assert clicked == [Handle("vertex", 3)] and started == []
    # 8 px is the grab radius at any zoom: zoom in 20x around the handle and retry.
    view.setRange(xRange=(hx - 0.2, hx + 0.2), yRange=(hy - 0.2, hy + 0.2), padding=0)
    QtWidgets.QApplication.processEvents()
    centre = to_pixel(view, hx, hy)
    click(view, centre + QtCore.QPointF(6, 0))
    assert clicked == [Handle("vertex", 3)] * 2
    click(view, centre + QtCore.QPointF(12, 0))
    assert len(clicked) == 2
    before = view_range(view)
    drag(view, centre + QtCore.QPointF(14, 0), centre + QtCore.QPointF(80, 0))
    assert started == [] and view_range(view)[0, 0] < before[0, 0]   # fell through: panned


def test_interior_handle_drag_and_pins(cage_view, qtbot):
    view, item = cage_view
    item.set_interior_handles(np.array([[0.5, 0.5], [-1.0, 0.0]]), pinned=[1])
    item.set_pinned([0, 4])
    symbols = item.handles.data["symbol"]
    assert symbols[0] == "s" and symbols[4] == "s" and symbols[1] == "o"
    assert list(item.interior_handles.data["symbol"]) == ["d", "s"]
    events = []
    item.drag_started.connect(lambda h: events.append(h))
    item.drag_finished.connect(lambda h, p: events.append((h, p)))
    start = to_pixel(view, 0.5, 0.5)
    end = to_pixel(view, 1.0, 0.0)
    drag(view, start, end)
    assert events[0] == Handle("interior", 0)
    assert events[-1][0] == Handle("interior", 0)
    assert np.allclose(events[-1][1], (1.0, 0.0), atol=0.02)


def test_escape_cancels_a_handle_drag(cage_view, qtbot):
    view, item = cage_view
    events = []
    item.drag_moved.connect(lambda h, p: events.append("move"))
    item.drag_finished.connect(lambda h, p: events.append("finish"))
    item.drag_cancelled.connect(lambda h: events.append(("cancel", h)))
    start = to_pixel(view, *item.handle_position(Handle("vertex", 10)))
    press(view, start)
    for k in range(1, 5):
        move(view, start + QtCore.QPointF(10 * k, 0))
    QTest.keyClick(view, QtCore.Qt.Key.Key_Escape)
    n = len(events)
    move(view, start + QtCore.QPointF(60, 0))
    release(view, start + QtCore.QPointF(60, 0))
    assert events[n - 1] == ("cancel", Handle("vertex", 10)) and len(events) == n
    assert item.dragging is None


def test_temporal_cage_handles_move_only_along_time(qtbot, hopping):
    view = TrackView()
    view.set_scene(hopping)
    lasso = np.array([[3.0, -0.5], [10.0, -0.5], [10.0, 8.5], [3.0, 8.5]])
    cage = build_cage("t", "temporal", lasso, view.track_points(), offsets=hopping.offsets)
    item = CageItem(cage, color_index=1)
    view.addItem(item)
    view.setRange(xRange=(0, 15), yRange=(-2, 12), padding=0)
    show(qtbot, view)
    assert item.horizontal_only
    got = []
    item.drag_finished.connect(lambda h, p: got.append((h, p)))
    k = int(np.argmax(cage.boundary[:, 0]))                  # a right-hand vertex
    hx, hy = item.handle_position(Handle("vertex", k))
    start = to_pixel(view, hx, hy)
    drag(view, start, start + QtCore.QPointF(50, 30))
    assert got and got[-1][0] == Handle("vertex", k)
    x, y = got[-1][1]
    assert y == hy and x > hx + 1.0


def test_edge_ratios_outside_the_range_are_drawn_red(hop_cage):
    item = CageItem(hop_cage)
    m = len(hop_cage.boundary)
    ratios = np.ones(m)
    ratios[[2, 9]] = [2.5, 0.3]
    item.set_edge_ratios(ratios, 0.5, 2.0)
    assert list(item.problem_edges) == [2, 9]
    x, _ = item.problems.getData()
    assert len(x) == 4 and item.problems.opts["pen"].color() == style.rgb(style.PROBLEM_RGB)
    edges = mesh_edges(hop_cage.triangles)
    item.set_edge_ratios(np.full(len(edges), 1.0), 0.5, 2.0, edges=edges)
    assert len(item.problem_edges) == 0
    with pytest.raises(ValueError):
        item.set_edge_ratios(np.ones(3), 0.5, 2.0)
    # Boundary-only deformed positions move the interior mesh vertices by MVC.
    v = hop_cage.vertices[:m] * 2.0
    item.set_deformed(v)
    assert np.allclose(item.vertices, hop_cage.vertices * 2.0, atol=1e-9)


# -- path curves ----------------------------------------------------------------------------------
def test_a_coarser_curve_keeps_every_other_frame_and_the_ends_of_each_run():
    # Two runs as group_run lays them out: rows 0..9, then a break, rows 20..26.
    rows = np.r_[0:10, 20:27]
    connect = np.ones(len(rows), dtype=bool)
    connect[[9, 16]] = False
    coarse, joined = coarser_run(rows, connect, 2)
    assert coarse.tolist() == [0, 2, 4, 6, 8, 9, 20, 22, 24, 26]
    assert joined.tolist() == [True] * 5 + [False] + [True] * 3 + [False]


# -- time tracks ----------------------------------------------------------------------------------
@pytest.fixture
def tracks(qtbot, march):
    view = TrackView()
    scene = march.copy()
    scene.track_rows = np.random.default_rng(1).permutation(scene.n_characters)
    view.set_scene(scene)
    return show(qtbot, view, (900, 500))


def test_track_view_draws_one_row_per_character_with_frame_ticks(tracks):
    scene = tracks.scene_data
    n = scene.n_characters
    x, y = tracks.tracks.getData()
    assert len(x) == 2 * n and tracks.tracks.opts["connect"] == "pairs"
    first = scene.times[scene.offsets[:-1]]
    assert np.array_equal(y[::2], scene.track_rows) and np.array_equal(x[::2], first)
    assert tracks.tick_count == 0                            # 200 rows in 400 px: no ticks
    assert tracks.row_axis.tickStrings([3.0], 1, 10.0) == ["3"]
    tracks.setRange(xRange=(5, 7), yRange=(9.5, 29.5), padding=0)
    QtWidgets.QApplication.processEvents()
    # 2 s at 30 fps over ~800 px: every frame, for the rows and times near the view.
    full = tracks.tick_count
    assert 20 * 61 <= full <= scene.n_points // 2
    tx, ty = tracks.ticks.getData()
    assert np.allclose(ty[1::2] - ty[::2], 2 * 0.22)
    row = 12
    c = tracks.character_at(row + 0.3)
    assert tracks.row_at(row + 0.3) == row and scene.track_rows[c] == row
    assert tracks.row_axis.tickStrings([float(row)], 1, 1.0) == [scene.names[c]]
    tracks.setRange(xRange=(0, 20), yRange=(9.5, 29.5), padding=0)
    QtWidgets.QApplication.processEvents()
    assert 0 < tracks.tick_count < full // 2                 # thinned when zoomed out in time
    assert tracks.row_at(-0.6) is None and tracks.row_at(n - 0.4) is None


def test_dragging_the_time_cursor_emits_time_changed(tracks, qtbot):
    tracks.set_time(8.0)
    times = []
    tracks.time_changed.connect(times.append)
    tracks.set_time(9.0)
    assert times == []                                       # programmatic: silent
    y = tracks.getViewBox().viewRange()[1]
    start = to_pixel(tracks, 9.0, sum(y) / 2)
    end = start + QtCore.QPointF(120, 15)
    drag(tracks, start, end)
    assert len(times) >= 5 and np.all(np.diff(times) > 0)
    assert times[-1] == pytest.approx(to_data(tracks, end)[0], abs=0.05)
    assert tracks.time == pytest.approx(times[-1])
    # A click in the time axis jumps there.
    axis = tracks.time_axis.mapRectToScene(QtCore.QRectF(tracks.time_axis.geometry()).translated(
        -tracks.time_axis.pos()))
    axis_y = tracks.mapFromScene(axis.center()).y()
    click(tracks, QtCore.QPointF(to_pixel(tracks, 3.0, 0).x(), axis_y))
    assert times[-1] == pytest.approx(3.0, abs=0.05)


def test_dragging_a_row_label_emits_the_new_order(tracks, qtbot):
    tracks.setRange(xRange=(0, 20), yRange=(-0.5, 19.5), padding=0)
    QtWidgets.QApplication.processEvents()
    before = tracks.row_order()
    orders = []
    tracks.rows_reordered.connect(orders.append)
    axis = tracks.row_axis.mapRectToScene(QtCore.QRectF(tracks.row_axis.geometry()).translated(
        -tracks.row_axis.pos()))
    label_x = tracks.mapFromScene(axis.center()).x()
    row_y = lambda r: to_pixel(tracks, 0, r).y()   # noqa: E731
    drag(tracks, QtCore.QPointF(label_x, row_y(2)), QtCore.QPointF(label_x, row_y(6) + 3))
    assert len(orders) == 1
    order = orders[0]
    assert sorted(order) == list(range(len(before)))
    assert order[6] == before[2] and order[2:6] == before[3:7] and order[7:] == before[7:]
    assert tracks.row_order() == before                      # the view did not reorder itself
    # Ctrl-drag on a track in the plot does the same; a plain drag pans instead.
    x = to_pixel(tracks, 10, 0).x()
    drag(tracks, QtCore.QPointF(x, row_y(8)), QtCore.QPointF(x, row_y(1)), modifiers=CTRL)
    assert orders[-1][1] == before[8] and orders[-1][2:9] == before[1:8]
    drag(tracks, QtCore.QPointF(x, row_y(8)), QtCore.QPointF(x, row_y(1)))
    assert len(orders) == 2
    assert not tracks._source_band.isVisible() and not tracks._drop_band.isVisible()
    # A click on a label names its character.
    clicked = []
    tracks.character_clicked.connect(clicked.append)
    tracks.setRange(xRange=(0, 20), yRange=(-0.5, 19.5), padding=0)
    QtWidgets.QApplication.processEvents()
    click(tracks, QtCore.QPointF(label_x, row_y(5)))
    assert clicked == [before[5]]
    # Holding a dragged label at the bottom edge scrolls the rows.
    bottom = tracks.mapFromScene(tracks.getViewBox().sceneBoundingRect().bottomLeft()).y() - 5
    start = QtCore.QPointF(label_x, row_y(1))
    press(tracks, start)
    for k in range(1, 6):
        move(tracks, start + (QtCore.QPointF(label_x, bottom) - start) * (k / 5))
    qtbot.wait(300)
    release(tracks, QtCore.QPointF(label_x, bottom))
    assert tracks.getViewBox().viewRange()[1][0] > 2.0
    assert orders[-1].index(before[1]) > 22


def test_refresh_rows_and_highlights(tracks):
    scene = tracks.scene_data
    sel = np.r_[scene.frames(4)][10:40]
    sel = np.concatenate([sel, np.r_[scene.frames(9)][[0, 5, 6]]])
    tracks.set_highlight(sel)
    x, y = tracks._highlights["selection"][2].getData()
    assert len(x) == 2 * 3                                   # runs: 10..39 of 4; 0; 5..6 of 9
    assert np.allclose(y[:2], scene.track_rows[4])
    scene.track_rows = np.arange(scene.n_characters)[::-1].copy()
    tracks.refresh_rows()
    x, y = tracks._highlights["selection"][2].getData()
    assert np.allclose(y[:2], scene.n_characters - 1 - 4)
    assert tracks.row_order()[0] == scene.n_characters - 1
    tracks.clear_highlight()
    assert tracks._highlights == {}


def test_widgets_render_with_distinct_colours(qtbot, tmp_path, hopping, hop_cage):
    """Offscreen pictures: the cage colour, selection, problems and pins are all visible."""
    view = SpatialView()
    view.set_scene(hopping)
    item = CageItem(hop_cage, color_index=0)
    item.set_selected(True)
    item.set_pinned([0])
    m = len(hop_cage.boundary)
    ratios = np.ones(m)
    ratios[5] = 3.0
    item.set_edge_ratios(ratios)
    view.addItem(item)
    view.setRange(xRange=(-4.5, 4.5), yRange=(-4.5, 4.5), padding=0)
    show(qtbot, view, (500, 500))
    tv = TrackView()
    tv.set_scene(hopping)
    tv.set_highlight(hop_cage.point_indices)
    tv.setRange(xRange=(0, 10), yRange=(-0.5, 15.5), padding=0)
    show(qtbot, tv, (700, 400))
    for widget, name, colours in [
            (view, "spatial.png", [style.cage_rgb(0), style.PROBLEM_RGB, style.PINNED_RGB]),
            (tv, "tracks.png", [style.TRACK_RGB, style.CURSOR_RGB])]:
        image = widget.grab().toImage()
        assert image.save(str(tmp_path / name))
        image = image.convertToFormat(QtGui.QImage.Format.Format_RGB32)
        w, h = image.width(), image.height()
        raw = np.frombuffer(image.constBits(), np.uint8).reshape(h, image.bytesPerLine())
        pixels = raw[:, :4 * w].reshape(-1, 4)[:, 2::-1].astype(int)     # BGRA -> RGB
        for rgb in colours:
            near = np.abs(pixels - np.array(rgb)).max(axis=1) < 30
            assert near.sum() > 10, (name, rgb)
