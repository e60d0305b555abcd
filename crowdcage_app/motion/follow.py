"""Full-body poses of characters that follow their (edited) paths and time tracks.

A pose is a pure function of the scene: nothing is cached, so a pose asked for after
an edit lands reflects the edit.  For character ``c`` with clip ``clip_index[c]`` at
reference time ``t``:

1. **Where on the path.**  ``t`` is located on the character's time track (linear
   between frames, clamped to its first and last frame); this gives the position
   ``p`` on the path, the path tangent and the arc length ``s`` walked so far.
2. **Clip time (time warp).**  ``clip time = clip_phase[c] + s / v``, with ``v`` the
   clip's travel speed: the clip advances by the distance walked, so a character
   walking faster plays the clip faster, and one whose time track is stretched
   (an edit that slows it down) plays it slower by the same factor.  The clip loops
   over the frames :mod:`.gait` chose.
3. **Skeleton.**  Every joint's local rotation is slerped and its translation lerped
   between the two loop frames around the clip time.
4. **Placement.**  The scene's ground plane ``(x, y)`` is the BVH's ``(X, -Z)`` with
   ``Y`` up.  The root is turned about ``Y`` by the angle from the clip's own travel
   direction to the path tangent and moved so the clip's line of travel passes
   through ``p``: the travel joint (hips) lands on the path, plus the clip's own sway.
5. **Feet (``ik=True``).**  While a foot is planted in the clip, its ankle is held
   where the naive pose (steps 1-4) puts it at the middle of that contact (or at the
   end of the track, for a contact the track cuts short), and the foot keeps the
   heading it had then; two-bone IK (:mod:`.ik`) bends hip and knee to
   reach it.  Around each contact the hold fades in and out over ``blend`` seconds of
   clip time (at most half the swing), with a raised-cosine weight.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from ..scene.model import Scene, SceneError
from ..scene.paths import tangents
from ..scene.quaternions import multiply, slerp
from .gait import LoopedClip
from .ik import leg_ik
from .kinematics import forward_kinematics, matrices

DEFAULT_BLEND = 0.15  # seconds of clip time to fade a foot hold in and out


class MotionError(SceneError):
    """Poses cannot be evaluated (no clip, mixed clips); the message says which character."""


@dataclass(eq=False)
class Poses:
    """Skeleton poses of characters at reference times, BVH frame (Y up), metres.

    Every array has the same leading shape ``S`` (``()`` for one pose, ``(Q,)``,
    ``(K, T)`` ...).

    Attributes
    ----------
    clip : int
        Index into ``scene.clips`` shared by all these poses.
    characters : S int64
    times : S float64
        Reference seconds.
    present : S bool
        ``times`` lies within the character's time track (else the pose is that of
        the nearer end of the track).
    clip_time : S float64
        Seconds into the clip (looped), the frame the pose comes from.
    contacts : S + (2,) bool
        Each leg planted in the clip at this clip time.
    rotations : S + (J, 4) float64
        Local joint quaternions ``(x, y, z, w)``; the root's includes the heading.
    translations : S + (J, 3) float64
        Local joint translations; the root's is its place in the scene.
    positions : S + (J, 3) float64
        World joint positions.
    """

    clip: int
    characters: np.ndarray
    times: np.ndarray
    present: np.ndarray
    clip_time: np.ndarray
    contacts: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    positions: np.ndarray

    def reshape(self, *shape: int) -> "Poses":
        """The same poses with leading shape ``shape``."""
        lead = self.characters.ndim
        return Poses(self.clip, **{f.name: getattr(self, f.name).reshape(
            shape + getattr(self, f.name).shape[lead:]) for f in fields(self) if f.name != "clip"})


# -- the characters' tracks ---------------------------------------------------------------
@dataclass(frozen=True)
class _Tracks:
    """Per path point of a scene: arc length so far and a usable tangent."""

    scene: Scene
    arc: np.ndarray       # (P,) metres from the character's first point
    tangent: np.ndarray   # (P, 2) path tangent, zero ones replaced by the nearest earlier/later

    @classmethod
    def of(cls, scene: Scene) -> "_Tracks":
        points, offsets = scene.points, scene.offsets
        owner = scene.point_character()
        step = np.zeros(len(points))
        step[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1)
        step[offsets[:-1]] = 0.0
        arc = np.cumsum(step)
        arc -= np.repeat(arc[offsets[:-1]], np.diff(offsets))
        tangent = tangents(points, offsets)
        # A character standing still keeps the heading it had (or will have).
        ok = tangent.any(axis=1)
        index = np.arange(len(points))
        before = np.maximum.accumulate(np.where(ok, index, -1))
        after = np.minimum.accumulate(np.where(ok, index, len(points))[::-1])[::-1]
        use_before = (before >= 0) & (owner[np.maximum(before, 0)] == owner)
        use_after = (after < len(points)) & (owner[np.minimum(after, len(points) - 1)] == owner)
        source = np.where(use_before, before, np.where(use_after, after, index))
        return cls(scene, arc, tangent[source])

    def locate(self, values: np.ndarray, characters: np.ndarray, query: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Segment and fraction of ``query`` in each character's non-decreasing ``values``.

        Parameters
        ----------
        values : (P,) float64
            Non-decreasing within each character (times, arc length).
        characters, query : (Q,)

        Returns
        -------
        k : (Q,) int64
            Point where the segment starts (clamped to the character's points).
        w : (Q,) float64
            Fraction along the segment ``k .. k + 1``, in ``[0, 1]``.
        """
        offsets = self.scene.offsets
        base = float(values.min())
        spread = float(values.max()) - base + 1.0
        # One binary search over (character, value) keys instead of one per character.
        keys = (values - base) + self.scene.point_character() * spread
        k = np.searchsorted(keys, (query - base) + characters * spread, side="right") - 1
        first, last = offsets[characters], offsets[characters + 1] - 1
        k = np.clip(k, first, np.maximum(last - 1, first))
        k1 = np.minimum(k + 1, last)
        span = values[k1] - values[k]
        w = np.clip((query - values[k]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        return k, np.where(span > 0, w, 0.0)


def _lerp(values: np.ndarray, k: np.ndarray, w: np.ndarray, last: np.ndarray) -> np.ndarray:
    k1 = np.minimum(k + 1, last)
    w = w.reshape(w.shape + (1,) * (values.ndim - 1))
    return values[k] + w * (values[k1] - values[k])


def _yaw(v: np.ndarray) -> np.ndarray:
    """Angle about +Y from +Z to the BVH ground vector ``v (..., 2)`` given as ``(X, Z)``."""
    return np.arctan2(v[..., 0], v[..., 1])


def _turn(angle: np.ndarray) -> np.ndarray:
    """Quaternions ``(Q, 4)`` of rotations about +Y by ``angle (Q,)`` radians."""
    half = 0.5 * np.asarray(angle)
    zero = np.zeros_like(half)
    return np.stack([zero, np.sin(half), zero, np.cos(half)], axis=-1)


def _rotate(turn: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v (Q, 3)`` turned by :func:`_turn` quaternions ``(Q, 4)``."""
    c, s = 1.0 - 2.0 * turn[:, 1] ** 2, 2.0 * turn[:, 1] * turn[:, 3]  # cos, sin of the angle
    return np.stack([c * v[:, 0] + s * v[:, 2], v[:, 1], c * v[:, 2] - s * v[:, 0]], axis=1)


# -- evaluation ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Placed:
    """Naive poses (steps 1-4) and what the foot IK needs of them."""

    present: np.ndarray
    clip_time: np.ndarray    # unwrapped: phase + arc / speed
    loop_time: np.ndarray    # seconds into the loop, [0, period)
    heading: np.ndarray      # radians the clip is turned by
    rotations: np.ndarray
    translations: np.ndarray
    world: np.ndarray
    positions: np.ndarray


def _place(tracks: _Tracks, loop: LoopedClip, characters: np.ndarray, times: np.ndarray) -> _Placed:
    scene = tracks.scene
    k, w = tracks.locate(scene.times, characters, times)
    last = scene.offsets[characters + 1] - 1
    present = (times >= scene.times[scene.offsets[characters]]) & (times <= scene.times[last])
    point = _lerp(scene.points, k, w, last)
    tangent = _lerp(tracks.tangent, k, w, last)
    clip_time = scene.clip_phase[characters] + _lerp(tracks.arc, k, w, last) / loop.speed
    loop_time = np.mod(clip_time - loop.start, loop.period)
    x = np.minimum(loop_time / loop.frame_time, loop.n_keys - 1e-9)
    key = np.floor(x).astype(np.int64)
    frac = x - key
    rotations = slerp(loop.rotations[key], loop.rotations[key + 1], frac[:, None])
    translations = _lerp(loop.translations, key, frac, np.full(len(key), loop.n_keys))
    # The clip's travel direction turns onto the path tangent; scene (x, y) is BVH (X, -Z).
    heading = _yaw(tangent * [1.0, -1.0]) - _yaw(loop.direction)
    turn = _turn(heading)
    rotations[:, 0] = multiply(turn, rotations[:, 0])
    ground = np.stack([point[:, 0], np.zeros(len(point)), -point[:, 1]], axis=1)
    translations[:, 0] = ground + _rotate(turn, translations[:, 0])
    world, positions = forward_kinematics(loop.parents, rotations, translations)
    return _Placed(present, clip_time, loop_time, heading, rotations, translations, world, positions)


def _clip_time_to_reference(tracks: _Tracks, loop: LoopedClip, characters: np.ndarray,
                            clip_time: np.ndarray) -> np.ndarray:
    """Reference times at which characters reach ``clip_time`` (clamped to their tracks)."""
    scene = tracks.scene
    arc = (clip_time - scene.clip_phase[characters]) * loop.speed
    k, w = tracks.locate(tracks.arc, characters, arc)
    return _lerp(scene.times, k, w, scene.offsets[characters + 1] - 1)


def _hold_weights(loop: LoopedClip, loop_time: np.ndarray, blend: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Foot hold of each leg at each loop time.

    Returns
    -------
    planted : (Q, 2) bool
        Inside a contact interval.
    weight : (Q, 2) float64
        1 inside, fading to 0 within ``min(blend, swing / 2)`` outside.
    to_middle : (Q, 2) float64
        Clip seconds from ``loop_time`` to the middle of the nearest contact interval.
    """
    period = loop.period
    key = np.rint(loop_time / loop.frame_time).astype(np.int64) % loop.n_keys
    start, length, swing = (a[:, key].T for a in (loop.contact_start, loop.contact_length, loop.swing))
    into = np.mod(loop_time[:, None] - start, period)
    planted = into <= length
    outside = np.where(planted, 0.0, np.minimum(into - length, period - into))
    width = np.minimum(blend, swing / 2)
    weight = np.where(planted, 1.0, np.where(outside < width, 0.5 * (1 + np.cos(
        np.pi * outside / np.where(width > 0, width, 1.0))), 0.0))
    active = np.isfinite(start)  # a leg never or always planted is left alone
    to_middle = np.mod(start + length / 2 - loop_time[:, None] + period / 2, period) - period / 2
    return planted & active, np.where(active, weight, 0.0), np.where(active, to_middle, 0.0)


def evaluate(scene: Scene, characters: np.ndarray, times: np.ndarray, ik: bool = True,
             blend: float = DEFAULT_BLEND) -> Poses:
    """Poses of characters (all on one clip) at reference times.

    Parameters
    ----------
    scene : Scene
    characters : (Q,) int64
        Character indices, broadcast against ``times``.
    times : (Q,) float64
        Reference seconds.
    ik : bool
        Plant the feet (step 5 of the module docstring); False gives naive root following.
    blend : float
        Clip seconds to fade a foot hold in and out.

    Returns
    -------
    Poses
        Leading shape ``(Q,)``.

    Raises
    ------
    MotionError
        A character has no clip, or the characters use different clips.
    """
    characters, times = np.broadcast_arrays(np.asarray(characters, dtype=np.int64).reshape(-1),
                                            np.asarray(times, dtype=np.float64).reshape(-1))
    clip = _shared_clip(scene, characters)
    loop = LoopedClip.build(scene.clips[clip])
    tracks = _Tracks.of(scene)
    placed = _place(tracks, loop, characters, times)
    planted, weight, to_middle = _hold_weights(loop, placed.loop_time, blend)
    rotations, positions = placed.rotations, placed.positions
    if ik and weight.any():
        rotations = rotations.copy()
        # The naive pose at the middle of each contact gives where the foot stays.
        middle = _clip_time_to_reference(tracks, loop, np.tile(characters, 2),
                                         np.tile(placed.clip_time, 2) + to_middle.T.reshape(-1))
        anchor = _place(tracks, loop, np.tile(characters, 2), middle)
        forward = _rotate(_turn(placed.heading), np.tile([loop.direction[0], 0.0, loop.direction[1]],
                                                          (len(times), 1)))
        for leg in range(2):
            hold = np.flatnonzero(weight[:, leg] > 0)
            if len(hold) == 0:
                continue
            hip, knee, ankle = loop.legs[leg, :3]
            w = weight[hold, leg]
            held = anchor.positions[leg * len(times) + hold, ankle]
            target = placed.positions[hold, ankle].copy()
            target[:, [0, 2]] += w[:, None] * (held[:, [0, 2]] - target[:, [0, 2]])
            # The foot keeps the heading it had at the middle of the contact.
            turn = np.angle(np.exp(1j * (anchor.heading[leg * len(times) + hold] - placed.heading[hold])))
            foot = matrices(_turn(w * turn)) @ placed.world[hold, ankle]
            rotations[hold[:, None], [hip, knee, ankle]] = leg_ik(
                placed.world[hold], placed.positions[hold], loop.parents, loop.legs[leg, :3],
                target, foot, forward[hold])
        _, positions = forward_kinematics(loop.parents, rotations, placed.translations)
    return Poses(clip=clip, characters=characters, times=times, present=placed.present,
                 clip_time=loop.start + placed.loop_time, contacts=planted, rotations=rotations,
                 translations=placed.translations, positions=positions)


def _shared_clip(scene: Scene, characters: np.ndarray) -> int:
    if len(characters) == 0:
        raise MotionError("no characters to pose")
    bad = characters[(characters < 0) | (characters >= scene.n_characters)]
    if len(bad):
        raise MotionError(f"no character {int(bad[0])}: the scene has {scene.n_characters}")
    clips = scene.clip_index[characters]
    if (clips < 0).any():
        c = int(characters[np.flatnonzero(clips < 0)[0]])
        raise MotionError(f"{scene.describe(c)} has no clip: attach one first "
                          f"(crowdcage import --clip, or motion.attach.attach_clip)")
    if (clips != clips[0]).any():
        raise MotionError("these characters use different clips: pose each clip's characters "
                          "separately (see poses())")
    return int(clips[0])


def pose_at(scene: Scene, character: int, t: float, ik: bool = True) -> Poses:
    """The pose of one character at reference time ``t`` (leading shape ``()``)."""
    return evaluate(scene, np.array([character]), np.array([t]), ik=ik).reshape()


def poses(scene: Scene, times: np.ndarray, characters: np.ndarray | None = None,
          ik: bool = True) -> dict[int, Poses]:
    """Poses of characters at the same reference times, grouped by clip.

    Parameters
    ----------
    times : (T,) float64
    characters : (K,) int64, optional
        Default: every character with a clip.

    Returns
    -------
    dict of int to Poses
        Clip index to the poses of its characters (ascending), leading shape ``(K_clip, T)``.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    if characters is None:
        characters = np.flatnonzero(scene.clip_index >= 0)
    characters = np.asarray(characters, dtype=np.int64)
    out = {}
    for clip in np.unique(scene.clip_index[characters]):
        group = np.sort(characters[scene.clip_index[characters] == clip])
        if clip < 0:
            _shared_clip(scene, group)  # raises, naming the first character without a clip
        out[int(clip)] = evaluate(scene, np.repeat(group, len(times)), np.tile(times, len(group)),
                                  ik=ik).reshape(len(group), len(times))
    return out


def foot_sliding(poses: Poses, joints: np.ndarray) -> float:
    """Mean horizontal speed (m/s) of feet while planted in the clip.

    Parameters
    ----------
    poses : Poses
        Leading shape ``(K, T)``: each character at increasing times.
    joints : (2,) int64
        The joint of each leg to measure (ankles: ``legs[:, 2]``, toes: ``legs[:, 3]``).

    Returns
    -------
    float
        Mean over every pair of consecutive times where the leg is planted at both
        and the character present at both, over characters and legs.
    """
    feet = poses.positions[:, :, joints][..., [0, 2]]               # (K, T, 2, 2)
    speed = np.linalg.norm(np.diff(feet, axis=1), axis=-1) / np.diff(poses.times, axis=1)[..., None]
    both = poses.contacts[:, 1:] & poses.contacts[:, :-1]
    both &= (poses.present[:, 1:] & poses.present[:, :-1])[..., None]
    return float(speed[both].mean()) if both.any() else 0.0
