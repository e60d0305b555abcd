"""Dragging spatial cages through the EditSession: S-curve, interactions, undo, failures."""

import json
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from crowdcage_app.cli import main
from crowdcage_app.edit.session import EditSession
from crowdcage_app.edit.handles import EditError
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import records_equal
from crowdcage_app.scene.sampling import positions_at

from conftest import SAMPLE_SCENES, TRAJECTORIES

MARCH = SAMPLE_SCENES / "march.crowd"


def box(scene, pad=1.0):
    x0, y0, x1, y1 = scene.extent()
    return [[x0 - pad, y0 - pad], [x1 + pad, y0 - pad], [x1 + pad, y1 + pad], [x0 - pad, y1 + pad]]


def s_curve_handles(scene, amplitude=4.0, count=9):
    x0, y0, x1, y1 = scene.extent()
    cy = (y0 + y1) / 2
    xs = np.linspace(x0 + 5, x1 - 5, count)
    return [{"point": [float(x), cy], "to": [float(x), cy + amplitude * np.sin(2 * np.pi * (x - x0) / (x1 - x0))]}
            for x in xs]


def neighbour_ratio_range(before, after, step=0.5):
    """Range over time of each character's nearest-neighbour distance, after / before."""
    lo, hi = np.inf, 0.0
    for t in np.arange(before.times.min(), before.times.max(), step):
        p0, _, present = positions_at(before, t)
        p1, _, _ = positions_at(after, t)
        if present.sum() < 2:
            continue
        d0, nearest = cKDTree(p0[present]).query(p0[present], k=2)
        q = p1[present]
        ratio = np.linalg.norm(q - q[nearest[:, 1]], axis=1) / d0[:, 1]
        lo, hi = min(lo, ratio.min()), max(hi, ratio.max())
    return lo, hi


def test_s_curve_of_the_march_keeps_neighbour_distances_and_undoes_bit_for_bit():
    original = load_scene(MARCH)
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(box(original))
    with_cage = session.scene.copy()
    timings = session.drag(cage, s_curve_handles(original))
    assert timings["solve_ms"] > 0
    snapped = session.release(cage)
    assert 0.5 <= snapped["edge_ratio_range"][0] and snapped["edge_ratio_range"][1] <= 2.0
    edited = session.scene
    moved = np.abs(edited.points[:, 1] - original.points[:, 1]).max()
    assert moved > 3.0  # the block really bent
    lo, hi = neighbour_ratio_range(original, edited)
    assert 0.5 <= lo and hi <= 2.0, (lo, hi)
    assert np.array_equal(edited.times, original.times)
    after = edited.copy()
    assert session.undo()  # drag + release are one step
    assert records_equal(session.scene, with_cage)
    assert session.redo()
    assert records_equal(session.scene, after)
    assert session.undo() and session.undo()
    assert records_equal(session.scene, original)
    assert not session.undo()


def test_interactions_inside_the_cage_are_kept_on_real_data():
    """zara01 with its groups: a stretch keeps eq. (1) far better with E_M than without."""
    from crowdcage_app.edit.quality import interaction_residuals

    def stretched(weights):
        scene = import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt").scene
        session = EditSession(scene)
        session.params.weights = weights
        cage = session.lasso(box(scene, pad=0.5))
        b = session.cage(cage).boundary
        right, left = int(np.argmax(b[:, 0])), int(np.argmin(b[:, 0]))
        session.drag(cage, [{"vertex": right, "to": (b[right] + [4.0, 1.0]).tolist()}],
                     [{"vertex": left}])
        assert np.abs(session.scene.points - scene_before.points).max() > 1.0
        return interaction_residuals(session.scene)["spatial_max_m"]

    scene_before = import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt").scene
    kept = stretched({"c": 100.0, "m": 20.0, "b": 20.0})
    free = stretched({"c": 100.0, "m": 0.0, "b": 0.0})
    # Frames are kept in the edge range and under the amplification bound, which
    # shortens both stretches (so not quite the same drag): 0.12 against 0.39 m here.
    assert kept < 0.4 * free, (kept, free)


