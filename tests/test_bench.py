"""``crowdcage-bench``: the figures exist, are positive, and bad arguments are refused.

No timing is asserted here: the benchmark's figures are read, not tested.
"""

import json
import sys

import pytest

from crowdcage_app.bench import cli
from crowdcage_app.bench import rows as bench_rows
from crowdcage_app.bench.rows import bench_row, bench_scene
from crowdcage_app.scene.samples import TABLE2

TIMES = ("build_ms", "save_ms", "load_ms", "save_cage_ms", "save_bare_ms", "load_cage_ms",
         "floor_ms", "floor_t_ms", "floor_t32_ms",
         "lasso_ms", "begin_ms", "solve_ms", "update_ms", "frame_ms", "snapback_ms",
         "release_ms", "temporal_snapback_ms", "temporal_snapback_cold_ms", "temporal_qp_ms",
         "laplacian_ms", "laplacian_prefactored_ms", "laplacian_setup_ms")


@pytest.fixture(scope="module")
def report():
    """One JSON run of rows a and b, as the command prints it."""
    def run():
        return cli.main(["--json", "--rows", "a,b", "--repeat", "2", "--collision-radius", "0",
                         "--simulation", "none"])
    return run


def test_json_has_every_figure_for_each_row(report, capsys):
    assert report() == 0
    data = json.loads(capsys.readouterr().out)
    assert data["repeat"] == 2 and [r["row"] for r in data["rows"]] == ["a", "b"]
    for r in data["rows"]:
        sizes = TABLE2[r["row"]]
        assert (r["characters"], r["points"], r["cage_vertices"]) == (
            sizes["characters"], sizes["points"], sizes["cage_vertices"])
        for key in TIMES:
            assert isinstance(r[key], float) and r[key] > 0, key
        # The stretch breaks the edge range, so snapback really works; it ends in range.
        assert r["dragged_edge_ratio_max"] > 2.0
        assert r["snapback_method"] in ("convex", "admm")
        lo, hi = r["snapped_edge_ratio_range"]
        assert 0.5 - 1e-6 <= lo <= hi <= 2.0 + 1e-6
        assert r["temporal_snapback_method"] == "qp"
        assert r["laplacian_unknowns"] == 2 * r["points"] and r["laplacian_factor_nnz"] > 0
        assert r["interactions"] > 0 and r["temporal_points"] > 0
        # Issue 13's ratio: the dragged scene with its cage against the same scene
        # without it, saved in the same rounds.
        assert r["save_cage_ratio"] == r["save_cage_ms"] / r["save_bare_ms"]
        assert r["file_cage_mb"] > r["file_mb"]
        # The undo step holds one copy of the enclosed points' values (the ones the scene
        # does not have; one cage around everyone) and the cage's mesh: not the gesture.
        values_mb = r["points"] * 2 * 8 / 2**20
        assert values_mb <= r["undo_mb_per_drag"] <= values_mb + 0.1
        # Peak memory: of editing the row (its three steps), and of the whole row.
        steps = r["peak_rss_by_step_mb"]
        edit_steps = ("build", "lasso", "drag")
        assert r["peak_rss_mb"] == max(r[f"{s}_peak_rss_mb"] for s in edit_steps)
        assert r["peak_rss_mb"] > 0 and r["start_rss_mb"] > 0
        assert r["bench_peak_rss_mb"] >= max(steps.values()) >= r["peak_rss_mb"]
        assert set(steps) >= {"build", "files", "temporal", "lasso", "drag", "cage_saves",
                              "cage_loads", "floors", "laplacian"}
    assert data["targets"] == []      # targets are on rows d, e and f


def test_targets_are_judged_on_rows_d_and_e():
    row = {"row": "d", "frame_ms": 5.0, "floor_ms": 4.0, "laplacian_ms": 1000.0,
           "snapback_ms": 60.0, "temporal_snapback_ms": 0.5}
    checks = cli.targets([row, {"row": "e", "frame_ms": 40.0}, {"row": "a", "frame_ms": 1.0}])
    verdicts = {(t["row"], t["target"]): t["met"] for t in checks}
    assert verdicts == {
        ("d", "frame_ms <= 2 * floor_ms + 1"): True,
        ("d", "laplacian_ms >= 50 * frame_ms"): True,
        ("d", "snapback_ms <= 10 * frame_ms"): False,
        ("d", "temporal_snapback_ms < 1"): True,
        ("e", "frame_ms <= 33"): False,
    }
    assert all(t["ratio"] > 0 for t in checks)


