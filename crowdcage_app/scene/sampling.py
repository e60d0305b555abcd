"""Where every character is at a given reference time (for playback and previews).

:func:`frames_at` finds, for each character, the two frames around a time (it reads
only the times); :meth:`FramesAt.positions` interpolates any points array with the
same layout between them.  A view that redraws moving points at a fixed time (a drag
preview) finds the frames once and interpolates ``N`` rows a frame instead of
searching all ``P``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .model import Scene


class FramesAt(NamedTuple):
    """The two frames of each character around one time, and the blend between them.

    Attributes
    ----------
    before, after : (N,) int64
        Point rows of the frame at or before the time and of the next one (the same
        row for a character with one frame).
    weight : (N,) float64
        In [0, 1]: how far the time is from ``before`` towards ``after``.
    present : (N,) bool
        The time lies between the character's first and last frame.
    """

    before: np.ndarray
    after: np.ndarray
    weight: np.ndarray
    present: np.ndarray

    def positions(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(N, 2)`` and unit headings ``(N, 2)`` for ``points (P, 2)``.

        A character that does not move between the two frames heads along ``(1, 0)``.
        """
        p0, p1 = points[self.before], points[self.after]
        step = p1 - p0
        positions = p0 + self.weight[:, None] * step
        length = np.hypot(step[:, 0], step[:, 1])
        headings = np.where(length[:, None] > 0, step / np.where(length > 0, length, 1.0)[:, None],
                            np.array([1.0, 0.0]))
        return positions, headings


def frames_at(scene: Scene, t: float) -> FramesAt:
    """The frames of every character around reference time ``t`` (see :class:`FramesAt`).

    One binary search per character over its own frames, all characters a step at a
    time: ``N log F`` reads of the times, none of the other ``P``.
    """
    n = scene.n_characters
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return FramesAt(empty, empty, np.zeros(0), np.zeros(0, dtype=bool))
    times = scene.times
    start, end = scene.offsets[:-1], scene.offsets[1:] - 1
    present = (times[start] <= t) & (t <= times[end])
    # lo ends as the first frame later than t (end + 1 if none is).
    lo, hi = start.copy(), end + 1
    while True:
        open_ = lo < hi
        if not open_.any():
            break
        mid = (lo + hi) // 2
        later = times[np.minimum(mid, len(times) - 1)] > t
        hi = np.where(open_ & later, mid, hi)
        lo = np.where(open_ & ~later, mid + 1, lo)
    k = np.clip(lo - 1, start, np.maximum(end - 1, start))
    k1 = np.minimum(k + 1, end)
    t0, t1 = times[k], times[k1]
    w = np.where(t1 > t0, np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0), 0.0)
    return FramesAt(k, k1, w, present)


def positions_at(scene: Scene, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and headings of all characters at reference time ``t``.

    Positions are linearly interpolated between the two frames around ``t``; a
    character is present from its first to its last frame.

    Returns
    -------
    positions : (N, 2) float64
    headings : (N, 2) float64
        Unit direction of travel (``(1, 0)`` for a character that does not move).
    present : (N,) bool
    """
    frames = frames_at(scene, t)
    if not len(frames.present):
        return np.zeros((0, 2)), np.zeros((0, 2)), frames.present
    positions, headings = frames.positions(scene.points)
    return positions, headings, frames.present
