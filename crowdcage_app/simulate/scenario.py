"""A simulation scenario: its JSON fields, their ranges, and the geometry checks.

The fields are the contract of ``crowdcage simulate`` (README, "Simulate a crowd")::

    {"walkable": [[x, y], ...] or a WKT polygon,
     "obstacles": [[[x, y], ...], ...],
     "groups": [{"count": N, "area": [[x, y], ...], "exit": [[x, y], ...],
                 "waypoints": [[x, y], ...], "speed": 1.34, "radius": 0.2, "start": 0.0}],
     "model": "collision_free_speed", "fps": 10, "seconds": 120, "seed": 1}

:func:`parse_scenario` checks every field and the geometry a run needs (each group's
area inside the free walkable area, its waypoints and exit reachable from it by walkers
of its radius) before anything runs, so that a bad scenario gets one line naming the
field, what is wrong and the allowed range, and no file is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from ..scene.limits import COORDINATE_LIMIT, InputError, json_loads
from ..scene.obstacle_io import polygon_from_wkt

MODELS = ("collision_free_speed", "social_force", "generalized_centrifugal_force",
          "anticipation_velocity")
#: Frames per second written.
FPS = (1.0, 100.0)
#: Simulated seconds.
SECONDS = (0.1, 3600.0)
#: Walkers in one group, and in the whole scenario.
COUNT = (1, 20_000)
#: Desired walking speed, m/s.
SPEED = (0.1, 5.0)
#: Walker radius, m.
RADIUS = (0.05, 1.0)
#: Seed of the walkers' placement.
SEED = (0, 2**32 - 1)
#: Vertices of one polygon.
POLYGON_VERTICES = (3, 10_000)
#: Trajectory rows a run may write (walkers x frames): the JuPedSim importer's limit.
MAX_ROWS = 50_000_000
#: A waypoint counts as reached within this distance, m.
WAYPOINT_DISTANCE = 1.0
#: Slack of the containment checks, m (coordinates typed to the centimetre).
TOLERANCE = 1e-6

FIELDS = ("walkable", "obstacles", "groups", "model", "fps", "seconds", "seed")
GROUP_FIELDS = ("count", "area", "exit", "waypoints", "speed", "radius", "start")


class ScenarioError(InputError):
    """A scenario cannot run; the message names the field and its allowed range."""


@dataclass(frozen=True)
class Group:
    """Walkers placed in one area, walking through waypoints to one exit.

    Attributes
    ----------
    count : int
    area, exit : shapely.Polygon
    waypoints : (w, 2) float64
    speed, radius, start : float
        Desired speed (m/s), radius (m) and the time they enter (s).
    """

    count: int
    area: shapely.Polygon
    exit: shapely.Polygon
    waypoints: np.ndarray
    speed: float
    radius: float
    start: float


@dataclass(frozen=True)
class Scenario:
    """A checked scenario.

    Attributes
    ----------
    walkable : shapely.Polygon
        Where walkers may be, obstacles cut out as holes.
    groups : list of Group
    model : str
        One of :data:`MODELS`.
    fps, seconds : float
    seed : int
    source : dict
        The scenario as given (JSON), kept in the scene's metadata.
    label : str
        What error messages call it (``scenario PATH``).
    """

    walkable: shapely.Polygon
    groups: list[Group]
    model: str
    fps: float
    seconds: float
    seed: int
    source: dict
    label: str = "scenario"


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario JSON file."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {path}: {exc.strerror or exc}") from None
    try:
        data = json_loads(raw, f"scenario {path}")
    except (ValueError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario {path}: not valid JSON ({exc})") from None
    return parse_scenario(data, f"scenario {path}")


def parse_scenario(data: Any, what: str = "scenario") -> Scenario:
    """Check a scenario given as parsed JSON.

    Raises
    ------
    ScenarioError
        One line naming the field (``groups[1].area``) and its allowed range.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{what}: expected a JSON object with fields {', '.join(FIELDS)}")
    _known(data, FIELDS, what)
    for required in ("walkable", "groups"):
        if required not in data:
            raise ScenarioError(f"{what}: the field {required!r} is missing")
    model = data.get("model", MODELS[0])
    if model not in MODELS:
        raise ScenarioError(f"{what}: model must be one of {', '.join(MODELS)}, got {model!r}")
    fps = _number(data.get("fps", 10), f"{what}: fps", FPS)
    seconds = _number(data.get("seconds", 120), f"{what}: seconds", SECONDS)
    seed = _integer(data.get("seed", 1), f"{what}: seed", SEED)
    walkable = _walkable(data["walkable"], data.get("obstacles", []), what)
    groups_data = data["groups"]
    if not isinstance(groups_data, list) or not groups_data:
        raise ScenarioError(f"{what}: groups must be a non-empty list of groups")
    groups = [_group(g, f"{what}: groups[{i}]", walkable, seconds)
              for i, g in enumerate(groups_data)]
    total = sum(g.count for g in groups)
    if total > COUNT[1]:
        raise ScenarioError(f"{what}: {total} walkers in all; at most {COUNT[1]} allowed")
    rows = total * (seconds * fps + 1)
    if rows > MAX_ROWS:
        raise ScenarioError(f"{what}: {total} walkers for {seconds:g} s at {fps:g} fps write "
                            f"up to {rows:.3g} rows; at most {MAX_ROWS} allowed (fewer "
                            f"walkers, seconds or fps)")
    return Scenario(walkable, groups, model, fps, seconds, seed, data, what)


