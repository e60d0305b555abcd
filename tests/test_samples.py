"""Sample scenes: sizes, determinism, the shipped files, and what each sample shows."""

import functools
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from crowdcage_app.edit.quality import min_distance
from crowdcage_app.scene import samples
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.model import Scene, records_equal
from crowdcage_app.scene.paths import rotate90, tangents
from crowdcage_app.scene.samples import SAMPLES, TABLE2
from crowdcage_app.scene.validate import validate
from crowdcage_app.solve.collision_detect import Tracks, detect_collisions

from conftest import REPO, SAMPLE_SCENES, SHARED_DATA

SYNTHETIC = ("march", "crossing", "racing_track", "hopping")


@functools.cache
def built(name: str) -> Scene:
    """One generation per test run of a sample (or ``"table2_<row>"``); do not modify."""
    if name.startswith("table2_"):
        return samples.table2(name.removeprefix("table2_"))
    return samples.sample_generators(SHARED_DATA)[name]()


def close_pairs(scene: Scene, radius: float) -> np.ndarray:
    """Point pairs ``(k, 2)`` of different characters closer than ``radius`` at one time.

    All samples put their frames on one clock of ``1 / fps`` s, so a third coordinate of
    ``frame * 1000`` keeps points of different frames apart in one k-d tree.
    """
    frame = np.round(scene.times * scene.fps[0])
    pairs = cKDTree(np.column_stack([scene.points, frame * 1000.0])).query_pairs(
        radius, output_type="ndarray")
    owner = scene.point_character()
    return pairs[owner[pairs[:, 0]] != owner[pairs[:, 1]]]


# -- every sample ---------------------------------------------------------------------
@pytest.mark.parametrize("name", SAMPLES)
def test_sample_is_valid_with_readable_names_and_metadata(name):
    scene = built(name)
    validate(scene)
    assert len(np.unique(scene.ids)) == scene.n_characters
    assert all(n.startswith("ped ") and len(n) <= 12 for n in scene.names)
    assert (scene.fps > 0).all()
    assert scene.metadata["sample"] == name and scene.metadata["description"]
    if name != "zara":
        assert scene.metadata["seed"] == 0
        assert np.array_equal(scene.ids, np.arange(scene.n_characters))


@pytest.mark.parametrize("name", SYNTHETIC)
def test_generators_are_deterministic_and_seeded(name):
    make = getattr(samples, name)
    assert records_equal(make(), built(name))
    assert not np.array_equal(make(seed=1).points, built(name).points)


@pytest.mark.parametrize("name", SAMPLES)
def test_shipped_file_equals_a_fresh_generation(name):
    """If this fails, rerun ``python -m crowdcage_app.scene.samples`` and commit the files."""
    path = SAMPLE_SCENES / f"{name}.crowd"
    assert path.is_file(), f"{path} is missing"
    assert records_equal(load_scene(path), built(name))
    assert path.stat().st_size < 4e6


def test_script_writes_every_sample_byte_for_byte_the_same_twice(tmp_path, capsys):
    for out in ("one", "two"):       # the town has its own tests below
        assert samples.main([str(tmp_path / out), "--data", str(SHARED_DATA), "--no-town"]) == 0
    printed = capsys.readouterr().out
    for name in SAMPLES:
        assert f"{name}.crowd" in printed
        assert (tmp_path / "one" / f"{name}.crowd").read_bytes() == \
            (tmp_path / "two" / f"{name}.crowd").read_bytes()
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == \
        sorted(f"{name}.crowd" for name in SAMPLES)


