"""Recovery tested for real (issue 13, part 5): the editor, run in its own process on a
scene and edited through ``--script``, is killed with SIGKILL after an autosave; the
next start offers the copy, which restores the edit bit for bit."""

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtWidgets  # noqa: E402

from conftest import SAMPLE_SCENES  # noqa: E402
from crowdcage_app.edit.script import run_script  # noqa: E402
from crowdcage_app.edit.session import EditSession  # noqa: E402
from crowdcage_app.scene.fileformat import load_scene  # noqa: E402
from crowdcage_app.scene.model import SceneError, records_equal  # noqa: E402
from crowdcage_app.ui import recovery  # noqa: E402
from test_ui_editor import messages, show_window  # noqa: E402,F401

OPS = [{"op": "lasso", "id": "c1", "polygon": [[20, -4], [40, -4], [40, 4], [20, 4]]},
       {"op": "drag", "cage": "c1", "handles": [{"point": [30, 0], "to": [31, 2]}],
        "pins": [{"point": [24, 0]}]},
       {"op": "release", "cage": "c1"},
       {"op": "lasso", "id": "t1", "space": "temporal",
        "polygon": [[5, 4.5], [12, 4.5], [12, 20.5], [5, 20.5]]},
       {"op": "drag", "cage": "t1", "handles": [{"point": [8.5, 12], "to": [9.5, 12]}]},
       {"op": "release", "cage": "t1"}]


def test_a_killed_editor_offers_its_autosave_and_it_restores_the_edit(
        qtbot, tmp_path, messages):  # noqa: F811 - the fixture imported above
    scene_path = tmp_path / "march.crowd"
    shutil.copy(SAMPLE_SCENES / "march.crowd", scene_path)
    script = tmp_path / "edit.json"
    script.write_text(json.dumps({"ops": OPS}))
    state = tmp_path / "state"
    env = dict(os.environ, CROWDCAGE_STATE_DIR=str(state), CROWDCAGE_AUTOSAVE_S="0.5",
               QT_QPA_PLATFORM="offscreen")
    editor = subprocess.Popen([sys.executable, "-m", "crowdcage_app.cli", str(scene_path),
                               "--script", str(script)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    copy = recovery.Recovery(state / "recovery").copy_path(scene_path)
    expected = EditSession(load_scene(scene_path))
    run_script(expected, OPS)
    try:
        # Autosaves also run between the script's ops: wait for one of the whole edit.
        deadline = time.monotonic() + 120
        while not (copy.with_suffix(".json").exists()
                   and records_equal(load_scene(copy), expected.scene)):
            assert editor.poll() is None, editor.stderr.read().decode()
            assert time.monotonic() < deadline, "no autosave of the whole edit within 2 minutes"
            time.sleep(0.2)
    finally:
        editor.send_signal(signal.SIGKILL)
        editor.wait(timeout=30)
    assert editor.returncode == -signal.SIGKILL
    # The file on disk is untouched; the copy holds the edits.
    assert records_equal(load_scene(scene_path), load_scene(SAMPLE_SCENES / "march.crowd"))

    answers = QtWidgets.QMessageBox.StandardButton
    messages["answer"]["value"] = answers.Yes
    window = show_window(qtbot, load_scene(scene_path), scene_path, state)
    try:
        assert window.offer_recovery()
        window.jobs.wait()
        assert messages["question"] and "did not close normally" in messages["question"][-1]
        assert records_equal(window.session.scene, expected.scene)
        assert window.dirty
    finally:
        messages["answer"]["value"] = answers.Discard
        window.close()


def test_the_autosave_interval_is_settable_and_bounded(monkeypatch):
    monkeypatch.setenv("CROWDCAGE_AUTOSAVE_S", "2.5")
    assert recovery.autosave_interval_ms() == 2500
    for bad in ("0", "nan", "soon", "1e9"):
        monkeypatch.setenv("CROWDCAGE_AUTOSAVE_S", bad)
        with pytest.raises(SceneError, match=r"CROWDCAGE_AUTOSAVE_S: must be seconds in "
                                             r"\[0\.1, 86400\]"):
            recovery.autosave_interval_ms()
    monkeypatch.delenv("CROWDCAGE_AUTOSAVE_S")
    assert recovery.autosave_interval_ms() == 60_000


SAVER = """
import sys
from crowdcage_app.scene.fileformat import load_scene, save_scene
scene, target = load_scene(sys.argv[1]), sys.argv[2]
scene.metadata["saves"] = 0
print("ready", flush=True)
while True:
    scene.metadata["saves"] += 1
    save_scene(scene, target)
"""


def test_a_save_killed_at_random_moments_leaves_a_loadable_file(tmp_path):
    """20 saves of march.crowd (120,200 points) each killed at a random moment: the
    file is always a whole scene, the previous one or the new one."""
    target = tmp_path / "scene.crowd"
    shutil.copy(SAMPLE_SCENES / "march.crowd", target)
    original = load_scene(SAMPLE_SCENES / "march.crowd")
    rng = random.Random(14)
    mid_save = 0
    for _ in range(20):
        saver = subprocess.Popen([sys.executable, "-c", SAVER, str(SAMPLE_SCENES / "march.crowd"),
                                  str(target)], stdout=subprocess.PIPE, text=True)
        assert saver.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.08))
        saver.send_signal(signal.SIGKILL)
        saver.wait(timeout=30)
        scene = load_scene(target)            # never a half-written file
        scene.metadata.pop("saves", None)
        assert records_equal(scene, original)
        # A kill during a save leaves its temporary file (and only that) beside it.
        left = [p for p in tmp_path.iterdir() if p != target]
        assert all(p.name.startswith(".scene.crowd.") and p.suffix == ".tmp" for p in left)
        mid_save += bool(left)
        for p in left:
            p.unlink()
    assert mid_save >= 1, "no kill landed during a save"
