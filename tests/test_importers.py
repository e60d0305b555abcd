"""Trajectory importers: real-data counts, exact positions, groups, and clear refusals."""

import functools
import random
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdcage_app.scene.importers import (FORMATS, ImportResult, TrajectoryImportError,
                                           detect_format, import_trajectories)
from crowdcage_app.scene.model import SceneError
from crowdcage_app.scene.paths import from_local, tangents
from crowdcage_app.scene.validate import validate

from conftest import TRAJECTORIES

# (file, format, rows, people, distinct frames) from the VERIFIED lines of SOURCE.txt.
VERIFIED = [
    ("ucy_zara01/obsmat.txt", "obsmat", 5024, 148, 866),
    ("ucy_zara01/crowds_zara01.txt", "trajnet", 5153, 148, 872),
    ("ucy_zara02/obsmat.txt", "obsmat", 9537, 204, 1052),
    ("ucy_zara02/crowds_zara02.txt", "trajnet", 9722, 204, 1052),
    ("eth_seq_eth/obsmat.txt", "obsmat", 8908, 360, 1448),
    ("eth_seq_eth/biwi_eth.txt", "trajnet", 5492, 360, 876),
    ("eth_seq_hotel/obsmat.txt", "obsmat", 6544, 390, 1168),
    ("eth_seq_hotel/biwi_hotel.txt", "trajnet", 6543, 389, 1168),
    ("ucy_univ/students001.txt", "trajnet", 21813, 415, 444),
    ("ucy_univ/students003.txt", "trajnet", 17953, 434, 541),
    ("ucy_univ/uni_examples.txt", "trajnet", 2747, 118, 734),
    ("ucy_univ/students03_obsmat.txt", "obsmat", 21846, 428, 540),
    ("hermes_juelich/uo-180-180-180.txt", "hermes", 51570, 220, 1439),
    ("hermes_juelich/bo-360-090-090.txt", "hermes", 38689, 214, 1059),
    ("hermes_juelich/bo-360-160-160.txt", "hermes", 92200, 309, 1325),
]
# Column of (frame, id, x, y) per format, and the unit divisor, for the independent parser.
COLUMNS = {"obsmat": (0, 1, 2, 4, 1.0), "trajnet": (0, 1, 2, 3, 1.0), "hermes": (1, 0, 2, 3, 100.0)}


@functools.lru_cache(maxsize=None)
def imported(name: str, **options) -> ImportResult:
    """Each real file is imported once per session; tests must not modify the result."""
    assert TRAJECTORIES.is_dir(), f"real data not found at {TRAJECTORIES}"
    return import_trajectories(TRAJECTORIES / name, **options)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def trajnet(rows) -> str:
    return "".join("\t".join(map(str, row)) + "\n" for row in rows)


# -- real data ------------------------------------------------------------------------
@pytest.mark.parametrize("name, fmt, rows, people, frames", VERIFIED)
def test_real_files_match_the_verified_counts(trajectories, name, fmt, rows, people, frames):
    assert detect_format(trajectories / name) == fmt
    result = imported(name)
    scene = result.scene
    validate(scene)
    assert scene.metadata["format"] == fmt
    assert scene.metadata["source"] == Path(name).name
    assert scene.metadata["import_warnings"] == result.warnings
    assert (scene.n_points, scene.n_characters, len(np.unique(scene.times))) == (rows, people, frames)
    assert scene.names == [str(i) for i in scene.ids]
    assert (np.diff(scene.ids) > 0).all()
    assert not any("duplicate" in w or "split" in w for w in result.warnings)


def test_only_students03_obsmat_has_a_gap_and_splitting_it_gives_a_fresh_id():
    gapped = {name for name, *_ in VERIFIED
              if any("gaps of up to" in w for w in imported(name).warnings)}
    assert gapped == {"ucy_univ/students03_obsmat.txt"}
    (note,) = [w for w in imported("ucy_univ/students03_obsmat.txt").warnings if "gaps" in w]
    assert "1 track with gaps of up to 2 steps in one piece (ids 207)" in note
    whole = imported("ucy_univ/students03_obsmat.txt").scene
    split = imported("ucy_univ/students03_obsmat.txt", max_gap_steps=1).scene
    assert split.n_characters == whole.n_characters + 1
    c = split.names.index("207")
    assert split.names[c + 1] == "207.2" and split.ids[c + 1] == whole.ids.max() + 1
    w = whole.index_of_id(207)
    assert np.array_equal(np.concatenate([split.path(c), split.path(c + 1)]), whole.path(w))
    assert split.track(c + 1)[0] - split.track(c)[-1] == pytest.approx(0.8)
    assert np.array_equal(np.delete(split.ids, c + 1), whole.ids)


