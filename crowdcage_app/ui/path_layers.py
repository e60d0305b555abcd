"""Motion paths drawn as a few curves: free points, one curve per cage, the selection.

Each curve is a ``PlotCurveItem`` with a boolean ``connect`` array, so the item count
does not grow with the crowd.  A path segment belongs to the group of its first point
and a group's curve also holds the point that ends its last segment, so paths stay
unbroken where they enter or leave a cage.

Level of detail: zoomed out, consecutive frames are far less than a pixel apart, so
only every ``stride``-th frame (and each path's last one) is drawn; the view picks the
stride from the pixel size (:func:`lod_stride`): a path drawn with its points 2-3
pixels apart looks the same.  Which rows a stride draws depends on the paths' lengths
and the grouping only, not on where the points are, so each stride's grouping is made
once and kept until the grouping changes (:meth:`PathLayers.set_view`).

Culling: each curve is cut into pieces of :data:`PIECE` drawn rows, one or two
hundred pixels of path at any stride, and only the pieces whose bounding boxes meet the view
(widened by :data:`CULL_MARGIN` on each side) are handed to the curve
(:func:`visible_rows`).  Zoomed in, a pan or a zoom then draws what is near the view,
not the whole crowd, and moves within the margin draw nothing anew.

A drag preview draws coarser still (:meth:`PathLayers.set_coarser`): every other drawn
frame of each run of a curve (:func:`coarser_run`), found from the drawn rows alone, so
starting and ending a preview regroups nothing of the crowd.  Its frames redraw the
rows culled when it began (:meth:`PathLayers.move_points`).
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtGui

MAX_STEP_PX = 3.0   # drawn frames of a path are at most about this far apart
PIECE = 64          # drawn rows per piece of a curve, the unit of culling
CULL_MARGIN = 0.25  # the culled region reaches this many view sizes beyond each side


def lod_stride(step_m: float, px_per_m: float) -> int:
    """The largest power of two keeping drawn frames within :data:`MAX_STEP_PX` pixels."""
    if not (step_m > 0 and px_per_m > 0):
        return 1
    stride = 1
    while stride * 2 * step_m * px_per_m <= MAX_STEP_PX and stride < 1 << 12:
        stride *= 2
    return stride


def lod_indices(offsets: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows kept at ``stride``: every ``stride``-th frame of each path and its last frame.

    Made from the paths' lengths alone, in time proportional to the rows kept.

    Returns
    -------
    rows : (K,) int64
        Ascending.
    char : (K,) int64
        The character of each row.
    """
    lengths = np.diff(offsets)
    # Frames 0, stride, 2 stride, ... and the last one, which may fall between.
    counts = np.where(lengths > 0, -(-(lengths - 1) // stride) + 1, 0)
    char = np.repeat(np.arange(len(lengths)), counts)
    first = np.cumsum(counts) - counts
    frame = np.minimum(stride * (np.arange(len(char)) - first[char]), lengths[char] - 1)
    return offsets[:-1][char] + frame, char


def group_run(kept: np.ndarray, same_path: np.ndarray, in_group: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Rows and ``connect`` of one group's curve.

    Parameters
    ----------
    kept : (K,) int64
        Drawn rows in path order.
    same_path : (K,) bool
        ``kept[k]`` and ``kept[k + 1]`` are on the same path (False for the last).
    in_group : (K,) bool
        Which drawn rows belong to the group.

    Returns
    -------
    rows : (r,) int64
    connect : (r,) bool
    """
    segment = in_group & same_path
    mask = in_group | np.r_[False, segment[:-1]]
    pos = np.flatnonzero(mask)
    return kept[pos], segment[pos]


def coarser_run(rows: np.ndarray, connect: np.ndarray, factor: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Every ``factor``-th of a curve's rows along each run, and each run's two ends.

    A run is a stretch of rows joined by segments (``connect`` true); its ends are
    kept, so paths stay unbroken where they meet another curve.  Between two kept
    rows every segment was drawn, except after a run's end: the kept rows' own
    ``connect`` values are the new ones.

    Parameters
    ----------
    rows, connect : (r,) int64, (r,) bool
        A curve as :func:`group_run` makes it.
    factor : int

    Returns
    -------
    rows : (q,) int64
    connect : (q,) bool
    """
    if factor <= 1 or not len(rows):
        return rows, connect
    place = np.arange(len(rows))
    starts = np.r_[True, ~connect[:-1]]
    run_start = np.maximum.accumulate(np.where(starts, place, 0))
    kept = np.flatnonzero(((place - run_start) % factor == 0) | ~connect)
    return rows[kept], connect[kept]


def piece_bounds(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(q, 4)`` x0, y0, x1, y1 of each piece of a curve's rows ``x, y (r,)``.

    Piece ``p`` holds rows ``p * PIECE`` to ``(p + 1) * PIECE``: the first row of the
    next piece ends its last segment.
    """
    if not len(x):
        return np.zeros((0, 4))
    starts = np.arange(0, len(x), PIECE)
    ends = np.minimum(starts + PIECE, len(x) - 1)
    bounds = np.stack([np.minimum.reduceat(x, starts), np.minimum.reduceat(y, starts),
                       np.maximum.reduceat(x, starts), np.maximum.reduceat(y, starts)], axis=1)
    bounds[:, :2] = np.minimum(bounds[:, :2], np.c_[x[ends], y[ends]])
    bounds[:, 2:] = np.maximum(bounds[:, 2:], np.c_[x[ends], y[ends]])
    return bounds


def visible_rows(bounds: np.ndarray, connect: np.ndarray, region) -> np.ndarray | None:
    """Places in a curve of the rows of its pieces that meet ``region``; None for all.

    Parameters
    ----------
    bounds : (q, 4) float64
        :func:`piece_bounds` of the curve.
    connect : (r,) bool
        The curve's ``connect``.
    region : (x0, y0, x1, y1) or None
        None: everything is visible.

    Returns
    -------
    (v,) int64 or None
        Each met piece's rows and the row that ends its last segment, in curve order
        (a row shared by two met pieces appears twice: draw it with
        :func:`visible_connect`).
    """
    if region is None or not len(bounds):
        return None
    x0, y0, x1, y1 = region
    hit = (bounds[:, 0] <= x1) & (bounds[:, 2] >= x0) & (bounds[:, 1] <= y1) & (bounds[:, 3] >= y0)
    if hit.all():
        return None
    place = (np.flatnonzero(hit)[:, None] * PIECE + np.arange(PIECE + 1)).reshape(-1)
    return place[place < len(connect)]


def visible_connect(place: np.ndarray, connect: np.ndarray) -> np.ndarray:
    """``connect`` of the rows :func:`visible_rows` chose: no segment leaves a piece's
    closing row (the next piece draws it, or it is not drawn)."""
    return connect[place] & (np.r_[place[1:] - place[:-1], 0] == 1)


class PathLayers:
    """The path curves of one plot; :meth:`rebuild` regroups, :meth:`set_points` moves.

    Parameters
    ----------
    plot : pyqtgraph.PlotWidget
    """

    def __init__(self, plot: pg.PlotWidget) -> None:
        self.plot = plot
        self.free = self._curve(0)
        self.selection = self._curve(3)
        self.cages: list[pg.PlotCurveItem] = []
        self.stride = 1
        self.coarser = 1
        self.region: tuple[float, float, float, float] | None = None   # culled to; None: all
        self._grouping: tuple | None = None   # offsets, owner, selected of the last rebuild
        self._strides: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        # Per curve (free, each cage, the selection): rows and connect at the stride and
        # coarseness, their pieces' bounds, and the rows drawn (culled).
        self._runs: list[tuple[np.ndarray, np.ndarray]] = []
        self._bounds: list[np.ndarray] = []
        self._rows: list[np.ndarray] = []
        self._connect: list[np.ndarray] = []
        self._points: np.ndarray = np.zeros((0, 2))   # what the bounds were taken of

    def _curve(self, z: float) -> pg.PlotCurveItem:
        curve = pg.PlotCurveItem(antialias=False, skipFiniteCheck=True)
        # Line segments from the arrays (drawLines) instead of a QPainterPath: a tenth of
        # the set-up, and the same pixels for the opaque pens of the paths.
        curve.setSegmentedLineMode("on")
        curve.setZValue(z)
        self.plot.addItem(curve)
        return curve

    @property
    def curves(self) -> list[pg.PlotCurveItem]:
        """The free curve, one curve per cage, the selection curve (drawing order)."""
        return [self.free] + self.cages + [self.selection]

    @property
    def rows(self) -> np.ndarray:
        """``(r,) int64`` every row drawn now (a row may repeat)."""
        return np.concatenate(self._rows) if self._rows else np.zeros(0, dtype=np.int64)

    def rebuild(self, points: np.ndarray, offsets: np.ndarray, owner: np.ndarray,
                stride: int, pens: list[QtGui.QPen], selected: np.ndarray,
                selection_pen: QtGui.QPen, coarser: int = 1,
                region: tuple[float, float, float, float] | None = None) -> None:
        """Regroup the curves.

        Parameters
        ----------
        points : (P, 2) float64
        offsets : (N + 1,) int64
        owner : (P,) int64
            Group of each point: -1 free, ``g >= 0`` the ``g``-th cage curve.
        stride : int
            Level of detail (:func:`lod_indices`).
        pens : list of QPen
            One for the free curve, then one per cage group.
        selected : (N,) bool
            Characters drawn again on top with ``selection_pen``.
        coarser : int
            As :meth:`set_coarser`.
        region : (x0, y0, x1, y1), optional
            As :meth:`set_view`.
        """
        while len(self.cages) < len(pens) - 1:
            self.cages.append(self._curve(1 + 0.001 * len(self.cages)))
        while len(self.cages) > len(pens) - 1:
            self.plot.removeItem(self.cages.pop())
        for curve, p in zip(self.curves, pens + [selection_pen]):
            curve.setPen(p)
        self._grouping = (offsets, owner, selected)
        self._strides = {}
        self.region = region
        self.stride, self.coarser = stride, coarser
        self._runs = self._coarse_runs()
        self.set_points(points)

    def _grouped(self, stride: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rows and connect of every curve at ``stride`` (made once per grouping)."""
        if stride not in self._strides:
            offsets, owner, selected = self._grouping
            kept, char = lod_indices(offsets, stride)
            same_path = np.r_[char[1:] == char[:-1], False] if len(kept) else np.zeros(0, bool)
            group = owner[kept]
            runs = [group_run(kept, same_path, group == g) for g in range(-1, len(self.cages))]
            runs.append(group_run(kept, same_path, selected[char]))
            self._strides[stride] = runs
        return self._strides[stride]

    def _coarse_runs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [coarser_run(rows, connect, self.coarser)
                for rows, connect in self._grouped(self.stride)]

    def _regroup(self) -> None:
        """Runs at the stride and coarseness, and their pieces' bounds at ``_points``."""
        self._runs = self._coarse_runs()
        self._bounds = [piece_bounds(self._points[rows, 0], self._points[rows, 1])
                        for rows, _ in self._runs]
        self._cull()

    def _cull(self) -> None:
        self._rows, self._connect = [], []
        for (rows, connect), bounds in zip(self._runs, self._bounds):
            place = visible_rows(bounds, connect, self.region)
            if place is None:
                self._rows.append(rows)
                self._connect.append(connect)
            else:
                self._rows.append(rows[place])
                self._connect.append(visible_connect(place, connect))

    def set_view(self, stride: int, region: tuple[float, float, float, float] | None) -> None:
        """Draw at another level of detail (regrouping nothing made before) and only the
        pieces that meet ``region`` ``(x0, y0, x1, y1)`` (None: all)."""
        if stride == self.stride and region == self.region:
            return
        self.region = region
        if stride != self.stride:
            self.stride = stride
            self._regroup()
        else:
            self._cull()
        self.move_points(self._points)

    def set_coarser(self, factor: int) -> None:
        """From the next :meth:`move_points` on, draw ``factor`` times fewer frames (1: all)."""
        if factor != self.coarser:
            self.coarser = factor
            self._regroup()

    def set_points(self, points: np.ndarray) -> None:
        """New coordinates ``(P, 2)`` for the same grouping (a committed edit): culled anew."""
        self._points = points
        self._bounds = [piece_bounds(points[rows, 0], points[rows, 1]) for rows, _ in self._runs]
        self._cull()
        self.move_points(points)

    def move_points(self, points: np.ndarray) -> None:
        """Draw the culled rows at ``points (P, 2)`` (a drag preview's frame)."""
        for curve, rows, connect in zip(self.curves, self._rows, self._connect):
            if len(rows):
                curve.setData(points[rows, 0], points[rows, 1], connect=connect)
            else:
                curve.setData([], [])
