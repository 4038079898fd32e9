"""Working with states: picking, joining and interpolating them, placing them in the world.

A "state" here is a :class:`motion.Motion` slice of length 1 (``root_position (1, 3)``,
``rotation (1, B, 4)``); sequences are Motions of length T, candidate batches Motions with a
leading axis ``(N, T, ...)``. Placement moves a motion on the ground plane and turns it about
the vertical axis (Z up): the only changes that keep its physics.
"""
from __future__ import annotations

import numpy as np

from ..body import Body
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..rotations import matrix_to_quat, quat_conjugate, quat_make_continuous, quat_multiply, quat_normalize, \
    quat_to_rotvec, rotvec_to_quat

UP = np.array([0.0, 0.0, 1.0])


def take(motion: Motion, index) -> Motion:
    """States ``index`` (int or array) of a sequence, as a sequence."""
    index = np.atleast_1d(np.asarray(index, dtype=int))
    return Motion(motion.dt, motion.root_position[..., index, :], motion.rotation[..., index, :, :])


def join(*parts: Motion) -> Motion:
    """Sequences one after the other (same dt), rotations kept sign-continuous."""
    root = np.concatenate([p.root_position for p in parts], axis=-2)
    rotation = quat_make_continuous(np.concatenate([p.rotation for p in parts], axis=-3), axis=-3)
    return Motion(parts[0].dt, root, rotation)


def batch(sequences) -> Motion:
    """Equal-length sequences stacked into a batch ``(N, T, ...)``."""
    sequences = list(sequences)
    return Motion(sequences[0].dt, np.stack([s.root_position for s in sequences]),
                  np.stack([s.rotation for s in sequences]))


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of quaternions ``(..., 4)`` by fractions ``t (...)`` (shortest arc)."""
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
    step = quat_to_rotvec(quat_multiply(quat_conjugate(a), b))
    return quat_normalize(quat_multiply(a, rotvec_to_quat(step * np.asarray(t)[..., None])))


def interpolate(a: Motion, b: Motion, root_fraction: np.ndarray, joint_fraction: np.ndarray) -> Motion:
    """States between single states ``a`` and ``b``.

    Args:
        root_fraction: ``(N,)`` how far the root moves from a to b.
        joint_fraction: ``(N, B)`` how far each segment's rotation moves from a to b.
    Returns:
        ``N`` single states as a batch ``(N, 1, ...)``.
    """
    root_fraction = np.asarray(root_fraction, float)
    joint_fraction = np.asarray(joint_fraction, float)
    root = a.root_position[0] + root_fraction[:, None] * (b.root_position[0] - a.root_position[0])
    rotation = slerp(a.rotation[0], b.rotation[0], joint_fraction)
    return Motion(a.dt, root[:, None, :], rotation[:, None, :, :])


def heading(body: Body, motion: Motion) -> np.ndarray:
    """Yaw (rad) of the direction each state faces, ``(..., T)``: forward = left-hip axis x up."""
    _, _, position = forward_kinematics(body, motion)
    left = position[..., body.segment_class.index("thigh_l"), :] - position[..., body.segment_class.index("thigh_r"), :]
    forward = np.cross(left, UP)
    return np.arctan2(forward[..., 1], forward[..., 0])


def _root_turned(body: Body, rotation: np.ndarray, yaw) -> np.ndarray:
    """``rotation (T, B, 4)`` with the root's world rotation turned about the vertical by ``yaw``
    (rad; a number or one per state, ``(T,)``)."""
    yaw = np.asarray(yaw, float)[..., None]
    rest = matrix_to_quat(body.rest_rotation[0])
    q_turn = np.concatenate((np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)), -1)
    # the root's world rotation is rest @ local: turning it in world is local' = rest^-1 turn rest local
    frame_turn = quat_multiply(quat_multiply(quat_conjugate(rest), q_turn), rest)
    out = rotation.copy()
    out[..., 0, :] = quat_multiply(frame_turn, rotation[..., 0, :])
    return out


def turn_and_move(body: Body, motion: Motion, yaw: float, pivot: np.ndarray, shift: np.ndarray) -> Motion:
    """Turn ``motion`` by ``yaw`` (rad) about the vertical through ``pivot`` (3,), then move it by ``shift`` (3,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    root = (motion.root_position - pivot) @ turn.T + pivot + shift
    return Motion(motion.dt, root, _root_turned(body, motion.rotation, yaw))


def bent_path(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """A ground path ``xy (T, 2)`` m bent by ``yaw (..., T)`` rad: each step into a state turned by
    that state's yaw, the first point kept. ``(..., T, 2)``."""
    bent = bent_ground_path(xy[:, 0] + 1j * xy[:, 1], yaw)
    return np.stack((bent.real, bent.imag), -1)


def bent_ground_path(z: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """:func:`bent_path` of a ground path as complex numbers ``z (T,)`` (x + iy, m): ``(..., T)``."""
    turn = np.empty(yaw[..., 1:].shape, complex)  # exp(i yaw), cos and sin being the cheaper
    turn.real, turn.imag = np.cos(yaw[..., 1:]), np.sin(yaw[..., 1:])
    turned = turn * np.diff(z)
    out = np.empty(turned.shape[:-1] + z.shape, complex)
    out[..., 0] = z[0]
    np.cumsum(turned, axis=-1, out=out[..., 1:])
    out[..., 1:] += z[0]
    return out


def bend(body: Body, motion: Motion, yaw: np.ndarray) -> Motion:
    """``motion`` bent about the vertical: each state turned by ``yaw (T,)`` rad about its own root,
    and the root's ground path bent to match (:func:`bent_path`; heights kept). With a constant yaw
    it is a turn about the first state's root."""
    root = motion.root_position.copy()
    root[:, :2] = bent_path(root[:, :2], yaw)
    return Motion(motion.dt, root, _root_turned(body, motion.rotation, yaw))


def facing_frame(yaw: float) -> tuple:
    """``(right, forward, up)`` unit vectors (3,) in world for a character facing ``yaw``."""
    forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return np.cross(forward, UP), forward, UP.copy()


def offset_in_world(yaw: float, offset) -> np.ndarray:
    """An offset ``(sideways to the right, forward, up)`` in metres, relative to a facing, in world (3,)."""
    right, forward, up = facing_frame(yaw)
    x, y, z = np.asarray(offset, float)
    return x * right + y * forward + z * up
