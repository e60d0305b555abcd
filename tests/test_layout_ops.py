"""The layout ops of issue 12 on real crowds: transform, retime, copy / paste /
duplicate, delete_characters, insert, stitch, the obstacle ops and jitter.

Each goes through ``EditSession.run`` and the edit-script runner (and once through
the ``crowdcage edit`` command line) and is checked against the README's table: one
undo step, undone and redone bit for bit (``records_equal`` against copies of the
scene before and after); the numbers the table gives (similarity about the enclosed
centroid, ``t0 + (t - t0) / speed + shift``, rigid paste plus time offset) to 1e-9 on
the characters wholly inside, and no move where the padding weight is 0; and bad input
refused in one line with the scene and the history as they were.
"""

import functools
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import shapely

from conftest import BVH, SAMPLE_SCENES, TRAJECTORIES
from crowdcage_app.edit.registry import operations
from crowdcage_app.edit.script import ScriptError, run_script
from crowdcage_app.edit.session import EditSession
from crowdcage_app.motion.attach import attach_clip, load_clip
from crowdcage_app.motion.gait import LoopedClip
from crowdcage_app.scene.compose import without_characters
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import SceneError, records_equal
from crowdcage_app.scene.stitch import path_ends
from crowdcage_app.scene.validate import validate

NAN, INF = float("nan"), float("inf")
#: zara01's shop-front block: 2,910 points of 140 walkers, 3 of them wholly inside.
MIDDLE = [[-4, 5], [4, 5], [4, 14], [-4, 14]]
#: zara01's top band (no point of MIDDLE).
TOP = [[-8, 16], [7, 16], [7, 21], [-8, 21]]
#: zara01's bottom band split in two: many paths end on the left and start on the right.
BOTTOM_LEFT = [[-8, 4.5], [-1, 4.5], [-1, 7], [-8, 7]]
BOTTOM_RIGHT = [[-1, 4.5], [3, 4.5], [3, 7], [-1, 7]]
#: Temporal lassos (seconds, track rows) over whole tracks: rows 10-20, rows 100-110.
ROWS_10_20 = [[-10, 9.5], [400, 9.5], [400, 20.5], [-10, 20.5]]
ROWS_100_110 = [[-10, 99.5], [400, 99.5], [400, 110.5], [-10, 110.5]]
ZARA02 = TRAJECTORIES / "ucy_zara02" / "obsmat.txt"
TOL = 1e-9


@functools.lru_cache(maxsize=None)
def _loaded(name):
    return load_scene(SAMPLE_SCENES / f"{name}.crowd")


def sample(name):
    """A fresh copy of a sample scene (loaded once per module)."""
    return _loaded(name).copy()


def session_with(scene, *cages):
    """A session over ``scene`` with cages ``(id, polygon[, space])`` lassoed in order."""
    session = EditSession(scene)
    for cage_id, polygon, *space in cages:
        session.lasso(polygon, cage_id=cage_id, space=space[0] if space else "spatial")
    return session


def similar(points, translate=(0.0, 0.0), rotate=0.0, scale=1.0, about=(0.0, 0.0)):
    """``about + scale R(rotate) (p - about) + translate``, written out here."""
    a = np.radians(rotate)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    about = np.asarray(about, dtype=np.float64)
    return about + scale * (np.asarray(points) - about) @ rot.T + np.asarray(translate)


def owners(scene, rows):
    return np.searchsorted(scene.offsets, rows, side="right") - 1


def wholly_inside(scene, cage):
    """Which of ``cage``'s points belong to characters all of whose points it holds."""
    char = owners(scene, cage.point_indices)
    counts = np.bincount(char, minlength=scene.n_characters)
    return counts[char] == np.diff(scene.offsets)[char]


def close(a, b, tol=TOL):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and (len(a) == 0 or float(np.abs(a - b).max()) <= tol)


def history_state(session):
    return session.history.labels(), session.history.can_redo


def one_step(session, op, via="session", **fields):
    """Run ``op`` (through ``session.run`` or a one-op script) and check it is one undo
    step whose undo and redo give the scene before and after bit for bit.

    Returns the op's result and copies of the scene before and after it.
    """
    before, labels = session.scene.copy(), session.history.labels()
    if via == "session":
        result = session.run(op, **fields)
    else:
        report = run_script(session, [{"op": op, **fields}])
        result = report[0].get("result")
    after = session.scene.copy()
    assert session.history.labels() == labels + [op.replace("_", " ")]
    assert session.undo()
    assert records_equal(session.scene, before), f"{op}: undo is not bit-exact"
    assert session.redo()
    assert records_equal(session.scene, after), f"{op}: redo is not bit-exact"
    return result, before, after


def refused(session, op, **fields):
    """``op`` refused by ``session.run`` and by a script, in one line each, with the
    scene, the history (redo stack too) and the clipboard as they were; the message."""
    before, history, clipboard = session.scene.copy(), history_state(session), session.clipboard
    with pytest.raises(SceneError) as info:
        session.run(op, **fields)
    message = str(info.value)
    assert message and "\n" not in message
    assert records_equal(session.scene, before) and history_state(session) == history
    with pytest.raises(ScriptError) as info:
        run_script(session, [{"op": op, **fields}])
    assert "\n" not in str(info.value) and str(info.value).startswith(f"op 0 ({op}): ")
    assert records_equal(session.scene, before) and history_state(session) == history
    assert session.clipboard is clipboard
    return message


# -- the registry -------------------------------------------------------------------------
def test_no_op_gives_two_fields_one_argument():
    """``duplicate`` had ``cage`` and ``id`` both as ``cage_id``: the new id replaced the
    source cage, so ``{"op": "duplicate", "cage": "c1", "id": "d1"}`` looked for 'd1'."""
    for name, spec in operations().items():
        arguments = [f.argument for f in spec.fields]
        assert len(arguments) == len(set(arguments)), name


