"""Scenes from parts of scenes (scene/compose.py) on the real zara01 crowd: cut out,
remove, append and place characters."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from conftest import BVH, SAMPLE_SCENES
from crowdcage_app.geometry.cage_build import make_cage, select_points
from crowdcage_app.geometry.padding import run_padding
from crowdcage_app.geometry.tracks import track_locations
from crowdcage_app.motion.attach import attach_clip, load_clip
from crowdcage_app.motion.follow import evaluate
from crowdcage_app.motion.gait import LoopedClip
from crowdcage_app.scene.compose import (append_scene, extract, placed, remap_cage,
                                         unique_name, without_characters)
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.model import SceneError, records_equal
from crowdcage_app.scene.paths import interaction_coordinates, tangents
from crowdcage_app.scene.validate import validate

# A shop-front block of zara01: 80 runs of 1041 points, two walkers enter it twice, two
# runs are one frame long, and 172 spatial interactions lie inside it, 118 across its edge.
BLOCK = np.array([[-2.0, 8.0], [2.0, 8.0], [2.0, 14.0], [-2.0, 14.0]])


@pytest.fixture(scope="module")
def crowd():
    """zara01 with its group interactions, spatial and temporal (the sample scene)."""
    return load_scene(SAMPLE_SCENES / "zara.crowd")


@pytest.fixture(scope="module")
def inside(crowd):
    return select_points(BLOCK, crowd.points)


@pytest.fixture(scope="module")
def walking(crowd, inside):
    """The crowd with two CMU clips: one on ten walkers outside the block, the other on
    every second walker in it (the rest have none)."""
    scene = crowd.copy()
    in_block = np.unique(scene.point_character()[inside])
    outside = np.setdiff1d(np.arange(scene.n_characters), in_block)[:10]
    attach_clip(scene, load_clip(BVH / "cmu_131_02.bvh"), outside)
    attach_clip(scene, load_clip(BVH / "cmu_scaled_131_01.bvh"), in_block[::2])
    return scene


@pytest.fixture(scope="module")
def caged(crowd, inside):
    """The crowd with its tracks shuffled, a spatial cage over the block, a temporal cage
    over ten walkers' first 20 s and a spatial cage over one walker outside the block."""
    scene = crowd.copy()
    scene.track_rows = np.random.default_rng(2).permutation(scene.n_characters)
    owner = scene.point_character()
    tracks = track_locations(scene.times, scene.offsets, scene.track_rows)
    early = np.flatnonzero(np.isin(owner, np.arange(40, 50))
                           & (scene.times < scene.times[scene.offsets[40]] + 20.0))
    early = np.setdiff1d(early, inside)
    lone = np.setdiff1d(np.arange(scene.n_characters), owner[np.r_[inside, early]])[0]
    scene.cages = [
        make_cage("block", "spatial", scene.points, inside, offsets=scene.offsets),
        make_cage("early", "temporal", tracks, early, offsets=scene.offsets,
                  rows=scene.track_rows.astype(np.float64)),
        make_cage("lone", "spatial", scene.points, np.arange(*scene.offsets[lone:lone + 2]),
                  offsets=scene.offsets)]
    return validate(scene)


def arrays_of(value):
    """Every ndarray inside a model value."""
    if isinstance(value, np.ndarray):
        yield value
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from arrays_of(getattr(value, f.name))
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from arrays_of(v)
    elif isinstance(value, dict):
        for v in value.values():
            yield from arrays_of(v)


def assert_nothing_shared(result, *inputs):
    mine = [a for a in arrays_of(result) if a.size]
    theirs = [a for a in arrays_of(inputs) if a.size]
    assert not any(np.shares_memory(a, b) for a in mine for b in theirs)


def end_rows(scene, inter):
    """Point rows ``(K,)`` of both ends of interactions of ``scene``."""
    return scene.offsets[inter.a] + inter.i, scene.offsets[inter.b] + inter.j


def values_of(inter):
    return np.c_[inter.c, inter.d] if hasattr(inter, "c") else inter.g[:, None]


# -- extract -----------------------------------------------------------------------------

