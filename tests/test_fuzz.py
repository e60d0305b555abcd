"""Fuzzing the CLI with mutated real files (issue 13, part 4).

Hypothesis mutates a real ``.crowd`` scene, ETH/UCY obsmat trajectories, an exported
CSV, a motion-capture BVH and an edit script, at the byte level (flips, inserts,
deletions, truncation) and at the structure level (the manifest's values, the arrays'
dtypes and shapes, numbers in text replaced by extremes).  Every case must succeed or
exit 1 with exactly one ``crowdcage: error:`` line: never a traceback, never more than
2 GB of memory, never more than 30 s.  The commands run in a worker process under those
limits (``tests/fuzz_worker.py``), one after another.

A few hundred cases run by default (CI draws the same ones every run); set
``CROWDCAGE_FUZZ_EXAMPLES`` for more per format.
"""

import io
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import BVH, SAMPLE_SCENES, TRAJECTORIES

EXAMPLES = int(os.environ.get("CROWDCAGE_FUZZ_EXAMPLES", "75"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
EXTREMES = ["nan", "inf", "-inf", "1e308", "-1e308", "1e300", "0", "-1", "99999999999",
            "1e-320", "", "x", "-0"]
SCRIPT = {"ops": [
    {"op": "lasso", "id": "c1", "polygon": [[-5, -5], [5, -5], [5, 5], [-5, 5]]},
    {"op": "drag", "cage": "c1", "handles": [{"point": [0, 0], "to": [0.5, 0.5]}]},
    {"op": "release", "cage": "c1"},
    {"op": "sort_tracks", "key": "x"},
    {"op": "avoid_collisions", "radius": 0.3, "max_iterations": 3}]}


class Worker:
    """The worker process; restarted when a case kills it."""

    def __init__(self) -> None:
        self.process = None

    def run(self, argv: list[str]) -> dict:
        if self.process is None or self.process.poll() is not None:
            self.process = subprocess.Popen(
                [sys.executable, str(Path(__file__).with_name("fuzz_worker.py"))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                env=dict(os.environ, QT_QPA_PLATFORM="offscreen"))
            assert json.loads(self.process.stdout.readline()) == {"ready": True}
        self.process.stdin.write(json.dumps(argv) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            self.process.wait()
            pytest.fail(f"the CLI process died on {argv} (exit {self.process.returncode}: "
                        f"over 2 GB of memory, or a crash)")
        return json.loads(line)

    def close(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.stdin.close()
            self.process.wait(timeout=30)


@pytest.fixture(scope="module")
def worker():
    w = Worker()
    yield w
    w.close()


@pytest.fixture(scope="module")
def seeds(tmp_path_factory, worker):
    """The real files the cases start from."""
    folder = tmp_path_factory.mktemp("seeds")
    obsmat = folder / "zara01.txt"
    lines = (TRAJECTORIES / "ucy_zara01" / "obsmat.txt").read_text().splitlines()[:400]
    obsmat.write_text("\n".join(lines) + "\n")
    csv = folder / "hopping.csv"
    answer = worker.run(["export", str(SAMPLE_SCENES / "hopping.crowd"), "--format", "csv",
                         "-o", str(csv)])
    assert answer["rc"] == 0, answer
    script = folder / "edit.json"
    script.write_text(json.dumps(SCRIPT))
    return {"crowd": (SAMPLE_SCENES / "hopping.crowd").read_bytes(),
            "obsmat": obsmat.read_bytes(), "csv": csv.read_bytes(),
            "bvh": (BVH / "cmu_131_02.bvh").read_bytes(), "script": script.read_bytes(),
            "obsmat_path": obsmat}


def check(answer: dict, argv: list[str]) -> None:
    assert answer["error"] is None, f"{argv}: a traceback\n{answer['error']}"
    assert answer["rc"] in (0, 1), f"{argv}: exit {answer['rc']}: {answer['stderr']}"
    if answer["rc"] == 1:
        lines = answer["stderr"].strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("crowdcage: error: "), \
            f"{argv}: not one error line: {answer['stderr']!r}"


# -- mutations ----------------------------------------------------------------------------
@st.composite
def byte_mutation(draw, data: bytes) -> bytes:
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        if not data:
            break
        kind = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "repeat"]))
        at = draw(st.integers(0, len(data) - 1))
        if kind == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 64))]
        elif kind == "truncate":
            del data[at:]
        else:
            data[at:at] = data[at:at + draw(st.integers(1, 256))] * draw(st.integers(1, 4))
    return bytes(data)


NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


@st.composite
def token_mutation(draw, data: bytes) -> bytes:
    """Numbers replaced by extremes, lines dropped or repeated."""
    spans = [m.span() for m in NUMBER.finditer(data)]
    out = data
    for start, end in sorted(draw(st.lists(st.sampled_from(spans), min_size=1, max_size=6,
                                           unique=True)), reverse=True) if spans else []:
        out = out[:start] + draw(st.sampled_from(EXTREMES)).encode() + out[end:]
    lines = out.split(b"\n")
    if len(lines) > 2 and draw(st.booleans()):
        k = draw(st.integers(0, len(lines) - 1))
        lines[k:k + 1] = [] if draw(st.booleans()) else [lines[k]] * draw(st.integers(2, 5))
    return b"\n".join(lines)