# -- transform ------------------------------------------------------------------------------
@pytest.mark.parametrize("via", ["session", "script"])
def test_transform_moves_characters_inside_exactly_and_blends_the_padding(via):
    session = session_with(sample("zara"), ("c1", MIDDLE), ("t1", ROWS_100_110, "temporal"))
    cage = session.cage("c1")
    index, gamma = cage.point_indices, cage.padding
    whole = wholly_inside(session.scene, cage)
    assert len(np.unique(owners(session.scene, index[whole]))) >= 3
    assert (gamma == 0).any() and ((gamma > 0) & (gamma < 1)).any()
    _, before, after = one_step(session, "transform", via, cage="c1", translate=[1.5, -0.5],
                                rotate=30, scale=1.2)
    centre = before.points[index].mean(axis=0)
    target = similar(before.points[index], (1.5, -0.5), 30, 1.2, centre)
    moved = after.points[index]
    assert close(moved[whole], target[whole])
    assert gamma[whole].min() == 1
    # Where a path leaves the cage it blends; at padding weight 0 nothing moves at all.
    p = before.points[index]
    assert close(moved, p + gamma[:, None] * (target - p))
    assert np.array_equal(moved[gamma == 0], p[gamma == 0])
    outside = np.setdiff1d(np.arange(before.n_points), index)
    assert np.array_equal(after.points[outside], before.points[outside])
    assert np.array_equal(after.times, before.times)
    assert records_equal(after.spatial, before.spatial)
    # The mesh moves with its points; the rest shape stays (drags refer to it).
    new = next(c for c in after.cages if c.id == "c1")
    assert close(new.deformed, similar(cage.current_vertices, (1.5, -0.5), 30, 1.2, centre))
    assert np.array_equal(new.vertices, cage.vertices)
    assert records_equal(after.cages[1], before.cages[1])
    validate(after)


def test_transform_about_a_given_point():
    session = session_with(sample("zara"), ("c1", MIDDLE))
    cage = session.cage("c1")
    index, whole = cage.point_indices, wholly_inside(session.scene, cage)
    _, before, after = one_step(session, "transform", "script", cage="c1", rotate=-45,
                                scale=0.8, about=[0.0, 9.5])
    target = similar(before.points[index], (0, 0), -45, 0.8, (0.0, 9.5))
    assert close(after.points[index][whole], target[whole])
    assert not close(after.points[index][whole],
                     similar(before.points[index], (0, 0), -45, 0.8,
                             before.points[index].mean(axis=0))[whole], 1e-3)


# -- retime -----------------------------------------------------------------------------------
@pytest.mark.parametrize("via", ["session", "script"])
def test_retime_of_a_spatial_cage(via):
    session = session_with(sample("zara"), ("c1", MIDDLE))
    cage = session.cage("c1")
    index, gamma, whole = cage.point_indices, cage.padding, wholly_inside(session.scene, cage)
    _, before, after = one_step(session, "retime", via, cage="c1", shift=0.2, speed=1.0005)
    t = before.times[index]
    t0 = t.min()
    target = t0 + (t - t0) / 1.0005 + 0.2
    assert close(after.times[index][whole], target[whole])
    assert close(after.times[index], t + gamma * (target - t))
    assert np.array_equal(after.times[index][gamma == 0], t[gamma == 0])
    rest = np.setdiff1d(np.arange(before.n_points), index)
    assert np.array_equal(after.times[rest], before.times[rest])
    assert np.array_equal(after.points, before.points)
    assert records_equal(after.cages, before.cages)    # a spatial cage does not move in time
    validate(after)


def test_retime_of_a_temporal_cage_shifts_and_scales_whole_tracks():
    session = EditSession(sample("zara"))
    report = run_script(session, [
        {"op": "lasso", "id": "t1", "space": "temporal", "polygon": ROWS_10_20},
        {"op": "retime", "cage": "t1", "shift": 3.0, "speed": 2.0}])
    assert [r["op"] for r in report] == ["lasso", "retime"]
    assert session.history.labels() == ["lasso", "retime"]
    after = session.scene.copy()
    session.undo()
    before = session.scene.copy()
    cage = session.cage("t1")
    index = cage.point_indices
    assert np.array_equal(np.unique(owners(before, index)), np.arange(10, 21))
    assert wholly_inside(before, cage).all()
    t0 = before.times[index].min()
    assert close(after.times[index], t0 + (before.times[index] - t0) / 2.0 + 3.0)
    rest = np.setdiff1d(np.arange(before.n_points), index)
    assert np.array_equal(after.times[rest], before.times[rest])
    # The mesh's time axis takes the same map; its rows stay.
    mesh = after.cages[0].current_vertices
    assert close(mesh[:, 0], t0 + (cage.current_vertices[:, 0] - t0) / 2.0 + 3.0)
    assert np.array_equal(mesh[:, 1], cage.current_vertices[:, 1])
    session.redo()
    assert records_equal(session.scene, after)
    validate(after)


def test_retime_making_time_run_backwards_is_refused_naming_the_track():
    session = session_with(sample("zara"), ("c1", MIDDLE))
    message = refused(session, "retime", cage="c1", speed=1.5)
    assert message.startswith("retime: track of character ")
    assert "(id " in message and "'ped " in message and "run backwards" in message