def test_extract_makes_one_valid_character_per_run_with_the_points_bit_for_bit(crowd, inside):
    before = crowd.copy()
    part, source = extract(crowd, inside)
    validate(part)
    assert source.dtype == np.int64 and np.array_equal(source, inside)
    assert part.points.tobytes() == crowd.points[source].tobytes()
    assert part.times.tobytes() == crowd.times[source].tobytes()
    # Each character is one run: consecutive frames of one walker.
    owner = crowd.point_character()[source]
    for c in range(part.n_characters):
        rows = source[part.frames(c)]
        assert np.all(np.diff(rows) == 1) and len(np.unique(owner[part.frames(c)])) == 1
        assert part.names[c] == crowd.names[owner[part.offsets[c]]]
    starts = np.r_[True, (np.diff(source) != 1) | (np.diff(owner) != 0)]
    assert part.n_characters == starts.sum() == 80
    assert (np.diff(part.offsets) == 1).sum() == 2          # single frames are characters too
    # A walker that enters twice: its first run keeps the id, its second gets a fresh one.
    first_owner = owner[part.offsets[:-1]]
    twice = [c for c in np.unique(first_owner) if (first_owner == c).sum() == 2]
    assert len(twice) == 2
    for c in twice:
        runs = np.flatnonzero(first_owner == c)
        assert part.ids[runs[0]] == crowd.ids[c] and part.ids[runs[1]] > crowd.ids.max()
    assert np.array_equal(part.track_rows, np.arange(part.n_characters))
    assert part.cages == [] and len(part.obstacles) == 0 and part.metadata == {}
    assert part.clips == [] and (part.clip_index == -1).all()
    assert records_equal(crowd, before)
    assert_nothing_shared(part, crowd)


@pytest.mark.parametrize("kind", ["spatial", "temporal"])
def test_extract_keeps_exactly_the_interactions_with_both_ends_inside(crowd, inside, kind):
    part, source = extract(crowd, inside)
    old, new = getattr(crowd, kind), getattr(part, kind)
    old_a, old_b = end_rows(crowd, old)
    both = np.isin(old_a, inside) & np.isin(old_b, inside)
    assert both.sum() > 100 and (np.isin(old_a, inside) != np.isin(old_b, inside)).sum() > 100
    new_a, new_b = end_rows(part, new)
    # Each kept interaction joins the same two points as before, with its values as recorded.
    kept = np.c_[source[new_a], source[new_b], values_of(new)]
    expected = np.c_[old_a[both], old_b[both], values_of(old)[both]]
    assert kept.tobytes() == expected.tobytes()
    assert (part.points[new_a] == crowd.points[old_a[both]]).all()
    assert (new.i < np.diff(part.offsets)[new.a]).all()


def test_extract_shifts_the_clip_phase_so_the_first_frame_plays_the_same_clip_time(walking, inside):
    speeds = np.array([LoopedClip.build(clip).speed for clip in walking.clips])
    part, source = extract(walking, inside, clip_speeds=speeds)
    validate(part)
    # Only the clip of the walkers in the block comes along.
    assert len(part.clips) == 1 and records_equal(part.clips[0], walking.clips[1])
    owner = walking.point_character()[source[part.offsets[:-1]]]
    assert np.array_equal(part.clip_index, np.where(walking.clip_index[owner] == 1, 0, -1))
    with_clip = np.flatnonzero(part.clip_index == 0)
    later = source[part.offsets[with_clip]] > walking.offsets[owner[with_clip]]
    assert later.sum() > 10                                # most start inside their path
    first = part.offsets[with_clip]
    now = evaluate(part, with_clip, part.times[first], ik=False).clip_time
    there = evaluate(walking, owner[with_clip], walking.times[source[first]], ik=False).clip_time
    period = LoopedClip.build(part.clips[0]).period
    assert np.abs((now - there + period / 2) % period - period / 2).max() < 1e-9   # looped
    # Unwrapped too: the arc length walked up to the run, over the loop's speed.
    walked = [np.hypot(*np.diff(walking.points[walking.offsets[c]:s + 1], axis=0).T).sum()
              for c, s in zip(owner[with_clip], source[first])]
    np.testing.assert_allclose(part.clip_phase[with_clip],
                               walking.clip_phase[owner[with_clip]] + np.array(walked) / speeds[1],
                               rtol=0, atol=1e-9)
    no_clip = part.clip_index < 0
    assert np.array_equal(part.clip_phase[no_clip], walking.clip_phase[owner[no_clip]])


