"""Collision resolution (section 6): local cages pushed apart, obstacles, time warps.

Each iteration of :func:`relax` first pushes characters out of the obstacles, then
detects the collisions between characters (:mod:`.collision_detect`, exact at the
frame rate) and handles all of them, until none is left or the iteration limit is
reached.  The collisions of one iteration are split into :func:`batches` in which no
character has two collisions at once; the batches run one after the other, each from
the positions the previous one left (Gauss-Seidel: pushing all at once and summing
converges far more slowly in a dense crowd), and a collision that an earlier batch
already parted is skipped.

Local cages (the paper's method, :func:`local_cages`)
    For a collision of ``a`` and ``b`` at ``t_min``, ``u`` is the unit vector from
    ``b`` to ``a`` then (the line between the colliders).  The cage of ``a`` holds
    ``a`` and its *coherent neighbours*: characters present at ``t_min`` that (1) move
    semi-parallel to ``a`` (headings over ``t_min +- heading_window`` within
    ``parallel_deg``; two standing characters count as parallel, a standing and a
    walking one do not) and (2) whose path there comes within ``r / 2`` of the line
    from the midpoint of the colliders through ``a``, extended ``reach`` beyond ``a``
    (Figure 7), on ``a``'s side.  The cage of ``b`` is the mirror image.  Each cage
    is the 4-vertex rectangle, along its collider's heading, around its members'
    frames over the colliding span ``[t_start, t_end]`` widened by a ramp on both
    sides.  The two cages translate rigidly, in opposite directions along ``u``, by
    the paper's ``r / 3`` -- or by less when less parts the pair (to ``target r``).

    Head-on pairs nearly in line (headings opposite within ``parallel_deg``, sideways
    offset under ``r / 2``) pass on a fixed side (``pass_side``, keep right): if
    every pair chose by the noise in its offset, the files of two blocks meeting head
    on would be pushed either way and never part.

    Mean value coordinates reproduce affine maps, so under a rigid translation ``d``
    every enclosed point moves by exactly ``d``: ``mvc @ (cage + d) = p + d``.  The
    points are therefore moved by ``d`` directly, blended by the padding weight
    ``gamma`` of section 4.2 -- measured in time, not arc length, so that a standing
    character is pushed as gently as a walking one: 1 over the colliding span, easing
    to 0 at the ends of the ramps with :func:`ease`, whose first *and* second
    derivatives vanish there, so a path keeps its curvature continuous where the push
    begins and ends (no kink).  A point in several cages of one batch takes their
    blended average (:func:`cage_displacement`).

    Shrinking: the ``k``-th push of the same pair scales the neighbour reach and the
    ramp by ``shrink ** k`` (the ramp not below ``ramp[1]``): the first push moves a
    whole group smoothly, collisions that persist get ever more local pushes.

    Obstacles are constraints for the cages: when a push would bring a member of one
    cage too near an obstacle at ``t_min``, that cage stays and the other moves twice
    as far, and a member whose frames a push would bring too near takes only a half,
    a quarter or none of it.

Obstacles (:func:`obstacle_pushes`)
    Each run of consecutive frames of a character closer than the clearance to an
    obstacle (or inside it) is translated, as one block easing out along the path, by
    the shortest move that clears every frame of the run: sideways to the input walk
    (either way), or any of eight directions for a standing character.  The ramps
    keep the sideways speed under ``slope`` times the walking speed.  Repeated until
    clear (up to ``obstacle_passes`` per iteration).

Time warps (:func:`delay_options`, beyond the paper)
    A collision can also be resolved by slowing one character down: its time track
    becomes ``t + delay * window_weights(t, t_start, t_end, W)`` (:func:`warp`), so it
    falls ``delay`` seconds behind over the ramp before the collision, stays behind
    through it and catches up after: local, like a cage, and the rest of its track
    keeps its timing.  ``W`` keeps every interval ratio within ``1 +- stretch``, times
    stay strictly increasing, and a warp is refused unless every interval stays inside
    the temporal snapback range ``interval_range`` relative to the input.  The
    smallest of ``delays`` that keeps the pair ``delay_margin`` beyond ``r`` wins, for
    whichever collider needs less; the slowed collider's cage (it and its coherent
    neighbours) slows down with it, so that a group waits together.

Yield stage (``strategy="auto"``, :mod:`.collision_warp`)
    Before the first iteration, where groups cross, the later arrivals wait: each
    character is delayed through its conflict zone just enough to pass the ones that
    reached theirs earlier, a follower at least as long as the one ahead, eased in and
    out within the snapback range.  Crossing files too dense to push through then
    interleave in time, and the cages only part what is left (head-on pairs above
    all).  The collisions it parts are reported as YIELD.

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

from ..scene.paths import rotate90
from .collision_detect import (Collisions, CollisionError, ObstacleField, Tracks,
                               detect_collisions, expand_ranges, group_reduce,
                               point_segment_distance, segment_distance)
from .collision_warp import EASE_SLOPE, YieldParams, ease, shift_conflicts, yield_delays, yield_times

STRATEGIES = ("auto", "spatial", "temporal")
#: Per-collision outcome codes in :attr:`RelaxLog.handled`.
SPATIAL, TEMPORAL, NONE, CLEARED, YIELD = 0, 1, -1, 2, 3
def window_weights(t: np.ndarray, t0: np.ndarray, t1: np.ndarray, ramp: np.ndarray) -> np.ndarray:
    """Blend weight at times ``t`` of a push over ``[t0, t1]`` easing out over ``ramp``.

    All arguments broadcast; returns 1 inside ``[t0, t1]``, 0 beyond ``ramp`` from it.
    """
    return ease(np.minimum(t - (t0 - ramp), (t1 + ramp) - t) / ramp)


@dataclass(frozen=True)
class RelaxParams:
    """Tuning of :func:`relax` (times in seconds, distances in metres)."""

    step: float = 1.0                 # subsampling clock of the detection
    push: float = 1.0 / 3.0           # cage translation per iteration, in units of r
    ramp: tuple[float, float] = (3.0, 1.0)   # cage ramp: first push, smallest
    reach: float = 3.0                # neighbour line beyond a collider, first push
    shrink: float = 0.85              # per repeated push of the same pair
    parallel_deg: float = 30.0        # semi-parallel: headings within this angle
    stand_speed: float = 0.2          # slower than this (m/s): standing
    heading_window: float = 0.5       # headings over t +- this
    stretch: float = 1.0 / 3.0        # one warp changes intervals by at most this fraction
    interval_range: tuple[float, float] = (0.3, 3.0)   # temporal snapback range
    delays: tuple[float, ...] = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.5)
    delay_samples: int = 40           # frames sampled per pair when pricing a delay
    delay_margin: float = 0.05        # a delay must clear r by this fraction
    obstacle_passes: int = 4          # obstacle push-outs per iteration
    slope: float = 0.3                # an obstacle push moves sideways at most this times the speed
    min_speed: float = 0.5            # speed assumed for ramps of standing characters
    pass_side: int = 1                # head-on pairs pass on their right (+1), left (-1), free (0)
    target: float = 1.05              # a push aims at this distance, in units of r
    progress: float = 0.5             # a push keeps walkers above this fraction of their speed
    prefer_space: float = 0.5         # auto: a warp wins when cheaper than this times a push
    yielding: YieldParams = YieldParams()   # auto: who waits where groups cross, first


def motion_at(tracks: Tracks, chars: np.ndarray, t: np.ndarray, window: float | np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where characters are at ``t``, where they were and will be, heading and speed.

    Parameters
    ----------
    tracks : Tracks
    chars, t : (...) broadcast
    window : float or (...) float64
        Headings and speeds from ``t - window`` to ``t + window`` (within the track).

    Returns
    -------
    p, before, after : (..., 2) float64
        Positions at ``t`` and at the two ends of the window.
    heading : (..., 2) float64
        Unit direction of travel, ``(1, 0)`` when not moving.
    speed : (...) float64
    present : (...) bool
    """
    chars, t = np.broadcast_arrays(np.asarray(chars, dtype=np.int64),
                                   np.asarray(t, dtype=np.float64))
    p, present = tracks.at(chars, t)
    first, last = tracks.first[chars], tracks.last[chars]
    lo, hi = np.clip(t - window, first, last), np.clip(t + window, first, last)
    before, _ = tracks.at(chars, lo)
    after, _ = tracks.at(chars, hi)
    step = after - before
    length = np.hypot(step[..., 0], step[..., 1])
    speed = np.divide(length, hi - lo, out=np.zeros_like(length), where=hi > lo)
    heading = np.where(length[..., None] > 0,
                       step / np.where(length > 0, length, 1.0)[..., None], np.array([1.0, 0.0]))
    return p, before, after, heading, speed, present