@pytest.mark.parametrize("name", ["march", "hopping", "zara"])
def test_interactions_hold_as_generated(name):
    """Eq. 1 both ways and eq. 2 hold to 1e-9 (hopping is the dense case)."""
    scene = built(name)
    sp, tm = scene.spatial, scene.temporal
    assert len(sp) > 0 and len(tm) > 0
    t = tangents(scene.points, scene.offsets)
    pa, pb = scene.offsets[sp.a] + sp.i, scene.offsets[sp.b] + sp.j
    assert (np.linalg.norm(t[pa], axis=1) > 0).all() and (np.linalg.norm(t[pb], axis=1) > 0).all()
    assert np.abs(scene.points[pa] - (scene.points[pb] + sp.c[:, :1] * t[pb]
                                      + sp.c[:, 1:] * rotate90(t[pb]))).max() < 1e-9
    assert np.abs(scene.points[pb] - (scene.points[pa] + sp.d[:, :1] * t[pa]
                                      + sp.d[:, 1:] * rotate90(t[pa]))).max() < 1e-9
    ta, tb = scene.offsets[tm.a] + tm.i, scene.offsets[tm.b] + tm.j
    assert np.abs(scene.times[ta] - (scene.times[tb] + tm.g)).max() < 1e-9


# -- march ----------------------------------------------------------------------------
def test_march_is_a_block_of_about_200_walking_straight():
    scene = built("march")
    assert scene.n_characters == 200
    assert 15.0 <= scene.duration() <= 25.0
    start, end = scene.points[scene.offsets[:-1]], scene.points[scene.offsets[1:] - 1]
    travel = end - start
    assert (travel[:, 0] > 20.0).all() and (np.abs(travel[:, 1]) < 0.2).all()
    # Lateral deviation from each character's start-to-end chord stays within a sway.
    owner = scene.point_character()
    chord = travel[owner] / np.linalg.norm(travel[owner], axis=1, keepdims=True)
    lateral = np.abs(np.einsum("ij,ij->i", scene.points - start[owner], rotate90(chord)))
    assert lateral.max() < 0.2
    xmin, ymin, xmax, ymax = scene.extent()
    assert 4.5 < ymax - ymin < 7.0 and xmax - xmin > 60.0
    speed = np.linalg.norm(travel, axis=1) / (scene.times[scene.offsets[1:] - 1]
                                              - scene.times[scene.offsets[:-1]])
    assert (np.abs(speed - 1.3) < 0.1).all()


def test_march_neighbours_keep_a_plausible_distance():
    scene = built("march")
    assert len(close_pairs(scene, 0.5)) == 0
    first = scene.points[scene.offsets[:-1]]
    nearest = cKDTree(first).query(first, k=2)[0][:, 1]
    assert 1.0 <= np.median(nearest) <= 1.5


# -- crossing -------------------------------------------------------------------------
def test_crossing_has_25_from_each_direction_and_all_cross_the_centre():
    scene = built("crossing")
    assert scene.n_characters == 100
    start, end = scene.points[scene.offsets[:-1]], scene.points[scene.offsets[1:] - 1]
    axis = np.argmax(np.abs(start), axis=1)            # 0: from east/west, 1: north/south
    side = np.sign(start[np.arange(100), axis])
    counts = {(int(a), int(s)): int(n) for (a, s), n in
              zip(*np.unique(np.stack([axis, side], 1), axis=0, return_counts=True))}
    assert counts == {(0, -1): 25, (0, 1): 25, (1, -1): 25, (1, 1): 25}
    # Each walker ends on the far side and passes through the central 6 m square.
    assert (np.sign(end[np.arange(100), axis]) == -side).all()
    assert (np.abs(start[np.arange(100), axis]) > 8).all()
    assert (np.abs(end[np.arange(100), axis]) > 8).all()
    chebyshev = np.abs(scene.points).max(axis=1)
    assert (np.minimum.reduceat(chebyshev, scene.offsets[:-1]) < 3.0).all()
    assert sorted(sum(scene.metadata["directions"].values(), [])) == list(range(100))