def test_extract_asks_for_the_clip_speeds_it_needs_and_refuses_unsorted_rows(walking, inside):
    with pytest.raises(SceneError, match="clip_speeds: needed .* character"):
        extract(walking, inside)
    with pytest.raises(SceneError, match="clip_speeds: expected one"):
        extract(walking, inside, clip_speeds=np.ones(1))
    with pytest.raises(SceneError, match="point_indices: must be ascending"):
        extract(walking, inside[::-1])
    with pytest.raises(SceneError, match="point_indices: expected a"):
        extract(walking, inside.astype(np.float64))
    empty, source = extract(walking, np.zeros(0, dtype=np.int64))
    assert validate(empty).n_characters == 0 and len(source) == 0


# -- without_characters and remap_cage ------------------------------------------------

def test_without_characters_drops_them_their_interactions_and_keeps_exact_cages(caged, tmp_path):
    before = caged.copy()
    owner = caged.point_character()
    block, early, lone = caged.cages
    # Some walkers of each of the first two cages, all of the third's, and some in none.
    gone = np.unique(np.r_[owner[block.point_indices][::97], owner[early.point_indices][::50],
                           owner[lone.point_indices[0]], 3, 147])
    rest, old_to_new = without_characters(caged, gone[::-1])
    validate(rest)
    keep = ~np.isin(np.arange(caged.n_characters), gone)
    kept = old_to_new >= 0
    assert np.array_equal(kept, keep[owner])
    assert np.array_equal(old_to_new[kept], np.arange(rest.n_points))
    assert rest.points.tobytes() == caged.points[kept].tobytes()
    assert rest.names == [n for n, k in zip(caged.names, keep) if k]
    assert np.array_equal(rest.ids, caged.ids[keep])
    # The same top-to-bottom order of the tracks that are left.
    assert np.array_equal(np.argsort(rest.track_rows), np.argsort(caged.track_rows[keep]))
    for kind in ("spatial", "temporal"):
        old, new = getattr(caged, kind), getattr(rest, kind)
        old_a, old_b = end_rows(caged, old)
        both = kept[old_a] & kept[old_b]
        assert 0 < both.sum() < len(old)
        new_a, new_b = end_rows(rest, new)
        assert np.array_equal(np.c_[new_a, new_b],
                              np.c_[old_to_new[old_a], old_to_new[old_b]][both])
        assert values_of(new).tobytes() == values_of(old)[both].tobytes()
    assert [c.id for c in rest.cages] == ["block", "early"]
    for old, new in zip(caged.cages, rest.cages):
        survives = kept[old.point_indices]
        assert 0 < survives.sum() < len(survives)
        assert np.array_equal(new.point_indices, old_to_new[old.point_indices[survives]])
        assert new.mvc.tobytes() == old.mvc[survives].tobytes()
        assert new.rest.tobytes() == old.rest[survives].tobytes()
        # Exact: the kept runs' depths give the kept weights, as a file load derives them.
        again = run_padding(new.rest, rest.offsets, new.point_indices, new.padding_depths)
        assert again.tobytes() == new.padding.tobytes()
        np.testing.assert_allclose(new.padding, old.padding[survives], rtol=0, atol=1e-12)
        assert new.boundary.tobytes() == old.boundary.tobytes()
    assert np.array_equal(rest.cages[1].rows, early.rows[keep])
    # The file leaves mvc and padding out and derives them again: the same cages come back.
    save_scene(rest, tmp_path / "rest.crowd")
    assert records_equal(load_scene(tmp_path / "rest.crowd").cages, rest.cages)
    assert records_equal(caged, before)
    assert_nothing_shared(rest, caged)


