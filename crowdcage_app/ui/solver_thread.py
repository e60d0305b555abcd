"""The drag solver thread: one worker owns the gesture's solve, the UI never waits for it.

The UI thread sends requests and returns at once; the worker handles them in order
of importance: a new gesture (``session.begin_drag``: MVC of the mesh, interaction
terms, factorisation) first, then the *newest* handle targets (moves that arrived
while it was busy are dropped: the newest positions win), then the end of the
gesture.  Each result carries its gesture and request numbers, so the UI can drop
results of a cancelled gesture or older than one it already shows.

A move names the enclosed points whose new positions the UI will draw (``rows``): a
preview computes only those, a few percent of a big cage's points, since the spatial
view draws paths decimated during a drag.  The full update product of every enclosed
point is left to the commit.

Previews are paced by the UI: after sending one, the worker solves the next targets,
or snaps back on release, only once the UI says it has drawn it
(:meth:`SolverThread.shown`).  A preview the UI has no time to draw would be thrown
away, and on a small machine the worker's numpy and Python work takes the CPU, the
memory bandwidth and the GIL the UI needs to draw.  The UI says so right after handing
the preview to the views, so the next solve runs while the view paints.

The worker also commits: on release it runs the snapback and ``session.apply_drag``
(one undo step, the same as ``session.release``), so the scene's change
notifications reach the UI thread as queued Qt signals (see :mod:`.scene_events`).
The UI starts no other edit while a gesture is in flight.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from PySide6 import QtCore

from ..edit.session import EditSession
from ..edit.handles import EditError
from ..scene.model import SceneError


@dataclass(frozen=True)
class SolveResult:
    """One answer of the worker.

    Attributes
    ----------
    gesture, request : int
        The gesture number and the newest move request this answers.
    kind : {"drag", "commit", "snap"}
        A preview of a move, the drag committed as it is, or the release
        (snapped back and committed).
    mesh : (n, 2) float64
        The cage's mesh vertices for the solve (the boundary first).
    points : (q, 2) float64
        Where the gesture's point handles and pins are for it, in the order of the
        handle specs (dragged, then pins).
    rows : (s,) int64
        For a preview, the positions in ``cage.point_indices`` of the enclosed points
        in ``values`` (those the move asked for); empty once committed.
    values : (s, 2) float64
        For a preview of a spatial cage, the exact new positions of those points for
        the solve; empty once committed (the scene holds them).
    timings : dict
        ``solve_ms``, ``update_ms`` and, for a release, ``snapback_ms``.
    info : dict
        For a release: the report of :meth:`EditSession.finish_drag` (the snapback
        ``method``, its ratio range and, for a spatial cage, ``landing``).
    """

    gesture: int
    request: int
    kind: str
    mesh: np.ndarray
    points: np.ndarray
    rows: np.ndarray
    values: np.ndarray
    timings: dict[str, float]
    info: dict[str, Any] = field(default_factory=dict)


def _ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


class SolverThread(QtCore.QThread):
    """Worker thread for drags; see the module docstring.

    Signals
    -------
    ready(int, object, object)
        The gesture's solve is set up (``begin_drag`` returned): its number, the
        dragged handles' start positions ``(h, 2)`` and the points that interactions
        cut by a spatial cage hold in place ``(q, 2)`` (empty for a temporal cage).
    solved(object)
        A :class:`SolveResult`.
    failed(int, str)
        The gesture number and a one-line reason; the gesture is over and the scene
        unchanged by it (unless an earlier commit of it had landed).
    """

    ready = QtCore.Signal(int, object, object)
    solved = QtCore.Signal(object)
    failed = QtCore.Signal(int, str)

    def __init__(self, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self._cv = threading.Condition()
        self._stop = False
        self._gesture_no = 0
        self._request_no = 0
        self._begin: tuple | None = None
        self._targets: tuple[int, np.ndarray, np.ndarray] | None = None
        self._finish: str | None = None
        self._unseen = False        # a preview was sent that the UI has not drawn yet
        self._busy = False
        # Owned by the worker thread:
        self._session: EditSession | None = None
        self._gesture = None        # the session's SpatialGesture or TemporalGesture
        self._boundary: np.ndarray | None = None
        self._watched: tuple[np.ndarray, Any] | None = None    # rows, their AffinePoints
        self._solve_ms = 0.0

    # -- requests (UI thread) ---------------------------------------------------------------
    def begin(self, session: EditSession, cage_id: str, handles: list[dict],
              pins: list[dict], model: str | None = None) -> int:
        """Start a gesture (handles and pins in script form, ``model`` as in
        :meth:`EditSession.begin_drag`); returns its number."""
        with self._cv:
            self._gesture_no += 1
            self._begin = (self._gesture_no, session, cage_id, handles, pins, model)
            self._targets, self._finish = None, None
            self._cv.notify()
            return self._gesture_no

    def move(self, targets: np.ndarray, rows: np.ndarray) -> int:
        """New targets ``(h, 2)`` for the dragged handles; returns the request number.

        ``rows (s,)``: positions in the spatial cage's ``point_indices`` of the points
        to preview (empty for none, and for a temporal cage); the worker keeps the
        selection of the rows while the same array comes back.
        """
        with self._cv:
            self._request_no += 1
            self._targets = (self._request_no,
                             np.asarray(targets, dtype=np.float64).reshape(-1, 2), rows)
            self._cv.notify()
            return self._request_no

    def finish(self, kind: str = "snap") -> None:
        """End the gesture after the newest move: ``"snap"`` (release) or ``"commit"``.

        ``"commit"`` applies the drag as it is and keeps the gesture for a later
        ``"snap"`` (an edit script's drag op followed by its release op).
        """
        if kind not in ("snap", "commit"):
            raise ValueError(f"finish: kind must be 'snap' or 'commit', got {kind!r}")
        with self._cv:
            self._finish = kind
            self._cv.notify()

    def shown(self) -> None:
        """The UI has drawn the last preview: the worker may solve the newest targets."""
        with self._cv:
            self._unseen = False
            self._cv.notify()

    def cancel(self) -> None:
        """Forget the gesture in flight; results still on their way are stale."""
        with self._cv:
            self._gesture_no += 1
            self._begin = self._targets = self._finish = None
            self._unseen = False
            self._cv.notify()

    @property
    def idle(self) -> bool:
        """Nothing queued and nothing running."""
        with self._cv:
            return not self._busy and self._begin is None and self._targets is None \
                and self._finish is None

    def has_gesture(self, cage_id: str) -> bool:
        """A gesture on ``cage_id`` is set up and not yet released."""
        gesture = self._gesture
        return gesture is not None and gesture.cage.id == cage_id

    def stop(self) -> None:
        """End the thread (after the step it is running) and wait for it."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        self.wait()

    # -- worker --------------------------------------------------------------------------
    def _next_step(self) -> str | None:
        """``"begin"``, ``"move"``, ``"finish"``, or None to wait (called locked)."""
        if self._begin is not None:
            return "begin"
        if self._unseen:
            return None                    # the UI is drawing the last preview
        if self._targets is not None:
            return "move"
        return "finish" if self._finish is not None else None

    def run(self) -> None:  # noqa: D102 - QThread entry point
        while True:
            with self._cv:
                while not self._stop and (step := self._next_step()) is None:
                    self._busy = False
                    self._cv.wait()
                if self._stop:
                    return
                self._busy = True
                number = self._gesture_no
                begin, targets, finish = self._begin, None, None
                self._begin = None
                if step == "begin":
                    self._unseen = False       # a new gesture: nothing of it is on screen
                elif step == "move":
                    targets, self._targets = self._targets, None
                else:
                    finish, self._finish = self._finish, None
            try:
                if begin is not None:
                    self._start(begin)
                elif targets is not None:
                    self._move(number, *targets)
                else:
                    self._end(number, finish)
            except SceneError as exc:
                self._gesture = None
                self.failed.emit(number, str(exc))
            except Exception as exc:  # noqa: BLE001 - an escaping error would end the thread
                self._gesture = None
                self.failed.emit(number, f"internal error ({type(exc).__name__}: {exc})")

    def _start(self, begin: tuple) -> None:
        number, session, cage_id, handles, pins, model = begin
        self._gesture = self._watched = None
        self._session = session
        gesture = session.begin_drag(cage_id, handles, pins, model)
        self._gesture, self._boundary = gesture, gesture.now.copy()
        self._points = np.array([h["point"] for h in list(handles) + list(pins) if "point" in h],
                                dtype=np.float64).reshape(-1, 2)
        self.ready.emit(number, gesture.dragged_start.copy(), gesture.held_by.copy())

    def _move(self, number: int, request: int, targets: np.ndarray, rows: np.ndarray) -> None:
        if self._gesture is None:
            return
        start = time.perf_counter()
        self._boundary = self._gesture.solve(targets)
        self._solve_ms = _ms(start)
        start = time.perf_counter()
        values = self._preview_values(rows)
        with self._cv:
            self._unseen = number == self._gesture_no     # a cancelled gesture's is not drawn
        self.solved.emit(SolveResult(number, request, "drag",
                                     *self._shapes(self._gesture, self._boundary), rows, values,
                                     {"solve_ms": self._solve_ms, "update_ms": _ms(start)}))

    def _shapes(self, gesture: Any, unknowns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mesh and the point handles' positions of a gesture for its unknowns."""
        return gesture.mesh(unknowns), gesture.follow(self._points, unknowns)

    def _preview_values(self, rows: np.ndarray) -> np.ndarray:
        """``(s, 2)`` new positions of the enclosed points ``rows`` for the solved boundary.

        ``gesture.values`` restricted to ``rows``: the same affine map of the boundary.
        """
        if not len(rows):
            return np.zeros((0, 2))
        if self._watched is None or self._watched[0] is not rows:
            self._watched = (rows, self._gesture.enclosed.take(rows))
        return self._watched[1](self._boundary)

    def _end(self, number: int, kind: str) -> None:
        gesture, session = self._gesture, self._session
        if gesture is None:
            raise EditError("the cage is not being dragged: drag it before a release")
        timings: dict[str, float] = {"solve_ms": self._solve_ms}
        if kind == "snap":
            self._gesture = None
        start = time.perf_counter()
        info = session.finish_drag(gesture, snap=kind == "snap")
        timings["update_ms"] = _ms(start) - info.get("snapback_ms", 0.0)
        if "snapback_ms" in info:
            timings["snapback_ms"] = info["snapback_ms"]
        self.solved.emit(SolveResult(number, self._request_no, kind,
                                     *self._shapes(gesture, gesture.solution),
                                     np.zeros(0, dtype=np.int64), np.zeros((0, 2)), timings, info))
