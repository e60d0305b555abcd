"""The spatial view: paths coloured by cage, characters at the current time, obstacles, links.

Paths are a handful of curves (:mod:`.path_layers`): free points, one curve per cage in
that cage's colour, and the selected characters on top in the selection colour.  When
anything is selected, everything outside the selection is drawn faded.  The view only
draws: it reads the scene it is given and never changes it.  :meth:`refresh` redraws
after an edit without re-framing.  A drag in progress is drawn over the scene
(:meth:`begin_preview`, :meth:`preview_points`); a frame needs new positions only for
the moved rows the view draws (:attr:`SpatialView.preview_rows`), a few percent of a
big cage's points, so the solver thread computes just those.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Collection, Mapping

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from ..scene.model import Scene
from ..scene.sampling import positions_at
from . import style
from .path_layers import PathLayers, lod_stride

OBSTACLE_BRUSH = pg.mkBrush(120, 120, 120, 160)
OBSTACLE_PEN = pg.mkPen((60, 60, 60), width=1)
CHARACTER_BRUSH = style.brush(style.CHARACTER_RGB)
LINK_RGB = (60, 60, 60)
FADE = 0.7   # how far a faded cage colour is blended towards white
PREVIEW_COARSER = 2        # a drag preview draws paths this many times coarser
GLYPH_INTERVAL_S = 0.1     # during a preview, glyphs follow at most this often
GLYPH_WINDOW = 1.5         # a glyph's two frames lie within this many frame intervals of its time


def faded_rgb(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """``rgb`` blended :data:`FADE` of the way to white: context, not focus."""
    return tuple(int(round(c + (255 - c) * FADE)) for c in rgb)


def cage_owner(scene: Scene) -> np.ndarray:
    """``(P,)`` int64: index in ``scene.cages`` of each point's cage, -1 for free points."""
    owner = np.full(scene.n_points, -1, dtype=np.int64)
    for k, cage in enumerate(scene.cages):
        owner[cage.point_indices] = k
    return owner


class _Preview:
    """A drag in progress: the drawn points with some rows moved; the scene is untouched.

    Parameters
    ----------
    points : (P, 2) float64
        The scene's points, copied once: a frame writes only the rows it carries.
    indices : (k,) int64
        The rows the drag moves (a cage's ``point_indices``).
    stride : int
        The view's level of detail its curves are grouped at.
    """

    def __init__(self, points: np.ndarray, indices: np.ndarray, stride: int) -> None:
        self.indices = indices
        self.stride = stride
        self.points = points.copy()
        self.where = np.full(len(points), -1, dtype=np.int64)   # (P,) place in indices, or -1
        self.where[indices] = np.arange(len(indices))
        self.watched: np.ndarray | None = None    # see SpatialView.preview_rows; None: stale

    def set(self, positions: np.ndarray, values: np.ndarray) -> None:
        """New positions ``values (s, 2)`` of the rows ``indices[positions]``."""
        self.points[self.indices[positions]] = values


