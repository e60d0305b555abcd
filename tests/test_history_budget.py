"""The undo history's budget: steps and memory, oldest first out (issue 13, item 1)."""

import numpy as np
import pytest

from conftest import TRAJECTORIES
from crowdcage_app.cli import main
from crowdcage_app.edit.history import Command, History
from crowdcage_app.edit.session import EditParams, EditSession
from crowdcage_app.geometry.cage_build import CageError
from crowdcage_app.scene.fileformat import save_scene
from crowdcage_app.scene.importers import import_trajectories


class Add(Command):
    """Adds one to ``scene["n"]`` and keeps an array of ``size`` bytes."""

    def __init__(self, size=0):
        self.label, self.payload = "add", np.zeros(size, dtype=np.uint8)

    def do(self, scene):
        scene["n"] += 1

    def undo(self, scene):
        scene["n"] -= 1


def test_the_oldest_steps_go_first_past_the_step_budget():
    scene = {"n": 0}
    history = History(scene, max_steps=3)
    for _ in range(10):
        history.push(Add())
    assert scene["n"] == 10 and history.trimmed == 7 and len(history.labels()) == 3
    while history.undo():
        pass
    assert scene["n"] == 7                 # the dropped steps cannot be undone
    history.set_budget(1, 10)
    assert history.trimmed == 7 and not history.can_undo and history.can_redo


def test_the_memory_budget_counts_what_the_steps_hold_and_keeps_the_newest():
    scene = {"n": 0}
    history = History(scene, max_steps=100, max_bytes=2500)
    for _ in range(5):
        history.push(Add(1000))
    assert history.nbytes <= 2500 and len(history.labels()) == 2 and history.trimmed == 3
    history.push(Add(10_000))              # over the budget alone: still undoable
    assert history.labels() == ["add"] and history.nbytes == 10_000
    with pytest.raises(ValueError, match=r"history steps: must be an integer in 1\.\.100000, got 0"):
        history.set_budget(0, 10)
    with pytest.raises(ValueError, match=r"history memory: must be a size in 0\.\.1048576 MB"):
        history.set_budget(5, float("nan"))


@pytest.fixture(scope="module")
def zara02():
    return import_trajectories(TRAJECTORIES / "ucy_zara02" / "obsmat.txt").scene


def drags(session, cage_id, count):
    for k in range(count):
        session.drag(cage_id, [{"point": [-2.0, -4.0 + 0.1 * k], "to": [-1.9, -3.9 + 0.1 * k]}])
        session.release(cage_id)


def test_a_drag_costs_the_values_it_changed_and_the_budget_holds_on_real_data(zara02):
    import copy

    session = EditSession(copy.deepcopy(zara02))
    cage_id = session.lasso([[-6, -8], [2, -8], [2, 0], [-6, 0]], boundary_interactions="relax")
    k = len(session.cage(cage_id).point_indices)
    base = session.history.nbytes
    drags(session, cage_id, 1)
    # Before and after values of the enclosed points, and the cage's mesh before.
    assert session.history.nbytes - base <= 2 * k * 2 * 8 + 64 * 1024
    session.params.history_mb = 3 * (2 * k * 2 * 8) / 2**20
    session.apply_history_budget()
    drags(session, cage_id, 6)
    assert session.history.trimmed > 0
    assert session.history.nbytes <= session.params.history_mb * 2**20
    after = session.scene.points.copy()
    session.undo()
    session.redo()
    np.testing.assert_array_equal(session.scene.points, after)
    session.params.history_steps = 0
    with pytest.raises(CageError, match="history steps: must be an integer in 1..100000"):
        session.apply_history_budget()


def test_crowdcage_edit_takes_the_budget_from_options_and_environment(zara02, tmp_path,
                                                                       monkeypatch, capsys):
    import json

    scene_path, script = tmp_path / "z.crowd", tmp_path / "s.json"
    save_scene(zara02, scene_path)
    script.write_text(json.dumps({"ops": [
        {"op": "lasso", "id": "c1", "polygon": [[-6, -8], [2, -8], [2, 0], [-6, 0]]},
        {"op": "delete", "cage": "c1"}, {"op": "undo"}]}))
    out = tmp_path / "out.crowd"
    assert main(["edit", str(scene_path), str(script), "-o", str(out), "--history-steps", "2"]) == 0
    assert main(["edit", str(scene_path), str(script), "-o", str(tmp_path / "x.crowd"),
                 "--history-steps", "0"]) == 1
    assert "history steps: must be an integer in 1..100000, got 0" in capsys.readouterr().err
    monkeypatch.setenv("CROWDCAGE_HISTORY_MB", "lots")
    assert main(["edit", str(scene_path), str(script), "-o", str(tmp_path / "y.crowd")]) == 1
    assert "CROWDCAGE_HISTORY_MB: expected a number, got 'lots'" in capsys.readouterr().err
    assert not (tmp_path / "x.crowd").exists() and not (tmp_path / "y.crowd").exists()
    assert EditParams().history_steps == 200 and EditParams().history_mb == 1024
