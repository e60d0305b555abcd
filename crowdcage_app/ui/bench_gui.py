"""GUI benchmark: how fast a drag looks on a Table 2 crowd, measured offscreen.

:func:`run_gui_bench` opens the editor on ``samples.table2(row)`` (by default row
(d): 600 characters, 230,600 path points), lassoes one cage around everyone and drags a
boundary handle with real mouse events sent to the spatial view every
:data:`MOVE_INTERVAL_MS`, as a pointer moving at 60 Hz would.  While the gesture is set
up the pointer goes out and back along the first half of its path; once the first
preview is on screen it takes ``moves`` moves to the path's end (a big cage's set-up
can outlast a short drag, and the release must snap back from afar).  It measures

- ``latency_ms``: for each mouse move, the time until the spatial view has repainted
  a preview that includes it (a newer move's preview counts: moves are coalesced);
  the median and the 90th percentile over all moves.  The moves sent while the
  gesture is still being set up (``begin_ms``) wait for that;
- ``live_latency_ms``: the same over the moves sent once the drag is live (after its
  first preview is on screen): what each move costs while dragging;
- ``fps``: repainted preview frames per second from the first preview to the release;
- ``ui_blocked_ms``: the longest gap between the beats of a 5 ms heartbeat timer
  from the press to the committed release: the longest time the UI thread was busy;
- ``release_ms``: from the release to the snapped-back result on screen;
- ``pan_fps`` and ``zoom_fps``: frames a second of the view moved by program, each
  step timed until the view has repainted it: :data:`PAN_STEPS` pans to the right by
  :data:`PAN_STEP` of the view's width at each of :data:`ZOOMS` (the whole crowd, an
  eighth of it, a sixtieth), and a zoom from the whole crowd to the sixtieth and back
  in steps of :data:`ZOOM_STEP`; the slowest of the pans, and the zoom's mean (it
  groups the paths at each new level of detail once).  ``zoom_worst_ms`` is its
  longest frame.

Targets (:func:`gui_targets`, issue 16): ``fps >= 30``, ``live_latency_ms <= 50``,
``ui_blocked_ms <= 100`` (50 on row d), ``begin_ms <= 1000``, ``release_ms <= 1500``,
``pan_fps >= 30`` and ``zoom_fps >= 30``.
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
SETUP_MOVES = 600  # a drag whose set-up shows no preview within this many moves ends
ZOOMS = (1.0, 1 / 8, 1 / 60)   # views for the pans: these fractions of the crowd's width
PAN_STEPS = 30
PAN_STEP = 0.05    # of the view's width: the pans cross the culled margin
ZOOM_STEP = 1.1    # the view's width changes by this factor a frame


def _app():
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtWidgets
    return QtWidgets.QApplication.instance() or QtWidgets.QApplication([])


def run_gui_bench(repeat: int = 3, moves: int = MOVES, row: str = "d") -> dict:
    """Run ``repeat`` drags of ``moves`` live mouse moves each on Table 2 row ``row``,
    then the pans and zooms; returns the figures (ms, fps).

    Returns
    -------
    dict
        ``scene``, ``points``, ``cage_vertices``, ``repeat``, ``moves``, and the medians
        over the drags of ``latency_ms``, ``latency_p90_ms``, ``live_latency_ms``,
        ``live_latency_p90_ms`` (NaN when no move was sent after the set-up), ``fps``,
        ``release_ms``, plus the worst ``ui_blocked_ms``, the first drag's
        ``begin_ms`` (press to the first preview, the gesture's set-up) and the
        later drags' ``begin_again_ms`` (the cage's weights made already; NaN for one
        drag), then
        ``pan_fps``, ``zoom_fps``, ``zoom_worst_ms`` (:func:`_pan_and_zoom`, once) and
        ``targets`` (:func:`gui_targets`).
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
        view = _pan_and_zoom(app, window)
        window.dirty = False
        window.close()
        app.processEvents()
    QtCore.QCoreApplication.processEvents()
    out = {"scene": f"table2_{row}", "row": row, "points": scene.n_points,
           "cage_vertices": TABLE2[row]["cage_vertices"], "repeat": repeat, "moves": moves,
           **{key: _median(r[key] for r in runs)
              for key in ("latency_ms", "latency_p90_ms", "live_latency_ms",
                          "live_latency_p90_ms", "fps", "release_ms")},
           "ui_blocked_ms": max(r["ui_blocked_ms"] for r in runs),
           "begin_ms": runs[0]["begin_ms"],
           "begin_again_ms": _median(r["begin_ms"] for r in runs[1:]) if repeat > 1
           else float("nan"), **view}
    out["targets"] = gui_targets(out)
    return out


