"""Obstacle pushes of collision resolution (section 6): characters out of walls.

Each run of consecutive frames of a character closer than the clearance to an
obstacle (or inside it) is translated, as one block easing out along the path, by
the shortest move that clears every frame of the run: sideways to the input walk
(either way), or any of eight directions for a standing character.  The ramps
keep the sideways speed under ``slope`` times the walking speed.  Repeated until
clear (up to ``obstacle_passes`` per iteration).
"""

from __future__ import annotations

import numpy as np

from ..scene.paths import rotate90
from .collision_cages import EASE_SLOPE, RelaxParams, motion_at, window_weights
from .collision_detect import ObstacleField, Tracks, expand_ranges, group_reduce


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
    bad = too_close(tracks, field, movable, active)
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


def too_close(tracks: Tracks, field: ObstacleField, movable: np.ndarray | None,
               active: np.ndarray | None) -> np.ndarray:
    """``(P,)`` bool: frames closer than the clearance to an obstacle (that may move)."""
    bad = field.signed_distance(tracks.points) < field.clearance
    if movable is not None:
        bad &= movable > 0
    if active is not None:
        bad &= np.repeat(active, np.diff(tracks.offsets))
    return bad


def push_out(tracks: Tracks, field: ObstacleField, params: RelaxParams,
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
