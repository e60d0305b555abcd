"""Run a scenario in JuPedSim and read the run back as a scene.

JuPedSim writes the run with its own ``SqliteTrajectoryWriter`` into a temporary file,
read back by :func:`crowdcage_app.scene.jupedsim_import.read_jupedsim`: a simulated
crowd is exactly what importing that run gives (one character per agent, its path at
the scenario's fps, the obstacles as scene obstacles and the walkable outline as walls).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..scene.jupedsim_import import read_jupedsim
from ..scene.model import Scene, SceneError
from ..scene.validate import validate
from .scenario import WAYPOINT_DISTANCE, Group, Scenario, ScenarioError, frame_step

#: Gap kept between placed walkers and from the area's edge, beyond their radii (m).
PLACEMENT_GAP = 0.05


class SimulationCancelled(SceneError):
    """The user stopped the run; nothing was written."""


class SimulationFailed(SceneError):
    """JuPedSim stopped with an error partway; nothing was written."""


def simulate(scenario: Scenario, progress: Callable[[float, float], None] | None = None,
             cancelled: Callable[[], bool] | None = None) -> tuple[Scene, list[str]]:
    """The crowd ``scenario`` describes, walked by JuPedSim.

    Parameters
    ----------
    scenario : Scenario
    progress : callable, optional
        ``progress(simulated_s, total_s)``, called once a simulated second.
    cancelled : callable, optional
        Polled once a written frame; when it returns True the run stops and
        :class:`SimulationCancelled` is raised.

    Returns
    -------
    scene : Scene
        Validated; ``metadata["scenario"]`` holds the scenario as given.
    notes : list of str
        What the run says of itself: walkers that had not arrived when time ran out.

    Raises
    ------
    ScenarioError
        A group does not fit its area.
    SimulationCancelled, SimulationFailed
    """
    import jupedsim as jps

    positions = [_placement(g, scenario.seed + i, f"{scenario.label}: groups[{i}]")
                 for i, g in enumerate(scenario.groups)]
    dt, steps = frame_step(scenario.fps)
    with tempfile.TemporaryDirectory(prefix="crowdcage-sim-") as folder:
        run = Path(folder) / "run.sqlite"
        walkers, left = _walk(jps, scenario, positions, dt, steps, run, progress, cancelled)
        scene, _ = read_jupedsim(run)
    _name_walkers(scene, walkers)
    validate(scene)
    scene.metadata = {**scene.metadata, "scenario": scenario.source,
                      "simulator": f"jupedsim {jps.__version__}, {scenario.model}"}
    notes = [f"{left} walkers had not reached their exit at {scenario.seconds:g} s"] if left else []
    return scene, notes


def _placement(group: Group, seed: int, what: str) -> list[tuple[float, float]]:
    """Start positions: ``count`` points in the area, walkers apart and inside it."""
    from jupedsim import AgentNumberError, distribute_by_number

    try:
        return distribute_by_number(
            polygon=group.area, number_of_agents=group.count,
            distance_to_agents=2 * group.radius + PLACEMENT_GAP,
            distance_to_polygon=group.radius + PLACEMENT_GAP, seed=seed)
    except AgentNumberError:
        raise ScenarioError(
            f"{what}: {group.count} walkers of radius {group.radius:g} m do not fit in its "
            f"area of {group.area.area:.3g} m^2 (fewer walkers or a larger area)") from None


def _walk(jps, scenario: Scenario, positions: list, dt: float, steps: int, run: Path,
          progress, cancelled) -> tuple[dict[int, tuple[int, int]], int]:
    """Iterate until everyone has left or time is up.

    Returns the group and place in it of each JuPedSim agent id, and the walkers still
    in at the end.
    """
    writer = jps.SqliteTrajectoryWriter(output_file=run, every_nth_frame=steps)
    sim = jps.Simulation(model=_model(jps, scenario), geometry=scenario.walkable, dt=dt,
                         trajectory_writer=writer)
    journeys = [_journey(jps, sim, g) for g in scenario.groups]
    waiting = sorted(range(len(scenario.groups)), key=lambda i: scenario.groups[i].start)
    iterations = round(scenario.seconds / dt)
    reported = -1
    walkers: dict[int, tuple[int, int]] = {}
    for iteration in range(iterations + 1):
        now = iteration * dt
        while waiting and scenario.groups[waiting[0]].start <= now + dt / 2:
            i = waiting.pop(0)
            walkers.update(_add_group(jps, sim, scenario, i, positions[i], journeys[i]))
        if not waiting and sim.agent_count() == 0:
            break
        if iteration % steps == 0 and cancelled is not None and cancelled():
            raise SimulationCancelled("simulation cancelled; nothing was written")
        if progress is not None and int(now) > reported:
            reported = int(now)
            progress(now, scenario.seconds)
        if iteration < iterations:
            try:
                sim.iterate()
            except RuntimeError as exc:
                raise SimulationFailed(f"JuPedSim stopped at {now:.2f} s: {exc} (try another "
                                       f"model, fewer walkers or wider passages)") from None
    left = sim.agent_count()
    # The writer holds up to 100 frames in memory until it is closed.
    writer.close()
    return walkers, left


def _model(jps, scenario: Scenario):
    return {"collision_free_speed": jps.CollisionFreeSpeedModel,
            "social_force": jps.SocialForceModel,
            "generalized_centrifugal_force": jps.GeneralizedCentrifugalForceModel,
            "anticipation_velocity": lambda: jps.AnticipationVelocityModel(
                rng_seed=scenario.seed)}[scenario.model]()


def _journey(jps, sim, group: Group) -> tuple[int, int]:
    """The group's journey id and first stage: its waypoints in order, then its exit."""
    stages = [sim.add_waypoint_stage(tuple(p), WAYPOINT_DISTANCE) for p in group.waypoints]
    stages.append(sim.add_exit_stage(group.exit))
    journey = jps.JourneyDescription(stages)
    for here, after in zip(stages[:-1], stages[1:]):
        journey.set_transition_for_stage(here, jps.Transition.create_fixed_transition(after))
    return sim.add_journey(journey), stages[0]