def test_retime_beyond_the_time_limit_is_refused():
    """A retime once pushed times past +-1e7 s and committed the invalid scene."""
    session = session_with(sample("zara"), ("c1", MIDDLE))
    session.run("duplicate", cage="c1", id="late", translate=[30, 0], time_offset=9.5e6)
    assert "1e+07" in refused(session, "retime", cage="late", shift=9e5)


# -- copy, paste, duplicate ----------------------------------------------------------------
def _runs(scene, index):
    """Owner and start position of each run of consecutive frames in ``index``."""
    char = owners(scene, index)
    start = np.r_[True, (np.diff(index) != 1) | (np.diff(char) != 0)]
    return char[start], np.flatnonzero(start)


def _names(taken, sources):
    """The names pasted characters get: ``<name> copy``, ``<name> copy 2``..."""
    taken, out = set(taken), []
    for name in sources:
        candidate, k = f"{name} copy", 1
        while candidate in taken:
            k += 1
            candidate = f"{name} copy {k}"
        taken.add(candidate)
        out.append(candidate)
    return out


def _interactions(scene, inter, rows=None):
    """Interactions as sorted rows ``(point a, point b, values...)``; with ``rows``, only
    those with both points in ``rows`` (ascending), as positions in it."""
    ra = scene.offsets[inter.a] + inter.i
    rb = scene.offsets[inter.b] + inter.j
    values = [inter.c, inter.d] if hasattr(inter, "c") else [inter.g[:, None]]
    if rows is not None:
        keep = np.isin(ra, rows) & np.isin(rb, rows)
        ra, rb = np.searchsorted(rows, ra[keep]), np.searchsorted(rows, rb[keep])
        values = [v[keep] for v in values]
    table = np.column_stack([ra, rb, *values])
    return table[np.lexsort(table.T[::-1])]


@pytest.fixture(scope="module")
def walking():
    """zara01 with a BVH walk on every second walker."""
    scene = sample("zara")
    attach_clip(scene, load_clip(BVH / "bandai1_walk_normal_001.bvh"),
                np.arange(0, scene.n_characters, 2))
    return scene


def _check_pasted(before, after, index, translate, rotate, time_offset, cage_id):
    """``after`` is ``before`` with the points ``index`` of ``before`` pasted."""
    n0, p0 = before.n_characters, before.n_points
    k = len(index)
    centre = before.points[index].mean(axis=0)
    # Points: the rigid motion about the copied cage's centroid; times shifted.
    assert after.n_points == p0 + k
    assert np.array_equal(after.points[:p0], before.points)
    assert close(after.points[p0:], similar(before.points[index], translate, rotate, 1.0, centre))
    assert close(after.times[p0:], before.times[index] + time_offset)
    # One character per run of the cage's frames, fresh ids, `<name> copy` names.
    source, starts = _runs(before, index)
    new = np.arange(n0, after.n_characters)
    assert len(new) == len(source)
    assert np.array_equal(after.offsets[n0:] - p0, np.r_[starts, k])
    assert len(set(after.ids.tolist())) == after.n_characters
    assert not set(after.ids[new].tolist()) & set(before.ids.tolist())
    assert after.names[:n0] == before.names
    assert after.names[n0:] == _names(before.names, [before.names[c] for c in source])
    assert np.array_equal(after.fps[new], before.fps[source])
    # Interactions among the copied frames, remapped onto the new ones, values kept;
    # each joins the moved images of its two source points.
    for kind in ("spatial", "temporal"):
        src, out = getattr(before, kind), getattr(after, kind)
        kept = _interactions(before, src, index)
        assert len(kept) > 0
        pasted = out.a >= n0
        assert (out.b[pasted] >= n0).all() and (out.b[~pasted] < n0).all()
        assert records_equal(_interactions(before, src), _interactions(
            after, type(out)(**{f: getattr(out, f)[~pasted] for f in type(out).ARRAYS})))
        mine = _interactions(after, out, np.arange(p0, after.n_points))
        assert np.array_equal(mine, kept)
        a = after.offsets[out.a[pasted]] + out.i[pasted]
        b = after.offsets[out.b[pasted]] + out.j[pasted]
        for rows in (a, b):
            assert close(after.points[rows],
                         similar(before.points[index[rows - p0]], translate, rotate, 1.0, centre))
    # Clips kept (the same clip, not one more), phases at the run's first frame kept.
    assert len(after.clips) == len(before.clips)
    speeds = [LoopedClip.build(clip).speed for clip in after.clips]
    for c, s, start in zip(new.tolist(), source.tolist(), starts.tolist()):
        if before.clip_index[s] < 0:
            assert after.clip_index[c] == -1
            continue
        clip = after.clips[after.clip_index[c]]
        assert records_equal(clip, before.clips[before.clip_index[s]])
        row = index[start]
        walked = np.linalg.norm(np.diff(before.points[before.offsets[s]:row + 1], axis=0),
                                axis=1).sum()
        expected = before.clip_phase[s] + walked / speeds[after.clip_index[c]]
        assert abs(after.clip_phase[c] - expected) <= TOL
    # A new spatial cage holding exactly the new characters' points; the others kept.
    cage = next(c for c in after.cages if c.id == cage_id)
    assert cage.space == "spatial"
    assert np.array_equal(cage.point_indices, np.arange(p0, after.n_points))
    assert records_equal([c for c in after.cages if c.id != cage_id], before.cages)
    validate(after)