def test_hotel_keeps_its_single_frame_track_with_a_warning():
    result = imported("eth_seq_hotel/obsmat.txt")
    sizes = np.diff(result.scene.offsets)
    assert result.scene.n_characters == 390
    assert list(result.scene.ids[sizes == 1]) == [314]
    assert any("1 single-frame character" in w and "314" in w for w in result.warnings)
    others = [name for name, *_ in VERIFIED if name != "eth_seq_hotel/obsmat.txt"]
    assert all((np.diff(imported(name).scene.offsets) > 1).all() for name in others)


def test_hermes_is_in_metres_at_16_fps():
    scene = imported("hermes_juelich/bo-360-160-160.txt").scene
    assert scene.n_characters == 309
    assert (scene.fps == 16.0).all()
    assert scene.metadata["dt"] == 1 / 16 and scene.metadata["frame_step"] == 1
    x0, y0, x1, y1 = scene.extent()
    assert (x1 - x0, y1 - y0) == (pytest.approx(6.25, abs=0.01), pytest.approx(14.20, abs=0.01))
    steps = np.diff(scene.times)[np.diff(scene.point_character()) == 0]
    assert (steps == 1 / 16).all()


@pytest.mark.parametrize("name, step", [("ucy_zara01/obsmat.txt", 10),
                                        ("eth_seq_eth/obsmat.txt", 6),
                                        ("ucy_univ/students003.txt", 10)])
def test_every_annotation_step_is_0_4_s_whatever_the_frame_step(name, step):
    scene = imported(name).scene
    assert scene.metadata["frame_step"] == step and scene.metadata["dt"] == 0.4
    assert (scene.fps == 2.5).all()
    steps = np.diff(scene.times)[np.diff(scene.point_character()) == 0]
    assert np.allclose(steps, 0.4, rtol=0, atol=1e-9)
    assert scene.times.min() == 0.0


def test_dt_overrides_the_default(trajectories):
    scene = import_trajectories(trajectories / "ucy_zara01/obsmat.txt", dt=0.5,
                                auto_groups=False).scene
    assert (scene.fps == 2.0).all() and scene.metadata["dt"] == 0.5
    base = imported("ucy_zara01/obsmat.txt").scene
    assert np.allclose(scene.times, base.times / 0.4 * 0.5, rtol=1e-12)


@pytest.mark.parametrize("name", ["ucy_zara01/obsmat.txt", "eth_seq_eth/obsmat.txt",
                                  "ucy_univ/students001.txt", "hermes_juelich/bo-360-160-160.txt"])
def test_positions_are_the_source_decimals_bit_for_bit(trajectories, name):
    """An independent parser (str.split + float) agrees on 400 random rows."""
    frame_col, id_col, x_col, y_col, divisor = COLUMNS[imported(name).scene.metadata["format"]]
    rows = [line.split() for line in (trajectories / name).read_text().splitlines() if line.strip()]
    frames_of: dict[int, list[int]] = {}
    for row in rows:
        frames_of.setdefault(int(float(row[id_col])), []).append(int(float(row[frame_col])))
    scene = imported(name).scene
    for row in random.Random(7).sample(rows, 400):
        ident, frame = int(float(row[id_col])), int(float(row[frame_col]))
        k = sorted(frames_of[ident]).index(frame)
        want = np.array([float(row[x_col]) / divisor, float(row[y_col]) / divisor])
        assert scene.path(scene.index_of_id(ident))[k].tobytes() == want.tobytes()


def test_the_biggest_file_imports_fast(trajectories):
    start = time.perf_counter()
    import_trajectories(trajectories / "hermes_juelich/bo-360-160-160.txt")
    assert time.perf_counter() - start < 2.0


# -- groups ---------------------------------------------------------------------------
def _groups(path: Path) -> list[set[int]]:
    return [{int(t) for t in line.split()} for line in path.read_text().splitlines()
            if len(line.split()) > 1]


@pytest.mark.parametrize("name, groups_file", [("ucy_zara01/obsmat.txt", "groups.txt"),
                                               ("ucy_univ/students03_obsmat.txt",
                                                "students03_groups.txt")])
