"""Garbage collection on the UI thread only.

Python's collector runs on whichever thread happens to allocate past its threshold.
When that is a worker thread (the solver, the pose worker, an analysis or a job) and
the garbage holds Qt widgets (a closed window, a replaced plot), the widget's deletion
waits for the UI thread while the UI thread waits for the worker's interpreter lock:
the editor hangs. pyqtgraph's ``GarbageCollector`` solves it the same way: automatic
collection is switched off and a timer on the UI thread collects instead.
"""

from __future__ import annotations

import gc

from PySide6 import QtCore, QtWidgets

INTERVAL_MS = 500

_collector: "UiThreadCollector | None" = None


class UiThreadCollector(QtCore.QObject):
    """Collect garbage from a UI-thread timer instead of wherever it falls due.

    Each tick collects the oldest generation whose count passed its threshold, as
    the automatic collector would have done, so a tick costs nothing when there is
    no garbage to speak of.
    """

    def __init__(self, parent: QtCore.QObject) -> None:
        super().__init__(parent)
        self._timer = QtCore.QTimer(self)
        self._timer.setInterval(INTERVAL_MS)
        self._timer.timeout.connect(self.check)
        gc.disable()
        self._timer.start()

    def check(self) -> None:
        """Run the collection that is due, if any (UI thread)."""
        thresholds = gc.get_threshold()
        counts = gc.get_count()
        for generation in (2, 1, 0):
            if counts[generation] > thresholds[generation]:
                gc.collect(generation)
                return


def collect_on_ui_thread() -> UiThreadCollector:
    """Install the application's collector once; later calls return the same one.

    Needs a running ``QApplication`` (the collector lives as long as it does).
    """
    global _collector
    if _collector is None:
        app = QtWidgets.QApplication.instance()
        if app is None:
            raise RuntimeError("collect_on_ui_thread needs a QApplication")
        _collector = UiThreadCollector(app)
    return _collector