@pytest.mark.parametrize("via", ["session", "script"])
def test_copy_paste_duplicate(walking, via):
    session = session_with(walking.copy(), ("c1", MIDDLE))
    index = session.cage("c1").point_indices
    source, starts = _runs(session.scene, index)
    assert (np.bincount(source) > 1).any()          # a walker entering the block twice
    assert (index[starts] > session.scene.offsets[source]).any()   # runs that start late
    assert (walking.clip_index[source] >= 0).any() and (walking.clip_index[source] < 0).any()
    before, history = session.scene.copy(), history_state(session)
    if via == "session":
        assert session.run("copy", cage="c1") == {"characters": len(source)}
    else:
        run_script(session, [{"op": "copy", "cage": "c1"}])
    assert records_equal(session.scene, before) and history_state(session) == history

    _, before, after = one_step(session, "paste", via, translate=[25.0, 3.0], rotate=40,
                                time_offset=7.5, id="p1")
    _check_pasted(before, after, index, (25.0, 3.0), 40, 7.5, "p1")
    assert after.names[before.n_characters] == before.names[source[0]] + " copy"
    # Again: `copy 2`; and duplicate (its `id` names the new cage, `cage` the source).
    _, before, after = one_step(session, "paste", via, translate=[0.0, 30.0], id="p2")
    _check_pasted(before, after, index, (0.0, 30.0), 0.0, 0.0, "p2")
    assert after.names[-1].endswith(" copy 2")
    _, before, after = one_step(session, "duplicate", via, cage="c1", translate=[-20.0, 0.0],
                                rotate=-90, time_offset=-2.0, id="d1")
    _check_pasted(before, after, index, (-20.0, 0.0), -90, -2.0, "d1")
    assert after.names[-1].endswith(" copy 3")
    assert [c.id for c in after.cages] == ["c1", "p1", "p2", "d1"]


def test_duplicate_of_a_pasted_cage_names_copies_from_the_base():
    session = session_with(sample("zara"), ("c1", MIDDLE))
    session.run("duplicate", cage="c1", id="d1", translate=[20, 0])
    first = session.scene.n_characters
    session.run("duplicate", cage="d1", id="d2", translate=[20, 0])
    names = session.scene.names
    assert names[first].endswith(" copy 2") and " copy copy" not in " ".join(names)


def test_paste_with_nothing_copied_is_refused():
    session = session_with(sample("zara"), ("c1", MIDDLE))
    assert "nothing copied" in refused(session, "paste", translate=[1, 0])


# -- delete_characters ------------------------------------------------------------------------
@pytest.mark.parametrize("via", ["session", "script"])
def test_delete_characters_keeps_the_other_cages_exact(via):
    session = session_with(sample("zara"), ("c1", MIDDLE), ("c2", TOP),
                           ("t1", ROWS_100_110, "temporal"))
    scene = session.scene
    gone = np.unique(owners(scene, session.cage("c1").point_indices))
    cages = {c.id: c for c in scene.cages}
    result, before, after = one_step(session, "delete_characters", via, cage="c1")
    assert result == {"deleted": len(gone)}
    keep = ~np.isin(np.arange(before.n_characters), gone)
    kept_points = np.repeat(keep, np.diff(before.offsets))
    assert after.n_characters == keep.sum()
    assert np.array_equal(after.ids, before.ids[keep])
    assert after.names == [n for n, k in zip(before.names, keep) if k]
    assert np.array_equal(after.points, before.points[kept_points])
    assert np.array_equal(after.times, before.times[kept_points])
    # Their interactions go, all others stay (compared by ids and frames).
    for kind in ("spatial", "temporal"):
        src, out = getattr(before, kind), getattr(after, kind)
        survive = keep[src.a] & keep[src.b]
        assert len(out) == survive.sum() < len(src)
        for field in ("a", "b"):
            assert np.array_equal(after.ids[getattr(out, field)],
                                  before.ids[getattr(src, field)[survive]])
        for field in type(src).ARRAYS:
            if field not in ("a", "b"):
                assert np.array_equal(getattr(out, field), getattr(src, field)[survive])
    # The cage goes; the others' indices point at the same frames as before.
    assert [c.id for c in after.cages] == ["c2", "t1"]
    for cage in after.cages:
        old = cages[cage.id].point_indices
        old = old[kept_points[old]]
        assert 0 < len(old) < len(cages[cage.id].point_indices)
        assert np.array_equal(after.points[cage.point_indices], before.points[old])
        assert np.array_equal(after.times[cage.point_indices], before.times[old])
    validate(after)


# -- insert -------------------------------------------------------------------------------------
@pytest.mark.parametrize("via", ["session", "script"])
def test_insert_a_crowd_file_with_its_obstacles(via):
    session = session_with(sample("zara"), ("c1", MIDDLE), ("t1", ROWS_100_110, "temporal"))
    crossing = _loaded("crossing")
    _, before, after = one_step(session, "insert", via, file=str(SAMPLE_SCENES / "crossing.crowd"),
                                translate=[60.0, 0.0], rotate=90, time_offset=2.0, id="i1")
    centre = crossing.points.mean(axis=0)
    p0, n0 = before.n_points, before.n_characters
    assert after.n_characters == n0 + crossing.n_characters
    assert close(after.points[p0:], similar(crossing.points, (60, 0), 90, 1.0, centre))
    assert close(after.times[p0:], crossing.times + 2.0)
    assert np.array_equal(after.offsets[n0:] - p0, crossing.offsets)
    assert len(set(after.ids.tolist())) == after.n_characters
    assert not set(after.ids[n0:].tolist()) & set(before.ids.tolist())
    assert len(set(after.names)) == after.n_characters
    # Its obstacles come along, moved with it.
    assert len(before.obstacles) == 0 and len(after.obstacles) == len(crossing.obstacles) == 4
    assert np.array_equal(after.obstacles.offsets, crossing.obstacles.offsets)
    assert close(after.obstacles.points, similar(crossing.obstacles.points, (60, 0), 90, 1.0, centre))
    cage = after.cages[-1]
    assert cage.id == "i1" and np.array_equal(cage.point_indices, np.arange(p0, after.n_points))
    assert records_equal(after.cages[0], before.cages[0])
    validate(after)


