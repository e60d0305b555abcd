"""Walkers share the wait (beyond the paper): each plans its pace and lane around the others.

Where groups cross, pushing in space alone cannot always part them: a walker crossing a
file at the same speed needs the file's members ``2 r / cos(theta / 2)`` apart (1.41 m
for ``r = 0.5`` at right angles), and denser files leave no gap to push it into.  Some
walkers must wait, and they should share it: the two streams zipper-merge, walker by
walker, instead of one file waiting for the other to pass.

Prioritised planning (:func:`zipper`)
    The characters in conflict (:func:`near_pairs`: paths crossing or meeting head on
    within ``r (1 + margin) + zone``, or already too close) plan one after the other,
    first come first served: in the order they reach their first conflict.  Each plans
    against the plans of those before it and the input motion of everyone else, so a
    walker that reaches the crossing before the back of the other stream goes first
    and the back waits for it: the streams interleave.  Then, for up to
    ``sweeps + last_sweeps - 1`` more sweeps, whoever still collides plans again,
    against everyone's plans.

Path-velocity decomposition (Kant and Zucker 1986)
    A walker keeps its input path and plans, over its window (``lead`` before its first
    conflict to ``lead`` after its last, plus the time to catch up from ``max_wait``),
    two profiles by dynamic programming over a grid at ``step`` seconds
    (:func:`best_path`):

    - its *lag* behind its input timing, 0 to ``max_wait``, walking at one of ``rates``
      (input seconds per second: its frame intervals become ``1 / rate`` times the
      old ones) and changing rate one level a step; oncoming walkers do not count in
      the first round, they are passed in lanes;
    - then its *lane*: an offset across its heading (over ``heading`` seconds), up to
      ``max_offset`` metres in levels of ``lane_step``, moving up to ``lane_moves``
      levels a step but at most ``lateral`` times as fast as forward (twice that in the
      ``last_sweeps``), changing that speed one level a step, back on its path at the
      end, and smoothed over ``smooth`` seconds;

    ``rounds`` times; and once the other way round (lanes on time, then pace), keeping
    the cheaper plan.  The cost, the one ``strategy="auto"`` minimises when pushing
    alone is not enough: ``hit`` per metre of clearance missed below ``r (1 +
    margin)`` (against those planned and the obstacles) per step, plus ``wait`` per
    second of lag per second, plus ``offset`` per metre of lane offset per second
    (``other_side`` times that to the left of the ``pass_side``, so oncoming walkers
    pick the same way round), plus ``change`` per level of rate or lane speed
    changed.  A walker waits only as long as the gaps in the others' plans make it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from .collision_detect import ObstacleField, Tracks, detect_collisions, expand_ranges


@dataclass(frozen=True)
class ZipperParams:
    """Tuning of :func:`zipper` (seconds, metres; rates in input seconds per second)."""

    step: float = 0.1
    rates: tuple[float, ...] = (0.4, 0.7, 1.0, 1.3)   # equally spaced, 1 among them
    max_wait: float = 3.0         # the longest wait: beyond it lanes must part them
    lane_step: float = 0.05
    lane_moves: int = 2           # lanes move up to this many levels a step (1 m/s)
    max_offset: float = 1.35          # the cages' last pushes add up to about 0.15
    lead: float = 2.0
    margin: float = 0.1
    zone: float = 0.3
    hit: float = 1000.0
    wait: float = 1.0
    offset: float = 1.0
    change: float = 0.05
    lane_change: float = 0.05
    pass_side: int = 1            # pass oncoming walkers on the right (+1) or left (-1)
    other_side: float = 2.0
    rounds: int = 1
    sweeps: int = 5
    last_sweeps: int = 2
    give_up: float = 0.5          # no plan when the first sweep leaves more of the collisions
    crowded: float = 10.0         # ... or when there are more collisions per walker than this
    heading: float = 0.5          # lanes are offsets across the heading over t +- this
    smooth: float = 0.3
    lateral: float = 0.5          # sideways speed at most this times the forward speed
    sample: float = 0.2           # path samples this far apart find the neighbours
    parallel_deg: float = 30.0    # headings within this angle walk side by side


@dataclass(frozen=True)
class Neighbours:
    """Who may meet whom, and when (:func:`near_pairs`).

    Attributes
    ----------
    offsets : (N + 1,) int64
    chars : (K,) int64
        CSR: the neighbours of character ``c`` are ``chars[offsets[c]:offsets[c + 1]]``.
    z0, z1 : (N,) float64
        Input times of each character's first and last conflict, NaN for none.
    order : (N,) float64
        When each character plans: its first conflict that is not with an oncoming
        walker (``z0`` if all are).
    """

    offsets: np.ndarray
    chars: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    order: np.ndarray

    def of(self, c: int) -> np.ndarray:
        return self.chars[self.offsets[c]:self.offsets[c + 1]]


@dataclass
class Schedule:
    """What :func:`zipper` gives.

    Attributes
    ----------
    points : (P, 2) float64
    times : (P,) float64
    lag : (P,) float64
        Seconds each frame is behind its input time.
    lane : (P,) float64
        Metres each frame moved along its path's left normal.
    """

    points: np.ndarray
    times: np.ndarray
    lag: np.ndarray
    lane: np.ndarray


def path_samples(tracks: Tracks, sample: float) -> tuple[np.ndarray, np.ndarray]:
    """Every ``k``-th frame of each character, ``k`` frames spanning about ``sample`` s.

    Returns
    -------
    index, owner : (S,) int64
        Frames and their characters.
    """
    counts = np.diff(tracks.offsets)
    span = np.maximum(tracks.last - tracks.first, 1e-9)
    stride = np.maximum(1, np.round(sample * np.maximum(counts - 1, 1) / span)).astype(np.int64)
    owner, index = expand_ranges(tracks.offsets[:-1], tracks.offsets[1:], stride)
    return index, owner


def near_pairs(tracks: Tracks, radius: float, params: ZipperParams,
               active: np.ndarray | None = None) -> Neighbours:
    """Characters whose paths pass near enough to meet once they wait and change lanes.

    Two characters are neighbours when samples of their paths come within
    ``r (1 + margin) + max_offset + zone`` of each other at input times at most
    ``2 max_wait`` apart (plus the sample spacing).  A character's conflict window
    ``[z0, z1]`` spans its samples within ``r (1 + margin) + zone`` of a neighbour's
    heading another way (more than ``parallel_deg`` apart), or of a neighbour's at the
    same time: walking beside each other is no conflict, walking too close is.

    Parameters
    ----------
    tracks : Tracks
    radius : float
    params : ZipperParams
    active : (N,) bool, optional
        Only pairs of these characters.

    Returns
    -------
    Neighbours
    """
    index, owner = path_samples(tracks, params.sample)
    if active is not None:
        keep = active[owner]
        index, owner = index[keep], owner[keep]
    n = tracks.n_characters
    normal = frame_normals(tracks, params.heading)[index]
    reach = radius * (1.0 + params.margin) + params.max_offset + params.zone
    tau = tracks.times[index]
    apart = 2.0 * params.max_wait + params.sample
    # Time as a third axis scaled so that `apart` seconds count as `reach` metres: the
    # ball of radius sqrt(2) reach holds every pair near in space and in time, and not
    # the pairs that pass the same place minutes apart (most of them in a long scene).
    where = np.c_[tracks.points[index], tau * (reach / apart)]
    i, j = cKDTree(where).query_pairs(np.sqrt(2.0) * reach * (1.0 + 1e-9),
                                      output_type="ndarray").T
    gap = tracks.points[index[i]] - tracks.points[index[j]]
    distance = np.hypot(gap[:, 0], gap[:, 1])
    keep = (owner[i] != owner[j]) & (np.abs(tau[i] - tau[j]) <= apart) & (distance <= reach)
    i, j, distance = i[keep], j[keep], distance[keep]
    c, d = np.r_[owner[i], owner[j]], np.r_[owner[j], owner[i]]
    keep_out = radius * (1.0 + params.margin)
    across = np.einsum("ij,ij->i", normal[i], normal[j]) < np.cos(np.radians(params.parallel_deg))
    # Conflicts: paths crossing (or meeting head on) near each other, or walkers
    # already too close side by side.
    now = np.abs(tau[i] - tau[j]) < 0.5 * params.sample
    near = distance < keep_out + params.zone
    conflict = np.tile((across & near) | (now & (distance < keep_out)), 2)
    # Oncoming walkers share lanes from afar: the order is that of reaching a crossing.
    oncoming = np.einsum("ij,ij->i", normal[i], normal[j]) < -np.cos(np.radians(params.parallel_deg))
    first_come = conflict & ~np.tile(oncoming, 2)
    when = np.r_[tau[i], tau[j]]
    z0, z1, order = np.full(n, np.inf), np.full(n, -np.inf), np.full(n, np.inf)
    np.minimum.at(z0, c[conflict], when[conflict])
    np.maximum.at(z1, c[conflict], when[conflict])
    np.minimum.at(order, c[first_come], when[first_come])
    key = np.unique(c * n + d)
    none = ~np.isfinite(z0)
    return Neighbours(offsets=np.searchsorted(key // n, np.arange(n + 1)), chars=key % n,
                      z0=np.where(none, np.nan, z0), z1=np.where(none, np.nan, z1),
                      order=np.where(np.isfinite(order), order, z0))


def frame_normals(tracks: Tracks, window: float) -> np.ndarray:
    """Left unit normals ``(P, 2)`` of the paths, from ``t - window`` to ``t + window``.

    Over a window, not between neighbouring frames: a walker's sway would rock a
    lane offset from side to side.  Zero where a character stands still.
    """
    owner = np.repeat(np.arange(tracks.n_characters), np.diff(tracks.offsets))
    start = tracks.offsets[owner]
    stop = tracks.offsets[owner + 1] - 1
    lo = np.clip(np.searchsorted(tracks.key, tracks.key - window, side="left"), start, stop)
    hi = np.clip(np.searchsorted(tracks.key, tracks.key + window, side="right") - 1, start, stop)
    step = tracks.points[hi] - tracks.points[lo]
    length = np.hypot(step[:, 0], step[:, 1])
    normal = np.stack([-step[:, 1], step[:, 0]], axis=1)
    return np.divide(normal, length[:, None], out=np.zeros_like(normal),
                     where=length[:, None] > 1e-6)


def _shortfall(mine: np.ndarray, theirs: np.ndarray, count: np.ndarray, keep: float,
               pieces: int = 4, bend: float = 0.2) -> np.ndarray:
    """:func:`.collision_kernels.shortfall`: clearance missed below ``keep``, ``(T, V)`` metres.

    ``mine (T, V, 2)`` are the planning character's places at each step and level,
    ``theirs (T, M, 2)`` the others', ``count (T, M)`` which of them count.
    """
    if theirs.shape[1] == 0:
        return np.zeros(mine.shape[:2])
    # numba takes half a second to import: only planning walkers needs it.
    from . import collision_kernels
    return collision_kernels.shortfall(np.ascontiguousarray(mine, dtype=np.float64),
                                    np.ascontiguousarray(theirs, dtype=np.float64),
                                    np.ascontiguousarray(count, dtype=np.bool_),
                                    float(keep), int(pieces), float(bend))


def _smoothed(values: np.ndarray, width: int) -> np.ndarray:
    """``values (T,)`` averaged twice over ``width`` steps, the ends held."""
    for _ in range(2):
        padded = np.r_[np.full(width, values[0]), values, np.full(width, values[-1])]
        values = np.convolve(padded, np.ones(width) / width, mode="same")[width:-width]
    return values


def best_path(cost: np.ndarray, moves: np.ndarray, change: float, start: int,
              final: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
    """Least-cost walk over levels, one move per step, moves changing one level at a time.

    :func:`.collision_kernels.best_path`, with every move allowed when ``allowed (T, m)``
    is not given.

    Parameters
    ----------
    cost : (T, V) float64
    moves : (m,) int64
    change : float
    start : int
    final : (V,) float64
    allowed : (T, m) bool, optional

    Returns
    -------
    (T,) int64
        Level at each step.
    """
    from . import collision_kernels
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    moves = np.ascontiguousarray(moves, dtype=np.int64)
    allowed = (np.ones((len(cost), len(moves)), dtype=np.bool_) if allowed is None
               else np.ascontiguousarray(allowed, dtype=np.bool_))
    return collision_kernels.best_path(cost, moves, float(change), int(start),
                                    np.ascontiguousarray(final, dtype=np.float64), allowed)


def zipper(tracks: Tracks, radius: float, walkers: np.ndarray, neighbours: Neighbours,
           params: ZipperParams = ZipperParams(), obstacles: ObstacleField | None = None,
           active: np.ndarray | None = None,
           on_walker: Callable[[int, int], None] | None = None,
           before: int | None = None) -> Schedule | None:
    """Plan the pace and lane of ``walkers``, first come first served (module docstring).

    Parameters
    ----------
    tracks : Tracks
        The input animation; characters not in ``walkers`` keep it exactly.
    radius : float
        Metres.
    walkers : (W,) int64
        Distinct characters with neighbours (``neighbours.z0`` not NaN).
    neighbours : Neighbours
    params : ZipperParams
    obstacles : ObstacleField, optional
        Kept ``radius`` clear of.
    active : (N,) bool, optional
        Only collisions between these characters are looked for between sweeps.
    on_walker : callable, optional
        ``on_walker(done, total)`` before each walker plans (``done`` of the ``total``
        walkers; later sweeps report ``total`` again); whatever it raises aborts.
    before : int, optional
        How many collisions the input has (at a detection step of 1 s).  When there
        are more than ``crowded`` per walker, or the first sweep leaves more than
        ``give_up`` times as many, the crowd is too dense to plan walker by walker
        (everyone meets everyone): no plan, and no more work.

    Returns
    -------
    Schedule or None
        None when it gave up.
    """
    if before is not None and before > params.crowded * len(walkers):
        return None
    plan = _Planner(tracks, radius, params, obstacles, walkers)
    order = walkers[np.argsort(neighbours.order[walkers], kind="stable")]
    queue, done = order, 0
    for sweep in range(params.sweeps + params.last_sweeps):
        # The last sweeps let whoever still collides side-step as fast as it must.
        plan.lateral = params.lateral if sweep < params.sweeps else 2.0 * params.lateral
        for c in queue:
            if on_walker is not None:
                on_walker(min(done, len(walkers)), len(walkers))
            plan.walker(int(c), neighbours)
            done += 1
        if sweep + 1 < params.sweeps + params.last_sweeps:
            left = detect_collisions(Tracks.build(plan.points, plan.times, tracks.offsets),
                                     radius, 1.0, active)
            if sweep == 0 and before is not None and len(left) > params.give_up * before:
                return None
            # Later sweeps replan whoever still collides, against everyone's plans.
            queue = order[np.isin(order, np.r_[left.a, left.b])]
            if len(queue) == 0:
                break
    return Schedule(plan.points, plan.times, plan.times - tracks.times, plan.lane)


class _Planner:
    """The plans made so far, and one walker's planning against them."""

    def __init__(self, tracks: Tracks, radius: float, params: ZipperParams,
                 obstacles: ObstacleField | None, walkers: np.ndarray):
        self.tracks, self.radius, self.params, self.obstacles = tracks, radius, params, obstacles
        rates = np.asarray(params.rates, dtype=np.float64)
        self.catch_up = rates.max() - 1.0
        unit = self.catch_up * params.step          # lag gained back per step, fastest
        # Levels of lag change per step, fastest rate first (-1) to slowest.
        self.lag_moves = np.round((1.0 - rates) * params.step / unit).astype(np.int64)[::-1]
        self.lag_levels = np.arange(int(round(params.max_wait / unit)) + 1) * unit
        self.lane_levels = np.arange(-params.max_offset, params.max_offset + 1e-9, params.lane_step)
        self.centre = int(np.argmin(np.abs(self.lane_levels)))
        self.keep = radius * (1.0 + params.margin)
        self.cos_parallel = np.cos(np.radians(params.parallel_deg))
        self.normals = Tracks.build(frame_normals(tracks, params.heading), tracks.times,
                                    tracks.offsets)
        self.points, self.times = tracks.points.copy(), tracks.times.copy()
        # The plans so far, kept current walker by walker (a plan lags at most
        # max_wait); their normals share the planned times.
        self.now = Tracks.build(self.points, self.times, tracks.offsets, headroom=params.max_wait)
        self.their_way = dataclasses.replace(self.now, points=self.normals.points)
        self.lane = np.zeros(len(self.times))
        # Everyone else keeps the input motion: "planned" from the start.
        self.planned = np.ones(tracks.n_characters, dtype=bool)
        self.planned[walkers] = False
        self.lateral = params.lateral
        # Lane speeds change over `smooth` seconds: two moving averages of `width` steps.
        self.width = max(1, int(round(params.smooth / params.step)))
        self.ends = 2 * self.width

    def walker(self, c: int, neighbours: Neighbours) -> None:
        """Plan character ``c`` against the plans of its planned neighbours; mark it planned.

        Two plans, and the cheaper is kept: pace first (oncoming walkers left to the
        lanes), then lanes, ``rounds`` times; and lanes first (on time), then pace.
        """
        tracks, params = self.tracks, self.params
        near = neighbours.of(c)
        near = near[self.planned[near]]
        t0 = max(float(tracks.first[c]), neighbours.z0[c] - params.lead)
        # Long enough to catch up from the longest wait inside it (the catch-up meets
        # people too).
        t1 = min(float(tracks.last[c]),
                 neighbours.z1[c] + params.lead + params.max_wait / self.catch_up)
        clock = t0 + np.arange(int(np.ceil((t1 - t0) / params.step)) + 1) * params.step
        if len(clock) < 2:
            # Present for less than a step (a one-frame track): no pace or lane to plan;
            # it keeps its animation, and the pushing after the plan parts it.
            self.planned[c] = True
            return
        theirs, present = self.now.at(near[None, :], clock[:, None])       # (T, M)
        their_way, _ = self.their_way.at(near[None, :], clock[:, None])
        my_way, _ = self.normals.at(np.full(len(clock), c), clock)
        oncoming = np.einsum("tk,tmk->tm", my_way, their_way) < -self.cos_parallel
        others = (theirs, present)
        lag, offset = np.zeros(len(clock)), np.zeros(len(clock))
        for round in range(params.rounds):
            lag = self._pace(c, clock, offset, (theirs, present & ~oncoming) if round == 0
                             else others)
            offset = self._lanes(c, clock, lag, others)
        plans = [(lag, offset)]
        offset = self._lanes(c, clock, np.zeros(len(clock)), others)
        plans.append((self._pace(c, clock, offset, others), offset))
        costs = [self._cost(c, clock, lag, offset, others) for lag, offset in plans]
        self._apply(c, clock, *plans[int(np.argmin(costs))])
        self.planned[c] = True

    def _place(self, c: int, clock: np.ndarray, lag: np.ndarray, offset: np.ndarray
               ) -> np.ndarray:
        """Where ``c`` is at each step, ``lag (T, ...)`` behind, ``offset (T, ...)`` aside."""
        walked = clock.reshape((-1,) + (1,) * (lag.ndim - 1)) - lag
        p, _ = self.tracks.at(np.full(walked.shape, c), walked)
        nrm, _ = self.normals.at(np.full(walked.shape, c), walked)
        return p + np.asarray(offset)[..., None] * nrm

    def _pace(self, c: int, clock: np.ndarray, offset: np.ndarray,
              others: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The best lag ``(T,)`` at each step, in lane ``offset (T,)``."""
        params, levels = self.params, self.lag_levels
        mine = self._place(c, clock, levels[None, :].repeat(len(clock), 0),
                           offset[:, None].repeat(len(levels), 1))              # (T, L, 2)
        cost = params.hit * _shortfall(mine, others[0], others[1], self.keep)
        cost += params.wait * levels[None, :] * params.step
        final = params.wait * levels ** 2 / (2.0 * self.catch_up)
        return levels[best_path(cost, self.lag_moves, params.change, 0, final)]

    def _lanes(self, c: int, clock: np.ndarray, lag: np.ndarray,
               others: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The best lane offset ``(T,)`` at each step, ``lag (T,)`` behind.

        Keeping to the pass side costs less, so oncoming walkers pick the same way
        round.  On the path for the first and last steps the smoothing reaches (see
        :meth:`_apply`), so that the smoothed lane still starts and ends on it.
        """
        params, levels = self.params, self.lane_levels
        mine = self._place(c, clock, lag[:, None].repeat(len(levels), 1),
                           levels[None, :].repeat(len(clock), 0))               # (T, V, 2)
        cost = params.hit * _shortfall(mine, others[0], others[1], self.keep)
        cost += self._aside(levels)[None, :] * params.step
        if self.obstacles is not None:
            clear = self.obstacles.signed_distance(mine.reshape(-1, 2)).reshape(cost.shape)
            cost += params.hit * np.maximum(0.0, self.radius - clear)
        n, head = len(clock), min(self.ends, len(clock))   # a window shorter than both ends
        ends = np.r_[:head, max(n - self.ends, head):n]
        cost[np.ix_(ends, np.arange(len(levels)) != self.centre)] = np.inf
        final = np.where(np.arange(len(levels)) == self.centre, 0.0, np.inf)
        # Sideways at most `lateral` times as fast as forward: a waiting walker
        # barely side-steps, and the path never turns sharply.
        p = self._place(c, clock, lag, np.zeros(len(clock)))
        forward = np.linalg.norm(np.diff(p, axis=0, prepend=p[:1]), axis=1) / params.step
        moves = np.arange(-params.lane_moves, params.lane_moves + 1)
        allowed = (np.abs(moves)[None, :] * params.lane_step
                   <= self.lateral * forward[:, None] * params.step + 1e-12)
        return levels[best_path(cost, moves, params.lane_change, self.centre, final, allowed)]

    def _aside(self, offset: np.ndarray) -> np.ndarray:
        """The price per second of lane offsets ``offset``."""
        side = np.where(offset * self.params.pass_side > 0, self.params.other_side, 1.0)
        return self.params.offset * np.abs(offset) * side

    def _cost(self, c: int, clock: np.ndarray, lag: np.ndarray, offset: np.ndarray,
              others: tuple[np.ndarray, np.ndarray]) -> float:
        """The cost of a plan (module docstring), level changes left out."""
        params = self.params
        mine = self._place(c, clock, lag[:, None], offset[:, None])
        hits = _shortfall(mine, others[0], others[1], self.keep).sum()
        if self.obstacles is not None:
            hits += np.maximum(0.0, self.radius - self.obstacles.signed_distance(mine[:, 0])).sum()
        return float(params.hit * hits + params.step * (params.wait * lag + self._aside(offset)).sum()
                     + params.wait * lag[-1] ** 2 / (2.0 * self.catch_up))

    def _apply(self, c: int, clock: np.ndarray, lag: np.ndarray, offset: np.ndarray) -> None:
        """Write character ``c``'s plan into the points, times and lanes of its frames.

        After the window the lag left is caught up at the fastest rate.
        """
        tracks, catch_up = self.tracks, self.catch_up
        offset = _smoothed(offset, self.width)
        tail = np.linspace(0.0, lag[-1] / catch_up, 21)[1:] if lag[-1] > 0 else np.zeros(0)
        real = np.r_[clock, clock[-1] + tail]
        walked = real - np.r_[lag, np.maximum(lag[-1] - catch_up * tail, 0.0)]
        lo, hi = tracks.offsets[c], tracks.offsets[c + 1]
        own = tracks.times[lo:hi]
        inside = (own >= walked[0]) & (own <= walked[-1])
        new = own.copy()
        new[inside] = np.interp(own[inside], walked, real)
        self.times[lo:hi] = new
        self.now.retimed(c)
        side = np.zeros(hi - lo)
        # C2 between the steps (piecewise linear would turn the heading at each step).
        lane = CubicSpline(walked[:len(clock)], offset, extrapolate=False)(own[inside])
        # Spline round-off (1e-15) is no lane change: frames off the lanes stay exact.
        side[inside] = np.where(np.abs(lane) > 1e-9, np.nan_to_num(lane), 0.0)
        self.lane[lo:hi] = side
        self.points[lo:hi] = tracks.points[lo:hi] + side[:, None] * self.normals.points[lo:hi]
