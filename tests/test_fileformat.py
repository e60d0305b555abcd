"""Scene files: exact round trips, clear refusals, atomic saves."""

import dataclasses
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from crowdcage_app.edit.session import EditSession
from crowdcage_app.scene import fileformat
from crowdcage_app.scene.fileformat import FORMAT_VERSION, SceneFileError, load_scene, save_scene
from crowdcage_app.scene.model import (SceneError, SpatialInteractions, TemporalInteractions,
                                        records_equal)

from strategies import scenes, simple_scene


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=scenes())
def test_load_of_save_is_the_same_scene_bit_for_bit(tmp_path_factory, scene):
    path = tmp_path_factory.mktemp("rt") / "scene.crowd"
    save_scene(scene, path)
    again = load_scene(path)
    assert records_equal(scene, again)
    save_scene(again, path.with_name("again.crowd"))
    assert path.read_bytes() == path.with_name("again.crowd").read_bytes()


def test_records_equal_sees_a_single_bit(tmp_path):
    scene = simple_scene()
    other = scene.copy()
    other.points.view(np.uint64)[3, 1] ^= 1
    assert not records_equal(scene, other)
    assert records_equal(scene, scene.copy())


def _write_manifest(path, manifest, arrays=None):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("manifest.json", json.dumps(manifest))
        for name, data in (arrays or {}).items():
            zf.writestr(name, data)


def test_newer_format_version_is_refused_with_a_clear_message(tmp_path):
    path = tmp_path / "future.crowd"
    save_scene(simple_scene(), path)
    with zipfile.ZipFile(path) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        arrays = {n: zf.read(n) for n in zf.namelist() if n != "manifest.json"}
    manifest["version"] = FORMAT_VERSION + 1
    _write_manifest(path, manifest, arrays)
    with pytest.raises(SceneFileError, match=rf"format {FORMAT_VERSION + 1} by a newer CrowdCage.*update CrowdCage"):
        load_scene(path)


@pytest.mark.parametrize("content, message", [
    (b"", "is empty"),
    (os.urandom(4096), "not a zip archive"),
    (b"character,frame,time,x,y\n1,0,0.0,1.0,2.0\n", "not a zip archive"),
])
def test_foreign_or_empty_files_are_refused(tmp_path, content, message):
    path = tmp_path / "bad.crowd"
    path.write_bytes(content)
    with pytest.raises(SceneFileError, match=message):
        load_scene(path)


