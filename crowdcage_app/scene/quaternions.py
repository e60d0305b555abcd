"""Quaternion arithmetic over arrays, ``(..., 4)`` as ``(x, y, z, w)`` (scipy's order).

Shared by the USD import (``scene/``) and the pose evaluation (``motion/``), which
scene/ must not import.
"""

from __future__ import annotations

import numpy as np


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion products ``a * b`` (apply ``b`` first), ``(..., 4)`` each."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, axis=-1, keepdims=True)], axis=-1)


def inverse(q: np.ndarray) -> np.ndarray:
    """Inverses of unit quaternions ``(..., 4)``."""
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def exp(v: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` of rotation vectors ``(..., 3)`` (radians)."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(a/2)/a, by its series where a is tiny
    scale = np.where(angle > 1e-8, np.sin(angle / 2) / np.where(angle > 0, angle, 1.0),
                     0.5 - angle ** 2 / 48)
    return np.concatenate([v * scale, np.cos(angle / 2)], axis=-1)


def log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of unit quaternions ``(..., 4)`` (shorter way round)."""
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:])
    return q[..., :3] * np.where(s > 1e-12, angle / np.where(s > 0, s, 1.0), 2.0)


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` to ``q1`` (``(..., 4)``) by ``w (...)``.

    Takes the shorter arc; scipy's ``Slerp`` gives the same rotations but works on one
    key sequence at a time, and this runs over every joint of every pose at once.
    """
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)
    angle = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin = np.sin(angle)
    near = sin < 1e-9  # (almost) the same rotation: linear interpolation is exact enough
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * angle) / safe)
    b = np.where(near, w, np.sin(w * angle) / safe)
    q = a[..., None] * q0 + b[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)