def gui_targets(result: dict) -> list[dict]:
    """Issue 16's editor targets for one :func:`run_gui_bench` result.

    Returns
    -------
    list of dict
        ``row``, ``target`` (text), ``value``, ``limit``, ``ratio`` (value / limit, or
        limit / value for a lower bound: <= 1 is met) and ``met``, as the benchmark's
        other targets (``crowdcage_app.bench.cli.targets``).
    """
    blocked = 50.0 if result["row"] == "d" else 100.0
    checks = [("fps", 30.0, False), ("live_latency_ms", 50.0, True),
              ("ui_blocked_ms", blocked, True), ("begin_ms", 1000.0, True),
              ("release_ms", 1500.0, True), ("pan_fps", 30.0, False),
              ("zoom_fps", 30.0, False)]
    out = []
    for key, limit, at_most in checks:
        value = result[key]
        ratio = value / limit if at_most else limit / max(value, 1e-9)
        out.append({"row": result["row"], "target": f"{key} {'<=' if at_most else '>='} "
                    f"{limit:g}", "value": value, "limit": limit, "ratio": ratio,
                    "met": bool(value <= limit if at_most else value >= limit)})
    return out


def _pan_and_zoom(app, window) -> dict[str, float]:
    """``pan_fps`` (the slowest of the :data:`ZOOMS`), ``zoom_fps`` and ``zoom_worst_ms``:
    the spatial view's range set by program, each step timed until the view has
    repainted it (the event loop paints it, as it would a wheel or a mouse move)."""
    from .waiting import wait_until

    view = window.spatial
    box = view.getViewBox()
    x0, y0, x1, y1 = window.scene_data.extent()
    cx, cy, width = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) * 1.1
    aspect = view.viewport().height() / max(view.viewport().width(), 1)
    clock = _PaintClock(view.viewport())

    def show(x: float, w: float) -> float:
        start, painted = time.perf_counter(), len(clock.painted)
        box.setRange(xRange=(x - w / 2, x + w / 2),
                     yRange=(cy - aspect * w / 2, cy + aspect * w / 2), padding=0)
        wait_until(lambda: len(clock.painted) > painted, 10_000)
        return clock.painted[-1][0] - start

    pans = []
    for zoom in ZOOMS:
        w = width * zoom
        show(cx, w)
        spent = sum(show(cx + PAN_STEP * w * k, w) for k in range(1, PAN_STEPS + 1))
        pans.append(PAN_STEPS / spent)
    show(cx, width)
    steps = int(np.ceil(np.log(1 / ZOOMS[-1]) / np.log(ZOOM_STEP)))
    widths = width * ZOOM_STEP ** -np.r_[np.arange(1, steps + 1), np.arange(steps - 1, -1, -1)]
    frames = [show(cx, w) for w in widths]
    clock.close()
    view.fit()
    app.processEvents()
    return {"pan_fps": min(pans), "zoom_fps": len(frames) / sum(frames),
            "zoom_worst_ms": max(frames) * 1e3}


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
    done = {"moves": 0, "a": 0.0, "live": None, "released": None}
    amplitude = 0.25 * min(view.width(), view.height())

    def next_move() -> None:
        if done["live"] is None and previews:
            done["live"] = (done["moves"], done["a"])
        k = done["moves"] + 1
        if done["live"] is None:
            # Setting up: out and back along the first half of the path.
            a = 0.5 * (1.0 - abs(1.0 - (k / moves) % 2.0))
            end = k > SETUP_MOVES
        else:
            # Live: the rest of the path in ``moves`` moves, to where a release snaps back.
            k_live, a_live = done["live"]
            a = a_live + (1.0 - a_live) * (k - k_live) / moves
            end = k > k_live + moves
        if end:
            mover.stop()
            done["released"] = time.perf_counter()
            send(ev.MouseButtonRelease, pos_of(done["a"]), left, none)
            return
        done["moves"], done["a"] = k, a
        before = drags.last_request
        send(ev.MouseMove, pos_of(a), none, left)
        if drags.last_request > before:
            sent.append((time.perf_counter(), drags.last_request))

    def pos_of(a: float) -> QtCore.QPointF:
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
    """``python -m crowdcage_app.ui.bench_gui``: print the figures as JSON (row d)."""
    import json
    print(json.dumps(run_gui_bench(), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
