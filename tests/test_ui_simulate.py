"""File > New from Simulation...: the scenario form, the job's progress bar and Cancel.

The form is driven with keys and mouse clicks (pytest-qt); the menu entry's shortcut
opens it in a real event loop, answered by a timer as a person would.
"""

import json

import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from conftest import SAMPLE_SCENES  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from crowdcage_app.simulate.run import simulate  # noqa: E402
from crowdcage_app.simulate.scenario import MODELS, parse_scenario  # noqa: E402
from crowdcage_app.simulate.templates import BUNDLED, DEFAULT  # noqa: E402
from crowdcage_app.ui.simulate_dialog import SimulateDialog, new_from_simulation  # noqa: E402
from test_ui_editor import messages, settle, show_window  # noqa: E402,F401

OK = QtWidgets.QDialogButtonBox.StandardButton.Ok


@pytest.fixture
def window(qtbot, tmp_path, messages):  # noqa: F811 - the fixture of test_ui_editor
    path = tmp_path / "march.crowd"
    path.write_bytes((SAMPLE_SCENES / "march.crowd").read_bytes())
    win = show_window(qtbot, load_scene(path), path, tmp_path / "state")
    yield win
    win.close()


def typed(qtbot, box, text):
    """Select the spin box's text and type ``text`` + Enter, as a person does."""
    box.setFocus()
    box.selectAll()
    QTest.keyClicks(box, text)
    QTest.keyClick(box, QtCore.Qt.Key.Key_Return)


def edit_text(dialog, change):
    """Change the scenario JSON in the form's text as ``change(data)`` does."""
    data = json.loads(dialog.text.toPlainText())
    change(data)
    dialog.text.setPlainText(json.dumps(data, indent=1))


def test_the_form_starts_from_a_bundled_scenario_and_checks_as_you_type(qtbot):
    dialog = SimulateDialog()
    qtbot.addWidget(dialog)
    assert dialog.template.count() == len(BUNDLED) + 1
    assert dialog.template.currentText() == "corridor"
    assert dialog.data() == json.loads(DEFAULT.read_text())
    assert dialog.buttons.button(OK).isEnabled() and dialog.problem.text() == ""
    # A count of 0 typed into the JSON: one line, and Simulate waits.
    edit_text(dialog, lambda data: data["groups"][0].update(count=0))
    assert "groups[0].count must be an integer in [1, 20000], got 0" in dialog.problem.text()
    assert not dialog.buttons.button(OK).isEnabled()
    dialog.text.setPlainText("{broken")
    assert "not valid JSON" in dialog.problem.text()
    # Another template restores a good scenario; the fields take its values.
    dialog.template.setCurrentIndex(0)
    dialog.template.activated.emit(0)
    assert dialog.data() == json.loads(BUNDLED[0].read_text())
    assert dialog.buttons.button(OK).isEnabled()


def test_the_fields_override_the_text(qtbot):
    dialog = SimulateDialog()
    qtbot.addWidget(dialog)
    typed(qtbot, dialog.seconds, "12")
    typed(qtbot, dialog.seed, "7")
    dialog.model.setCurrentIndex(MODELS.index("social_force"))
    data = dialog.data()
    assert (data["seconds"], data["seed"], data["model"]) == (12.0, 7, "social_force")
    assert dialog.scenario.seconds == 12.0 and dialog.scenario.model == "social_force"


def test_a_scenario_file_fills_the_form(qtbot, tmp_path):
    dialog = SimulateDialog()
    qtbot.addWidget(dialog)
    path = tmp_path / "mine.json"
    scenario = json.loads(DEFAULT.read_text()) | {"seconds": 33, "model": "social_force"}
    path.write_text(json.dumps(scenario))
    assert dialog.load_file(path)
    assert dialog.seconds.value() == 33 and dialog.model.currentText() == "social_force"
    assert dialog.data() == scenario
    assert not dialog.load_file(tmp_path / "missing.json")
    assert "cannot read" in dialog.problem.text() and dialog.data() == scenario


def test_the_menu_shortcut_simulates_into_a_new_unsaved_scene(window, qtbot):
    def answer():
        dialog = QtWidgets.QApplication.activeModalWidget()
        assert isinstance(dialog, SimulateDialog)
        typed(qtbot, dialog.seconds, "8")
        qtbot.mouseClick(dialog.buttons.button(OK), QtCore.Qt.MouseButton.LeftButton)

    QtCore.QTimer.singleShot(200, answer)
    QTest.keyClick(window, QtCore.Qt.Key.Key_N,
                   QtCore.Qt.KeyboardModifier.ControlModifier
                   | QtCore.Qt.KeyboardModifier.ShiftModifier)
    settle(window, qtbot)
    scene = window.scene_data
    expected, _ = simulate(parse_scenario(json.loads(DEFAULT.read_text()) | {"seconds": 8}))
    assert scene.n_characters == expected.n_characters == 140
    assert (scene.points == expected.points).all()
    assert window.path is None and window.dirty
    assert "simulated 140 walkers for 8.0 s" in window.statusBar().currentMessage()
    assert not window.actions["undo"].isEnabled()     # a new scene: nothing to undo


def test_the_job_shows_a_bar_and_cancel_keeps_the_scene(window, qtbot):
    before = window.scene_data
    dialog = SimulateDialog(window)
    qtbot.addWidget(dialog)
    typed(qtbot, dialog.seconds, "600")
    # The second group enters at 590 s: the run goes on long after the first has left.
    edit_text(dialog, lambda data: data["groups"][1].update(start=590))
    assert dialog.scenario is not None, dialog.problem.text()
    assert new_from_simulation(window, dialog)
    qtbot.waitUntil(lambda: window.jobs.progress is not None and window.jobs.progress[0] > 0,
                    timeout=30_000)
    value, maximum = window.jobs.progress
    assert 0 < value < maximum == 1000
    window.jobs.cancel()
    settle(window, qtbot)
    assert window.scene_data is before
    assert window.statusBar().currentMessage().startswith("simulation cancelled")


def test_a_run_that_fails_says_so_and_keeps_the_scene(window, qtbot, messages):  # noqa: F811
    before = window.scene_data
    dialog = SimulateDialog(window)
    qtbot.addWidget(dialog)
    data = json.loads(DEFAULT.read_text())
    data["groups"][0]["count"] = 400          # checked fields, but it cannot be placed
    dialog._fill(data)
    assert dialog.scenario is not None
    assert new_from_simulation(window, dialog)
    settle(window, qtbot)
    assert window.scene_data is before
    assert len(messages["warning"]) == 1 and "do not fit in its area" in messages["warning"][0]


def test_the_text_shows_each_polygon_on_one_line_and_reads_back():
    from crowdcage_app.ui.simulate_dialog import readable_json

    for path in BUNDLED:
        data = json.loads(path.read_text())
        text = readable_json(data)
        assert json.loads(text) == data
    assert '"exit": [[10, 23], [14, 23], [14, 24], [10, 24]],' in text
