"""GUI benchmark: how fast a drag looks on a Table 2 crowd, measured offscreen.

:func:`run_gui_bench` opens the editor on ``samples.table2(row)`` (by default row
(d): 600 characters, 230,600 path points), lassoes one cage around everyone and drags a boundary handle
with real mouse events sent to the spatial view every :data:`MOVE_INTERVAL_MS`, as a
pointer moving at 60 Hz would.  It measures

- ``latency_ms``: for each mouse move, the time until the spatial view has repainted
  a preview that includes it (a newer move's preview counts: moves are coalesced);
  the median and the 90th percentile over all moves.  The moves sent while the
  gesture is still being set up (``begin_ms``) wait for that;
- ``live_latency_ms``: the same over the moves sent once the drag is live (after its
  first preview is on screen): what each move costs while dragging;
- ``fps``: repainted preview frames per second of dragging;
- ``ui_blocked_ms``: the longest gap between the beats of a 5 ms heartbeat timer
  from the press to the committed release: the longest time the UI thread was busy;
- ``release_ms``: from the release to the snapped-back result on screen.

Targets: ``fps >= 30`` and ``ui_blocked_ms <= 50``.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

MOVE_INTERVAL_MS = 16
MOVES = 60
HEARTBEAT_MS = 5
SETTLE_MS = 50     # after the release: time for the last redraws


def _app():
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtWidgets
    return QtWidgets.QApplication.instance() or QtWidgets.QApplication([])


def run_gui_bench(repeat: int = 3, moves: int = MOVES, row: str = "d") -> dict:
    """Run ``repeat`` drags of ``moves`` mouse moves each on Table 2 row ``row``;
    returns the figures (ms, fps).

    Returns
    -------
    dict
        ``scene``, ``points``, ``cage_vertices``, ``repeat``, ``moves``, and the medians
        over the drags of ``latency_ms``, ``latency_p90_ms``, ``live_latency_ms``,
        ``live_latency_p90_ms`` (NaN when no move was sent after the set-up), ``fps``,
        ``release_ms``, plus the worst ``ui_blocked_ms`` and the first drag's
        ``begin_ms`` (press to the first preview, the gesture's set-up).
    """
    app = _app()
    from PySide6 import QtCore

    from ..scene.samples import TABLE2, table2
    from .main_window import MainWindow

    scene = table2(row)
    with tempfile.TemporaryDirectory() as state:
        window = MainWindow(scene, None, state=Path(state))
        errors: list[str] = []
        window.editor.error.disconnect(window.show_error)     # no message boxes: report
        window.editor.error.connect(lambda title, text: errors.append(text))
        window.resize(1280, 860)
        window.show()
        app.processEvents()
        x0, y0, x1, y1 = scene.extent()
        window.editor.lasso("spatial", np.array([[x0 - 1, y0 - 1], [x1 + 1, y0 - 1],
                                                 [x1 + 1, y1 + 1], [x0 - 1, y1 + 1]]))
        window.jobs.wait()
        app.processEvents()
        cage_id = scene.cages[0].id
        runs = []
        for k in range(repeat):
            runs.append(_drag_once(app, window, cage_id, moves, sign=(-1) ** k))
            if errors:
                window.dirty = False
                window.close()
                raise RuntimeError(f"the benchmark drag failed: {errors[0]}")
        window.dirty = False
        window.close()
        app.processEvents()
    QtCore.QCoreApplication.processEvents()
    return {"scene": f"table2_{row}", "points": scene.n_points,
            "cage_vertices": TABLE2[row]["cage_vertices"], "repeat": repeat, "moves": moves,
            **{key: _median(r[key] for r in runs)
               for key in ("latency_ms", "latency_p90_ms", "live_latency_ms",
                           "live_latency_p90_ms", "fps", "release_ms")},
            "ui_blocked_ms": max(r["ui_blocked_ms"] for r in runs),
            "begin_ms": runs[0]["begin_ms"]}


class _PaintClock:
    """Times the end of every paint of a widget (an event filter that paints itself)."""

    def __init__(self, widget) -> None:
        from PySide6 import QtCore

        clock = self

        class Filter(QtCore.QObject):
            def eventFilter(self, obj, event):  # noqa: N802 - Qt API
                if event.type() != QtCore.QEvent.Type.Paint:
                    return False
                obj.removeEventFilter(self)
                QtCore.QCoreApplication.sendEvent(obj, event)
                obj.installEventFilter(self)
                clock.painted.append((time.perf_counter(), clock.shown))
                return True

        self.painted: list[tuple[float, int]] = []   # (time, newest request shown then)
        self.shown = 0
        self.widget = widget
        self.filter = Filter()
        widget.installEventFilter(self.filter)

    def close(self) -> None:
        self.widget.removeEventFilter(self.filter)


def _drag_once(app, window, cage_id: str, moves: int, sign: int) -> dict:
    from PySide6 import QtCore, QtGui, QtWidgets

    from .waiting import wait_until

    view = window.spatial
    item = window.editor.layers["spatial"].items[cage_id]
    m = len(item.cage.boundary)
    vertex = int(np.argmax(item.vertices[:m, 1]))           # the top-most boundary vertex
    hx, hy = item.vertices[vertex]
    box = view.getViewBox()

    def pixel(x: float, y: float) -> QtCore.QPointF:
        return QtCore.QPointF(view.mapFromScene(box.mapViewToScene(QtCore.QPointF(x, y))))

    def send(kind, pos, button, buttons) -> None:
        vp = view.viewport()
        event = QtGui.QMouseEvent(kind, pos, QtCore.QPointF(vp.mapToGlobal(pos.toPoint())),
                                  button, buttons, QtCore.Qt.KeyboardModifier.NoModifier)
        QtWidgets.QApplication.sendEvent(vp, event)

    left, none = QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.MouseButton.NoButton
    ev = QtCore.QEvent.Type
    clock = _PaintClock(view.viewport())
    drags = window.drags
    previews: list[int] = []
    drags.previewed.connect(previews.append)

    def shown(request: int) -> None:
        clock.shown = request
    drags.previewed.connect(shown)
    beats: list[float] = []
    heartbeat = QtCore.QTimer()
    heartbeat.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
    heartbeat.setInterval(HEARTBEAT_MS)
    heartbeat.timeout.connect(lambda: beats.append(time.perf_counter()))
    start = pixel(hx, hy)
    send(ev.MouseMove, start, none, none)
    app.processEvents()
    time.sleep(0.012)
    sent: list[tuple[float, int]] = []     # (time, request number the move became)
    heartbeat.start()
    t_press = time.perf_counter()
    send(ev.MouseButtonPress, start, left, left)
    done = {"moves": 0, "released": None}
    amplitude = 0.25 * min(view.width(), view.height())

    def next_move() -> None:
        k = done["moves"] + 1
        if k > moves:
            mover.stop()
            done["released"] = time.perf_counter()
            send(ev.MouseButtonRelease, pos_of(moves), left, none)
            return
        done["moves"] = k
        before = drags.last_request
        send(ev.MouseMove, pos_of(k), none, left)
        if drags.last_request > before:
            sent.append((time.perf_counter(), drags.last_request))

    def pos_of(k: int) -> QtCore.QPointF:
        a = k / moves
        return start + QtCore.QPointF(sign * amplitude * a, -amplitude * np.sin(np.pi * a))

    mover = QtCore.QTimer()
    mover.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
    mover.setInterval(MOVE_INTERVAL_MS)
    mover.timeout.connect(next_move)
    mover.start()
    drags.wait(lambda: done["released"] is not None and not drags.active, timeout_ms=120_000)
    # Let the committed scene's redraws happen; the event loop runs (and the heartbeat
    # beats) meanwhile: a sleep here would count as the editor blocking the UI.
    wait_until(lambda: False, SETTLE_MS)
    t_end = clock.painted[-1][0] if clock.painted else time.perf_counter()
    heartbeat.stop()
    clock.close()
    drags.previewed.disconnect(previews.append)
    drags.previewed.disconnect(shown)

    first = next((t for t, newest in clock.painted if newest), t_end)
    latencies = _latencies(sent, clock.painted)
    live = [ms for t_sent, ms in latencies if t_sent >= first]
    frames = sorted({newest for t, newest in clock.painted if t <= done["released"] and newest})
    span = max(done["released"] - first, 1e-9)
    stamps = np.array([t_press] + [b for b in beats if b <= t_end] + [t_end])
    gaps = np.diff(stamps)
    return {**_spread("latency", [ms for _, ms in latencies]), **_spread("live_latency", live),
            "fps": len(frames) / span, "ui_blocked_ms": float(gaps.max() * 1e3),
            "release_ms": (t_end - done["released"]) * 1e3,
            "begin_ms": (first - t_press) * 1e3}


def _latencies(sent: list[tuple[float, int]], painted: list[tuple[float, int]]
               ) -> list[tuple[float, float]]:
    """``(time sent, ms until a paint showed it or a newer move)`` of each move."""
    out = []
    for t_sent, request in sent:
        after = [t for t, newest in painted if t >= t_sent and newest >= request]
        if after:
            out.append((t_sent, (after[0] - t_sent) * 1e3))
    return out


def _spread(name: str, values: list[float]) -> dict[str, float]:
    """``name_ms`` and ``name_p90_ms``: median and 90th percentile, NaN without values."""
    if not values:
        return {f"{name}_ms": float("nan"), f"{name}_p90_ms": float("nan")}
    return {f"{name}_ms": statistics.median(values),
            f"{name}_p90_ms": float(np.percentile(values, 90))}


def _median(values) -> float:
    """Median of the values that are not NaN (NaN if none is)."""
    kept = [v for v in values if v == v]
    return statistics.median(kept) if kept else float("nan")


def main() -> int:
    """``python -m crowdcage_app.ui.bench_gui``: print the figures as JSON."""
    import json
    print(json.dumps(run_gui_bench(), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
