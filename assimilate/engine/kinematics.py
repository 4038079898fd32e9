"""Forward kinematics and time derivatives of a motion, vectorised over states (and batches).

Derivatives are finite differences at the working rate, consistent with how the transition costs
see a motion: half-step velocities ``v[t+1/2] = (x[t+1] - x[t]) / dt`` (angular: the rotation
vector of ``R[t+1] R[t]^T`` over dt, world frame); state velocities are the mean of the two
neighbouring half steps (second-order one-sided at the ends); accelerations the difference of half
steps over dt. At the first and last state the neighbouring state's acceleration is used, so clip
ends show no spikes. Noise is removed
before this, when the states are made (:mod:`motion`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import Body
from .motion import Motion
from .rotations import matrix_to_quat, quat_conjugate, quat_multiply, quat_to_matrix, quat_to_rotvec


@dataclass(frozen=True)
class Kinematics:
    """Positions, rotations and their derivatives; shapes ``(..., T, B, ...)``, world frame, SI.

    Attributes:
        rotation: ``(..., T, B, 3, 3)`` segment frames. quaternion: the same as ``(..., T, B, 4)``.
        position: ``(..., T, B, 3)`` joint origins (m).
        com_position, com_velocity, com_acceleration: ``(..., T, B, 3)`` m, m/s, m/s^2.
        angular_velocity, angular_acceleration: ``(..., T, B, 3)`` rad/s, rad/s^2.
        root_velocity, root_acceleration: ``(..., T, 3)`` of the root joint.
        joint_step: ``(..., T-1, B, 3)`` rad, rotation of each segment relative to its parent over
            each transition, as a world-frame rotation vector (root: relative to world).
        position_step: ``(..., T-1, B, 3)`` m, displacement of each joint origin over each transition.
    """

    dt: float
    rotation: np.ndarray
    quaternion: np.ndarray
    position: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    root_velocity: np.ndarray
    root_acceleration: np.ndarray
    joint_step: np.ndarray
    position_step: np.ndarray


def forward_kinematics(body: Body, motion: Motion) -> tuple:
    """World quaternions ``(..., T, B, 4)``, matrices ``(..., T, B, 3, 3)`` and joint origins ``(..., T, B, 3)``.

    One numpy step per tree depth: every segment at the same depth is placed at once.
    """
    rest = matrix_to_quat(body.rest_rotation)
    local = quat_multiply(rest, motion.rotation)  # (..., T, B, 4): segment frame in parent frame
    quat = np.empty_like(local)
    position = np.empty(local.shape[:-1] + (3,))
    quat[..., 0, :] = local[..., 0, :]
    position[..., 0, :] = motion.root_position
    for level in range(1, int(body.depth.max()) + 1):
        segments = np.flatnonzero(body.depth == level)
        parents = body.parents[segments]
        quat[..., segments, :] = quat_multiply(quat[..., parents, :], local[..., segments, :])
        parent_rotation = quat_to_matrix(quat[..., parents, :])
        position[..., segments, :] = position[..., parents, :] + np.einsum(
            "...ij,...j->...i", parent_rotation, body.joint_offset[segments])
    return quat, quat_to_matrix(quat), position


def kinematics(body: Body, motion: Motion) -> Kinematics:
    """Forward kinematics plus finite-difference derivatives (see the module docstring)."""
    if motion.state_count < 3:
        raise ValueError("a motion needs at least 3 states for accelerations")
    dt = motion.dt
    quat, rotation, position = forward_kinematics(body, motion)
    com = position + np.einsum("...ij,...j->...i", rotation, body.com)
    com_velocity, com_acceleration = _linear_derivatives(com, dt, axis=-3)
    root_velocity, root_acceleration = _linear_derivatives(position[..., 0, :], dt, axis=-2)
    half_omega = quat_to_rotvec(quat_multiply(quat[..., 1:, :, :], quat_conjugate(quat[..., :-1, :, :]))) / dt
    angular_velocity, angular_acceleration = _from_half_steps(half_omega, dt, axis=-3)
    parent_quat = quat[..., np.maximum(body.parents, 0), :]
    relative = quat_multiply(quat_conjugate(parent_quat), quat)
    relative[..., 0, :] = quat[..., 0, :]
    # step of the relative rotation, in the child's frame at t, mapped to world
    local_step = quat_to_rotvec(quat_multiply(quat_conjugate(relative[..., :-1, :, :]), relative[..., 1:, :, :]))
    joint_step = np.einsum("...ij,...j->...i", rotation[..., :-1, :, :, :], local_step)
    position_step = np.diff(position, axis=-3)
    return Kinematics(dt, rotation, quat, position, com, com_velocity, com_acceleration, angular_velocity,
                      angular_acceleration, root_velocity, root_acceleration, joint_step, position_step)


def _linear_derivatives(x: np.ndarray, dt: float, axis: int) -> tuple:
    return _from_half_steps(np.diff(x, axis=axis) / dt, dt, axis)


def _from_half_steps(half: np.ndarray, dt: float, axis: int) -> tuple:
    """State velocity and acceleration from half-step velocities ``(..., T-1, ...)`` along ``axis``."""
    half = np.moveaxis(half, axis, 0)
    velocity = np.empty((half.shape[0] + 1,) + half.shape[1:])
    velocity[1:-1] = 0.5 * (half[1:] + half[:-1])
    velocity[0], velocity[-1] = 1.5 * half[0] - 0.5 * half[1], 1.5 * half[-1] - 0.5 * half[-2]
    acceleration = np.empty_like(velocity)
    acceleration[1:-1] = np.diff(half, axis=0) / dt
    acceleration[0], acceleration[-1] = acceleration[1], acceleration[-2]
    return np.moveaxis(velocity, 0, axis), np.moveaxis(acceleration, 0, axis)
