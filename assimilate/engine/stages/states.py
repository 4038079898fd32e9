"""Working with states: picking, joining and interpolating them (placing them in the world is
:mod:`placement`'s).

A "state" here is a :class:`motion.Motion` slice of length 1 (``root_position (1, 3)``,
``rotation (1, B, 4)``); sequences are Motions of length T, candidate batches Motions with a
leading axis ``(N, T, ...)``.
"""
from __future__ import annotations

import numpy as np

from ..motion import Motion
from ..rotations import quat_conjugate, quat_make_continuous, quat_multiply, quat_normalize, quat_to_rotvec, \
    rotvec_to_quat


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