def _known(data: dict, fields: tuple[str, ...], what: str) -> None:
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ScenarioError(f"{what}: unknown field {unknown[0]!r}; the fields are "
                            f"{', '.join(fields)}")


def _number(value: Any, what: str, limits: tuple[float, float]) -> float:
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not (low <= value <= high):
        raise ScenarioError(f"{what} must be a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def _integer(value: Any, what: str, limits: tuple[int, int]) -> int:
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, int) or not (low <= value <= high):
        raise ScenarioError(f"{what} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _points(value: Any, what: str, least: int) -> np.ndarray:
    """``value`` as finite (n, 2) float64 coordinates, ``least <= n``."""
    try:
        points = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        points = None
    if points is None or points.ndim != 2 or points.shape[1] != 2:
        raise ScenarioError(f"{what} must be a list of [x, y] points")
    if not (least <= len(points) <= POLYGON_VERTICES[1]):
        raise ScenarioError(f"{what} has {len(points)} points; "
                            f"{least} to {POLYGON_VERTICES[1]} allowed")
    if not np.isfinite(points).all() or np.abs(points).max() > COORDINATE_LIMIT:
        raise ScenarioError(f"{what}: coordinates must be finite numbers within "
                            f"+-{COORDINATE_LIMIT:g} m")
    return points


def _polygon(value: Any, what: str) -> shapely.Polygon:
    polygon = shapely.Polygon(_points(value, what, POLYGON_VERTICES[0]))
    return _valid(polygon, what)


def _valid(polygon: shapely.Polygon, what: str) -> shapely.Polygon:
    if not polygon.is_valid:
        reason = shapely.is_valid_reason(polygon)
        raise ScenarioError(f"{what} is not a simple polygon ({reason})")
    if polygon.area <= 0:
        raise ScenarioError(f"{what} has no area")
    return shapely.normalize(polygon)


def _walkable(value: Any, obstacles: Any, what: str) -> shapely.Polygon:
    if isinstance(value, str):
        try:
            area = polygon_from_wkt(value, f"{what}: walkable")
        except InputError as exc:
            raise ScenarioError(str(exc)) from None
        if not isinstance(area, shapely.Polygon):
            raise ScenarioError(f"{what}: walkable must be one POLYGON, got {area.geom_type}")
        _points(np.asarray(area.exterior.coords), f"{what}: walkable", POLYGON_VERTICES[0])
        area = _valid(area, f"{what}: walkable")
    else:
        area = _polygon(value, f"{what}: walkable")
    if not isinstance(obstacles, list):
        raise ScenarioError(f"{what}: obstacles must be a list of polygons")
    holes = [_polygon(o, f"{what}: obstacles[{i}]") for i, o in enumerate(obstacles)]
    free = area.difference(shapely.union_all(holes)) if holes else area
    if not isinstance(free, shapely.Polygon):
        parts = len(getattr(free, "geoms", []))
        raise ScenarioError(f"{what}: the obstacles split the walkable area into {parts} "
                            f"parts; JuPedSim needs one connected area")
    return free


def _group(data: Any, what: str, walkable: shapely.Polygon, seconds: float) -> Group:
    if not isinstance(data, dict):
        raise ScenarioError(f"{what}: expected an object with fields {', '.join(GROUP_FIELDS)}")
    _known(data, GROUP_FIELDS, what)
    for required in ("count", "area", "exit"):
        if required not in data:
            raise ScenarioError(f"{what}: the field {required!r} is missing")
    count = _integer(data["count"], f"{what}.count", COUNT)
    area = _polygon(data["area"], f"{what}.area")
    exit_ = _polygon(data["exit"], f"{what}.exit")
    waypoints = data.get("waypoints", [])
    waypoints = (_points(waypoints, f"{what}.waypoints", 1) if len(waypoints)
                 else np.zeros((0, 2)))
    speed = _number(data.get("speed", 1.34), f"{what}.speed", SPEED)
    radius = _number(data.get("radius", 0.2), f"{what}.radius", RADIUS)
    start = _number(data.get("start", 0.0), f"{what}.start", (0.0, seconds))
    inside = walkable.buffer(TOLERANCE)
    outside = area.difference(inside).area
    if outside > 0:
        raise ScenarioError(f"{what}.area lies {outside:.3g} m^2 outside the walkable area "
                            f"(or on an obstacle); it must lie inside it")
    if not inside.covers(exit_):
        raise ScenarioError(f"{what}.exit must lie inside the walkable area")
    for k, point in enumerate(waypoints):
        if not inside.covers(shapely.Point(point)):
            raise ScenarioError(f"{what}.waypoints[{k}] {point.tolist()} lies outside the "
                                f"walkable area")
    _reachable(walkable, area, exit_, waypoints, radius, what)
    return Group(count, area, exit_, waypoints, speed, radius, start)


def _reachable(walkable: shapely.Polygon, area: shapely.Polygon, exit_: shapely.Polygon,
               waypoints: np.ndarray, radius: float, what: str) -> None:
    """Whether walkers of ``radius`` can walk from ``area`` through the waypoints to
    the exit: the centres move in the walkable area shrunk by the radius, so every place
    they go must touch the same connected part of it as the area."""
    shrunk = walkable.buffer(-radius)
    parts = [p for p in getattr(shrunk, "geoms", [shrunk]) if not p.is_empty]
    homes = [p for p in parts if p.intersects(area)]
    if not homes:
        raise ScenarioError(f"{what}.area has no room for walkers of radius {radius:g} m")
    for home in homes:
        if home.intersection(area).area <= 0:
            continue
        targets = [(f"waypoints[{k}]", shapely.Point(p).buffer(WAYPOINT_DISTANCE))
                   for k, p in enumerate(waypoints)] + [("exit", exit_)]
        for name, target in targets:
            if not home.intersects(target):
                raise ScenarioError(
                    f"{what}.{name} cannot be reached from the group's area by walkers of "
                    f"radius {radius:g} m (an obstacle, or a passage narrower than "
                    f"{2 * radius:g} m, is in the way)")


def frame_step(fps: float) -> tuple[float, int]:
    """JuPedSim's time step and the steps per written frame: at most 0.01 s a step, and
    a whole number of steps per frame so that frame ``k`` is at ``k / fps`` exactly."""
    steps = math.ceil(1.0 / (fps * 0.01) - 1e-9)
    return 1.0 / (fps * steps), steps
