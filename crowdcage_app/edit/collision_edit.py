"""Collision avoidance on a scene (section 6): the edit-layer entry points.

:func:`avoid_collisions` and :func:`resolve_cage_overlap` never change the scene: they
return new ``points (P, 2)`` and ``times (P,)`` and a JSON-able report, and the session
turns them into one undoable step (:class:`~crowdcage_app.edit.commands.ReplacePaths`).  The algorithm lives in
:mod:`crowdcage_app.solve.collision_resolve` (relaxation) and
:mod:`crowdcage_app.solve.collision_detect` (detection).

Cages enclosing moved points keep mean value coordinates of the old positions; the
report lists them (``"stale_cages"``) so the session can rebuild them.
"""

from __future__ import annotations

import math
import numbers
import statistics
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..scene.limits import COLLISION_RADIUS, MAX_ITERATIONS
from ..scene.model import Scene
from ..solve.collision_detect import Collisions, CollisionError, ObstacleField, expand_ranges
from ..solve.collision_resolve import (CLEARED, NONE, SPATIAL, STRATEGIES, TEMPORAL, YIELD,
                                       Handled, RelaxLog, RelaxParams, relax)
from ..solve.collision_zipper import ZipperParams

__all__ = ["Cancelled", "CollisionError", "avoid_collisions",
           "bench_collisions", "resolve_cage_overlap"]

_OUTCOME = {SPATIAL: "spatial", TEMPORAL: "temporal", NONE: "none", CLEARED: "cleared",
            YIELD: "yield"}
#: ``auto`` keeps a push-only result that moves no point farther than this (metres).
MAX_PUSH = 1.5
#: ``auto``'s price of a second of waiting, against 1 for a metre of side-step (per second).
WAIT_COST = 1.0
#: The range of ``wait_cost``.
WAIT_COST_RANGE = (0.01, 100.0)
#: Longest wait the walkers' plans may give on a second try, made only when the first
#: (``ZipperParams.max_wait``) leaves collisions the cages cannot part: longer waits
#: leave fewer collisions to part, and the try that leaves fewer is kept.
RETRY_MAX_WAIT = 4.0
#: What to do with the cages of an overlap afterwards (the session builds them).
KEEP = ("original", "merged")


class Cancelled(Exception):
    """``cancel()`` returned True: the work stopped and nothing changed."""


