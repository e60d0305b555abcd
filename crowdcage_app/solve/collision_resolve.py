"""Collision resolution (section 6): local cages pushed apart, obstacles, time warps.

Each iteration of :func:`relax` first pushes characters out of the obstacles, then
detects the collisions between characters (:mod:`.collision_detect`, exact at the
frame rate) and handles all of them, until none is left or the iteration limit is
reached.  The collisions of one iteration are split into :func:`batches` in which no
character has two collisions at once; the batches run one after the other, each from
the positions the previous one left (Gauss-Seidel: pushing all at once and summing
converges far more slowly in a dense crowd), and a collision that an earlier batch
already parted is skipped.

Local cages (:mod:`.collision_cages`), obstacles (:mod:`.collision_obstacles`) and
time warps (:mod:`.collision_delays`) are described in their modules.

Yield stage (``strategy="auto"``, :mod:`.collision_zipper`)
    Before the first iteration, the characters in conflict plan their pace and lane
    around each other, first come first served: crossing streams zipper-merge,
    oncoming ones pass in lanes, and walkers share the wait (a walker waits up to
    ``max_wait``, moves up to ``max_offset`` sideways).  The cages only part what is
    left.  The collisions it parts are reported as YIELD.

Auto rule (``strategy="auto"``)
    Both are priced in metres of deviation from where the characters were at the same
    moment, summed over the characters that move.  Spatial: the ``n_a + n_b`` members
    of both cages each move about half the missing clearance, ``(n_a + n_b) (r -
    d_min) / 2``.  Temporal: the ``n_s`` members of the slowed cage each lag their old
    selves by ``delay * speed`` (speed of the slowed collider, at least
    ``min_speed``).  A warp is chosen when it costs less than ``prefer_space`` (1/2)
    times the push -- the price of a warp cannot see the new collisions a group that
    arrives later meets downstream, and in dense crossings warps chosen at equal
    price slowed convergence -- and only when a delay was found and allowed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .collision_cages import (RelaxParams, cage_displacement, local_cages, max_speed,
                              motion_at)
from .collision_delays import delay_options, warped_frames
from .collision_detect import Collisions, CollisionError, ObstacleField, Tracks, detect_collisions
from .collision_obstacles import push_out, too_close
from .collision_zipper import near_pairs, zipper

STRATEGIES = ("auto", "spatial", "temporal")
#: Per-collision outcome codes in :attr:`RelaxLog.handled`.
SPATIAL, TEMPORAL, NONE, CLEARED, YIELD = 0, 1, -1, 2, 3


@dataclass
class Handled:
    """What one iteration (or the yield stage) did with each of its collisions.

    Attributes
    ----------
    events : Collisions
        ``E`` collisions.
    strategy : (E,) int64
        SPATIAL, TEMPORAL, YIELD, NONE (could not be handled) or CLEARED (parted by
        an earlier batch of the iteration).
    spatial_cost, temporal_cost : (E,) float64
        The prices of a push and of a warp, metres (see the module docstring).
    slowed : (E,) int64
        The character that waits, or -1.
    delay : (E,) float64
        How long it waits, seconds.
    rectangles : (E, 2, 4, 2) float64
        The two local cages pushed apart (NaN where none was).
    """

    events: Collisions
    strategy: np.ndarray
    spatial_cost: np.ndarray
    temporal_cost: np.ndarray
    slowed: np.ndarray
    delay: np.ndarray
    rectangles: np.ndarray

    @classmethod
    def undecided(cls, events: Collisions) -> "Handled":
        """Every collision CLEARED, at no cost, until an outcome is filled in."""
        n = len(events)
        return cls(events, np.full(n, CLEARED), np.zeros(n), np.full(n, np.inf),
                   np.full(n, -1), np.zeros(n), np.full((n, 2, 4, 2), np.nan))


@dataclass
class RelaxLog:
    """What :func:`relax` did, as arrays (the edit layer turns it into a report).

    Attributes
    ----------
    found, left : Collisions
        Before the first and after the last iteration.
    iterations : int
    converged : bool
        No collision and no obstacle violation is left.
    handled : list of Handled
        One per iteration with collisions.  When the yield stage parted collisions,
        its entry comes first: those collisions, all YIELD.
    obstacle_runs : int
        Runs of frames pushed out of obstacles, over all iterations.
    obstacle_left : (k,) int64
        Points still closer than the clearance to an obstacle.
    abandoned : bool
        A point moved farther than ``max_deviation``: stopped there.
    planned : bool or None
        Whether the yield stage kept the walkers' plans (False: it gave up on a crowd
        too dense to plan; None: it did not run).
    """

    found: Collisions
    left: Collisions | None = None
    iterations: int = 0
    converged: bool = False
    handled: list["Handled"] = field(default_factory=list)
    obstacle_runs: int = 0
    obstacle_left: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    abandoned: bool = False
    planned: bool | None = None


def relax(points: np.ndarray, times: np.ndarray, offsets: np.ndarray, radius: float,
          max_iterations: int = 50, *, obstacles: ObstacleField | None = None,
          obstacles_only: bool = False, strategy: str = "auto",
          movable: np.ndarray | None = None, active: np.ndarray | None = None,
          params: RelaxParams = RelaxParams(),
          on_iteration: Callable[[int, int], None] | None = None,
          max_deviation: float = np.inf, found: Collisions | None = None,
          on_plan: Callable[[int, int], None] | None = None
          ) -> tuple[np.ndarray, np.ndarray, RelaxLog]:
    """Push characters apart and out of obstacles until no collision is left.

    Parameters
    ----------
    points : (P, 2) float64
    times : (P,) float64
    offsets : (N + 1,) int64
        CSR layout; the inputs are not modified.
    radius : float
        Characters closer than this collide; obstacles must stay this far.
    max_iterations : int
    obstacles : ObstacleField, optional
    obstacles_only : bool
        Only push out of obstacles (collisions are still reported).
    strategy : {"auto", "spatial", "temporal"}
    movable : (P,) float64, optional
        How much each point may move (0..1); a time warp may only touch frames whose
        factor is 1.
    active : (N,) bool, optional
        Only collisions between these characters, and only their obstacle violations.
    params : RelaxParams
    on_iteration : callable, optional
        ``on_iteration(done, total)`` before each iteration; whatever it raises
        aborts the relaxation (nothing outside changes).
    max_deviation : float
        Metres: stop, unconverged (``log.abandoned``), as soon as a point has moved
        farther than this from its input position.
    found : Collisions, optional
        The input's collisions at ``radius`` (``log.found`` of an earlier call on the
        same input and ``active``), not detected again.
    on_plan : callable, optional
        ``on_plan(done, total)`` before each walker of the yield stage plans (``done``
        of the ``total`` in conflict; later sweeps report ``total`` again); whatever it
        raises aborts.

    Returns
    -------
    points : (P, 2) float64
    times : (P,) float64
        Equal to the input unless a time warp was chosen.
    log : RelaxLog
    """
    if strategy not in STRATEGIES:
        raise CollisionError(f"strategy: {strategy!r} is not one of {STRATEGIES}")
    reference = Tracks.build(np.array(points, dtype=np.float64), np.array(times, dtype=np.float64),
                             offsets)
    tracks = Tracks.build(reference.points.copy(), reference.times.copy(), offsets)
    log = RelaxLog(found=found if found is not None
                   else detect_collisions(tracks, radius, params.step, active))
    attempts: dict[tuple[int, int], int] = {}
    # `events` are the collisions of the tracks as they are while `fresh`: a detection
    # is only repeated after something moved.
    events, fresh = log.found, not obstacles_only
    walk = reference      # what pushes keep walkers moving along
    if strategy == "auto" and fresh and len(events):
        planned = _yield(tracks, events, radius, params, movable, active, obstacles, on_plan)
        log.planned = planned is not None
        if planned is not None:
            tracks, events, record = planned
            if len(record.events):
                log.handled.append(record)
            # The crowd around what is left has planned its lanes: pushing neighbours
            # along would undo them (on the crossing at r = 0.5: 12 pairs left became
            # 201), and pushes keep walkers moving along their planned walk.
            params = dataclasses.replace(params, reach=params.reach_after_yield)
            walk = Tracks.build(tracks.points.copy(), tracks.times.copy(), offsets)
    for iteration in range(max_iterations):
        if on_iteration is not None:
            on_iteration(iteration, max_iterations)
        log.iterations = iteration + 1
        clear = True
        if obstacles is not None:
            clear, runs = push_out(tracks, obstacles, params, movable, active, walk)
            log.obstacle_runs += runs
        if obstacles_only:
            events = Collisions.empty()
        elif not (fresh and clear):
            events, fresh = detect_collisions(tracks, radius, params.step, active), True
        if len(events) == 0:
            if clear:
                break
            continue
        tracks, record = _handle(tracks, events, radius, strategy, attempts, params, obstacles,
                                 movable, reference, walk)
        fresh = False
        log.handled.append(record)
        if (record.strategy == NONE).all() and clear:
            break   # nothing can be done about the collisions that are left
        if np.isfinite(max_deviation) and (np.hypot(*(tracks.points - reference.points).T)
                                           > max_deviation).any():
            log.abandoned = True
            break
    log.left = events if fresh else detect_collisions(tracks, radius, params.step, active)
    if obstacles is not None:
        log.obstacle_left = np.flatnonzero(too_close(tracks, obstacles, None, active))
    log.converged = (not log.abandoned and len(log.obstacle_left) == 0
                     and (obstacles_only or len(log.left) == 0))
    return tracks.points, tracks.times, log


def _yield(tracks: Tracks, found: Collisions, radius: float, params: RelaxParams,
           movable: np.ndarray | None, active: np.ndarray | None,
           obstacles: ObstacleField | None, on_plan: Callable[[int, int], None] | None
           ) -> tuple[Tracks, Collisions, Handled] | None:
    """The yield stage (:mod:`.collision_zipper`): pace and lanes where groups cross.

    Returns
    -------
    tracks : Tracks
        With the planned times and lanes.
    events : Collisions
        The collisions left.
    None
        When the walkers gave up planning (:func:`~.collision_zipper.zipper`,
        ``before``): nothing changed.
    record : Handled
        The found collisions it parted: the one further behind its timing at the
        closest approach waited (``slowed``, by its ``delay`` there), priced like a time
        warp, against a push of the two colliders alone.
    """
    fixed = np.zeros(tracks.n_characters, dtype=bool) if active is None else ~active
    if movable is not None:
        # A plan moves frames in time and sideways: only characters free to move
        # everywhere take part.
        owner = np.repeat(np.arange(tracks.n_characters), np.diff(tracks.offsets))
        fixed[owner[movable < 1.0]] = True
    if len(found) > params.zipper.crowded * np.count_nonzero(~fixed):
        # Too dense however many are in conflict (see zipper's `before`): finding
        # out who is costs more than the plans would have.
        return None
    neighbours = near_pairs(tracks, radius, params.zipper, active)
    walkers = np.flatnonzero(np.isfinite(neighbours.z0) & ~fixed)
    plan = zipper(tracks, radius, walkers, neighbours, params.zipper, obstacles, active, on_plan,
                  before=len(found))
    if plan is None:
        return None
    lag = Tracks.build(plan.lag[:, None].repeat(2, axis=1), plan.times, tracks.offsets)
    tracks = Tracks.build(plan.points, plan.times, tracks.offsets)
    events = detect_collisions(tracks, radius, params.step, active)
    n = tracks.n_characters
    parted = np.flatnonzero(~np.isin(found.a * n + found.b, events.a * n + events.b))
    done = found.take(parted)
    behind_a, _ = lag.at(done.a, done.t_min)
    behind_b, _ = lag.at(done.b, done.t_min)
    slowed = np.where(behind_a[:, 0] >= behind_b[:, 0], done.a, done.b)
    delay = np.maximum(behind_a[:, 0], behind_b[:, 0])
    _, _, _, _, speed, _ = motion_at(tracks, slowed, done.t_min, params.heading_window)
    record = Handled(done, np.full(len(done), YIELD), radius - done.d_min,
                     delay * np.maximum(speed, params.min_speed), slowed, delay,
                     np.full((len(done), 2, 4, 2), np.nan))
    return tracks, events, record


def batches(events: Collisions, pad: float) -> np.ndarray:
    """Split collisions into batches in which no character has two collisions at once.

    Greedy colouring, deepest collisions first: two collisions conflict when they share
    a character and their spans ``[t_start, t_end]``, widened by ``pad``, overlap.
    Batches are handled one after the other (Gauss-Seidel), each from the positions
    the previous ones left, which converges far faster than pushing all at once.

    Returns
    -------
    (E,) int64
        Batch of each collision, 0 first.
    """
    batch = np.empty(len(events), dtype=np.int64)
    taken: dict[int, list[tuple[float, float, int]]] = {}
    for e in np.argsort(events.d_min, kind="stable"):
        lo, hi = events.t_start[e] - pad, events.t_end[e] + pad
        busy = {c for x in (int(events.a[e]), int(events.b[e]))
                for (l, h, c) in taken.get(x, ()) if l < hi and lo < h}
        colour = next(c for c in range(len(busy) + 1) if c not in busy)
        batch[e] = colour
        for x in (int(events.a[e]), int(events.b[e])):
            taken.setdefault(x, []).append((lo, hi, colour))
    return batch


def _handle(tracks: Tracks, events: Collisions, radius: float, strategy: str,
            attempts: dict[tuple[int, int], int], params: RelaxParams,
            obstacles: ObstacleField | None, movable: np.ndarray | None,
            reference: Tracks, walk: Tracks) -> tuple[Tracks, Handled]:
    """Choose a strategy per collision and make the moves of one iteration, batch by batch.

    Returns
    -------
    tracks : Tracks
        With the moved points and warped times (rebuilt when times changed).
    record : Handled
        One entry of :attr:`RelaxLog.handled`.
    """
    record = Handled.undecided(events)
    batch = batches(events, params.ramp[1])
    speed = max_speed(tracks)
    for b in range(batch.max() + 1):
        index = np.flatnonzero(batch == b)
        pa, _ = tracks.at(events.a[index], events.t_min[index])
        pb, _ = tracks.at(events.b[index], events.t_min[index])
        # Earlier batches may have parted this pair already.
        index = index[np.hypot(*(pa - pb).T) < radius]
        if len(index) == 0:
            continue
        sub = events.take(index)
        tracks, speed = _handle_batch(tracks, sub, index, record, radius, strategy, attempts,
                                      params, obstacles, movable, reference, walk, speed)
    return tracks, record


def _handle_batch(tracks: Tracks, events: Collisions, index: np.ndarray, record: Handled,
                  radius: float, strategy: str, attempts: dict[tuple[int, int], int],
                  params: RelaxParams, obstacles: ObstacleField | None,
                  movable: np.ndarray | None, reference: Tracks, walk: Tracks, speed: float
                  ) -> tuple[Tracks, float]:
    """Handle one batch: fill ``record`` at ``index``, move points in place, warp times.

    ``speed`` bounds the tracks' :func:`~.collision_cages.max_speed`; returned with
    the tracks, updated for what moved."""
    n_events = len(events)
    keys = list(zip(events.a.tolist(), events.b.tolist()))
    tries = np.array([attempts.get(key, 0) for key in keys], dtype=np.int64)
    plan = local_cages(tracks, events, radius, tries, params, obstacles, speed)
    group = plan.members.reshape(-1, 2)
    spatial_cost = group.sum(axis=1) * (radius - events.d_min) / 2.0
    record.spatial_cost[index] = spatial_cost
    choice = np.full(n_events, SPATIAL)
    warps = None
    if strategy != "spatial":
        stuck = np.r_[0, np.cumsum(movable < 1.0)] if movable is not None \
            else np.zeros(len(tracks.times) + 1, dtype=np.int64)
        options = delay_options(tracks, events, radius, params, stuck)
        fallback = NONE if strategy == "temporal" else SPATIAL
        # The slowed character's coherent neighbours would have to slow down too.
        temporal_cost = options.cost * group[np.arange(n_events), np.maximum(options.side, 0)]
        record.temporal_cost[index] = temporal_cost
        wanted = (options.side >= 0) & ((strategy == "temporal")
                                        | (temporal_cost < params.prefer_space * spatial_cost))
        choice = np.where(wanted, TEMPORAL, fallback)
        # The slowed character's cage -- it and its coherent neighbours -- slows down
        # as one, each character once per batch (for the first collision wanting it).
        temporal = np.flatnonzero(wanted)
        rows = np.flatnonzero(np.isin(plan.cage, 2 * temporal + options.side[temporal]))
        chars, first = np.unique(plan.char[rows], return_index=True)
        event = plan.cage[rows[first]] // 2
        frames, times, allowed = warped_frames(
            tracks, reference, chars, events.t_start[event], events.t_end[event],
            options.delay[event], options.ramp[event], params.interval_range, stuck)
        refused = np.unique(event[~allowed])
        choice[refused] = fallback
        ok = ~np.isin(event, refused)
        owner = np.searchsorted(tracks.offsets, frames, side="right") - 1
        keep = np.isin(owner, chars[ok])
        warps = (frames[keep], times[keep])
        temporal = np.setdiff1d(temporal, refused)
        record.slowed[index[temporal]] = np.where(options.side[temporal] == 0,
                                                  events.a[temporal], events.b[temporal])
        record.delay[index[temporal]] = options.delay[temporal]
    spatial = np.flatnonzero(choice == SPATIAL)
    if len(spatial):
        chosen = np.isin(plan.cage // 2, spatial)
        moved = dataclasses.replace(plan, char=plan.char[chosen], cage=plan.cage[chosen])
        rows, shift, rect = cage_displacement(tracks, moved, movable, obstacles, walk,
                                              params.progress, params.stand_speed)
        tracks.points[rows] += shift
        # Steps that slowed down leave the old bound valid.
        speed = max(speed, max_speed(tracks, rows))
        record.rectangles.reshape(-1, 4, 2)[2 * index[spatial, None] + np.array([0, 1])] = \
            rect.reshape(-1, 2, 4, 2)
        for e in spatial:
            attempts[keys[e]] = attempts.get(keys[e], 0) + 1
    record.strategy[index] = choice
    if warps is not None and len(warps[0]):
        tracks.times[warps[0]] = warps[1]
        tracks = Tracks.build(tracks.points, tracks.times, tracks.offsets)
        speed = max_speed(tracks)
    return tracks, speed