def test_insert_a_real_trajectory_file():
    session = session_with(sample("zara"), ("c1", MIDDLE))
    imported = import_trajectories(ZARA02).scene
    _, before, after = one_step(session, "insert", file=str(ZARA02), translate=[0.0, -40.0],
                                id="z2")
    p0, n0 = before.n_points, before.n_characters
    assert after.n_characters == n0 + imported.n_characters > n0 + 100
    assert close(after.points[p0:], imported.points + [0.0, -40.0])
    assert np.array_equal(after.times[p0:], imported.times)
    assert len(after.spatial) == len(before.spatial) + len(imported.spatial) > len(before.spatial)
    assert len(set(after.ids.tolist())) == after.n_characters
    assert after.cages[-1].id == "z2"
    validate(after)


def test_insert_of_a_missing_or_damaged_file_is_refused(tmp_path):
    session = session_with(sample("zara"), ("c1", MIDDLE))
    garbage = tmp_path / "garbage.crowd"
    garbage.write_bytes(np.random.default_rng(12).bytes(4096))
    truncated = tmp_path / "truncated.crowd"
    raw = (SAMPLE_SCENES / "zara.crowd").read_bytes()
    truncated.write_bytes(raw[:len(raw) // 2])
    text = tmp_path / "garbage.txt"
    text.write_bytes(b"\x00\xff" * 100)
    for path in (tmp_path / "missing.crowd", tmp_path / "missing.txt", garbage, truncated, text):
        message = refused(session, "insert", file=str(path))
        assert path.name in message


# -- stitch ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("via", ["session", "script"])
def test_stitch_joins_paths_continuously(via):
    session = session_with(sample("zara"), ("from", BOTTOM_LEFT), ("to", BOTTOM_RIGHT),
                           ("t1", ROWS_100_110, "temporal"))
    scene = session.scene
    ends = np.flatnonzero(np.isin(scene.offsets[1:] - 1, session.cage("from").point_indices))
    starts = np.setdiff1d(np.flatnonzero(np.isin(scene.offsets[:-1],
                                                 session.cage("to").point_indices)), ends)
    report, before, after = one_step(session, "stitch", via, **{"from": "from", "to": "to",
                                                                 "blend": 1.5})
    pairs = report["pairs"]
    assert report["joined"] == len(pairs) > 5
    assert after.n_characters == before.n_characters - len(pairs)
    assert after.n_points == before.n_points + report["bridge_frames"]
    assert report["joined"] + report["unmatched"]["from"] == len(ends)
    assert report["joined"] + report["unmatched"]["to"] == len(starts)
    for id_a, id_b in pairs:
        a, b = before.index_of_id(id_a), before.index_of_id(id_b)
        assert id_b not in after.ids
        c = after.index_of_id(id_a)                 # the joined one keeps the first one's id
        assert after.names[c] == before.names[a]
        path, track = after.path(c), after.track(c)
        na, nb = len(before.path(a)), len(before.path(b))
        gap = len(path) - na - nb
        assert gap >= 1
        assert np.array_equal(path[:na], before.path(a))
        assert np.array_equal(path[na + gap:], before.path(b))
        assert np.array_equal(track[:na], before.track(a))
        assert (np.diff(track) > 0).all()
        assert abs(track[na + gap] - (track[na - 1] + 1.5)) <= TOL
        shift = track[na + gap] - before.track(b)[0]
        assert close(track[na + gap:], before.track(b) + shift)
        # Position continuous at both joins: no step between a's end, the bridge and b's
        # start is faster than the end velocities and the gap allow (stitch.bridge).
        _, _, p0, v0 = path_ends(before, np.array([a]))
        p1, v1, _, _ = path_ends(before, np.array([b]))
        e = (p1[0] - p0[0]) / 1.5 - (v0[0] + v1[0]) / 2
        bound = max(np.linalg.norm(v0), np.linalg.norm(v1)) + 1.5 * np.linalg.norm(e)
        span = slice(na - 1, na + gap + 1)
        steps = np.diff(track[span])
        speed = np.linalg.norm(np.diff(path[span], axis=0), axis=1) / steps
        assert speed.max() <= bound * (1 + 1e-9) + 1e-9
        # The bridge's frames are evenly spaced, at most a frame of a's apart.
        assert close(steps, np.full(gap + 1, 1.5 / (gap + 1)))
        assert steps.max() <= 1 / before.fps[a] + TOL
    validate(after)
    assert [c.id for c in after.cages] == ["from", "to", "t1"]


def test_stitch_without_candidates_is_refused():
    session = session_with(sample("zara"), ("m", [[-1, 10], [0, 10], [0, 11], [-1, 11]]),
                           ("to", BOTTOM_RIGHT))
    scene, middle = session.scene, session.cage("m").point_indices
    assert not np.isin(scene.offsets[1:] - 1, middle).any()
    assert not np.isin(scene.offsets[:-1], middle).any()
    assert "no character's path ends in cage 'm'" in refused(session, "stitch", **{
        "from": "m", "to": "to"})
    assert "no character's path starts in cage 'm'" in refused(session, "stitch", **{
        "from": "to", "to": "m"})
    refused(session, "stitch", **{"from": "to", "to": "to"})


# -- obstacles ------------------------------------------------------------------------------------
def _polygons(obstacles):
    return [obstacles.polygon(o) for o in range(len(obstacles))]


@pytest.mark.parametrize("via", ["session", "script"])
def test_add_move_delete_obstacles(via):
    session = EditSession(sample("crossing"))
    square = [[20.0, 20.0], [22.0, 20.0], [22.0, 22.0], [20.0, 22.0]]
    result, before, after = one_step(session, "add_obstacle", via, polygon=square)
    assert result == 4
    assert records_equal(_polygons(after.obstacles)[:4], _polygons(before.obstacles))
    assert np.array_equal(after.obstacles.polygon(4), square)
    # A translation alone is exact; a turn goes about the polygon's area centroid.
    _, before, after = one_step(session, "move_obstacle", via, index=4, translate=[1.0, -2.0])
    assert np.array_equal(after.obstacles.polygon(4), np.add(square, [1.0, -2.0]))
    first = before.obstacles.polygon(0)
    _, before, after = one_step(session, "move_obstacle", via, index=0, translate=[0.5, 0.0],
                                rotate=30)
    centre = shapely.Polygon(first).centroid.coords[0]
    assert close(after.obstacles.polygon(0), similar(first, (0.5, 0.0), 30, 1.0, centre))
    assert records_equal(_polygons(after.obstacles)[1:], _polygons(before.obstacles)[1:])
    _, before, after = one_step(session, "delete_obstacle", via, index=1)
    assert records_equal(_polygons(after.obstacles),
                         [p for k, p in enumerate(_polygons(before.obstacles)) if k != 1])
    assert np.array_equal(after.points, before.points)


def test_import_obstacles_from_wkt_and_geojson(tmp_path):
    session = EditSession(sample("crossing"))
    wkt = tmp_path / "shops.wkt"
    wkt.write_text("MULTIPOLYGON (((30 0, 31 0, 31 1, 30 1, 30 0)), ((32 0, 33 0, 33 1, 32 0)))")
    _, before, after = one_step(session, "import_obstacles", file=str(wkt))
    assert len(after.obstacles) == len(before.obstacles) + 2
    assert np.array_equal(after.obstacles.polygon(4), [[30, 0], [31, 0], [31, 1], [30, 1]])
    assert np.array_equal(after.obstacles.polygon(5), [[32, 0], [33, 0], [33, 1]])
    area = [[-25, -25], [25, -25], [25, 25], [-25, 25], [-25, -25]]
    hole = [[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]
    geojson = tmp_path / "area.geojson"
    geojson.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"kind": "obstacle"},
         "geometry": {"type": "Polygon", "coordinates": [[[40, 0], [42, 0], [41, 2], [40, 0]]]}},
        {"type": "Feature", "properties": {"kind": "walkable"},
         "geometry": {"type": "Polygon", "coordinates": [area, hole]}}]}))
    _, before, after = one_step(session, "import_obstacles", "script", file=str(geojson))
    added = _polygons(after.obstacles)[len(before.obstacles):]
    assert len(added) == 1 + 1 + 4                     # the obstacle, the hole, 4 walls
    assert np.array_equal(added[0], [[40, 0], [42, 0], [41, 2]])
    assert shapely.Polygon(added[1]).equals(shapely.Polygon(hole))
    outline = shapely.Polygon(area)
    for wall in added[2:]:
        wall = shapely.Polygon(wall)
        assert abs(wall.area - 50 * 0.2) <= 1e-9 and wall.intersection(outline).area <= 1e-9
        assert wall.distance(outline) <= 1e-9


