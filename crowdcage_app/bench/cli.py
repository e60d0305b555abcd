"""``crowdcage-bench``: timings on scenes of the paper's Table 2 sizes.

    crowdcage-bench [--json] [--rows a,b,c,d,e,f] [--repeat N] [--gui]

Each row's scene is built by :func:`crowdcage_app.bench.rows.bench_scene` (Table 2's
sizes, with interactions); every figure is the median over ``--repeat`` runs in this
one process (:mod:`crowdcage_app.bench.rows` says what each one measures), so
compare ratios within a run, not absolute times across machines.  Rows a-d by
default; e (2,306,000 points) and f (23,060,000) only when asked for: e needs a few
GB and minutes, f about 15 GB and a few minutes (without its temporal figures and the
Laplacian baseline, :data:`~crowdcage_app.bench.rows.SKIPPED`).

After the table, one line per performance target (DESIGN.md, issue 4): met or
missed, with the ratio of the figure to its limit.  ``--json`` prints one JSON
object, ``{"repeat": N, "rows": [...], "targets": [...]}``, and nothing else.

Then the collision figure: ``collision_ms`` on ``sample_scenes/crossing.crowd`` at
``--collision-radius`` (0.5 m; 0 skips it) and, unless ``--no-crossing-1000``,
``collision_1000_ms`` on the 1,000-walker crossing made in memory and their ratio,
with a target line each (issue 16).

Then the simulation figure: the bundled corridor scenario walked by JuPedSim, as
agent-seconds simulated per second (``--simulation SCENARIO`` for another,
``--simulation none`` to skip it).

``--gui`` runs the GUI benchmark instead (``crowdcage_app.ui.bench_gui``, offscreen
Qt; loaded only then, so this module never imports Qt) on row d, or on each of
``--rows``, and prints its figures.
``--session N`` plays a long editing session of N drags + releases on each row
instead (:mod:`crowdcage_app.bench.session`: peak memory growth and what the undo
history holds).
Exit status: 0, or 2 for bad arguments or a GUI benchmark that is not available.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn, Sequence

from ..scene.samples import TABLE2
from .rows import bench_row

SAMPLE_SCENES = Path(__file__).resolve().parents[2] / "sample_scenes"
SCENARIOS = SAMPLE_SCENES / "scenarios"
DEFAULT_ROWS = ("a", "b", "c", "d")
GUI_ROW = "d"       # the GUI benchmark's row unless --rows names others
DEFAULT_REPEAT = 20
#: Most runs of the collision figure (at r = 0.5 each takes tens of seconds: the
#: walkers plan their pace and lanes; at 0.3 about a second).
COLLISION_REPEAT = 3
#: Issue 16: the 100-walker crossing at most this (ms), the 1,000-walker one at most
#: this many times that.
COLLISION_LIMIT_MS = 500.0
COLLISION_SCALING = 10.0
#: Row (f), issue 16: the peak memory of editing it (MiB) and the lasso of everyone (ms).
PEAK_LIMIT_MB = 12 * 1024.0
LASSO_LIMIT_MS = 10_000.0
PROG = "crowdcage-bench"


class _Parser(argparse.ArgumentParser):
    """Errors as one line on stderr, exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{PROG}: error: {message}", file=sys.stderr)
        sys.exit(2)


