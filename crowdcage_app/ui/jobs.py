"""Long work off the UI thread: building a big cage, importing, loading, saving.

:meth:`JobRunner.run` starts one function on a worker thread and returns at once.  If
it is still running after :data:`SHOW_AFTER_MS`, a window-modal progress dialog with a
Cancel button appears.  The result comes back on the UI thread: ``done(result)``,
``failed(message)`` for a :class:`SceneError` (the one-line reason), or, when the
user cancelled, ``cancelled(result)``: a Python thread cannot be stopped midway, so a
cancelled job runs to its end and its result is then dropped or taken back.  An edit
is a prepared one (``session.prepare_*``) that is never committed; a loaded scene is
dropped, a written file removed.  One job runs at a time; :attr:`busy` tells the
tools to wait.  A job that knows how far it is calls :meth:`JobRunner.report` from its
thread, and the dialog shows a bar instead of a busy indicator.
"""

from __future__ import annotations

from typing import Any, Callable

from PySide6 import QtCore, QtWidgets

from ..scene.model import SceneError
from .waiting import wait_until

SHOW_AFTER_MS = 300
#: How often the dialog shows the progress a job reports.
PROGRESS_MS = 100
#: Steps of the progress bar.
PROGRESS_STEPS = 1000


class Worker(QtCore.QThread):
    """Runs ``fn()`` once on its own thread; afterwards ``result`` holds what it returned,
    or ``error`` one line: a :class:`SceneError`'s message, or an internal error."""

    def __init__(self, fn: Callable[[], Any], parent: QtCore.QObject) -> None:
        super().__init__(parent)
        self.fn = fn
        self.result: Any = None
        self.error: str | None = None

    def run(self) -> None:  # noqa: D102 - QThread entry point
        try:
            self.result = self.fn()
        except SceneError as exc:
            self.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - reported in the UI, never lost in a thread
            self.error = f"internal error ({type(exc).__name__}: {exc})"


class JobRunner(QtCore.QObject):
    """Runs one function at a time on a worker thread, with a cancellable progress dialog.

    Parameters
    ----------
    window : QWidget
        Parent of the progress dialog (it blocks input to this window while shown).
    """

    finished = QtCore.Signal()

    def __init__(self, window: QtWidgets.QWidget) -> None:
        super().__init__(window)
        self.window = window
        self._worker: Worker | None = None
        self._dialog: QtWidgets.QProgressDialog | None = None
        self._cancelled = False
        self._callbacks: tuple = ()
        self._progress: tuple[float, float] | None = None
        self._progress_timer = QtCore.QTimer(self)
        self._progress_timer.setInterval(PROGRESS_MS)
        self._progress_timer.timeout.connect(self._show_progress)

    @property
    def busy(self) -> bool:
        return self._worker is not None

    @property
    def cancelled(self) -> bool:
        """The running job was cancelled: a job that polls this can stop early."""
        return self._cancelled

    def run(self, label: str, fn: Callable[[], Any], done: Callable[[Any], None],
            failed: Callable[[str], None], cancelled: Callable[[Any], None] | None = None
            ) -> bool:
        """Start ``fn()`` off the UI thread; False (and nothing starts) when busy."""
        if self.busy:
            return False
        self._cancelled = False
        self._progress = None
        self._callbacks = (done, failed, cancelled)
        self._worker = Worker(fn, self)
        self._worker.finished.connect(self._finished)
        dialog = QtWidgets.QProgressDialog(label, "Cancel", 0, 0, self.window)
        dialog.setWindowTitle("CrowdCage")
        dialog.setWindowModality(QtCore.Qt.WindowModality.WindowModal)
        dialog.setMinimumDuration(0)
        dialog.setAutoReset(False)
        dialog.setAutoClose(False)
        dialog.canceled.connect(self.cancel)
        dialog.hide()
        self._dialog = dialog
        QtCore.QTimer.singleShot(SHOW_AFTER_MS, self._show_dialog)
        self._progress_timer.start()
        self._worker.start()
        return True

    def report(self, done: float, total: float) -> None:
        """How far the running job is; safe to call from the job's thread."""
        self._progress = (float(done), float(total))

    @property
    def progress(self) -> tuple[int, int] | None:
        """The progress dialog's bar: ``(value, maximum)``; None without one or no bar."""
        if self._dialog is None or self._dialog.maximum() == 0:
            return None
        return self._dialog.value(), self._dialog.maximum()

    def _show_progress(self) -> None:
        progress, dialog = self._progress, self._dialog
        if progress is None or dialog is None or not progress[1] > 0:
            return
        dialog.setMaximum(PROGRESS_STEPS)
        dialog.setValue(round(PROGRESS_STEPS * min(max(progress[0] / progress[1], 0.0), 1.0)))

    def cancel(self) -> None:
        """Cancel the running job: the UI moves on now, its effect is undone at its end."""
        if self.busy:
            self._cancelled = True
            self._close_dialog()

    def wait(self, timeout_ms: int = 120_000) -> None:
        """Run the event loop until no job runs (edit scripts, tests)."""
        wait_until(lambda: not self.busy, timeout_ms)

    def _show_dialog(self) -> None:
        if self._dialog is not None and self.busy and not self._cancelled:
            self._dialog.show()

    def _close_dialog(self) -> None:
        if self._dialog is not None:
            # Its Cancel button hides the dialog before telling us: it was shown then too.
            shown = self._dialog.isVisible() or self._dialog.wasCanceled()
            self._dialog.canceled.disconnect(self.cancel)
            self._dialog.close()
            self._dialog.deleteLater()
            self._dialog = None
            if shown:                 # give the keyboard (and its shortcuts) back
                self.window.activateWindow()

    def _finished(self) -> None:
        worker, self._worker = self._worker, None
        self._progress_timer.stop()
        self._close_dialog()
        done, failed, cancelled = self._callbacks
        worker.wait()
        worker.deleteLater()
        if worker.error is not None:
            if not self._cancelled:
                failed(worker.error)
        elif self._cancelled:
            if cancelled is not None:
                cancelled(worker.result)
        else:
            done(worker.result)
        self.finished.emit()
