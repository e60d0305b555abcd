"""``crowdcage analyze``: the measurements equal PedPy's own, run on the exported paths."""

import json

import matplotlib.image
import numpy as np
import pandas as pd
import pedpy
import pytest
import shapely

from crowdcage_app.analysis.geometry import default_area, main_direction
from crowdcage_app.analysis.measure import AnalysisCancelled, measure_scene
from crowdcage_app.analysis.plots import PLOTS
from crowdcage_app.analysis.trajectory import MARGIN, resample
from crowdcage_app.cli import main
from crowdcage_app.scene.csv_export import export_csv
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import Obstacles, Scene, SceneError
from crowdcage_app.scene.validate import validate

from conftest import SAMPLE_SCENES, TRAJECTORIES

CROSSING = SAMPLE_SCENES / "crossing.crowd"
ZARA = SAMPLE_SCENES / "zara.crowd"
HERMES = TRAJECTORIES / "hermes_juelich" / "bo-360-090-090.txt"
STUDENTS = TRAJECTORIES / "ucy_univ" / "students003.txt"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# -- the reference: PedPy on the CSV export, nothing of crowdcage's analysis ----------------
def pedpy_reference(scene, tmp_path, area, line, speed_step, flow_step, voronoi_step=1,
                    walkable=None):
    """PedPy's own measurements of ``scene``'s exported paths (a scene on one frame grid)."""
    export_csv(scene, tmp_path / "paths.csv")
    rows = pd.read_csv(tmp_path / "paths.csv")
    fps = float(scene.fps.max())
    exact = (rows.time - rows.time.min()) * fps
    assert np.abs(exact - np.round(exact)).max() < 1e-6  # the scene is on one grid
    data = pd.DataFrame({"id": pd.factorize(rows.character)[0],
                         "frame": np.round(exact).astype(int), "x": rows.x, "y": rows.y})
    traj = pedpy.TrajectoryData(data=data, frame_rate=fps)
    m_area, m_line = pedpy.MeasurementArea(area), pedpy.MeasurementLine(line)
    speed = pedpy.compute_individual_speed(
        traj_data=traj, frame_step=speed_step,
        speed_calculation=pedpy.SpeedCalculation.BORDER_SINGLE_SIDED)
    nt, crossing = pedpy.compute_n_t(traj_data=traj, measurement_line=m_line)
    if walkable is None:  # the documented default: the box around the paths minus obstacles
        box = shapely.box(*traj.bounds).buffer(MARGIN, join_style="mitre")
        obstacles = [shapely.Polygon(scene.obstacles.polygon(o))
                     for o in range(len(scene.obstacles))]
        walkable = pedpy.WalkableArea(box.difference(shapely.union_all(obstacles)))
    tessellated = pedpy.TrajectoryData(data[data.frame % voronoi_step == 0], fps)
    cells = pedpy.compute_individual_voronoi_polygons(traj_data=tessellated, walkable_area=walkable)
    voronoi, _ = pedpy.compute_voronoi_density(individual_voronoi_data=cells,
                                               measurement_area=m_area)
    classic = pedpy.compute_classic_density(traj_data=traj, measurement_area=m_area)
    return {
        "classic": classic.density.to_numpy(),
        "speed": pedpy.compute_mean_speed_per_frame(traj_data=traj, individual_speed=speed,
                                                    measurement_area=m_area).speed.to_numpy(),
        "nt": nt.cumulative_pedestrians.to_numpy(),
        "voronoi": voronoi[voronoi.frame % voronoi_step == 0].density.to_numpy(),
        "flow": pedpy.compute_flow(nt=nt, crossing_frames=crossing, individual_speed=speed,
                                   delta_frame=flow_step, frame_rate=fps),
    }