def test_bad_obstacles_are_refused(tmp_path):
    session = EditSession(sample("crossing"))
    session.run("add_obstacle", polygon=[[20, 20], [22, 20], [22, 22]])
    session.undo()                                    # a redo step that must survive
    for polygon in ([[0, 0], [1, 1], [1, 0], [0, 1]],           # self-intersecting
                    [[0, 0], [1, 1]],                           # two points
                    [[0, 0], [1, 1], [2, 2]],                   # no area
                    [[0, 0], [NAN, 1], [1, 0]], [[0, 0], [INF, 1], [1, 0]]):
        refused(session, "add_obstacle", polygon=polygon)
    for op in ("delete_obstacle", "move_obstacle"):
        for index in (4, 99):
            assert f"obstacle index {index} is out of range; allowed: 0..3" in refused(
                session, op, index=index)
        refused(session, op, index=-1)
    refused(session, "move_obstacle", index=0, translate=[NAN, 0])
    refused(session, "move_obstacle", index=0, rotate=NAN)
    bowtie = tmp_path / "bowtie.wkt"
    bowtie.write_text("POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))")
    broken = tmp_path / "broken.geojson"
    broken.write_text('{"type": "Polygon", "coordinates": [[[0, 0], [1, 0]')
    for path in (bowtie, broken, tmp_path / "missing.wkt", tmp_path / "shops.shp"):
        assert path.name in refused(session, "import_obstacles", file=str(path))
    empty = EditSession(sample("zara"))
    assert "there are no obstacles" in refused(empty, "move_obstacle", index=0)


def test_collision_avoidance_uses_a_new_obstacle_at_once():
    session = EditSession(sample("march"))
    block = [[30.0, -1.0], [32.0, -1.0], [32.0, 1.0], [30.0, 1.0]]

    def inside(polygon):
        shape = shapely.Polygon(polygon)
        return shapely.contains_xy(shape, session.scene.points[:, 0], session.scene.points[:, 1])

    assert inside(block).sum() > 500                  # the march walks through it
    session.run("add_obstacle", polygon=block)
    report = session.run("avoid_collisions", obstacles_only=True)
    assert report["converged"] and not inside(block).any()
    # Moved across other paths, it is used at once too.
    session.run("move_obstacle", index=0, translate=[10.0, 0.5])
    moved = np.add(block, [10.0, 0.5])
    assert inside(moved).sum() > 500
    run_script(session, [{"op": "avoid_collisions", "obstacles_only": True}])
    assert not inside(moved).any()
    validate(session.scene)