@dataclass(frozen=True)
class CagePlan:
    """The two local cages of each collision of one iteration.

    Cage ``2 e`` belongs to collider ``a`` of event ``e``, cage ``2 e + 1`` to ``b``.

    Attributes
    ----------
    char, cage : (R,) int64
        Members: character and its cage, sorted by cage.
    delta : (C, 2) float64
        Rigid translation of each cage.
    axis : (C, 2) float64
        Unit heading of the cage's collider: the rectangle's long side.
    t0, t1, ramp : (C,) float64
        Each cage holds its members' frames over ``[t0 - ramp, t1 + ramp]``.
    members : (C,) int64
        Characters in each cage.
    """

    char: np.ndarray
    cage: np.ndarray
    delta: np.ndarray
    axis: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    ramp: np.ndarray
    members: np.ndarray


def local_cages(tracks: Tracks, events: Collisions, radius: float, attempts: np.ndarray,
                params: RelaxParams, field: ObstacleField | None = None) -> CagePlan:
    """The two cages of every collision: colliders, coherent neighbours, translations.

    Parameters
    ----------
    tracks : Tracks
    events : Collisions
        E collisions.
    radius : float
    attempts : (E,) int64
        How often each event's pair was pushed before (the shrink exponent).
    params : RelaxParams
    field : ObstacleField, optional
        Blocks pushes towards obstacles.

    Returns
    -------
    CagePlan
    """
    n_events = len(events)
    scale = params.shrink ** attempts
    ramp = np.maximum(params.ramp[1], params.ramp[0] * scale)
    reach = params.reach * scale
    colliders = np.stack([events.a, events.b], axis=1)                       # (E, 2)
    pc, _, _, hc, vc, _ = motion_at(tracks, colliders, events.t_min[:, None], params.heading_window)
    gap = pc[:, 0] - pc[:, 1]
    dist = np.hypot(gap[:, 0], gap[:, 1])
    # The line between the colliders at their closest approach (the paper's continuous
    # t_min), where the gap is square to the relative velocity: at the nearest *frame*
    # it may point along the relative motion, and a push that way only moves the
    # collision to another time.
    w = hc[:, 0] * vc[:, 0, None] - hc[:, 1] * vc[:, 1, None]
    ww = np.einsum("ij,ij->i", w, w)
    moving = ww > params.stand_speed ** 2
    square = gap - (np.einsum("ij,ij->i", gap, w) / np.where(moving, ww, 1.0))[:, None] * w
    line = np.where(moving[:, None], square, gap)
    length = np.hypot(line[:, 0], line[:, 1])
    # Exactly on course for each other: part them sideways to the relative motion.
    side = rotate90(np.where(moving[:, None], w, hc[:, 0]))
    u = np.where(length[:, None] > 1e-9 * radius, line / np.maximum(length, 1e-300)[:, None],
                 side / np.hypot(side[:, 0], side[:, 1])[:, None])
    if params.pass_side:
        # Head-on pairs nearly in line pass on the conventional side (each on its
        # right for +1), the same for every pair: whole groups then part consistently.
        right = -params.pass_side * rotate90(hc[:, 0])
        opposite = np.einsum("ij,ij->i", hc[:, 0], hc[:, 1])
        head_on = ((opposite < -np.cos(np.radians(params.parallel_deg)))
                   & (vc >= params.stand_speed).all(axis=1)
                   & (np.abs(np.einsum("ij,ij->i", gap, right)) < radius / 2))
        u = np.where(head_on[:, None], right, u)
    direction = np.stack([u, -u], axis=1)                                    # (E, 2, 2)
    mid = 0.5 * (pc[:, 0] + pc[:, 1])
    everyone = np.arange(tracks.n_characters)[None, :]
    p, before, after, h, v, present = motion_at(tracks, everyone, events.t_min[:, None],
                                                params.heading_window)    # (E, N, ...)
    cos_parallel = np.cos(np.radians(params.parallel_deg))
    rows = np.arange(n_events)
    members = []
    for side in (0, 1):
        end = pc[:, side] + reach[:, None] * direction[:, side]
        m, e = mid[:, None, :], end[:, None, :]
        walking = (v >= params.stand_speed)
        parallel = np.einsum("enk,ek->en", h, hc[:, side]) >= cos_parallel
        coherent = np.where((vc[:, side] >= params.stand_speed)[:, None], walking & parallel,
                            ~walking)
        on_side = np.einsum("enk,ek->en", p - m, direction[:, side]) > 0
        # The path near t_min stays within `travel` of p: a cheap bound first.
        travel = np.maximum(np.hypot(*np.moveaxis(before - p, -1, 0)),
                            np.hypot(*np.moveaxis(after - p, -1, 0)))
        ce, cn = np.nonzero(present & on_side & coherent
                            & (point_segment_distance(p, m, e) - travel <= radius / 2))
        mask = np.zeros_like(present)
        mask[ce, cn] = np.minimum(
            segment_distance(before[ce, cn], p[ce, cn], mid[ce], end[ce]),
            segment_distance(p[ce, cn], after[ce, cn], mid[ce], end[ce])) <= radius / 2
        mask[rows, colliders[:, 0]] = mask[rows, colliders[:, 1]] = False
        mask[rows, colliders[:, side]] = True
        members.append(mask)
    # The paper's r / 3, or less when less parts the pair.
    step = np.minimum(params.push * radius, (params.target * radius - dist) / 2)
    delta = step[:, None, None] * direction
    if field is not None:
        # A cage is blocked when the push brings any member nearer an obstacle, too near.
        e_, side_, c_ = np.nonzero(np.stack(members, axis=1))
        q = p[e_, c_]
        now = field.signed_distance(q)
        then = field.signed_distance(q + delta[e_, side_])
        blocked = np.zeros((n_events, 2), dtype=bool)
        np.logical_or.at(blocked, (e_, side_), (then < field.clearance) & (then < now))
        # Push the free side twice as far instead.
        for side in (0, 1):
            alone = blocked[:, side] & ~blocked[:, 1 - side]
            delta[alone, 1 - side] *= 2.0
            delta[alone, side] = 0.0
    mask = np.stack(members, axis=1).reshape(2 * n_events, -1)               # (C, N)
    cage, char = np.nonzero(mask)
    return CagePlan(char=char, cage=cage, delta=delta.reshape(-1, 2), axis=hc.reshape(-1, 2),
                    t0=np.repeat(events.t_start, 2), t1=np.repeat(events.t_end, 2),
                    ramp=np.repeat(ramp, 2), members=mask.sum(axis=1))


