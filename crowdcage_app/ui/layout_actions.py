"""The window's layout entries: paste, duplicate, insert a crowd, import obstacles.

:class:`LayoutActions` holds their handlers (the action registry of :mod:`.actions`
names them).  Paste and Insert Crowd... place the group with the mouse
(:class:`~.placement_tool.PlacementTool`); the click runs the ``paste`` or ``insert`` op
(:meth:`.editor.Editor.run_op`: one undo step, a failure shown with its one-line reason).
Duplicate puts the copy beside the original at once.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from PySide6 import QtCore, QtWidgets

from ..edit.ops.characters import read_crowd
from .placement_tool import PlacementTool

INSERT_FILTER = ("Crowds and trajectories (*.crowd *.txt *.csv *.sqlite *.usd *.usda *.usdc);;"
                 "All files (*)")
OBSTACLE_FILTER = "Obstacles (*.wkt *.txt *.geojson *.json);;All files (*)"
#: Duplicate puts the copy this far beside the original's extent, metres.
DUPLICATE_GAP_M = 2.0
PLACING_HINT = "move the group, R turns it (Shift+R back), click to place it, Esc cancels"


class LayoutActions(QtCore.QObject):
    """Layout handlers of one :class:`~.main_window.MainWindow`."""

    def __init__(self, window: QtWidgets.QMainWindow) -> None:
        super().__init__(window)
        self.window = window
        self.placement = PlacementTool(window.spatial, self)
        self.placement.placed.connect(self._placed)
        self.placement.cancelled.connect(
            lambda: window.statusBar().showMessage("placing: cancelled", 3000))
        self._drop: Callable[[np.ndarray, float], None] | None = None

    def handlers(self) -> dict[str, Callable]:
        return {"paste": self.paste, "duplicate": self.duplicate, "insert": self.insert_dialog,
                "import_obstacles": self.import_obstacles_dialog}

    def close(self) -> None:
        self.placement.stop()

    def _place(self, what: str, points: np.ndarray, offsets: np.ndarray, about: np.ndarray,
               drop: Callable[[np.ndarray, float], None]) -> None:
        self._drop = drop
        self.placement.start(points, offsets, about)
        self.window.statusBar().showMessage(f"{what}: {PLACING_HINT}")

    def _placed(self, translate: np.ndarray, rotate: float) -> None:
        drop, self._drop = self._drop, None
        if drop is not None:
            self.window.when_free(lambda: drop(translate, rotate))

    def paste(self) -> None:
        """Place the copied characters with the mouse (Ctrl+V)."""
        editor = self.window.editor
        if self.window.session.clipboard is None:
            editor.error.emit("Paste", "paste: nothing copied yet (select a cage, then Ctrl+C)")
            return
        group, about = self.window.session.clipboard
        self._place("paste", group.points, group.offsets, about,
                    lambda t, r: editor.run_op("paste", {"translate": t.tolist(), "rotate": r}))

    def duplicate(self) -> None:
        """Copy the selected cage's characters beside them (Ctrl+D)."""
        editor = self.window.editor
        if not editor.entry_ready("copy"):          # the same need: one selected cage
            return
        cage = self.window.session.cage(editor.selected_cages[0])
        points = self.window.session.scene.points[cage.point_indices]
        width = float(np.ptp(points[:, 0])) if len(points) else 0.0
        editor.run_op("duplicate", {"cage": cage.id, "translate": [width + DUPLICATE_GAP_M, 0.0]})

    def insert_dialog(self) -> None:
        """File > Insert Crowd...: read a crowd, then place it with the mouse."""
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self.window, "Insert crowd", "",
                                                        INSERT_FILTER)
        if path:
            self.insert(path)

    def insert(self, path: str) -> bool:
        """Read ``path`` (a job) and let the user place its crowd; False if unreadable."""
        editor = self.window.editor

        def read(group) -> None:
            if group.n_points == 0:
                editor.error.emit("Insert Crowd", f"insert: {path} holds no characters")
                return
            self._place("insert", group.points, group.offsets, group.points.mean(axis=0),
                        lambda t, r: editor.run_op("insert", {"file": path,
                                                              "translate": t.tolist(),
                                                              "rotate": r}))

        return self.window.file_job("Insert", lambda: read_crowd(path), read)

    def import_obstacles_dialog(self) -> None:
        """File > Import Obstacles...: the ``import_obstacles`` op on the chosen file."""
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self.window, "Import obstacles", "",
                                                        OBSTACLE_FILTER)
        if path:
            self.window.when_free(
                lambda: self.window.editor.run_op("import_obstacles", {"file": path}))