# -- jitter ------------------------------------------------------------------------------------
def _jittered(op, seed, **fields):
    session = session_with(sample("zara"), ("c1", MIDDLE))
    session.run(op, cage="c1", **fields,
                jitter={"translate": 0.4, "rotate": 5.0, "time": 0.05, "seed": seed})
    return session.scene


@pytest.mark.parametrize("op, fields", [("transform", {"rotate": 10.0}),
                                        ("retime", {"shift": 0.1}),
                                        ("duplicate", {"translate": [20.0, 0.0], "id": "d1"})])
def test_jitter_repeats_with_its_seed(op, fields):
    first, again, other = (_jittered(op, seed, **fields) for seed in (7, 7, 8))
    assert records_equal(first, again)
    assert not records_equal(first, other)
    plain = session_with(sample("zara"), ("c1", MIDDLE))
    plain.run(op, cage="c1", **fields)
    assert not records_equal(first, plain.scene)


def test_paste_jitter_offsets_each_character_within_its_amounts():
    runs = []
    for jitter in (None, {"translate": 0.5, "seed": 3}, {"time": 2.0, "seed": 3}):
        session = session_with(sample("zara"), ("c1", MIDDLE))
        session.run("copy", cage="c1")
        session.run("paste", translate=[20.0, 0.0], jitter=jitter)
        runs.append(session.scene)
    plain, moved, shifted = runs
    p0 = _loaded("zara").n_points
    sizes = np.diff(plain.offsets[_loaded("zara").n_characters:])
    per_char = np.repeat(np.arange(len(sizes)), sizes)
    offset = moved.points[p0:] - plain.points[p0:]
    first = offset[np.r_[0, np.cumsum(sizes)[:-1]]]
    assert close(offset, first[per_char], 1e-9)
    assert (np.abs(first) <= 0.5).all() and len(np.unique(first[:, 0])) == len(sizes)
    assert np.array_equal(moved.times, plain.times)
    delay = shifted.times[p0:] - plain.times[p0:]
    head = delay[np.r_[0, np.cumsum(sizes)[:-1]]]
    assert close(delay, head[per_char]) and (np.abs(head) <= 2.0).all()
    assert np.array_equal(shifted.points, plain.points)


def test_jitter_beyond_the_limits_is_refused():
    """Paste's jitter once moved points past +-1e6 m (or times past +-1e7 s) unchecked and
    committed the invalid scene."""
    session = session_with(sample("zara"), ("c1", MIDDLE))
    session.run("copy", cage="c1")
    assert "1e+06 m" in refused(session, "paste", translate=[999_990.0, 0.0],
                                jitter={"translate": 100.0, "seed": 1})
    assert "1e+07 s" in refused(session, "paste", time_offset=1e7 - 400,
                                jitter={"time": 3600.0, "seed": 1})
    session.run("duplicate", cage="c1", id="late", translate=[30, 0], time_offset=1e7 - 400)
    assert "1e+07 s" in refused(session, "transform", cage="late",
                                jitter={"time": 3600.0, "seed": 1})


# -- bad input ---------------------------------------------------------------------------------
BAD = [
    ("transform", {"cage": "nope"}, "no cage 'nope'"),
    ("retime", {"cage": "nope", "shift": 1.0}, "no cage 'nope'"),
    ("copy", {"cage": "nope"}, "no cage 'nope'"),
    ("duplicate", {"cage": "nope"}, "no cage 'nope'"),
    ("delete_characters", {"cage": "nope"}, "no cage 'nope'"),
    ("stitch", {"from": "nope", "to": "c1"}, "no cage 'nope'"),
    ("stitch", {"from": "c1", "to": "nope"}, "no cage 'nope'"),
    ("transform", {"cage": "t1", "rotate": 10}, "temporal"),
    ("transform", {"cage": "c1", "scale": 0}, "scale"),
    ("transform", {"cage": "c1", "scale": -1}, "scale"),
    ("transform", {"cage": "c1", "scale": NAN}, "scale"),
    ("transform", {"cage": "c1", "scale": INF}, "scale"),
    ("transform", {"cage": "c1", "scale": 1000}, "scale"),
    ("transform", {"cage": "c1", "rotate": NAN}, "rotate"),
    ("transform", {"cage": "c1", "translate": [NAN, 0]}, "translate"),
    ("transform", {"cage": "c1", "translate": [0, INF]}, "translate"),
    ("transform", {"cage": "c1", "translate": "far"}, "translate"),
    ("transform", {"cage": "c1", "about": [0, NAN]}, "about"),
    ("transform", {"cage": "c1", "jitter": {"translate": NAN, "seed": 1}}, "jitter"),
    ("transform", {"cage": "c1", "jitter": {"seed": -1}}, "jitter"),
    ("transform", {"cage": "c1", "jitter": {"spin": 1}}, "jitter"),
    ("retime", {"cage": "c1", "speed": 0}, "speed"),
    ("retime", {"cage": "c1", "speed": -2}, "speed"),
    ("retime", {"cage": "c1", "speed": NAN}, "speed"),
    ("retime", {"cage": "c1", "shift": NAN}, "shift"),
    ("retime", {"cage": "c1", "shift": INF}, "shift"),
    ("retime", {"cage": "c1", "jitter": {"time": NAN}}, "jitter"),
    ("paste", {"translate": [NAN, 0]}, "translate"),
    ("paste", {"rotate": NAN}, "rotate"),
    ("paste", {"time_offset": NAN}, "time_offset"),
    ("paste", {"id": "c1"}, "'c1' is already used"),
    ("paste", {"jitter": {"rotate": NAN}}, "jitter"),
    ("duplicate", {"cage": "c1", "time_offset": INF}, "time_offset"),
    ("duplicate", {"cage": "c1", "translate": [0, NAN]}, "translate"),
    ("insert", {"file": str(SAMPLE_SCENES / "march.crowd"), "rotate": NAN}, "rotate"),
    ("insert", {"file": str(SAMPLE_SCENES / "march.crowd"), "time_offset": NAN}, "time_offset"),
    ("insert", {"file": str(SAMPLE_SCENES / "march.crowd"), "translate": [NAN, 0]}, "translate"),
    ("stitch", {"from": "c1", "to": "c2", "blend": NAN}, "blend"),
    ("stitch", {"from": "c1", "to": "c2", "blend": INF}, "blend"),
    ("stitch", {"from": "c1", "to": "c2", "blend": -1}, "blend"),
    ("stitch", {"from": "c1", "to": "c2", "blend": 0}, "increasing"),
    ("add_obstacle", {"polygon": [[0, 0], [1, 0], [NAN, 1]]}, "polygon"),
    ("move_obstacle", {"index": 0, "rotate": NAN}, "rotate"),
]