def test_remap_cage_keeps_a_whole_cage_and_flags_one_whose_walker_lost_frames(caged):
    block = caged.cages[0]
    owner = caged.point_character()
    untouched = np.setdiff1d(np.arange(caged.n_characters), owner[block.point_indices])[0]
    _, old_to_new = without_characters(caged, [untouched])
    same, exact = remap_cage(block, old_to_new, caged.offsets)
    assert exact and records_equal(
        same, dataclasses.replace(block, point_indices=old_to_new[block.point_indices]))
    assert_nothing_shared(same, block)
    # A walker of the cage loses its first frame, outside the cage: its padding is stale.
    c = next(c for c in owner[block.point_indices] if caged.offsets[c] not in block.point_indices)
    kept = np.ones(caged.n_points, dtype=bool)
    kept[caged.offsets[c]] = False
    shifted = np.where(kept, np.cumsum(kept) - 1, -1)
    stale, exact = remap_cage(block, shifted, caged.offsets)
    assert not exact and len(stale.padding_depths) == 0
    assert np.array_equal(stale.point_indices,
                          block.point_indices - (block.point_indices > caged.offsets[c]))
    outside = np.ones(caged.n_points, dtype=bool)
    outside[block.point_indices] = False
    emptied = np.where(outside, np.cumsum(outside) - 1, -1)
    assert remap_cage(block, emptied, caged.offsets) == (None, True)
    with pytest.raises(SceneError, match="old_to_new: must number"):
        remap_cage(block, old_to_new[::-1].copy(), caged.offsets)


def test_without_characters_refuses_indices_outside_the_scene(crowd):
    with pytest.raises(SceneError, match="characters: must be indices of the 148 characters"):
        without_characters(crowd, [148])


# -- append_scene ------------------------------------------------------------------------

def test_unique_name_counts_copies():
    assert unique_name("x", {"y"}) == "x"
    assert unique_name("x", {"x"}) == "x copy"
    assert unique_name("x", {"x", "x copy"}) == "x copy 2"
    assert unique_name("x copy", {"x", "x copy", "x copy 2"}) == "x copy 3"


def test_append_scene_puts_the_part_after_with_fresh_ids_names_and_its_interactions(caged, inside):
    before = caged.copy()
    part, _ = extract(caged, inside)
    joined, rows = append_scene(caged, part)
    validate(joined)
    n = caged.n_characters
    assert rows == slice(caged.n_points, joined.n_points)
    assert joined.points[rows].tobytes() == part.points.tobytes()
    assert joined.points[:rows.start].tobytes() == caged.points.tobytes()
    assert (joined.ids[n:] > caged.ids.max()).all()
    assert len(np.unique(joined.ids)) == joined.n_characters
    assert joined.names[:n] == caged.names
    twice = next(name for name in part.names if part.names.count(name) == 2)
    assert [m for m in joined.names[n:] if m.startswith(twice)] == [f"{twice} copy",
                                                                   f"{twice} copy 2"]
    again, _ = append_scene(joined, part)
    assert [m for m in again.names[joined.n_characters:] if m.startswith(twice)] == [
        f"{twice} copy 3", f"{twice} copy 4"]
    for kind in ("spatial", "temporal"):
        old, new, mine = getattr(part, kind), getattr(joined, kind), getattr(caged, kind)
        k = len(mine)
        assert records_equal(type(new)(**{f: getattr(new, f)[:k] for f in type(new).ARRAYS}), mine)
        assert np.array_equal(new.a[k:], old.a + n) and np.array_equal(new.i[k:], old.i)
        joined_a, joined_b = end_rows(joined, new)
        part_a, part_b = end_rows(part, old)
        assert (joined.points[joined_a[k:]] == part.points[part_a]).all()
        assert (joined.points[joined_b[k:]] == part.points[part_b]).all()
    assert np.array_equal(joined.track_rows, np.r_[caged.track_rows, n + part.track_rows])
    assert [c.id for c in joined.cages] == [c.id for c in caged.cages]
    assert np.array_equal(joined.cages[1].rows, np.r_[caged.cages[1].rows, n + part.track_rows])
    assert records_equal(joined.cages[0], caged.cages[0])
    assert records_equal(joined.metadata, caged.metadata)
    assert records_equal(caged, before)
    # Cages are values, never changed once built: the joined scene shares them.
    assert joined.cages[0] is caged.cages[0]
    assert_nothing_shared(dataclasses.replace(joined, cages=[]),
                          dataclasses.replace(caged, cages=[]), part)


