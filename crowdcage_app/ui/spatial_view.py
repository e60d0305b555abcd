"""The spatial view: paths coloured by cage, characters at the current time, obstacles, links.

Paths are a handful of curves (:mod:`.path_layers`): free points, one curve per cage in
that cage's colour, and the selected characters on top in the selection colour.  When
anything is selected, everything outside the selection is drawn faded.  The view only
draws: it reads the scene it is given and never changes it.  :meth:`refresh` redraws
after an edit without re-framing.  A drag in progress is drawn over the scene
(:meth:`begin_preview`, :meth:`preview_points`); a frame needs new positions only for
the moved rows the view draws (:attr:`SpatialView.preview_rows`), a few percent of a
big cage's points, so the solver thread computes just those.

Level of detail follows the zoom: paths are decimated and culled to the view
(:mod:`.path_layers`), and the character glyphs are culled to the same region and
thinned where they would crowd (:func:`glyph_subset`): zoomed out on thousands of
characters, a glyph for each would cover the paths.  A character's two frames around
the current time are found once per time (:func:`~crowdcage_app.scene.sampling.frames_at`),
so a drag frame places ``N`` glyphs without searching ``P`` points.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Mapping

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from ..scene.model import Scene
from ..scene.sampling import FramesAt, frames_at
from . import style
from .path_layers import CULL_MARGIN, PathLayers, lod_stride

OBSTACLE_BRUSH = pg.mkBrush(120, 120, 120, 160)
OBSTACLE_PEN = pg.mkPen((60, 60, 60), width=1)
CHARACTER_BRUSH = style.brush(style.CHARACTER_RGB)
LINK_RGB = (60, 60, 60)
FADE = 0.7   # how far a faded cage colour is blended towards white
PREVIEW_COARSER = 2        # a drag preview draws paths at least this many times coarser
PREVIEW_ROWS = 50_000      # and coarser still until it draws at most about this many rows
GLYPH_CELL_PX = 20         # glyphs are thinned where a cell of this many pixels would
GLYPHS_PER_CELL = 2        # hold more than this many on average
GLYPH_INTERVAL_S = 0.1     # during a preview, glyphs follow at most this often
RECULL_ZOOM = 1.4          # a zoom by more than this culls the paths and glyphs anew


def faded_rgb(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """``rgb`` blended :data:`FADE` of the way to white: context, not focus."""
    return tuple(int(round(c + (255 - c) * FADE)) for c in rgb)


def glyph_subset(pos: np.ndarray, characters: np.ndarray, pixel: tuple[float, float],
                 keep: np.ndarray) -> np.ndarray:
    """Which glyphs ``pos (n, 2)`` to draw: at most :data:`GLYPHS_PER_CELL` per cell.

    Cells are :data:`GLYPH_CELL_PX` pixels square.  Where the glyphs would crowd
    them, every ``k``-th is drawn (``k`` the smallest power of two that leaves at most
    :data:`GLYPHS_PER_CELL` per cell holding any, on average).
    Which ones is fixed by the characters' indices, as a low-discrepancy sequence:
    the same characters stay drawn while the crowd moves and the view pans, and those
    drawn at ``2k`` are among those drawn at ``k``.

    Parameters
    ----------
    pos : (n, 2) float64
        Glyph positions (data coordinates).
    characters : (n,) int64
        The characters they are of.
    pixel : (2,) float
        Data size of a pixel, x and y.
    keep : (n,) bool
        Glyphs drawn whatever the density (the selected characters).

    Returns
    -------
    (n,) bool
    """
    n = len(pos)
    if n == 0:
        return np.zeros(0, dtype=bool)
    cells = np.floor(pos / (GLYPH_CELL_PX * np.asarray(pixel, dtype=np.float64))).astype(np.int64)
    held = len(np.unique(cells[:, 0] * (1 << 32) + cells[:, 1]))
    k = 1
    while n > k * GLYPHS_PER_CELL * held:
        k *= 2
    # The fractional parts of c * golden ratio: spread over every stretch of characters.
    rank = np.modf(characters * 0.6180339887498949)[0]
    return (rank < 1.0 / k) | keep


def cage_owner(scene: Scene) -> np.ndarray:
    """``(P,)`` int64: index in ``scene.cages`` of each point's cage, -1 for free points."""
    owner = np.full(scene.n_points, -1, dtype=np.int64)
    for k, cage in enumerate(scene.cages):
        owner[cage.point_indices] = k
    return owner


def outside_rows(n_points: int, indices: np.ndarray) -> np.ndarray:
    """``(P - k,) int64`` the rows of ``n_points`` not in ``indices`` (distinct), ascending."""
    out = np.ones(n_points, dtype=bool)
    out[indices] = False
    return np.flatnonzero(out)