def test_row_f_is_ten_times_row_e_with_its_own_targets():
    # Issue 16's row, judged without building it (23 M points).
    e, f = TABLE2["e"], TABLE2["f"]
    assert (f["characters"], f["points"], f["cage_vertices"]) == (
        10 * e["characters"], 10 * e["points"], e["cage_vertices"]) == (60_000, 23_060_000, 40)
    assert "f" not in cli.DEFAULT_ROWS and bench_rows.SKIPPED["f"] == ("temporal", "laplacian")
    row = {"row": "f", "frame_ms": 500.0, "floor_t32_ms": 260.0, "peak_rss_mb": 13_000.0,
           "lasso_ms": 9_000.0}
    checks = {t["target"]: t for t in cli.targets([row])}
    assert list(checks) == ["frame_ms <= 2 * floor_t32_ms + 1",
                            "peak_rss_mb <= 12288 (12 GiB)", "lasso_ms <= 10000"]
    frame, peak, lasso = checks.values()
    assert frame["met"] and frame["limit"] == 521.0 and frame["ratio"] == 500.0 / 521.0
    assert not peak["met"] and peak["limit"] == 12 * 1024 and peak["ratio"] > 1
    assert lasso["met"] and lasso["ratio"] == 0.9
    assert cli._target_line(peak).endswith(": MISSED")


def test_skipped_figures_are_left_out_and_print_a_dash(monkeypatch):
    monkeypatch.setattr(bench_rows, "SKIPPED", {"a": ("temporal", "laplacian")})
    r = bench_row("a", 1)
    assert r["skipped"] == ["temporal", "laplacian"]
    assert "laplacian_ms" not in r and "temporal_snapback_ms" not in r
    assert set(r["peak_rss_by_step_mb"]).isdisjoint({"temporal", "laplacian"})
    assert r["lasso_ms"] > 0 and r["floor_t32_ms"] > 0 and r["peak_rss_mb"] > 0
    table = [line.split() for line in cli._table([r]).splitlines()]
    assert ["laplacian_ms", "-"] in table and ["temporal_method", "-"] in table


def test_peaks_measure_each_step_on_its_own():
    import numpy as np

    from crowdcage_app.bench.memory import Peaks, rss_mb

    memory = Peaks()
    before = rss_mb()
    with memory.step("big"):
        block = np.ones(2**24)               # 128 MiB, touched
        del block
    with memory.step("small"):
        np.ones(1024).sum()
    assert memory.steps["big"] >= before + 120
    assert memory.overall >= memory.steps["big"]
    if memory.exact:                         # the peak was set back before "small"
        assert memory.steps["small"] < memory.steps["big"] - 100