def test_append_scene_shifts_clips_and_appends_obstacles(walking, inside):
    speeds = np.array([LoopedClip.build(clip).speed for clip in walking.clips])
    part, _ = extract(walking, inside, clip_speeds=speeds)
    joined, _ = append_scene(walking, part)
    validate(joined)
    n = walking.n_characters
    # The part's clip is one of the scene's: pasting it back keeps one copy.
    same = next(k for k, clip in enumerate(walking.clips) if records_equal(clip, part.clips[0]))
    assert len(joined.clips) == len(walking.clips) == 2
    assert np.array_equal(joined.clip_index[n:], np.where(part.clip_index >= 0, same, -1))
    assert np.array_equal(joined.clip_phase[n:], part.clip_phase)
    crossing = load_scene(SAMPLE_SCENES / "crossing.crowd")
    shuffled = crossing.copy()
    shuffled.track_rows = np.random.default_rng(3).permutation(crossing.n_characters)
    both, _ = append_scene(crossing, shuffled)
    validate(both)
    assert np.array_equal(both.track_rows[crossing.n_characters:],
                          crossing.n_characters + shuffled.track_rows)
    assert len(both.obstacles) == 2 * len(crossing.obstacles)
    for o in range(len(crossing.obstacles)):
        assert np.array_equal(both.obstacles.polygon(o + len(crossing.obstacles)),
                              crossing.obstacles.polygon(o))


# -- placed ------------------------------------------------------------------------------

def test_placed_moves_everything_rigidly_and_keeps_the_interactions(crowd):
    before = crowd.copy()
    moved = placed(crowd, translate=(3.5, -2.0), rotate=37.0, about=(1.0, 10.0), time_offset=12.5)
    validate(moved)
    sample = np.random.default_rng(1).choice(crowd.n_points, 400, replace=False)
    np.testing.assert_allclose(pdist(moved.points[sample]), pdist(crowd.points[sample]),
                               rtol=0, atol=1e-9)
    c, s = np.cos(np.deg2rad(37.0)), np.sin(np.deg2rad(37.0))
    np.testing.assert_allclose(np.diff(moved.points, axis=0),
                               np.diff(crowd.points, axis=0) @ [[c, s], [-s, c]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(moved.times - crowd.times, 12.5, rtol=0, atol=1e-9)
    # Interactions measured again in the moved scene give the recorded values back.
    s = crowd.spatial
    rows_a, rows_b = end_rows(crowd, s)
    t = tangents(crowd.points, crowd.offsets)
    ok = t[rows_a].any(axis=1) & t[rows_b].any(axis=1)
    measured = [np.hstack(interaction_coordinates(scene.points, scene.offsets, s.a[ok], s.i[ok],
                                                  s.b[ok], s.j[ok])) for scene in (crowd, moved)]
    np.testing.assert_allclose(measured[1], measured[0], rtol=0, atol=1e-9)
    ta, tb = end_rows(moved, moved.temporal)
    np.testing.assert_allclose(moved.times[ta] - moved.times[tb],
                               crowd.times[ta] - crowd.times[tb], rtol=0, atol=1e-9)
    assert records_equal(moved.spatial, crowd.spatial)
    assert records_equal(moved.temporal, crowd.temporal)
    assert records_equal(crowd, before)
    assert_nothing_shared(moved, crowd)
    same = placed(crowd)
    assert same.points.tobytes() == crowd.points.tobytes()
    shifted = placed(crowd, translate=(2.0, 1.0)).points
    assert shifted.tobytes() == (crowd.points + [2.0, 1.0]).tobytes()


def test_placed_moves_obstacles_with_the_walkers_and_drops_cages(caged):
    crossing = load_scene(SAMPLE_SCENES / "crossing.crowd")
    moved = placed(crossing, translate=(-4.0, 7.0), rotate=-120.0, about=(2.0, 2.0))
    validate(moved)
    for o in range(len(crossing.obstacles)):
        np.testing.assert_allclose(pdist(moved.obstacles.polygon(o)),
                                   pdist(crossing.obstacles.polygon(o)), rtol=0, atol=1e-9)
    near = np.linalg.norm(crossing.points[:50, None] - crossing.obstacles.points[None], axis=2)
    np.testing.assert_allclose(
        np.linalg.norm(moved.points[:50, None] - moved.obstacles.points[None], axis=2), near,
        rtol=0, atol=1e-9)
    assert placed(caged, rotate=10.0).cages == []
    with pytest.raises(SceneError, match="translate: expected two finite"):
        placed(crossing, translate=(np.nan, 0.0))
    with pytest.raises(SceneError, match="placed points"):
        placed(crossing, translate=(2e6, 0.0))
