"""``crowdcage simulate SCENARIO.json -o OUT.crowd``: generate the crowd to edit."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_simulate_parser(sub) -> None:
    """Add the ``simulate`` command to the sub-command parsers ``sub``."""
    from .scenario import MODELS

    p = sub.add_parser(
        "simulate", help="simulate a crowd with JuPedSim into a .crowd scene",
        description="Walk the groups of a scenario (JSON, see the README) through its "
                    f"walkable area with JuPedSim ({', '.join(MODELS)}) and write the "
                    "crowd as a scene.")
    p.add_argument("scenario", type=Path, help="scenario JSON file")
    p.add_argument("-o", "--output", type=Path, required=True, help="scene file to write")
    p.add_argument("-q", "--quiet", action="store_true", help="print neither progress nor notes")


def run_simulate(args: argparse.Namespace) -> int:
    """Run the scenario and write the scene; returns the exit status."""
    from ..scene.fileformat import save_scene
    from .run import simulate
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    live = not args.quiet and sys.stderr.isatty()

    def progress(done: float, total: float) -> None:
        print(f"\rsimulated {done:.0f} of {total:.0f} s", end="", file=sys.stderr, flush=True)

    started = time.perf_counter()
    scene, notes = simulate(scenario, progress=progress if live else None)
    if live:
        print(file=sys.stderr)
    save_scene(scene, args.output)
    if not args.quiet:
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        print(f"wrote {args.output}: {scene.n_characters} characters, {scene.n_points} points, "
              f"{scene.duration():.1f} s ({scenario.model}, simulated in "
              f"{time.perf_counter() - started:.1f} s)")
    return 0