def soft_max1(x: np.ndarray) -> np.ndarray:
    """A C2 ``max(1, x)``: 1 up to 1, ``x - 1/2`` from 2, a quartic blend between."""
    y = np.clip(x - 1.0, 0.0, 1.0)
    return 1.0 + np.where(x >= 2.0, x - 1.5, y ** 3 - 0.5 * y ** 4)


def cage_displacement(tracks: Tracks, plan: CagePlan, movable: np.ndarray | None = None,
                      field: ObstacleField | None = None, walk: Tracks | None = None,
                      progress: float = 0.5, stand_speed: float = 0.2, margin: float = 0.25
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Displacement of every path point under the translated cages, and the cages.

    Parameters
    ----------
    tracks : Tracks
    plan : CagePlan
    movable : (P,) float64, optional
        Per-point factor in [0, 1] (default 1): how much a point may move.
    field : ObstacleField, optional
        A member whose frames the push would bring too near an obstacle takes only
        half, a quarter or none of it (a constant factor per member and cage, so
        the field stays smooth).
    walk : Tracks, optional
        The input animation.  A walking member whose speed along its input
        direction the push would bring below ``progress`` times its input speed
        takes only a half, a quarter or none of the push's part along its walk (the
        sideways part it takes in full): pushed back along its walk it would stop and
        turn in space (a cusp), where it should rather wait in time.
    progress, stand_speed : float
    margin : float
        Clearance of the rectangles around their enclosed points (metres).

    Returns
    -------
    displacement : (P, 2) float64
        The blend-weighted pushes of all cages, divided where the weights of a
        point add up to more than 1 by :func:`soft_max1` of their sum: a point in
        several cages at once takes about their average (Jacobi averaging), and the
        field stays smooth.
    rectangles : (C, 4, 2) float64
        Each cage before its translation, counter-clockwise.
    """
    t0, t1, ramp = plan.t0[plan.cage], plan.t1[plan.cage], plan.ramp[plan.cage]
    row, index = expand_ranges(*tracks.frames_between(plan.char, t0 - ramp, t1 + ramp))
    gamma = window_weights(tracks.times[index], t0[row], t1[row], ramp[row])
    if movable is not None:
        gamma = gamma * movable[index]
    cage = plan.cage[row]
    n = len(tracks.points)
    delta = plan.delta[plan.cage]                                   # (R, 2), per member
    q = np.take(tracks.points, index, axis=0)
    if walk is not None:
        share = _progress_share(tracks, walk, index, gamma[:, None] * np.take(delta, row, axis=0),
                                row, len(plan.char), progress, stand_speed)
        _, _, _, heading, _, _ = motion_at(walk, plan.char, 0.5 * (t0 + t1), 0.5)
        sideways = delta - np.einsum("ij,ij->i", delta, heading)[:, None] * heading
        delta = share[:, None] * delta + (1.0 - share)[:, None] * sideways
    shift = gamma[:, None] * np.take(delta, row, axis=0)
    if field is not None:
        shift *= _obstacle_share(field, q, shift, row, len(plan.char))[row, None]
    displacement = np.stack([np.bincount(index, shift[:, 0], minlength=n),
                             np.bincount(index, shift[:, 1], minlength=n)], axis=1)
    total = np.bincount(index, gamma, minlength=n)
    crowded = np.flatnonzero(total > 1.0)
    displacement[crowded] /= soft_max1(total[crowded])[:, None]
    # The rectangles, in each collider's (heading, normal) frame.
    along = np.take(plan.axis, cage, axis=0)
    normal = rotate90(along)
    s = np.stack([np.einsum("ij,ij->i", q, along), np.einsum("ij,ij->i", q, normal)], axis=1)
    starts = np.flatnonzero(np.r_[True, cage[1:] != cage[:-1]])
    lo = np.minimum.reduceat(s, starts) - margin
    hi = np.maximum.reduceat(s, starts) + margin
    corners = np.stack([lo, np.c_[hi[:, 0], lo[:, 1]], hi, np.c_[lo[:, 0], hi[:, 1]]], axis=1)
    axis = plan.axis[cage[starts]]
    rectangles = corners[..., :1] * axis[:, None, :] + corners[..., 1:] * rotate90(axis)[:, None, :]
    return displacement, rectangles


def _obstacle_share(field: ObstacleField, q: np.ndarray, shift: np.ndarray, row: np.ndarray,
                    n_rows: int) -> np.ndarray:
    """Largest of 1, 1/2, 1/4, 0 of each row's shift that brings no frame too near an obstacle.

    Parameters
    ----------
    field : ObstacleField
    q, shift : (f, 2) float64
        Frames and their shifts.
    row : (f,) int64
        Ascending row of each frame.
    n_rows : int

    Returns
    -------
    (n_rows,) float64
    """
    share = np.ones(n_rows)
    # Only frames that the whole shift could bring within the clearance of an
    # obstacle's box can end up too near (distances change by at most the shift).
    near = np.flatnonzero(field.box_distance(q) < field.clearance + np.hypot(*shift.T))
    if len(near) == 0:
        return share
    q, shift, row = np.take(q, near, axis=0), np.take(shift, near, axis=0), row[near]
    for level in (1.0, 0.5, 0.25):
        undecided = np.flatnonzero(share[row] == level)
        after = field.signed_distance(np.take(q, undecided, axis=0)
                                      + level * np.take(shift, undecided, axis=0))
        # Too near, and nearer than before the shift (a frame already too near may stay).
        close = undecided[after < field.clearance]
        worse = after[after < field.clearance] < field.signed_distance(np.take(q, close, axis=0))
        hit = group_reduce(np.maximum, worse.astype(np.float64), row[close], n_rows, 0.0) > 0
        share[hit] = level / 2 if level > 0.25 else 0.0
    return share


def _progress_share(tracks: Tracks, walk: Tracks, index: np.ndarray, shift: np.ndarray,
                    row: np.ndarray, n_rows: int, progress: float, stand_speed: float
                    ) -> np.ndarray:
    """Largest of 1, 1/2, 1/4, 0 of each row's shift that keeps its member walking on.

    Parameters
    ----------
    tracks, walk : Tracks
        Now and the input animation (same frames).
    index : (f,) int64
        Frames, consecutive within each row.
    shift : (f, 2) float64
    row : (f,) int64
        Ascending row of each frame.
    n_rows : int
    progress, stand_speed : float
        See :func:`cage_displacement`.

    Returns
    -------
    (n_rows,) float64
    """
    pair = np.flatnonzero((row[1:] == row[:-1]) & (index[1:] == index[:-1] + 1))
    i, j = index[pair], index[pair + 1]
    step_in = np.take(walk.points, j, axis=0) - np.take(walk.points, i, axis=0)
    step = np.take(shift, pair + 1, axis=0) - np.take(shift, pair, axis=0)
    # Only frame steps the shift shortens along the walk can slow a member down.
    back = np.flatnonzero(np.einsum("ij,ij->i", step, step_in) < 0)
    pair, i, j, step = pair[back], i[back], j[back], np.take(step, back, axis=0)
    v_in = np.take(step_in, back, axis=0) / (walk.times[j] - walk.times[i])[:, None]
    speed_in = np.hypot(v_in[:, 0], v_in[:, 1])
    walking = np.flatnonzero(speed_in >= stand_speed)
    pair, i, j, speed_in = pair[walking], i[walking], j[walking], speed_in[walking]
    heading = np.take(v_in, walking, axis=0) / speed_in[:, None]
    dt = tracks.times[j] - tracks.times[i]
    now = np.einsum("ij,ij->i", np.take(tracks.points, j, axis=0)
                    - np.take(tracks.points, i, axis=0), heading) / dt
    change = np.einsum("ij,ij->i", np.take(step, walking, axis=0), heading) / dt
    floor = progress * speed_in
    # The largest share of 1, 1/2, 1/4 keeping each step above the floor, else 0; slower
    # only gets slower with a larger share, so a row takes the smallest over its steps.
    allowed = np.zeros(len(pair))
    for level in (0.25, 0.5, 1.0):
        allowed[now + level * change >= floor] = level
    return group_reduce(np.minimum, allowed, row[pair], n_rows, 1.0)


@dataclass(frozen=True)
class DelayOptions:
    """The cheapest time warp that parts each collision.

    Attributes
    ----------
    side : (E,) int64
        0: slow ``a`` down, 1: ``b``; -1 when no candidate delay parts the pair.
    delay, ramp : (E,) float64
        Seconds of delay at the collision and of each of the two ramps.
    cost : (E,) float64
        ``delay * speed`` of the slowed character (metres), ``inf`` when none.
    """

    side: np.ndarray
    delay: np.ndarray
    ramp: np.ndarray
    cost: np.ndarray


def delay_ramp(delay: np.ndarray, params: RelaxParams) -> np.ndarray:
    """Ramp length keeping every interval ratio of a warp within ``1 +- params.stretch``."""
    return np.maximum(params.ramp[1], EASE_SLOPE * np.asarray(delay) / params.stretch)


def warp(t: np.ndarray, t0: np.ndarray, t1: np.ndarray, delay: np.ndarray,
         ramp: np.ndarray) -> np.ndarray:
    """Times after a local slow-down: ``t + delay * window_weights(t, t0, t1, ramp)``.

    The character falls ``delay`` behind over the ramp before ``t0``, stays behind
    until ``t1`` and catches up over the ramp after it; elsewhere nothing changes.
    All arguments broadcast.
    """
    return t + delay * window_weights(t, t0, t1, ramp)


def delay_options(tracks: Tracks, events: Collisions, radius: float, params: RelaxParams,
                  stuck: np.ndarray) -> DelayOptions:
    """Price slowing down either character of each collision, for every candidate delay.

    Parameters
    ----------
    tracks : Tracks
    events : Collisions
    radius : float
    params : RelaxParams
    stuck : (P + 1,) int64
        Prefix counts of the frames that may not change time.

    Returns
    -------
    DelayOptions
    """
    n_events, delays = len(events), np.asarray(params.delays, dtype=np.float64)
    ramps = delay_ramp(delays, params)
    colliders = np.stack([events.a, events.b], axis=1)
    e, side, k = (g.ravel() for g in np.meshgrid(np.arange(n_events), (0, 1),
                                                 np.arange(len(delays)), indexing="ij"))
    slow, other = colliders[e, side], colliders[e, 1 - side]
    t0, t1 = events.t_start[e], events.t_end[e]
    first, stop = tracks.frames_between(slow, t0 - ramps[k], t1 + ramps[k])
    stride = np.maximum(1, -((first - stop) // params.delay_samples))
    row, index = expand_ranges(first, stop, stride)
    moved = warp(tracks.times[index], t0[row], t1[row], delays[k[row]], ramps[k[row]])
    there, present = tracks.at(other[row], moved)
    gap = np.take(tracks.points, index, axis=0) - there
    dist = np.where(present, np.hypot(gap[:, 0], gap[:, 1]), np.inf)
    closest = group_reduce(np.minimum, dist, row, len(e), np.inf)
    ok = (closest >= radius * (1.0 + params.delay_margin)) & (stuck[stop] == stuck[first])
    _, _, _, _, speed, _ = motion_at(tracks, slow, events.t_min[e], params.heading_window)
    cost = np.where(ok, delays[k] * np.maximum(speed, params.min_speed), np.inf)
    cost = cost.reshape(n_events, -1)
    best = np.argmin(cost, axis=1) if n_events else np.zeros(0, dtype=np.int64)
    best_cost = cost[np.arange(n_events), best]
    found = np.isfinite(best_cost)
    pick = np.arange(n_events) * cost.shape[1] + best
    return DelayOptions(side=np.where(found, side[pick], -1),
                        delay=np.where(found, delays[k[pick]], 0.0),
                        ramp=np.where(found, ramps[k[pick]], 0.0), cost=best_cost)


def warped_frames(tracks: Tracks, reference: Tracks, chars: np.ndarray, t0: np.ndarray,
                  t1: np.ndarray, delay: np.ndarray, ramp: np.ndarray,
                  interval_range: tuple[float, float], stuck: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frames a warp per character changes, their new times, and whether it is allowed.

    A warp is allowed when every interval of the character it touches stays within
    ``interval_range`` times the same interval of ``reference`` (the input times),
    and none of its frames is stuck.

    Parameters
    ----------
    tracks : Tracks
    reference : Tracks
        The input animation.
    chars : (k,) int64
        Distinct characters.
    t0, t1, delay, ramp : (k,) float64
        As :func:`warp`.
    interval_range : (float, float)
    stuck : (P + 1,) int64
        Prefix counts of the frames that may not change time.

    Returns
    -------
    index : (f,) int64
        Frames that change.
    times : (f,) float64
        Their new times.
    allowed : (k,) bool
    """
    first, stop = tracks.frames_between(chars, t0 - ramp, t1 + ramp)
    # One frame more on each side: the intervals into and out of the warp.
    lo = np.maximum(first - 1, tracks.offsets[chars])
    hi = np.minimum(stop + 1, tracks.offsets[chars + 1])
    row, index = expand_ranges(lo, hi)
    new = warp(tracks.times[index], t0[row], t1[row], delay[row], ramp[row])
    same = np.r_[row[1:] == row[:-1], False]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.diff(new, append=0.0) / np.diff(reference.times[index], append=0.0)
    bad = same & ~((ratio >= interval_range[0]) & (ratio <= interval_range[1]))
    allowed = ((group_reduce(np.maximum, bad.astype(np.float64), row, len(chars), 0.0) == 0)
               & (stuck[stop] == stuck[first]))
    return index, new, allowed


