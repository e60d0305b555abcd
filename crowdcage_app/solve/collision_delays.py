"""Time warps of collision resolution (beyond the paper): a collider waits.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collision_cages import EASE_SLOPE, RelaxParams, motion_at, window_weights
from .collision_detect import Collisions, Tracks, expand_ranges, group_reduce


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
