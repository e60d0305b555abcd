"""A cage drawn on a pyqtgraph plot, with draggable handles (section 4 of the paper).

:class:`CageItem` is one ``GraphicsObject`` added to a plot (``plot.addItem(item)``);
its children draw, back to front: the translucent fill, the mesh wireframe (one
curve, ``connect="pairs"``), the boundary polyline, over-stretched edges in red, the
boundary-vertex handles (one ``ScatterPlotItem``) and the interior point handles.

Mouse handling follows pyqtgraph's ROI style.  The item itself never moves the cage:
it reports what the user does and the GUI answers with :meth:`CageItem.set_deformed`
(the solver's preview) while the drag goes on.

- ``drag_started(handle)`` once the pointer has moved a few pixels with the left
  button held on a handle, ``drag_moved(handle, (x, y))`` on every further mouse move
  and ``drag_finished(handle, (x, y))`` on release.  Positions are data coordinates
  of where the handle should go: the pointer plus the offset between the handle and
  the press point, so a handle does not jump to the pointer.  A temporal cage (or
  ``horizontal_only=True``) keeps y at the handle's value: time tracks are only
  dragged along time.
- ``drag_cancelled(handle)`` when Esc is pressed during a drag (nothing else follows).
- ``handle_clicked(handle)`` on a press and release without movement (the Pin tool).

``handle`` is a :class:`Handle` ``(kind, index)``: ``("vertex", i)`` for boundary
vertex ``i`` of the cage (``0 <= i < m``) or ``("interior", j)`` for interior point
handle ``j`` (see :meth:`CageItem.set_interior_handles`).  A handle is grabbable within
:data:`style.HIT_RADIUS_PX` pixels of its centre at any zoom; presses farther away
fall through to the view (which pans) or to other items.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage
from . import style

VERTEX = "vertex"
INTERIOR = "interior"
_LEFT = QtCore.Qt.MouseButton.LeftButton


class Handle(NamedTuple):
    """Identifies a handle: ``kind`` is ``"vertex"`` or ``"interior"``."""

    kind: str
    index: int


def polygon_edges(m: int) -> np.ndarray:
    """Edges ``(i, i + 1 mod m)`` of the boundary polygon (the snapback's default edges)."""
    i = np.arange(m, dtype=np.int64)
    return np.stack([i, (i + 1) % m], axis=1)


def mesh_edges(triangles: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(e, 2)`` int64 of a triangle mesh, each ``(lo, hi)``."""
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0) if len(e) else np.zeros((0, 2), dtype=np.int64)


def _pairs(points: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y of segments ``points[edges]`` laid out for ``connect="pairs"``."""
    seg = points[edges.reshape(-1)]
    return seg[:, 0], seg[:, 1]


class CageItem(pg.GraphicsObject):
    """Draws one cage with its handles and reports handle clicks and drags.

    Parameters
    ----------
    cage : Cage, optional
    color_index : int
        Which cage colour (:func:`style.cage_color`) to use.
    vertices : (n, 2) float64, optional
        Deformed positions to draw instead of ``cage.vertices``.
    """

    drag_started = QtCore.Signal(object)             # Handle
    drag_moved = QtCore.Signal(object, object)       # Handle, (x, y) floats
    drag_finished = QtCore.Signal(object, object)    # Handle, (x, y) floats
    drag_cancelled = QtCore.Signal(object)           # Handle
    handle_clicked = QtCore.Signal(object)           # Handle

    def __init__(self, cage: Cage | None = None, color_index: int = 0,
                 vertices: np.ndarray | None = None, parent: QtWidgets.QGraphicsItem | None = None
                 ) -> None:
        super().__init__(parent)
        self.setFlag(self.GraphicsItemFlag.ItemIsFocusable, True)   # for Esc during a drag
        self.setZValue(10)
        self.color_index = color_index
        self.selected = False
        self.interactive = True
        self.show_mesh = True         # the wireframe is drawn for a selected cage only
        self.horizontal_only = False
        self.cage: Cage | None = None
        self._pos = np.zeros((0, 2))              # drawn mesh vertices (n, 2)
        self._m = 0
        self._wire_edges = np.zeros((0, 2), dtype=np.int64)
        self._interior_mvc: np.ndarray | None = None
        self._pinned = np.zeros(0, dtype=bool)
        self._interior = np.zeros((0, 2))
        self._interior_pinned = np.zeros(0, dtype=bool)
        self._ratio_edges: np.ndarray | None = None
        self._problem = np.zeros(0, dtype=bool)
        self._hover: Handle | None = None
        self._drag: Handle | None = None
        self._drag_offset = (0.0, 0.0)
        self._drag_y = 0.0
        self._drag_cancelled = False
        self._moving = False          # drawn as a frame of a drag (see set_deformed)
        self._bounds: tuple[float, float, float, float] | None = None

        self.fill = QtWidgets.QGraphicsPathItem(self)
        self.fill.setPen(QtGui.QPen(QtCore.Qt.PenStyle.NoPen))
        self.wire = pg.PlotCurveItem(connect="pairs", antialias=False, skipFiniteCheck=True)
        self.boundary = pg.PlotCurveItem(antialias=True, skipFiniteCheck=True)
        self.problems = pg.PlotCurveItem(connect="pairs", pen=style.problem_pen(),
                                         antialias=True, skipFiniteCheck=True)
        self.handles = pg.ScatterPlotItem(pxMode=True, antialias=True)
        self.interior_handles = pg.ScatterPlotItem(pxMode=True, antialias=True)
        # Children sit below this item in pyqtgraph's event order (it sorts by summed z),
        # so this item sees clicks and drags first and the scatter's own click handling
        # never steals them.  Their relative z is the drawing order.
        for z, child in enumerate([self.fill, self.wire, self.boundary, self.problems,
                                   self.handles, self.interior_handles]):
            if child is not self.fill:
                child.setParentItem(self)
            child.setZValue(z - 10)
            child.setAcceptedMouseButtons(QtCore.Qt.MouseButton.NoButton)
            child.setAcceptHoverEvents(False)
        self._apply_style()
        if cage is not None:
            self.set_cage(cage, vertices)

    # -- data ---------------------------------------------------------------------------------
    def set_cage(self, cage: Cage | None, vertices: np.ndarray | None = None) -> None:
        """Show ``cage`` (rest shape, or ``vertices (n, 2)`` if given); None clears.

        Pins, interior handles and edge ratios are reset.  ``horizontal_only`` becomes
        True for a temporal cage.
        """
        old, self.cage = self.cage, cage
        # A drag or its undo swaps in a cage that shares the rest mesh's arrays: its
        # wireframe edges and interior coordinates stay (a few ms for a big cage).
        same_mesh = (old is not None and cage is not None and cage.vertices is old.vertices
                     and cage.triangles is old.triangles)
        if not same_mesh:
            self._interior_mvc = None
        self._moving = False
        self._drag = None
        self._hover = None
        if cage is None:
            self._m = 0
            self._pos = np.zeros((0, 2))
            self._wire_edges = np.zeros((0, 2), dtype=np.int64)
        else:
            self._m = len(cage.boundary)
            if not same_mesh:
                self._wire_edges = mesh_edges(cage.triangles)
            self.horizontal_only = cage.space == "temporal"
            rest = np.asarray(cage.vertices, dtype=np.float64).reshape(-1, 2)
            self._pos = rest.copy()
        self._pinned = np.zeros(self._m, dtype=bool)
        self._interior = np.zeros((0, 2))
        self._interior_pinned = np.zeros(0, dtype=bool)
        self._ratio_edges = None
        self._problem = np.zeros(0, dtype=bool)
        if cage is not None and vertices is not None:
            self.set_deformed(vertices)
        else:
            self._redraw()

    def set_deformed(self, vertices: np.ndarray, interior: np.ndarray | None = None,
                     moving: bool = False) -> None:
        """Draw the cage at ``vertices``: ``(n, 2)`` mesh vertices, or ``(m, 2)`` boundary only.

        The fast path during a drag: only positions change.  With only the boundary,
        interior mesh vertices follow by mean value coordinates of their rest positions.
        ``interior`` (h, 2) optionally moves the interior point handles too.  A
        ``moving`` frame (of a drag) draws the boundary without antialiasing: around a
        crowd-sized cage, the antialiased 2.5 px stroke costs about 3 ms a repaint.
        """
        if self.cage is None:
            return
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
        n = len(self.cage.vertices)
        if len(v) == n:
            self._pos = v.copy()
        elif len(v) == self._m:
            if n > self._m:
                if self._interior_mvc is None:
                    self._interior_mvc = mean_value_coordinates(
                        np.asarray(self.cage.vertices, dtype=np.float64)[self._m:],
                        np.asarray(self.cage.vertices, dtype=np.float64)[:self._m])
                self._pos = np.vstack([v, self._interior_mvc @ v])
            else:
                self._pos = v.copy()
        else:
            raise ValueError(f"vertices: expected ({n}, 2) or ({self._m}, 2), got {v.shape}")
        if interior is not None:
            interior = np.asarray(interior, dtype=np.float64).reshape(-1, 2)
            if len(interior) != len(self._interior):
                raise ValueError(f"interior: expected ({len(self._interior)}, 2), got {interior.shape}")
            self._interior = interior.copy()
        self._moving = moving
        self._redraw()

    def set_pinned(self, indices) -> None:
        """Mark boundary vertices ``indices`` (ints < m) as pinned."""
        mask = np.zeros(self._m, dtype=bool)
        idx = np.asarray(list(indices) if not isinstance(indices, np.ndarray) else indices,
                         dtype=np.int64).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= self._m):
            raise ValueError(f"pinned: vertex index out of range 0..{self._m - 1}")
        mask[idx] = True
        self._pinned = mask
        self._redraw_handles()

    def set_interior_handles(self, points: np.ndarray, pinned=None) -> None:
        """User-added handles inside the cage: ``points (h, 2)``; ``pinned`` indices or mask."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        mask = np.zeros(len(pts), dtype=bool)
        if pinned is not None:
            p = np.asarray(pinned)
            if p.dtype == bool:
                mask[:] = p.reshape(-1)
            else:
                mask[p.astype(np.int64).reshape(-1)] = True
        self._interior = pts.copy()
        self._interior_pinned = mask
        if self._hover is not None and self._hover.kind == INTERIOR and self._hover.index >= len(pts):
            self._hover = None
        self._redraw_handles()
        self._update_bounds()

    def set_edge_ratios(self, ratios: np.ndarray | None, lo: float = 0.5, hi: float = 2.0,
                        edges: np.ndarray | None = None) -> None:
        """Colour edges whose length ratio is outside ``[lo, hi]`` red; None clears.

        ``edges (e, 2)`` index the mesh vertices; by default the ``m`` boundary polygon
        edges ``(i, i + 1 mod m)``, the snapback's edges (``solve.snapback.polygon_edges``).
        """
        if ratios is None:
            self._ratio_edges = None
            self._problem = np.zeros(0, dtype=bool)
        else:
            r = np.asarray(ratios, dtype=np.float64).reshape(-1)
            e = polygon_edges(self._m) if edges is None else np.asarray(edges, dtype=np.int64).reshape(-1, 2)
            if len(r) != len(e):
                raise ValueError(f"ratios: expected {len(e)} values (one per edge), got {len(r)}")
            self._ratio_edges = e
            self._problem = ~((r >= lo) & (r <= hi))     # NaN counts as a problem
        self._redraw_problems()

    def set_selected(self, selected: bool) -> None:
        """Selected cages draw bolder, with full-size handles and the mesh."""
        if bool(selected) != self.selected:
            self.selected = bool(selected)
            self._apply_style()
            self._redraw()

    def set_color_index(self, index: int) -> None:
        if int(index) != self.color_index:
            self.color_index = int(index)
            self._apply_style()
            self._redraw()

    def set_interactive(self, interactive: bool) -> None:
        """A non-interactive cage ignores the mouse (clicks and drags fall through)."""
        self.interactive = bool(interactive)
        if not interactive:
            self._set_hover(None)

    # -- queries -------------------------------------------------------------------------------
    @property
    def vertices(self) -> np.ndarray:
        """Drawn mesh vertex positions ``(n, 2)`` (a copy)."""
        return self._pos.copy()

    @property
    def interior_points(self) -> np.ndarray:
        return self._interior.copy()

    @property
    def pinned_interior(self) -> np.ndarray:
        """Indices of the pinned interior point handles."""
        return np.flatnonzero(self._interior_pinned)

    @property
    def pinned(self) -> np.ndarray:
        """Indices of the pinned boundary vertices."""
        return np.flatnonzero(self._pinned)

    @property
    def problem_edges(self) -> np.ndarray:
        """Indices (into the ratio edges) of the edges drawn red."""
        return np.flatnonzero(self._problem)

    @property
    def dragging(self) -> Handle | None:
        return self._drag

    def handle_position(self, handle: Handle) -> tuple[float, float]:
        """Drawn position of ``handle`` in data coordinates."""
        p = self._pos[handle.index] if handle.kind == VERTEX else self._interior[handle.index]
        return (float(p[0]), float(p[1]))

    def handle_at(self, pos: QtCore.QPointF) -> Handle | None:
        """The handle within :data:`style.HIT_RADIUS_PX` pixels of ``pos`` (item coordinates)."""
        tr = self.deviceTransform_()
        if tr is None or (self._m == 0 and len(self._interior) == 0):
            return None
        pts = np.vstack([self._pos[:self._m], self._interior])
        a = np.array([[tr.m11(), tr.m12()], [tr.m21(), tr.m22()]])
        d = np.array([tr.dx(), tr.dy()])
        dev = pts @ a + d
        q = np.array([pos.x(), pos.y()]) @ a + d
        dist = np.hypot(dev[:, 0] - q[0], dev[:, 1] - q[1])
        k = int(np.argmin(dist))
        if dist[k] > style.HIT_RADIUS_PX:
            return None
        return Handle(VERTEX, k) if k < self._m else Handle(INTERIOR, k - self._m)

    # -- drawing -------------------------------------------------------------------------------
    def _apply_style(self) -> None:
        c, sel = self.color_index, self.selected
        self.fill.setBrush(style.cage_fill_brush(c, sel))
        self.wire.setPen(style.cage_wire_pen(c, sel))
        self.boundary.setPen(style.cage_boundary_pen(c, sel))

    def _redraw(self) -> None:
        m, pos = self._m, self._pos
        if m == 0:
            self.fill.setPath(QtGui.QPainterPath())
            for curve in (self.wire, self.boundary, self.problems):
                curve.setData([], [])
        else:
            ring = pos[np.r_[np.arange(m), 0]]
            path = QtGui.QPainterPath()
            path.addPolygon(QtGui.QPolygonF([QtCore.QPointF(x, y) for x, y in ring]))
            self.fill.setPath(path)
            self.boundary.setData(ring[:, 0], ring[:, 1], antialias=not self._moving)
            show = self.show_mesh and self.selected
            wire = self._wire_edges if show else np.zeros((0, 2), dtype=np.int64)
            self.wire.setData(*_pairs(pos, wire), connect="pairs")
            self._redraw_problems()
        self._redraw_handles()
        self._update_bounds()

    def _redraw_problems(self) -> None:
        if self._ratio_edges is None or not self._problem.any() or self._m == 0:
            self.problems.setData([], [])
            return
        self.problems.setData(*_pairs(self._pos, self._ratio_edges[self._problem]), connect="pairs")

    def _redraw_handles(self) -> None:
        c = self.color_index
        m = self._m
        base = style.HANDLE_SIZE if self.selected else style.HANDLE_SIZE_SMALL
        hover = self._hover
        size = np.where(self._pinned, style.PINNED_SIZE, base).astype(float)
        symbols = np.where(self._pinned, "s", "o").tolist()
        normal_pen, normal_brush = style.handle_pen(c), style.handle_brush()
        pin_pen, pin_brush = style.pinned_pen(), style.pinned_brush()
        pens = [pin_pen if p else normal_pen for p in self._pinned]
        brushes = [pin_brush if p else normal_brush for p in self._pinned]
        if hover is not None and hover.kind == VERTEX and hover.index < m:
            size[hover.index] = max(size[hover.index], style.HANDLE_HOVER_SIZE)
            if not self._pinned[hover.index]:
                brushes[hover.index] = style.handle_hover_brush(c)
        if m:
            self.handles.setData(pos=self._pos[:m], size=size, symbol=symbols, pen=pens, brush=brushes)
        else:
            self.handles.setData([], [])
        h = len(self._interior)
        if h:
            isize = np.full(h, float(style.INTERIOR_SIZE))
            ibrush = [pin_brush if p else normal_brush for p in self._interior_pinned]
            ipen = [pin_pen if p else style.interior_pen(c) for p in self._interior_pinned]
            isym = ["s" if p else "d" for p in self._interior_pinned]
            if hover is not None and hover.kind == INTERIOR and hover.index < h:
                isize[hover.index] = style.HANDLE_HOVER_SIZE + 3
                if not self._interior_pinned[hover.index]:
                    ibrush[hover.index] = style.handle_hover_brush(c)
            self.interior_handles.setData(pos=self._interior, size=isize, symbol=isym,
                                          pen=ipen, brush=ibrush)
        else:
            self.interior_handles.setData([], [])

    def _update_bounds(self) -> None:
        pts = np.vstack([self._pos, self._interior]) if len(self._interior) else self._pos
        self.prepareGeometryChange()
        if len(pts) == 0:
            self._bounds = None
        else:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            self._bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        self.informViewBoundsChanged()

    # pyqtgraph's ViewBox asks these for auto-range.
    def dataBounds(self, ax: int, frac: float = 1.0, orthoRange=None):
        if self._bounds is None:
            return (None, None)
        return (self._bounds[ax], self._bounds[ax + 2])

    def pixelPadding(self) -> float:
        return style.HIT_RADIUS_PX

    def boundingRect(self) -> QtCore.QRectF:
        if self._bounds is None:
            return QtCore.QRectF()
        x0, y0, x1, y1 = self._bounds
        px, py = self.pixelVectors()
        pad_x = pad_y = 0.0
        try:
            if px is not None and py is not None:
                pad = style.HIT_RADIUS_PX + style.HANDLE_HOVER_SIZE
                pad_x, pad_y = pad * px.length(), pad * py.length()
        except OverflowError:
            pass
        return QtCore.QRectF(x0 - pad_x, y0 - pad_y, x1 - x0 + 2 * pad_x, y1 - y0 + 2 * pad_y)

    def viewTransformChanged(self) -> None:
        super().viewTransformChanged()
        self.prepareGeometryChange()     # the pixel padding of the bounds changed

    def paint(self, p: QtGui.QPainter, *args) -> None:
        pass                              # the children draw

    # -- mouse ---------------------------------------------------------------------------------
    def _set_hover(self, handle: Handle | None) -> None:
        if handle == self._hover:
            return
        self._hover = handle
        if handle is None:
            self.unsetCursor()
        else:
            self.setCursor(QtCore.Qt.CursorShape.PointingHandCursor)
        self._redraw_handles()

    def hoverEvent(self, ev) -> None:
        if ev.isExit() or not self.interactive:
            if self._drag is None:
                self._set_hover(None)
            return
        handle = self.handle_at(ev.pos())
        if handle is not None and ev.acceptDrags(_LEFT):
            ev.acceptClicks(_LEFT)
            self._set_hover(handle)
        elif self._drag is None:
            self._set_hover(None)

    def mouseClickEvent(self, ev) -> None:
        if not self.interactive or ev.button() != _LEFT:
            ev.ignore()
            return
        handle = self.handle_at(ev.pos())
        if handle is None:
            ev.ignore()
            return
        ev.accept()
        self.handle_clicked.emit(handle)

    def mouseDragEvent(self, ev) -> None:
        if ev.button() != _LEFT:
            ev.ignore()
            return
        if ev.isStart():
            handle = self.handle_at(ev.buttonDownPos()) if self.interactive else None
            if handle is None:
                ev.ignore()
                return
            ev.accept()
            hx, hy = self.handle_position(handle)
            down = ev.buttonDownPos()
            self._drag = handle
            self._drag_offset = (hx - down.x(), hy - down.y())
            self._drag_y = hy
            self._drag_cancelled = False
            self.setFocus(QtCore.Qt.FocusReason.MouseFocusReason)
            self._set_hover(handle)
            self.drag_started.emit(handle)
            self.drag_moved.emit(handle, self._target(ev.pos()))
            return
        if self._drag is None:
            ev.ignore()
            return
        ev.accept()
        handle = self._drag
        if ev.isFinish():
            self._drag = None
            cancelled, self._drag_cancelled = self._drag_cancelled, False
            if not cancelled:
                self.drag_finished.emit(handle, self._target(ev.pos()))
            return
        if not self._drag_cancelled:
            self.drag_moved.emit(handle, self._target(ev.pos()))

    def _target(self, pos: QtCore.QPointF) -> tuple[float, float]:
        x = float(pos.x() + self._drag_offset[0])
        y = self._drag_y if self.horizontal_only else float(pos.y() + self._drag_offset[1])
        return (x, y)

    def keyPressEvent(self, ev: QtGui.QKeyEvent) -> None:
        if (ev.key() == QtCore.Qt.Key.Key_Escape and self._drag is not None
                and not self._drag_cancelled):
            ev.accept()
            if ev.type() == QtCore.QEvent.Type.KeyPress:
                self._drag_cancelled = True
                self.drag_cancelled.emit(self._drag)
            return
        ev.ignore()