def assert_same(ours, ref, step=1):
    """``ours`` (a Measurement or its JSON) against :func:`pedpy_reference`."""
    get = (lambda k: np.array(ours[k], dtype=float)) if isinstance(ours, dict) else \
        (lambda k: np.asarray(getattr(ours, k), dtype=float))
    classic = get("classic_density")
    np.testing.assert_allclose(classic, ref["classic"], rtol=1e-12, atol=0)
    present = classic > 0
    np.testing.assert_allclose(get("mean_speed")[present], ref["speed"][present], rtol=1e-9)
    assert np.isnan(get("mean_speed")[~present]).all()  # PedPy's 0 where nobody is there
    assert np.array_equal(get("nt"), ref["nt"])
    voronoi = get("voronoi_density")
    np.testing.assert_allclose(voronoi[::step], ref["voronoi"], rtol=1e-9, atol=1e-12)
    if step > 1:
        assert np.isnan(np.delete(voronoi, np.s_[::step])).all()
    flow = ours["flow"] if isinstance(ours, dict) else {"flow": ours.flow,
                                                         "mean_speed": ours.flow_speed}
    assert len(ref["flow"]) > 0
    np.testing.assert_allclose(np.array(flow["flow"], dtype=float), ref["flow"].flow, rtol=1e-12)
    np.testing.assert_allclose(np.array(flow["mean_speed"], dtype=float), ref["flow"].mean_speed,
                               rtol=1e-9)


def test_crossing_with_the_default_area_and_line_equals_pedpy(tmp_path):
    scene = load_scene(CROSSING)
    m = measure_scene(scene, voronoi_step=8)
    # The defaults: the box over the middle half of the points, the line across the flow.
    lo, hi = np.percentile(scene.points, [25, 75], axis=0)
    assert np.allclose(m.area.min(axis=0), lo) and np.allclose(m.area.max(axis=0), hi)
    assert abs(np.dot(m.line[1] - m.line[0], main_direction(scene))) < 1e-9
    assert np.allclose(m.line.mean(axis=0), shapely.Polygon(m.area).centroid.coords[0])
    assert m.fps == 30 and m.speed_frame_step == 6 and m.flow_frame_step == 30
    assert m.characters == 100 and m.notes == ()
    ref = pedpy_reference(scene, tmp_path, m.area, m.line, 6, 30, voronoi_step=8)
    assert_same(m, ref, step=8)
    assert m.nt[-1] > 20 and np.nanmax(m.classic_density) > 1  # they do meet in the middle
    # The flow intervals are PedPy's: their crossings over their length give its flow.
    before = np.where(m.flow_start > 0, m.nt[np.maximum(m.flow_start - 1, 0)], 0)
    np.testing.assert_allclose((m.nt[m.flow_end - 1] - before) / (m.flow_end - m.flow_start) * 30,
                               m.flow, rtol=1e-12)


def test_real_hermes_corridor_equals_pedpy(tmp_path):
    scene = import_trajectories(HERMES).scene  # Juelich bidirectional corridor, 16 fps
    area, line = [[0, -2], [4, -2], [4, 2], [0, 2]], [[-1.5, 0], [5.5, 0]]
    m = measure_scene(scene, area, line, voronoi_step=10, speed_window=0.5, flow_window=2)
    assert m.speed_frame_step == 4 and m.flow_frame_step == 32
    assert_same(m, pedpy_reference(scene, tmp_path, area, line, 4, 32, voronoi_step=10), step=10)
    assert 0.5 < np.nanmean(m.mean_speed) < 2 and m.nt[-1] > 100


