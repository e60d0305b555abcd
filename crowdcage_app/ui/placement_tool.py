"""Placing a group in the spatial view: its paths follow the mouse until a click drops them.

Paste (Ctrl+V) and File > Insert Crowd... hand a group's paths to :class:`PlacementTool`:
a :class:`Ghost` of them, centred on the pointer, moves with it; R turns it by
:data:`ROTATE_STEP_DEG` (Shift+R back), a left click places it (``placed`` carries the
translation of its centre and the rotation, the fields of the paste and insert ops) and
Esc or a right click cancels.  The transform gizmo draws its preview with a
:class:`Ghost` too.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from . import style

#: A ghost draws at most this many path points (a decimated preview of big groups).
MAX_GHOST_POINTS = 40_000
ROTATE_STEP_DEG = 15.0

_Ev = QtCore.QEvent.Type
_Key = QtCore.Qt.Key
_LEFT = QtCore.Qt.MouseButton.LeftButton
_RIGHT = QtCore.Qt.MouseButton.RightButton


def enclosed_paths(scene, cage, max_points: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parts of the paths inside ``cage``, as paths: ``points (q, 2)``, their CSR
    ``offsets`` (one path per run of consecutive enclosed frames) and ``rows (q,)``, their
    positions in ``cage.point_indices``; every ``stride``-th point (and each run's ends)
    when there are more than ``max_points``."""
    index = cage.point_indices
    character = np.searchsorted(scene.offsets, index, side="right") - 1
    starts = np.r_[True, (np.diff(index) != 1) | (np.diff(character) != 0)]
    ends = np.r_[starts[1:], True]
    stride = 1 if max_points is None else max(1, int(np.ceil(len(index) / max_points)))
    keep = starts | ends
    keep[::stride] = True
    rows = np.flatnonzero(keep)
    return scene.points[index[rows]], np.r_[np.flatnonzero(starts[rows]), len(rows)], rows


class Ghost:
    """A group's paths drawn in a plot, moved by a similarity transform without redrawing.

    Parameters
    ----------
    plot : pg.PlotWidget or pg.ViewBox
    points : (P, 2) float64
        The paths, CSR by ``offsets``.
    offsets : (N + 1,) int64
    about : (2,) float64
        The point :meth:`place` turns and scales about.
    """

    def __init__(self, plot, points: np.ndarray, offsets: np.ndarray, about: np.ndarray) -> None:
        self.box = plot.getViewBox() if hasattr(plot, "getViewBox") else plot
        self.about = np.asarray(about, dtype=np.float64)
        stride = max(1, int(np.ceil(len(points) / MAX_GHOST_POINTS)))
        keep = np.zeros(len(points), dtype=bool)
        keep[::stride] = True
        keep[offsets[1:] - 1] = True          # every path keeps its end
        kept = np.flatnonzero(keep)
        character = np.searchsorted(offsets, kept, side="right") - 1
        connect = np.r_[character[1:] == character[:-1], False]
        local = points[kept] - self.about     # drawn about the origin: the transform places it
        self.item = pg.PlotCurveItem(local[:, 0], local[:, 1], connect=connect,
                                     pen=style.ghost_pen())
        self.item.setZValue(1e5)
        self.box.addItem(self.item, ignoreBounds=True)
        self.place(self.about)

    def place(self, centre, rotate: float = 0.0, scale: float = 1.0) -> None:
        """Show the group with its ``about`` at ``centre (2,)``, turned ``rotate`` degrees
        counter-clockwise and scaled by ``scale``."""
        transform = QtGui.QTransform()
        transform.translate(float(centre[0]), float(centre[1]))
        transform.rotate(float(rotate))       # data space is y-up: counter-clockwise
        transform.scale(float(scale), float(scale))
        self.item.setTransform(transform)

    def remove(self) -> None:
        self.box.removeItem(self.item)


class PlacementTool(QtCore.QObject):
    """Drops a group where the user clicks (see the module docstring).

    Signals
    -------
    placed(object, float)
        The translation ``(2,)`` of the group's centre and the rotation in degrees.
    cancelled()
    """

    placed = QtCore.Signal(object, float)
    cancelled = QtCore.Signal()

    def __init__(self, plot: pg.PlotWidget, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.plot = plot
        self.ghost: Ghost | None = None
        self.rotate = 0.0
        self._centre = np.zeros(2)

    @property
    def active(self) -> bool:
        return self.ghost is not None

    def start(self, points: np.ndarray, offsets: np.ndarray, about: np.ndarray) -> None:
        """Show the group ``points (P, 2)`` (CSR by ``offsets``) under the pointer."""
        self.stop()
        self.ghost = Ghost(self.plot, points, offsets, about)
        self.rotate = 0.0
        self._centre = np.asarray(about, dtype=np.float64)
        viewport = self.plot.viewport()
        local = viewport.mapFromGlobal(QtGui.QCursor.pos())
        if viewport.rect().contains(local):
            self._follow(QtCore.QPointF(local))
        viewport.setMouseTracking(True)
        viewport.installEventFilter(self)
        viewport.setCursor(QtCore.Qt.CursorShape.DragMoveCursor)
        QtWidgets.QApplication.instance().installEventFilter(self)

    def stop(self) -> None:
        """Remove the ghost and stop listening (nothing is placed)."""
        if self.ghost is None:
            return
        self.ghost.remove()
        self.ghost = None
        viewport = self.plot.viewport()
        viewport.removeEventFilter(self)
        viewport.unsetCursor()
        QtWidgets.QApplication.instance().removeEventFilter(self)

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:  # noqa: N802
        kind = event.type()
        if kind in (_Ev.ShortcutOverride, _Ev.KeyPress) and event.key() in (_Key.Key_R,
                                                                            _Key.Key_Escape):
            # Wins over the window's shortcuts while a group is being placed.
            event.accept()
            if kind == _Ev.KeyPress:
                if event.key() == _Key.Key_Escape:
                    self._cancel()
                else:
                    back = event.modifiers() & QtCore.Qt.KeyboardModifier.ShiftModifier
                    self.rotate += -ROTATE_STEP_DEG if back else ROTATE_STEP_DEG
                    self.ghost.place(self._centre, self.rotate)
            return True
        if obj is not self.plot.viewport():
            return False
        if kind == _Ev.MouseMove:
            self._follow(event.position())
            return False                       # the view still tracks the pointer
        if kind == _Ev.MouseButtonPress:
            if event.button() == _RIGHT:
                self._cancel()
            elif event.button() == _LEFT:
                self._follow(event.position())
                translate = self._centre - self.ghost.about
                rotate = self.rotate
                self.stop()
                self.placed.emit(translate, rotate)
            return True
        return kind in (_Ev.MouseButtonRelease, _Ev.MouseButtonDblClick)

    def _follow(self, pos: QtCore.QPointF) -> None:
        box = self.plot.getViewBox()
        p = box.mapSceneToView(self.plot.mapToScene(pos.toPoint()))
        self._centre = np.array([p.x(), p.y()])
        self.ghost.place(self._centre, self.rotate)

    def _cancel(self) -> None:
        self.stop()
        self.cancelled.emit()
