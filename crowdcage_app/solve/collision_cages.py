"""Local cages of collision resolution (section 6): pushing two colliders apart.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.padding import smoothstep
from ..scene.paths import rotate90
from .collision_detect import (Collisions, ObstacleField, Tracks, expand_ranges, group_reduce,
                               point_segment_distance, segment_distance)
from .collision_zipper import ZipperParams

#: Largest slope of :func:`ease` (at 1/2): 1.5 * 1.5.
EASE_SLOPE = 2.25


def ease(x: np.ndarray) -> np.ndarray:
    """``smoothstep(smoothstep(x))``: 0 to 1 with zero first and second derivative at the ends."""
    return smoothstep(smoothstep(x))


def window_weights(t: np.ndarray, t0: np.ndarray, t1: np.ndarray, ramp: np.ndarray) -> np.ndarray:
    """Blend weight at times ``t`` of a push over ``[t0, t1]`` easing out over ``ramp``.

    All arguments broadcast; returns 1 inside ``[t0, t1]``, 0 beyond ``ramp`` from it.
    """
    return ease(np.minimum(t - (t0 - ramp), (t1 + ramp) - t) / ramp)


@dataclass(frozen=True)
class RelaxParams:
    """Tuning of :func:`~crowdcage_app.solve.collision_resolve.relax` (times in seconds, distances in metres)."""

    step: float = 1.0                 # subsampling clock of the detection
    push: float = 1.0 / 3.0           # cage translation per iteration, in units of r
    ramp: tuple[float, float] = (3.0, 1.0)   # cage ramp: first push, smallest
    reach: float = 3.0                # neighbour line beyond a collider, first push
    reach_after_yield: float = 0.0    # the same after the yield stage (colliders alone)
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
    zipper: ZipperParams = ZipperParams()   # auto: pace and lanes where groups cross, first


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
                params: RelaxParams, field: ObstacleField | None = None,
                speed_bound: float | None = None) -> CagePlan:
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
    speed_bound : float, optional
        At least :func:`max_speed` of ``tracks`` (default: computed), for
        :func:`near_characters`.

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
    # Members lie within r / 2 + travel of the segment from mid to `end`: a bound on
    # how far from mid, so that only the characters near each collision are looked at.
    window = params.heading_window
    ce, cn = near_characters(tracks, events.t_min, mid, dist / 2 + reach + radius / 2, window,
                             max_speed(tracks) if speed_bound is None else speed_bound)
    ce, cn = _with_colliders(ce, cn, colliders)
    p, before, after, h, v, present = motion_at(tracks, cn, events.t_min[ce], window)
    cos_parallel = np.cos(np.radians(params.parallel_deg))
    members = []
    for side in (0, 1):
        end = pc[:, side] + reach[:, None] * direction[:, side]
        m, e = mid[ce], end[ce]
        walking = (v >= params.stand_speed)
        parallel = np.einsum("ck,ck->c", h, hc[ce, side]) >= cos_parallel
        coherent = np.where(vc[ce, side] >= params.stand_speed, walking & parallel, ~walking)
        on_side = np.einsum("ck,ck->c", p - m, direction[ce, side]) > 0
        # The path near t_min stays within `travel` of p: a cheap bound first.
        travel = np.maximum(np.hypot(*np.moveaxis(before - p, -1, 0)),
                            np.hypot(*np.moveaxis(after - p, -1, 0)))
        rough = np.flatnonzero(present & on_side & coherent
                               & (point_segment_distance(p, m, e) - travel <= radius / 2))
        member = np.zeros(len(ce), dtype=bool)
        member[rough] = np.minimum(
            segment_distance(before[rough], p[rough], m[rough], e[rough]),
            segment_distance(p[rough], after[rough], m[rough], e[rough])) <= radius / 2
        member[(cn == colliders[ce, 0]) | (cn == colliders[ce, 1])] = False
        member[cn == colliders[ce, side]] = True
        members.append(member)
    # The paper's r / 3, or less when less parts the pair.
    step = np.minimum(params.push * radius, (params.target * radius - dist) / 2)
    delta = step[:, None, None] * direction
    if field is not None:
        # A cage is blocked when the push brings any member nearer an obstacle, too near.
        blocked = np.zeros((n_events, 2), dtype=bool)
        for side, member in enumerate(members):
            k = np.flatnonzero(member)
            q = p[k]
            now = field.signed_distance(q)
            then = field.signed_distance(q + delta[ce[k], side])
            np.logical_or.at(blocked[:, side], ce[k], (then < field.clearance) & (then < now))
        # Push the free side twice as far instead.
        for side in (0, 1):
            alone = blocked[:, side] & ~blocked[:, 1 - side]
            delta[alone, 1 - side] *= 2.0
            delta[alone, side] = 0.0
    # Cage 2 e + side; members sorted by cage, then character.
    cage = np.concatenate([2 * ce[member] + side for side, member in enumerate(members)])
    char = np.concatenate([cn[member] for member in members])
    order = np.lexsort((char, cage))
    return CagePlan(char=char[order], cage=cage[order], delta=delta.reshape(-1, 2),
                    axis=hc.reshape(-1, 2), t0=np.repeat(events.t_start, 2),
                    t1=np.repeat(events.t_end, 2), ramp=np.repeat(ramp, 2),
                    members=np.bincount(cage, minlength=2 * n_events))


def max_speed(tracks: Tracks, rows: np.ndarray | None = None) -> float:
    """The fastest frame step of the tracks (m/s), or of the steps into and out of
    ``rows (k,)`` (an update after only those points moved)."""
    n = len(tracks.times)
    # Repeats do no harm to a maximum.
    steps = np.arange(n - 1) if rows is None else np.r_[rows - 1, rows]
    steps = steps[(steps >= 0) & (steps < n - 1)]
    # From a character's last frame to the next one's first is no step.
    owner = np.searchsorted(tracks.offsets, steps, side="right")
    steps = steps[owner == np.searchsorted(tracks.offsets, steps + 1, side="right")]
    gap = np.take(tracks.points, steps + 1, axis=0) - np.take(tracks.points, steps, axis=0)
    dt = np.take(tracks.times, steps + 1) - np.take(tracks.times, steps)
    return float((np.hypot(gap[:, 0], gap[:, 1]) / dt).max(initial=0.0))


def near_characters(tracks: Tracks, t: np.ndarray, centre: np.ndarray, reach: np.ndarray,
                    window: float, speed_bound: float, tick: float = 0.5
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Characters whose motion over ``t[e] +- window`` may come within ``reach[e]`` of
    ``centre[e]``: a superset, found without looking at every character per query.

    Every character's position is taken at the ticks of a ``tick`` s clock nearest to
    the queries, into one spatial index.  Between frames a track moves at most
    ``speed_bound`` (:func:`max_speed` or more), so a position at ``t[e] +- window``
    is within ``speed_bound (window + tick / 2)`` of the one at the nearest tick: that
    slack is added.

    Parameters
    ----------
    tracks : Tracks
    t : (E,) float64
    centre : (E, 2) float64
    reach : (E,) float64
    window : float
        Seconds.
    speed_bound : float
        m/s.
    tick : float
        Seconds.

    Returns
    -------
    event, char : (k,) int64
        Candidate pairs, sorted by event, then character.
    """
    n = tracks.n_characters
    if len(t) == 0 or n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    slack = speed_bound * (window + tick / 2)
    ticks, which = np.unique(np.round(t / tick), return_inverse=True)
    positions, _ = tracks.at(np.arange(n)[None, :], ticks[:, None] * tick)       # (K, N, 2)
    radius = reach + slack
    # Ticks are `gap` apart on a third axis: a query only meets its own tick.
    gap = 2.0 * float(radius.max()) + 1.0
    tree = cKDTree(np.c_[positions.reshape(-1, 2), np.repeat(np.arange(len(ticks)) * gap, n)])
    found = tree.query_ball_point(np.c_[centre, which * gap], radius * (1 + 1e-9) + 1e-9)
    counts = np.array([len(f) for f in found], dtype=np.int64)
    event = np.repeat(np.arange(len(t)), counts)
    flat = np.fromiter((i for f in found for i in f), dtype=np.int64, count=int(counts.sum()))
    char = flat % n
    order = np.lexsort((char, event))
    return event[order], char[order]


