"""Handle drags: cage item signals -> solver thread -> live preview -> one undo step.

Mouse moves go to the :class:`~.solver_thread.SolverThread` and return at once.  Each
result is drawn as a preview (the solved cage and its moved paths, nothing in the
scene yet) and the solver is told so, which paces its next solve to what the view
can show; results of a cancelled gesture, or older than the one shown, are dropped.
On release the worker ends the drag through ``session.finish_drag`` (as
``session.release`` does), so one drag is one undo step.  Esc cancels: the preview
goes and the scene was never touched.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6 import QtCore

from ..edit.session import mouse_path
from ..edit.frame_bounds import landing_summary
from .cage_item import Handle
from .editor import Editor
from .solver_thread import SolveResult, SolverThread
from .waiting import wait_until


class DragController(QtCore.QObject):
    """Drives the drags of ``editor``'s cage layers through ``solver``.

    Signals
    -------
    previewed(int)
        A move result (its request number) is drawn.
    finished(str)
        A gesture on this cage ended (committed, cancelled or failed).
    released(str)
        After ``finished``: the gesture on this cage was released, snapped back and
        committed.
    stats(str)
        A status line of the last solve, update, snapback times and frame counts.
    """

    previewed = QtCore.Signal(int)
    finished = QtCore.Signal(str)
    released = QtCore.Signal(str)
    stats = QtCore.Signal(str)

    def __init__(self, editor: Editor, solver: SolverThread,
                 parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.editor, self.solver = editor, solver
        self.enabled = True          # the Select/Drag tool is on
        self.gesture: int | None = None
        self.cage_id: str | None = None
        self.start: np.ndarray | None = None   # the dragged handles' start (from the worker)
        self._committed: tuple[int, str] | None = None   # a script's drag awaiting release
        self._interior: list[int] = []   # interior handles of a mouse gesture, in spec order
        self._shown = 0
        self._shown_request = 0
        self.last_request = 0
        self._requests = 0
        self._frames = 0
        self._preview_ms = 0.0
        for layer in editor.layers.values():
            layer.drag_started.connect(self._started)
            layer.drag_moved.connect(self._moved)
            layer.drag_finished.connect(self._finished)
            layer.drag_cancelled.connect(self._cancelled)
        solver.ready.connect(self._ready)
        solver.solved.connect(self._solved)
        solver.failed.connect(self._failed)

    def close(self) -> None:
        """Disconnect from the solver (the editor is going away)."""
        self.solver.ready.disconnect(self._ready)
        self.solver.solved.disconnect(self._solved)
        self.solver.failed.disconnect(self._failed)
        if self.gesture is not None:
            self.solver.cancel()

    @property
    def active(self) -> bool:
        """A gesture is in flight (moving, or waiting for its release to commit)."""
        return self.gesture is not None

    # -- gesture (handle specs in script form) -------------------------------------------------
    def begin(self, cage_id: str, handles: list[dict], pins: list[dict],
              model: str | None = None) -> bool:
        """Start a gesture; False when another gesture or a job is running.

        ``model``: the drag model (default the parameters').
        """
        if self.active or self.editor.jobs.busy:
            return False
        self.cage_id = cage_id
        self.start = None
        self._committed = None
        self._interior = []
        self._shown = self._requests = 0
        self.gesture = self.solver.begin(self.editor.session, cage_id, handles, pins, model)
        # A temporal drag's moved times show in the tracks once committed; an unknown
        # cage fails in the worker, with its message.
        cage = next((c for c in self.editor.scene.cages if c.id == cage_id), None)
        if cage is not None and cage.space == "spatial":
            self.editor.spatial.begin_preview(cage.point_indices)
        return True

    def move(self, targets) -> None:
        """New handle targets ``(h, 2)``; :attr:`last_request` becomes their request number."""
        if self.active:
            self._requests += 1
            targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
            self.last_request = self.solver.move(targets, self.editor.spatial.preview_rows)

    def release(self, kind: str = "snap") -> None:
        if self.active:
            self.solver.finish(kind)

    def cancel(self) -> None:
        """Drop the gesture and its preview; the scene was not touched."""
        if self.active:
            self.solver.cancel()
            self._drop_preview()
            self._end()

    def wait(self, until, timeout_ms: int = 60_000) -> None:
        """Run the event loop until ``until()`` is true (edit scripts, benchmarks)."""
        wait_until(until, timeout_ms)

    def drive(self, cage_id: str, handles: list[dict], pins: list[dict], frames: int = 10,
              model: str | None = None) -> None:
        """An edit script's drag op: the mouse path in ``frames`` moves, then commit.

        Each move waits for its result, so the solves are those of ``session.drag``
        and the scene ends up the same.
        """
        if not self.begin(cage_id, handles, pins, model):
            return
        number = self.gesture
        self.wait(lambda: self.start is not None or self.gesture != number)
        targets = np.array([h["to"] for h in handles], dtype=np.float64).reshape(-1, 2)
        for k, moved in enumerate(mouse_path(self.start, targets, frames), start=1):
            if self.gesture != number:
                return
            self.move(moved)
            self.wait(lambda k=k: self._shown >= k or self.gesture != number)
        self.release("commit")
        self.wait(lambda: self.gesture != number)
        if self.solver.has_gesture(cage_id):
            self._committed = (number, cage_id)

    def drive_release(self, cage_id: str) -> bool:
        """An edit script's release op after its drag op; False if none is pending."""
        if self._committed is None or self._committed[1] != cage_id or self.active:
            return False
        (self.gesture, self.cage_id), self._committed = self._committed, None
        number = self.gesture
        self.release("snap")
        self.wait(lambda: self.gesture != number)
        return True

    # -- mouse ---------------------------------------------------------------------------------
    def _started(self, cage_id: str, handle: Handle) -> None:
        if not self.enabled:
            return
        layer = self._layer(cage_id)
        handles, pins = layer.handle_specs(cage_id, handle,
                                           layer.items[cage_id].handle_position(handle))
        if self.begin(cage_id, handles, pins):
            self._interior = layer.point_handles(cage_id, handle)

    def _moved(self, cage_id: str, handle: Handle, pos) -> None:
        if cage_id == self.cage_id:
            self.move([pos])

    def _finished(self, cage_id: str, handle: Handle, pos) -> None:
        if cage_id == self.cage_id:
            self.move([pos])
            self.release("snap")

    def _cancelled(self, cage_id: str, handle: Handle) -> None:
        if cage_id == self.cage_id:
            self.cancel()

    # -- results ---------------------------------------------------------------------------------
    def _ready(self, number: int, start, held) -> None:
        if number == self.gesture:
            self.start = np.asarray(start)
            self.editor.spatial.show_held(held)

    def _solved(self, result: SolveResult) -> None:
        if result.gesture != self.gesture:
            return                        # a cancelled gesture's late answer
        if result.kind == "drag":
            if result.request <= self._shown_request:
                self.solver.shown()
                return                    # older than what is on screen
            self._shown_request = result.request
            start = time.perf_counter()
            self._layer(self.cage_id).preview(self.cage_id, result.mesh,
                                              self._interior_points(result))
            self.editor.spatial.preview_points(result.rows, result.values)
            self._preview_ms = (time.perf_counter() - start) * 1e3
            self.solver.shown()           # the next solve runs while the view paints
            self._shown += 1
            self.previewed.emit(result.request)
            self._report(result)
            return
        self._report(result)
        cage_id = self.cage_id
        if self._interior:
            self._layer(cage_id).place_interior(
                cage_id, self._interior_points(result),
                self.editor.session.cage(cage_id).current_boundary)
        self._end()
        if result.kind == "snap":
            self.released.emit(cage_id)

    def _interior_points(self, result: SolveResult) -> dict:
        """Interior handle index -> its position in ``result`` (mouse gestures only)."""
        return dict(zip(self._interior, result.points)) if self._interior else {}

    def _failed(self, number: int, message: str) -> None:
        if number == self.gesture:
            self._drop_preview()
            self._end()
            self.editor.error.emit("Cannot drag", message)

    def _drop_preview(self) -> None:
        self.editor.spatial.refresh_points()
        self._layer(self.cage_id).restore(self.cage_id)

    def _end(self) -> None:
        """The gesture is over; a commit redraws through the scene's change signal."""
        cage_id, self.gesture, self.cage_id = self.cage_id, None, None
        self.editor.spatial.show_held(np.zeros((0, 2)))
        self.finished.emit(cage_id)

    def _report(self, result: SolveResult) -> None:
        t = result.timings
        text = (f"solve {t.get('solve_ms', 0):.1f} ms · update {t.get('update_ms', 0):.1f} ms · "
                f"preview {self._preview_ms:.1f} ms · {self._shown} frames shown of "
                f"{self._requests} moves")
        if "snapback_ms" in t:
            lo, hi = result.info.get("edge_ratio_range") or result.info["interval_ratio_range"]
            text += (f" · snapback {t['snapback_ms']:.0f} ms ({result.info['method']}, "
                     f"ratios {lo:.2f}-{hi:.2f})")
        self.stats.emit(text)
        if "landing" in result.info:
            self.editor.message.emit(landing_summary(result.info))

    def _layer(self, cage_id: str):
        space = self.editor.session.cage(cage_id).space
        return self.editor.layers[space]
