"""Motion paths drawn as a few curves: free points, one curve per cage, the selection.

Each curve is a ``PlotCurveItem`` with a boolean ``connect`` array, so the item count
does not grow with the crowd.  A path segment belongs to the group of its first point
and a group's curve also holds the point that ends its last segment, so paths stay
unbroken where they enter or leave a cage.

Level of detail: zoomed out, consecutive frames are far less than a pixel apart, so
only every ``stride``-th frame (and each path's last one) is drawn; the view picks the
stride from the pixel size (:func:`lod_stride`): a path drawn with its points 2-3
pixels apart looks the same.  Drawing every fourth frame of the 230,600-point
Table 2 crowd takes about 7 ms a repaint instead of 23 ms.

A drag preview draws coarser still (:meth:`PathLayers.set_coarser`): every other drawn
frame of each run of a curve (:func:`coarser_run`), found from the drawn rows alone, so
starting and ending a preview regroups nothing of the crowd.  Each curve's x and y are
contiguous arrays, which keeps pyqtgraph's bounds scan of a repaint cheap.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtGui

MAX_STEP_PX = 3.0   # drawn frames of a path are at most about this far apart


def lod_stride(step_m: float, px_per_m: float) -> int:
    """The largest power of two keeping drawn frames within :data:`MAX_STEP_PX` pixels."""
    if not (step_m > 0 and px_per_m > 0):
        return 1
    stride = 1
    while stride * 2 * step_m * px_per_m <= MAX_STEP_PX and stride < 1 << 12:
        stride *= 2
    return stride


def lod_indices(offsets: np.ndarray, stride: int) -> np.ndarray:
    """Rows kept at ``stride``: every ``stride``-th frame of each path and its last frame."""
    n_points = int(offsets[-1])
    char = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    frame = np.arange(n_points) - offsets[:-1][char]
    keep = frame % stride == 0
    keep[offsets[1:][np.diff(offsets) > 0] - 1] = True
    return np.flatnonzero(keep)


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
        # Rows and connect of each curve (free, each cage, the selection): as grouped by
        # the last rebuild, and as drawn (coarser during a preview).
        self._runs: list[tuple[np.ndarray, np.ndarray]] = []
        self._rows: list[np.ndarray] = []
        self._connect: list[np.ndarray] = []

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
                selection_pen: QtGui.QPen, coarser: int = 1) -> None:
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
        """
        kept = lod_indices(offsets, stride) if len(points) else np.zeros(0, dtype=np.int64)
        char = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))[kept]
        same_path = np.r_[char[1:] == char[:-1], False] if len(kept) else np.zeros(0, bool)
        group = owner[kept]
        while len(self.cages) < len(pens) - 1:
            self.cages.append(self._curve(1 + 0.001 * len(self.cages)))
        while len(self.cages) > len(pens) - 1:
            self.plot.removeItem(self.cages.pop())
        self._runs = [group_run(kept, same_path, group == g) for g in range(-1, len(pens) - 1)]
        self._runs.append(group_run(kept, same_path, selected[char]))
        for curve, p in zip(self.curves, pens + [selection_pen]):
            curve.setPen(p)
        self.set_coarser(coarser)
        self.set_points(points)

    def set_coarser(self, factor: int) -> None:
        """From the next :meth:`set_points` on, draw ``factor`` times fewer frames (1: all)."""
        coarse = [coarser_run(rows, connect, factor) for rows, connect in self._runs]
        self._rows = [rows for rows, _ in coarse]
        self._connect = [connect for _, connect in coarse]

    def set_points(self, points: np.ndarray) -> None:
        """New coordinates ``(P, 2)`` for the same rows (a drag preview or a committed edit)."""
        for curve, rows, connect in zip(self.curves, self._rows, self._connect):
            if len(rows):
                curve.setData(points[rows, 0], points[rows, 1], connect=connect)
            else:
                curve.setData([], [])
