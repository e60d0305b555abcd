"""Direct placement edits of a cage's content: move, turn, scale, retime, jitter (no solve).

These are the edits a layout tool offers beside the ARAP drag: a similarity transform
of the enclosed points, a shift and speed change of the enclosed frames' times, and
per-character random offsets after Golaem's layout noise.  Their results are mixed
with the originals by :func:`blended` and the cage's padding weight ``gamma`` (see
:mod:`crowdcage_app.geometry.padding`), as the deformed positions are, so frames with
``gamma == 1`` get the edited value bit for bit and frames with ``gamma == 0`` keep
theirs; :func:`retimed` does that blend itself, since it must check its outcome.

A retime can break the data model: where a track enters or leaves the cage the blend
ramps between the new times and the old ones, and when the edit moves a frame by more
time than the ramp lasts (a large shift, or a speed change far from ``t0``) the ramp
runs backwards.  :func:`retimed` checks the whole scene and refuses such an edit with a
:class:`RetimeError` naming the track.
"""

from __future__ import annotations

import numbers

import numpy as np

#: Allowed speed factors of :func:`retimed` (1 keeps the pace, 2 plays twice as fast).
SPEED = (0.01, 100.0)
#: Largest time shift of :func:`retimed` in seconds, either way.
SHIFT_MAX = 1e6
#: Allowed amplitudes of :func:`jitter`: metres, degrees and seconds.
JITTER_TRANSLATE = (0.0, 100.0)
JITTER_ROTATE = (0.0, 180.0)
JITTER_TIME = (0.0, 3600.0)


class RetimeError(ValueError):
    """A retime would make time run backwards on a track (one-line message).

    Attributes
    ----------
    character : int
        Index of the first track that breaks (a row of the scene, not an id).
    frame : int
        Frame within that track whose time is not after the previous frame's.
    """

    def __init__(self, message: str, character: int, frame: int) -> None:
        super().__init__(message)
        self.character = character
        self.frame = frame


def similarity(points: np.ndarray, translate=(0.0, 0.0), rotate: float = 0.0,
               scale: float = 1.0, about=(0.0, 0.0)) -> np.ndarray:
    """Points moved by ``p' = about + scale * R(rotate) (p - about) + translate``.

    Parameters
    ----------
    points : (k, 2) float64
    translate : (2,) float64
        Added last, in the units of ``points``.
    rotate : float
        Degrees, counter-clockwise.
    scale : float
        Positive factor about ``about``.
    about : (2,) float64
        The fixed point of the rotation and the scaling.

    Returns
    -------
    (k, 2) float64
    """
    points = _xy(points, "points")
    translate = _vector(translate, "translate")
    about = _vector(about, "about")
    rotate = _finite(rotate, "rotate")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale: must be a finite factor > 0, got {scale!r}")
    linear = scale * _rotation(np.array([rotate]))[0]
    # Written as p + displacement so that the identity returns the points bit for bit
    # and a pure translation is exactly p + translate (scale * R - I is exactly 0).
    return points + ((points - about) @ (linear - np.eye(2)).T + translate)