def test_cli_json_on_real_ucy_students_equals_pedpy(tmp_path, capsys):
    scene_path, out = tmp_path / "students.crowd", tmp_path / "students.json"
    save_scene(import_trajectories(STUDENTS).scene, scene_path)
    area, line = "[[4,5],[8,5],[8,8],[4,8]]", "[[6,4],[6,9]]"
    code, stdout, _ = run(capsys, "analyze", scene_path, "--area", area, "--line", line,
                          "--json", out)
    assert code == 0 and "students.crowd" in stdout and "crossings of the line" in stdout
    text = out.read_text()
    assert "NaN" not in text and "Infinity" not in text
    doc = json.loads(text)
    assert doc["scene"] == str(scene_path) and doc["fps"] == 2.5
    assert doc["settings"] == {"speed_frame_step": 1, "flow_frame_step": 2, "voronoi_step": 1}
    assert None in doc["mean_speed"]  # frames with nobody in the area: JSON null
    n = len(doc["frames"])
    assert all(len(doc[k]) == n for k in ("time", "classic_density", "voronoi_density",
                                           "mean_speed", "nt"))
    assert_same(doc, pedpy_reference(load_scene(scene_path), tmp_path, json.loads(area),
                                     json.loads(line), 1, 2))
    fd = doc["fundamental_diagram"]
    assert fd["density_method"] == "voronoi" and len(fd["density"]) == len(fd["speed"]) > 100
    k = doc["frames"].index(fd["frames"][0])
    assert fd["density"][0] == doc["voronoi_density"][k] and fd["speed"][0] == doc["mean_speed"][k]


def test_a_jupedsim_run_uses_its_walkable_area(tmp_path):
    jps = pytest.importorskip("jupedsim")
    walkable = shapely.Polygon([(0, 0), (20, 0), (20, 6), (0, 6)],
                               holes=[[(9, 2), (11, 2), (11, 4), (9, 4)]])
    out = tmp_path / "run.sqlite"
    writer = jps.SqliteTrajectoryWriter(output_file=out, every_nth_frame=10)
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=walkable,
                         trajectory_writer=writer)
    exit_id = sim.add_exit_stage([(19, 0), (20, 0), (20, 6), (19, 6)])
    journey = sim.add_journey(jps.JourneyDescription([exit_id]))
    for position in jps.distribute_by_number(polygon=shapely.box(0, 0, 5, 6),
                                             number_of_agents=12, distance_to_agents=0.5,
                                             distance_to_polygon=0.3, seed=1):
        sim.add_agent(jps.CollisionFreeSpeedModelAgentParameters(
            journey_id=journey, stage_id=exit_id, position=position))
    while sim.agent_count() > 0 and sim.iteration_count() < 5000:
        sim.iterate()
    writer.close()  # the writer buffers frames: without this the file ends at 10 s
    scene = import_trajectories(out).scene
    area, line = [[7, 0.5], [13, 0.5], [13, 5.5], [7, 5.5]], [[10, 0], [10, 6]]
    m = measure_scene(scene, area, line)
    # The cells are clipped to the run's walkable area (pillar and all), not to a box.
    assert shapely.from_wkt(m.walkable).normalize().equals(walkable.normalize())
    ref = pedpy_reference(scene, tmp_path, area, line, m.speed_frame_step, m.flow_frame_step,
                          walkable=pedpy.WalkableArea(scene.metadata["walkable"]))
    assert_same(m, ref)
    assert m.nt[-1] == 12  # everybody passes the pillar


def warped_scene() -> Scene:
    """Four characters: 30 fps, 10 fps, time-warped, and one too short for a 30 fps frame."""
    t0 = np.arange(121) / 30                                  # 0 .. 4 s at 30 fps
    t1 = 1.05 + np.arange(30) / 10                            # 1.05 .. 3.95 s at 10 fps
    s = np.linspace(0, 1, 25)
    t2 = 0.5 + 3 * s ** 2                                     # edited: slow, then fast
    t3 = np.array([2.01, 2.02])                               # between two 30 fps frames
    paths = [np.c_[np.cos(t0), np.sin(t0)] * 3,
             np.c_[20 + 1.2 * (t1 - 1.05), np.full(30, 10.0)],   # 1.2 m/s, far from the others
             np.c_[s * 4 - 2, s ** 3],
             np.c_[[0.5, 0.6], [0.5, 0.5]]]
    times = [t0, t1, t2, t3]
    walls = [np.array([[21, 9], [22, 9], [22, 11], [21, 11]]),   # character 1 walks through it
             np.array([[10, 3], [11, 3], [11, 4], [10, 4]])]             # nobody enters it
    return validate(Scene(names=list("abcd"), ids=np.arange(4), fps=np.array([30.0, 10, 25, 30]),
                          offsets=np.cumsum([0] + [len(t) for t in times]),
                          points=np.concatenate(paths), times=np.concatenate(times),
                          obstacles=Obstacles.from_polygons(walls)))