def test_groups_beside_an_obsmat_become_spatial_interactions(trajectories, name, groups_file):
    result = imported(name)
    scene, inter = result.scene, result.scene.spatial
    assert scene.metadata["groups"] == groups_file
    assert any(f"using {groups_file}" in w for w in result.warnings)
    assert len(inter) > 100
    groups = _groups((trajectories / name).with_name(groups_file))
    ida, idb = scene.ids[inter.a], scene.ids[inter.b]
    assert all(any({x, y} <= g for g in groups) for x, y in zip(ida.tolist(), idb.tolist()))
    pa, pb = scene.offsets[inter.a] + inter.i, scene.offsets[inter.b] + inter.j
    assert np.array_equal(scene.times[pa], scene.times[pb])
    assert (np.linalg.norm(scene.points[pa] - scene.points[pb], axis=1) <= 3.0).all()
    # Eq. (1) both ways: p_a_i = p_b_j + cx t_b + cy R t_b, and the same with d from a.
    t = tangents(scene.points, scene.offsets)
    assert np.abs(scene.points[pb] + from_local(inter.c, t[pb]) - scene.points[pa]).max() < 1e-9
    assert np.abs(scene.points[pa] + from_local(inter.d, t[pa]) - scene.points[pb]).max() < 1e-9
    assert (np.abs(t[pa]).sum(axis=1) > 0).all() and (np.abs(t[pb]).sum(axis=1) > 0).all()
    # At most one interaction per pair and one-second window of reference time.
    keys = np.stack([inter.a, inter.b, np.floor(scene.times[pa]).astype(np.int64)], axis=1)
    assert len(np.unique(keys, axis=0)) == len(inter)


def test_zero_tangents_are_skipped_and_counted():
    (note,) = [w for w in imported("ucy_univ/students03_obsmat.txt").warnings if "skipped" in w]
    assert "tangent is zero" in note


def test_group_options(trajectories):
    source = trajectories / "ucy_zara01/obsmat.txt"
    assert len(import_trajectories(source, auto_groups=False).scene.spatial) == 0
    every = import_trajectories(source, group_interval=0).scene.spatial
    near = import_trajectories(source, group_max_distance=1.0).scene.spatial
    assert len(every) > len(imported("ucy_zara01/obsmat.txt").scene.spatial) > len(near) > 0
    # The trajnet file of the same scene takes the groups file only when told to.
    crowd = trajectories / "ucy_zara01/crowds_zara01.txt"
    assert len(imported("ucy_zara01/crowds_zara01.txt").scene.spatial) == 0
    assert len(import_trajectories(crowd, groups=trajectories / "ucy_zara01/groups.txt")
               .scene.spatial) > 0


def test_groups_file_quirks(tmp_path):
    data = write(tmp_path, "walk.txt", trajnet(
        [(f, i, 0.1 * f + i, float(i)) for f in range(0, 100, 10) for i in (1, 2, 3)]))
    groups = write(tmp_path, "g.txt", "3\n\n1 2 2\n7 8\n2 1\n")
    result = import_trajectories(data, groups=groups)
    inter = result.scene.spatial
    # One pair (1, 2), ten shared frames 0.4 s apart, one per 1 s window: t = 0, 1.2, 2.0, 3.2.
    assert set(zip(inter.a.tolist(), inter.b.tolist())) == {(0, 1)}
    assert result.scene.times[inter.i].tolist() == [0.0, 1.2000000000000002, 2.0, 3.2]
    assert any("ignored 2 ids of g.txt that are not in the data (7, 8)" in w
               for w in result.warnings)
    bad = write(tmp_path, "bad.txt", "1 2\n3 x\n")
    with pytest.raises(TrajectoryImportError, match=r"bad\.txt line 2, column 2: 'x' is not a number"):
        import_trajectories(data, groups=bad)
    with pytest.raises(TrajectoryImportError, match=r"cannot read .*nothere\.txt"):
        import_trajectories(data, groups=tmp_path / "nothere.txt")