def blended(before: np.ndarray, after: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """``before + gamma * (after - before)``, exactly ``after`` where ``gamma == 1``.

    Parameters
    ----------
    before, after : (k, 2) or (k,) float64
        Original and edited values of the enclosed points, the same shape.
    gamma : (k,) float64
        Padding weights in [0, 1].

    Returns
    -------
    (k, 2) or (k,) float64
        Like ``before``; equal to ``before`` bit for bit where ``gamma == 0``.
    """
    before = np.asarray(before, dtype=np.float64)
    after = np.asarray(after, dtype=np.float64)
    if before.shape != after.shape or before.ndim not in (1, 2):
        raise ValueError(f"before and after: expected the same shape (k,) or (k, 2), "
                         f"got {before.shape} and {after.shape}")
    gamma = _weights(gamma, len(before))
    g = gamma if before.ndim == 1 else gamma[:, None]
    # The formula alone rounds: before + 1 * (after - before) need not be after.
    mixed = before + g * (after - before)
    return np.where(g == 1, after, np.where(g == 0, before, mixed))


def retimed(times: np.ndarray, offsets: np.ndarray, point_indices: np.ndarray,
            gamma: np.ndarray, shift: float, speed: float, t0: float | None = None,
            extra: np.ndarray | None = None) -> np.ndarray:
    """New times of the enclosed frames: ``t0 + (t - t0) / speed + shift``, blended.

    Parameters
    ----------
    times : (P,) float64
        Reference time of every frame, CSR by ``offsets``, strictly increasing per track.
    offsets : (N + 1,) int64
        Character ``c`` owns frames ``offsets[c]:offsets[c + 1]``.
    point_indices : (k,) int64
        The enclosed frames, ascending.
    gamma : (k,) float64
        Their padding weights in [0, 1].
    shift : float
        Seconds added after the speed change, ``|shift| <= SHIFT_MAX``.
    speed : float
        Playback factor in ``SPEED`` (2 halves the durations inside the cage).
    t0 : float, optional
        The time the speed change keeps fixed; default the earliest enclosed time.
    extra : (k,) float64, optional
        Seconds added to each enclosed frame's ``t'`` too (per-character jitter).

    Returns
    -------
    (k,) float64
        ``t + gamma * (t' - t)``, exactly ``t'`` where ``gamma == 1``.

    Raises
    ------
    RetimeError
        If the new times with the untouched ones would not increase strictly on some
        track; the first such track and frame are named.
    ValueError
        If an argument is out of range.
    """
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1:
        raise ValueError(f"times: expected shape (P,), got {times.shape}")
    n_frames = len(times)
    offsets, index = _csr(offsets, point_indices, n_frames)
    gamma = _weights(gamma, len(index))
    speed = _in_range(speed, "speed", *SPEED, "a factor")
    shift = _in_range(shift, "shift", -SHIFT_MAX, SHIFT_MAX, "seconds")
    if t0 is not None:
        t0 = _finite(t0, "t0")
    if len(index) == 0:
        return np.zeros(0)
    before = times[index]
    if t0 is None:
        t0 = before.min()
    target = t0 + (before - t0) / speed + shift
    if extra is not None:
        target = target + np.asarray(extra, dtype=np.float64)
    new = blended(before, target, gamma)

    after = times.copy()
    after[index] = new
    check_increasing(after, offsets)
    return new


def check_increasing(times: np.ndarray, offsets: np.ndarray) -> None:
    """Raise :class:`RetimeError` naming the first track whose ``times (P,)`` do not
    increase strictly (CSR by ``offsets (N + 1,)``)."""
    n_frames = len(times)
    rises = np.diff(times) > 0            # NaN counts as not rising
    ends = offsets[1:-1]
    rises[ends[(ends > 0) & (ends < n_frames)] - 1] = True   # between two tracks
    bad = np.flatnonzero(~rises)
    if len(bad):
        p = int(bad[0]) + 1
        c = int(np.searchsorted(offsets, p, side="right") - 1)
        frame = int(p - offsets[c])
        how = "stand still" if times[p] == times[p - 1] else "run backwards"
        now, then = _distinct(times[p], times[p - 1])
        raise RetimeError(f"track of character {c}: time would {how} at frame {frame} "
                          f"(t {now} s after {then} s)", c, frame)


def jitter(n: int, translate: float = 0.0, rotate: float = 0.0, time: float = 0.0,
           seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random per-character offsets, like the noise of Golaem's layout.

    Every amplitude is drawn uniformly in ``[-amplitude, amplitude]``, the translation
    per axis (a square, as Golaem's per-axis noise; not a disc).  All four numbers of
    character ``c`` come from the same place in the stream of
    ``numpy.random.default_rng(seed)`` whatever the amplitudes and ``n``, so changing an
    amplitude scales the same pattern and adding characters keeps the first ones'.

    Parameters
    ----------
    n : int
        Number of characters, >= 0.
    translate : float
        Metres, in ``JITTER_TRANSLATE``.
    rotate : float
        Degrees, in ``JITTER_ROTATE``.
    time : float
        Seconds, in ``JITTER_TIME``.
    seed : int
        >= 0; the same seed and ``n`` give the same result.

    Returns
    -------
    offsets : (n, 2) float64
        Metres.
    angles : (n,) float64
        Degrees, counter-clockwise.
    shifts : (n,) float64
        Seconds.
    """
    n = _count(n, "n")
    seed = _count(seed, "seed")
    translate = _in_range(translate, "translate", *JITTER_TRANSLATE, "metres")
    rotate = _in_range(rotate, "rotate", *JITTER_ROTATE, "degrees")
    time = _in_range(time, "time", *JITTER_TIME, "seconds")
    unit = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 4))
    return translate * unit[:, :2], rotate * unit[:, 2], time * unit[:, 3]


def per_character(points: np.ndarray, offsets: np.ndarray, point_indices: np.ndarray,
                  translate: np.ndarray, rotate: np.ndarray) -> np.ndarray:
    """The enclosed points of each character moved rigidly by its own offset and angle.

    Each character's enclosed points turn about their own centroid (not the whole
    path's, so a character half in the cage turns in place) and are then offset.

    Parameters
    ----------
    points : (P, 2) float64
        All path points, CSR by ``offsets``.
    offsets : (N + 1,) int64
    point_indices : (k,) int64
        The enclosed points, ascending.
    translate : (N, 2) float64
        Offset of each character (the ``offsets`` of :func:`jitter`).
    rotate : (N,) float64
        Degrees, counter-clockwise (the ``angles`` of :func:`jitter`).

    Returns
    -------
    (k, 2) float64
        The moved enclosed points; characters with none enclosed are ignored.
    """
    points = _xy(points, "points")
    offsets, index = _csr(offsets, point_indices, len(points))
    n = len(offsets) - 1
    translate = np.asarray(translate, dtype=np.float64)
    rotate = np.asarray(rotate, dtype=np.float64)
    if translate.shape != (n, 2) or rotate.shape != (n,):
        raise ValueError(f"translate and rotate: expected ({n}, 2) and ({n},) for the {n} "
                         f"characters, got {translate.shape} and {rotate.shape}")
    if not (np.isfinite(translate).all() and np.isfinite(rotate).all()):
        raise ValueError("translate and rotate: must be finite")
    if len(index) == 0:
        return np.zeros((0, 2))
    enclosed = points[index]
    # Ascending indices put each character's enclosed points in one block.
    char = np.searchsorted(offsets, index, side="right") - 1
    starts = np.flatnonzero(np.r_[True, np.diff(char) != 0])
    counts = np.diff(np.r_[starts, len(index)])
    centroid = np.add.reduceat(enclosed, starts, axis=0) / counts[:, None]
    block = np.repeat(np.arange(len(starts)), counts)
    # p + (R - I)(p - c) + t, as in similarity: a character with no jitter stays exact.
    turn = (_rotation(rotate) - np.eye(2))[char]
    return enclosed + (np.einsum("kij,kj->ki", turn, enclosed - centroid[block])
                       + translate[char])


def _rotation(degrees: np.ndarray) -> np.ndarray:
    """Counter-clockwise rotation matrices ``(n, 2, 2)`` of ``degrees (n,)``."""
    radians = np.deg2rad(degrees)
    c, s = np.cos(radians), np.sin(radians)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _distinct(a: float, b: float) -> tuple[str, str]:
    """``a`` and ``b`` with 6 significant digits, or as many more as tell them apart
    (a ramp that runs backwards often does so by well under a millisecond)."""
    for digits in range(6, 18):
        x, y = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if x != y:
            break
    return x, y


def _xy(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (n, 2), got {a.shape}")
    return a


def _vector(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ValueError(f"{name}: expected two finite numbers (x, y), got {a.tolist()!r}")
    return a


def _finite(value, name: str) -> float:
    if not (isinstance(value, numbers.Real) and np.isfinite(value)):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    return float(value)


def _in_range(value, name: str, lo: float, hi: float, what: str) -> float:
    # A NaN fails both comparisons, so the range check also refuses it.
    if not (isinstance(value, numbers.Real) and lo <= value <= hi):
        raise ValueError(f"{name}: must be {what} in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _count(value, name: str) -> int:
    # bool is an Integral too, but n=True or seed=False is a slip, not a count.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name}: must be an integer >= 0, got {value!r}")
    return int(value)


def _csr(offsets, point_indices, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """``offsets (N + 1,)`` and ``point_indices (k,)`` as int64, checked against the
    ``n_points`` rows they index."""
    offsets = np.asarray(offsets, dtype=np.int64)
    index = np.asarray(point_indices, dtype=np.int64)
    if (offsets.ndim != 1 or len(offsets) == 0 or offsets[0] != 0 or offsets[-1] != n_points
            or (np.diff(offsets) < 0).any()):
        raise ValueError(f"offsets: expected CSR offsets from 0 to {n_points}")
    if index.ndim != 1 or len(index) and (
            index[0] < 0 or index[-1] >= n_points or (np.diff(index) <= 0).any()):
        raise ValueError(f"point_indices: must be ascending indices below {n_points}")
    return offsets, index


def _weights(gamma, k: int) -> np.ndarray:
    gamma = np.asarray(gamma, dtype=np.float64)
    if gamma.shape != (k,) or not ((gamma >= 0) & (gamma <= 1)).all():
        raise ValueError(f"gamma: expected ({k},) padding weights in [0, 1], got shape "
                         f"{gamma.shape}")
    return gamma
