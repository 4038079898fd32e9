"""Batched rotation helpers: quaternions (w, x, y, z), 3x3 matrices, Euler angles, rotation vectors.

Every function takes arrays with any leading batch shape ``(...)`` and works on the last axis
(``(..., 4)`` quaternions, ``(..., 3)`` vectors) or the last two axes (``(..., 3, 3)`` matrices).
Quaternions are unit, scalar first, and act on column vectors: ``v' = R(q) @ v``.
"""
from __future__ import annotations

import numpy as np


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)``; a zero quaternion becomes the identity."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(norm > 1e-12, q / np.where(norm > 1e-12, norm, 1.0), 0.0)
    out[..., 0] = np.where(norm[..., 0] > 1e-12, out[..., 0], 1.0)
    return out


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of ``(..., 4)`` quaternions (rotation b first, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack((
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ), axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions ``(..., 4)``."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray, inverse: bool = False) -> np.ndarray:
    """Vectors ``v (..., 3)`` rotated by unit quaternions ``q (..., 4)`` (or by their inverse)."""
    w, u = q[..., :1], q[..., 1:]
    if inverse:
        u = -u
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)``."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack((
        np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), axis=-1),
        np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), axis=-1),
        np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), axis=-1),
    ), axis=-2)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` with w >= 0 from rotation matrices ``(..., 3, 3)``.

    Shepperd's method: the largest of the four squared components picks the branch, so the
    result is accurate for every rotation.
    """
    m = np.asarray(m, dtype=float)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack((trace, m00, m11, m22), axis=-1)
    branch = np.argmax(candidates, axis=-1)
    # branch 0: w largest
    s = np.sqrt(np.maximum(1.0 + trace, 1e-300)) * 2.0
    q0 = np.stack((0.25 * s, (m[..., 2, 1] - m[..., 1, 2]) / s,
                   (m[..., 0, 2] - m[..., 2, 0]) / s, (m[..., 1, 0] - m[..., 0, 1]) / s), axis=-1)
    s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2.0
    q1 = np.stack(((m[..., 2, 1] - m[..., 1, 2]) / s, 0.25 * s,
                   (m[..., 0, 1] + m[..., 1, 0]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s), axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2.0
    q2 = np.stack(((m[..., 0, 2] - m[..., 2, 0]) / s, (m[..., 0, 1] + m[..., 1, 0]) / s,
                   0.25 * s, (m[..., 1, 2] + m[..., 2, 1]) / s), axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2.0
    q3 = np.stack(((m[..., 1, 0] - m[..., 0, 1]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s,
                   (m[..., 1, 2] + m[..., 2, 1]) / s, 0.25 * s), axis=-1)
    q = np.select([(branch == i)[..., None] for i in range(4)], [q0, q1, q2, q3])
    q = quat_normalize(q)
    return q * np.where(q[..., :1] < 0.0, -1.0, 1.0)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of unit quaternions ``(..., 4)``, shortest arc."""
    q = quat_normalize(q)
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    sin_half = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(sin_half, q[..., 0])
    scale = np.where(sin_half > 1e-12, angle / np.where(sin_half > 1e-12, sin_half, 1.0), 2.0)
    return q[..., 1:] * scale[..., None]


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` from rotation vectors ``(..., 3)`` (radians)."""
    v = np.asarray(v, dtype=float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate((np.cos(half), v * scale), axis=-1)


def quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotations ``(..., 4)`` taking directions ``a (..., 3)`` onto ``b (..., 3)`` (any
    length); for opposite directions, a half turn about an axis perpendicular to ``a``."""
    a = np.asarray(a, dtype=float) / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)
    b = np.asarray(b, dtype=float) / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-300)
    q = np.concatenate(((1.0 + np.sum(a * b, axis=-1))[..., None], np.cross(a, b)), axis=-1)
    helper = np.where(np.abs(a[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    half_turn = np.concatenate((np.zeros(a.shape[:-1] + (1,)), np.cross(a, helper)), axis=-1)
    return quat_normalize(np.where(q[..., :1] < 1e-9, half_turn, q))


def euler_to_quat(angles: np.ndarray, order: str) -> np.ndarray:
    """Quaternions ``(..., 4)`` from Euler angles ``(..., 3)`` in radians, Blender's convention.

    ``angles[..., i]`` is the rotation about axis X, Y, Z for i = 0, 1, 2 whatever the order;
    ``order`` (e.g. ``"XYZ"``, ``"ZYX"``) names the axes in the order they are applied, as in
    Blender's ``rotation_mode`` (``"XYZ"`` means X first, then Y, then Z: R = Rz @ Ry @ Rx).
    """
    angles = np.asarray(angles, dtype=float)
    q = None
    for axis_name in order:
        axis = "XYZ".index(axis_name)
        half = 0.5 * angles[..., axis]
        elementary = np.zeros(angles.shape[:-1] + (4,))
        elementary[..., 0] = np.cos(half)
        elementary[..., 1 + axis] = np.sin(half)
        q = elementary if q is None else quat_multiply(elementary, q)
    return q


def quat_make_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip quaternion signs along ``axis`` (time) so consecutive samples lie in one hemisphere.

    ``q`` has shape ``(..., 4)``; ``axis`` indexes one of the leading dimensions.
    """
    q = np.array(q, dtype=float, copy=True)
    q = np.moveaxis(q, axis, 0)
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumsum(dots < 0.0, axis=0) % 2
    sign = np.concatenate((np.ones((1,) + flips.shape[1:]), np.where(flips == 1, -1.0, 1.0)))
    q = q * sign[..., None]
    return np.moveaxis(q, 0, axis)


def quat_mean(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` the mean rotation of quaternions ``(T, ..., 4)`` over their first axis (a
    sequence): their normalised average, made sign-continuous along it first."""
    return quat_normalize(quat_make_continuous(q, axis=0).mean(axis=0))