def test_crossing_walkers_collide_in_the_middle_and_stay_out_of_the_walls():
    scene = built("crossing")
    pairs = close_pairs(scene, 0.4)
    owner = scene.point_character()
    assert ((owner[pairs[:, 0]] // 25) != (owner[pairs[:, 1]] // 25)).sum() > 10
    starts = scene.times[scene.offsets[:-1]]
    assert starts.max() - starts.min() > 1.0                  # staggered
    assert len(scene.obstacles) == 4
    walls = shapely.polygons([scene.obstacles.polygon(o) for o in range(4)])
    assert all(wall.is_valid for wall in walls)
    x, y = scene.points.T
    assert not any(shapely.contains_xy(wall, x, y).any() for wall in walls)


# -- racing track ---------------------------------------------------------------------
def test_racing_track_has_60_runners_for_70_seconds_beside_obstacles():
    scene = built("racing_track")
    assert scene.n_characters == 60
    assert abs(scene.duration() - 70.0) < 1.0
    steps = np.linalg.norm(np.diff(scene.points, axis=0), axis=1) * scene.fps[0]
    steps = np.delete(steps, scene.offsets[1:-1] - 1)          # not between two runners
    assert 3.5 < steps.min() and steps.max() < 6.5
    start = scene.points[scene.offsets[:-1]]
    assert len(np.unique(np.round(start[:, 1]))) >= 3          # several abreast
    assert len(close_pairs(scene, 0.5)) == 0
    assert 3 <= len(scene.obstacles) <= 12
    polygons = [shapely.Polygon(scene.obstacles.polygon(o)) for o in range(len(scene.obstacles))]
    assert all(p.is_valid and p.exterior.is_ccw for p in polygons)
    x, y = scene.points.T
    assert not any(shapely.contains_xy(p, x, y).any() for p in polygons)
    assert all(shapely.distance(p, shapely.LineString([(0, 0), (400, 0)])) < 10 for p in polygons)


# -- hopping --------------------------------------------------------------------------
def test_hopping_is_dense_with_many_bumps_and_no_overlaps():
    scene = built("hopping")
    assert scene.n_characters == 74
    assert abs(scene.duration() - 30.0) < 1.0
    xmin, ymin, xmax, ymax = scene.extent()
    assert max(xmax - xmin, ymax - ymin) <= 13.0
    sp = scene.spatial
    assert len(sp) > 300 and len(scene.temporal) == len(sp)
    assert np.array_equal(scene.temporal.a, sp.a) and np.array_equal(scene.temporal.j, sp.j)
    pa, pb = scene.offsets[sp.a] + sp.i, scene.offsets[sp.b] + sp.j
    assert (np.linalg.norm(scene.points[pa] - scene.points[pb], axis=1) < 0.8).all()
    teams = scene.metadata["teams"]
    one = np.isin(sp.a, teams["team 1"]) != np.isin(sp.b, teams["team 1"])
    assert one.sum() > 10                                     # the teams do meet
    assert np.bincount(np.r_[sp.a, sp.b], minlength=74).min() > 0
    assert len(close_pairs(scene, 0.35)) == 0                 # bumps, not overlaps
    # The teams start in opposite corners.
    start = scene.points[scene.offsets[:-1]]
    assert (start[teams["team 1"]] < 0).all() and (start[teams["team 2"]] > 0).all()


# -- Table 2 --------------------------------------------------------------------------
# Row f (23 M points) is built by the benchmark only: unit tests keep small scenes.
@pytest.mark.parametrize("row", [row for row in TABLE2 if row != "f"])
def test_table2_rows_have_the_exact_sizes(row):
    scene = built(f"table2_{row}")
    spec = TABLE2[row]
    assert scene.n_characters == spec["characters"] and scene.n_points == spec["points"]
    sizes = np.diff(scene.offsets)
    assert sizes.max() - sizes.min() <= 1
    assert scene.metadata["cage_vertices"] == spec["cage_vertices"]
    travel = scene.points[scene.offsets[1:] - 1] - scene.points[scene.offsets[:-1]]
    assert (travel[:, 0] > 5.0).all() and (np.abs(travel[:, 1]) < 0.2).all()


def test_table2_constants_match_the_paper():
    assert [TABLE2[r]["cage_vertices"] for r in "abcde"] == [15, 15, 30, 40, 40]
    assert TABLE2["e"]["characters"] == 10 * TABLE2["d"]["characters"]
    assert TABLE2["e"]["points"] == 10 * TABLE2["d"]["points"]


@pytest.mark.parametrize("row", "abcd")
def test_table2_rows_are_deterministic(row):
    assert records_equal(samples.table2(row), built(f"table2_{row}"))


def test_table2_refuses_an_unknown_row():
    with pytest.raises(ValueError, match="not 'g'"):
        samples.table2("g")


# -- zara -----------------------------------------------------------------------------
def test_zara_is_the_real_data_with_groups_and_credit(trajectories):
    scene = built("zara")
    assert scene.n_characters == 148 and scene.n_points == 5024
    assert "Lerner" in scene.metadata["credit"] and "credit" in scene.metadata["credit"]
    assert len(scene.spatial) > 100 and len(scene.temporal) == len(scene.spatial)
    assert (scene.temporal.g == 0).all()                     # group members walk in step
    assert scene.names[0] == "ped 0001"


# -- town -----------------------------------------------------------------------------
TOWN_SCRIPT = REPO / "resources" / "town.json"


@functools.cache
def shipped_town() -> Scene:
    """``sample_scenes/town.crowd`` as shipped (loading validates it); do not modify."""
    return load_scene(SAMPLE_SCENES / "town.crowd")


def test_town_is_made_from_the_script_as_it_is_now():
    """If this fails, rerun ``python -m crowdcage_app.scene.samples`` and commit town.crowd."""
    from crowdcage_app.edit.town import script_sha256

    path = SAMPLE_SCENES / "town.crowd"
    assert path.is_file() and path.stat().st_size < 20e6
    scene = shipped_town()
    assert scene.metadata["sample"] == "town" and scene.metadata["script"] == "town.json"
    assert scene.metadata["script_sha256"] == script_sha256(TOWN_SCRIPT)
    assert "Lerner" in scene.metadata["credit"]               # zara01 walks in it


def test_town_script_assembles_group_clips_and_ends_with_collision_avoidance():
    ops = json.loads(TOWN_SCRIPT.read_text())["ops"]
    names = [op["op"] for op in ops]
    for needed in ("insert", "duplicate", "transform", "retime", "stitch", "add_obstacle",
                   "lasso", "drag", "release"):
        assert needed in names, needed
    assert names.count("drag") >= 2 and names.count("drag") == names.count("release")
    assert {Path(op["file"]).name for op in ops if op["op"] == "insert"} == {
        "march.crowd", "crossing.crowd", "hopping.crowd", "zara.crowd"}
    assert names[-1] == "avoid_collisions" and ops[-1]["radius"] >= 0.4


def test_town_has_900_characters_apart_and_out_of_the_buildings():
    scene = shipped_town()
    validate(scene)
    assert scene.n_characters >= 900 and len(scene.cages) == 0
    assert 4 <= len(scene.obstacles) <= 8
    # Nobody closer than 0.4 m: exactly at every frame (the solver's definition), and
    # between frames sampled every 0.2 s (zara's frames are 0.4 s apart).
    tracks = Tracks.build(scene.points, scene.times, scene.offsets)
    assert len(detect_collisions(tracks, 0.4)) == 0
    assert min_distance(scene, step=0.2) >= 0.4
    buildings = shapely.polygons([scene.obstacles.polygon(o) for o in range(len(scene.obstacles))])
    assert all(b.is_valid for b in buildings)
    x, y = scene.points.T
    assert not any(shapely.contains_xy(b, x, y).any() for b in buildings)
    # The crowd fills the town: the streets and the plaza between the buildings.
    xmin, ymin, xmax, ymax = scene.extent()
    assert xmax - xmin > 120 and ymax - ymin > 120


def test_town_reads_the_script_files_relative_to_the_script(tmp_path):
    from crowdcage_app.edit.town import resolved

    ops = [{"op": "insert", "file": "../sample_scenes/march.crowd", "id": "a"},
           {"op": "insert", "file": str(tmp_path / "b.crowd")},
           {"op": "import_obstacles", "file": "walls.wkt"},
           {"op": "lasso", "polygon": [[0, 0], [1, 0], [1, 1]], "id": "walls.wkt"}]
    out = resolved(ops, tmp_path / "resources")
    assert out[0]["file"] == str(tmp_path / "resources" / "../sample_scenes/march.crowd")
    assert out[1]["file"] == str(tmp_path / "b.crowd")
    assert out[2]["file"] == str(tmp_path / "resources" / "walls.wkt")
    assert out[3] == ops[3] and ops[0]["file"] == "../sample_scenes/march.crowd"
