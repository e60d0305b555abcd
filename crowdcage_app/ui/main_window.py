"""The main window: spatial view over time tracks, tools, files, playback, parameters.

The window owns what outlives one scene (the views, the solver thread, the job
runner, autosave, recent files) and makes a new :class:`~.editor.Editor` with its
drag and tool controllers for every scene it opens.  Files are read and written as
jobs off the UI thread; a failure shows its one-line reason in a message box and
leaves the current scene as it was.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from ..edit.registry import menu_entry
from ..edit.session import EditSession
from ..geometry.cage_build import BOUNDARY_INTERACTIONS
from ..scene.csv_export import export_csv
from ..scene.fileformat import load_scene, save_scene
from ..scene.importers import import_trajectories
from ..scene.model import Scene
from .actions import Actions, op_actions
from .analysis_panel import AnalysisPanel
from .drag_controller import DragController
from .editor import Editor
from .jobs import JobRunner
from .layout_actions import LayoutActions
from .motion_actions import MotionActions
from .op_dialog import OpDialog
from .params_panel import HISTORY_MB, HISTORY_STEPS, ParamsPanel
from .recovery import Recovery, autosave_interval_ms, state_dir
from .simulate_dialog import new_from_simulation
from .solver_thread import SolverThread
from .spatial_view import SpatialView
from .tools import TOOLS, ToolController
from .track_view import TrackView
from .ui_gc import collect_on_ui_thread

SLIDER_STEPS = 1000
MAX_RECENT = 8
SCENE_FILTER = "Crowd scenes (*.crowd)"


class _NotSaved(Exception):
    """A finished save job whose file could not be put in place."""


def empty_scene() -> Scene:
    """A scene with no characters (File > New)."""
    return Scene(names=[], ids=np.zeros(0, np.int64), fps=np.zeros(0),
                 offsets=np.zeros(1, np.int64), points=np.zeros((0, 2)), times=np.zeros(0))


class MainWindow(QtWidgets.QMainWindow):
    """The editor window.

    Parameters
    ----------
    scene : Scene
    path : Path, optional
        Where ``scene`` was read from (None: untitled).
    state : Path, optional
        Folder for recovery copies and the recent-files list (default
        :func:`.recovery.state_dir`).
    """

    def __init__(self, scene: Scene, path: Path | None = None, state: Path | None = None) -> None:
        super().__init__()
        collect_on_ui_thread()        # before any worker thread starts
        self.resize(1280, 860)
        self.state = Path(state) if state is not None else state_dir()
        self.recovery = Recovery(self.state / "recovery")
        self.spatial = SpatialView()
        self.track = TrackView()
        self.jobs = JobRunner(self)
        self.solver = SolverThread(self)
        self.solver.start()
        self.editor: Editor | None = None
        self.drags: DragController | None = None
        self.tools: ToolController | None = None
        self.dirty = False
        self.auto_resolve = False       # Resolve Collisions after each drag's release
        self._build_layout()
        self.motion = MotionActions(self)
        self.layout_actions = LayoutActions(self)
        self.analysis = AnalysisPanel(self)
        self.op_dialog: OpDialog | None = None
        self.actions = Actions(self, self._handlers())
        menus = self.actions.build_menus(self.menuBar())
        self.recent_menu = QtWidgets.QMenu("Open &Recent", self)
        menus["&File"].insertMenu(self.actions["save"], self.recent_menu)
        # The check follows the selection, and is set right whenever the menu opens (an
        # edit refused or cancelled leaves the setting as it was).
        menus["&Boundary Interactions"].aboutToShow.connect(self._show_boundary_interactions)
        toolbar = self.addToolBar("Tools")
        toolbar.setObjectName("tools")
        toolbar.setToolButtonStyle(QtCore.Qt.ToolButtonStyle.ToolButtonTextOnly)
        self.actions.build_toolbar(toolbar)
        self.actions["links"].setChecked(True)
        self.actions["skeletons"].setChecked(True)
        self.actions["tool_select"].setChecked(True)
        self._update_recent_menu()
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(33)
        self.timer.timeout.connect(self._advance)
        self.autosave_timer = QtCore.QTimer(self)
        self.autosave_timer.setInterval(autosave_interval_ms())
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start()
        self.set_scene(scene, path)

    # -- layout ----------------------------------------------------------------------------
    def _build_layout(self) -> None:
        self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.slider.setRange(0, SLIDER_STEPS)
        self.slider.valueChanged.connect(self._slider_moved)
        self.time_label = QtWidgets.QLabel()
        self.time_label.setMinimumWidth(110)
        self.play_button = QtWidgets.QToolButton()
        self.play_button.setCheckable(True)
        self.play_button.setText("Play")
        self.play_button.toggled.connect(lambda on: self.actions["play"].setChecked(on))
        bar = QtWidgets.QHBoxLayout()
        bar.addWidget(self.play_button)
        bar.addWidget(self.slider, 1)
        bar.addWidget(self.time_label)
        self.splitter = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        self.splitter.addWidget(self.spatial)
        self.splitter.addWidget(self.track)
        self.splitter.setStretchFactor(0, 3)
        self.splitter.setStretchFactor(1, 2)
        self.splitter.setSizes([480, 280])
        central = QtWidgets.QWidget()
        layout = QtWidgets.QVBoxLayout(central)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.splitter, 1)
        layout.addLayout(bar)
        self.setCentralWidget(central)
        self.params_panel = ParamsPanel(EditSession(empty_scene()).params)
        self.params_panel.changed.connect(self._params_changed)
        dock = QtWidgets.QDockWidget("Parameters", self)
        dock.setObjectName("parameters")
        dock.setWidget(self.params_panel)
        dock.setFeatures(QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetMovable
                         | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetClosable)
        self.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, dock)
        self.stats_label = QtWidgets.QLabel()
        self.statusBar().addPermanentWidget(self.stats_label)
        self.track.time_changed.connect(self.set_time)
        self.track.rows_reordered.connect(self._rows_reordered)
        self.track.character_clicked.connect(self._character_clicked)

    def _handlers(self) -> dict:
        def edit(method: str, *args):
            return lambda: self.when_free(lambda: getattr(self.editor, method)(*args))

        def tool(name: str):
            return lambda: self.tools.set_tool(name)

        return {
            "new": self.new_scene, "new_simulation": lambda: new_from_simulation(self),
            "open": self.open_dialog, "save": self.save,
            "save_as": self.save_as_dialog, "import": self.import_dialog,
            "export_csv": self.export_dialog, "quit": self.close,
            "undo": edit("undo"), "redo": edit("redo"),
            **{f"tool_{t}": tool(t) for t in TOOLS},
            **{name: (lambda n=name: self.when_free(lambda: self.run_entry(n)))
               for name in op_actions() if name != "delete"},
            "delete": lambda: self.when_free(self.delete),
            "auto_resolve": self._set_auto_resolve,
            **{f"interactions_{mode}": edit("set_boundary_interactions", mode)
               for mode in BOUNDARY_INTERACTIONS},
            "sort_axis": self.sort_axis_dialog,
            "sort_timing": edit("sort_tracks", "timing"),
            "play": self.set_playing, "step_back": lambda: self.step(-1),
            "step_forward": lambda: self.step(1), "fit": self.fit,
            "quality": lambda on: self.editor.set_quality_overlay(on),
            "links": self.spatial.show_links,
            "tempo": self.track.tempo.show_tempo,
            **self.motion.handlers(),
            **self.layout_actions.handlers(),
            **self.analysis.handlers(),
        }

    def _show_boundary_interactions(self) -> None:
        """Check the Boundary Interactions entry of the selected cage (or of new cages)."""
        self.actions[f"interactions_{self.editor.boundary_interactions()}"].setChecked(True)

    def _set_auto_resolve(self, on: bool) -> None:
        self.auto_resolve = on

    def _released(self, cage_id: str) -> None:
        if self.auto_resolve:
            self.when_free(self.editor.resolve_collisions)

    def when_free(self, fn) -> None:
        """Edits wait for a running job or drag to end (they would race with it)."""
        if self.busy:
            self.statusBar().showMessage("busy: wait for the current edit to finish", 3000)
            return
        fn()

    @property
    def busy(self) -> bool:
        return self.jobs.busy or (self.drags is not None and self.drags.active)

    # -- scene -------------------------------------------------------------------------------
    @property
    def scene_data(self) -> Scene:
        return self.session.scene

    def set_scene(self, scene: Scene, path: Path | None, dirty: bool = False) -> None:
        """Edit ``scene`` from now on (a new session and undo history)."""
        if self.editor is not None:
            for old in (self.tools, self.drags, self.editor):
                old.close()
                old.deleteLater()
        self.session = EditSession(scene)
        self.path = path
        # The time range first: the views may report a time while they take the scene.
        self._update_time_range()
        self.current_time = self.t0
        self.editor = Editor(self.session, self.spatial, self.track, self.jobs, self)
        self.drags = DragController(self.editor, self.solver, self)
        tool = self.tools.tool if self.tools is not None else "select"
        self.tools = ToolController(self.editor, self.drags, self)
        self.tools.set_tool(tool)
        self.editor.error.connect(self.show_error)
        self.editor.message.connect(lambda text: self.statusBar().showMessage(text, 5000))
        self.editor.events.history_changed.connect(self._history_changed)
        self.drags.stats.connect(self.stats_label.setText)
        self.drags.released.connect(self._released)
        self.editor.selection_changed.connect(self._show_boundary_interactions)
        self.editor.events.history_changed.connect(lambda _: self._show_boundary_interactions())
        self.editor.error.connect(lambda *_: self._show_boundary_interactions())
        self._show_boundary_interactions()
        self.params_panel.set_params(self.session.params)
        self.motion.set_session(self.session, self.editor)
        self.analysis.set_session(self.session, self.editor)
        self.editor.set_quality_overlay(self.actions["quality"].isChecked())
        fps = float(np.median(scene.fps)) if scene.n_characters else 30.0
        self.frame_step = 1.0 / fps if fps > 0 else 1.0 / 30.0
        self.dirty = dirty
        self._update_title()
        self._update_undo_actions()
        self.statusBar().showMessage(
            f"{scene.n_characters} characters, {scene.n_points} path points, "
            f"{scene.duration():.1f} s, {len(scene.spatial)} spatial / "
            f"{len(scene.temporal)} temporal interactions, {len(scene.obstacles)} obstacles")
        self.set_time(self.t0 + 0.5 * (self.t1 - self.t0))

    def _rows_reordered(self, order: list) -> None:
        self.when_free(lambda: self.editor.reorder_rows(order))

    def _character_clicked(self, c: int) -> None:
        shift = QtWidgets.QApplication.keyboardModifiers() & QtCore.Qt.KeyboardModifier.ShiftModifier
        self.editor.select(characters={c}, add=bool(shift))

    def _history_changed(self, label: str) -> None:
        self._update_undo_actions()
        self.dirty = True
        self._update_title()
        self._update_time_range()     # a time warp may end a walker later than before
        self.set_time(self.current_time)

    def _update_time_range(self) -> None:
        """``t0, t1``: the scene's first and last frame times, the range of playback."""
        scene = self.session.scene
        self.t0 = float(scene.times.min()) if scene.n_points else 0.0
        self.t1 = float(scene.times.max()) if scene.n_points else 0.0

    def _update_undo_actions(self) -> None:
        history = self.session.history
        self.actions["undo"].setEnabled(history.can_undo)
        self.actions["redo"].setEnabled(history.can_redo)
        # The Edit menu says when the budget dropped the oldest steps (set only on a
        # change: a new text relays out the toolbar).
        text = f"&Undo ({history.trimmed} oldest steps dropped)" if history.trimmed else "&Undo"
        if self.actions["undo"].text() != text:
            self.actions["undo"].setText(text)

    def _params_changed(self, label: str) -> None:
        if label in (HISTORY_STEPS, HISTORY_MB):
            self.editor.now("set the undo budget", self.session.apply_history_budget)
            self._update_undo_actions()

    def _update_title(self) -> None:
        name = self.path.name if self.path else "untitled"
        self.setWindowTitle(f"CrowdCage - {name}{'*' if self.dirty else ''}")

    def show_error(self, title: str, text: str) -> None:
        QtWidgets.QMessageBox.warning(self, title, text)

    def internal_error(self, exc: BaseException) -> None:
        """An error no check foresaw (the editor's ``sys.excepthook``): a recovery copy
        of the scene first, then a dialog; the scene stays as it is."""
        if self.dirty:
            self.recovery.autosave(self.scene_data, self.path)
            self.recovery.wait()
        QtWidgets.QMessageBox.critical(
            self, "Internal error",
            f"CrowdCage hit an internal error: {type(exc).__name__}: {exc}\n\n"
            f"The scene is kept as it was{' and a recovery copy was saved' if self.dirty else ''}; "
            f"save it (File > Save As) and please report the error.")

    # -- time ---------------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        self.current_time = min(max(float(t), self.t0), self.t1)
        span = self.t1 - self.t0
        self.slider.blockSignals(True)
        self.slider.setValue(round(SLIDER_STEPS * (self.current_time - self.t0) / span) if span else 0)
        self.slider.blockSignals(False)
        self.time_label.setText(f"t = {self.current_time:7.2f} s")
        self.spatial.set_time(self.current_time)
        self.track.set_time(self.current_time)
        self.motion.preview.set_time(self.current_time)
        self.analysis.set_time(self.current_time)

    def _slider_moved(self, value: int) -> None:
        self.set_time(self.t0 + (self.t1 - self.t0) * value / SLIDER_STEPS)

    def set_playing(self, playing: bool) -> None:
        self.play_button.blockSignals(True)
        self.play_button.setChecked(playing)
        self.play_button.blockSignals(False)
        self.play_button.setText("Pause" if playing else "Play")
        (self.timer.start if playing else self.timer.stop)()
        self.motion.preview.set_playing(playing)

    def step(self, frames: int) -> None:
        self.set_time(self.current_time + frames * self.frame_step)

    def _advance(self) -> None:
        t = self.current_time + self.timer.interval() / 1000.0
        self.set_time(self.t0 if t > self.t1 else t)

    def fit(self) -> None:
        self.spatial.fit()
        self.track.fit()

    def delete(self) -> None:
        """Delete: the selected obstacle with the Obstacle tool, else the selected cages."""
        if self.tools.tool == "obstacle":
            self.tools.obstacles.delete_selected()
        else:
            self.editor.run_entry("delete")

    def run_entry(self, name: str) -> None:
        """Run an op's menu entry; one that asks for fields opens its dialog first
        (:attr:`op_dialog` while it is open)."""
        spec, entry = menu_entry(name)
        if not entry.ask:
            self.editor.run_entry(name)
            return
        if not self.editor.entry_ready(name):
            return
        dialog = self.op_dialog = OpDialog(spec, entry.ask, entry.text.replace("&", "").rstrip("."),
                                           self)
        dialog.accepted.connect(lambda: self.when_free(
            lambda: self.editor.run_entry(name, dialog.values())))
        dialog.finished.connect(lambda _: setattr(self, "op_dialog", None))
        dialog.finished.connect(dialog.deleteLater)
        dialog.open()

    def sort_axis_dialog(self) -> None:
        degrees, ok = QtWidgets.QInputDialog.getDouble(
            self, "Sort along an axis", "Direction (degrees from +x):", 0.0, -360.0, 360.0, 1)
        if ok:
            self.when_free(lambda: self.editor.sort_tracks("axis", angle=np.radians(degrees)))

    # -- files -------------------------------------------------------------------------------------
    def file_job(self, label: str, fn, done, cancelled=None) -> bool:
        """Run a file job and wait for it (the UI stays live); True when it succeeded."""
        outcome: list[bool] = []

        def ok(result) -> None:
            try:
                done(result)
            except _NotSaved as exc:
                self.show_error(f"Cannot {label.lower()}", str(exc))
                return
            outcome.append(True)

        def failed(text: str) -> None:
            self.show_error(f"Cannot {label.lower()}", text)

        if self.busy or not self.jobs.run(f"{label}...", fn, ok, failed, cancelled):
            return False
        self.jobs.wait()
        return bool(outcome)

    def confirm_discard(self) -> bool:
        """True when there are no unsaved changes or the user lets them go (or saves)."""
        if not self.dirty:
            return True
        answer = QtWidgets.QMessageBox.question(
            self, "Unsaved changes",
            f"Save the changes to {self.path.name if self.path else 'the untitled scene'}?",
            QtWidgets.QMessageBox.StandardButton.Save | QtWidgets.QMessageBox.StandardButton.Discard
            | QtWidgets.QMessageBox.StandardButton.Cancel)
        if answer == QtWidgets.QMessageBox.StandardButton.Save:
            return self.save()
        if answer == QtWidgets.QMessageBox.StandardButton.Discard:
            self.recovery.discard(self.path)
            return True
        return False

    def new_scene(self) -> None:
        if not self.busy and self.confirm_discard():
            self.set_scene(empty_scene(), None)

    def open_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open scene", "", SCENE_FILTER)
        if name:
            self.open_path(Path(name))

    def open_path(self, path: Path, confirm: bool = True) -> bool:
        """Load ``path``; on failure show the one-line reason and keep the current scene."""
        if confirm and not self.confirm_discard():
            return False
        opened = self.file_job("Open", lambda: load_scene(path),
                                lambda scene: self.set_scene(scene, Path(path)))
        if opened:
            self._add_recent(Path(path))
        return opened

    def save(self) -> bool:
        return self.save_path(self.path) if self.path is not None else self.save_as_dialog()

    def save_as_dialog(self) -> bool:
        name, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save scene as", "", SCENE_FILTER)
        return self.save_path(Path(name)) if name else False

    def save_path(self, path: Path) -> bool:
        """Save to ``path``; the file is replaced only once the whole scene is written."""
        path = Path(path)
        staging = path.with_name(path.name + ".saving")

        def done(_) -> None:
            try:
                os.replace(staging, path)
            except OSError as exc:
                staging.unlink(missing_ok=True)
                raise _NotSaved(f"cannot write {path}: {exc.strerror or exc}") from None
            self.recovery.discard(self.path)
            self.path, self.dirty = path, False
            self._update_title()
            self._add_recent(path)

        return self.file_job("Save", lambda: save_scene(self.scene_data, staging), done,
                              lambda _: staging.unlink(missing_ok=True))

    def import_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getOpenFileName(
            self, "Import trajectories", "",
            "Trajectories (*.txt *.csv *.tsv *.sqlite *.usda *.usdc *.usd);;All files (*)")
        if name:
            self.import_path(Path(name))

    def import_path(self, path: Path) -> bool:
        """Read trajectories into a new untitled scene (unsaved)."""
        if not self.confirm_discard():
            return False
        def done(result) -> None:
            self.set_scene(result.scene, None, dirty=True)
            if result.warnings:
                self.statusBar().showMessage("import: " + "; ".join(result.warnings), 10000)

        return self.file_job("Import", lambda: import_trajectories(path), done)

    def export_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Export CSV", "", "CSV (*.csv)")
        if name:
            self.export_path(Path(name))

    def export_path(self, path: Path) -> bool:
        return self.file_job("Export", lambda: export_csv(self.scene_data, path),
                              lambda _: self.statusBar().showMessage(f"wrote {path}", 5000))

    # -- recent files and recovery -------------------------------------------------------------
    def recent_files(self) -> list[Path]:
        try:
            names = json.loads((self.state / "recent.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return []
        return [Path(n) for n in names if isinstance(n, str)][:MAX_RECENT]

    def _add_recent(self, path: Path) -> None:
        names = [str(path.resolve())] + [str(p) for p in self.recent_files()
                                         if p != path.resolve()]
        try:
            self.state.mkdir(parents=True, exist_ok=True)
            (self.state / "recent.json").write_text(json.dumps(names[:MAX_RECENT]), "utf-8")
        except OSError as exc:
            self.statusBar().showMessage(f"cannot remember recent files: {exc}", 5000)
        self._update_recent_menu()

    def _update_recent_menu(self) -> None:
        self.recent_menu.clear()
        for path in self.recent_files():
            self.recent_menu.addAction(path.name, lambda p=path: self.open_path(p)).setToolTip(str(path))
        self.recent_menu.setEnabled(not self.recent_menu.isEmpty())

    def autosave(self) -> None:
        """Write a recovery copy when there are unsaved changes and nothing is running."""
        if self.dirty and not self.busy:
            self.recovery.autosave(self.scene_data, self.path)

    def offer_recovery(self) -> bool:
        """At start: offer the copy a crash left of this scene; True when restored."""
        pending = self.recovery.pending(self.path)
        if pending is None:
            return False
        copy, when = pending
        stamp = QtCore.QDateTime.fromSecsSinceEpoch(int(when)).toString("yyyy-MM-dd hh:mm")
        answer = QtWidgets.QMessageBox.question(
            self, "Recover unsaved changes",
            f"CrowdCage did not close normally. Restore the unsaved changes of "
            f"{self.path.name if self.path else 'the untitled scene'} from {stamp}?")
        if answer != QtWidgets.QMessageBox.StandardButton.Yes:
            self.recovery.discard(self.path)
            return False
        restored = self.file_job("Recover", lambda: self.recovery.restore(self.path),
                                  lambda scene: self.set_scene(scene, self.path, dirty=True))
        return restored

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:  # noqa: N802 - Qt API
        if self.busy or not self.confirm_discard():
            event.ignore()
            return
        self.timer.stop()
        self.autosave_timer.stop()
        self.recovery.discard(self.path)
        # The lasso tools filter the views' events: remove them before the views go.
        self.tools.close()
        self.solver.stop()
        self.motion.close()
        self.layout_actions.close()
        self.analysis.close()
        event.accept()
