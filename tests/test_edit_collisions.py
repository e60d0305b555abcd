"""Collision avoidance through the session and the edit script: one undo step, cages rebuilt."""

import json

import numpy as np

from crowdcage_app.cli import main
from crowdcage_app.edit.quality import min_distance
from crowdcage_app.edit.session import EditSession
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.model import records_equal

from conftest import SAMPLE_SCENES, TRAJECTORIES

CROSSING = SAMPLE_SCENES / "crossing.crowd"


def test_session_resolves_the_crossing_in_one_undo_step_and_rebuilds_cages():
    scene = load_scene(CROSSING)
    session = EditSession(scene)
    x0, y0, x1, y1 = scene.extent()
    cage = session.lasso([[x0 - 1, y0 - 1], [x1 + 1, y0 - 1], [x1 + 1, y1 + 1], [x0 - 1, y1 + 1]])
    with_cage = session.scene.copy()
    assert min_distance(scene, step=0.1) < 0.3
    session.params.collision_strategy = "spatial"     # as the parameters panel sets it
    report = session.avoid_collisions(radius=0.3)
    assert report["strategy"] == "spatial"
    assert report["pairs_closer_than_r_after"] == 0
    edited = session.scene
    assert np.array_equal(edited.times, with_cage.times)  # the spatial strategy keeps timing
    rebuilt = session.cage(cage)
    assert np.allclose(rebuilt.mvc @ rebuilt.boundary, edited.points[rebuilt.point_indices], atol=1e-9)
    assert session.undo() and records_equal(session.scene, with_cage)


def test_avoid_collisions_script_op(tmp_path, capsys):
    source = TRAJECTORIES / "ucy_univ" / "students003.txt"
    scene_path = tmp_path / "univ.crowd"
    assert main(["import", str(source), "-o", str(scene_path), "-q"]) == 0
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"ops": [{"op": "avoid_collisions", "radius": 0.3,
                                           "strategy": "spatial"}]}))
    out, report = tmp_path / "out.crowd", tmp_path / "r.json"
    assert main(["edit", str(scene_path), str(script), "-o", str(out), "--report", str(report)]) == 0
    entry = json.loads(report.read_text())["ops"][0]
    assert entry["result"]["pairs_closer_than_r_after"] == 0
    assert entry["result"]["pairs_closer_than_r_before"] > 0
    assert entry["result"]["strategy"] == "spatial"
    # The spatial strategy keeps every frame's time.
    assert np.array_equal(load_scene(out).times, load_scene(scene_path).times)


def test_resolve_overlap_script_op(tmp_path):
    # The crossing as two cages laid over each other: one around the east-west lanes,
    # one around what is left of the north-south lanes.
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"ops": [
        {"op": "lasso", "id": "ew", "polygon": [[-20, -3], [20, -3], [20, 3], [-20, 3]]},
        {"op": "lasso", "id": "ns", "polygon": [[-3, -20], [3, -20], [3, 20], [-3, 20]]},
        {"op": "resolve_overlap", "cages": ["ew", "ns"], "radius": 0.3, "keep": "merged",
         "strategy": "spatial"}]}))
    out, report = tmp_path / "out.crowd", tmp_path / "r.json"
    assert main(["edit", str(CROSSING), str(script), "-o", str(out), "--report", str(report)]) == 0
    result = json.loads(report.read_text())["ops"][2]["result"]
    assert result["cages"]["keep"] == "merged" and result["cages"]["cage_ids"] == ["ew", "ns"]
    assert [c.id for c in load_scene(out).cages] == [result["cages"]["id"]]
    assert result["pairs_closer_than_r_before"] > 0 and result["collisions"]["fixed"] > 0
    assert result["collisions"]["left"] < result["collisions"]["found"]


def test_summary_says_what_changed_in_one_line():
    from crowdcage_app.edit.collision_edit import summary

    report = {"radius": 0.3, "pairs_closer_than_r_before": 12, "pairs_closer_than_r_after": 2,
              "deviation": {"max_m": 0.0}, "time_shift": {"max_s": 1.25, "warped_characters": 1},
              "waits": {"mean_waiting_s": 1.25}}
    assert summary(report) == ("12 close pairs -> 2 (r = 0.30 m); 1 walker waits, up to 1.2 s "
                               "(mean 1.2 s)")
    report["time_shift"] = {"max_s": 0.0, "warped_characters": 0}
    report["deviation"] = {"max_m": 0.44}
    assert summary(report) == "12 close pairs -> 2 (r = 0.30 m); paths moved up to 0.4 m"


def test_the_waiting_cost_reaches_the_planner_from_a_script_and_from_the_session_params():
    from crowdcage_app.edit.script import run_script

    from test_collisions import head_on_pair

    session = EditSession(head_on_pair())
    reports = run_script(session, [{"op": "avoid_collisions", "radius": 0.5, "max_push": 0.0,
                                    "wait_cost": 3.0}])
    result = reports[-1]["result"]
    assert result["auto"]["wait_cost"] == 3.0 and result["collisions"]["left"] == 0
    session.undo()
    session.params.collision_wait_cost = 0.25
    assert session.avoid_collisions(radius=0.5, max_push=0.0)["auto"]["wait_cost"] == 0.25


def test_plans_that_leave_collisions_are_tried_again_with_longer_waits(monkeypatch):
    """When the plans with waits up to 3 s leave collisions the cages cannot part, auto
    plans again with waits up to 4 s and keeps the try that leaves fewer; a try that
    clears the crowd is kept as it is.  (The real cases take a minute: the crossing at
    r = 0.5 with a waiting cost of 0.9 leaves 196 pairs with 3 s waits and 1 with 4 s.)"""
    from crowdcage_app.edit import collision_edit
    from crowdcage_app.solve.collision_detect import Collisions
    from crowdcage_app.solve.collision_resolve import RelaxLog

    from test_collisions import head_on_pair

    scene = head_on_pair()
    one = Collisions(np.array([0]), np.array([1]), *np.zeros((4, 1)))

    def run(left_by_wait):
        calls = []

        def fake(scene, radius, max_iterations, obstacles_only, strategy, *rest, **options):
            wait = options.get("max_wait", collision_edit.ZipperParams.max_wait)
            calls.append(("push" if strategy == "spatial" and "wait_cost" not in options
                          else f"wait {wait:g}"))
            if calls[-1] == "push":
                return scene.points, scene.times, RelaxLog(found=one, left=one)
            left = left_by_wait[wait]
            log = RelaxLog(found=one, left=one if left else Collisions.empty(),
                           converged=not left, planned=True)
            return scene.points + wait, scene.times, log

        monkeypatch.setattr(collision_edit, "_relax", fake)
        points, _, report = collision_edit.avoid_collisions(scene, 0.5, max_push=0.0)
        return calls, points, report

    calls, points, report = run({3.0: True, 4.0: False})
    assert calls == ["push", "wait 3", "wait 4"] and report["auto"]["max_wait_s"] == 4.0
    np.testing.assert_array_equal(points, scene.points + 4.0)
    calls, points, report = run({3.0: False, 4.0: False})
    assert calls == ["push", "wait 3"] and report["auto"]["max_wait_s"] == 3.0
    calls, points, report = run({3.0: True, 4.0: True})    # no better: the shorter waits
    assert calls == ["push", "wait 3", "wait 4"] and report["auto"]["max_wait_s"] == 3.0
    np.testing.assert_array_equal(points, scene.points + 3.0)
