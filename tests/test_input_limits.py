"""Hostile input is refused in one line before anything is allocated (issue 13, part 3):
sizes declared in a file, JSON nesting, coordinates, and the range of every parameter."""

import io
import json
import resource
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from conftest import SAMPLE_SCENES
from crowdcage_app.edit.script import ScriptError, load_script, run_script
from crowdcage_app.edit.session import EditSession
from crowdcage_app.scene.fileformat import SceneFileError, load_scene
from crowdcage_app.scene.limits import JSON_DEPTH
from crowdcage_app.scene.model import SceneError, records_equal

HOPPING = SAMPLE_SCENES / "hopping.crowd"
MARCH = SAMPLE_SCENES / "march.crowd"
BLOCK = [[0, -5], [20, -5], [20, 5], [0, 5]]


def rewritten(tmp_path, name, change):
    """hopping.crowd with ``change(member, data) -> data`` applied to its members."""
    out = tmp_path / name
    with zipfile.ZipFile(HOPPING) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zout:
        for member in zin.namelist():
            zout.writestr(member, change(member, zin.read(member)))
    return out


def huge_points(member, data):
    if member != "arrays/points.npy":
        return data
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**11, 2)})
    return header.getvalue() + data[128:]


def nested_manifest(member, data):
    return b"[" * 100_000 + b"]" * 100_000 if member == "manifest.json" else data


def far_point(member, data):
    if member != "arrays/points.npy":
        return data
    points = np.load(io.BytesIO(data))
    points[5] = 1e300
    out = io.BytesIO()
    np.save(out, points)
    return out.getvalue()


@pytest.mark.parametrize("change, message", [
    (huge_points, r"declares 200,000,000,000 values \(1,600,000,000,000 bytes\) but the file "
                  r"holds [\d,]+ bytes"),
    (nested_manifest, f"manifest.json: JSON nested {JSON_DEPTH + 1} deep; at most {JSON_DEPTH}"),
    (far_point, r"points: character 0 .* outside \+-1e\+06 m .* at frame 5"),
])
def test_a_hostile_scene_file_gets_one_line(tmp_path, change, message):
    path = rewritten(tmp_path, "bad.crowd", change)
    with pytest.raises(SceneFileError, match=message) as excinfo:
        load_scene(path)
    assert "\n" not in str(excinfo.value)


def test_the_cli_refuses_a_huge_declared_array_within_bounded_memory(tmp_path):
    path = rewritten(tmp_path, "huge.crowd", huge_points)

    def limit():        # 2 GB of address space: a load that allocated would die here
        resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
    run = subprocess.run([sys.executable, "-m", "crowdcage_app.cli", "info", str(path)],
                         capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert run.returncode == 1
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("crowdcage: error: ") and "declares" in lines[0]


def test_a_deeply_nested_script_is_refused(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text('{"ops": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ScriptError, match=f"nested {JSON_DEPTH + 1} deep"):
        load_script(path)
    path.write_text(json.dumps({"ops": [{"op": "lasso", "polygon": BLOCK, "note": "[[[[" * 50}]}))
    assert load_script(path)[0]["op"] == "lasso"      # brackets inside strings do not count


@pytest.mark.parametrize("op, message", [
    ({"op": "lasso", "polygon": [[0, 0], [1e300, 0], [0, 1e300]]},
     r"op 0 \(lasso\): lasso: point \[1e\+300, 0.0\] is outside \+-1e\+07"),
    ({"op": "lasso", "polygon": BLOCK, "max_vertices": 100_000},
     r"max_vertices: must be an integer in \[3, 400\], got 100000"),
    ({"op": "lasso", "polygon": BLOCK, "margin": 1e9},
     r"margin: must be a distance in \(0, 100\]"),
    ({"op": "avoid_collisions", "radius": 1000},
     r"radius: must be a distance in \(0, 10\] metres, got 1000"),
    ({"op": "avoid_collisions", "max_iterations": 100_000},
     r"max_iterations: must be an integer in \[1, 1000\]"),
    ({"op": "avoid_collisions", "max_push": -1},
     r"max_push: must be a distance >= 0"),
    ({"op": "avoid_collisions", "wait_cost": 1e6},
     r"wait_cost: must be a number in \[0\.01, 100\]"),
])
def test_parameters_out_of_range_are_refused_with_their_range(op, message):
    session = EditSession(load_scene(MARCH))
    before = session.scene.copy()
    with pytest.raises(ScriptError, match=message) as excinfo:
        run_script(session, [op])
    assert "\n" not in str(excinfo.value)
    assert records_equal(session.scene, before)


def test_a_handle_far_outside_the_world_is_refused():
    session = EditSession(load_scene(MARCH))
    cage = session.lasso(BLOCK)
    with pytest.raises(SceneError, match=r"handle 'to' must be two numbers within \+-1e\+07"):
        session.drag(cage, [{"point": [10.0, 0.0], "to": [1e300, 0.0]}])


def test_a_failing_op_is_named_not_the_save_at_the_end():
    """A paper-model temporal drag without its release leaves time running backwards:
    the message names the drag and prints plain numbers."""
    session = EditSession(load_scene(MARCH))
    ops = [{"op": "lasso", "id": "t", "space": "temporal",
            "polygon": [[2.0, 9.5], [12.0, 9.5], [12.0, 60.5], [2.0, 60.5]]},
           {"op": "drag", "cage": "t", "handles": [{"point": [7.0, 35.0], "to": [37.0, 35.0]}],
            "pins": [{"vertex": 0}], "model": "paper"}]
    with pytest.raises(ScriptError) as excinfo:
        run_script(session, ops)
    text = str(excinfo.value)
    assert text.startswith("op 1 (drag): leaves the scene invalid: times: ")
    assert "np.float64" not in text and "a drag op needs its release op" in text