def test_resampling_two_rates_and_a_warped_character_is_interpolation_on_one_grid():
    scene = warped_scene()
    samples = resample(scene)
    assert samples.fps == 30 and samples.t0 == 0 and samples.dropped == 1
    assert 3 not in samples.character
    for c in range(3):
        times, path = scene.track(c), scene.path(c)
        mine = samples.character == c
        frames = np.arange(np.ceil(times[0] * 30 - 1e-6), np.floor(times[-1] * 30 + 1e-6) + 1)
        assert np.array_equal(samples.frame[mine], frames)  # within its own span only
        t = np.clip(frames / 30, times[0], times[-1])
        expected = np.c_[np.interp(t, times, path[:, 0]), np.interp(t, times, path[:, 1])]
        np.testing.assert_allclose(samples.points[mine], expected, rtol=0, atol=1e-12)
    assert samples.frame[samples.character == 1][[0, -1]].tolist() == [32, 118]


def test_a_resampled_scene_measures_its_known_speed_and_notes_what_it_left_out():
    scene = warped_scene()
    m = measure_scene(scene, area=[[19, 9], [25, 9], [25, 11], [19, 11]],
                      line=[[22, 8], [22, 12]])
    assert m.fps == 30 and m.characters == 3 and len(m.frames) == 121
    inside = np.isfinite(m.mean_speed)
    assert inside.sum() > 60
    np.testing.assert_allclose(m.mean_speed[inside], 1.2, rtol=1e-9)  # sampled at 10 fps
    assert m.nt[-1] == 1 and np.nanmax(m.classic_density) == pytest.approx(1 / 12)
    assert any("shorter than one frame" in n for n in m.notes)
    assert any("1 of 2 obstacles have paths inside them" in n for n in m.notes)
    assert len(shapely.from_wkt(m.walkable).interiors) == 1  # the other wall stays cut out


def test_two_pedestrians_at_one_point_have_no_voronoi_cells():
    scene = warped_scene()
    twin = validate(Scene(names=["a", "b"], ids=np.arange(2), fps=np.full(2, 30.0),
                          offsets=np.array([0, 121, 242]), points=np.tile(scene.path(0), (2, 1)),
                          times=np.tile(scene.track(0), 2)))
    with pytest.raises(SceneError, match="same point.*--no-voronoi"):
        measure_scene(twin, voronoi_step=10)
    assert np.isnan(measure_scene(twin, voronoi=False).voronoi_density).all()


def test_progress_counts_up_and_cancel_stops():
    scene = load_scene(ZARA)
    calls = []
    m = measure_scene(scene, progress=lambda done, total: calls.append((done, total)))
    assert [d for d, _ in calls] == list(range(1, calls[0][1] + 1))
    assert len({t for _, t in calls}) == 1 and m.voronoi_step == 1
    polls = []
    with pytest.raises(AnalysisCancelled):
        measure_scene(scene, cancelled=lambda: polls.append(1) or len(polls) > 3)
    assert len(polls) == 4


