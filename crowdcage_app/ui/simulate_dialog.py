"""File > New from Simulation...: a scenario form, then JuPedSim as a job.

The form starts from a bundled scenario (or a JSON file): the walkable area, obstacles
and groups are its JSON text, and the model, frame rate, duration and seed are fields.
Every change is checked as ``crowdcage simulate`` checks it; the first problem shows as
one line under the form and the Simulate button waits until there is none.  The run is
a job with a progress bar and Cancel; its crowd opens as a new untitled scene.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from PySide6 import QtGui, QtWidgets

from ..scene.limits import json_loads
from ..scene.model import SceneError
from ..simulate.scenario import FPS, MODELS, SECONDS, SEED, Scenario, parse_scenario
from ..simulate.templates import BUNDLED, DEFAULT

#: The scenario fields the form holds; the rest is the JSON text.
FORM_FIELDS = ("model", "fps", "seconds", "seed")
_FROM_FILE = "From File..."


class SimulateDialog(QtWidgets.QDialog):
    """The scenario form; :attr:`scenario` is the checked scenario once accepted."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("New from Simulation")
        self.resize(620, 560)
        self.scenario: Scenario | None = None
        self.template = QtWidgets.QComboBox()
        self.template.addItems([p.stem for p in BUNDLED] + [_FROM_FILE])
        self.model = QtWidgets.QComboBox()
        self.model.addItems(MODELS)
        self.fps = _spin(QtWidgets.QDoubleSpinBox(), FPS, " fps")
        self.seconds = _spin(QtWidgets.QDoubleSpinBox(), SECONDS, " s")
        self.seed = _spin(QtWidgets.QSpinBox(), (SEED[0], 2**31 - 1), "")
        self.text = QtWidgets.QPlainTextEdit()
        self.text.setFont(QtGui.QFontDatabase.systemFont(QtGui.QFontDatabase.SystemFont.FixedFont))
        self.text.setToolTip("walkable, obstacles and groups (README, \"Simulate a crowd\")")
        self.problem = QtWidgets.QLabel()
        self.problem.setWordWrap(True)
        self.problem.setStyleSheet("color: #c0392b")
        self.buttons = QtWidgets.QDialogButtonBox(
            QtWidgets.QDialogButtonBox.StandardButton.Ok
            | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        self.buttons.button(QtWidgets.QDialogButtonBox.StandardButton.Ok).setText("Simulate")
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        form = QtWidgets.QFormLayout()
        for label, widget in (("Start from", self.template), ("Model", self.model),
                              ("Frame rate", self.fps), ("Duration", self.seconds),
                              ("Seed", self.seed)):
            form.addRow(label, widget)
        layout = QtWidgets.QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(QtWidgets.QLabel("Walkable area, obstacles and groups (JSON):"))
        layout.addWidget(self.text, 1)
        layout.addWidget(self.problem)
        layout.addWidget(self.buttons)
        self.template.setCurrentIndex(BUNDLED.index(DEFAULT))
        self._load(DEFAULT)
        self.template.activated.connect(self._template_chosen)
        for signal in (self.model.currentIndexChanged, self.fps.valueChanged,
                       self.seconds.valueChanged, self.seed.valueChanged,
                       self.text.textChanged):
            signal.connect(self._check)

    def data(self) -> dict | str:
        """The scenario as JSON data, or the one line saying why the text is not JSON."""
        try:
            data = json_loads(self.text.toPlainText(), "scenario")
        except (ValueError, SceneError) as exc:
            return f"the scenario text is not valid JSON ({exc})"
        if not isinstance(data, dict):
            return "the scenario text must be one JSON object"
        return {**data, "model": self.model.currentText(), "fps": self.fps.value(),
                "seconds": self.seconds.value(), "seed": self.seed.value()}

    def load_file(self, path: Path) -> bool:
        """Fill the form from a scenario file; False (and the form kept) if unreadable."""
        try:
            data = json_loads(Path(path).read_bytes(), f"scenario {path}")
        except (OSError, ValueError, SceneError) as exc:
            self.problem.setText(f"cannot read {path}: {exc}")
            return False
        if not isinstance(data, dict):
            self.problem.setText(f"{path}: a scenario is one JSON object")
            return False
        self._fill(data)
        return True

    def accept(self) -> None:  # noqa: D102 - Qt API
        if self._check():
            super().accept()

    def _template_chosen(self, index: int) -> None:
        if index < len(BUNDLED):
            self._load(BUNDLED[index])
            return
        name, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open scenario", "",
                                                        "Scenarios (*.json);;All files (*)")
        if name:
            self.load_file(Path(name))

    def _load(self, path: Path) -> None:
        self._fill(json.loads(path.read_text(encoding="utf-8")))

    def _fill(self, data: dict) -> None:
        """Show ``data``: its form fields in the fields (defaults where absent), the rest
        as text."""
        model = data.get("model", MODELS[0])
        self.model.setCurrentIndex(MODELS.index(model) if model in MODELS else 0)
        for box, key, default in ((self.fps, "fps", 10), (self.seconds, "seconds", 120),
                                  (self.seed, "seed", 1)):
            value = data.get(key, default)
            box.setValue(value if isinstance(value, (int, float)) else default)
        rest = {k: v for k, v in data.items() if k not in FORM_FIELDS}
        self.text.setPlainText(readable_json(rest))
        self._check()

    def _check(self) -> bool:
        """Check the scenario now; show the first problem and enable Simulate if none."""
        data = self.data()
        try:
            if isinstance(data, str):
                raise SceneError(data)
            self.scenario = parse_scenario(data)
            problem = ""
        except SceneError as exc:
            self.scenario, problem = None, str(exc)
        self.problem.setText(problem)
        self.buttons.button(QtWidgets.QDialogButtonBox.StandardButton.Ok).setEnabled(not problem)
        return not problem


