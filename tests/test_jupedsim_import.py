"""JuPedSim runs import exactly: rows as JuPedSim's own sqlite stores them, geometry as obstacles."""

import sqlite3

import numpy as np
import pytest
import shapely

from crowdcage_app.cli import main
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import SceneError

jps = pytest.importorskip("jupedsim")

AREA = shapely.Polygon([(0, 0), (20, 0), (20, 6), (0, 6)],
                       holes=[[(9, 2), (11, 2), (11, 4), (9, 4)]])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Twelve agents walking 20 m past a pillar to an exit, written every 10th step (10 fps)."""
    out = tmp_path_factory.mktemp("jps") / "run.sqlite"
    writer = jps.SqliteTrajectoryWriter(output_file=out, every_nth_frame=10)
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=AREA,
                         trajectory_writer=writer)
    exit_id = sim.add_exit_stage([(19, 0), (20, 0), (20, 6), (19, 6)])
    journey = sim.add_journey(jps.JourneyDescription([exit_id]))
    start = shapely.Polygon([(0, 0), (5, 0), (5, 6), (0, 6)])
    for position in jps.distribute_by_number(polygon=start, number_of_agents=12,
                                             distance_to_agents=0.5, distance_to_polygon=0.3,
                                             seed=1):
        sim.add_agent(jps.CollisionFreeSpeedModelAgentParameters(
            journey_id=journey, stage_id=exit_id, position=position))
    while sim.agent_count() > 0 and sim.iteration_count() < 5000:
        sim.iterate()
    writer.close()                    # it holds its last frames until closed
    return out


def test_a_run_imports_with_jupedsims_own_rows_exactly(run, tmp_path, capsys):
    scene = import_trajectories(run).scene            # detected by its SQLite header
    con = sqlite3.connect(run)
    rows = np.array(con.execute("select id, frame, pos_x, pos_y from trajectory_data "
                                "order by id, frame").fetchall())
    fps = float(dict(con.execute("select key, value from metadata"))["fps"])
    assert scene.n_characters == 12 and scene.ids.tolist() == sorted(set(rows[:, 0].astype(int)))
    assert np.array_equal(scene.points, rows[:, 2:])  # bit for bit
    assert np.array_equal(scene.times, rows[:, 1] / fps) and (scene.fps == fps).all()
    assert scene.metadata["format"] == "jupedsim"
    assert shapely.from_wkt(scene.metadata["walkable"]).equals(AREA)
    # The pillar is an obstacle, the outline walls; nobody stands in either.
    walls = shapely.union_all([shapely.Polygon(scene.obstacles.polygon(o))
                               for o in range(len(scene.obstacles))])
    assert walls.contains(shapely.Point(10, 3)) and walls.contains(shapely.Point(10, -0.1))
    assert not walls.intersects(shapely.Point(10, 1)) and not walls.intersects(shapely.Point(1, 3))
    assert shapely.distance(walls, shapely.points(scene.points)).min() > 0.1
    # The command line: detected, written, read back.
    out = tmp_path / "run.crowd"
    assert main(["import", str(run), "-o", str(out)]) == 0
    assert np.array_equal(load_scene(out).points, scene.points)


def sqlite_file(path, *statements):
    con = sqlite3.connect(path)
    for statement in statements:
        con.execute(statement)
    con.commit()
    con.close()
    return path


RUN_TABLES = ("create table metadata (key, value)", "insert into metadata values ('fps', '10')",
              "create table trajectory_data (frame, id, pos_x, pos_y, ori_x, ori_y)")


@pytest.mark.parametrize("statements, message", [
    (("create table something (x)",), "no table 'metadata': not a JuPedSim trajectory file"),
    (RUN_TABLES + ("insert into trajectory_data values (0, NULL, 1.0, x'00ff', 0, 0)",),
     "trajectory_data holds a value that is not a number"),
    (RUN_TABLES + ("insert into trajectory_data values (0, 1, 1e300, 0, 0, 0)",),
     r"outside \+-1e\+06 m"),
    (RUN_TABLES + ("insert into trajectory_data values (3, 1, 0, 0, 0, 0)",
                   "insert into trajectory_data values (3, 1, 1, 0, 0, 0)"), "does not increase"),
])
def test_a_file_that_is_not_a_good_run_gets_one_line(tmp_path, statements, message):
    broken = sqlite_file(tmp_path / "broken.sqlite", *statements)
    with pytest.raises(SceneError, match=message) as info:
        import_trajectories(broken)
    assert "\n" not in str(info.value)


def test_a_text_file_is_not_a_run(tmp_path):
    text = tmp_path / "run.txt"
    text.write_text("not sqlite\n")
    with pytest.raises(SceneError, match="not an SQLite file"):
        import_trajectories(text, format="jupedsim")