def targets(results: Sequence[dict]) -> list[dict]:
    """The performance targets that apply to the rows in ``results``.

    Row (d): ``frame_ms <= 2 floor_ms + 1``, ``laplacian_ms >= 50 frame_ms``,
    ``snapback_ms <= 10 frame_ms`` and ``temporal_snapback_ms < 1``; row (e):
    ``frame_ms <= 33`` and a save with its cage at most 1.5 times the save of the same
    scene without it (``save_cage_ratio``, the two saved in alternation); row (f),
    issue 16: ``frame_ms <= 2 floor_t32_ms + 1`` (its bare float32 floor),
    ``peak_rss_mb`` at most :data:`PEAK_LIMIT_MB` (12 GiB) and the lasso of everyone
    (``lasso_ms``) at most :data:`LASSO_LIMIT_MS`.  Rows a-c have none (on them a frame
    is well under a millisecond, and the snapback costs what it costs for their cage
    size).

    Returns
    -------
    list of dict
        ``row``, ``target`` (text), ``value``, ``limit``, ``ratio`` (value / limit; for
        the Laplacian's lower bound, limit / value, so that <= 1 is always met) and
        ``met``.
    """
    out = []

    def check(r: dict, text: str, value: float, limit: float, at_most: bool = True,
              strict: bool = False) -> None:
        if at_most:
            met = value < limit if strict else value <= limit
            ratio = value / limit
        else:
            met, ratio = value >= limit, limit / value
        out.append({"row": r["row"], "target": text, "value": value, "limit": limit,
                    "ratio": ratio, "met": bool(met)})

    for r in results:
        frame = r["frame_ms"]
        if r["row"] == "f":
            check(r, "frame_ms <= 2 * floor_t32_ms + 1", frame, 2 * r["floor_t32_ms"] + 1)
            check(r, f"peak_rss_mb <= {PEAK_LIMIT_MB:.0f} (12 GiB)", r["peak_rss_mb"],
                  PEAK_LIMIT_MB)
            check(r, f"lasso_ms <= {LASSO_LIMIT_MS:.0f}", r["lasso_ms"], LASSO_LIMIT_MS)
        if r["row"] == "e":
            check(r, "frame_ms <= 33", frame, 33.0)
            if "save_cage_ratio" in r:
                check(r, "save_cage_ms <= 1.5 * save_bare_ms", r["save_cage_ratio"], 1.5)
        if r["row"] != "d":
            continue
        check(r, "frame_ms <= 2 * floor_ms + 1", frame, 2 * r["floor_ms"] + 1)
        check(r, "laplacian_ms >= 50 * frame_ms", r["laplacian_ms"], 50 * frame, at_most=False)
        check(r, "snapback_ms <= 10 * frame_ms", r["snapback_ms"], 10 * frame)
        check(r, "temporal_snapback_ms < 1", r["temporal_snapback_ms"], 1.0, strict=True)
    return out


#: Columns of the plain-text table (the JSON has every figure).
COLUMNS = ("characters", "points", "cage_vertices", "lasso_ms", "begin_ms", "solve_ms",
           "update_ms", "frame_ms", "floor_ms", "floor_t_ms", "floor_t32_ms", "snapback_ms",
           "temporal_snapback_ms", "temporal_qp_ms", "laplacian_ms", "laplacian_prefactored_ms",
           "save_ms", "load_ms", "peak_rss_mb", "lasso_peak_rss_mb", "drag_peak_rss_mb",
           "bench_peak_rss_mb")


def _table(results: Sequence[dict]) -> str:
    width = max(len(k) for k in COLUMNS)
    lines = [f"{'':<{width}} " + " ".join(f"{r['row']:>10}" for r in results)]
    for key in COLUMNS:
        cells = []
        for r in results:
            v = r.get(key, "-")        # "-": not measured on this row (rows.SKIPPED)
            cells.append(f"{v:>10.2f}" if isinstance(v, float) else f"{v!s:>10}")
        lines.append(f"{key:<{width}} " + " ".join(cells))
    lines.append(f"{'snapback_method':<{width}} "
                 + " ".join(f"{r['snapback_method']:>10}" for r in results))
    lines.append(f"{'temporal_method':<{width}} "
                 + " ".join(f"{r.get('temporal_snapback_method', '-'):>10}" for r in results))
    return "\n".join(lines)


def _target_line(t: dict) -> str:
    verdict = "met" if t["met"] else "MISSED"
    return (f"target row {t['row']}: {t['target']}: {t['value']:.2f} vs {t['limit']:.2f} "
            f"(ratio {t['ratio']:.2f}): {verdict}")