def test_truncated_file_is_refused(tmp_path):
    path = tmp_path / "s.crowd"
    save_scene(simple_scene(20, 50), path)
    data = path.read_bytes()
    for cut in (len(data) // 3, len(data) - 30):
        path.write_bytes(data[:cut])
        with pytest.raises(SceneFileError, match="s.crowd"):
            load_scene(path)


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(SceneFileError, match="cannot read .*nothing.crowd"):
        load_scene(tmp_path / "nothing.crowd")


def test_zip_without_manifest_or_other_format_is_refused(tmp_path):
    path = tmp_path / "x.crowd"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("hello.txt", "hi")
    with pytest.raises(SceneFileError, match="no manifest.json"):
        load_scene(path)
    _write_manifest(path, {"format": "something-else", "version": 1})
    with pytest.raises(SceneFileError, match="not a CrowdCage scene"):
        load_scene(path)


def _tamper(path, edit_arrays):
    with zipfile.ZipFile(path) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        arrays = {n: zf.read(n) for n in zf.namelist() if n != "manifest.json"}
    edit_arrays(manifest, arrays)
    _write_manifest(path, manifest, arrays)


def _npy(arr):
    import io
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def test_invalid_data_names_the_field_and_character(tmp_path):
    path = tmp_path / "s.crowd"
    scene = simple_scene()
    save_scene(scene, path)
    points = scene.points.copy()
    points[7, 0] = np.nan  # character 1, frame 2
    _tamper(path, lambda m, a: a.__setitem__("arrays/points.npy", _npy(points)))
    with pytest.raises(SceneFileError, match=r"points: character 1 \(id 1, 'walker 1'\).*frame 2"):
        load_scene(path)

    save_scene(scene, path)
    times = scene.times.copy()
    times[12] = times[11]  # character 2, frame 2 repeats frame 1's time
    _tamper(path, lambda m, a: a.__setitem__("arrays/times.npy", _npy(times)))
    with pytest.raises(SceneFileError, match=r"times: character 2 .* does not increase at frame 2"):
        load_scene(path)

    save_scene(scene, path)
    _tamper(path, lambda m, a: a.__setitem__("arrays/points.npy", _npy(scene.points[:-1])))
    with pytest.raises(SceneFileError, match=r"scene.times: expected 14 rows|ends at 15 but there are 14"):
        load_scene(path)

    save_scene(scene, path)
    _tamper(path, lambda m, a: a.__setitem__("arrays/ids.npy", _npy(scene.ids.astype(np.float32))))
    with pytest.raises(SceneFileError, match=r"scene.ids: expected dtype int64, got float32"):
        load_scene(path)

    save_scene(scene, path)
    _tamper(path, lambda m, a: a.pop("arrays/times.npy"))
    with pytest.raises(SceneFileError, match=r"array 'arrays/times.npy' for times is missing"):
        load_scene(path)


def test_saving_an_invalid_scene_writes_nothing(tmp_path):
    scene = simple_scene()
    scene.points[0, 0] = np.inf
    path = tmp_path / "s.crowd"
    with pytest.raises(SceneError, match="points: character 0"):
        save_scene(scene, path)
    assert list(tmp_path.iterdir()) == []


def _only(path):
    return sorted(p.name for p in path.parent.iterdir())


def test_save_that_fails_midway_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "scene.crowd"
    save_scene(simple_scene(3, 5), path)
    before = path.read_bytes()
    calls = {"n": 0}
    real = fileformat._write_npy

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("simulated crash mid-save")
        return real(*args, **kwargs)

    monkeypatch.setattr(fileformat, "_write_npy", failing)
    with pytest.raises(RuntimeError, match="simulated crash"):
        save_scene(simple_scene(10, 50), path)
    assert path.read_bytes() == before
    assert _only(path) == ["scene.crowd"]


def test_full_disk_is_reported_and_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "scene.crowd"
    save_scene(simple_scene(3, 5), path)
    before = path.read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileformat.os, "fsync", disk_full)
    with pytest.raises(SceneFileError, match="cannot write .*scene.crowd: No space left on device"):
        save_scene(simple_scene(10, 50), path)
    assert path.read_bytes() == before
    assert _only(path) == ["scene.crowd"]


def test_unwritable_folder_is_reported(tmp_path):
    with pytest.raises(SceneFileError, match="cannot write"):
        save_scene(simple_scene(), tmp_path / "missing-folder" / "s.crowd")


def test_save_keeps_file_permissions(tmp_path):
    path = tmp_path / "s.crowd"
    save_scene(simple_scene(), path)
    os.chmod(path, 0o640)
    save_scene(simple_scene(4), path)
    assert path.stat().st_mode & 0o777 == 0o640


def test_big_scene_round_trips(tmp_path):
    from crowdcage_app.scene.model import Scene
    rng = np.random.default_rng(1)
    sizes = np.full(600, 384)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    scene = Scene(names=[f"c{i}" for i in range(600)], ids=np.arange(600, dtype=np.int64),
                  fps=np.full(600, 30.0), offsets=offsets,
                  points=rng.normal(size=(offsets[-1], 2)),
                  times=np.tile(np.arange(384) / 30.0, 600))
    save_scene(scene, tmp_path / "big.crowd")
    assert records_equal(load_scene(tmp_path / "big.crowd"), scene)


# -- compact cages (format 2, issue 13) ----------------------------------------------------
V1_FILE = Path(__file__).with_name("data") / "scene_v1.crowd"


def test_a_version_1_file_with_cages_still_loads_and_saves_the_same(tmp_path):
    """tests/data/scene_v1.crowd: 12 walkers, a dragged spatial and a dragged temporal
    cage, written by format 1 (coordinates in the file, no rest locations)."""
    with zipfile.ZipFile(V1_FILE) as zf:
        assert json.loads(zf.read("manifest.json"))["version"] == 1
    scene = load_scene(V1_FILE)
    assert [c.space for c in scene.cages] == ["spatial", "temporal"]
    assert all(len(c.rest) == 0 and c.mvc.shape == (len(c.point_indices), 40)
               for c in scene.cages)
    again = tmp_path / "again.crowd"
    save_scene(scene, again)
    assert records_equal(load_scene(again), scene)
    session = EditSession(load_scene(V1_FILE))     # and it edits
    session.drag("c1", [{"point": [12.0, 3.0], "to": [12.5, 3.5]}])
    assert session.release("c1")["landing"]["limit"] is None


