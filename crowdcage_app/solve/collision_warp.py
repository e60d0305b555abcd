"""Yielding (beyond the paper): a coordinated time warp before the local cages.

Where groups cross, pushing in space alone cannot always part them: a walker crossing a
file of walkers at the same speed needs the file's members ``2 r / cos(theta / 2)``
apart (1.41 m for ``r = 0.5`` at right angles), and denser files leave no gap to
push it into.  Some walkers must wait.  :func:`yield_delays` decides who, from the
trajectories alone, before :func:`~.collision_resolve.relax` pushes the rest apart.

Conflicts as forbidden time shifts (:func:`shift_conflicts`)
    If character ``c`` is ``D_c`` seconds behind its input timing where it meets
    ``d`` (``D_d`` behind), they are at input times ``tau`` and ``sigma`` at the same
    moment when ``D_c - D_d = sigma - tau``.  Every pair of path samples closer than
    ``r (1 + margin)`` therefore forbids the shift ``sigma - tau``; per ordered pair
    the forbidden shifts span an interval ``[lo, hi]`` (widened by the sample step).
    Head-on pairs are left out: no delay lets two walkers in one lane pass, the cages
    give them their sides.  Crossing pairs (headings neither parallel nor opposite
    within ``parallel_deg``) mark each character's *conflict zone*, the input times
    ``[z0, z1]`` at which its path runs near a crossing path.  A parallel pair with
    ``hi < 0`` is a follower ``c`` behind ``d``.

Who yields (:func:`yield_delays`)
    Characters are delayed in the order they reach their zone, each against those
    before it (a priority rule: the later arrival waits): the smallest delay on a grid
    of ``yield_step`` that no crossing conflict forbids, else the one least inside
    the forbidden intervals.  A follower never waits less than the one it follows
    (it would walk into it while they slow down), so a file yields as one and the
    ones behind inherit the wait.

The warp (:func:`yield_times`)
    The time track becomes ``t + D w(t)``: ``w`` eases from 0 to 1 (:func:`ease`)
    before ``z0``, stays 1 through the zone and eases back after ``z1``.  The ramps
    are as long as keeps every interval ratio within ``[catch_up, slow_down]``: a
    character slows to no less than ``1 / slow_down`` of its speed and catches up no
    faster than ``1 / catch_up`` times it, within the temporal snapback range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.padding import smoothstep
from .collision_detect import Tracks, expand_ranges

#: Largest slope of :func:`ease` (at 1/2): 1.5 * 1.5.
EASE_SLOPE = 2.25


def ease(x: np.ndarray) -> np.ndarray:
    """``smoothstep(smoothstep(x))``: 0 to 1 with zero first and second derivative at the ends."""
    return smoothstep(smoothstep(x))


@dataclass(frozen=True)
class YieldParams:
    """Tuning of the yield stage (seconds, metres, ratios)."""

    sample: float = 0.2              # path samples this far apart in time
    margin: float = 0.1              # conflicts below r (1 + margin)
    max_delay: float = 4.0           # grid of delays beyond a follower's floor
    step: float = 0.05               # grid spacing
    slow_down: float = 2.0           # largest interval ratio while falling behind
    catch_up: float = 0.7            # smallest interval ratio while catching up
    parallel_deg: float = 30.0       # parallel / opposite headings within this angle


@dataclass(frozen=True)
class ShiftConflicts:
    """Forbidden time shifts between characters and their conflict zones.

    Attributes
    ----------
    c, d : (K,) int64
        Ordered pairs (both orders present): ``D_c - D_d`` must avoid ``(lo, hi)``.
    lo, hi : (K,) float64
    follows : (K,) bool
        ``c`` walks behind ``d`` on a parallel path.
    crossing : (K,) bool
        The paths cross (neither parallel nor opposite).
    z0, z1 : (N,) float64
        Input times of each character's conflict zone, NaN for none.
    """

    c: np.ndarray
    d: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    follows: np.ndarray
    crossing: np.ndarray
    z0: np.ndarray
    z1: np.ndarray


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


def _headings(tracks: Tracks, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit headings ``(S, 2)`` (central differences, ``(1, 0)`` at rest) and speeds ``(S,)``."""
    lo = np.maximum(index - 1, np.repeat(tracks.offsets[:-1], np.diff(tracks.offsets))[index])
    hi = np.minimum(index + 1, np.repeat(tracks.offsets[1:] - 1, np.diff(tracks.offsets))[index])
    step = tracks.points[hi] - tracks.points[lo]
    length = np.hypot(step[:, 0], step[:, 1])
    dt = tracks.times[hi] - tracks.times[lo]
    heading = np.where(length[:, None] > 0, step / np.maximum(length, 1e-300)[:, None], [1.0, 0.0])
    return heading, np.divide(length, dt, out=np.zeros_like(length), where=dt > 0)