def _collisions(radius: float, repeat: int, large: bool) -> dict:
    """``collision_ms`` on the crossing sample, the median of up to
    :data:`COLLISION_REPEAT` runs, and its target (at most
    :data:`COLLISION_LIMIT_MS`, none left); with ``large`` also ``collision_1000_ms``
    on :func:`~crowdcage_app.scene.samples.crossing_1000` (one run, its figures in
    ``crossing_1000``) and its target: at most :data:`COLLISION_SCALING` times the
    100-walker figure, none left.  ``targets`` lists them."""
    from ..edit.collision_edit import bench_collisions
    from ..scene.samples import crossing_1000

    figures = bench_collisions(SAMPLE_SCENES / "crossing.crowd", radius=radius,
                               repeat=min(repeat, COLLISION_REPEAT))
    figures["radius"] = radius
    small = figures["collision_ms"]
    met = small <= COLLISION_LIMIT_MS and figures["pairs_closer_than_r_after"] == 0
    figures["targets"] = [{"row": "crossing",
                           "target": f"collision_ms <= {COLLISION_LIMIT_MS:.0f} with no pair "
                                     f"closer than r", "value": small,
                           "limit": COLLISION_LIMIT_MS, "ratio": small / COLLISION_LIMIT_MS,
                           "met": bool(met)}]
    if large:
        big = bench_collisions(crossing_1000(), radius=radius, repeat=1)
        figures["crossing_1000"] = big
        figures["collision_1000_ms"] = big["collision_ms"]
        figures["collision_scaling"] = scaling = big["collision_ms"] / small
        met = scaling <= COLLISION_SCALING and big["pairs_closer_than_r_after"] == 0
        figures["targets"].append({
            "row": "crossing_1000",
            "target": f"collision_1000_ms / collision_ms <= {COLLISION_SCALING:g} with no pair "
                      f"closer than r", "value": scaling, "limit": COLLISION_SCALING,
            "ratio": scaling / COLLISION_SCALING, "met": bool(met)})
    return figures


def run_gui(rows: Sequence[str], repeat: int | None, as_json: bool) -> int:
    """The GUI benchmark on each row, imported here only (it needs Qt); 2 if it is not
    available.  One row prints its figures; several, one block (JSON: ``{"rows": [...]}``)
    each."""
    try:
        from ..ui.bench_gui import run_gui_bench
    except ImportError as exc:
        print(f"{PROG}: error: --gui needs crowdcage_app.ui.bench_gui and Qt, which are not "
              f"available ({exc})", file=sys.stderr)
        return 2
    options = {} if repeat is None else {"repeat": repeat}
    results = []
    for row in rows:
        results.append(run_gui_bench(row=row, **options))
        if not as_json:
            for key, value in results[-1].items():
                if key != "targets":
                    print(f"{key}: {value:.2f}" if isinstance(value, float)
                          else f"{key}: {value}", flush=True)
            for target in results[-1].get("targets", ()):
                print(_target_line(target), flush=True)
    if as_json:
        print(json.dumps(results[0] if len(results) == 1 else {"rows": results}, indent=1))
    return 0


