"""The Obstacle tool (O): draw an obstacle, select one, drag it, delete it.

While the tool is on, a left drag outside every obstacle draws a new one with the
spatial view's lasso (simplified to the pixels it was drawn with, then the
``add_obstacle`` op, which refuses a polygon that crosses itself); a press inside an
obstacle selects it and dragging moves it (its outline follows the mouse; the release
runs ``move_obstacle``); Delete removes the selected one (``delete_obstacle``).  Each is
one undo step; collision avoidance uses the obstacles at once.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
import shapely
from PySide6 import QtCore

from . import style

#: A drawn outline is simplified to within this many pixels.
SIMPLIFY_PX = 1.5

_Ev = QtCore.QEvent.Type
_LEFT = QtCore.Qt.MouseButton.LeftButton


class ObstacleTool(QtCore.QObject):
    """The Obstacle tool of ``editor``'s spatial view (see the module docstring)."""

    def __init__(self, editor, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.editor = editor
        self.plot = editor.spatial
        self.box = self.plot.getViewBox()
        self.active = False
        self.selected: int | None = None
        self._grab: np.ndarray | None = None     # where a move began, data coordinates
        self._shift = np.zeros(2)
        self.outline = pg.PlotCurveItem(pen=style.obstacle_selected_pen())
        self.outline.setZValue(2e5)
        self.box.addItem(self.outline, ignoreBounds=True)
        editor.events.scene_changed.connect(self._scene_changed)

    def close(self) -> None:
        self.set_active(False)
        self.box.removeItem(self.outline)

    def set_active(self, on: bool) -> None:
        """Listen to the spatial view (installed after its lasso, so presses inside an
        obstacle reach this tool first and never start a drawing)."""
        if on == self.active:
            return
        self.active = on
        viewport = self.plot.viewport()
        if on:
            viewport.installEventFilter(self)
        else:
            viewport.removeEventFilter(self)
            self.select(None)

    # -- selection -----------------------------------------------------------------------------
    def obstacle_at(self, xy: np.ndarray) -> int | None:
        """The index of the (last drawn) obstacle containing ``xy (2,)``, or None."""
        obstacles = self.editor.session.scene.obstacles
        point = shapely.Point(*map(float, xy))
        for o in reversed(range(len(obstacles))):
            if shapely.Polygon(obstacles.polygon(o)).covers(point):
                return o
        return None

    def select(self, index: int | None) -> None:
        self.selected = index
        self._draw()

    def _draw(self) -> None:
        obstacles = self.editor.session.scene.obstacles
        if self.selected is None or self.selected >= len(obstacles):
            self.selected = None
            self.outline.setData([], [])
            return
        ring = obstacles.polygon(self.selected) + self._shift
        ring = np.vstack([ring, ring[:1]])
        self.outline.setData(ring[:, 0], ring[:, 1])

    def _scene_changed(self, what: str) -> None:
        if what in ("obstacles", "characters"):
            self._draw()

    # -- edits -----------------------------------------------------------------------------------
    def add(self, polygon: np.ndarray) -> bool:
        """A drawn outline ``(q, 2)`` becomes an obstacle (simplified first)."""
        tolerance = SIMPLIFY_PX * float(self.box.viewPixelSize()[0])
        ring = shapely.LinearRing(np.asarray(polygon, dtype=np.float64))
        simple = np.asarray(shapely.simplify(ring, tolerance).coords)[:-1]
        done = self.editor.run_op("add_obstacle", {"polygon": simple.tolist()})
        if done:
            self.select(len(self.editor.session.scene.obstacles) - 1)
        return done

    def delete_selected(self) -> bool:
        """Delete the selected obstacle; False (and a hint) when none is selected."""
        if self.selected is None:
            self.editor.error.emit("Delete Obstacle",
                                   "delete obstacle: click an obstacle first (Obstacle tool, O)")
            return False
        index, self.selected = self.selected, None
        done = self.editor.run_op("delete_obstacle", {"index": index})
        self._draw()
        return done

    # -- the mouse ------------------------------------------------------------------------------
    def _data(self, pos: QtCore.QPointF) -> np.ndarray:
        p = self.box.mapSceneToView(self.plot.mapToScene(pos.toPoint()))
        return np.array([p.x(), p.y()])

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:  # noqa: N802
        kind = event.type()
        if kind == _Ev.MouseButtonPress and event.button() == _LEFT:
            here = self._data(event.position())
            hit = self.obstacle_at(here)
            self.select(hit)
            if hit is None or self.editor.jobs.busy:
                return False            # the lasso draws a new obstacle
            self._grab, self._shift = here, np.zeros(2)
            return True
        if self._grab is None:
            return False
        if kind == _Ev.MouseMove:
            self._shift = self._data(event.position()) - self._grab
            self._draw()
            return True
        if kind == _Ev.MouseButtonRelease and event.button() == _LEFT:
            shift, self._grab, self._shift = self._shift, None, np.zeros(2)
            if np.hypot(*shift) > 0:
                self.editor.run_op("move_obstacle", {"index": self.selected,
                                                     "translate": shift.tolist()})
            self._draw()
            return True
        return False
