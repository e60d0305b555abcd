"""Joint transforms of BVH motion and forward kinematics, as arrays over frames.

Rotations are unit quaternions in scipy's ``(x, y, z, w)`` order (USD's memory order
too), translations are metres.  A joint's local transform maps its own frame into its
parent's: ``world_j = world_parent(j) * (R_j, t_j)``.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from ..scene.bvh import POSITION_CHANNELS, Bvh, rotation_order


def local_pose(bvh: Bvh, frames: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations and translations of every joint at some frames of ``bvh``.

    Parameters
    ----------
    bvh : Bvh
    frames : (F,) int64 or slice
        Rows of ``bvh.motion``.

    Returns
    -------
    rotations : (F, J, 4) float64
        Unit quaternions; identity for joints without rotation channels.
    translations : (F, J, 3) float64
        Metres: the offset, with each position channel replacing its coordinate.
    """
    motion = bvh.motion[frames]
    f, j = len(motion), bvh.n_joints
    translations = np.broadcast_to(bvh.offsets, (f, j, 3)).copy()
    rotations = np.zeros((f, j, 4))
    rotations[..., 3] = 1.0
    by_order: dict[str, list[int]] = {}
    for k, chans in enumerate(bvh.channels):
        cols = bvh.joint_columns(k)
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in chans:
                translations[:, k, axis] = motion[:, cols.start + chans.index(name)]
        order = rotation_order(chans)
        if order:
            by_order.setdefault(order, []).append(k)
    for order, joints in by_order.items():
        # One scipy call per rotation order: the (F, k, len(order)) angles of its joints.
        cols = [[bvh.joint_columns(k).start + bvh.channels[k].index(a + "rotation") for a in order]
                for k in joints]
        angles = motion[:, np.array(cols)].reshape(-1, len(order))
        rotations[:, joints] = Rotation.from_euler(order, angles, degrees=True).as_quat().reshape(
            f, len(joints), 4)
    return rotations, translations * bvh.unit_scale


def euler_degrees(rotations: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles of ``rotations (F, 4)`` in ``order`` (3 axes), ``(F, 3)`` degrees.

    Unwrapped along the frames, so a joint turning past 180 degrees gives a smooth
    channel rather than a jump of 360.
    """
    with warnings.catch_warnings():
        # Near gimbal lock scipy still returns a valid decomposition; the warning is noise.
        warnings.simplefilter("ignore", UserWarning)
        angles = Rotation.from_quat(rotations).as_euler(order, degrees=True)
    return np.unwrap(angles, period=360.0, axis=0)


def matrices(rotations: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)``."""
    lead = rotations.shape[:-1]
    return Rotation.from_quat(rotations.reshape(-1, 4)).as_matrix().reshape(*lead, 3, 3)


def forward_kinematics(parents: np.ndarray, rotations: np.ndarray, translations: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint.

    Parameters
    ----------
    parents : (J,) int64
        Parent of each joint, -1 for the root; parents precede children.
    rotations : (..., J, 4) float64
        Local quaternions.
    translations : (..., J, 3) float64
        Local translations.

    Returns
    -------
    world_rotations : (..., J, 3, 3) float64
    world_positions : (..., J, 3) float64
    """
    local = matrices(rotations)
    world = np.empty_like(local)
    positions = np.empty_like(translations)
    for j, p in enumerate(parents.tolist()):
        if p < 0:
            world[..., j, :, :] = local[..., j, :, :]
            positions[..., j, :] = translations[..., j, :]
        else:
            world[..., j, :, :] = world[..., p, :, :] @ local[..., j, :, :]
            positions[..., j, :] = positions[..., p, :] + np.einsum(
                "...ab,...b->...a", world[..., p, :, :], translations[..., j, :])
    return world, positions
