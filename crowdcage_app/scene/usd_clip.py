"""Rebuild a clip from a skeleton animation baked into a USD stage.

An export bakes path, heading, time warp and foot IK into the joints, so the clip the
stage was made from cannot be recovered.  The clip built here gives the stage's joint
transforms back through :func:`~crowdcage_app.motion.follow.evaluate` at the stage's
time samples (see :mod:`.usd_import` for the rules).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import quaternions as q
from .model import Clip
from .paths import tangents

#: The most float64 channel values of all rebuilt clips together (400 MB).
MAX_CLIP_VALUES = 50_000_000
#: A clip's key frames per stage sample, at most (the grid is finer where a character
#: walks slower than its mean speed).
MAX_OVERSAMPLE = 64
#: Largest absolute BVH value a clip may hold (as :data:`.bvh.BVH_VALUE_LIMIT`).
CLIP_VALUE_LIMIT = 1e6
#: Euler orders tried for a joint, and how close to gimbal lock its middle angle may come.
_ORDERS = ("ZXY", "XYZ", "YZX")
_GIMBAL_DEGREES = 89.94
_GAIT_VERSION = 1   # the layout of meta["gait"] that motion.gait reads


@dataclass
class Skeleton:
    """A skeleton animation in the BVH frame (Y up, metres), joints depth first.

    Attributes
    ----------
    names : list of str, length J
    parents : (J,) int64
    rest : (J, 3) float64
        Rest translations.
    rotations : (T, J, 4) float64
        Local quaternions ``(x, y, z, w)``; the root's is its world rotation.
    translations : (T, J, 3) float64
        Local translations; the root's is its world position.
    """

    names: list[str]
    parents: np.ndarray
    rest: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray



def _usable_tangents(points: np.ndarray) -> np.ndarray:
    """Path tangents ``(T, 2)``; a zero one takes the nearest earlier (else later) one.

    The same rule as the pose evaluation's, so the heading taken out here is the one it
    puts back.
    """
    t = tangents(points, np.array([0, len(points)]))
    ok = t.any(axis=1)
    index = np.arange(len(points))
    before = np.maximum.accumulate(np.where(ok, index, -1))
    after = np.minimum.accumulate(np.where(ok, index, len(points))[::-1])[::-1]
    source = np.where(before >= 0, before, np.where(after < len(points), after, index))
    return t[source]


def _heading_turn(points: np.ndarray) -> np.ndarray:
    """Quaternions ``(T, 4)`` about +Y onto each point's path tangent (from +Z), the turn
    the pose evaluation gives the root there."""
    tangent = _usable_tangents(points)
    half = 0.5 * np.arctan2(tangent[:, 0], -tangent[:, 1])   # scene (x, y) is BVH (X, -Z)
    zero = np.zeros_like(half)
    return np.stack([zero, np.sin(half), zero, np.cos(half)], axis=1)


def _grid_step(tau: np.ndarray) -> float:
    """Clip seconds between key frames: at most half the shortest step between samples
    that move, at least the mean step over :data:`MAX_OVERSAMPLE`."""
    steps = np.diff(tau)
    moving = steps[steps > 0]
    mean = float(tau[-1] - tau[0]) / len(moving)
    return max(float(moving.min()) / 2.0, mean / MAX_OVERSAMPLE)


def clip_size(points: np.ndarray, times: np.ndarray, step_scale: float = 1.0
              ) -> tuple[float, int] | None:
    """Key frame spacing and count of the clip rebuilt for a root joint's ground track,
    or None if none can be (it does not move, or takes no time).

    Parameters
    ----------
    points : (T, 2) float64
    times : (T,) float64
    step_scale : float
        Multiplies the grid step (a coarser grid when the clips would not fit in
        :data:`MAX_CLIP_VALUES`).
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    duration = float(times[-1] - times[0])
    if arc[-1] <= 0 or duration <= 0:
        return None
    tau = arc / (arc[-1] / duration)
    step = _grid_step(tau) * step_scale
    return step, int(np.floor(tau[-1] / step)) + 3