class _Preview:
    """A drag in progress: the drawn points with some rows moved; the scene is untouched.

    Parameters
    ----------
    points : (P, 2) float64
        The scene's points, copied once: a frame writes only the rows it carries.
    indices : (k,) int64
        The rows the drag moves (a cage's ``point_indices``, ascending).
    outside : (P - k,) int64, optional
        The other rows (:func:`outside_rows`), for a cage of most of the crowd.
    """

    def __init__(self, points: np.ndarray, indices: np.ndarray,
                 outside: np.ndarray | None = None) -> None:
        self.indices, self.outside = indices, outside
        self.points = points.copy()
        self.watched: np.ndarray | None = None    # see SpatialView.preview_rows; None: stale

    def place(self, rows: np.ndarray) -> np.ndarray:
        """``(q,) int64`` positions in ``indices`` of the ``rows`` among them, in the
        order of ``rows``.

        ``indices`` ascend, so a row's position is found by a search; with ``outside``
        it is the row less the rows outside before it, a search in the few left out.
        """
        rows = np.asarray(rows, dtype=np.int64)
        if self.outside is not None:
            before = np.searchsorted(self.outside, rows)
            left_out = np.zeros(len(rows), dtype=bool)
            found = before < len(self.outside)
            left_out[found] = self.outside[before[found]] == rows[found]
            return (rows - before)[~left_out]
        place = np.searchsorted(self.indices, rows)
        inside = place < len(self.indices)
        inside[inside] = self.indices[place[inside]] == rows[inside]
        return place[inside]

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
        self._grouped = False       # the path layers hold the scene's grouping (refresh)
        self._region_px = 0.0       # the pixel size the paths' region was culled at
        self._frames: FramesAt | None = None   # the characters' frames around the time
        self._outside: tuple = (None, 0, None)    # a cage's index array, P, rows outside it
        self._glyphs_at = 0.0
        self._step_m = 0.0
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
        self._grouped = False       # until refresh() regroups, a zoom has nothing to redraw
        self._preview = None
        self._selected_characters = np.zeros(0, dtype=np.int64)
        self.refresh_obstacles()
        inside = np.ones(max(scene.n_points - 1, 0), dtype=bool)
        inside[scene.offsets[1:-1] - 1] = False
        steps = np.hypot(*np.diff(scene.points, axis=0)[inside].T) if inside.any() else []
        self._step_m = float(np.median(steps)) if len(steps) else 0.0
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
        selected = self._selected_mask()
        preview = self._preview
        self._region_px = self._pixel()[0]
        self.layers.rebuild(self.drawn_points, scene.offsets, cage_owner(scene), self._stride,
                            pens, selected, style.selection_pen(2.0),
                            self.layers.coarser if preview is not None else 1, self._region())
        self._grouped = True
        if preview is not None:
            preview.watched = None
        self._draw_links()
        self._frames = None       # the times may have changed with the characters
        self.set_time(self._time)

    def _selected_mask(self) -> np.ndarray:
        """``(N,) bool``: the selected characters."""
        n = self.scene_data.n_characters
        selected = np.zeros(n, dtype=bool)
        selected[self._selected_characters[self._selected_characters < n]] = True
        return selected

    def refresh_points(self, times: bool = False) -> None:
        """Redraw after the scene's points (or ``times``) moved, same cages; ends a preview."""
        scene = self.scene_data
        if scene is None:
            return
        preview, self._preview = self._preview, None
        if preview is not None:
            self.layers.set_coarser(1)   # back to the full detail
        self.layers.set_points(scene.points)
        self._draw_links()
        if times:
            self._frames = None
        self._update_lod()        # the view may have moved during the drag
        self.set_time(self._time)

    # -- drag preview ------------------------------------------------------------------
    def begin_preview(self, indices: np.ndarray) -> None:
        """Start drawing a drag of the scene rows ``indices`` (a cage's ``point_indices``).

        While the preview lasts, paths are drawn :data:`PREVIEW_COARSER` times coarser,
        or coarser still to draw at most about :data:`PREVIEW_ROWS` rows, and the
        glyphs follow every :data:`GLYPH_INTERVAL_S`: a moving picture needs less
        detail than a still one, and the frame rate is what the animator feels.  A
        zoom or a pan keeps the preview's detail and culling until the drag ends.
        :meth:`refresh_points` ends it.
        """
        scene = self.scene_data
        if scene is None:
            return
        self._preview = _Preview(scene.points, indices, self.outside_of(indices))
        factor = PREVIEW_COARSER
        drawn = len(self.layers.rows) * self.layers.coarser      # at the still detail
        while drawn > factor * PREVIEW_ROWS:
            factor *= 2
        self.layers.set_coarser(factor)     # drawn from the first frame on

    def outside_of(self, indices: np.ndarray) -> np.ndarray | None:
        """The scene's rows not in ``indices`` (ascending, distinct) if they are the fewer,
        else None; kept for the last ``indices`` array (a drag and its undo keep a
        cage's)."""
        n = self.scene_data.n_points
        if 2 * len(indices) <= n:
            return None
        if self._outside[0] is not indices or self._outside[1] != n:
            self._outside = (indices, n, outside_rows(n, indices))
        return self._outside[2]

    @property
    def preview_rows(self) -> np.ndarray:
        """``(s,) int64`` positions in the previewed ``indices`` that a frame draws.

        The moved rows among the drawn ones: the paths' rows at the preview's detail,
        the ends of the interaction links, and each character's two frames around the
        current time (the glyphs lie between them).  Empty without a preview; made again
        when the detail or the time changes.  A frame needs the new positions of these
        rows only.
        """
        preview = self._preview
        if preview is None:
            return np.zeros(0, dtype=np.int64)
        if preview.watched is None:
            preview.watched = self._watched_rows(preview)
        return preview.watched

    def _watched_rows(self, preview: _Preview) -> np.ndarray:
        scene, inter = self.scene_data, self.scene_data.spatial
        frames = self._frames_now()
        rows = np.sort(np.concatenate([self.layers.rows, scene.offsets[inter.a] + inter.i,
                                       scene.offsets[inter.b] + inter.j, frames.before,
                                       frames.after]))
        place = preview.place(rows)       # ascending: searched in order, repeats adjacent
        return place[np.r_[True, place[1:] != place[:-1]]] if len(place) else place

    def preview_points(self, positions: np.ndarray, values: np.ndarray) -> None:
        """Draw ``values (s, 2)`` at the previewed rows ``indices[positions]``.

        ``positions`` are (some of) :attr:`preview_rows`; the scene does not change.
        Nothing happens without a preview (:meth:`begin_preview`).
        """
        preview = self._preview
        if preview is None:
            return
        preview.set(positions, values)
        self.layers.move_points(preview.points)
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
        if float(t) != self._time:
            self._frames = None
        if self._preview is not None and float(t) != self._time:
            self._preview.watched = None
            self._glyphs_at = 0.0
            self._time = float(t)
            return
        self._time = float(t)
        self._draw_glyphs()

    def _frames_now(self) -> FramesAt:
        """Each character's frames around the current time (found once per time)."""
        if self._frames is None:
            self._frames = frames_at(self.scene_data, self._time)
        return self._frames

    def _draw_glyphs(self) -> None:
        """The glyphs of the present characters in the paths' region, thinned where
        they would crowd (:func:`glyph_subset`); the selected ones always."""
        scene = self.scene_data
        if scene is None or scene.n_points == 0:
            self.characters.setData([], [])
            return
        frames = self._frames_now()
        pos, heading = frames.positions(self.drawn_points)
        shown = frames.present.copy()
        region = self.layers.region
        if region is not None:
            x, y = pos[:, 0], pos[:, 1]
            shown &= (x >= region[0]) & (x <= region[2]) & (y >= region[1]) & (y <= region[3])
        chosen = np.flatnonzero(shown)
        chosen = chosen[glyph_subset(pos[chosen], chosen, self._pixel(),
                                     self._selected_mask()[chosen])]
        # pyqtgraph's triangle points up; turn it to the heading.
        angles = np.degrees(np.arctan2(heading[chosen, 1], heading[chosen, 0])) - 90.0
        symbols = [_rotated_triangle(a) for a in np.round(angles / 10.0) * 10.0]
        self.characters.setData(pos[chosen, 0], pos[chosen, 1], symbol=symbols)

    # -- range ---------------------------------------------------------------------------
    def fit(self) -> None:
        """Frame the whole scene (the F key)."""
        if self.scene_data is None or self.scene_data.n_points == 0:
            return
        x0, y0, x1, y1 = self.scene_data.extent()
        self.setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0.05)

    def _pixel(self) -> tuple[float, float]:
        """The data size of a pixel, x and y."""
        return tuple(float(v) for v in self.getViewBox().viewPixelSize())

    def _wanted_stride(self) -> int:
        size = self._pixel()[0]
        return lod_stride(self._step_m, 1.0 / size if size > 0 else 0.0)

    def _region(self) -> tuple[float, float, float, float]:
        """The view's range widened by :data:`~.path_layers.CULL_MARGIN` on each side."""
        (x0, x1), (y0, y1) = self.getViewBox().viewRange()
        dx, dy = CULL_MARGIN * (x1 - x0), CULL_MARGIN * (y1 - y0)
        return (x0 - dx, y0 - dy, x1 + dx, y1 + dy)

    def _update_lod(self, *args) -> None:
        """Follow a zoom or a pan: the paths' detail and region, and the glyphs.

        The region is culled anew when the view leaves it or the pixel size changed by
        more than :data:`RECULL_ZOOM` since (the glyphs' thinning follows it).
        """
        if not self._grouped or self._preview is not None:
            return                       # a preview's frames carry the rows it draws now
        stride, pixel = self._wanted_stride(), self._pixel()[0]
        (x0, x1), (y0, y1) = self.getViewBox().viewRange()
        region = self.layers.region
        inside = region is not None and (region[0] <= x0 and x1 <= region[2]
                                         and region[1] <= y0 and y1 <= region[3])
        zoomed = (not 1 / RECULL_ZOOM < pixel / self._region_px < RECULL_ZOOM
                  if self._region_px > 0 else True)
        if stride == self._stride and inside and not zoomed:
            return
        self._stride, self._region_px = stride, pixel
        self.layers.set_view(stride, self._region())
        self._draw_glyphs()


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