@pytest.mark.parametrize("handles, message", [
    ([{"vertex": 0, "to": [float("nan"), 0.0]}], r"two numbers within \+-1e\+07"),
    ([{"vertex": 999, "to": [0.0, 0.0]}], "vertices 0..39"),
    ([{"to": [0.0, 0.0]}], "exactly one of 'vertex' or 'point'"),
    ([], "at least one handle"),
])
def test_bad_drags_are_refused_and_leave_the_scene(handles, message):
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(box(session.scene))
    before = session.scene.copy()
    with pytest.raises(EditError, match=message):
        session.drag(cage, handles)
    assert records_equal(session.scene, before)


def test_release_without_a_drag_is_refused():
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(box(session.scene))
    with pytest.raises(EditError, match="not being dragged"):
        session.release(cage)


def test_edit_command_end_to_end_with_report(tmp_path, capsys):
    scene = load_scene(MARCH)
    script = {"ops": [
        {"op": "lasso", "id": "c1", "polygon": box(scene)},
        {"op": "drag", "cage": "c1", "handles": s_curve_handles(scene), "note": "extra fields are fine"},
        {"op": "release", "cage": "c1"},
        {"op": "undo"}, {"op": "redo"},
    ]}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(script))
    out, report = tmp_path / "out.crowd", tmp_path / "report.json"
    assert main(["edit", str(MARCH), str(path), "-o", str(out), "--report", str(report)]) == 0
    entries = json.loads(report.read_text())["ops"]
    assert [e["op"] for e in entries] == ["lasso", "drag", "release", "undo", "redo"]
    assert all(e["wall_ms"] >= 0 and e["quality"]["time_monotonic"] for e in entries)
    lo, hi = entries[2]["quality"]["edge_ratio_range"]
    assert 0.5 <= lo <= hi <= 2.0
    assert "spatial_max_m" in entries[2]["quality"] and entries[2]["quality"]["min_distance_m"] > 0.3
    edited = load_scene(out)
    assert len(edited.cages) == 1 and np.abs(edited.points - scene.points).max() > 3.0
    assert records_equal(load_scene(MARCH), scene)


@pytest.mark.parametrize("ops, message", [
    ([{"op": "frob"}], "op 0: unknown op 'frob'"),
    ([{"op": "lasso"}], r"op 0 \(lasso\): missing field 'polygon'"),
    ([{"op": "lasso", "polygon": [[0, -5], [10, -5], [10, 5]]}, {"op": "release", "cage": "c9"}],
     r"op 1 \(release\): .*'c9'"),
    ([{"op": "merge", "cages": ["c1", "c1"]}], r"op 0 \(merge\): cannot merge cage 'c1' with itself"),
    ([{"op": "avoid_collisions", "radius": -1.0}], r"op 0 \(avoid_collisions\): .*radius"),
    ([{"op": "avoid_collisions", "strategy": "wait"}], r"op 0 \(avoid_collisions\): strategy: 'wait'"),
])
def test_script_errors_name_the_op_and_write_nothing(tmp_path, capsys, ops, message):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"ops": ops}))
    out = tmp_path / "out.crowd"
    code = main(["edit", str(MARCH), str(path), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not out.exists()


def test_a_scene_without_interactions_drags_too():
    """table2 scenes and imports without groups have no interactions at all."""
    from crowdcage_app.scene.samples import table2
    scene = table2("a")
    assert len(scene.spatial) == 0 and len(scene.temporal) == 0
    session = EditSession(scene)
    cage = session.lasso(box(scene), max_vertices=15)
    b = session.cage(cage).boundary
    session.drag(cage, [{"vertex": 0, "to": (b[0] + [2.0, 1.0]).tolist()}], [{"vertex": 7}])
    session.release(cage)
    assert np.isfinite(session.scene.points).all()