def test_before_and_after_side_by_side_with_plots(tmp_path, capsys):
    before, after = tmp_path / "before.crowd", tmp_path / "after.crowd"
    scene = load_scene(CROSSING)
    save_scene(scene, before)
    scene.times *= 1.25  # the edit: everybody walks 20 % slower along the same paths
    save_scene(scene, after)
    out, plots = tmp_path / "both.json", tmp_path / "plots"
    # the folder does not exist yet: --plots makes it
    code, stdout, _ = run(capsys, "analyze", before, after, "--json", out, "--plots", plots,
                          "--voronoi-step", "15")
    assert code == 0
    header = stdout.splitlines()[1].split()
    assert header == ["before.crowd", "after.crowd"]
    doc = json.loads(out.read_text())
    a, b = doc["scenes"]
    assert (a["scene"], b["scene"]) == (str(before), str(after))
    assert a["area"] == b["area"] and a["line"] == b["line"]  # the first scene's defaults
    assert a["area"] == default_area(load_scene(before)).tolist()
    assert b["summary"]["mean_speed"] == pytest.approx(a["summary"]["mean_speed"] / 1.25, rel=0.02)
    assert b["summary"]["crossings"] == a["summary"]["crossings"]
    assert a["settings"]["voronoi_step"] == 15
    for name in PLOTS:
        image = matplotlib.image.imread(plots / name)
        assert image.shape[:2] == (450, 700) and image[..., :3].std() > 0.05, name


AREA_OK = "[[-3,8],[3,8],[3,14],[-3,14]]"
BAD = [
    (["--area", "a square"], "--area: expected JSON points"),
    (["--area", "[[0,8],[2,8]]"], "--area: needs at least 3 [x, y] points, got 2"),
    (["--area", "[[0,8],[2,8],[NaN,10]]"], "--area: coordinates must be finite numbers"),
    (["--area", "[[-3,8],[3,14],[3,8],[-3,14]]"], "--area: the polygon crosses itself"),
    (["--area", "[[-3,8],[3,8],[0,10],[3,14],[-3,14]]"], "--area: the polygon must be convex"),
    (["--area", "[[100,100],[101,100],[101,101],[100,101]]"], "--area: the polygon lies outside "
                                                              "the scene, whose paths span x"),
    (["--area", AREA_OK, "--line", "[[0,10]]"], "--line: needs at least 2 [x, y] points, got 1"),
    (["--line", "[[0,8],[0,14],[1,9]]"], "--line: needs exactly 2 [x, y] points"),
    (["--line", "[[0,10],[0,10]]"], "--line: its two end points are the same point"),
    (["--line", "[[100,0],[100,1]]"], "--line: the line lies outside the scene"),
    (["--line", "[[0, 8], [0, \"14\"]]"], "--line: expected JSON points"),
    (["--voronoi-step", "0"], "--voronoi-step must be a whole number of frames >= 1, got 0"),
    (["--plots", str(ZARA)], f"--plots {ZARA} is a file, expected a folder"),
    (["--json", "{tmp}/missing/out.json"], "cannot write {tmp}/missing/out.json: folder"),
]


@pytest.mark.parametrize("options, message", BAD)
def test_bad_input_is_one_line_exit_1_and_no_output(tmp_path, capsys, options, message):
    out = tmp_path / "out.json"
    options = [o.replace("{tmp}", str(tmp_path)) for o in options]
    json_given = "--json" in options
    code, stdout, err = run(capsys, "analyze", ZARA, *options,
                            *([] if json_given else ["--json", out]))
    assert code == 1 and stdout == ""
    assert err.count("\n") == 1 and err.startswith("crowdcage: error: ")
    assert message.replace("{tmp}", str(tmp_path)) in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == []


def test_a_missing_scene_is_one_line_and_no_output(tmp_path, capsys):
    out = tmp_path / "out.json"
    code, _, err = run(capsys, "analyze", ZARA, tmp_path / "after.crowd", "--json", out)
    missing = tmp_path / "after.crowd"
    assert code == 1 and err == f"crowdcage: error: cannot read {missing}: no such file\n"
    assert not out.exists()
