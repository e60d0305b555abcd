"""The window's full-body motion: attach a clip, export BVH / USD, the skeleton views.

:class:`MotionActions` holds the handlers of the motion entries of the action
registry (:mod:`.actions`) and the :class:`~.skeleton_view.SkeletonPreview`.

- *Attach Clip...* reads a BVH and gives it to the selected characters (all when none
  is selected) through the editor's command path (:meth:`.editor.Editor.run`: a job,
  undoable, a failure shown with its one-line reason).
- *Export BVH...* / *Export USD...* write the edited motion as jobs off the UI thread
  with the job runner's progress dialog; a cancelled export removes what it wrote.
- *Show Skeletons* draws the skeletons in the spatial view; *3D Skeleton View* opens a
  dock with an OpenGL view, or, where OpenGL cannot run (the offscreen platform, no
  PyOpenGL), says why in the status bar and shows the skeletons in the spatial view.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any, Callable

from PySide6 import QtCore, QtWidgets

from ..motion.export import USD_SUFFIXES, export_bvh, export_usd
from .skeleton_view import SkeletonPreview, SkeletonView3D, gl_unavailable
from .waiting import wait_until

BVH_FILTER = "BVH motion (*.bvh);;All files (*)"
USD_FILTER = "USD stage (*.usda *.usdc *.usd)"
DOCK_SIZE = (520, 420)   # pixels the 3D dock asks for when it opens
GL_START_MS = 3000       # the 3D view's GL context must be up by then, else: the top view


class MotionActions(QtCore.QObject):
    """Motion handlers and skeleton views of one :class:`~.main_window.MainWindow`."""

    def __init__(self, window: QtWidgets.QMainWindow) -> None:
        super().__init__(window)
        self.window = window
        self.preview = SkeletonPreview(window.spatial, self)
        self.preview.message.connect(lambda text: window.statusBar().showMessage(text, 5000))
        self.dock: QtWidgets.QDockWidget | None = None
        self.view3d: SkeletonView3D | None = None

    def handlers(self) -> dict[str, Callable]:
        return {"attach_clip": self.attach_dialog, "export_bvh": self.export_bvh_dialog,
                "export_usd": self.export_usd_dialog, "skeletons": self.show_skeletons,
                "view_3d": self.show_3d}

    def set_session(self, session, editor) -> None:
        """A new scene is being edited: pose it, and follow its changes."""
        self.preview.set_scene(session.scene, editor.events.scene_changed)

    def close(self) -> None:
        self.preview.close()

    # -- attach -------------------------------------------------------------------------------
    def attach_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getOpenFileName(self.window, "Attach clip", "", BVH_FILTER)
        if name:
            self.window.when_free(lambda: self.attach_path(Path(name)))

    def attach_path(self, path: Path) -> bool:
        """Attach the BVH at ``path`` to the selected characters (all if none); a job."""
        window = self.window
        editor, session = window.editor, window.session
        chosen = sorted(c for c in editor.selected_characters if c < session.scene.n_characters)
        characters = chosen or None
        who = f"{len(chosen)} selected character{'s' if len(chosen) > 1 else ''}" if chosen else \
            f"all {session.scene.n_characters} characters"

        def done(_: int) -> None:
            if not window.actions["skeletons"].isChecked() and self.view3d is None:
                window.actions["skeletons"].setChecked(True)     # show what was attached

        return editor.run(f"attach {Path(path).name} to {who}",
                          lambda: session.prepare_attach_clip(Path(path), characters), done)

    # -- export ---------------------------------------------------------------------------------
    def export_bvh_dialog(self) -> None:
        name = QtWidgets.QFileDialog.getExistingDirectory(self.window, "Export BVH into folder", "")
        if name:
            self.export_bvh_path(Path(name))

    def export_usd_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getSaveFileName(self.window, "Export USD", "", USD_FILTER)
        if name:
            path = Path(name)
            if path.suffix.lower() not in USD_SUFFIXES and not path.suffix:
                path = path.with_suffix(".usda")
            self.export_usd_path(path)

    def export_bvh_path(self, folder: Path) -> bool:
        """Write one BVH per character with a clip into ``folder``; True when written."""
        scene = self.window.scene_data
        existed = folder.is_dir()

        def done(paths: list[Path]) -> None:
            self.window.statusBar().showMessage(f"wrote {len(paths)} BVH files to {folder}", 5000)

        def cancelled(paths: list[Path]) -> None:
            for p in paths:
                p.unlink(missing_ok=True)
            if not existed:
                shutil.rmtree(folder, ignore_errors=True)
            self.window.statusBar().showMessage("BVH export cancelled", 5000)

        return self._job("Export BVH", lambda: export_bvh(scene, folder), done, cancelled)

    def export_usd_path(self, path: Path) -> bool:
        """Write the crowd to the USD stage ``path``; True when written."""
        scene = self.window.scene_data

        def done(counts: dict[str, int]) -> None:
            self.window.statusBar().showMessage(
                f"wrote {path}: {counts['skeletons']} skeletons, {counts['transforms']} "
                f"moving transforms", 5000)

        def cancelled(_: Any) -> None:
            path.unlink(missing_ok=True)
            self.window.statusBar().showMessage("USD export cancelled", 5000)

        return self._job("Export USD", lambda: export_usd(scene, path), done, cancelled)

    def _job(self, label: str, fn: Callable[[], Any], done: Callable[[Any], None],
             cancelled: Callable[[Any], None]) -> bool:
        """Run ``fn`` as a job and wait for it (the UI stays live); True when it succeeded."""
        window = self.window
        outcome: list[bool] = []

        def ok(result: Any) -> None:
            done(result)
            outcome.append(True)

        def failed(text: str) -> None:
            window.show_error(f"Cannot {label[0].lower()}{label[1:]}", text)

        if window.busy:
            window.statusBar().showMessage("busy: wait for the current edit to finish", 3000)
            return False
        if not window.jobs.run(f"{label}...", fn, ok, failed, cancelled):
            return False
        window.jobs.wait()
        return bool(outcome)

    # -- views ------------------------------------------------------------------------------------
    def show_skeletons(self, on: bool) -> None:
        self.preview.set_visible(on)

    def show_3d(self, on: bool) -> None:
        """Open (or close) the 3D dock; without OpenGL fall back to the top view."""
        if not on:
            if self.dock is not None:
                self.dock.hide()
            self.preview.set_view3d(None)
            return
        if self.view3d is not None and self.view3d.valid:
            self.dock.show()
            self.preview.set_view3d(self.view3d)
            return
        reason = gl_unavailable()
        if reason is None:
            reason = self._open_dock()
        if reason is not None:
            self._fall_back(reason)

    def _open_dock(self) -> str | None:
        """Make and show the 3D dock; the reason it failed, or None."""
        try:
            view = SkeletonView3D()
        except Exception as exc:  # noqa: BLE001 - any GL trouble means: use the top view
            return f"the 3D view cannot be made ({type(exc).__name__}: {exc})"
        dock = QtWidgets.QDockWidget("3D Skeletons", self.window)
        dock.setObjectName("skeletons3d")
        dock.setWidget(view)
        dock.setFeatures(QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetMovable
                         | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetClosable
                         | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetFloatable)
        dock.visibilityChanged.connect(self._dock_visibility)
        view.setMinimumSize(320, 240)
        self.window.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, dock)
        dock.show()
        self.window.resizeDocks([dock], [DOCK_SIZE[0]], QtCore.Qt.Orientation.Horizontal)
        self.window.resizeDocks([dock], [DOCK_SIZE[1]], QtCore.Qt.Orientation.Vertical)
        if not wait_until(lambda: view.valid, GL_START_MS):
            self.window.removeDockWidget(dock)
            dock.deleteLater()
            return "the OpenGL widget got no context"
        self.dock, self.view3d = dock, view
        self.preview.set_view3d(view)
        return None

    def _dock_visibility(self, visible: bool) -> None:
        # The dock's close button unchecks the action (and stops posing for it).
        if not visible and self.dock is not None and not self.dock.isVisible():
            action = self.window.actions["view_3d"]
            if action.isChecked():
                action.setChecked(False)

    def _fall_back(self, reason: str) -> None:
        action = self.window.actions["view_3d"]
        action.blockSignals(True)
        action.setChecked(False)
        action.blockSignals(False)
        self.window.actions["skeletons"].setChecked(True)
        self.window.statusBar().showMessage(
            f"3D view unavailable ({reason}): skeletons are shown in the top view", 10000)

