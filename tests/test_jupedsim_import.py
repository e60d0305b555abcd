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
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=AREA,
                         trajectory_writer=jps.SqliteTrajectoryWriter(output_file=out,
                                                                      every_nth_frame=10))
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


def test_a_file_that_is_not_a_run_gets_one_line(tmp_path):
    broken = tmp_path / "other.sqlite"
    con = sqlite3.connect(broken)
    con.execute("create table something (x)")
    con.commit()
    con.close()
    with pytest.raises(SceneError, match="no table 'metadata': not a JuPedSim trajectory file"):
        import_trajectories(broken)
    broken = tmp_path / "broken.sqlite"
    con = sqlite3.connect(broken)
    con.execute("create table metadata (key, value)")
    con.execute("insert into metadata values ('fps', '10')")
    con.execute("create table trajectory_data (frame, id, pos_x, pos_y, ori_x, ori_y)")
    con.execute("insert into trajectory_data values (0, NULL, 1.0, x'00ff', 0, 0)")
    con.commit()
    con.close()
    with pytest.raises(SceneError, match="trajectory_data holds a value that is not a number"):
        import_trajectories(broken)
    text = tmp_path / "run.txt"
    text.write_text("not sqlite\n")
    with pytest.raises(SceneError, match="not an SQLite file"):
        import_trajectories(text, format="jupedsim")
