"""The Analysis dock's widget: PedPy's measurements plotted against time.

Four plots: classic and Voronoi density in the measurement area, mean speed in it,
N-t across the measurement line, and the fundamental diagram (density against speed).
The time plots share the x axis and carry the window's time cursor, which can be
dragged (:attr:`AnalysisDock.time_dragged`).  Under the plots: a progress bar with a
Cancel button while a measurement runs, and one line saying what was measured or why
it could not be.  The widget only draws; :mod:`.analysis_panel` runs the measurements.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from ..analysis.measure import Measurement
from .style import MEASURE_LINE_RGB

CLASSIC_PEN = pg.mkPen((230, 126, 34), width=2)
VORONOI_PEN = pg.mkPen((41, 128, 185), width=2)
SPEED_PEN = pg.mkPen((39, 174, 96), width=2)
NT_PEN = pg.mkPen(MEASURE_LINE_RGB, width=2)   # the line's colour in the spatial view
CURSOR_PEN = pg.mkPen((211, 84, 0), width=1.5)
ERROR_STYLE = "color: #c0392b"


class AnalysisDock(QtWidgets.QWidget):
    """Plots of one :class:`~crowdcage_app.analysis.measure.Measurement`."""

    time_dragged = QtCore.Signal(float)
    cancel_clicked = QtCore.Signal()
    reset_clicked = QtCore.Signal()
    voronoi_toggled = QtCore.Signal(bool)

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.graphs = pg.GraphicsLayoutWidget()
        self.graphs.setBackground("w")
        self.density = self._plot(0, "density", "1/m²")
        self.speed = self._plot(1, "mean speed", "m/s")
        self.nt = self._plot(2, "crossed the line (N-t)", "")
        self.fd = self.graphs.addPlot(row=3, col=0)
        _label(self.fd, "bottom", "density", "1/m²")
        _label(self.fd, "left", "speed", "m/s")
        self.fd.setTitle("fundamental diagram", size="9pt")
        self.fd.showGrid(x=True, y=True, alpha=0.2)
        self.speed.setXLink(self.density)
        self.nt.setXLink(self.density)
        _label(self.nt, "bottom", "time", "s")
        legend = self.density.addLegend(offset=(-4, 4))
        self.classic_curve = self.density.plot(pen=CLASSIC_PEN, name="classic")
        self.voronoi_curve = self.density.plot(pen=VORONOI_PEN, name="Voronoi")
        legend.setLabelTextSize("8pt")
        self.speed_curve = self.speed.plot(pen=SPEED_PEN)
        self.nt_curve = self.nt.plot(pen=NT_PEN, stepMode="right")
        self.fd_points = pg.ScatterPlotItem(size=4, pen=None, brush=pg.mkBrush(41, 128, 185, 90))
        self.fd.addItem(self.fd_points)
        self.cursors = []
        for plot in (self.density, self.speed, self.nt):
            cursor = pg.InfiniteLine(angle=90, movable=True, pen=CURSOR_PEN)
            cursor.sigDragged.connect(lambda line: self.time_dragged.emit(float(line.value())))
            plot.addItem(cursor)
            self.cursors.append(cursor)
        self.progress = QtWidgets.QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setTextVisible(False)
        self.cancel = QtWidgets.QPushButton("Cancel")
        self.cancel.clicked.connect(self.cancel_clicked)
        self.voronoi = QtWidgets.QCheckBox("Voronoi")
        self.voronoi.setChecked(True)
        self.voronoi.setToolTip("Voronoi densities too (the slow part of the analysis)")
        self.voronoi.toggled.connect(self.voronoi_toggled)
        self.reset = QtWidgets.QPushButton("Reset Area")
        self.reset.setToolTip("Put the measurement area and line back where they started")
        self.reset.clicked.connect(self.reset_clicked)
        self.status = QtWidgets.QLabel()
        self.status.setWordWrap(True)
        bar = QtWidgets.QHBoxLayout()
        for widget in (self.voronoi, self.reset, self.progress, self.cancel):
            bar.addWidget(widget)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.graphs, 1)
        layout.addLayout(bar)
        layout.addWidget(self.status)
        self.set_running(False)

    def _plot(self, row: int, title: str, units: str) -> pg.PlotItem:
        plot = self.graphs.addPlot(row=row, col=0)
        plot.setTitle(title, size="9pt")
        _label(plot, "left", "", units)
        plot.showGrid(x=True, y=True, alpha=0.2)
        plot.setMouseEnabled(y=False)
        return plot

    def show_measurement(self, m: Measurement) -> None:
        """Plot ``m`` and say what it covered."""
        self.classic_curve.setData(m.time, m.classic_density, connect="finite")
        self.voronoi_curve.setData(m.time, m.voronoi_density, connect="finite")
        self.voronoi_curve.setVisible(bool(m.voronoi_step))
        self.speed_curve.setData(m.time, m.mean_speed, connect="finite")
        self.nt_curve.setData(m.time, m.nt.astype(np.float64))
        _, density, speed = m.fundamental_diagram()
        self.fd_points.setData(density, speed)
        _label(self.fd, "bottom", f"{m.density_method} density", "1/m²")
        crossed = int(m.nt[-1]) if len(m.nt) else 0
        peak = np.nanmax(m.classic_density) if np.isfinite(m.classic_density).any() else 0.0
        self.status.setStyleSheet("")
        self.status.setText(f"{m.characters} characters, {len(m.frames)} frames at "
                            f"{m.fps:g} fps: peak density {peak:.2f} /m², {crossed} crossed "
                            f"the line" + "".join(f"; {n}" for n in m.notes))

    def show_error(self, text: str) -> None:
        """Say why the measurement could not be made (the last plots stay)."""
        self.status.setStyleSheet(ERROR_STYLE)
        self.status.setText(text)

    def set_running(self, running: bool) -> None:
        self.progress.setVisible(running)
        self.cancel.setVisible(running)
        if running:
            self.progress.setRange(0, 0)

    def set_progress(self, done: int, total: int) -> None:
        self.progress.setRange(0, max(total, 1))
        self.progress.setValue(done)

    def set_time(self, t: float) -> None:
        for cursor in self.cursors:
            cursor.setValue(t)


def _label(plot: pg.PlotItem, side: str, text: str, units: str) -> None:
    """Label an axis in its units as they are: pyqtgraph would put an SI prefix on
    them and rescale the ticks (0.4 1/m² shown as 400 "m1/m²").

    Switching the prefix off computes the axis's scale once more, from its range then;
    the first call comes before any data (range 0 to 1), so that scale stays 1.
    """
    axis = plot.getAxis(side)
    if axis.autoSIPrefix:
        axis.enableAutoSIPrefix(False)
    plot.setLabel(side, text, units)
