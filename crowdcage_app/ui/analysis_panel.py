"""View > Analysis: PedPy's measurements of the scene being edited, kept up to date.

:class:`AnalysisPanel` owns the dock (:mod:`.analysis_dock`), the measurement area and
line drawn in the spatial view (their corner handles drag; the measurement runs again
when a handle is dropped), and the worker thread.  A measurement runs on a copy of the
scene taken on the UI thread, so editing goes on while it runs: nothing here blocks the
tools.  An edit, undo or redo, a moved area or a new scene starts it again; one that
comes while a measurement runs cancels it at its next stage and starts once it ends,
so the plots always end up showing the scene as it is.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from ..analysis.geometry import default_area, default_line
from ..analysis.measure import Measurement, measure_scene
from ..scene.model import Scene
from .analysis_dock import AnalysisDock
from .jobs import Worker
from .style import LABEL_RGB, MEASURE_AREA_RGB, MEASURE_LINE_RGB, measure_pen

#: How often the dock shows the running measurement's progress.
PROGRESS_MS = 100


class AnalysisPanel(QtCore.QObject):
    """The Analysis dock of one :class:`~.main_window.MainWindow`."""

    measured = QtCore.Signal(object)

    def __init__(self, window: QtWidgets.QMainWindow) -> None:
        super().__init__(window)
        self.window = window
        self.scene: Scene | None = None
        self.dock: QtWidgets.QDockWidget | None = None
        self.widget: AnalysisDock | None = None
        self.area_roi: pg.PolyLineROI | None = None
        self.line_roi: pg.LineSegmentROI | None = None
        self.measurement: Measurement | None = None
        self._worker: Worker | None = None
        self._again = False
        self._cancel = False
        self._progress: tuple[int, int] | None = None
        self._timer = QtCore.QTimer(self)
        self._timer.setInterval(PROGRESS_MS)
        self._timer.timeout.connect(self._show_progress)

    def handlers(self) -> dict[str, Callable]:
        return {"analysis": self.show}

    @property
    def visible(self) -> bool:
        return self.dock is not None and self.dock.isVisible()

    @property
    def running(self) -> bool:
        return self._worker is not None

    def set_session(self, session, editor) -> None:
        """A new scene: the area and line go back to its defaults, and it is measured."""
        self.scene = session.scene
        editor.events.history_changed.connect(lambda _: self.schedule())
        if self.dock is not None:
            self.reset_area()

    # -- showing ------------------------------------------------------------------------------
    def show(self, visible: bool) -> None:
        """Open or close the dock (and the area and line in the spatial view)."""
        if visible and self.dock is None:
            self._build()
            self.reset_area()
        if self.dock is not None:
            self.dock.setVisible(visible)
            if visible:
                self.dock.raise_()
            for roi in (self.area_roi, self.line_roi):
                roi.setVisible(visible)
        if visible:
            self.schedule()

    def _build(self) -> None:
        self.widget = AnalysisDock()
        self.widget.time_dragged.connect(self.window.set_time)
        self.widget.cancel_clicked.connect(self.cancel)
        self.widget.reset_clicked.connect(self.reset_area)
        self.widget.voronoi_toggled.connect(lambda _: self.schedule())
        dock = QtWidgets.QDockWidget("Analysis", self.window)
        dock.setObjectName("analysis")
        dock.setWidget(self.widget)
        dock.visibilityChanged.connect(self._dock_visibility)
        self.window.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, dock)
        # A tab beside the parameters: the plots get the full height of the window.
        parameters = self.window.findChild(QtWidgets.QDockWidget, "parameters")
        if parameters is not None:
            self.window.tabifyDockWidget(parameters, dock)
        self.dock = dock
        self.widget.set_time(self.window.current_time)

    def _dock_visibility(self, visible: bool) -> None:
        # The dock's close button unchecks the action and hides the area and line; a
        # dock only tabbed away is not hidden.
        if not visible and self.dock.isHidden() and self.window.actions["analysis"].isChecked():
            self.window.actions["analysis"].setChecked(False)

    def reset_area(self) -> None:
        """The scene's default area and line (see :mod:`crowdcage_app.analysis.geometry`)."""
        if self.scene is None or self.scene.n_points == 0:
            return
        area = default_area(self.scene)
        self.set_area(area, default_line(self.scene, area))

    def set_area(self, area: np.ndarray, line: np.ndarray) -> None:
        """Draw the measurement ``area`` ``(m, 2)`` and ``line`` ``(2, 2)`` and measure."""
        view = self.window.spatial
        for roi in (self.area_roi, self.line_roi):
            if roi is not None:
                view.removeItem(roi)
        handles = pg.mkPen(LABEL_RGB)
        self.area_roi = pg.PolyLineROI(area.tolist(), closed=True, movable=False,
                                       pen=measure_pen(MEASURE_AREA_RGB), handlePen=handles)
        self.line_roi = pg.LineSegmentROI(line.tolist(), movable=False,
                                          pen=measure_pen(MEASURE_LINE_RGB), handlePen=handles)
        for roi in (self.area_roi, self.line_roi):
            roi.setZValue(40)
            roi.sigRegionChangeFinished.connect(lambda _: self.schedule())
            roi.setVisible(self.visible)
            view.addItem(roi)
        self.schedule()

    def area(self) -> np.ndarray:
        """The drawn area's corners, ``(m, 2)`` float64 in metres."""
        return _corners(self.area_roi)

    def line(self) -> np.ndarray:
        """The drawn line's end points, ``(2, 2)`` float64 in metres."""
        return _corners(self.line_roi)

    def set_time(self, t: float) -> None:
        if self.widget is not None:
            self.widget.set_time(t)

    # -- measuring ----------------------------------------------------------------------------
    def schedule(self) -> None:
        """Measure the scene as it is now, once the running measurement (if any) ends."""
        if not self.visible or self.area_roi is None or self.scene is None:
            return
        if self._worker is not None:
            self._again = True
            self._cancel = True
            return
        self._start()

    def cancel(self) -> None:
        """Stop the running measurement at its next stage; the plots stay as they were."""
        self._again = False
        self._cancel = True

    def wait(self, timeout_ms: int = 60_000) -> None:
        """Run the event loop until no measurement runs (tests, scripts)."""
        from .waiting import wait_until

        wait_until(lambda: not self.running, timeout_ms)

    def _start(self) -> None:
        scene = self.scene.snapshot()
        area, line = self.area(), self.line()
        voronoi = self.widget.voronoi.isChecked()
        self._again = self._cancel = False
        self._progress = None

        def measure() -> Measurement:
            return measure_scene(scene, area, line, voronoi=voronoi, progress=self._report,
                                 cancelled=lambda: self._cancel)

        self._worker = Worker(measure, self)
        self._worker.finished.connect(self._finished)
        self.widget.set_running(True)
        self._timer.start()
        self._worker.start()

    def _report(self, done: int, total: int) -> None:
        self._progress = (done, total)        # from the worker: shown by the timer

    def _show_progress(self) -> None:
        if self._progress is not None:
            self.widget.set_progress(*self._progress)

    def _finished(self) -> None:
        worker, self._worker = self._worker, None
        worker.wait()
        worker.deleteLater()
        self._timer.stop()
        self.widget.set_running(False)
        if worker.error is not None and not self._cancel:   # cancelled: no error to show
            self.widget.show_error(f"cannot measure: {worker.error}")
        elif worker.result is not None:
            self.measurement = worker.result
            self.widget.show_measurement(worker.result)
            self.measured.emit(worker.result)
        if self._again:
            self.schedule()

    def close(self) -> None:
        """The window closes: let a running measurement end first."""
        self._again = False
        self._cancel = True
        if self._worker is not None:
            self._worker.wait()


def _corners(roi: pg.ROI) -> np.ndarray:
    """A ROI's handle positions in the view's coordinates, ``(k, 2)`` float64."""
    points = [roi.mapToParent(handle["item"].pos()) for handle in roi.handles]
    return np.array([[p.x(), p.y()] for p in points], dtype=np.float64)
