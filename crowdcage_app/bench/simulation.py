"""The simulation figure: how fast JuPedSim walks a scenario into a scene."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

#: Most runs of the simulation figure (the bundled corridor takes seconds).
SIMULATION_REPEAT = 3


def bench_simulation(path: str | Path, repeat: int = 1) -> dict[str, Any]:
    """Time :func:`crowdcage_app.simulate.run.simulate` on a scenario file.

    Returns
    -------
    dict
        ``simulation_s`` (median wall time of a run, scene included),
        ``simulation_runs_s``, ``agents``, ``simulated_s`` (the run's last frame time),
        ``points``, and ``agent_seconds_per_s``: agents times the seconds each walked,
        per second of wall time (the median run's).
    """
    from ..simulate.run import simulate
    from ..simulate.scenario import load_scenario

    scenario = load_scenario(path)
    runs = []
    for _ in range(max(1, min(int(repeat), SIMULATION_REPEAT))):
        start = time.perf_counter()
        scene, _ = simulate(scenario)
        runs.append(time.perf_counter() - start)
    wall = statistics.median(runs)
    walked = float(sum(scene.times[b - 1] - scene.times[a]
                       for a, b in zip(scene.offsets[:-1], scene.offsets[1:])))
    return {"scenario": str(path), "model": scenario.model, "agents": scene.n_characters,
            "simulated_s": scene.duration(), "points": scene.n_points,
            "simulation_s": wall, "simulation_runs_s": runs,
            "agent_seconds_per_s": walked / wall}
