"""Recursive Newton-Euler inverse dynamics, vectorised over states (and batches of motions).

For every segment b (world frame, SI):

    F_b = m_b (a_com,b - g)                                       what b's own motion needs
    N_b = I_b alpha_b + omega_b x (I_b omega_b)                   about its centre of mass

The force and torque its parent exerts on b at b's joint origin p_b balance b's whole subtree:

    joint_force[b]  = sum_{d in subtree(b)} (F_d - Fc_d)
    joint_torque[b] = sum_d (N_d + c_d x F_d - r_d x Fc_d) - p_b x joint_force[b]

with Fc_d the ground force on d applied at r_d (:mod:`contact`). The subtree sums are one matrix
product with the (B, B) subtree matrix, so the inward pass has no Python loop at all. For the root
the "parent" is nothing: its joint force and torque are the residual wrench that no contact
explains.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import contact
from .body import GRAVITY, Body
from .kinematics import Kinematics, kinematics
from .motion import Motion


@dataclass(frozen=True)
class Dynamics:
    """Inverse-dynamics results; shapes ``(..., T, B, 3)`` unless said, world frame, SI.

    Attributes:
        kinematics: the motion's :class:`kinematics.Kinematics`.
        contact_model: floor and thresholds used.
        planted: ``(..., T, 2, 3)`` sole points on the ground (left, right; heel, ball, tip).
        contact_force: N, ground force on each segment, applied at ``contact_point`` (m).
        joint_force: N, on segment b by its parent at b's joint origin (root: the residual).
        joint_torque: N m, likewise, about b's joint origin.
        segment_force: N, ``m (a_com - g)``: b on its own (gravity and inertia only).
        segment_torque: N m, what b alone needs about its joint origin (gravity and inertia only).
    """

    kinematics: Kinematics
    contact_model: contact.ContactModel
    planted: np.ndarray
    contact_force: np.ndarray
    contact_point: np.ndarray
    joint_force: np.ndarray
    joint_torque: np.ndarray
    segment_force: np.ndarray
    segment_torque: np.ndarray

    @property
    def residual_force(self) -> np.ndarray:
        """``(..., T, 3)`` N, force at the root that no contact explains."""
        return self.joint_force[..., 0, :]

    @property
    def residual_torque(self) -> np.ndarray:
        """``(..., T, 3)`` N m, about the root joint."""
        return self.joint_torque[..., 0, :]


def subtree_sum(body: Body, values: np.ndarray) -> np.ndarray:
    """``(..., B, k)`` sums of ``values (..., B, k)`` over each segment's subtree."""
    return np.moveaxis(np.tensordot(body.subtree, values, axes=([1], [-2])), 0, -2)


def segment_wrenches(body: Body, kin: Kinematics) -> tuple:
    """``(F (..., T, B, 3), N about the COM (..., T, B, 3))`` from each segment's own motion."""
    force = body.mass[:, None] * (kin.com_acceleration - GRAVITY)
    rotation = kin.rotation
    omega = np.einsum("...ji,...j->...i", rotation, kin.angular_velocity)  # segment frame
    alpha = np.einsum("...ji,...j->...i", rotation, kin.angular_acceleration)
    inertia = body.inertia
    spin = np.einsum("bij,...bj->...bi", inertia, omega)
    local = np.einsum("bij,...bj->...bi", inertia, alpha) + np.cross(omega, spin)
    return force, np.einsum("...ij,...j->...i", rotation, local)


def inverse_dynamics(body: Body, motion: Motion | Kinematics, contact_model: contact.ContactModel | None = None
                     ) -> Dynamics:
    """Joint forces and torques, ground reaction and residual for a motion.

    Args:
        body: the body model.
        motion: states ``(..., T)`` or their precomputed kinematics.
        contact_model: floor and thresholds; ``None`` fits one to this motion (:func:`contact.calibrate`),
            which is right for a captured clip and wrong for a motion that never touches the ground.
    """
    kin = motion if isinstance(motion, Kinematics) else kinematics(body, motion)
    force, torque_com = segment_wrenches(body, kin)
    soles = contact.sole_positions(body, kin.position, kin.rotation)
    model = contact_model if contact_model is not None else contact.calibrate(body, soles, kin.dt)
    planted = contact.detect(model, soles, kin.dt)
    moment_origin = torque_com + np.cross(kin.com_position, force)
    side_force, side_point = contact.ground_reaction(model, planted, soles, force.sum(axis=-2),
                                                     moment_origin.sum(axis=-2))
    feet = body.sole_segment[:, 0]
    contact_force = np.zeros_like(force)
    contact_point = kin.position.copy()
    contact_force[..., feet, :] = side_force
    contact_point[..., feet, :] = side_point
    joint_force = subtree_sum(body, force - contact_force)
    moment = moment_origin - np.cross(contact_point, contact_force)
    joint_torque = subtree_sum(body, moment) - np.cross(kin.position, joint_force)
    segment_torque = torque_com + np.cross(kin.com_position - kin.position, force)
    return Dynamics(kin, model, planted, contact_force, contact_point, joint_force, joint_torque, force,
                    segment_torque)