def _leaves(value, path=()):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(value, list):
        for k, v in enumerate(value):
            yield from _leaves(v, path + (k,))
    yield path


@st.composite
def crowd_mutation(draw, data: bytes) -> bytes:
    """A scene file with a manifest value replaced, an array swapped for another dtype
    or shape (or a header declaring more than it holds), or a member missing."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    kind = draw(st.sampled_from(["manifest", "array", "header", "drop"]))
    arrays = sorted(n for n in members if n.endswith(".npy"))
    if kind == "manifest":
        manifest = json.loads(members["manifest.json"])
        path = draw(st.sampled_from(list(_leaves(manifest))))
        value = draw(st.sampled_from([None, -1, 0, 1e308, "x", [], {}, 10**12, True, 2.5]))
        if path:
            parent = manifest
            for key in path[:-1]:
                parent = parent[key]
            parent[path[-1]] = value
        else:
            manifest = value
        members["manifest.json"] = json.dumps(manifest).encode()
    elif kind == "array":
        name = draw(st.sampled_from(arrays))
        dtype = draw(st.sampled_from(["int64", "float64", "float32", "bool", "int8"]))
        shape = tuple(draw(st.lists(st.integers(0, 50), min_size=0, max_size=3)))
        out = io.BytesIO()
        np.save(out, np.ones(shape, dtype=dtype) * draw(st.sampled_from([0, 1, -1, 1e300, 7])))
        members[name] = out.getvalue()
    elif kind == "header":
        name = draw(st.sampled_from(arrays))
        out = io.BytesIO()
        np.lib.format.write_array_header_1_0(out, {
            "descr": "<f8", "fortran_order": False,
            "shape": (draw(st.sampled_from([10**6, 10**11, 2**40])), 2)})
        members[name] = out.getvalue() + members[name][128:]
    else:
        del members[draw(st.sampled_from(sorted(members)))]
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
        for name, payload in members.items():
            zf.writestr(name, payload)
    return out.getvalue()


# -- the cases ----------------------------------------------------------------------------
def _case(tmp_path, suffix: str, payload: bytes) -> Path:
    path = tmp_path / f"case{len(list(tmp_path.iterdir()))}{suffix}"
    path.write_bytes(payload)
    return path


@FUZZ
@given(data=st.data())
def test_mutated_scene_files(worker, seeds, tmp_path, data):
    mutate = data.draw(st.sampled_from([byte_mutation, crowd_mutation]))
    path = _case(tmp_path, ".crowd", data.draw(mutate(seeds["crowd"])))
    for argv in (["info", str(path)], ["export", str(path), "--format", "csv",
                                       "-o", str(tmp_path / "out.csv")]):
        check(worker.run(argv), argv)


@FUZZ
@given(data=st.data())
def test_mutated_trajectories(worker, seeds, tmp_path, data):
    fmt = data.draw(st.sampled_from(["obsmat", "csv"]))
    mutate = data.draw(st.sampled_from([byte_mutation, token_mutation]))
    path = _case(tmp_path, ".txt" if fmt == "obsmat" else ".csv", data.draw(mutate(seeds[fmt])))
    argv = ["import", str(path), "-o", str(tmp_path / "out.crowd"), "--format", fmt]
    check(worker.run(argv), argv)


@pytest.fixture(scope="module")
def jupedsim_run(tmp_path_factory):
    """A small JuPedSim run (the fixture of tests/test_jupedsim_import.py), as bytes."""
    pytest.importorskip("jupedsim")
    from test_jupedsim_import import run as make_run

    return make_run.__wrapped__(tmp_path_factory).read_bytes()


@FUZZ
@given(data=st.data())
def test_mutated_jupedsim_runs(worker, jupedsim_run, tmp_path, data):
    path = _case(tmp_path, ".sqlite", data.draw(byte_mutation(jupedsim_run)))
    argv = ["import", str(path), "-o", str(tmp_path / "out.crowd")]
    check(worker.run(argv), argv)


def _text_case_argv(kind: str, path: Path, seeds: dict, out: Path) -> list[str]:
    """The command a mutated BVH (as an imported crowd's clip) or script is run with."""
    if kind == "bvh":
        return ["import", str(seeds["obsmat_path"]), "-o", str(out), "--format", "obsmat",
                "--clip", str(path)]
    return ["edit", str(SAMPLE_SCENES / "hopping.crowd"), str(path), "-o", str(out)]


@pytest.mark.parametrize("kind, suffix", [("bvh", ".bvh"), ("script", ".json")])
@FUZZ
@given(data=st.data())
def test_mutated_motion_capture_and_edit_scripts(worker, seeds, tmp_path, kind, suffix, data):
    mutate = data.draw(st.sampled_from([byte_mutation, token_mutation]))
    path = _case(tmp_path, suffix, data.draw(mutate(seeds[kind])))
    argv = _text_case_argv(kind, path, seeds, tmp_path / "out.crowd")
    check(worker.run(argv), argv)