def readable_json(data: dict) -> str:
    """``data`` indented, with each polygon or list of ``[x, y]`` points on one line."""
    text = _POINT.sub(lambda m: f"[{m.group(1)}, {m.group(2)}]", json.dumps(data, indent=1))
    return _POINTS.sub(lambda m: "[" + re.sub(r",\s+", ", ", m.group(1)) + "]", text)


_POINT = re.compile(r"\[\s*(-?[0-9][0-9.eE+-]*),\s*(-?[0-9][0-9.eE+-]*)\s*\]")
_POINTS = re.compile(r"\[\s*(\[[^\[\]]*\](?:,\s*\[[^\[\]]*\])*)\s*\]")


def _spin(box, limits: tuple, suffix: str):
    box.setRange(*limits)
    box.setSuffix(suffix)
    box.setKeyboardTracking(False)
    if isinstance(box, QtWidgets.QDoubleSpinBox):
        box.setDecimals(1)
    return box


def new_from_simulation(window, dialog: SimulateDialog | None = None) -> bool:
    """Ask for a scenario, then simulate it as a job; its crowd opens, unsaved.

    ``window`` is the :class:`~.main_window.MainWindow`; ``dialog`` one already filled
    and accepted (tests), else the form is shown.  True when the job started.
    """
    from ..simulate.run import SimulationCancelled, simulate

    if window.busy or not window.confirm_discard():
        return False
    if dialog is None:
        dialog = SimulateDialog(window)
        if dialog.exec() != QtWidgets.QDialog.DialogCode.Accepted:
            return False
    scenario = dialog.scenario

    def run():
        try:
            return simulate(scenario, progress=window.jobs.report,
                            cancelled=lambda: window.jobs.cancelled)
        except SimulationCancelled:
            return None

    def done(result) -> None:
        scene, notes = result
        window.set_scene(scene, None, dirty=True)
        window.fit()
        window.statusBar().showMessage(
            f"simulated {scene.n_characters} walkers for {scene.duration():.1f} s "
            f"({scenario.model})" + "".join(f"; {n}" for n in notes), 10000)

    return window.jobs.run(
        "Simulating...", run, done, lambda text: window.show_error("Cannot simulate", text),
        lambda _: window.statusBar().showMessage("simulation cancelled; the scene is as it was",
                                                 5000))