@pytest.fixture(scope="module")
def busy():
    """zara01 with a spatial cage c1, a second one c2 below it, a temporal cage t1, an
    obstacle, something copied and an undone transform (a redo step)."""
    session = session_with(sample("zara"), ("c1", MIDDLE), ("c2", BOTTOM_LEFT),
                           ("t1", ROWS_100_110, "temporal"))
    session.run("add_obstacle", polygon=[[10, 10], [11, 10], [11, 11]])
    session.run("copy", cage="c1")
    session.run("transform", cage="c1", rotate=5)
    session.undo()
    return session


@pytest.mark.parametrize("op, fields, says", BAD, ids=[f"{op}-{k}" for k, (op, _, _) in
                                                       enumerate(BAD)])
def test_bad_input_is_refused_in_one_line(busy, op, fields, says):
    assert busy.history.can_redo
    assert says in refused(busy, op, **fields)
    validate(busy.scene)


# -- the command line ------------------------------------------------------------------------
def _layout_script(tmp_path):
    wkt = tmp_path / "kiosk.wkt"
    wkt.write_text("POLYGON ((-6 17, -5 17, -5 18, -6 18, -6 17))")
    return [
        {"op": "lasso", "id": "c1", "polygon": MIDDLE},
        {"op": "duplicate", "cage": "c1", "id": "d1", "translate": [20, 0], "rotate": 15,
         "time_offset": 3},
        {"op": "transform", "cage": "d1", "translate": [1, 1], "rotate": 10, "scale": 1.1,
         "jitter": {"translate": 0.2, "seed": 4}},
        {"op": "retime", "cage": "c1", "shift": 0.2},
        {"op": "import_obstacles", "file": str(wkt)},
        {"op": "delete_characters", "cage": "c1"},
    ]


def test_the_command_line_applies_the_layout_ops(tmp_path):
    # zara01's first 60 walkers: the report's figures (closest distance every 0.5 s)
    # take 0.2 s an op on all 148.
    crowd, _ = without_characters(sample("zara"), np.arange(60, 148))
    source = tmp_path / "zara60.crowd"
    save_scene(crowd, source)
    ops = _layout_script(tmp_path)
    script, out, report = tmp_path / "layout.json", tmp_path / "out.crowd", tmp_path / "r.json"
    script.write_text(json.dumps({"ops": ops}))
    exe = os.path.join(os.path.dirname(sys.executable), "crowdcage")
    done = subprocess.run([exe, "edit", str(source), str(script), "-o", str(out),
                           "--report", str(report)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    # The same ops through the session in this process give the same scene.
    session = EditSession(load_scene(source))
    results = [session.run(**op) for op in ops]
    entries = json.loads(report.read_text())["ops"]
    assert [e["op"] for e in entries] == [op["op"] for op in ops]
    assert [e.get("result") for e in entries] == results
    assert results[1] == "d1" and results[4] == 0 and results[5]["deleted"] > 30
    assert all(e["quality"]["time_monotonic"] for e in entries)
    written, here = load_scene(out), session.scene
    for name in ("names", "ids", "fps", "offsets", "points", "times", "spatial", "temporal",
                 "obstacles", "clip_index", "track_rows"):
        assert records_equal(getattr(written, name), getattr(here, name)), name
    assert [c.id for c in written.cages] == [c.id for c in here.cages] == ["d1"]
    assert np.array_equal(written.cages[0].point_indices, here.cages[0].point_indices)
    assert len(here.obstacles) == 1 and session.history.labels() == [
        "lasso", "duplicate", "transform", "retime", "import obstacles", "delete characters"]
    validate(written)


def test_the_command_line_stops_at_a_bad_layout_op(tmp_path):
    crowd, _ = without_characters(sample("zara"), np.arange(60, 148))
    source = tmp_path / "zara60.crowd"
    save_scene(crowd, source)
    script, out = tmp_path / "bad.json", tmp_path / "out.crowd"
    script.write_text(json.dumps({"ops": [
        {"op": "lasso", "id": "c1", "polygon": MIDDLE},
        {"op": "duplicate", "cage": "c1", "id": "d1"},
        {"op": "transform", "cage": "d1", "scale": 0}]}))
    exe = os.path.join(os.path.dirname(sys.executable), "crowdcage")
    done = subprocess.run([exe, "edit", str(source), str(script), "-o", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 1 and not out.exists()
    line = done.stderr.strip()
    assert "\n" not in line and line.startswith("crowdcage: error: op 2 (transform): scale: ")
