"""The paper's transition cost g (Eq. 1-3) and its cheap estimate h (Eq. 4-6).

For the transition from state t to t+1 (dt apart) and every segment b:

    g_tau[t, b] = ( tau_b . dtheta_b / dt )^2      tau_b: joint torque on b from its parent
    g_phi[t, b] = ( phi_b . dp_b / dt )^2          phi_b: joint force on b (the load the segment carries)
    h_N[t, b]   = ( N_b . dtheta_b / dt )^2        N_b: torque b alone needs (gravity + inertia)
    h_F[t, b]   = ( F_b . dp_b / dt )^2            F_b: force b alone needs, m (a - g)

where ``dtheta_b`` is the rotation of b relative to its parent over the transition (world-frame
rotation vector), ``dp_b`` the displacement of b's joint origin (the point where phi_b acts, so
``phi . dp / dt`` is the power the force delivers). The load is taken at both states of the
transition and the two squared powers are averaged (averaging the loads first would cancel the
push at one end of a fast transition against the brake at the other). Units: W^2. The root's "joint" is the residual wrench, so a motion
that is not physically possible pays for it in g. g = sum of g_tau + g_phi over segments; h alike.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import Dynamics
from .planes import chunks


@dataclass(frozen=True)
class TransitionCosts:
    """Per-transition, per-segment costs ``(..., T-1, B)`` in W^2."""

    g_tau: np.ndarray
    g_phi: np.ndarray
    h_N: np.ndarray
    h_F: np.ndarray

    @property
    def g(self) -> np.ndarray:
        """``(..., T-1)`` total transition cost."""
        return self.g_tau.sum(axis=-1) + self.g_phi.sum(axis=-1)

    @property
    def h(self) -> np.ndarray:
        """``(..., T-1)`` total estimated cost."""
        return self.h_N.sum(axis=-1) + self.h_F.sum(axis=-1)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.einsum("...k,...k->...", a, b)`` for 3-vectors, summed in einsum's order: (0 + 2) + 1.

    (numpy's einsum adds the products pairwise in two lanes, the third onto the first lane; the
    strided multiplies and adds here give the same sums in about half the time.)
    """
    out = a[..., 0] * b[..., 0]
    tmp = np.multiply(a[..., 2], b[..., 2])
    out += tmp
    out += np.multiply(a[..., 1], b[..., 1], out=tmp)
    return out


def _power_squared(load: np.ndarray, step: np.ndarray, dt: float) -> np.ndarray:
    """``((load[t] . step[t])^2 + (load[t+1] . step[t])^2) / (2 dt^2)`` for loads ``(..., T, B, 3)``
    and steps ``(..., T-1, B, 3)``: the squared power at both states of the transition, averaged."""
    load = load.reshape((-1,) + load.shape[-3:])
    flat_step = step.reshape((-1,) + step.shape[-3:])
    count, T = load.shape[:2]
    out = np.empty(flat_step.shape[:-1])
    for m0, m1, _, _, s0, s1 in chunks(count, T - 1, overlap=0):  # chunks of transitions stay in cache
        motions = slice(m0, m1)
        steps = flat_step[motions, s0:s1]
        first = _dot3(load[motions, s0:s1], steps)
        second = _dot3(load[motions, s0 + 1:s1 + 1], steps)
        np.multiply(first, first, out=out[motions, s0:s1])
        out[motions, s0:s1] += second * second
        out[motions, s0:s1] *= 0.5 / dt ** 2
    return out.reshape(step.shape[:-1])


def transition_costs(dyn: Dynamics) -> TransitionCosts:
    """g_tau, g_phi, h_N and h_F of every transition of a motion (batched like ``dyn``)."""
    kin = dyn.kinematics
    return TransitionCosts(
        _power_squared(dyn.joint_torque, kin.joint_step, kin.dt),
        _power_squared(dyn.joint_force, kin.position_step, kin.dt),
        _power_squared(dyn.segment_torque, kin.joint_step, kin.dt),
        _power_squared(dyn.segment_force, kin.position_step, kin.dt),
    )
