"""``crowdcage simulate``: JuPedSim walks a scenario, the run becomes a scene.

Checked against JuPedSim's own output (the sqlite file its writer made during the run)
and against what a simulated crowd must do: stay in its walkable area, keep walkers
apart, pass its waypoints and reach its exits.
"""

import json
import shutil
import sqlite3

import numpy as np
import pytest
import shapely

from crowdcage_app.cli import main
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.simulate import run as sim_run
from crowdcage_app.simulate.run import SimulationCancelled, simulate
from crowdcage_app.simulate.scenario import (MODELS, WAYPOINT_DISTANCE, ScenarioError,
                                             load_scenario, parse_scenario)

WALKABLE = [[0, 0], [20, 0], [20, 6], [0, 6]]
EAST_EXIT = [[19, 0], [20, 0], [20, 6], [19, 6]]
WEST_EXIT = [[0, 0], [1, 0], [1, 6], [0, 6]]


def corridor(**changes):
    """Two groups walking a 20 x 6 m corridor past a pillar, one east, one west later."""
    scenario = {
        "walkable": WALKABLE,
        "obstacles": [[[9, 2], [11, 2], [11, 4], [9, 4]]],
        "groups": [
            {"count": 15, "area": [[1, 1], [5, 1], [5, 5], [1, 5]], "exit": EAST_EXIT},
            {"count": 10, "area": [[15, 1], [18, 1], [18, 5], [15, 5]], "exit": WEST_EXIT,
             "waypoints": [[10, 5]], "speed": 1.0, "radius": 0.25, "start": 2.0},
        ],
        "model": "collision_free_speed", "fps": 10, "seconds": 40, "seed": 1}
    scenario.update(changes)
    return scenario


def write(tmp_path, scenario, name="scenario.json"):
    path = tmp_path / name
    path.write_text(json.dumps(scenario) if not isinstance(scenario, str) else scenario)
    return path


@pytest.fixture(scope="module")
def corridor_run(tmp_path_factory):
    """The corridor simulated through the command, with the sqlite JuPedSim wrote."""
    folder = tmp_path_factory.mktemp("corridor")
    kept = folder / "run.sqlite"
    read = sim_run.read_jupedsim

    def keep_then_read(path):
        shutil.copy(path, kept)
        return read(path)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sim_run, "read_jupedsim", keep_then_read)
        out = folder / "corridor.crowd"
        assert main(["simulate", str(write(folder, corridor())), "-o", str(out), "-q"]) == 0
    return load_scene(out), kept


def test_the_scene_is_jupedsims_run_row_for_row(corridor_run):
    scene, sqlite_file = corridor_run
    with sqlite3.connect(sqlite_file) as con:
        rows = np.array(con.execute(
            "select id, frame, pos_x, pos_y from trajectory_data order by id, frame").fetchall())
        fps = float(dict(con.execute("select key, value from metadata"))["fps"])
    assert fps == 10.0
    np.testing.assert_array_equal(scene.points, rows[:, 2:])
    np.testing.assert_allclose(scene.times, rows[:, 1] / fps, rtol=0, atol=1e-12)
    agents = np.unique(rows[:, 0])
    assert scene.n_characters == len(agents) == 25
    # Ids in the order the walkers entered, named by group and place.
    np.testing.assert_array_equal(scene.ids, np.arange(25))
    assert scene.names[0] == "g0.0" and scene.names[15] == "g1.0" and scene.names[-1] == "g1.9"


def test_walkers_stay_inside_keep_apart_and_start_on_time(corridor_run):
    scene, _ = corridor_run
    free = shapely.Polygon(WALKABLE).difference(shapely.box(9, 2, 11, 4))
    assert shapely.distance(free, shapely.points(scene.points)).max() < 1e-9
    frames = np.round(scene.times * 10).astype(int)
    closest = np.inf
    for f in np.unique(frames):
        here = scene.points[frames == f]
        if len(here) > 1:
            d = np.hypot(*(here[:, None] - here[None]).transpose(2, 0, 1))
            closest = min(closest, d[np.triu_indices(len(here), 1)].min())
    assert closest > 0.3        # radii 0.2 and 0.25: the model keeps bodies from overlapping
    starts = scene.times[scene.offsets[:-1]]
    assert np.all(starts[:15] == 0) and np.all(starts[15:] >= 2.0)


def test_walkers_pass_their_waypoint_and_reach_their_exit(corridor_run):
    scene, _ = corridor_run
    ends = scene.points[scene.offsets[1:] - 1]
    # An agent leaves once inside its exit: its last frame is a step before at most.
    step = 1.34 * 0.1 + 0.05
    assert shapely.distance(shapely.box(19, 0, 20, 6), shapely.points(ends[:15])).max() < step
    assert shapely.distance(shapely.box(0, 0, 1, 6), shapely.points(ends[15:])).max() < step
    for c in range(15, 25):
        path = scene.points[scene.offsets[c]:scene.offsets[c + 1]]
        assert np.hypot(*(path - [10, 5]).T).min() <= WAYPOINT_DISTANCE + 0.05


def test_the_scene_keeps_the_scenario_obstacles_and_walls(corridor_run):
    scene, _ = corridor_run
    assert scene.metadata["scenario"] == corridor()
    assert scene.metadata["simulator"].startswith("jupedsim 1.")
    assert len(scene.obstacles) == 1 + 4        # the pillar, and a wall along each edge