def _with_colliders(event: np.ndarray, char: np.ndarray, colliders: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs plus ``(e, a_e)`` and ``(e, b_e)`` of every event, without
    repeats, sorted by event then character."""
    rows = np.arange(len(colliders))
    event = np.r_[event, rows, rows]
    char = np.r_[char, colliders[:, 0], colliders[:, 1]]
    n = int(char.max(initial=0)) + 1
    key = np.unique(event * n + char)
    return key // n, key % n


def soft_max1(x: np.ndarray) -> np.ndarray:
    """A C2 ``max(1, x)``: 1 up to 1, ``x - 1/2`` from 2, a quartic blend between."""
    y = np.clip(x - 1.0, 0.0, 1.0)
    return 1.0 + np.where(x >= 2.0, x - 1.5, y ** 3 - 0.5 * y ** 4)


def cage_displacement(tracks: Tracks, plan: CagePlan, movable: np.ndarray | None = None,
                      field: ObstacleField | None = None, walk: Tracks | None = None,
                      progress: float = 0.5, stand_speed: float = 0.2, margin: float = 0.25
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Displacement of the path points under the translated cages, and the cages.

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
    rows : (u,) int64
        The path points the cages hold, ascending (the others do not move).
    displacement : (u, 2) float64
        Their blend-weighted pushes of all cages, divided where the weights of a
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
    # Sums over the points held, not the whole crowd: a batch costs what it moves.
    rows, held = np.unique(index, return_inverse=True)
    n = len(rows)
    displacement = np.stack([np.bincount(held, shift[:, 0], minlength=n),
                             np.bincount(held, shift[:, 1], minlength=n)], axis=1)
    total = np.bincount(held, gamma, minlength=n)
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
    return rows, displacement, rectangles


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