def avoid_collisions(scene: Scene, radius: float, max_iterations: int = 50,
                     obstacles_only: bool = False, strategy: str = "auto",
                     progress: Callable[[int, int], None] | None = None,
                     cancel: Callable[[], bool] | None = None, max_push: float = MAX_PUSH,
                     wait_cost: float = WAIT_COST
                     ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Resolve collisions between characters and with obstacles, without touching ``scene``.

    Parameters
    ----------
    scene : Scene
        Read only.
    radius : float
        Metres, > 0: characters closer than this collide, and characters keep this
        far from obstacles.
    max_iterations : int
        >= 1; what is left after that many is reported.
    obstacles_only : bool
        Only push characters out of obstacles (collisions are still reported).
    strategy : {"auto", "spatial", "temporal"}
        Per collision: local cages (the paper), a local slow-down (time warp), or
        ``auto``: pushing alone when that clears every collision with no point moved
        more than ``max_push``, so that nobody waits; else walkers may also wait (see
        :mod:`crowdcage_app.solve.collision_resolve`).
    progress : callable, optional
        ``progress(done, total)``, called before every iteration and once at the end.
    cancel : callable, optional
        Polled before every iteration; True aborts with :class:`Cancelled`.
    max_push : float
        Metres, >= 0 (``inf``: any push that clears): see ``strategy``.
    wait_cost : float
        In :data:`WAIT_COST_RANGE`: when walkers plan their pace and lanes
        (:mod:`crowdcage_app.solve.collision_zipper`), the price of a second of waiting
        per second, against 1 for a metre of side-step per second.

    Returns
    -------
    points : (P, 2) float64
    times : (P,) float64
        Equal to ``scene.times`` unless a time warp was chosen.
    report : dict
        See :func:`_report`.

    Raises
    ------
    CollisionError
        A bad parameter (one line, before any work).
    Cancelled
    """
    _check(scene, radius, max_iterations, strategy, max_push, wait_cost)
    return _run(scene, float(radius), int(max_iterations), obstacles_only, strategy,
                None, None, progress, cancel, float(max_push), float(wait_cost))


def resolve_cage_overlap(scene: Scene, cage_ids: Sequence[str], radius: float,
                         max_iterations: int = 50, strategy: str = "spatial",
                         keep: str = "original",
                         progress: Callable[[int, int], None] | None = None,
                         cancel: Callable[[], bool] | None = None, max_push: float = MAX_PUSH,
                         wait_cost: float = WAIT_COST
                         ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Resolve the collisions between the characters of cages laid over each other.

    The same detection and relaxation as :func:`avoid_collisions`, restricted to the
    characters with points in the given spatial cages, moving only those points and
    each by at most its cage padding weight (so paths stay continuous where they
    leave a cage).

    Parameters
    ----------
    scene : Scene
        Read only.
    cage_ids : sequence of str
        At least two spatial cages of the scene.
    radius, max_iterations, strategy, progress, cancel, max_push, wait_cost
        As :func:`avoid_collisions`.
    keep : {"original", "merged"}
        For further editing afterwards: rebuild the original cages around their moved
        points, or build one new cage around all of them.

    Returns
    -------
    points, times, report
        As :func:`avoid_collisions`; ``report["cages"]`` holds ``keep``, the
        ``cage_ids`` and the ascending ``point_indices`` of all their points (what a
        merged cage encloses).
    """
    _check(scene, radius, max_iterations, strategy, max_push, wait_cost)
    if keep not in KEEP:
        raise CollisionError(f"keep: {keep!r} is not one of {KEEP}")
    ids = list(cage_ids)
    known = {c.id: c for c in scene.cages}
    missing = [i for i in ids if i not in known]
    if missing:
        listing = ", ".join(map(repr, known)) or "none"
        raise CollisionError(f"no cage {missing[0]!r} (cages: {listing})")
    if len(set(ids)) < 2:
        raise CollisionError(f"cage_ids: an overlap needs at least two different cages, got {ids}")
    cages = [known[i] for i in ids]
    temporal = [c.id for c in cages if c.space != "spatial"]
    if temporal:
        raise CollisionError(f"cage {temporal[0]!r} is temporal: overlaps are resolved in space")
    movable = np.zeros(scene.n_points)
    for cage in cages:
        movable[cage.point_indices] = np.maximum(movable[cage.point_indices], cage.padding)
    index = np.unique(np.concatenate([c.point_indices for c in cages]))
    active = np.zeros(scene.n_characters, dtype=bool)
    active[np.searchsorted(scene.offsets, index, side="right") - 1] = True
    points, times, report = _run(scene, float(radius), int(max_iterations), False, strategy,
                                 movable, active, progress, cancel, float(max_push),
                                 float(wait_cost))
    report["cages"] = {"keep": keep, "cage_ids": ids, "point_indices": index.tolist()}
    return points, times, report


def summary(report: dict[str, Any]) -> str:
    """One line for the status bar from a report of :func:`avoid_collisions`.

    >>> summary({"radius": 0.5, "pairs_closer_than_r_before": 559,
    ...          "pairs_closer_than_r_after": 0, "deviation": {"max_m": 3.23},
    ...          "time_shift": {"max_s": 11.5, "warped_characters": 85},
    ...          "waits": {"mean_waiting_s": 5.3}})
    '559 close pairs -> 0 (r = 0.50 m); paths moved up to 3.2 m; 85 walkers wait, up to 11.5 s (mean 5.3 s)'
    """
    before, after = report["pairs_closer_than_r_before"], report["pairs_closer_than_r_after"]
    parts = [f"{before} close pairs -> {after} (r = {report['radius']:.2f} m)"]
    if report["deviation"]["max_m"] > 0:
        parts.append(f"paths moved up to {report['deviation']['max_m']:.1f} m")
    warped = report["time_shift"]["warped_characters"]
    if warped:
        who = "1 walker waits" if warped == 1 else f"{warped} walkers wait"
        parts.append(f"{who}, up to {report['time_shift']['max_s']:.1f} s "
                     f"(mean {report['waits']['mean_waiting_s']:.1f} s)")
    elif report.get("auto", {}).get("chosen") == "push":
        parts.append(f"nobody waits (pushing alone stayed within "
                     f"{report['auto']['max_push_m']:.1f} m)")
    if report.get("auto", {}).get("planned") is False:
        parts.append("too dense to plan walker by walker")
    return "; ".join(parts)


def bench_collisions(scene_path: str | Path | Scene = "sample_scenes/crossing.crowd",
                     radius: float = 0.5, strategy: str = "auto", repeat: int = 1
                     ) -> dict[str, Any]:
    """Time collision avoidance on a scene file (the paper's Figure 8 figure).

    Parameters
    ----------
    scene_path : str, Path or Scene
        A ``.crowd`` file (a relative path is tried from the working folder, then
        from the repository), or a scene (reported by its ``metadata["sample"]``).
    radius : float
    strategy : str
        Default ``"auto"``, what an animator gets from :func:`avoid_collisions`
        (``"spatial"`` is the paper's method alone, which its 4 s refer to).
    repeat : int
        Runs, each on a fresh copy of the scene; ``collision_ms`` is their median.

    Returns
    -------
    dict
        ``collision_ms`` (median wall time of :func:`avoid_collisions`),
        ``collision_runs_ms`` (every run's), ``collisions_found``,
        ``collisions_fixed``, ``collisions_left``, ``pairs_closer_than_r_before`` /
        ``_after`` (at the full frame rate), ``iterations``, ``strategy_counts``,
        ``deviation_mean_m``, ``deviation_max_m``, and the scene size.
    """
    from ..scene.fileformat import load_scene

    if isinstance(scene_path, Scene):
        scene, scene_path = scene_path, scene_path.metadata.get("sample", "scene")
    else:
        path = Path(scene_path)
        if not path.is_absolute() and not path.exists():
            path = Path(__file__).resolve().parents[2] / path
        scene = load_scene(path)
    runs = []
    for _ in range(max(1, int(repeat))):
        start = time.perf_counter()
        _, _, report = avoid_collisions(scene.copy(), radius, strategy=strategy)
        runs.append((time.perf_counter() - start) * 1e3)
    return {"scene": str(scene_path), "characters": scene.n_characters, "points": scene.n_points,
            "radius": float(radius), "strategy": strategy,
            "collision_ms": statistics.median(runs), "collision_runs_ms": runs,
            "collisions_found": report["collisions"]["found"],
            "collisions_fixed": report["collisions"]["fixed"],
            "collisions_left": report["collisions"]["left"],
            "pairs_closer_than_r_before": report["pairs_closer_than_r_before"],
            "pairs_closer_than_r_after": report["pairs_closer_than_r_after"],
            "iterations": report["iterations"],
            "strategy_counts": report["strategy_counts"],
            "deviation_mean_m": report["deviation"]["mean_m"],
            "deviation_max_m": report["deviation"]["max_m"],
            "waiting": report["waits"]["waiting"], "wait_max_s": report["waits"]["max_s"],
            "wait_mean_s": report["waits"]["mean_s"], "auto": report.get("auto")}


# -- internals ----------------------------------------------------------------------------
def _check(scene: Scene, radius: Any, max_iterations: Any, strategy: Any,
           max_push: Any = MAX_PUSH, wait_cost: Any = WAIT_COST) -> None:
    """One-line :class:`CollisionError` for the first bad parameter."""
    lo, hi = COLLISION_RADIUS
    if (isinstance(radius, bool) or not isinstance(radius, numbers.Real)
            or not math.isfinite(radius) or not lo < radius <= hi):
        raise CollisionError(f"radius: must be a distance in ({lo:g}, {hi:g}] metres, "
                             f"got {radius!r}")
    lo, hi = MAX_ITERATIONS
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, numbers.Integral) \
            or not lo <= max_iterations <= hi:
        raise CollisionError(f"max_iterations: must be an integer in [{lo}, {hi}], "
                             f"got {max_iterations!r}")
    if strategy not in STRATEGIES:
        raise CollisionError(f"strategy: {strategy!r} is not one of {STRATEGIES}")
    if (isinstance(max_push, bool) or not isinstance(max_push, numbers.Real)
            or math.isnan(max_push) or max_push < 0):
        raise CollisionError(f"max_push: must be a distance >= 0 in metres (inf: any), "
                             f"got {max_push!r}")
    lo, hi = WAIT_COST_RANGE
    if (isinstance(wait_cost, bool) or not isinstance(wait_cost, numbers.Real)
            or not math.isfinite(wait_cost) or not lo <= wait_cost <= hi):
        raise CollisionError(f"wait_cost: must be a number in [{lo:g}, {hi:g}] (a second of "
                             f"waiting against 1 for a metre aside), got {wait_cost!r}")
    if scene.n_characters == 0:
        raise CollisionError("scene: has no characters, so nothing can collide")
    if not (np.isfinite(scene.points).all() and np.isfinite(scene.times).all()):
        raise CollisionError("scene: path points or times contain NaN or infinity")


