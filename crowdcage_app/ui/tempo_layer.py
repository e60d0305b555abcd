"""Tempo in the time-track view: where an edit stretched or compressed a track's time.

A track's own time is its motion's clock: frame ``k`` of a character recorded at ``fps``
is ``k / fps`` seconds into its motion.  The view draws tracks along scene time, so

- a *second tick* marks every whole second of the track's own time, drawn at the scene
  time that frame has now: where a time warp slows a walker the ticks spread apart,
  where it hurries them they crowd (thinned to every 2, 5, 10... seconds when they
  would be closer than :data:`style.TICK_MIN_SPACING_PX`);
- optionally, each run of frames whose *interval ratio* (scene interval over the
  recorded ``1 / fps``) falls in one of :data:`TEMPO_BINS` is drawn as a coloured band,
  faster in reds and slower in blues, with a legend.  Frames within
  :data:`STEADY` of the recorded tempo are left plain.

Both are computed from the scene's arrays alone (no Qt in the sums:
:func:`second_ticks`, :func:`interval_ratios`, :func:`tempo_runs`); :class:`TempoLayer`
owns the items.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg

from ..scene.model import Scene
from . import style

#: Second ticks reach this far above and below the row (rows); frame ticks reach 0.22.
SECOND_TICK_HALF_HEIGHT = 0.32
#: Strides (seconds of own time) the second ticks thin to.
SECOND_STRIDES = (1, 2, 5, 10, 30, 60, 120, 300, 600, 1800, 3600)
#: Interval ratios within this factor of 1 count as the recorded tempo.
STEADY = 1.1
#: ``(low, high, label, rgb)`` of the coloured bands: interval ratio in [low, high).
TEMPO_BINS = (
    (0.0, 0.5, "over 2x faster", (200, 30, 30)),
    (0.5, 1 / STEADY, "faster", (240, 140, 120)),
    (STEADY, 2.0, "slower", (120, 160, 230)),
    (2.0, np.inf, "over 2x slower", (30, 70, 190)),
)


def own_seconds(scene: Scene) -> np.ndarray:
    """``(P,)`` float64: each frame's time in its own motion, ``k / fps``."""
    frame = np.arange(scene.n_points) - np.repeat(scene.offsets[:-1], np.diff(scene.offsets))
    fps = np.repeat(np.asarray(scene.fps, dtype=np.float64), np.diff(scene.offsets))
    return frame / fps


def second_ticks(scene: Scene, stride: float = 1.0) -> np.ndarray:
    """``(s,)`` int64: the frames that start a new ``stride`` seconds of own time.

    The first frame of every track is one; a frame is one when its own time passes a
    multiple of ``stride`` that the frame before had not reached (a rounding margin of
    1e-9 s keeps ``k / fps`` on the multiple it means).
    """
    count = np.floor(own_seconds(scene) / stride + 1e-9)
    new = np.ones(scene.n_points, dtype=bool)
    new[1:] = count[1:] > count[:-1]
    new[scene.offsets[:-1][np.diff(scene.offsets) > 0]] = True
    return np.flatnonzero(new)


def interval_ratios(scene: Scene) -> np.ndarray:
    """``(P,)`` float64: each frame's interval to the next, over the recorded ``1 / fps``
    (NaN at a track's last frame)."""
    ratio = np.full(scene.n_points, np.nan)
    if scene.n_points < 2:
        return ratio
    fps = np.repeat(np.asarray(scene.fps, dtype=np.float64), np.diff(scene.offsets))
    ratio[:-1] = np.diff(scene.times) * fps[:-1]
    ratio[scene.offsets[1:] - 1] = np.nan
    return ratio