class SpatialView(pg.PlotWidget):
    """Top-down view of the ground plane (metres, y up, equal aspect)."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent, background=style.BACKGROUND)
        # Repaint the whole viewport, not the union of the changed items' rectangles:
        # the paths span the view, and drawing them through such a clip region took
        # four times as long (Table 2 (d) crowd: 6.6 against 1.8 ms a drag frame).
        self.setViewportUpdateMode(QtWidgets.QGraphicsView.ViewportUpdateMode.FullViewportUpdate)
        self.setAspectLocked(True)
        self.showGrid(x=True, y=True, alpha=0.15)
        self.setLabel("bottom", "x", units="m")
        self.setLabel("left", "y", units="m")
        self.getPlotItem().hideButtons()
        self.setMenuEnabled(False)
        self.layers = PathLayers(self)
        self.links = pg.PlotCurveItem(pen=style.pen(LINK_RGB, 1, alpha=80), connect="pairs",
                                      antialias=False, skipFiniteCheck=True)
        self.links.setZValue(4)
        self.characters = _Glyphs(size=10, brush=CHARACTER_BRUSH,
                                             pen=pg.mkPen((60, 30, 0), width=1), pxMode=True)
        self.characters.setZValue(20)
        # During a drag: the points that interactions cut by the cage hold in place.
        self.held = pg.ScatterPlotItem(size=style.HELD_SIZE, symbol="s", pxMode=True,
                                       brush=None, pen=style.pen(style.HELD_RGB, 1.5))
        self.held.setZValue(25)
        self.addItem(self.links)
        self.addItem(self.characters)
        self.addItem(self.held, ignoreBounds=True)      # marks only: no auto-range work
        self._obstacles: list[QtWidgets.QGraphicsPolygonItem] = []
        self.scene_data: Scene | None = None
        self._preview: _Preview | None = None    # a drag drawn over the scene's points
        self._time = 0.0
        self._stride = 1
        self._glyphs_at = 0.0
        self._step_m = 0.0
        self._glyph_window = 0.0    # seconds around the time that hold the glyphs' frames
        self._colors: Mapping[str, int] = {}
        self._selected_cages: frozenset[str] = frozenset()
        self._selected_characters = np.zeros(0, dtype=np.int64)
        self.getViewBox().sigRangeChanged.connect(self._update_lod)
        self.getViewBox().sigResized.connect(self._update_lod)

    @property
    def paths(self) -> pg.PlotCurveItem:
        """The curve of the paths outside every cage."""
        return self.layers.free

    # -- scene -------------------------------------------------------------------------
    def refresh_obstacles(self) -> None:
        """Draw the scene's obstacles anew (one was added, moved or deleted)."""
        for item in self._obstacles:
            self.removeItem(item)
        self._obstacles = []
        obstacles = self.scene_data.obstacles
        for o in range(len(obstacles)):
            polygon = QtGui.QPolygonF([QtCore.QPointF(x, y) for x, y in obstacles.polygon(o)])
            item = QtWidgets.QGraphicsPolygonItem(polygon)
            item.setBrush(OBSTACLE_BRUSH)
            item.setPen(OBSTACLE_PEN)
            item.setZValue(-10)
            self.addItem(item)
            self._obstacles.append(item)

    def set_scene(self, scene: Scene, fit: bool = True) -> None:
        """Show ``scene`` (the view keeps a reference), rebuild obstacles, frame it all
        (unless not ``fit``: characters added or removed keep the user's framing)."""
        self.scene_data = scene
        self._preview = None
        self._selected_characters = np.zeros(0, dtype=np.int64)
        self.refresh_obstacles()
        inside = np.ones(max(scene.n_points - 1, 0), dtype=bool)
        inside[scene.offsets[1:-1] - 1] = False
        steps = np.hypot(*np.diff(scene.points, axis=0)[inside].T) if inside.any() else []
        self._step_m = float(np.median(steps)) if len(steps) else 0.0
        intervals = np.diff(scene.times)[inside]
        self._glyph_window = GLYPH_WINDOW * float(intervals.max()) if len(intervals) else 0.0
        if fit:
            self.fit()
        self._stride = self._wanted_stride()
        self.refresh()

    def set_look(self, colors: Mapping[str, int], selected_cages: Collection[str] = (),
                 selected_characters: Collection[int] = ()) -> None:
        """Cage colour indices by cage id, and what is selected (the rest is faded)."""
        self._colors = dict(colors)
        self._selected_cages = frozenset(selected_cages)
        self._selected_characters = np.asarray(sorted(selected_characters), dtype=np.int64)
        self.refresh()

    def refresh(self) -> None:
        """Redraw everything from the scene after an edit, keeping the view's range.

        A preview in progress stays, regrouped at its coarser detail.
        """
        scene = self.scene_data
        if scene is None:
            return
        anything = bool(self._selected_cages) or len(self._selected_characters) > 0
        free = style.faded_pen() if anything else style.path_pen()
        pens = [free]
        for cage in scene.cages:
            rgb = style.cage_rgb(self._colors.get(cage.id, 0))
            focus = not anything or cage.id in self._selected_cages
            pens.append(style.pen(rgb if focus else faded_rgb(rgb), 1.0))
        selected = np.zeros(scene.n_characters, dtype=bool)
        selected[self._selected_characters[self._selected_characters < scene.n_characters]] = True
        preview = self._preview
        self.layers.rebuild(self.drawn_points, scene.offsets, cage_owner(scene), self._stride,
                            pens, selected, style.selection_pen(2.0),
                            PREVIEW_COARSER if preview is not None else 1)
        if preview is not None:
            preview.stride, preview.watched = self._stride, None
        self._draw_links()
        self.set_time(self._time)

    def refresh_points(self) -> None:
        """Redraw after the scene's points moved (same cages); ends a preview."""
        scene = self.scene_data
        if scene is None:
            return
        preview, self._preview = self._preview, None
        if preview is not None and preview.stride != self._stride:
            self.refresh()               # zoomed during the drag: regroup at the new detail
            return
        if preview is not None:
            self.layers.set_coarser(1)   # back to the full detail
        self.layers.set_points(scene.points)
        self._draw_links()
        self.set_time(self._time)

    # -- drag preview ------------------------------------------------------------------
    def begin_preview(self, indices: np.ndarray) -> None:
        """Start drawing a drag of the scene rows ``indices`` (a cage's ``point_indices``).

        While the preview lasts, paths are drawn :data:`PREVIEW_COARSER` times coarser
        and the glyphs follow every :data:`GLYPH_INTERVAL_S`: a moving picture needs
        less detail than a still one, and the frame rate is what the animator feels.
        A zoom keeps the preview's detail until the drag ends.  :meth:`refresh_points`
        ends it.
        """
        scene = self.scene_data
        if scene is None:
            return
        self._preview = _Preview(scene.points, indices, self._stride)
        self.layers.set_coarser(PREVIEW_COARSER)     # drawn from the first frame on

    @property
    def preview_rows(self) -> np.ndarray:
        """``(s,) int64`` positions in the previewed ``indices`` that a frame draws.

        The moved rows among the drawn ones: the paths' rows at the preview's detail,
        the ends of the interaction links, and the frames around the current time that
        the glyphs lie between.  Empty without a preview; made again when the detail
        or the time changes.  A frame needs the new positions of these rows only.
        """
        preview = self._preview
        if preview is None:
            return np.zeros(0, dtype=np.int64)
        if preview.watched is None:
            preview.watched = self._watched_rows(preview)
        return preview.watched

    def _watched_rows(self, preview: _Preview) -> np.ndarray:
        scene, inter = self.scene_data, self.scene_data.spatial
        # positions_at reads, for each character, the two frames around the time only.
        wanted = np.abs(scene.times[preview.indices] - self._time) <= self._glyph_window
        for rows in (self.layers.rows, scene.offsets[inter.a] + inter.i,
                     scene.offsets[inter.b] + inter.j):
            place = preview.where[rows]
            wanted[place[place >= 0]] = True
        return np.flatnonzero(wanted)

    def preview_points(self, positions: np.ndarray, values: np.ndarray) -> None:
        """Draw ``values (s, 2)`` at the previewed rows ``indices[positions]``.

        ``positions`` are (some of) :attr:`preview_rows`; the scene does not change.
        Nothing happens without a preview (:meth:`begin_preview`).
        """
        preview = self._preview
        if preview is None:
            return
        preview.set(positions, values)
        self.layers.set_points(preview.points)
        self._draw_links()
        now = time.perf_counter()
        # Glyphs only from a frame that carries the rows around the current time.
        if positions is preview.watched and now - self._glyphs_at >= GLYPH_INTERVAL_S:
            self._glyphs_at = now
            self._draw_glyphs()

    def show_held(self, points: np.ndarray) -> None:
        """Mark ``points (q, 2)`` as held in place (empty: no marks)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(points):
            self.held.setData(pos=points)
        elif len(self.held.data):          # clearing an empty item still costs a redraw
            self.held.clear()

    @property
    def drawn_points(self) -> np.ndarray:
        """``(P, 2)`` the positions drawn now: the scene's, or a drag preview's.

        In a preview, the moved rows it does not draw (between its decimated frames)
        keep the scene's positions.
        """
        scene = self.scene_data
        if scene is None:
            return np.zeros((0, 2))
        return scene.points if self._preview is None else self._preview.points

    def _draw_links(self) -> None:
        scene, inter = self.scene_data, self.scene_data.spatial
        if not len(inter) or not self.links.isVisible():
            self.links.setData([], [])
            return
        points = self.drawn_points
        pa = points[scene.offsets[inter.a] + inter.i]
        pb = points[scene.offsets[inter.b] + inter.j]
        xy = np.stack([pa, pb], axis=1).reshape(-1, 2)
        self.links.setData(xy[:, 0], xy[:, 1], connect="pairs")

    def show_links(self, visible: bool) -> None:
        """Show or hide the interaction links (thin lines between interacting frames)."""
        self.links.setVisible(bool(visible))
        if self.scene_data is not None:
            self._draw_links()

    # -- time --------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Draw each present character at time ``t`` as a triangle pointing along its path.

        During a drag preview, a new time's glyphs wait for the next frame: it carries
        the moved rows they lie between.
        """
        if self._preview is not None and float(t) != self._time:
            self._preview.watched = None
            self._glyphs_at = 0.0
            self._time = float(t)
            return
        self._time = float(t)
        self._draw_glyphs()

    def _draw_glyphs(self) -> None:
        scene = self.scene_data
        if scene is None or scene.n_points == 0:
            self.characters.setData([], [])
            return
        drawn = scene if self._preview is None else dataclasses.replace(
            scene, points=self._preview.points)
        pos, heading, present = positions_at(drawn, self._time)
        # pyqtgraph's triangle points up; turn it to the heading.
        angles = np.degrees(np.arctan2(heading[present, 1], heading[present, 0])) - 90.0
        symbols = [_rotated_triangle(a) for a in np.round(angles / 10.0) * 10.0]
        self.characters.setData(pos[present, 0], pos[present, 1], symbol=symbols)

    # -- range ---------------------------------------------------------------------------
    def fit(self) -> None:
        """Frame the whole scene (the F key)."""
        if self.scene_data is None or self.scene_data.n_points == 0:
            return
        x0, y0, x1, y1 = self.scene_data.extent()
        self.setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0.05)

    def _wanted_stride(self) -> int:
        size = self.getViewBox().viewPixelSize()[0]
        return lod_stride(self._step_m, 1.0 / size if size > 0 else 0.0)

    def _update_lod(self, *args) -> None:
        stride = self._wanted_stride()
        if stride != self._stride and self.scene_data is not None:
            self._stride = stride
            if self._preview is None:    # a preview's frames carry the rows it draws now
                self.refresh()


class _Glyphs(pg.ScatterPlotItem):
    """Character glyphs are for looking at: clicks go through to the cages and the view."""

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 - pyqtgraph API
        ev.ignore()


_TRIANGLES: dict[float, QtGui.QPainterPath] = {}


def _rotated_triangle(angle: float) -> QtGui.QPainterPath:
    """A unit triangle symbol turned by ``angle`` degrees (cached per 10 degrees)."""
    path = _TRIANGLES.get(angle)
    if path is None:
        base = QtGui.QPainterPath()
        base.moveTo(0.0, -0.5)
        base.lineTo(0.35, 0.4)
        base.lineTo(-0.35, 0.4)
        base.closeSubpath()
        path = QtGui.QTransform().rotate(-angle).map(base)
        _TRIANGLES[angle] = path
    return path