def shift_conflicts(tracks: Tracks, radius: float, params: YieldParams,
                    active: np.ndarray | None = None) -> ShiftConflicts:
    """The forbidden shifts of all pairs whose paths come closer than ``r (1 + margin)``.

    Parameters
    ----------
    tracks : Tracks
    radius : float
    params : YieldParams
    active : (N,) bool, optional
        Only pairs of these characters.

    Returns
    -------
    ShiftConflicts
    """
    index, owner = path_samples(tracks, params.sample)
    if active is not None:
        keep = active[owner]
        index, owner = index[keep], owner[keep]
    heading, speed = _headings(tracks, index)
    tau = tracks.times[index]
    # Samples `sample` apart in time are up to speed * sample apart in space.
    reach = radius * (1.0 + params.margin) + 0.5 * params.sample * speed.max(initial=0.0)
    i, j = cKDTree(tracks.points[index]).query_pairs(reach, output_type="ndarray").T
    cos = np.einsum("ij,ij->i", heading[i], heading[j])
    cos_parallel = np.cos(np.radians(params.parallel_deg))
    keep = (owner[i] != owner[j]) & (cos >= -cos_parallel)
    i, j, cos = i[keep], j[keep], cos[keep]
    c, d = np.r_[owner[i], owner[j]], np.r_[owner[j], owner[i]]
    shift, cos = np.r_[tau[j] - tau[i], tau[i] - tau[j]], np.r_[cos, cos]
    n = tracks.n_characters
    crossing = cos < cos_parallel
    z0, z1 = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(z0, c[crossing], np.r_[tau[i], tau[j]][crossing])
    np.maximum.at(z1, c[crossing], np.r_[tau[i], tau[j]][crossing])
    key = c * n + d
    order = np.argsort(key, kind="stable")
    key, shift, cos = key[order], shift[order], cos[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if len(key) else np.zeros(0, int)
    lo = np.minimum.reduceat(shift, starts) - params.sample if len(key) else np.zeros(0)
    hi = np.maximum.reduceat(shift, starts) + params.sample if len(key) else np.zeros(0)
    parallel = np.minimum.reduceat(cos, starts) >= cos_parallel if len(key) else np.zeros(0, bool)
    none = ~np.isfinite(z0)
    return ShiftConflicts(c=key[starts] // n, d=key[starts] % n, lo=lo, hi=hi,
                          follows=parallel & (hi < 0), crossing=~parallel,
                          z0=np.where(none, np.nan, z0), z1=np.where(none, np.nan, z1))


def yield_delays(conflicts: ShiftConflicts, fixed: np.ndarray, params: YieldParams
                 ) -> np.ndarray:
    """Delay of every character in its conflict zone, earliest arrivals first.

    Parameters
    ----------
    conflicts : ShiftConflicts
    fixed : (N,) bool
        Characters that may not be delayed (they keep 0 and bind the others).
    params : YieldParams

    Returns
    -------
    (N,) float64
        Seconds, >= 0; 0 for the fixed and for those without a zone.
    """
    n = len(fixed)
    delay = np.zeros(n)
    done = fixed | np.isnan(conflicts.z0)
    # A forbidden interval that covers the whole grid cannot be dodged: the cages do it.
    near = (conflicts.hi > -params.max_delay) & (conflicts.lo < params.max_delay)
    dodge = conflicts.crossing & near & (conflicts.hi - conflicts.lo < 2 * params.max_delay)
    follow = conflicts.follows & near
    grid = np.arange(0.0, params.max_delay + 0.5 * params.step, params.step)
    order = np.argsort(np.where(done, np.inf, conflicts.z0), kind="stable")
    by_char = np.argsort(conflicts.c, kind="stable")
    bounds = np.searchsorted(conflicts.c[by_char], np.arange(n + 1))
    for c in order[:int((~done).sum())]:
        rows = by_char[bounds[c]:bounds[c + 1]]
        rows = rows[done[conflicts.d[rows]]]
        floor = delay[conflicts.d[rows[follow[rows]]]].max(initial=0.0)
        rows = rows[dodge[rows]]
        lo = delay[conflicts.d[rows]] + conflicts.lo[rows]
        hi = delay[conflicts.d[rows]] + conflicts.hi[rows]
        options = floor + grid
        # How deep each option lies inside the forbidden intervals; the smallest
        # delay breaks ties, so a free option is the earliest one.
        depth = np.maximum(0.0, np.minimum(options[:, None] - lo, hi - options[:, None])).sum(axis=1)
        delay[c] = options[np.argmin(depth + 1e-3 * params.step * np.arange(len(options)))]
        done[c] = True
    return delay


def yield_times(tracks: Tracks, delay: np.ndarray, z0: np.ndarray, z1: np.ndarray,
                params: YieldParams) -> np.ndarray:
    """New frame times: each character ``delay`` behind through its zone, eased in and out.

    Parameters
    ----------
    tracks : Tracks
    delay, z0, z1 : (N,) float64
        Zero delays (and NaN zones) leave a character's times as they are.
    params : YieldParams

    Returns
    -------
    (P,) float64
    """
    owner = np.repeat(np.arange(tracks.n_characters), np.diff(tracks.offsets))
    d = delay[owner]
    lo, hi = np.nan_to_num(z0)[owner], np.nan_to_num(z1)[owner]
    # A delay d eased over a ramp changes the intervals by up to d * EASE_SLOPE / ramp.
    ramp_in = np.maximum(EASE_SLOPE * d / (params.slow_down - 1.0), 1e-9)
    ramp_out = np.maximum(EASE_SLOPE * d / (1.0 - params.catch_up), 1e-9)
    t = tracks.times
    w = np.where(t < lo, ease((t - (lo - ramp_in)) / ramp_in),
                 np.where(t > hi, ease(((hi + ramp_out) - t) / ramp_out), 1.0))
    return t + d * w