def test_plain_text_prints_a_table_and_target_lines(capsys, monkeypatch):
    fake = dict(bench_row("a", 1), row="d")
    monkeypatch.setattr(cli, "bench_row", lambda row, repeat: fake)
    assert cli.main(["--rows", "d", "--repeat", "1", "--collision-radius", "0",
                     "--simulation", "none"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["d"] and out[1].split()[0] == "characters"
    targets = [line for line in out if line.startswith("target row d:")]
    assert len(targets) == 4 and all(line.endswith((": met", ": MISSED")) for line in targets)


@pytest.mark.parametrize("argv, message", [
    (["--rows", "a,x"], "unknown row 'x'"),
    (["--rows", ","], "no row"),
    (["--rows", "none", "--collision-radius", "0", "--simulation", "none"],
     "nothing to measure"),
    (["--rows", "none", "--simulation", "missing.json"], "--simulation: cannot read scenario"),
    (["--repeat", "0"], "--repeat must be >= 1"),
    (["--repeat", "two"], "invalid int value"),
    (["--frobnicate"], "unrecognized arguments"),
])
def test_bad_arguments_exit_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("crowdcage-bench: error:") and message in lines[0]


def test_bench_row_refuses_bad_rows():
    with pytest.raises(ValueError, match="rows a"):
        bench_row("z", 1)
    with pytest.raises(ValueError, match="repeat"):
        bench_row("a", 0)


def test_gui_without_its_module_says_so_and_exits_2(monkeypatch, capsys):
    # None in sys.modules makes the import fail as if the module were missing.
    monkeypatch.setitem(sys.modules, "crowdcage_app.ui.bench_gui", None)
    assert cli.main(["--gui"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--gui needs crowdcage_app.ui.bench_gui" in err[0]


def test_gui_prints_the_gui_benchmark_figures(monkeypatch, capsys):
    import types
    calls = []
    fake = types.ModuleType("crowdcage_app.ui.bench_gui")
    fake.run_gui_bench = lambda repeat=3, row="d": (calls.append((row, repeat))
                                                   or {"scene": f"table2_{row}", "fps": 42.0})
    monkeypatch.setitem(sys.modules, "crowdcage_app.ui.bench_gui", fake)
    assert cli.main(["--gui", "--json", "--repeat", "1"]) == 0
    assert json.loads(capsys.readouterr().out) == {"scene": "table2_d", "fps": 42.0}
    assert calls == [("d", 1)]
    # One result per row asked for.
    calls.clear()
    assert cli.main(["--gui", "--json", "--rows", "d,e"]) == 0
    assert [r["scene"] for r in json.loads(capsys.readouterr().out)["rows"]] == ["table2_d",
                                                                                "table2_e"]
    assert calls == [("d", 3), ("e", 3)]
    assert cli.main(["--gui", "--rows", "e"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "scene: table2_e"


def test_bench_scene_ties_neighbours_that_walk_side_by_side():
    scene = bench_scene("a")
    inter = scene.spatial
    assert len(inter) == len(scene.temporal) > 0
    assert (inter.b == inter.a + 1).all() and (inter.i == inter.j).all()
    distance = abs(scene.points[scene.offsets[inter.a] + inter.i]
                   - scene.points[scene.offsets[inter.b] + inter.j]).sum(axis=1)
    assert distance.max() < 3.0


def test_collision_figure_on_the_crossing(capsys):
    assert cli.main(["--json", "--rows", "none", "--repeat", "3", "--collision-radius", "0.3",
                     "--simulation", "none", "--no-crossing-1000"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rows"] == []
    figures = data["collisions"]
    assert figures["radius"] == 0.3 and len(figures["collision_runs_ms"]) == 3
    assert figures["collision_ms"] == sorted(figures["collision_runs_ms"])[1] > 0
    assert figures["pairs_closer_than_r_before"] > 0
    assert figures["waiting"] == 0 and figures["auto"]["chosen"] == "push"
    assert [t["row"] for t in data["targets"]] == ["crossing"]
    assert data["targets"][0]["limit"] == cli.COLLISION_LIMIT_MS


def test_collision_scaling_figure_compares_the_1000_walker_crossing(monkeypatch, capsys):
    import crowdcage_app.edit.collision_edit as collision_edit
    import crowdcage_app.scene.samples as samples

    seen, large = [], object()

    def fake(scene, radius, repeat=1, **_):
        seen.append(scene)
        big = scene is large
        return {"collision_ms": 4000.0 if big else 250.0, "collision_runs_ms": [1.0],
                "pairs_closer_than_r_before": 9, "pairs_closer_than_r_after": 0,
                "deviation_max_m": 1.0, "waiting": 3, "wait_max_s": 2.0}

    monkeypatch.setattr(collision_edit, "bench_collisions", fake)
    monkeypatch.setattr(samples, "crossing_1000", lambda: large)
    assert cli.main(["--rows", "none", "--simulation", "none"]) == 0
    out = capsys.readouterr().out
    assert seen[1] is large
    assert "collisions on the 1,000-walker crossing: 4000 ms (16.0 x)" in out
    assert "target row crossing: collision_ms <= 500" in out and "(ratio 0.50): met" in out
    assert "collision_1000_ms / collision_ms <= 10 with no pair closer than r: 16.00 vs 10.00 " \
           "(ratio 1.60): MISSED" in out


def test_a_long_session_reports_memory_and_what_the_history_holds(capsys):
    from crowdcage_app.bench.cli import main
    from crowdcage_app.bench.session import session_target

    assert main(["--rows", "a", "--session", "6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (figures,) = data["sessions"]
    assert figures["row"] == "a" and figures["gestures"] == 6
    assert figures["peak_rss_mb"] >= figures["first_peak_rss_mb"] > 0
    assert figures["history_steps"] == 7 and figures["history_mb"] > 0    # lasso + 6 drags
    assert data["targets"] == []                  # the target is on row d, 1,000 gestures
    target = session_target({**figures, "row": "d", "growth_mb": 2000.0})
    assert not target["met"] and target["limit"] == 1536.0


def test_simulation_figure_counts_agent_seconds_per_second(tmp_path, capsys):
    scenario = {"walkable": [[0, 0], [12, 0], [12, 4], [0, 4]],
                "groups": [{"count": 6, "area": [[1, 1], [3, 1], [3, 3], [1, 3]],
                            "exit": [[11, 0], [12, 0], [12, 4], [11, 4]]}], "seconds": 20}
    path = tmp_path / "small.json"
    path.write_text(json.dumps(scenario))
    assert cli.main(["--json", "--rows", "none", "--collision-radius", "0", "--repeat", "2",
                     "--simulation", str(path)]) == 0
    figures = json.loads(capsys.readouterr().out)["simulation"]
    assert figures["agents"] == 6 and len(figures["simulation_runs_s"]) == 2
    assert 5 < figures["simulated_s"] < 20      # about 9 m at 1.34 m/s
    walked = figures["agent_seconds_per_s"] * figures["simulation_s"]
    assert 6 * 5 < walked <= 6 * figures["simulated_s"]
