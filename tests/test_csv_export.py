"""CSV export: exact text, bit-exact round trips through the importer, atomic writes."""

import io
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdcage_app.scene import csv_export
from crowdcage_app.scene.csv_export import export_csv, format_csv
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import Scene, SceneError

from strategies import simple_scene

# Subnormals, -0.0 and the ends of the ranges a scene allows (scene/limits.py).
coordinate = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
any_time = st.floats(min_value=-1e7, max_value=1e7, allow_nan=False)


def same_paths(a: Scene, b: Scene) -> bool:
    """Ids, offsets, points and times equal bit for bit."""
    return all(x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in (
        (a.ids, b.ids), (a.offsets, b.offsets), (a.points, b.points), (a.times, b.times)))


def test_format_is_one_row_per_point_with_shortest_round_trip_floats():
    scene = simple_scene(n=2, frames=2)
    scene.ids = np.array([7, -3], dtype=np.int64)
    scene.names = ["7", "-3"]                    # named by their ids: the column keeps ids
    scene.points[3] = [0.1, -0.0]
    scene.times[1] = 1 / 3
    assert format_csv(scene) == ("character,frame,time,x,y\n"
                                 "7,0,0.0,0.0,0.0\n"
                                 "7,1,0.3333333333333333,1.0,0.0\n"
                                 "-3,0,0.0,0.0,1.0\n"
                                 "-3,1,1.0,0.1,-0.0\n")


@pytest.mark.parametrize("name, options", [("ucy_univ/students03_obsmat.txt", {"max_gap_steps": 1}),
                                           ("hermes_juelich/bo-360-160-160.txt", {}),
                                           ("eth_seq_hotel/obsmat.txt", {})])
def test_real_import_survives_export_and_import_bit_for_bit(trajectories, tmp_path, name, options):
    scene = import_trajectories(trajectories / name, **options).scene
    path = tmp_path / "paths.csv"
    export_csv(scene, path)
    again = import_trajectories(path)
    assert same_paths(scene, again.scene)
    assert again.scene.metadata["format"] == "csv"
    assert np.allclose(again.scene.fps, scene.fps)
    assert not any("duplicate" in w for w in again.warnings)


@st.composite
def path_scenes(draw) -> Scene:
    """Valid scenes whose coordinates and times span every finite double magnitude."""
    n = draw(st.integers(1, 5))
    sizes = draw(st.lists(st.integers(1, 8), min_size=n, max_size=n))
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    p = int(offsets[-1])
    points = np.array(draw(st.lists(st.tuples(coordinate, coordinate), min_size=p, max_size=p)),
                      dtype=np.float64).reshape(p, 2)
    # Unique by ==, so sorting makes them strictly increasing (0.0 and -0.0 are not both drawn).
    times = np.concatenate([sorted(draw(st.lists(any_time, min_size=s, max_size=s, unique=True)))
                            for s in sizes]).astype(np.float64)
    ids = np.array(draw(st.lists(st.integers(-2**53, 2**53), min_size=n, max_size=n, unique=True)),
                   dtype=np.int64)
    return Scene(names=[str(i) for i in ids], ids=ids, fps=np.ones(n), offsets=offsets,
                 points=points, times=times)


# validate() takes np.diff of the times, which overflows (harmlessly) between extreme values.
@pytest.mark.filterwarnings("ignore:overflow encountered in subtract:RuntimeWarning")
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=path_scenes())
def test_random_scenes_survive_export_and_import_bit_for_bit(tmp_path_factory, scene):
    path = tmp_path_factory.mktemp("csv") / "random.csv"
    export_csv(scene, path)
    assert same_paths(scene, import_trajectories(path).scene)


def test_new_file_gets_the_usual_permissions_and_no_temporary_is_left(tmp_path):
    path = tmp_path / "out.csv"
    export_csv(simple_scene(), path)
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert os.listdir(tmp_path) == ["out.csv"]


@pytest.mark.parametrize("where", ["missing/out.csv", "folder"])
def test_unwritable_path_gives_one_clear_line(tmp_path, where):
    (tmp_path / "folder").mkdir()
    with pytest.raises(SceneError, match=r"cannot write .*(out\.csv|folder)") as info:
        export_csv(simple_scene(), tmp_path / where)
    assert "\n" not in str(info.value)
    assert sorted(os.listdir(tmp_path)) == ["folder"] and os.listdir(tmp_path / "folder") == []


