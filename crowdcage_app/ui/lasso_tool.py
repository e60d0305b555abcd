"""Freehand lasso / cut-polyline capture on any pyqtgraph plot.

The tool watches the plot's viewport with an event filter.  While it is active, a
left-button press inside the plot area starts a gesture: the filter consumes the
left-button press, moves and release, so the ViewBox never sees them and cannot
pan (right-drag zoom and the wheel still work between gestures; wheel zoom works
during one).  The polyline is drawn live, dashed, in data coordinates, and on
release :attr:`LassoTool.finished` carries it as a ``(q, 2)`` float64 array.

``closed=True`` is a lasso (drawn closed back to its start), ``closed=False`` a cut
polyline; it is the same tool with a mode flag.  Esc during a gesture cancels it
(:attr:`LassoTool.cancelled`), whichever widget has the keyboard focus.  A click without movement, or a gesture smaller than
a few pixels, emits nothing.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from . import style

MIN_STEP_PX = 2.0      # a new point is recorded once the pointer moved this far
MIN_EXTENT_PX = 4.0    # gestures whose bounding box diagonal is smaller emit nothing

_Ev = QtCore.QEvent.Type
_LEFT = QtCore.Qt.MouseButton.LeftButton


def _viewbox_of(target) -> pg.ViewBox:
    if isinstance(target, pg.ViewBox):
        return target
    if hasattr(target, "getViewBox"):
        return target.getViewBox()
    raise TypeError(f"LassoTool needs a PlotWidget, PlotItem or ViewBox, not {type(target).__name__}")


class LassoTool(QtCore.QObject):
    """Freehand polyline capture on a pyqtgraph ``PlotWidget``, ``PlotItem`` or ``ViewBox``.

    Signals
    -------
    changed(object)
        The gesture so far, ``(q, 2)`` float64, after each point it gains (a tool
        previewing what the line would do: pyqtgraph ROI's changed / finished).
    finished(object)
        ``(q, 2)`` float64 array of data coordinates, ``q >= 3`` for a lasso
        (``closed=True``; the first point is not repeated) and ``q >= 2`` for a cut.
    cancelled()
        Esc pressed, or :meth:`deactivate` called, during a gesture.

    Attributes
    ----------
    closed : bool
        Lasso (True) or open cut polyline (False); may be changed between gestures.
    modifiers : Qt.KeyboardModifier
        Keyboard modifiers held when the last gesture started (Shift to add, ...),
        for the caller to read in its ``finished`` slot.
    """

    changed = QtCore.Signal(object)
    finished = QtCore.Signal(object)
    cancelled = QtCore.Signal()

    def __init__(self, target, closed: bool = True, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.viewbox = _viewbox_of(target)
        self._widget = target if isinstance(target, pg.GraphicsView) else None
        self.closed = closed
        self.modifiers = QtCore.Qt.KeyboardModifier.NoModifier
        self._active = False
        self._view: QtWidgets.QGraphicsView | None = None
        self._pixels: list[tuple[float, float]] = []   # viewport pixels of the gesture
        self._data: list[tuple[float, float]] = []     # the same points in data coordinates
        self._curve: pg.PlotCurveItem | None = None

    # -- activation ----------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self._active

    @property
    def drawing(self) -> bool:
        """True between the press and the release of a gesture."""
        return self._curve is not None

    def set_active(self, active: bool) -> None:
        (self.activate if active else self.deactivate)()

    def activate(self) -> None:
        """Start listening: left-drags in the plot now draw instead of panning."""
        if self._active:
            return
        view = self._find_view()
        view.viewport().installEventFilter(self)
        view.viewport().setCursor(QtCore.Qt.CursorShape.CrossCursor)
        self._view = view
        self._active = True

    def deactivate(self) -> None:
        """Stop listening and restore the view; a gesture in progress is cancelled."""
        if not self._active:
            return
        if self.drawing:
            self.cancel()
        view = self._view
        view.viewport().removeEventFilter(self)
        view.viewport().unsetCursor()
        self._view = None
        self._active = False

    def cancel(self) -> None:
        """Abort the gesture in progress (emits ``cancelled``); nothing if idle."""
        if not self.drawing:
            return
        self._clear()
        self.cancelled.emit()

    def points(self) -> np.ndarray:
        """The gesture so far in data coordinates, ``(q, 2)`` float64."""
        return np.array(self._data, dtype=np.float64).reshape(-1, 2)

    # -- events ----------------------------------------------------------------------------
    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:  # noqa: N802
        kind = event.type()
        if kind in (_Ev.ShortcutOverride, _Ev.KeyPress):
            # Installed on the application during a gesture: Esc cancels whichever widget
            # has the focus, and wins over window-level Esc shortcuts.
            if self.drawing and event.key() == QtCore.Qt.Key.Key_Escape:
                event.accept()
                if kind == _Ev.KeyPress:
                    self.cancel()
                return True
            return False
        if self._view is None or obj is not self._view.viewport():
            return False
        if kind in (_Ev.MouseButtonPress, _Ev.MouseButtonDblClick):
            if self.drawing:
                return True          # other buttons during a gesture are swallowed
            # A quick second lasso arrives as a double click: it is a press too.
            if event.button() != _LEFT or not self._inside(event.position()):
                return False
            self._begin(event)
            return True
        if kind == _Ev.MouseMove and self.drawing:
            if event.buttons() & _LEFT:
                self._extend(event.position())
            return True
        if kind == _Ev.MouseButtonRelease and self.drawing:
            if event.button() == _LEFT:
                self._extend(event.position(), force=True)
                self._finish()
            return True
        return False

    def _find_view(self) -> QtWidgets.QGraphicsView:
        if self._widget is not None:
            return self._widget
        scene = self.viewbox.scene()
        if scene is None or not scene.views():
            raise RuntimeError("LassoTool: the ViewBox is not shown in a view yet")
        return scene.views()[0]

    def _scene_pos(self, pos: QtCore.QPointF) -> QtCore.QPointF:
        return self._view.mapToScene(pos.toPoint())

    def _inside(self, pos: QtCore.QPointF) -> bool:
        return self.viewbox.sceneBoundingRect().contains(self._scene_pos(pos))

    def _to_data(self, pos: QtCore.QPointF) -> tuple[float, float]:
        p = self.viewbox.mapSceneToView(self._scene_pos(pos))
        return (p.x(), p.y())

    def _begin(self, event: QtGui.QMouseEvent) -> None:
        self.modifiers = event.modifiers()
        self._view.setFocus(QtCore.Qt.FocusReason.MouseFocusReason)   # so Esc arrives here
        self._curve = pg.PlotCurveItem(pen=style.lasso_pen() if self.closed else style.cut_pen(),
                                       antialias=True)
        self._curve.setZValue(1e6)
        QtWidgets.QApplication.instance().installEventFilter(self)
        self.viewbox.addItem(self._curve, ignoreBounds=True)
        pos = event.position()
        self._pixels = [(pos.x(), pos.y())]
        self._data = [self._to_data(pos)]
        self._redraw()

    def _extend(self, pos: QtCore.QPointF, force: bool = False) -> None:
        x, y = pos.x(), pos.y()
        px, py = self._pixels[-1]
        step = np.hypot(x - px, y - py)
        if step < MIN_STEP_PX and not (force and step > 0):
            return
        self._pixels.append((x, y))
        self._data.append(self._to_data(pos))
        self._redraw()
        self.changed.emit(self.points())

    def _redraw(self) -> None:
        data = self.points()
        if self.closed and len(data) > 2:
            data = np.vstack([data, data[:1]])
        self._curve.setData(data[:, 0], data[:, 1])

    def _finish(self) -> None:
        pixels = np.array(self._pixels, dtype=np.float64).reshape(-1, 2)
        data = self.points()
        self._clear()
        extent = float(np.hypot(*(pixels.max(axis=0) - pixels.min(axis=0))))
        if extent < MIN_EXTENT_PX or len(data) < (3 if self.closed else 2):
            return                   # a click, or a scribble too small to mean anything
        self.finished.emit(data)

    def _clear(self) -> None:
        if self._curve is not None:
            self.viewbox.removeItem(self._curve)
            QtWidgets.QApplication.instance().removeEventFilter(self)
        self._curve = None
        self._pixels, self._data = [], []