# -- rules on synthetic files ---------------------------------------------------------
def test_rows_are_sorted_and_duplicates_handled(tmp_path):
    path = write(tmp_path, "mixed.txt", trajnet([
        (20, 5, 2.0, 0.0), (0, 5, 0.0, 0.0), (10, 3, 1.0, 1.0), (10, 5, 1.0, 0.0),
        (10, 5, 1.0, 0.0), (0, 3, 0.0, 1.0), (10, 5, 9.0, 9.0), (20, 3, 2.0, 1.0)]))
    result = import_trajectories(path)
    scene = result.scene
    assert scene.ids.tolist() == [3, 5] and scene.names == ["3", "5"]
    assert scene.path(1).tolist() == [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    assert scene.track(1).tolist() == [0.0, 0.4, 0.8]
    assert any("dropped 1 exact duplicate row (first: line 5)" in w for w in result.warnings)
    assert any("kept the earlier row for 1 row" in w and "line 7 has the id and frame (5, 10) "
               "of line 4" in w for w in result.warnings)


def test_a_long_gap_splits_a_track_into_characters_with_fresh_ids(tmp_path):
    rows = [(f, 4, float(f), 0.0) for f in (0, 1, 2, 30, 31, 80)] + [(0, 9, 0.0, 1.0), (1, 9, 1.0, 1.0)]
    result = import_trajectories(write(tmp_path, "gaps.txt", trajnet(rows)), max_gap_steps=10)
    scene = result.scene
    assert scene.names == ["4", "4.2", "4.3", "9"]
    assert scene.ids.tolist() == [4, 10, 11, 9]
    assert np.diff(scene.offsets).tolist() == [3, 2, 1, 2]
    assert scene.track(1).tolist() == [12.0, 12.4]  # step 1 frame = 0.4 s
    assert any("split 1 track" in w and "into 3 characters" in w for w in result.warnings)
    assert any("1 single-frame character" in w and "4.3" in w for w in result.warnings)


def test_integer_ids_written_as_floats_crlf_and_blank_lines(tmp_path):
    path = tmp_path / "crlf.txt"
    path.write_bytes(b"\r\n1.0e+00 2.0 0.5 0.25\r\n\r\n1.1e+01 2.0 0.75 0.125\r\n  \r\n")
    scene = import_trajectories(path).scene
    assert scene.ids.tolist() == [2] and scene.path(0).tolist() == [[0.5, 0.25], [0.75, 0.125]]


def test_csv_keeps_order_of_first_appearance_and_explicit_times(tmp_path):
    path = write(tmp_path, "s.csv", "character,frame,time,x,y\n9,1,5.5,1,1\n2,0,0.25,0,0\n"
                                    "9,0,3.0,0,0\n2,1,7.0,1,0\n\n")
    result = import_trajectories(path)
    scene = result.scene
    assert scene.ids.tolist() == [9, 2] and scene.names == ["9", "2"]
    assert scene.track(0).tolist() == [3.0, 5.5] and scene.path(0).tolist() == [[0, 0], [1, 1]]
    assert scene.metadata["format"] == "csv" and scene.metadata["dt"] == pytest.approx(4.625)
    reordered = write(tmp_path, "r.txt", "y,x,time,frame,character,note\n2,1,0.5,0,7,a\n")
    result = import_trajectories(reordered, format="csv")
    assert result.scene.points.tolist() == [[1.0, 2.0]] and result.scene.ids.tolist() == [7]
    assert any("ignored csv columns 'note'" in w for w in result.warnings)


# -- refusals -------------------------------------------------------------------------
OBSMAT_ROW = "1.0 1.0 0.5 0.0 0.5 0.0 0.0 0.0\n"
BAD_INPUTS = [
    # (file name, content, format, message pattern)
    ("zara.txt", "1 1 0.5 0.5\n", "sideways", r"unknown format 'sideways'"),
    ("s.csv", "character,frame,time,x,y\n1,0,0.0,1.0,2.0\n", "obsmat",
     r"s\.csv line 1: expected 8 columns \(obsmat\), got 1"),
    ("zara.txt", OBSMAT_ROW * 3 + "1 2 3 4 5\n", "obsmat",
     r"zara\.txt line 4: expected 8 columns \(obsmat\), got 5"),
    ("e.txt", "", "auto", r"e\.txt is empty"),
    ("e.txt", " \n\t\r\n", "trajnet", r"e\.txt is empty"),
    ("rnd.bin", random.Random(3).randbytes(2000), "auto",
     r"rnd\.bin is not a text file"),
    ("nul.txt", "1 2 3 4\n\x00\x00\n", "auto", r"nul\.txt is not a text file"),
    ("n.txt", "0 1 0.5 0.5\n10 1 nan 0.5\n", "auto", r"n\.txt line 2: x is nan"),
    ("n.txt", "0 1 0.5 0.5\n\n10 1 0.5 -inf\n", "trajnet", r"n\.txt line 3: y is -inf"),
    ("n.txt", "0 1 0.5 0.5\n10 1 abc 0.5\n", "auto", r"n\.txt line 2, column 3: 'abc' is not a number"),
    ("i.txt", "0 1.5 0.5 0.5\n", "auto", r"i\.txt line 1: id 1\.5 is not an integer"),
    ("i.txt", "0 1 0.5 0.5\n0.5 1 0.5 0.5\n", "auto", r"i\.txt line 2: frame 0\.5 is not an integer"),
    ("three.txt", "1 2 3\n", "auto", r"three\.txt: cannot tell the format: the first line has 3 "
                                     r"columns; expected 8 \(obsmat\)"),
    ("h.txt", "1 2 3 4 5\n1 3 3 4\n", "auto", r"h\.txt line 2: expected 5 columns \(hermes\), got 4"),
    ("m.csv", "character,frame,x,y\n1,0,1,2\n", "auto", r"m\.csv line 1: column 'time' is missing"),
    ("m.csv", "character,frame,time,x,y,time\n", "auto", r"column 'time' appears more than once"),
    ("m.csv", "character,frame,time,x,y\n", "csv", r"m\.csv: no data rows"),
    ("t.csv", "character,frame,time,x,y\n7,0,1.0,0,0\n7,1,0.5,1,1\n", "auto",
     r"t\.csv line 3: time 0\.5 of character 7 does not come after 1\.0 \(line 2\)"),
    ("t.csv", "character,frame,time,x,y\n7,1,1.0,0,0\n7,1,2.0,0,0\n", "auto",
     r"t\.csv line 3 has the character and frame \(7, 1\) of line 2 with other values"),
    ("t.csv", "character,frame,time,x,y\n7,0,1.0,0,0\n7,1,1.0,1,0\n", "auto",
     r"character 7 does not come after"),
    ("r.csv", "character,frame,time,x,y\n7,0,1.0,0,0\n7,1,2.0,1\n", "auto",
     r"r\.csv line 3: expected 5 columns \(csv\), got 4"),
]


@pytest.mark.parametrize("name, content, fmt, message", BAD_INPUTS)
def test_bad_input_gives_one_clear_line(tmp_path, name, content, fmt, message):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(SceneError, match=message) as info:
        import_trajectories(path, format=fmt)
    assert isinstance(info.value, TrajectoryImportError)
    assert "\n" not in str(info.value)


def test_missing_file_and_folder_are_refused(tmp_path):
    for path in (tmp_path / "missing.txt", tmp_path):
        with pytest.raises(TrajectoryImportError, match=r"cannot read .*"):
            import_trajectories(path)
        with pytest.raises(TrajectoryImportError, match=r"cannot read .*"):
            detect_format(path)


@pytest.mark.parametrize("option, value", [("dt", 0.0), ("dt", float("nan")),
                                           ("max_gap_steps", -1), ("group_max_distance", 0),
                                           ("group_interval", -1.0)])
def test_bad_options_are_refused(tmp_path, option, value):
    path = write(tmp_path, "ok.txt", "0 1 0.5 0.5\n")
    with pytest.raises(TrajectoryImportError, match=option):
        import_trajectories(path, **{option: value})


def test_detect_format_rules(tmp_path):
    assert detect_format(write(tmp_path, "a.txt", "\n" + OBSMAT_ROW)) == "obsmat"
    assert detect_format(write(tmp_path, "b.txt", "1 2 3 4 5\r\n")) == "hermes"
    assert detect_format(write(tmp_path, "c.txt", "1\t2\t3\t4\n")) == "trajnet"
    assert detect_format(write(tmp_path, "d.txt", "character,frame,time,x,y\n")) == "csv"
    assert detect_format(write(tmp_path, "e.CSV", "1 2 3 4\n")) == "csv"
    sqlite = tmp_path / "run.db"
    sqlite.write_bytes(b"SQLite format 3\x00" + bytes(100))
    assert detect_format(sqlite) == "jupedsim"
    assert detect_format(write(tmp_path, "f.usda", "#usda 1.0\n")) == "usd"
    assert detect_format(write(tmp_path, "stage.bin", "PXR-USDC")) == "usd"
    assert set(FORMATS) == {"obsmat", "trajnet", "hermes", "csv", "jupedsim", "usd"}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=st.one_of(
    st.binary(max_size=200),
    st.lists(st.lists(st.sampled_from(["1", "0", "-2.5", "1e3", "nan", "x", "", " ", "\t", ",",
                                       "character", "frame", "time"]), max_size=9),
             max_size=6).map(lambda rows: "\n".join(" ".join(r) for r in rows).encode())),
       fmt=st.sampled_from(("auto",) + FORMATS))
def test_no_input_raises_anything_but_a_scene_error(tmp_path, content, fmt):
    path = tmp_path / "fuzz.txt"
    path.write_bytes(content)
    try:
        result = import_trajectories(path, format=fmt)
    except SceneError as exc:
        assert "\n" not in str(exc)
    else:
        validate(result.scene)