def obstacle_pushes(tracks: Tracks, field: ObstacleField, params: RelaxParams,
                    movable: np.ndarray | None = None, active: np.ndarray | None = None,
                    walk: Tracks | None = None) -> tuple[np.ndarray, int]:
    """One push-out of every run of frames too close to (or inside) an obstacle.

    Parameters
    ----------
    tracks : Tracks
    field : ObstacleField
    params : RelaxParams
    movable : (P,) float64, optional
        Per-point factor in [0, 1].
    active : (N,) bool, optional
        Only these characters are pushed.
    walk : Tracks, optional
        The input animation (default ``tracks``): pushes go sideways to how the
        character walked there, so that one that earlier pushes slowed down in space
        is not taken for a standing one.

    Returns
    -------
    displacement : (P, 2) float64
    runs : int
        Runs pushed (0: every frame is clear).
    """
    points, offsets = tracks.points, tracks.offsets
    n = len(points)
    owner = np.repeat(np.arange(tracks.n_characters), np.diff(offsets))
    bad = _too_close(tracks, field, movable, active)
    if not bad.any():
        return np.zeros((n, 2)), 0
    first = np.zeros(n, dtype=bool)
    first[offsets[:-1]] = True
    starts = np.flatnonzero(bad & (first | ~np.r_[False, bad[:-1]]))
    last = np.zeros(n, dtype=bool)
    last[offsets[1:] - 1] = True
    ends = np.flatnonzero(bad & (last | ~np.r_[bad[1:], False]))
    chars = owner[starts]
    t0, t1 = tracks.times[starts], tracks.times[ends]
    _, _, _, heading, speed, _ = motion_at(walk or tracks, chars, 0.5 * (t0 + t1),
                                           np.maximum(params.heading_window, 0.5 * (t1 - t0)))
    normal = rotate90(heading)
    angles = np.arange(8) * (np.pi / 4)
    compass = np.c_[np.cos(angles), np.sin(angles)]
    # Candidate moves per run: sideways to the walk (a push along it would make the
    # character stop and turn in space), any way for a standing character.
    options = np.concatenate([normal[:, None], -normal[:, None],
                              np.broadcast_to(compass, (len(starts), 8, 2))], axis=1)
    standing = speed < params.stand_speed
    usable = np.c_[np.ones((len(starts), 2), dtype=bool), np.repeat(standing[:, None], 8, axis=1)]
    row, index = expand_ranges(starts, ends + 1)
    need = np.full(options.shape[:2], np.inf)
    for c in range(options.shape[1]):
        use = usable[row, c]
        need[usable[:, c], c] = group_reduce(
            np.maximum, field.exit_distance(points[index[use]], options[row[use], c]), row[use],
            len(starts), 0.0)[usable[:, c]]
    best = np.argmin(need, axis=1)
    runs = np.arange(len(starts))
    # A little beyond the grown boundary, so rounding does not leave a point on it.
    delta = (need[runs, best] + 0.01 * field.clearance)[:, None] * options[runs, best]
    # Sideways no faster than `slope` times the walking speed.
    ramp = np.maximum(params.ramp[1], EASE_SLOPE * need[runs, best]
                      / (params.slope * np.maximum(speed, params.min_speed)))
    p_row, p_index = expand_ranges(*tracks.frames_between(chars, t0 - ramp, t1 + ramp))
    gamma = window_weights(tracks.times[p_index], t0[p_row], t1[p_row], ramp[p_row])
    if movable is not None:
        gamma = gamma * movable[p_index]
    shift = gamma[:, None] * np.take(delta, p_row, axis=0)
    displacement = np.stack([np.bincount(p_index, shift[:, 0], minlength=n),
                             np.bincount(p_index, shift[:, 1], minlength=n)], axis=1)
    return displacement, len(starts)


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
    handled : list of dict
        One per iteration with collisions: ``events`` (Collisions), ``strategy``
        ``(E,)`` (SPATIAL, TEMPORAL, NONE: could not be handled, CLEARED: parted by an
        earlier batch of the iteration), ``spatial_cost``, ``temporal_cost``
        ``(E,)`` metres, ``slowed`` ``(E,)`` (character or -1), ``delay`` ``(E,)`` s,
        ``rectangles`` ``(E, 2, 4, 2)`` (NaN for temporal ones).  When the yield
        stage parted collisions, its entry comes first: those collisions, all YIELD.
    obstacle_runs : int
        Runs of frames pushed out of obstacles, over all iterations.
    obstacle_left : (k,) int64
        Points still closer than the clearance to an obstacle.
    """

    found: Collisions
    left: Collisions | None = None
    iterations: int = 0
    converged: bool = False
    handled: list = field(default_factory=list)
    obstacle_runs: int = 0
    obstacle_left: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def relax(points: np.ndarray, times: np.ndarray, offsets: np.ndarray, radius: float,
          max_iterations: int = 50, *, obstacles: ObstacleField | None = None,
          obstacles_only: bool = False, strategy: str = "auto",
          movable: np.ndarray | None = None, active: np.ndarray | None = None,
          params: RelaxParams = RelaxParams(),
          on_iteration: Callable[[int, int], None] | None = None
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
    log = RelaxLog(found=detect_collisions(tracks, radius, params.step, active))
    attempts: dict[tuple[int, int], int] = {}
    # `events` are the collisions of the tracks as they are while `fresh`: a detection
    # is only repeated after something moved.
    events, fresh = log.found, not obstacles_only
    if strategy == "auto" and fresh and len(events):
        tracks, events, record = _yield(tracks, events, radius, params, movable, active)
        if len(record["events"]):
            log.handled.append(record)
    for iteration in range(max_iterations):
        if on_iteration is not None:
            on_iteration(iteration, max_iterations)
        log.iterations = iteration + 1
        clear = True
        if obstacles is not None:
            clear, runs = _push_out(tracks, obstacles, params, movable, active, reference)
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
                                 movable, reference)
        fresh = False
        log.handled.append(record)
        if (record["strategy"] == NONE).all() and clear:
            break   # nothing can be done about the collisions that are left
    log.left = events if fresh else detect_collisions(tracks, radius, params.step, active)
    if obstacles is not None:
        log.obstacle_left = np.flatnonzero(_too_close(tracks, obstacles, None, active))
    log.converged = len(log.obstacle_left) == 0 and (obstacles_only or len(log.left) == 0)
    return tracks.points, tracks.times, log


def _yield(tracks: Tracks, found: Collisions, radius: float, params: RelaxParams,
           movable: np.ndarray | None, active: np.ndarray | None
           ) -> tuple[Tracks, Collisions, dict]:
    """The yield stage (:mod:`.collision_warp`): who waits where groups cross.

    Returns
    -------
    tracks : Tracks
        With the warped times.
    events : Collisions
        The collisions left.
    record : dict
        A :attr:`RelaxLog.handled` entry of the found collisions it parted: the
        later of each pair waited (``slowed``, its ``delay``), priced like a time
        warp, against a push of the two colliders alone.
    """
    fixed = np.zeros(tracks.n_characters, dtype=bool) if active is None else ~active
    if movable is not None:
        # A warp moves frames in time: only characters free to move everywhere wait.
        owner = np.repeat(np.arange(tracks.n_characters), np.diff(tracks.offsets))
        fixed[owner[movable < 1.0]] = True
    conflicts = shift_conflicts(tracks, radius, params.yielding, active)
    delay = yield_delays(conflicts, fixed, params.yielding)
    tracks = Tracks.build(tracks.points, yield_times(tracks, delay, conflicts.z0, conflicts.z1,
                                                     params.yielding), tracks.offsets)
    events = detect_collisions(tracks, radius, params.step, active)
    n = tracks.n_characters
    parted = np.flatnonzero(~np.isin(found.a * n + found.b, events.a * n + events.b))
    done = found.take(parted)
    slowed = np.where(delay[done.a] >= delay[done.b], done.a, done.b)
    _, _, _, _, speed, _ = motion_at(tracks, slowed, done.t_min, params.heading_window)
    record = {"events": done, "strategy": np.full(len(done), YIELD),
              "spatial_cost": radius - done.d_min,
              "temporal_cost": delay[slowed] * np.maximum(speed, params.min_speed),
              "slowed": slowed, "delay": delay[slowed],
              "rectangles": np.full((len(done), 2, 4, 2), np.nan)}
    return tracks, events, record


def _too_close(tracks: Tracks, field: ObstacleField, movable: np.ndarray | None,
               active: np.ndarray | None) -> np.ndarray:
    """``(P,)`` bool: frames closer than the clearance to an obstacle (that may move)."""
    bad = field.signed_distance(tracks.points) < field.clearance
    if movable is not None:
        bad &= movable > 0
    if active is not None:
        bad &= np.repeat(active, np.diff(tracks.offsets))
    return bad


def _push_out(tracks: Tracks, field: ObstacleField, params: RelaxParams,
              movable: np.ndarray | None, active: np.ndarray | None,
              walk: Tracks) -> tuple[bool, int]:
    """Up to ``obstacle_passes`` push-outs, in place; returns (clear from the start, runs)."""
    total = 0
    for _ in range(params.obstacle_passes):
        shift, runs = obstacle_pushes(tracks, field, params, movable, active, walk)
        if runs == 0:
            break
        total += runs
        tracks.points[...] += shift
    return total == 0, total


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
            reference: Tracks) -> tuple[Tracks, dict]:
    """Choose a strategy per collision and make the moves of one iteration, batch by batch.

    Returns
    -------
    tracks : Tracks
        With the moved points and warped times (rebuilt when times changed).
    record : dict
        One entry of :attr:`RelaxLog.handled`.
    """
    n_events = len(events)
    record = {"events": events, "strategy": np.full(n_events, CLEARED),
              "spatial_cost": np.zeros(n_events), "temporal_cost": np.full(n_events, np.inf),
              "slowed": np.full(n_events, -1), "delay": np.zeros(n_events),
              "rectangles": np.full((n_events, 2, 4, 2), np.nan)}
    batch = batches(events, params.ramp[1])
    for b in range(batch.max() + 1):
        index = np.flatnonzero(batch == b)
        pa, _ = tracks.at(events.a[index], events.t_min[index])
        pb, _ = tracks.at(events.b[index], events.t_min[index])
        # Earlier batches may have parted this pair already.
        index = index[np.hypot(*(pa - pb).T) < radius]
        if len(index) == 0:
            continue
        sub = events.take(index)
        tracks = _handle_batch(tracks, sub, index, record, radius, strategy, attempts, params,
                               obstacles, movable, reference)
    return tracks, record


def _handle_batch(tracks: Tracks, events: Collisions, index: np.ndarray, record: dict,
                  radius: float, strategy: str, attempts: dict[tuple[int, int], int],
                  params: RelaxParams, obstacles: ObstacleField | None,
                  movable: np.ndarray | None, reference: Tracks) -> Tracks:
    """Handle one batch: fill ``record`` at ``index``, move points in place, warp times."""
    n_events = len(events)
    keys = list(zip(events.a.tolist(), events.b.tolist()))
    tries = np.array([attempts.get(key, 0) for key in keys], dtype=np.int64)
    plan = local_cages(tracks, events, radius, tries, params, obstacles)
    group = plan.members.reshape(-1, 2)
    spatial_cost = group.sum(axis=1) * (radius - events.d_min) / 2.0
    record["spatial_cost"][index] = spatial_cost
    choice = np.full(n_events, SPATIAL)
    warps = None
    if strategy != "spatial":
        stuck = np.r_[0, np.cumsum(movable < 1.0)] if movable is not None \
            else np.zeros(len(tracks.times) + 1, dtype=np.int64)
        options = delay_options(tracks, events, radius, params, stuck)
        fallback = NONE if strategy == "temporal" else SPATIAL
        # The slowed character's coherent neighbours would have to slow down too.
        temporal_cost = options.cost * group[np.arange(n_events), np.maximum(options.side, 0)]
        record["temporal_cost"][index] = temporal_cost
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
        owner = np.repeat(np.arange(tracks.n_characters), np.diff(tracks.offsets))[frames]
        keep = np.isin(owner, chars[ok])
        warps = (frames[keep], times[keep])
        temporal = np.setdiff1d(temporal, refused)
        record["slowed"][index[temporal]] = np.where(options.side[temporal] == 0,
                                                     events.a[temporal], events.b[temporal])
        record["delay"][index[temporal]] = options.delay[temporal]
    spatial = np.flatnonzero(choice == SPATIAL)
    if len(spatial):
        chosen = np.isin(plan.cage // 2, spatial)
        moved = dataclasses.replace(plan, char=plan.char[chosen], cage=plan.cage[chosen])
        shift, rect = cage_displacement(tracks, moved, movable, obstacles, reference,
                                        params.progress, params.stand_speed)
        tracks.points[...] += shift
        record["rectangles"].reshape(-1, 4, 2)[2 * index[spatial, None] + np.array([0, 1])] = \
            rect.reshape(-1, 2, 4, 2)
        for e in spatial:
            attempts[keys[e]] = attempts.get(keys[e], 0) + 1
    record["strategy"][index] = choice
    if warps is not None and len(warps[0]):
        tracks.times[warps[0]] = warps[1]
        tracks = Tracks.build(tracks.points, tracks.times, tracks.offsets)
    return tracks