class _FailingHalfway(io.BufferedWriter):
    """A file that writes half of what it is given, then reports a full disk."""

    def write(self, data):
        super().write(data[:len(data) // 2])
        raise OSError(28, "No space left on device")


@pytest.mark.parametrize("failure", ["write", "replace", "interrupt"])
def test_a_failed_export_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, failure):
    path = tmp_path / "out.csv"
    path.write_text("old contents\n")
    if failure == "write":
        monkeypatch.setattr(csv_export.os, "fdopen",
                            lambda fd, *args, **kwargs: _FailingHalfway(io.FileIO(fd, "w")))
    elif failure == "replace":
        def refuse(*args):
            raise PermissionError(13, "Permission denied")
        monkeypatch.setattr(csv_export.os, "replace", refuse)
    else:
        def interrupt(fd):
            raise KeyboardInterrupt
        monkeypatch.setattr(csv_export.os, "fsync", interrupt)
    expected = KeyboardInterrupt if failure == "interrupt" else SceneError
    with pytest.raises(expected):
        export_csv(simple_scene(), path)
    assert path.read_text() == "old contents\n"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_an_invalid_scene_writes_nothing(tmp_path):
    scene = simple_scene()
    scene.times[1] = scene.times[0]
    with pytest.raises(SceneError, match="does not increase"):
        export_csv(scene, tmp_path / "bad.csv")
    assert os.listdir(tmp_path) == []


# -- labelled csv (issue 15) -----------------------------------------------------------
def labelled(text: str, label) -> str:
    """``text`` with every id of the character column replaced by ``label(id)``."""
    header, *rows = text.splitlines(keepends=True)
    return header + "".join(label(row.split(",", 1)[0]) + "," + row.split(",", 1)[1]
                            for row in rows)


def test_a_labelled_csv_of_real_data_imports_and_exports_to_the_same_text(trajectories, tmp_path):
    scene = import_trajectories(trajectories / "ucy_zara01" / "obsmat.txt").scene
    by_id = format_csv(scene)
    text = labelled(by_id, lambda i: f"ped_{i}")
    path = tmp_path / "labelled.csv"
    path.write_text(text)
    result = import_trajectories(path)
    back = result.scene
    assert back.names == [f"ped_{i}" for i in scene.ids.tolist()]
    assert back.ids.tolist() == list(range(scene.n_characters))    # assigned, first come
    for a, b in ((back.offsets, scene.offsets), (back.points, scene.points),
                 (back.times, scene.times)):
        assert a.tobytes() == b.tobytes()
    assert any("labels" in w for w in result.warnings)
    assert format_csv(back) == text                              # the same labels back


def test_a_character_column_mixing_numbers_and_labels_is_all_labels(tmp_path):
    path = tmp_path / "mixed.csv"
    path.write_text("character,frame,time,x,y\n12,0,0.0,0.0,0.0\n12,1,1.0,1.0,0.0\n"
                    "ped 3,0,0.0,0.0,1.0\n ped 3 ,1,1.0,1.0,1.0\n")
    scene = import_trajectories(path).scene
    assert scene.names == ["12", "ped 3"] and scene.ids.tolist() == [0, 1]
    assert np.diff(scene.offsets).tolist() == [2, 2]
    assert format_csv(scene).splitlines()[1:] == [
        "12,0,0.0,0.0,0.0", "12,1,1.0,1.0,0.0", "ped 3,0,0.0,0.0,1.0", "ped 3,1,1.0,1.0,1.0"]


@pytest.mark.parametrize("rows, message", [
    ("a,0,0.0,0,0\n,1,1.0,1,0\n", r"line 3: character label '' must have 1\.\.200 characters"),
    ("a,0,0.0,0,0\n" + "b" * 201 + ",0,0.0,1,0\n", r"line 3: character label 'bbbb.*1\.\.200"),
    ("a,0,0.0,0,0\na,0,0.0,5,0\n", r"line 3 has the character and frame \(a, 0\) of line 2"),
    ("a,0,1.0,0,0\na,1,0.5,1,0\n", r"line 3: time 0\.5 of character a does not come after"),
])
def test_bad_labelled_rows_get_one_line_naming_the_line_and_label(tmp_path, rows, message):
    path = tmp_path / "bad.csv"
    path.write_text("character,frame,time,x,y\n" + rows)
    with pytest.raises(SceneError, match=message) as info:
        import_trajectories(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("names", [["walker", "walker"], ["a,b", "c"], ["1.5", "2.5"]])
def test_names_a_csv_cannot_keep_as_labels_leave_the_ids(names):
    scene = simple_scene(n=2, frames=2)
    scene.names = names
    assert csv_export.labels(scene) is None
    assert format_csv(scene).splitlines()[1].startswith("0,0,")