def _run(scene: Scene, radius: float, max_iterations: int, obstacles_only: bool, strategy: str,
         movable: np.ndarray | None, active: np.ndarray | None,
         progress: Callable[[int, int], None] | None, cancel: Callable[[], bool] | None,
         max_push: float = MAX_PUSH, wait_cost: float = WAIT_COST
         ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """One run; ``auto`` first tries pushing alone within ``max_push`` (see
    :func:`avoid_collisions`) and reports what it chose in ``report["auto"]``."""
    start = time.perf_counter()
    trial = None
    runs = 2 if strategy == "auto" and not obstacles_only else 1
    # Stages of max_iterations steps each: the push trial, the walkers' plans (auto's
    # yield stage, often the longest), the iterations, and the plans' second try with
    # longer waits (skipped, so the bar jumps, when the first clears the crowd).
    stages = 4 if runs == 2 else 1
    total = stages * max_iterations

    def stage(k: int) -> Callable[[int, int], None] | None:
        """Progress of the ``k``-th stage as part of all ``stages``."""
        return None if progress is None else (
            lambda done, of: progress(k * max_iterations + round(done * max_iterations / max(of, 1)),
                                      total))
    if runs == 2:
        points, times, trial = _relax(scene, radius, max_iterations, False, "spatial", movable,
                                      active, stage(0), cancel, max_push)
    max_wait = ZipperParams.max_wait
    if trial is not None and trial.converged:
        log = trial
    else:
        found = None if trial is None else trial.found
        points, times, log = _relax(scene, radius, max_iterations, obstacles_only, strategy,
                                    movable, active, stage(2 if runs == 2 else 0), cancel,
                                    found=found, wait_cost=wait_cost,
                                    plans=stage(1) if runs == 2 else None)
        if runs == 2 and log.planned and not log.converged:
            retry = _relax(scene, radius, max_iterations, obstacles_only, strategy, movable,
                           active, None, cancel, found=found, wait_cost=wait_cost,
                           plans=stage(3), max_wait=RETRY_MAX_WAIT)
            if _left(retry[2]) < _left(log):
                (points, times, log), max_wait = retry, RETRY_MAX_WAIT
    if progress is not None:
        progress(total, total)
    report = _report(scene, points, times, log, radius, strategy, obstacles_only)
    if trial is not None:
        report["auto"] = {"chosen": "push" if log is trial else "wait", "max_push_m": max_push,
                          "wait_cost": wait_cost,
                          "push_trial": {"iterations": trial.iterations,
                                         "abandoned": trial.abandoned}}
        if log is not trial:
            # False: the crowd was too dense to plan walker by walker; the cages did it all.
            report["auto"]["planned"] = log.planned
            report["auto"]["max_wait_s"] = max_wait
    report["wall_ms"] = (time.perf_counter() - start) * 1e3
    return points, times, report


def _left(log: RelaxLog) -> int:
    """Collisions and obstacle violations a run left."""
    return len(log.left) + len(log.obstacle_left)


def _relax(scene: Scene, radius: float, max_iterations: int, obstacles_only: bool, strategy: str,
           movable: np.ndarray | None, active: np.ndarray | None,
           progress: Callable[[int, int], None] | None, cancel: Callable[[], bool] | None,
           max_deviation: float = np.inf, found: Collisions | None = None,
           wait_cost: float = WAIT_COST, plans: Callable[[int, int], None] | None = None,
           max_wait: float = ZipperParams.max_wait) -> tuple[np.ndarray, np.ndarray, RelaxLog]:
    """:func:`~crowdcage_app.solve.collision_resolve.relax` on the scene, with the
    progress and cancel callbacks (``plans``: the progress of the walkers' plans) and
    the plans' longest wait."""

    def on_iteration(done: int, total: int) -> None:
        if cancel is not None and cancel():
            raise Cancelled(f"collision avoidance cancelled after {done} of {total} iterations; "
                            f"scene unchanged")
        if progress is not None:
            progress(done, total)

    def on_plan(done: int, total: int) -> None:
        if cancel is not None and cancel():
            raise Cancelled(f"collision avoidance cancelled while {total} walkers planned their "
                            f"pace and lanes ({done} done); scene unchanged")
        if plans is not None:
            plans(done, total)

    field = (ObstacleField.build(scene.obstacles.points, scene.obstacles.offsets, radius)
             if len(scene.obstacles) else None)
    return relax(scene.points, scene.times, scene.offsets, radius, max_iterations,
                 obstacles=field, obstacles_only=obstacles_only, strategy=strategy,
                 movable=movable, active=active,
                 params=RelaxParams(zipper=ZipperParams(wait=wait_cost, max_wait=max_wait)),
                 on_iteration=on_iteration, max_deviation=max_deviation, found=found,
                 on_plan=on_plan)


def _events(scene: Scene, events: Collisions) -> list[dict[str, Any]]:
    """Collisions as JSON: character ids (not rows), times and distances."""
    ids = scene.ids
    return [{"a": int(ids[a]), "b": int(ids[b]), "t_start": float(t0), "t_end": float(t1),
             "t_min": float(tm), "d_min": float(d)}
            for a, b, t0, t1, tm, d in zip(events.a, events.b, events.t_start, events.t_end,
                                           events.t_min, events.d_min)]


def _fixed(found: Collisions, left: Collisions) -> np.ndarray:
    """``(E,)`` bool: no collision of the same pair is left within 1 s of a found one."""
    n = int(max(found.b.max(initial=0), left.b.max(initial=0))) + 1
    order = np.argsort(left.a * n + left.b, kind="stable")
    key = (left.a * n + left.b)[order]
    wanted = found.a * n + found.b
    # Each found event against the left events of its pair.
    event, k = expand_ranges(np.searchsorted(key, wanted, side="left"),
                             np.searchsorted(key, wanted, side="right"))
    there = order[k]
    near = ((left.t_start[there] < found.t_end[event] + 1.0)
            & (left.t_end[there] > found.t_start[event] - 1.0))
    return ~np.isin(np.arange(len(found)), event[near])


def _choices(scene: Scene, handled: list[Handled]) -> list[dict[str, Any]]:
    """One JSON entry per handled collision and iteration (see :func:`_report`)."""
    if not handled:
        return []
    ids = scene.ids
    keys = ("strategy", "spatial_cost", "temporal_cost", "slowed", "delay", "rectangles")
    cat = {key: np.concatenate([getattr(r, key) for r in handled]) for key in keys}
    events = [r.events for r in handled]
    a, b = ids[np.concatenate([e.a for e in events])], ids[np.concatenate([e.b for e in events])]
    iteration = np.repeat(np.arange(len(handled)), [len(e) for e in events])
    codes = sorted(_OUTCOME)
    outcome = np.array([_OUTCOME[c] for c in codes])[np.searchsorted(codes, cat["strategy"])]
    slowed = [ids[c].item() if c >= 0 else None for c in cat["slowed"].tolist()]
    rect = cat["rectangles"]
    cages = [r if ok else None for r, ok in zip(rect.round(4).tolist(),
                                                np.isfinite(rect).all(axis=(1, 2, 3)).tolist())]
    temporal_cost = [c if math.isfinite(c) else None for c in cat["temporal_cost"].tolist()]
    columns = zip(iteration.tolist(), a.tolist(), b.tolist(),
                  np.concatenate([e.t_min for e in events]).tolist(),
                  np.concatenate([e.d_min for e in events]).tolist(), outcome.tolist(),
                  cat["spatial_cost"].tolist(), temporal_cost, slowed, cat["delay"].tolist(),
                  cages)
    return [{"iteration": k, "a": x, "b": y, "t_min": tm, "d_min": d, "strategy": o,
             "spatial_cost_m": sc, "temporal_cost_m": tc, "slowed": sl, "delay_s": dl,
             "cages": rc}
            for k, x, y, tm, d, o, sc, tc, sl, dl, rc in columns]


def _waits(scene: Scene, times: np.ndarray) -> dict[str, Any]:
    """How long the characters wait: each one's largest time shift (its frames run late
    by that at most), ``max_s``, ``mean_s`` over all characters, ``mean_waiting_s``
    over those that wait, and their count ``waiting``."""
    per = np.zeros(scene.n_characters)
    np.maximum.at(per, scene.point_character(), np.abs(times - scene.times))
    waiting = per > 0
    return {"max_s": float(per.max(initial=0.0)), "mean_s": float(per.mean()) if len(per) else 0.0,
            "mean_waiting_s": float(per[waiting].mean()) if waiting.any() else 0.0,
            "waiting": int(waiting.sum())}


def _report(scene: Scene, points: np.ndarray, times: np.ndarray, log: RelaxLog, radius: float,
            strategy: str, obstacles_only: bool) -> dict[str, Any]:
    """The JSON-able report of one run.

    Keys: ``radius``, ``strategy``, ``obstacles_only``, ``iterations``, ``converged``;
    ``collisions`` (counts ``found``, ``fixed``, ``left``, ``handled``); the lists
    ``found``, ``fixed_list``, ``left_list`` (character ids and times); ``choices``
    (one entry per handled collision and iteration: ids, ``t_min``, ``d_min``,
    ``strategy`` out of spatial/temporal/none/cleared, both costs in metres, the
    slowed character and delay, the two cage rectangles); ``strategy_counts``;
    ``deviation`` (``mean_m`` over all points, ``mean_moved_m``, ``max_m``,
    ``moved_points``); ``time_shift`` (``max_s``, ``mean_s``, ``warped_characters``);
    ``waits`` (:func:`_waits`);
    ``obstacles`` (``runs_pushed``, ``points_left``, ``characters_left`` ids);
    ``pairs_closer_than_r_before`` / ``_after``; ``stale_cages``.
    """
    ids = scene.ids
    fixed = _fixed(log.found, log.left)
    choices = _choices(scene, log.handled)
    counts = {name: 0 for name in _OUTCOME.values()}
    for choice in choices:
        counts[choice["strategy"]] += 1
    moved = np.hypot(*(points - scene.points).T)
    shift = np.abs(times - scene.times)
    owner = scene.point_character()
    changed = (moved > 0) | (shift > 0)
    stale = [c.id for c in scene.cages if changed[c.point_indices].any()]
    obstacle_chars = np.unique(owner[log.obstacle_left])
    return {
        "radius": radius, "strategy": strategy, "obstacles_only": obstacles_only,
        "iterations": log.iterations, "converged": log.converged,
        "collisions": {"found": len(log.found), "fixed": int(fixed.sum()), "left": len(log.left),
                       "handled": len(choices)},
        "found": _events(scene, log.found),
        "fixed_list": _events(scene, log.found.take(fixed)),
        "left_list": _events(scene, log.left),
        "choices": choices, "strategy_counts": counts,
        "deviation": {"mean_m": float(moved.mean()), "max_m": float(moved.max()),
                      "mean_moved_m": float(moved[moved > 0].mean()) if (moved > 0).any() else 0.0,
                      "moved_points": int((moved > 0).sum())},
        "time_shift": {"max_s": float(shift.max()), "mean_s": float(shift.mean()),
                       "warped_characters": int(len(np.unique(owner[shift > 0])))},
        "waits": _waits(scene, times),
        "obstacles": {"runs_pushed": log.obstacle_runs, "points_left": int(len(log.obstacle_left)),
                      "characters_left": [int(ids[c]) for c in obstacle_chars]},
        "pairs_closer_than_r_before": int(len(log.found.pairs())),
        "pairs_closer_than_r_after": int(len(log.left.pairs())),
        "stale_cages": stale,
    }