def test_a_cage_is_saved_by_its_rest_locations_and_loads_bit_for_bit(tmp_path):
    from crowdcage_app.scene.samples import march

    scene = march()
    session = EditSession(scene)
    cage_id = session.lasso([[0, -10], [20, -10], [20, 10], [0, 10]])
    session.drag(cage_id, [{"point": [10.0, 0.0], "to": [11.0, 2.0]}], [{"point": [3.0, 0.0]}])
    session.release(cage_id)
    t_id = session.lasso([[15, 9.5], [19, 9.5], [19, 60.5], [15, 60.5]], space="temporal")
    path, bare = tmp_path / "caged.crowd", tmp_path / "bare.crowd"
    save_scene(scene, path)
    save_scene(dataclasses.replace(scene, cages=[]), bare)
    with zipfile.ZipFile(path) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        sizes = {i.filename: i.file_size for i in zf.infolist()}
    assert manifest["version"] == FORMAT_VERSION == 2
    mvc_bytes = sum(v for k, v in sizes.items() if k.endswith(".mvc.npy"))
    assert mvc_bytes < 1000                       # headers of empty arrays only
    loaded = load_scene(path)
    assert records_equal(loaded, scene)           # coordinates computed again, bit for bit
    for cage in loaded.cages:
        assert np.array_equal(cage.mvc, session.cage(cage.id).mvc)
    k = sum(len(c.point_indices) for c in scene.cages)
    per_point = (path.stat().st_size - bare.stat().st_size) / k
    # Rest locations: 16 bytes; the indices are runs of frames, with a padding depth
    # each, and the mesh is small (format 1: 336 bytes for 40 coordinates, the padding
    # and the index).
    assert per_point <= 18, per_point
    assert {c.id for c in loaded.cages} == {cage_id, t_id}


def test_a_file_missing_both_coordinates_and_rest_locations_is_refused(tmp_path):
    scene = load_scene(V1_FILE)
    cage = scene.cages[0]
    broken = dataclasses.replace(scene, cages=[dataclasses.replace(
        cage, mvc=np.zeros((0, cage.mvc.shape[1])))])
    path = tmp_path / "broken.crowd"
    arrays: dict = {}
    manifest = {"format": "crowdcage-scene", "version": 2,
                "scene": fileformat._encode(broken, "", arrays)}
    with open(path, "wb") as fh:
        fileformat._write_zip(fh, manifest, arrays)
    with pytest.raises(SceneFileError, match="has neither coordinates nor the rest locations"):
        load_scene(path)


def test_a_cage_around_everyone_costs_16_bytes_a_point(tmp_path):
    """The file keeps the rest locations (16 bytes an enclosed point, the issue's
    target), a padding depth for each path's run of frames, and the mesh."""
    from crowdcage_app.scene.samples import march

    scene = march()
    session = EditSession(scene)
    cage_id = session.lasso([[-60, -10], [90, -10], [90, 10], [-60, 10]])
    assert len(session.cage(cage_id).point_indices) == scene.n_points
    assert (session.cage(cage_id).padding == 1.0).all()
    session.drag(cage_id, [{"point": [30.0, 0.0], "to": [31.0, 1.0]}])
    session.release(cage_id)
    path, bare = tmp_path / "caged.crowd", tmp_path / "bare.crowd"
    save_scene(scene, path)
    save_scene(dataclasses.replace(scene, cages=[]), bare)
    assert records_equal(load_scene(path), scene)
    per_point = (path.stat().st_size - bare.stat().st_size) / scene.n_points
    # Plus 8 bytes a run's padding depth, and the mesh, headers and manifest (20 kB).
    assert per_point <= 16 + (8 * scene.n_characters + 20_000) / scene.n_points, per_point


def test_a_save_removes_what_killed_saves_left_and_nothing_younger(tmp_path):
    import time

    from crowdcage_app.scene.atomic import STALE_SECONDS

    target = tmp_path / "scene.crowd"
    stale, fresh = tmp_path / ".scene.crowd.abc123.tmp", tmp_path / ".scene.crowd.def456.tmp"
    other = tmp_path / ".other.crowd.abc123.tmp"
    for p in (stale, fresh, other):
        p.write_bytes(b"half a zip")
    old = time.time() - STALE_SECONDS - 60
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    save_scene(simple_scene(), target)
    assert not stale.exists()            # a killed save's leftover
    assert fresh.exists()                # maybe another process's save in progress
    assert other.exists()                # another file's
    assert load_scene(target).n_characters == 3


