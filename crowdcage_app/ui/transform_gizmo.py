"""The transform gizmo on the selected spatial cage: move, rotate and scale its group.

With the Select tool and one spatial cage selected, the gizmo shows a square at the
centroid of the enclosed points and a dashed ring around the cage with a round knob on
it.  Dragging the square moves the group; dragging the knob turns it about the centroid,
and with Shift held scales it by how far the knob is from the centre.  While the mouse
moves the group's paths and cage outline are drawn where they would go (a
:class:`~.placement_tool.Ghost`: the scene does not change); the release runs the
``transform`` op (one undo step, exact), and Esc cancels.  As pyqtgraph's ROI does:
preview on changed, commit on finished.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from . import style
from .placement_tool import Ghost, enclosed_paths

#: The ring's radius as a multiple of the cage's farthest vertex from the centre.
RING_SCALE = 1.2
#: Where the knob sits on the ring, degrees from +x.
KNOB_DEG = 45.0
CENTRE_SIZE, KNOB_SIZE = 12, 12
RING_POINTS = 96

_Ev = QtCore.QEvent.Type
_LEFT = QtCore.Qt.MouseButton.LeftButton
_SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier


class TransformGizmo(QtCore.QObject):
    """The gizmo of ``editor``'s spatial view (see the module docstring)."""

    def __init__(self, editor, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.editor = editor
        self.plot = editor.spatial
        self.box = self.plot.getViewBox()
        self.enabled = True
        self.cage_id: str | None = None
        self.centre = np.zeros(2)
        self.radius = 1.0
        self.mode: str | None = None          # "move", "rotate" or "scale" during a drag
        self._start = np.zeros(2)             # where the drag began, data coordinates
        self._values = ((0.0, 0.0), 0.0, 1.0)  # translate, rotate, scale of the drag
        self._ghost: Ghost | None = None
        self.ring = pg.PlotCurveItem(pen=style.gizmo_pen())
        self.handles = pg.ScatterPlotItem(pen=style.pen((255, 255, 255), 1.5),
                                          brush=style.gizmo_brush())
        for item in (self.ring, self.handles):
            item.setZValue(2e5)
            self.box.addItem(item, ignoreBounds=True)
        self.plot.viewport().installEventFilter(self)
        editor.selection_changed.connect(self.update)
        editor.events.scene_changed.connect(lambda what: self.update()
                                            if what in ("cages", "points", "characters") else None)
        self.update()

    def close(self) -> None:
        self._end_drag()
        self.plot.viewport().removeEventFilter(self)
        for item in (self.ring, self.handles):
            self.box.removeItem(item)

    def set_enabled(self, on: bool) -> None:
        self.enabled = on
        self.update()

    # -- drawing -------------------------------------------------------------------------------
    def _cage(self):
        chosen = self.editor.selected_cages
        if not self.enabled or len(chosen) != 1:
            return None
        cage = next((c for c in self.editor.session.scene.cages if c.id == chosen[0]), None)
        return cage if cage is not None and cage.space == "spatial" else None

    def update(self) -> None:
        """Show the gizmo on the one selected spatial cage, or hide it."""
        if self.mode is not None:
            return
        cage = self._cage()
        self.cage_id = None if cage is None else cage.id
        if cage is None:
            self.ring.setData([], [])
            self.handles.setData([])
            return
        self.centre = centroid(self.editor.session.scene.points, cage.point_indices,
                               self.plot.outside_of(cage.point_indices))
        self.radius = RING_SCALE * float(np.hypot(*(cage.current_boundary - self.centre).T).max())
        self._draw(self.centre, 0.0, self.radius)

    def _knob(self, centre: np.ndarray, rotate: float, radius: float) -> np.ndarray:
        angle = np.radians(KNOB_DEG + rotate)
        return centre + radius * np.array([np.cos(angle), np.sin(angle)])

    def _draw(self, centre: np.ndarray, rotate: float, radius: float) -> None:
        turn = np.linspace(0.0, 2.0 * np.pi, RING_POINTS)
        self.ring.setData(centre[0] + radius * np.cos(turn), centre[1] + radius * np.sin(turn))
        knob = self._knob(centre, rotate, radius)
        self.handles.setData(pos=np.array([centre, knob]), symbol=["s", "o"],
                             size=[CENTRE_SIZE, KNOB_SIZE])

    # -- the drag ----------------------------------------------------------------------------
    def _pixel(self, xy: np.ndarray) -> np.ndarray:
        p = self.plot.mapFromScene(self.box.mapViewToScene(QtCore.QPointF(*map(float, xy))))
        return np.array([p.x(), p.y()])

    def _data(self, pos: QtCore.QPointF) -> np.ndarray:
        p = self.box.mapSceneToView(self.plot.mapToScene(pos.toPoint()))
        return np.array([p.x(), p.y()])

    def _hit(self, pos: QtCore.QPointF) -> str | None:
        if self.cage_id is None:
            return None
        here = np.array([pos.x(), pos.y()])
        for mode, where in (("move", self.centre),
                            ("rotate", self._knob(self.centre, 0.0, self.radius))):
            if np.hypot(*(self._pixel(where) - here)) <= style.HIT_RADIUS_PX:
                return mode
        return None

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:  # noqa: N802
        kind = event.type()
        if kind in (_Ev.ShortcutOverride, _Ev.KeyPress):
            if self.mode is not None and event.key() == QtCore.Qt.Key.Key_Escape:
                event.accept()
                if kind == _Ev.KeyPress:
                    self._end_drag()
                    self.update()
                return True
            return False
        if obj is not self.plot.viewport():
            return False
        if kind == _Ev.MouseButtonPress and event.button() == _LEFT and self.mode is None:
            mode = self._hit(event.position())
            if mode is None or self.editor.jobs.busy:
                return False
            self._begin(mode, event)
            return True
        if self.mode is None:
            return False
        if kind == _Ev.MouseMove:
            self._drag(event)
            return True
        if kind == _Ev.MouseButtonRelease and event.button() == _LEFT:
            self._drag(event)
            self._commit()
            return True
        return kind in (_Ev.MouseButtonPress, _Ev.MouseButtonDblClick)

    def _begin(self, mode: str, event) -> None:
        cage = self.editor.session.cage(self.cage_id)
        paths, offsets, _ = enclosed_paths(self.editor.session.scene, cage)
        outline = np.vstack([cage.current_boundary, cage.current_boundary[:1]])
        points = np.vstack([paths, outline])
        self._ghost = Ghost(self.plot, points, np.r_[offsets, len(points)], self.centre)
        self.mode = "scale" if mode == "rotate" and event.modifiers() & _SHIFT else mode
        self._start = self._data(event.position())
        self._values = ((0.0, 0.0), 0.0, 1.0)
        QtWidgets.QApplication.instance().installEventFilter(self)   # Esc from anywhere
        self.plot.setFocus(QtCore.Qt.FocusReason.MouseFocusReason)

    def _drag(self, event) -> None:
        here = self._data(event.position())
        if self.mode == "move":
            shift = here - self._start
            self._values = ((float(shift[0]), float(shift[1])), 0.0, 1.0)
            self._ghost.place(self.centre + shift)
            self._draw(self.centre + shift, 0.0, self.radius)
            return
        a, b = self._start - self.centre, here - self.centre
        if self.mode == "scale":
            factor = float(np.hypot(*b) / max(np.hypot(*a), 1e-9))
            factor = float(np.clip(factor, 0.01, 100.0))
            self._values = ((0.0, 0.0), 0.0, factor)
            self._ghost.place(self.centre, 0.0, factor)
            self._draw(self.centre, 0.0, self.radius * factor)
            return
        turn = float(np.degrees(np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])))
        turn = (turn + 180.0) % 360.0 - 180.0
        self._values = ((0.0, 0.0), turn, 1.0)
        self._ghost.place(self.centre, turn)
        self._draw(self.centre, turn, self.radius)

    def _commit(self) -> None:
        cage_id, (translate, rotate, scale) = self.cage_id, self._values
        self._end_drag()
        if translate != (0.0, 0.0) or rotate != 0.0 or scale != 1.0:
            self.editor.run_op("transform", {"cage": cage_id, "translate": list(translate),
                                             "rotate": rotate, "scale": scale})
        self.update()

    def _end_drag(self) -> None:
        if self._ghost is not None:
            self._ghost.remove()
            self._ghost = None
            QtWidgets.QApplication.instance().removeEventFilter(self)
        self.mode = None


def centroid(points: np.ndarray, indices: np.ndarray, outside: np.ndarray | None
             ) -> np.ndarray:
    """``(2,)`` mean of ``points[indices]``, up to rounding (all a handle needs).

    ``outside``: None, or the other rows (``SpatialView.outside_of``) for a cage of
    most of a crowd: all the points summed less the few it leaves out is one pass over
    ``points`` instead of a copy of the cage's rows.  Each coordinate is summed on its
    own: numpy sums an ``(n, 2)`` array along its rows many times slower.
    """
    def sums(a: np.ndarray) -> np.ndarray:
        return np.array([a[:, 0].sum(), a[:, 1].sum()])

    if outside is None:
        return sums(points[indices]) / len(indices)
    return (sums(points) - sums(points[outside])) / len(indices)