def _keys(values: np.ndarray, tau: np.ndarray, step: float, count: int, rotations: bool
          ) -> tuple[np.ndarray, np.ndarray, int]:
    """Key frames that interpolate to every sample.

    A sample at grid position ``x = tau / step`` (fraction ``w`` past key ``i``) gets
    keys ``i`` and ``i + 1`` on its local velocity, ``value -+ (w, 1 - w) * step *
    velocity`` (for quaternions ``q * exp(...)`` with the body angular velocity), so
    that interpolating them at ``w`` gives the sample back exactly.  A sample whose
    key ``i`` is the previous sample's key ``i + 1`` (it walks slowly there) keeps that
    key and gets key ``i + 1`` on the line (geodesic) from it through the sample, still
    exact; one in the same interval as the previous sample is left to the previous
    sample's keys, which follow its velocity (approximate).

    Parameters
    ----------
    values : (T, J, 3) or (T, J, 4) float64
        Translations, or quaternions when ``rotations``.
    tau : (T,) float64
        Clip seconds of the samples, non-decreasing.

    Returns
    -------
    keys : (count, J, 3 or 4) float64
    known : (count,) bool
        Keys set by a sample (the others are interpolated by the caller).
    approximate : int
        Samples the keys do not give back exactly.
    """
    x = tau / step
    first = np.floor(x).astype(np.int64)
    w = (x - first)[:, None, None]
    velocity = _spin(values, tau) if rotations else _differences(values, tau)
    keys = np.zeros((count,) + values.shape[1:])
    if rotations:
        keys[..., 3] = 1.0
    known = np.zeros(count, dtype=bool)
    shared = np.zeros(len(x), dtype=bool)
    shared[1:] = first[1:] <= first[:-1] + 1
    alone = ~shared
    a = first[alone]
    keys[a] = _along(values[alone], velocity[alone], -w[alone] * step, rotations)
    keys[a + 1] = _along(values[alone], velocity[alone], (1.0 - w[alone]) * step, rotations)
    known[a] = known[a + 1] = True
    approximate = 0
    for k in np.flatnonzero(shared).tolist():
        i = int(first[k])
        if known[i + 1]:          # the same interval as the previous sample
            approximate += int(np.abs(values[k] - values[k - 1]).max() > 1e-12)
            continue
        fallback = _along(values[k], velocity[k], (1.0 - w[k]) * step, rotations)
        keys[i + 1], exact = _through(keys[i], values[k], float(w[k, 0, 0]), fallback, rotations)
        known[i + 1] = True
        approximate += int(not exact)
    return keys, known, approximate


def _along(values: np.ndarray, velocity: np.ndarray, offset: np.ndarray, rotations: bool
           ) -> np.ndarray:
    """``values`` moved ``offset`` clip seconds along ``velocity`` (linear or rotation)."""
    if rotations:
        return q.multiply(values, q.exp(offset * velocity))
    return values + offset * velocity


def _through(key: np.ndarray, value: np.ndarray, w: float, fallback: np.ndarray,
             rotations: bool) -> tuple[np.ndarray, bool]:
    """The next key ``(J, 3 or 4)`` such that ``key`` and it interpolate to ``value`` at
    ``w``, where that is safe, else ``fallback`` (the key on the sample's velocity);
    and whether every joint's is exact.

    Safe means not much farther from ``value`` than ``fallback`` is (a run of slow
    samples would otherwise extrapolate further and further) and, for quaternions,
    less than 0.9 pi from ``key``, so that slerp's shorter arc is this one.
    """
    if w < 1e-3:
        return fallback, False
    if rotations:
        turn = q.log(q.multiply(q.inverse(key), value)) / w
        through = q.multiply(key, q.exp(turn))
        far = np.linalg.norm(q.log(q.multiply(q.inverse(value), through)), axis=-1)
        usual = np.linalg.norm(q.log(q.multiply(q.inverse(value), fallback)), axis=-1)
        ok = (np.linalg.norm(turn, axis=-1) < 0.9 * np.pi) & (far <= 4.0 * usual + 1e-3)
    else:
        through = key + (value - key) / w
        far = np.linalg.norm(through - value, axis=-1)
        ok = far <= 4.0 * np.linalg.norm(fallback - value, axis=-1) + 1e-3
    return np.where(ok[:, None], through, fallback), bool(ok.all())