def run_session(rows: Sequence[str], gestures: int, as_json: bool) -> int:
    """:func:`~crowdcage_app.bench.session.long_session` on each row, and the growth
    target on row (d) for sessions of at least 1,000 gestures."""
    from .session import long_session, session_target

    results, checks = [], []
    for row in rows:
        figures = long_session(row, gestures)
        results.append(figures)
        if row == "d" and gestures >= 1000:
            checks.append(session_target(figures))
        if not as_json:
            print(" ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in figures.items()), flush=True)
    if as_json:
        print(json.dumps({"sessions": results, "targets": checks}, indent=1))
    else:
        for t in checks:
            print(_target_line(t))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", default=None,
                        help="comma-separated Table 2 rows out of a,b,c,d,e,f (default "
                             "a,b,c,d; with --gui, d); 'none' for the collision figure alone")
    parser.add_argument("--repeat", type=int, default=None,
                        help=f"runs per figure, the median is reported (default {DEFAULT_REPEAT}; "
                             f"with --gui the GUI benchmark's own default)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--collision-radius", type=float, default=0.5, metavar="R",
                        help="radius of the collision figure on sample_scenes/crossing.crowd "
                             "(default 0.5 m; 0 skips it)")
    parser.add_argument("--crossing-1000", action=argparse.BooleanOptionalAction, default=True,
                        help="with the collision figure, also the 1,000-walker crossing (made "
                             "in memory, one run of minutes) and the scaling ratio "
                             "(default: yes)")
    parser.add_argument("--simulation", default=str(SCENARIOS / "corridor.json"),
                        metavar="SCENARIO",
                        help="scenario of the simulation figure (default: the bundled "
                             "corridor; 'none' skips it)")
    parser.add_argument("--gui", action="store_true",
                        help="run the GUI benchmark (offscreen Qt) instead of the rows")
    parser.add_argument("--session", type=int, default=None, metavar="N",
                        help="instead of the rows' figures, N drags + releases on each row "
                             "(1..100000): peak memory growth and the undo history")
    args = parser.parse_args(argv)
    if args.rows is None:
        args.rows = GUI_ROW if args.gui else ",".join(DEFAULT_ROWS)
    rows = [] if args.rows.strip() == "none" else [r.strip() for r in args.rows.split(",")
                                                    if r.strip()]
    unknown = [r for r in rows if r not in TABLE2]
    if not rows and args.rows.strip() != "none":
        parser.error("--rows: no row given (use 'none' for the collision figure alone)")
    simulate = args.simulation.strip() != "none"
    if not rows and args.collision_radius <= 0 and not simulate and not args.gui:
        parser.error("--rows none with --collision-radius 0 and --simulation none: "
                     "nothing to measure")
    if simulate and not args.gui and args.session is None:
        from ..scene.model import SceneError
        from ..simulate.scenario import load_scenario

        try:
            load_scenario(args.simulation)
        except SceneError as exc:
            parser.error(f"--simulation: {exc}")
    if unknown:
        parser.error(f"unknown row {unknown[0]!r} (rows are {','.join(TABLE2)})")
    if args.repeat is not None and args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")
    if args.gui:
        if not rows:
            parser.error("--gui needs at least one row")
        return run_gui(rows, args.repeat, args.json)
    if args.session is not None:
        if not 1 <= args.session <= 100_000 or not rows:
            parser.error(f"--session must be in 1..100000 with at least one row, got {args.session}")
        return run_session(rows, args.session, args.json)
    repeat = DEFAULT_REPEAT if args.repeat is None else args.repeat
    results = []
    for row in rows:
        results.append(bench_row(row, repeat))
        if not args.json:
            print(f"row {row} done", file=sys.stderr, flush=True)
    checks = targets(results)
    collisions = None
    if args.collision_radius > 0:
        collisions = _collisions(args.collision_radius, repeat, args.crossing_1000)
        checks.extend(collisions.pop("targets"))
    simulation = None
    if simulate:
        from .simulation import bench_simulation

        simulation = bench_simulation(args.simulation, repeat)
    if args.json:
        print(json.dumps({"repeat": repeat, "rows": results, "collisions": collisions,
                          "simulation": simulation, "targets": checks}, indent=1))
        return 0
    if results:
        print(_table(results))
    if collisions is not None:
        print(f"collisions on crossing.crowd at r = {collisions['radius']} m: "
              f"{collisions['collision_ms']:.0f} ms, pairs closer than r "
              f"{collisions['pairs_closer_than_r_before']} -> "
              f"{collisions['pairs_closer_than_r_after']}")
        if "crossing_1000" in collisions:
            big = collisions["crossing_1000"]
            print(f"collisions on the 1,000-walker crossing: {big['collision_ms']:.0f} ms "
                  f"({collisions['collision_scaling']:.1f} x), pairs closer than r "
                  f"{big['pairs_closer_than_r_before']} -> {big['pairs_closer_than_r_after']}, "
                  f"paths moved up to {big['deviation_max_m']:.2f} m, {big['waiting']} wait "
                  f"up to {big['wait_max_s']:.1f} s")
    if simulation is not None:
        print(f"simulation of {Path(simulation['scenario']).name} ({simulation['model']}): "
              f"{simulation['agents']} agents, {simulation['simulated_s']:.1f} s in "
              f"{simulation['simulation_s']:.2f} s: "
              f"{simulation['agent_seconds_per_s']:.0f} agent-seconds per second")
    for t in checks:
        print(_target_line(t))
    if not checks:
        print("targets: none for these rows (they are on rows d, e and f)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