def _add_group(jps, sim, scenario: Scenario, index: int, positions: list,
               journey: tuple[int, int]) -> dict[int, tuple[int, int]]:
    """Put the group's walkers in; their agent ids, each with ``(index, place)``."""
    group = scenario.groups[index]
    journey_id, stage_id = journey
    added = {}
    for place, position in enumerate(positions):
        try:
            agent = sim.add_agent(_agent(jps, scenario.model, group, position, journey_id,
                                         stage_id))
        except RuntimeError as exc:  # e.g. placed onto a walker already there
            raise ScenarioError(f"{scenario.label}: groups[{index}]: JuPedSim refused a walker at "
                                f"{np.round(position, 3).tolist()} ({exc})") from None
        added[int(agent)] = (index, place)
    return added


def _name_walkers(scene: Scene, walkers: dict[int, tuple[int, int]]) -> None:
    """Ids 0, 1, ... in the order the walkers entered, named ``g<group>.<place>``.

    JuPedSim's agent ids count on across the runs of one process, so the same scenario
    would otherwise give other ids each time it runs.
    """
    entered = sorted(walkers)
    order = np.searchsorted(entered, scene.ids)
    scene.ids = order.astype(np.int64)
    scene.names = [f"g{walkers[entered[k]][0]}.{walkers[entered[k]][1]}" for k in order]


def _agent(jps, model: str, group: Group, position, journey_id: int, stage_id: int):
    """The model's agent parameters for one walker of ``group``."""
    common = dict(position=tuple(position), journey_id=journey_id, stage_id=stage_id,
                  desired_speed=group.speed)
    if model == "collision_free_speed":
        return jps.CollisionFreeSpeedModelAgentParameters(radius=group.radius, **common)
    if model == "anticipation_velocity":
        return jps.AnticipationVelocityModelAgentParameters(radius=group.radius, **common)
    if model == "social_force":
        return jps.SocialForceModelAgentParameters(radius=group.radius, **common)
    # The generalised centrifugal force model's walkers are ellipses that narrow as they
    # speed up: ``radius`` is their half width at walking speed and half length at rest
    # (JuPedSim's defaults for 0.2 m).
    return jps.GeneralizedCentrifugalForceModelAgentParameters(
        a_min=group.radius, b_min=group.radius, b_max=2 * group.radius, **common)