def test_the_same_seed_gives_the_same_file_and_another_seed_another(tmp_path):
    scenario = write(tmp_path, corridor(seconds=5))
    outs = [tmp_path / f"{k}.crowd" for k in range(2)]
    for out in outs:
        assert main(["simulate", str(scenario), "-o", str(out), "-q"]) == 0
    assert outs[0].read_bytes() == outs[1].read_bytes()
    other, _ = simulate(parse_scenario(corridor(seconds=5, seed=2)))
    assert not np.array_equal(other.points[:5], load_scene(outs[0]).points[:5])


@pytest.mark.parametrize("model", MODELS)
def test_every_model_walks_its_walkers_out(model):
    # No pillar: the generalised centrifugal force model can push a walker into one.
    scenario = corridor(model=model, obstacles=[], seconds=30,
                        groups=[corridor()["groups"][0] | {"count": 8}])
    scene, notes = simulate(parse_scenario(scenario))
    assert scene.n_characters == 8 and notes == []
    assert scene.points[scene.offsets[1:] - 1, 0].min() > 18.5


def test_progress_and_cancel():
    seen = []
    scene, _ = simulate(parse_scenario(corridor(seconds=3)), progress=lambda a, b: seen.append(a))
    assert seen == [0, 1, 2, 3][:len(seen)] and len(seen) >= 3
    with pytest.raises(SimulationCancelled):
        simulate(parse_scenario(corridor()), cancelled=lambda: True)


def test_walkers_still_walking_when_time_is_up_are_noted():
    _, notes = simulate(parse_scenario(corridor(seconds=2)))
    assert notes == ["25 walkers had not reached their exit at 2 s"]


def _group(**changes):
    return corridor()["groups"][0] | changes


BAD = {
    "area outside": (corridor(groups=[_group(area=[[-3, 1], [2, 1], [2, 5], [-3, 5]])]),
                     "groups[0].area lies 12 m^2 outside the walkable area"),
    "area on the pillar": (corridor(groups=[_group(area=[[9.5, 2.5], [12, 2.5], [12, 3.5]])]),
                           "outside the walkable area (or on an obstacle)"),
    "exit walled off": (corridor(obstacles=[[[12, 0], [13, 0], [13, 6], [12, 6]]]),
                        "the obstacles split the walkable area into 2 parts"),
    "passage too narrow": (corridor(obstacles=[[[12, 0], [13, 0], [13, 2.9], [12, 2.9]],
                                               [[12, 3.2], [13, 3.2], [13, 6], [12, 6]]]),
                           "groups[0].exit cannot be reached from the group's area by walkers "
                           "of radius 0.2 m"),
    "waypoint outside": (corridor(groups=[_group(waypoints=[[10, 9]])]),
                         "groups[0].waypoints[0] [10.0, 9.0] lies outside the walkable area"),
    "count 0": (corridor(groups=[_group(count=0)]),
                "groups[0].count must be an integer in [1, 20000], got 0"),
    "too many to fit": (corridor(groups=[_group(count=500)]),
                        "groups[0]: 500 walkers of radius 0.2 m do not fit in its area of 16"),
    "NaN speed": ('{"walkable": [[0,0],[20,0],[20,6],[0,6]], "groups": [{"count": 2, '
                  '"area": [[1,1],[5,1],[5,5]], "exit": [[19,0],[20,0],[20,6]], '
                  '"speed": NaN}]}', "groups[0].speed must be a number in [0.1, 5], got nan"),
    "NaN coordinate": ('{"walkable": [[0,0],[20,NaN],[20,6],[0,6]], "groups": []}',
                       "walkable: coordinates must be finite numbers"),
    "unknown field": (corridor(gropus=[]), "unknown field 'gropus'"),
    "unknown model": (corridor(model="boids"), "model must be one of collision_free_speed"),
    "fps": (corridor(fps=0), "fps must be a number in [1, 100], got 0"),
    "no groups": (corridor(groups=[]), "groups must be a non-empty list"),
    "bow tie": (corridor(walkable=[[0, 0], [20, 6], [20, 0], [0, 6]]),
                "walkable is not a simple polygon (Self-intersection"),
    "too many rows": (corridor(seconds=3600, fps=100, groups=[_group(count=200)]),
                      "at most 50000000 allowed"),
    "not JSON": ("{walkable", "not valid JSON"),
    # GEOS parses nested collections recursively: 100,000 levels crashed the process.
    "nested WKT": (corridor(walkable="GEOMETRYCOLLECTION(" * 100_000),
                   "walkable: WKT starting 'GEOMETRYCOLLECTION(GEOMETRYCOLLECTION(GE'; expected "
                   "one POLYGON or MULTIPOLYGON"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_scenario_gets_one_line_and_writes_nothing(tmp_path, capsys, case):
    scenario, message = BAD[case]
    out = tmp_path / "out.crowd"
    assert main(["simulate", str(write(tmp_path, scenario)), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("crowdcage: error: scenario ")
    assert message in err
    assert not out.exists() and list(tmp_path.iterdir()) == [tmp_path / "scenario.json"]


def test_the_bundled_scenario_is_valid():
    from crowdcage_app.simulate.templates import BUNDLED

    for path in BUNDLED:
        load_scenario(path)


def test_a_scenario_file_that_cannot_be_read(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario"):
        load_scenario(tmp_path / "missing.json")
