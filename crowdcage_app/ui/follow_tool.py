"""The Follow tool (W): the selected group walks along a curve the animator draws.

With a spatial cage selected, a stroke drawn with Shift held is where the group should
go (``to``; the group follows it from its own centreline, drawn dashed as a guide).  A
stroke without Shift draws the curve the group follows now (``from``), the next one
where it goes.  While the ``to`` stroke is drawn, a worker thread maps a decimated
sample of the enclosed paths onto it and the view shows them where they would go (the
newest stroke wins, as a drag's newest handle targets do; a stroke the op would refuse
says why in the status bar); releasing the mouse runs the ``follow`` op (one undo
step).  Esc clears a drawn ``from``.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from ..edit.ops.follow import group_centreline
from ..geometry.curves import Curve, CurveMap
from ..geometry.placement import blended
from ..scene.model import SceneError
from . import style
from .placement_tool import enclosed_paths

#: Metres of smoothing of a drawn stroke: walkers turn at a stroke's vertices, so a
#: hand's jitter would make them zigzag.
SMOOTH_M = 0.5
#: The preview maps at most this many of the enclosed points.
PREVIEW_POINTS = 20_000
_SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier
_Ev = QtCore.QEvent.Type


class PreviewWorker(QtCore.QThread):
    """Runs the newest preview request on its own thread; older waiting ones are dropped.

    Signals
    -------
    ready(int, object)
        The request's number and its result, or the one-line reason it failed (str).
    """

    ready = QtCore.Signal(int, object)

    def __init__(self, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self._wake = threading.Condition()
        self._request: tuple[int, Callable[[], Any]] | None = None
        self._stopping = False

    def submit(self, number: int, fn: Callable[[], Any]) -> None:
        with self._wake:
            self._request = (number, fn)
            self._wake.notify()

    def stop(self) -> None:
        with self._wake:
            self._stopping = True
            self._wake.notify()
        self.wait()

    def run(self) -> None:  # noqa: D102 - QThread entry point
        while True:
            with self._wake:
                while self._request is None and not self._stopping:
                    self._wake.wait()
                if self._stopping:
                    return
                (number, fn), self._request = self._request, None
            try:
                result = fn()
            except (SceneError, ValueError) as exc:
                result = str(exc)
            self.ready.emit(number, result)


class FollowTool(QtCore.QObject):
    """The Follow tool of ``editor``'s spatial view, drawn with its ``lasso`` (open)."""

    def __init__(self, editor, lasso, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.editor, self.lasso = editor, lasso
        self.box = editor.spatial.getViewBox()
        self.active = False
        self.source: np.ndarray | None = None      # a drawn ``from``
        self._sample: tuple | None = None          # (cage id, revision, points, connect, gamma, centreline)
        self._request = 0
        self.guide = pg.PlotCurveItem(pen=style.gizmo_pen())
        self.preview = pg.PlotCurveItem(pen=style.ghost_pen())
        for item in (self.guide, self.preview):
            item.setZValue(2e5)
            self.box.addItem(item, ignoreBounds=True)
        self.worker = PreviewWorker(self)
        self.worker.ready.connect(self._ready)
        self.worker.start()
        lasso.changed.connect(self._changed)
        lasso.cancelled.connect(self._clear_preview)
        editor.selection_changed.connect(self._show_guide)

    def close(self) -> None:
        self.set_active(False)
        self.worker.stop()
        for item in (self.guide, self.preview):
            self.box.removeItem(item)

    def set_active(self, on: bool) -> None:
        self.active = on
        self.clear_source()
        self._clear_preview()
        self._show_guide()
        if on:
            self.editor.message.emit("follow: Shift+draw where the selected group goes; or draw "
                                     "the curve it follows now, then where it goes")

    def clear_source(self) -> None:
        """Forget a drawn ``from`` (Esc)."""
        if self.source is not None:
            QtWidgets.QApplication.instance().removeEventFilter(self)
        self.source = None
        self._show_guide()

    def _hold_source(self, line: np.ndarray) -> None:
        if self.source is None:             # Esc from anywhere forgets it
            QtWidgets.QApplication.instance().installEventFilter(self)
        self.source = line
        self._show_guide()

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:  # noqa: N802
        if (event.type() in (_Ev.ShortcutOverride, _Ev.KeyPress) and self.source is not None
                and event.key() == QtCore.Qt.Key.Key_Escape and not self.lasso.drawing):
            event.accept()
            if event.type() == _Ev.KeyPress:
                self.clear_source()
                self.editor.message.emit("follow: the drawn curve is gone")
            return True
        return False

    # -- what is drawn -----------------------------------------------------------------------
    def _cage(self):
        chosen = self.editor.selected_cages
        if len(chosen) != 1:
            return None
        cage = next((c for c in self.editor.session.scene.cages if c.id == chosen[0]), None)
        return cage if cage is not None and cage.space == "spatial" else None

    def _show_guide(self) -> None:
        """The curve the group follows now: the drawn ``from``, else its centreline."""
        line = self.source
        if self.active and line is None and self._cage() is not None:
            sample = self._sampled()
            line = None if sample is None or sample[5] is None else sample[5].points
        if line is None or not self.active:
            self.guide.setData([], [])
        else:
            self.guide.setData(line[:, 0], line[:, 1])

    def _sampled(self) -> tuple | None:
        """The selected cage's decimated paths, their padding and centreline, cached
        until the scene changes."""
        cage, scene = self._cage(), self.editor.session.scene
        if cage is None:
            return None
        if self._sample is not None and self._sample[:2] == (cage.id, scene.revision):
            return self._sample
        points, offsets, rows = enclosed_paths(scene, cage, PREVIEW_POINTS)
        character = np.searchsorted(offsets, np.arange(len(points)), side="right") - 1
        connect = np.r_[character[1:] == character[:-1], False]
        try:
            centre = group_centreline(scene, cage)
        except SceneError:
            centre = None
        self._sample = (cage.id, scene.revision, points, connect, cage.padding[rows], centre)
        return self._sample

    def _clear_preview(self) -> None:
        self._request += 1                          # results still coming are stale
        self.preview.setData([], [])

    # -- the stroke ----------------------------------------------------------------------------
    def _is_target(self) -> bool:
        return bool(self.lasso.modifiers & _SHIFT) or self.source is not None

    def _changed(self, line: np.ndarray) -> None:
        if not self.active or not self._is_target() or len(line) < 2:
            return
        sample = self._sampled()
        if sample is None:
            return
        _, _, points, _, gamma, centre = sample
        source = None if self.lasso.modifiers & _SHIFT else self.source

        def mapped() -> np.ndarray:
            start = (Curve.from_points(source, "from").smoothed(SMOOTH_M) if source is not None
                     else centre)
            if start is None:
                raise ValueError("the group has no centreline: draw the curve it follows")
            to = Curve.from_points(line, "to", simple=False).smoothed(SMOOTH_M)
            return blended(points, CurveMap(start, to)(points), gamma)

        self._request += 1
        self.worker.submit(self._request, mapped)

    def _ready(self, number: int, result: Any) -> None:
        if number != self._request or not self.active:
            return
        if isinstance(result, str):
            self.preview.setData([], [])
            self.editor.message.emit(f"follow: {result}")
            return
        sample = self._sample
        self.preview.setData(result[:, 0], result[:, 1], connect=sample[3])

    def finish(self, line: np.ndarray) -> bool:
        """A stroke ended: keep it as ``from``, or follow it (True when the op ran)."""
        self._clear_preview()
        if not self._is_target():
            self._hold_source(line)
            self.editor.message.emit("follow: now draw where the group goes (Esc forgets this "
                                     "curve)")
            return False
        cage_id = self.editor.target_cage("spatial", "follow")
        if cage_id is None:
            return False
        fields = {"cage": cage_id, "to": line.tolist(), "smooth": SMOOTH_M}
        if not self.lasso.modifiers & _SHIFT:
            fields["from"] = self.source.tolist()
        self.clear_source()
        return self.editor.run_op("follow", fields)