def _differences(values: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Velocities ``d values / d tau`` by central differences where ``tau`` advances."""
    dt = np.diff(tau).reshape((-1,) + (1,) * (values.ndim - 1))
    forward = np.where(dt > 0, np.diff(values, axis=0) / np.where(dt > 0, dt, 1.0), 0.0)
    out = np.zeros_like(values)
    out[:-1] += forward
    out[1:] += forward
    out[1:-1] *= 0.5
    return out


def _spin(rotations: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Body angular velocities ``(T, J, 3)`` (radians per clip second) of quaternions
    ``(T, J, 4)``, central differences where ``tau`` advances."""
    spin = np.zeros(rotations.shape[:-1] + (3,))
    if len(rotations) > 1:
        dt = np.diff(tau)[:, None, None]
        rel = q.log(q.multiply(q.inverse(rotations[:-1]), rotations[1:]))
        forward = np.where(dt > 0, rel / np.where(dt > 0, dt, 1.0), 0.0)
        spin[:-1] += forward
        spin[1:] += forward
        spin[1:-1] *= 0.5
    return spin


def _fill(keys: np.ndarray, known: np.ndarray, rotations: bool) -> np.ndarray:
    """Keys between set ones interpolated (slerp for quaternions, else linear)."""
    index = np.arange(len(keys))
    left = np.maximum.accumulate(np.where(known, index, 0))
    right = np.minimum.accumulate(np.where(known, index, len(keys) - 1)[::-1])[::-1]
    right = np.where(known[right], right, left)
    gap = ~known
    span = np.maximum(right - left, 1)
    w = ((index - left) / span)[gap]
    if rotations:
        keys[gap] = q.slerp(keys[left[gap]], keys[right[gap]], w[:, None])
    else:
        keys[gap] = keys[left[gap]] + w.reshape((-1,) + (1,) * (keys.ndim - 1)) * (
            keys[right[gap]] - keys[left[gap]])
    return keys


def _euler(rotations: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Degrees ``(F, J, 3)`` of quaternions ``(F, J, 4)`` and each joint's order.

    A joint takes the first order of :data:`_ORDERS` whose middle angle stays off
    +-90 degrees (gimbal lock, where the decomposition loses precision) on all its
    frames: within 0.06 degrees of it the round trip could lose more than 1e-13 rad.
    """
    f, j = rotations.shape[:2]
    angles = np.zeros((f, j, 3))
    orders: list[str | None] = [None] * j
    for order in _ORDERS:
        todo = [k for k in range(j) if orders[k] is None]
        if not todo:
            break
        with warnings.catch_warnings():
            # Gimbal lock is what this loop detects and avoids; scipy's warning is noise.
            warnings.simplefilter("ignore", UserWarning)
            euler = Rotation.from_quat(rotations[:, todo].reshape(-1, 4)).as_euler(
                order, degrees=True).reshape(f, len(todo), 3)
        fine = (np.abs(euler[:, :, 1]) < _GIMBAL_DEGREES).all(axis=0)
        for m, k in enumerate(todo):
            if fine[m] or order == _ORDERS[-1]:
                orders[k] = order
                angles[:, k] = euler[:, m]
    return angles, orders


def baked_clip(skel: Skeleton, points: np.ndarray, times: np.ndarray, name: str, step: float,
               count: int, source: str) -> tuple[Clip, int]:
    """The clip that replays ``track``'s skeleton along its path (module docstring).

    Parameters
    ----------
    skel : Skeleton
    points : (T, 2) float64
        The root joint's ground track.
    times : (T,) float64
    name : str
        The clip's name.
    step : float
        Clip seconds between key frames.
    count : int
        Key frames before the closing one (``(floor(tau_max / step) + 3``).
    source : str
        ``file:prim`` for the clip's metadata.

    Returns
    -------
    clip : Clip
    approximate : int
        Samples the clip does not give back exactly (see :func:`_keys`).
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    speed = arc[-1] / float(times[-1] - times[0])
    tau = arc / speed
    # Take out the heading evaluate() puts back, so the clip walks along +Z.
    turn = _heading_turn(points)
    rotations = skel.rotations.copy()
    rotations[:, 0] = q.multiply(q.inverse(turn), rotations[:, 0])
    keys, known, approximate = _keys(rotations, tau, step, count, rotations=True)
    keys = _fill(keys, known, rotations=True)
    moving = moving_joints(skel)
    values = skel.translations[:, moving].copy()
    values[:, 0, [0, 2]] = 0.0            # the root sits on the path: no sideways offset
    shifts, known, missed = _keys(values, tau, step, count, rotations=False)
    shifts = _fill(shifts, known, rotations=False)
    # Close the loop on a copy of key 0 one clip length on (evaluate never gets there).
    keys = np.concatenate([keys, keys[:1]])
    shifts = np.concatenate([shifts, shifts[:1]])
    shifts[:, 0, 2] = step * speed * np.arange(count + 1)   # the straight line of travel
    slot = np.cumsum(moving) - 1   # joint -> its column block in shifts
    angles, orders = _euler(keys)
    columns, channels = [], []
    for j, order in enumerate(orders):
        position = [a + "position" for a in "XYZ"] if moving[j] else []
        if moving[j]:
            columns.append(shifts[:, slot[j]])
        columns.append(angles[:, j])
        channels.append(position + [a + "rotation" for a in order])
    offsets = skel.rest.copy()
    meta = {"format": "bvh", "joints": list(skel.names), "parents": skel.parents.tolist(),
            "channels": channels, "end_parents": [], "frame_time": float(step), "units": "m",
            "unit_scale": 1.0, "source": source,
            "baked": {"speed": float(speed), "approximate_samples": max(approximate, missed),
                      "note": "skeleton animation read from a USD stage, played by distance "
                      "walked; no foot contacts (no foot IK)"},
            "gait": {"version": _GAIT_VERSION, "loop": [0, count], "travel_joint": 0,
                     "legs": _legs(skel).tolist(), "stride": float(count * step), "params": {}}}
    arrays = {"offsets": offsets, "end_offsets": np.zeros((0, 3)),
              "motion": np.concatenate(columns, axis=1),
              "contacts": np.zeros((count + 1, 2), dtype=bool)}
    return Clip(name=name, meta=meta, arrays=arrays), max(approximate, missed)


def moving_joints(skel: Skeleton) -> np.ndarray:
    """``(J,)`` bool: the root, and joints whose translation leaves its rest value."""
    tolerance = 1e-6 * (1.0 + np.abs(skel.rest))
    moving = (np.abs(skel.translations - skel.rest) > tolerance).any(axis=(0, 2))
    moving[0] = True
    return moving


def _legs(skel: Skeleton) -> np.ndarray:
    """``(2, 4)`` hip, knee, ankle, toe of the two lowest leaves in the first pose.

    Only for the record: with no foot contacts the pose evaluation never runs the IK.
    """
    world = np.zeros((len(skel.names), 3))
    frames = [np.eye(3)] * len(skel.names)
    r = Rotation.from_quat(skel.rotations[0]).as_matrix()
    for j, p in enumerate(skel.parents.tolist()):
        frames[j] = r[j] if p < 0 else frames[p] @ r[j]
        offset = skel.translations[0, j]
        world[j] = offset if p < 0 else world[p] + frames[p] @ offset
    leaves = np.setdiff1d(np.arange(len(skel.names)), skel.parents)
    lowest = sorted(leaves[np.argsort(world[leaves, 1])[:2]].tolist())
    if len(lowest) < 2:
        lowest = lowest * 2
    legs = []
    for toe in lowest:
        chain = [toe]
        while len(chain) < 4:
            chain.append(max(int(skel.parents[chain[-1]]), 0))
        legs.append(chain[::-1])
    return np.array(legs, dtype=np.int64)
