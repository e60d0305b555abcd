"""The time-track view: one row per character along reference time (Figure 2 of the paper).

Character ``c`` is drawn at ``y = scene.track_rows[c]``, row 0 at the top, as a
horizontal line from its first to its last frame time with a small vertical tick at
every frame time.  Everything that scales with the scene is one item:

- all tracks: one ``PlotCurveItem`` with ``connect="pairs"`` (two points a track);
- all frame ticks: one ``PlotCurveItem`` of segment pairs, rebuilt only when the
  level of detail changes: frames closer than :data:`style.TICK_MIN_SPACING_PX` are
  thinned to every 2nd, 4th, ... frame, rows thinner than
  :data:`style.TICK_MIN_ROW_PX` get no ticks, and only a window of three times the
  visible range in each direction is built, so a pan inside it costs no rebuild;
- each highlight layer (selection, cage membership): one curve of wide translucent
  bands, one segment per run of consecutive highlighted frames;
- tempo (:mod:`crowdcage_app.ui.tempo_layer`): a taller tick at every second of each
  track's own time, and, when shown, bands coloured by how an edit changed its tempo.

The left axis is the row label area: character names when rows are at least
:data:`style.LABEL_MIN_ROW_PX` tall, row numbers otherwise.  Dragging a label (or
Ctrl-dragging a track in the plot) to another row emits ``rows_reordered`` with the
new top-to-bottom order; the view never changes the scene itself.  The time cursor
is a movable ``InfiniteLine``; dragging it, or clicking / dragging in the time axis,
emits ``time_changed``.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from ..scene.model import Scene
from . import style
from .tempo_layer import TempoLayer

_LEFT = QtCore.Qt.MouseButton.LeftButton
TICK_HALF_HEIGHT = 0.22      # rows
WINDOW_MARGIN = 1.0          # tick window: visible range grown by this fraction each side
AUTOSCROLL_PX = 24           # row drag near the top/bottom edge scrolls the view


class RowAxis(pg.AxisItem):
    """Left axis: character names (zoomed in) or row numbers; the drag handle for rows."""

    def __init__(self, view: "TrackView") -> None:
        super().__init__("left")
        self._view = view
        self.enableAutoSIPrefix(False)
        self.setStyle(tickLength=0)
        self.setTextPen(style.axis_text_pen())
        self.setCursor(QtCore.Qt.CursorShape.SizeVerCursor)   # labels are drag handles
        self.setToolTip("Drag a name to move its row")

    def tickValues(self, minVal, maxVal, size):  # noqa: N802, N803 (pyqtgraph API)
        n = self._view.n_rows
        if n == 0 or size <= 0:
            return []
        lo, hi = min(minVal, maxVal), max(minVal, maxVal)
        pitch = size / max(hi - lo, 1e-9)
        step = 1
        if pitch < style.LABEL_MIN_ROW_PX:
            for s in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000):
                step = s
                if s * pitch >= 18:
                    break
        first = max(0, int(np.ceil(lo / step)) * step)
        last = min(n - 1, int(np.floor(hi)))
        if last < first:
            return []
        return [(float(step), [float(v) for v in range(first, last + 1, step)])]

    def tickStrings(self, values, scale, spacing):  # noqa: N802
        if spacing == 1.0:
            return [self._view.label_of_row(int(round(v))) for v in values]
        return [str(int(round(v))) for v in values]

    def mouseDragEvent(self, event):  # noqa: N802
        lv = self.linkedView()
        if lv is None or lv.sceneBoundingRect().contains(event.buttonDownScenePos()):
            event.ignore()
            return
        if event.button() == _LEFT:
            self._view._row_drag_event(event)
        else:
            super().mouseDragEvent(event)

    def mouseClickEvent(self, event):  # noqa: N802
        lv = self.linkedView()
        if (event.button() == _LEFT and lv is not None
                and not lv.sceneBoundingRect().contains(event.scenePos())):
            c = self._view.character_at(lv.mapSceneToView(event.scenePos()).y())
            if c is not None:
                event.accept()
                self._view.character_clicked.emit(c)
            return
        super().mouseClickEvent(event)


class TimeAxis(pg.AxisItem):
    """Bottom axis (seconds); a click or drag in it moves the time cursor (scrubbing)."""

    def __init__(self, view: "TrackView") -> None:
        super().__init__("bottom")
        self._view = view
        self.enableAutoSIPrefix(False)
        self.setTextPen(style.axis_text_pen())

    def _in_view(self, scene_pos) -> bool:
        lv = self.linkedView()
        return lv is None or lv.sceneBoundingRect().contains(scene_pos)

    def mouseDragEvent(self, event):  # noqa: N802
        if event.button() != _LEFT or self._in_view(event.buttonDownScenePos()):
            return super().mouseDragEvent(event)
        event.accept()
        self._view._scrub(self.linkedView().mapSceneToView(event.scenePos()).x())

    def mouseClickEvent(self, event):  # noqa: N802
        if event.button() != _LEFT or self._in_view(event.scenePos()):
            return super().mouseClickEvent(event)
        event.accept()
        self._view._scrub(self.linkedView().mapSceneToView(event.scenePos()).x())


class TrackViewBox(pg.ViewBox):
    """ViewBox that turns a modifier + left drag into a row drag (plain drags pan)."""

    def __init__(self) -> None:
        super().__init__()
        self.track_view: "TrackView | None" = None

    def mouseDragEvent(self, ev, axis=None):  # noqa: N802
        tv = self.track_view
        if (tv is not None and axis is None and ev.button() == _LEFT
                and (tv._drag_row is not None
                     or (ev.isStart() and ev.modifiers() & tv.row_drag_modifier))):
            tv._row_drag_event(ev)
            return
        super().mouseDragEvent(ev, axis)


class TrackView(pg.PlotWidget):
    """Time tracks of all characters, a time cursor, highlights and row drag-and-drop.

    Signals
    -------
    time_changed(float)
        The user moved the time cursor (drag, or click / drag in the time axis); not
        emitted by :meth:`set_time`.
    rows_reordered(list)
        Character indices from the top row to the bottom row after a row drag, a
        permutation of ``0..N-1``.  The scene is not changed: apply it as a command
        (``track_rows[order[r]] = r``) and call :meth:`refresh_rows`.
    character_clicked(int)
        A left click on a row label.
    """

    time_changed = QtCore.Signal(float)
    rows_reordered = QtCore.Signal(list)
    character_clicked = QtCore.Signal(int)

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        self._drag_row: int | None = None
        self.row_axis = RowAxis(self)
        self.time_axis = TimeAxis(self)
        vb = TrackViewBox()
        super().__init__(parent, background=style.BACKGROUND, viewBox=vb,
                         axisItems={"left": self.row_axis, "bottom": self.time_axis})
        vb.track_view = self
        vb.invertY(True)
        self.viewbox = vb
        self.row_drag_modifier = QtCore.Qt.KeyboardModifier.ControlModifier
        self.showGrid(x=True, y=False, alpha=0.12)
        self.setLabel("bottom", "reference time", units="s")
        self.getPlotItem().hideButtons()
        self.setMenuEnabled(False)

        self.tracks = pg.PlotCurveItem(pen=style.track_pen(), connect="pairs",
                                       antialias=False, skipFiniteCheck=True)
        self.ticks = pg.PlotCurveItem(pen=style.tick_pen(), connect="pairs",
                                      antialias=False, skipFiniteCheck=True)
        self.tracks.setZValue(0)
        self.ticks.setZValue(1)
        self.addItem(self.tracks)
        self.addItem(self.ticks, ignoreBounds=True)
        self.tempo = TempoLayer(self)
        self.cursor = pg.InfiniteLine(pos=0.0, angle=90, movable=True, pen=style.cursor_pen(),
                                      hoverPen=style.cursor_hover_pen(),
                                      label="{value:.2f} s",
                                      labelOpts={"position": 0.03, "color": style.CURSOR_RGB,
                                                 "fill": pg.mkBrush(255, 255, 255, 220),
                                                 "anchors": [(0, 0), (0, 0)]})
        self.cursor.setZValue(20)
        self.addItem(self.cursor, ignoreBounds=True)
        self._drop_band = pg.LinearRegionItem(orientation="horizontal", movable=False,
                                              brush=style.drop_brush(), pen=style.drop_pen())
        self._source_band = pg.LinearRegionItem(orientation="horizontal", movable=False,
                                                brush=style.drag_source_brush(),
                                                pen=pg.mkPen(None))
        for band in (self._drop_band, self._source_band):
            band.setZValue(15)
            band.hide()
            self.addItem(band, ignoreBounds=True)
        self.scene_data: Scene | None = None
        self._setting_time = False
        self._drag_target: int | None = None
        self._drag_scene_pos: QtCore.QPointF | None = None
        self._highlights: dict[str, tuple[np.ndarray, object, pg.PlotCurveItem]] = {}
        self._clear_cache()
        self._tick_key: tuple | None = None
        self._track_tier = -1
        self._band_width = 0.0
        self.cursor.sigPositionChanged.connect(self._cursor_moved)
        vb.sigRangeChanged.connect(self._update_lod)
        vb.sigResized.connect(self._update_lod)
        self._autoscroll = QtCore.QTimer(self)
        self._autoscroll.setInterval(40)
        self._autoscroll.timeout.connect(self._autoscroll_step)

    # -- scene ----------------------------------------------------------------------------------
    def _clear_cache(self) -> None:
        self._char = np.zeros(0, dtype=np.int64)
        self._frame = np.zeros(0, dtype=np.int64)
        self._rows = np.zeros(0, dtype=np.int64)
        self._order = np.zeros(0, dtype=np.int64)
        self._dt = 1.0
        self._t0 = self._t1 = 0.0

    @property
    def n_rows(self) -> int:
        return len(self._rows)

    def set_scene(self, scene: Scene, fit: bool = True) -> None:
        """Show ``scene`` (the view keeps a reference), frame all tracks (if ``fit``)."""
        self.scene_data = scene
        self.refresh(fit=fit)

    def refresh(self, fit: bool = False) -> None:
        """Rebuild from the scene after its times (or anything else) changed."""
        scene = self.scene_data
        if scene is None:
            return
        # A view framing every track keeps framing them when an edit moves their ends
        # (a time warp ends walkers later, its undo earlier); one zoomed in stays.
        shown, before = self.viewbox.viewRange()[0], (self._t0, self._t1)
        framed = shown[0] <= self._t0 and shown[1] >= self._t1
        self._char = scene.point_character()
        n_points = scene.n_points
        self._frame = np.arange(n_points, dtype=np.int64) - scene.offsets[:-1][self._char]
        self._t0 = float(scene.times.min()) if n_points else 0.0
        self._t1 = float(scene.times.max()) if n_points else 0.0
        steps = np.diff(scene.times)
        inside = np.ones(max(n_points - 1, 0), dtype=bool)
        inside[scene.offsets[1:-1] - 1] = False
        steps = steps[inside & (steps > 0)] if len(steps) else steps
        self._dt = float(np.median(steps)) if len(steps) else 1.0
        n = scene.n_characters
        self.row_axis.setWidth(self._label_width(scene.names))
        self.cursor.setBounds((self._t0, self._t1))
        span = max(self._t1 - self._t0, 1e-3)
        self.setLimits(xMin=self._t0 - 0.25 * span, xMax=self._t1 + 0.25 * span,
                       yMin=-3.0, yMax=n + 2.0, minXRange=2 * self._dt, minYRange=2.0)
        self.refresh_rows()
        if fit:
            self.fit()
        elif framed and (self._t0, self._t1) != before:
            self.fit_time()

    def refresh_rows(self) -> None:
        """Redraw after ``scene.track_rows`` changed (a re-sort or a row drag)."""
        scene = self.scene_data
        if scene is None:
            return
        self._rows = np.asarray(scene.track_rows, dtype=np.int64).copy()
        self._order = np.argsort(self._rows, kind="stable")
        n = scene.n_characters
        if n:
            first = scene.times[scene.offsets[:-1]]
            last = scene.times[np.maximum(scene.offsets[1:] - 1, scene.offsets[:-1])]
            x = np.column_stack([first, last]).reshape(-1)
            y = np.repeat(self._rows.astype(np.float64), 2)
            self.tracks.setData(x, y, connect="pairs")
        else:
            self.tracks.setData([], [])
        for layer, (indices, color, _) in list(self._highlights.items()):
            self.set_highlight(indices, layer, color)
        self.tempo.refresh(scene, self._rows)
        self._tick_key = None
        self._update_lod()
        self.row_axis.picture = None
        self.row_axis.update()

    def fit(self) -> None:
        """Frame every track (the F key)."""
        self.setRange(xRange=self._time_range(), yRange=(-0.5, max(self.n_rows, 1) - 0.5),
                      padding=0.02)

    def fit_time(self) -> None:
        """Frame every track's times, keeping the rows shown."""
        self.setXRange(*self._time_range(), padding=0.02)

    def _time_range(self) -> tuple[float, float]:
        return self._t0, self._t1 if self._t1 > self._t0 else self._t0 + 1.0

    # -- time -------------------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Move the cursor to ``t`` without emitting ``time_changed``."""
        self._setting_time = True
        try:
            self.cursor.setValue(float(t))
        finally:
            self._setting_time = False

    @property
    def time(self) -> float:
        return float(self.cursor.value())

    def _cursor_moved(self) -> None:
        if not self._setting_time:
            self.time_changed.emit(float(self.cursor.value()))

    def _scrub(self, t: float) -> None:
        self.cursor.setValue(min(max(float(t), self._t0), self._t1))  # emits via _cursor_moved

    # -- rows -------------------------------------------------------------------------------------
    def row_at(self, y: float) -> int | None:
        """The row shown at data ``y`` (rows are centred on integers), None outside."""
        r = int(np.floor(y + 0.5))
        return r if 0 <= r < self.n_rows else None

    def character_at(self, y: float) -> int | None:
        """The character drawn in the row at data ``y``, None outside the rows."""
        r = self.row_at(y)
        return None if r is None else int(self._order[r])

    def character_at_row(self, row: int) -> int:
        return int(self._order[row])

    def row_order(self) -> list[int]:
        """Character indices from the top row to the bottom row."""
        return [int(c) for c in self._order]

    def label_of_row(self, row: int) -> str:
        if self.scene_data is None or not 0 <= row < self.n_rows:
            return ""
        return self.scene_data.names[int(self._order[row])]

    def track_points(self) -> np.ndarray:
        """``(P, 2)`` float64 ``(time, row)`` of every path point (temporal cage space)."""
        if self.scene_data is None:
            return np.zeros((0, 2))
        return np.column_stack([self.scene_data.times, self._rows[self._char].astype(np.float64)])

    def _label_width(self, names: list[str]) -> int:
        metrics = QtGui.QFontMetrics(self.row_axis.style.get("tickFont") or self.font())
        widest = max((metrics.horizontalAdvance(s) for s in names[:2000]), default=20)
        return int(min(max(widest + 14, 40), 160))

    def _row_drag_event(self, ev) -> None:
        """pyqtgraph drag events on the label axis or Ctrl-drags in the plot move a row."""
        vb = self.viewbox
        if ev.isStart():
            row = self.row_at(vb.mapSceneToView(ev.buttonDownScenePos()).y())
            if row is None:
                ev.ignore()
                return
            self._drag_row = row
            self._source_band.setRegion((row - 0.5, row + 0.5))
            self._source_band.show()
        elif self._drag_row is None:
            ev.ignore()
            return
        ev.accept()
        self._drag_scene_pos = QtCore.QPointF(ev.scenePos())
        self._update_drop_target()
        if ev.isFinish():
            source, target = self._drag_row, self._drag_target
            self._end_row_drag()
            if target is not None and target != source:
                order = [c for i, c in enumerate(self.row_order()) if i != source]
                order.insert(target, int(self._order[source]))
                self.rows_reordered.emit(order)
        else:
            near = self._edge_direction()
            if near and not self._autoscroll.isActive():
                self._autoscroll.start()

    def _update_drop_target(self) -> None:
        y = self.viewbox.mapSceneToView(self._drag_scene_pos).y()
        target = int(np.clip(np.floor(y + 0.5), 0, max(self.n_rows - 1, 0)))
        self._drag_target = target
        self._drop_band.setRegion((target - 0.5, target + 0.5))
        self._drop_band.setVisible(target != self._drag_row)

    def _edge_direction(self) -> int:
        if self._drag_scene_pos is None:
            return 0
        rect = self.viewbox.sceneBoundingRect()
        y = self._drag_scene_pos.y()
        if y < rect.top() + AUTOSCROLL_PX:
            return -1
        if y > rect.bottom() - AUTOSCROLL_PX:
            return 1
        return 0

    def _autoscroll_step(self) -> None:
        direction = self._edge_direction()
        if self._drag_row is None or direction == 0:
            self._autoscroll.stop()
            return
        (y0, y1) = self.viewbox.viewRange()[1]
        step = direction * max(1.0, 0.05 * (y1 - y0))
        step = min(step, self.n_rows - 0.5 - y1) if step > 0 else max(step, -0.5 - y0)
        if step:
            self.viewbox.translateBy(y=step)
        self._update_drop_target()

    def _end_row_drag(self) -> None:
        self._drag_row = None
        self._drag_target = None
        self._drag_scene_pos = None
        self._autoscroll.stop()
        self._source_band.hide()
        self._drop_band.hide()

    # -- highlights -------------------------------------------------------------------------------
    def set_highlight(self, indices, layer: str = "selection", color=None) -> None:
        """Highlight path points ``indices`` (rows of ``scene.points``) in layer ``layer``.

        Each layer is drawn as bands under the tracks over every run of consecutive
        highlighted frames; ``color`` is an RGB tuple or QColor (default: the selection
        colour).  Empty ``indices`` clears the layer.
        """
        idx = np.unique(np.asarray(indices, dtype=np.int64).reshape(-1))
        if color is None:
            color = style.SELECTION_RGB
        if layer in self._highlights:
            curve = self._highlights[layer][2]
        else:
            curve = pg.PlotCurveItem(connect="pairs", antialias=False, skipFiniteCheck=True)
            curve.setZValue(0.5 - 0.01 * len(self._highlights))   # over tracks, under ticks
            self.addItem(curve, ignoreBounds=True)
        self._highlights[layer] = (idx, color, curve)
        scene = self.scene_data
        if scene is None or len(idx) == 0:
            curve.setData([], [])
        else:
            if idx[0] < 0 or idx[-1] >= scene.n_points:
                raise ValueError(f"indices: out of range 0..{scene.n_points - 1}")
            char = self._char[idx]
            brk = (np.diff(idx) != 1) | (np.diff(char) != 0)
            starts = idx[np.r_[True, brk]]
            ends = idx[np.r_[brk, True]]
            x0, x1 = scene.times[starts].copy(), scene.times[ends].copy()
            single = x1 <= x0
            x0[single] -= 0.5 * self._dt
            x1[single] += 0.5 * self._dt
            y = np.repeat(self._rows[self._char[starts]].astype(np.float64), 2)
            curve.setData(np.column_stack([x0, x1]).reshape(-1), y, connect="pairs")
        self._style_highlights(force=True)

    def clear_highlight(self, layer: str | None = None) -> None:
        """Remove one highlight layer, or all of them."""
        for name in [layer] if layer is not None else list(self._highlights):
            entry = self._highlights.pop(name, None)
            if entry is not None:
                self.removeItem(entry[2])

    def highlighted(self, layer: str = "selection") -> np.ndarray:
        entry = self._highlights.get(layer)
        return entry[0].copy() if entry else np.zeros(0, dtype=np.int64)

    def _row_pitch(self) -> float:
        (y0, y1) = self.viewbox.viewRange()[1]
        h = self.viewbox.height()
        return h / max(y1 - y0, 1e-9)

    def _style_highlights(self, force: bool = False) -> None:
        width = float(np.round(np.clip(0.6 * self._row_pitch(), 2.0, 16.0)))
        if width == self._band_width and not force:
            return
        self._band_width = width
        for _, color, curve in self._highlights.values():
            curve.setPen(style.highlight_band_pen(color, width))

    # -- level of detail ----------------------------------------------------------------------
    def _update_lod(self, *args) -> None:
        scene = self.scene_data
        if scene is None or scene.n_points == 0 or len(self._rows) != scene.n_characters:
            self.ticks.setData([], [])
            self._tick_key = None
            return
        (x0, x1), (y0, y1) = self.viewbox.viewRange()
        w, h = max(self.viewbox.width(), 1.0), max(self.viewbox.height(), 1.0)
        px_per_s = w / max(x1 - x0, 1e-12)
        pitch = h / max(y1 - y0, 1e-12)
        self._style_highlights()
        self.tempo.update_lod(px_per_s, pitch, pitch >= style.TICK_MIN_ROW_PX)
        tier = 0 if pitch < 3 else 1 if pitch < 10 else 2
        if tier != self._track_tier:
            self._track_tier = tier
            self.tracks.setPen(style.track_pen(pitch))
        if pitch < style.TICK_MIN_ROW_PX:
            key: tuple = ("off",)
            if self._tick_key != key:
                self._tick_key = key
                self.ticks.setData([], [])
            return
        stride = 1
        while stride * self._dt * px_per_s < style.TICK_MIN_SPACING_PX and stride < 1 << 30:
            stride *= 2
        key = self._tick_key
        if (key is not None and key[0] == "on" and key[1] == stride
                and key[2] <= x0 and x1 <= key[3] and key[4] <= y0 and y1 <= key[5]):
            return
        mx, my = WINDOW_MARGIN * (x1 - x0), WINDOW_MARGIN * (y1 - y0)
        wx0, wx1, wy0, wy1 = x0 - mx, x1 + mx, y0 - my, y1 + my
        self._tick_key = ("on", stride, wx0, wx1, wy0, wy1)
        t = scene.times
        rows = self._rows[self._char]
        keep = (t >= wx0) & (t <= wx1) & (rows >= wy0 - 1) & (rows <= wy1 + 1)
        if stride > 1:
            keep &= (self._frame % stride) == 0
        tt = t[keep]
        rr = rows[keep].astype(np.float64)
        x = np.repeat(tt, 2)
        y = np.column_stack([rr - TICK_HALF_HEIGHT, rr + TICK_HALF_HEIGHT]).reshape(-1)
        self.ticks.setData(x, y, connect="pairs")

    @property
    def tick_count(self) -> int:
        """Frame ticks currently built (after thinning and windowing)."""
        x = self.ticks.getData()[0]
        return 0 if x is None else len(x) // 2