def test_a_save_checks_what_it_writes_and_not_the_coordinates_it_leaves_out(tmp_path):
    """The coordinates of a cage that knows its rest locations are not in the file, so
    a save does not scan them (the largest array of a scene); everything written is
    still checked, and a load computes the coordinates again."""
    from crowdcage_app.scene.samples import march

    scene = march()
    session = EditSession(scene)
    cage_id = session.lasso([[0, -10], [20, -10], [20, 10], [0, 10]])
    good = session.cage(cage_id).mvc.copy()
    session.cage(cage_id).mvc[0, 0] = np.nan       # not written: the save goes through
    path = tmp_path / "caged.crowd"
    save_scene(scene, path)
    assert np.array_equal(load_scene(path).cages[0].mvc, good)
    # Cages are values (a save checks each once): a cage with a bad rest is a new value.
    rest = session.cage(cage_id).rest.copy()
    rest[0, 0] = np.nan                            # written: refused, nothing saved
    scene.cages = [dataclasses.replace(session.cage(cage_id), rest=rest)]
    with pytest.raises(SceneError, match=r"cage .*rest: non-finite"):
        save_scene(scene, tmp_path / "other.crowd")
    assert not (tmp_path / "other.crowd").exists()


def test_large_arrays_are_written_in_pieces_with_the_same_bytes(tmp_path, monkeypatch):
    """Arrays above ``WRITEBACK_BYTES`` go out in pieces, the disk started on each
    (``start_writeback``): the file is byte for byte the one a single write makes."""
    scene = simple_scene(10, 50)
    whole, pieces = tmp_path / "whole.crowd", tmp_path / "pieces.crowd"
    monkeypatch.setattr(fileformat, "WRITEBACK_BYTES", 1 << 40)
    save_scene(scene, whole)
    calls = []
    real = fileformat.start_writeback
    monkeypatch.setattr(fileformat, "start_writeback", lambda fh: (calls.append(fh), real(fh)))
    monkeypatch.setattr(fileformat, "WRITEBACK_BYTES", 100)
    save_scene(scene, pieces)
    assert pieces.read_bytes() == whole.read_bytes()
    assert records_equal(load_scene(pieces), scene)
    # points: 500 x 2 float64 = 8,000 bytes, 80 pieces; times 4,000 bytes, 40.
    assert len(calls) >= 120 and all(fh is calls[0] for fh in calls)


def test_start_writeback_is_only_a_hint(tmp_path):
    import io

    from crowdcage_app.scene.atomic import start_writeback

    start_writeback(io.BytesIO(b"no descriptor"))
    path = tmp_path / "f.bin"
    with open(path, "wb") as fh:
        fh.write(b"x" * 100_000)
        start_writeback(fh)
    start_writeback(fh)                   # closed
    with open(path, "rb") as fh:          # read-only: the kernel may refuse, not raise
        start_writeback(fh)
    assert path.read_bytes() == b"x" * 100_000


def test_a_cage_is_checked_once_per_scene_size_and_not_kept_alive(monkeypatch):
    """Autosaves of a big crowd check an unchanged cage once, not every minute."""
    import gc
    import importlib

    from crowdcage_app.geometry.cage_build import build_cage
    from crowdcage_app.scene.samples import march

    validate_module = importlib.import_module("crowdcage_app.scene.validate")

    scene = march()
    scene.cages = [build_cage("c1", "spatial", np.array([[0, -10], [20, -10], [20, 10], [0, 10]]),
                              scene.points, offsets=scene.offsets)]
    calls = []
    real = validate_module.check_cage
    monkeypatch.setattr(validate_module, "check_cage",
                        lambda *args, **kwargs: calls.append(args[1:3]) or real(*args, **kwargs))
    validate_module.validate(scene)
    validate_module.validate(scene)
    assert calls == [(scene.n_points, scene.n_characters)]
    smaller = dataclasses.replace(scene, offsets=scene.offsets[:2].copy(),
                                  points=scene.points[:scene.offsets[1]].copy(),
                                  times=scene.times[:scene.offsets[1]].copy(), names=scene.names[:1],
                                  ids=scene.ids[:1], fps=scene.fps[:1], clip_index=None,
                                  clip_phase=None, track_rows=None,
                                  spatial=SpatialInteractions(), temporal=TemporalInteractions())
    with pytest.raises(SceneError, match="point_indices"):   # the same cage, fewer points
        validate_module.validate(smaller)
    assert len(calls) == 2
    assert fileformat._for_file(scene.cages[0]) is fileformat._for_file(scene.cages[0])
    scene.cages, smaller.cages = [], []
    gc.collect()
    assert len(validate_module._checked_cages) == 0 and len(fileformat._file_forms) == 0
