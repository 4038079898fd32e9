"""The estimate h of identification windows, from per-state world quantities: no inverse dynamics.

h (:mod:`costs`, Eq. 4-6) takes each segment on its own, gravity and inertia only: no contact and
nothing propagated between segments. So h of identify's windows, (I, I, S_k, S_k+1) for S* and
(S_k-1, S_k, G, G) for S**, follows from the world rotations, joint origins and COM positions of
the window's states and the body's masses and inertias, with the same finite differences as
:mod:`kinematics` (central at the window's two middle states). Per-state quantities of the whole
sequence are computed once (:func:`sequence_planes`); every candidate k is then a few vectorised
products. The numbers equal ``transition_costs(inverse_dynamics(window)).h[:, 1]`` to 1e-9 (tested).

Used by stage 1 (:mod:`stages.identify`) on the placed source and by the motion library
(:mod:`library`) on every cached clip, so both choose S* and S** by the same code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import GRAVITY
from .kinematics import CHUNK_STATES, forward_kinematics
from .motion import Motion
from .rotations import _cross_planes, _qmatrix_planes, _qmul_planes, _qrotvec_planes, _rotate_planes


@dataclass(frozen=True)
class WorldStates:
    """World quantities of N states: ``quaternion (N, B, 4)``, ``position``/``com`` ``(N, B, 3)``."""

    quaternion: np.ndarray
    position: np.ndarray
    com: np.ndarray

    def take(self, index) -> "WorldStates":
        return WorldStates(self.quaternion[index], self.position[index], self.com[index])


def world_states(body, motion: Motion) -> WorldStates:
    """Forward kinematics of ``motion`` (T states) as :class:`WorldStates` ``(T, ...)``."""
    quat, matrix, position = forward_kinematics(body, motion)  # views of component planes
    planes = _rotate_planes(np.moveaxis(matrix, (-2, -1), (0, 1)), np.ascontiguousarray(body.com.T))
    planes += np.moveaxis(position, -1, 0)
    return WorldStates(quat, position, np.moveaxis(planes, 0, -1))


def _world_inertia_planes(body, q: np.ndarray) -> np.ndarray:
    """``(6, ...)`` world inertia R I R^T (xx, yy, zz, xy, xz, yz) of quaternion planes ``(4, ..., B)``."""
    m = _qmatrix_planes(q)  # (3, 3, ..., B)
    inertia = np.moveaxis(body.inertia, 0, -1)  # (3, 3, B): rows broadcast over the states
    mi = [[m[i, 0] * inertia[0, k] + m[i, 1] * inertia[1, k] + m[i, 2] * inertia[2, k] for k in range(3)]
          for i in range(3)]  # R I
    out = np.empty((6,) + m.shape[2:])
    for n, (i, k) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        out[n] = mi[i][0] * m[k, 0] + mi[i][1] * m[k, 1] + mi[i][2] * m[k, 2]
    return out


def _sym_times(iw: np.ndarray, v: np.ndarray) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = iw
    return np.stack((xx * v[0] + xy * v[1] + xz * v[2], xy * v[0] + yy * v[1] + yz * v[2],
                     xz * v[0] + yz * v[1] + zz * v[2]))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = a[0] * b[0]
    out += a[1] * b[1]
    out += a[2] * b[2]
    return out


def _force_planes(mass, acc) -> np.ndarray:
    force = mass * acc
    force[2] -= mass * GRAVITY[2]  # m (a - g)
    return force


def identify_estimates(planes: dict, body, dt: float, start: WorldStates, goal: WorldStates, k_start=None,
                       k_goal=None, forces_only: bool = False) -> tuple:
    """``(h_start, h_goal)``: h of the windows (I, I, S_k, S_k+1) for the states ``k_start`` and of
    (S_k-1, S_k, G, G) for ``k_goal`` (default: all of 1..T-2) of a sequence given by its
    :func:`sequence_planes`; I = ``start`` and G = ``goal`` (one state each) in the sequence's
    frame. ``forces_only``: only the h_F part (a lower bound of h: h = h_N + h_F, both >= 0).

    :data:`kinematics.CHUNK_STATES` candidates at a time, so that the products stay in cache."""
    T = planes["q"].shape[1]
    k_start = np.arange(1, T - 1) if k_start is None else np.asarray(k_start)
    k_goal = np.arange(1, T - 1) if k_goal is None else np.asarray(k_goal)

    def planes_of(state: WorldStates) -> tuple:  # (4 or 3, 1, B) planes and the world inertia (6, 1, B)
        sq = np.moveaxis(state.quaternion[0], -1, 0)[:, None]
        sp, sc = np.moveaxis(state.position[0], -1, 0)[:, None], np.moveaxis(state.com[0], -1, 0)[:, None]
        return sq, sp, sc, sc - sp, _world_inertia_planes(body, sq)

    ends = planes_of(start), planes_of(goal)
    blocks = max(-(-len(k_start) // CHUNK_STATES), -(-len(k_goal) // CHUNK_STATES), 1)
    parts = [_estimates(planes, body, dt, *ends, k_start[n * CHUNK_STATES:(n + 1) * CHUNK_STATES],
                        k_goal[n * CHUNK_STATES:(n + 1) * CHUNK_STATES], forces_only) for n in range(blocks)]
    return tuple(np.concatenate([part[side] for part in parts]) for side in (0, 1))


def _estimates(planes: dict, body, dt: float, start: tuple, goal: tuple, k_start: np.ndarray, k_goal: np.ndarray,
               forces_only: bool) -> tuple:
    """:func:`identify_estimates` for the candidates ``k_start``, ``k_goal``; ``start``, ``goal``: I's
    and G's planes (quaternion, joint origins, COM, COM lever, world inertia)."""
    q, p, c, lever, iw, forward, mass = (planes[k] for k in ("q", "p", "c", "lever", "iw", "forward", "mass"))
    parents = np.maximum(body.parents, 0)

    def finish(total):
        return total.sum(-1) * (0.5 / dt ** 2)

    iq, ip, ic, il, i_iw = start
    gq, gp, gc, gl, g_iw = goal
    # start windows (I, I, S_k, S_k+1)
    ck = c[:, k_start]
    acc_i, acc_s = (ck - ic) / dt ** 2, (c[:, k_start + 1] - 2.0 * ck + ic) / dt ** 2
    dp = p[:, k_start] - ip
    f_i, f_s = _force_planes(mass, acc_i), _force_planes(mass, acc_s)
    h_start = np.square(_dot(f_i, dp)) + np.square(_dot(f_s, dp))
    # goal windows (S_k-1, S_k, G, G)
    ck = c[:, k_goal]
    acc_s_goal, acc_g = (gc - 2.0 * ck + c[:, k_goal - 1]) / dt ** 2, (ck - gc) / dt ** 2
    dp_goal = gp - p[:, k_goal]
    f_s_goal, f_g = _force_planes(mass, acc_s_goal), _force_planes(mass, acc_g)
    h_goal = np.square(_dot(f_s_goal, dp_goal)) + np.square(_dot(f_g, dp_goal))
    if forces_only:
        return finish(h_start), finish(h_goal)

    def torques(step, w_before, w_after, other_iw, other_lever, other_omega, other_alpha, f_state, f_other, k):
        """The h_N part: N at S_k (between half steps w_before, w_after) and at I or G, on the joint steps."""
        # over all B segments (contiguous planes; the root's entry is replaced), as kinematics does
        joint = _qrotvec_planes(_qmul_planes(step[..., parents], step, conj_a=True))
        joint[..., 0] = _qrotvec_planes(step[..., 0])
        n_state = _sym_times(iw[:, k], (w_after - w_before) / dt)
        omega = 0.5 * (w_before + w_after)
        n_state += _cross_planes(omega, _sym_times(iw[:, k], omega))
        n_state += _cross_planes(lever[:, k], f_state)
        n_other = _sym_times(other_iw, other_alpha)
        n_other += _cross_planes(other_omega, _sym_times(other_iw, other_omega))
        n_other += _cross_planes(other_lever, f_other)
        return np.square(_dot(n_state, joint)) + np.square(_dot(n_other, joint))

    step = _qmul_planes(q[:, k_start], iq, conj_b=True)
    w1 = _qrotvec_planes(step, 1.0 / dt)
    h_start += torques(step, w1, forward[:, k_start], i_iw, il, 0.5 * w1, w1 / dt,
                       f_s, f_i, k_start)
    step = _qmul_planes(gq, q[:, k_goal], conj_b=True)
    w1 = _qrotvec_planes(step, 1.0 / dt)
    h_goal += torques(step, forward[:, k_goal - 1], w1, g_iw, gl, 0.5 * w1, -w1 / dt,
                      f_s_goal, f_g, k_goal)
    return finish(h_start), finish(h_goal)


def sequence_planes(body, states: WorldStates, dt: float) -> dict:
    """Query-independent per-state quantities of a sequence in component-first layout ``(k, T, B)``,
    for :func:`identify_estimates`: world rotations ``q``, joint origins ``p``, COM ``c``, ``lever`` =
    c - p, world inertia ``iw`` (6 components), the half-step angular velocities ``forward``
    ``(3, T-1, B)`` and the masses."""
    q = np.ascontiguousarray(np.moveaxis(states.quaternion, -1, 0))
    p = np.ascontiguousarray(np.moveaxis(states.position, -1, 0))
    c = np.ascontiguousarray(np.moveaxis(states.com, -1, 0))
    forward = _qrotvec_planes(_qmul_planes(q[:, 1:], q[:, :-1], conj_b=True), 1.0 / dt)  # (3, T-1, B)
    return {"q": q, "p": p, "c": c, "lever": c - p, "iw": _world_inertia_planes(body, q), "mass": body.mass,
            "forward": forward}