def tempo_runs(ratio: np.ndarray, low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
    """Runs of consecutive frames whose :func:`interval_ratios` ``ratio (P,)`` are in
    ``[low, high)``.

    Returns
    -------
    first, last : (r,) int64
        The first frame of each run and the frame its last interval ends at, so the run
        covers scene times ``times[first]`` to ``times[last]``.
    """
    inside = (ratio >= low) & (ratio < high)
    edges = np.diff(np.r_[False, inside, False].astype(np.int8))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


class TempoLayer:
    """The second ticks and tempo bands of a :class:`~crowdcage_app.ui.track_view.TrackView`.

    Parameters
    ----------
    plot : pg.PlotWidget
        The view to draw in.
    """

    def __init__(self, plot: pg.PlotWidget) -> None:
        self.plot = plot
        self.ticks = pg.PlotCurveItem(pen=style.second_tick_pen(), connect="pairs",
                                      antialias=False, skipFiniteCheck=True)
        self.ticks.setZValue(2)
        plot.addItem(self.ticks, ignoreBounds=True)
        self.bands = []
        for *_, rgb in TEMPO_BINS:
            band = pg.PlotCurveItem(pen=style.tempo_band_pen(rgb, 4.0), connect="pairs",
                                    antialias=False, skipFiniteCheck=True)
            band.setZValue(0.8)
            band.setVisible(False)
            plot.addItem(band, ignoreBounds=True)
            self.bands.append(band)
        self.legend = pg.LegendItem(offset=(-10, 10), labelTextColor=style.LABEL_RGB,
                                    brush=pg.mkBrush(255, 255, 255, 220))
        self.legend.setParentItem(plot.getPlotItem().vb)
        self.legend.setZValue(30)
        for band, (_, _, label, _) in zip(self.bands, TEMPO_BINS):
            self.legend.addItem(band, label)
        self.legend.setVisible(False)
        self.shown = False
        self._key: tuple | None = None
        self._width = 4.0
        self._scene: Scene | None = None

    def show_tempo(self, on: bool) -> None:
        """Show or hide the coloured tempo bands and their legend."""
        self.shown = bool(on)
        for band in self.bands:
            band.setVisible(self.shown)
        self.legend.setVisible(self.shown)

    def refresh(self, scene: Scene | None, rows: np.ndarray) -> None:
        """Rebuild from the scene's times and the characters' rows ``(N,)``."""
        self._key, self._scene = None, None
        if scene is None or scene.n_points == 0:
            self.ticks.setData([], [])
            for band in self.bands:
                band.setData([], [])
            return
        self._scene, self._rows = scene, np.asarray(rows, dtype=np.float64)
        self._char = np.repeat(np.arange(scene.n_characters), np.diff(scene.offsets))
        ratio = interval_ratios(scene)
        for band, (low, high, _, _) in zip(self.bands, TEMPO_BINS):
            first, last = tempo_runs(ratio, low, high)
            x = np.column_stack([scene.times[first], scene.times[last]]).reshape(-1)
            band.setData(x, np.repeat(self._rows[self._char[first]], 2), connect="pairs")

    def update_lod(self, px_per_s: float, row_px: float, show_ticks: bool) -> None:
        """Thin the second ticks for ``px_per_s`` pixels a second; none when the rows
        are too thin for ticks (``show_ticks`` False)."""
        width = float(np.clip(0.5 * row_px, 2.0, 10.0))
        if width != self._width:
            self._width = width
            for band, (*_, rgb) in zip(self.bands, TEMPO_BINS):
                band.setPen(style.tempo_band_pen(rgb, width))
        scene = self._scene
        if scene is None:
            return
        stride = next((s for s in SECOND_STRIDES if s * px_per_s >= style.TICK_MIN_SPACING_PX),
                      SECOND_STRIDES[-1])
        key = (stride if show_ticks else None,)
        if key == self._key:
            return
        self._key = key
        if not show_ticks:
            self.ticks.setData([], [])
            return
        frames = second_ticks(scene, stride)
        rows = self._rows[self._char[frames]]
        x = np.repeat(scene.times[frames], 2)
        y = np.column_stack([rows - SECOND_TICK_HALF_HEIGHT,
                             rows + SECOND_TICK_HALF_HEIGHT]).reshape(-1)
        self.ticks.setData(x, y, connect="pairs")

    @property
    def tick_count(self) -> int:
        """Second ticks currently built."""
        x = self.ticks.getData()[0]
        return 0 if x is None else len(x) // 2
