"""The estimate h of identification windows, from per-state world quantities: no inverse dynamics.

h (:mod:`costs`, Eq. 4-6) takes each segment on its own, gravity and inertia only: no contact and
nothing propagated between segments. So h of identify's windows, (I, I, S_k, S_k+1) for S* and
(S_k-1, S_k, G, G) for S**, follows from the world rotations, joint origins and COM positions of
the window's states and the body's masses and inertias, with the same finite differences as
:mod:`kinematics` (central at the window's two middle states). The sequence's world rotations,
joint origins and COMs are laid out once (:func:`sequence_planes`); every candidate k is then a few
vectorised products (its world inertia and half steps made only where h is evaluated in full).
The numbers equal ``transition_costs(inverse_dynamics(window)).h[:, 1]`` to 1e-9 (tested).

Used by stage 1 (:mod:`stages.identify`) on the placed source and by the motion library
(:mod:`library`) on every cached clip, so both choose S* and S** by the same code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import GRAVITY
from .kinematics import forward_kinematics
from .motion import Motion
from .planes import CHUNK_STATES, cross_planes, qmatrix_planes, qmul_planes, qrotvec_planes, rotate_planes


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
    planes = rotate_planes(np.moveaxis(matrix, (-2, -1), (0, 1)), np.ascontiguousarray(body.com.T))
    planes += np.moveaxis(position, -1, 0)
    return WorldStates(quat, position, np.moveaxis(planes, 0, -1))


def _world_inertia_planes(body, q: np.ndarray) -> np.ndarray:
    """``(6, ...)`` world inertia R I R^T (xx, yy, zz, xy, xz, yz) of quaternion planes ``(4, ..., B)``."""
    m = qmatrix_planes(q)  # (3, 3, ..., B)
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


@dataclass(frozen=True)
class WindowEnd:
    """I or G as identify's windows use it: one state's planes ``(k, 1, B)``: world rotation ``q``
    (4), joint origins ``p``, COM ``c``, ``lever`` = c - p (3 each) and world inertia ``iw`` (6)."""

    q: np.ndarray
    p: np.ndarray
    c: np.ndarray
    lever: np.ndarray
    iw: np.ndarray


def window_end(body, state: WorldStates) -> WindowEnd:
    """The :class:`WindowEnd` of one state (``state`` holds one)."""
    q = np.moveaxis(state.quaternion[0], -1, 0)[:, None]
    p, c = np.moveaxis(state.position[0], -1, 0)[:, None], np.moveaxis(state.com[0], -1, 0)[:, None]
    return WindowEnd(q, p, c, c - p, _world_inertia_planes(body, q))


def identify_estimates(planes: dict, body, dt: float, start: WindowEnd, goal: WindowEnd, k_start=None,
                       k_goal=None, forces_only: bool = False) -> tuple:
    """``(h_start, h_goal)``: h of the windows (I, I, S_k, S_k+1) for the states ``k_start`` and of
    (S_k-1, S_k, G, G) for ``k_goal`` (default: all of 1..T-2) of a sequence given by its
    :func:`sequence_planes`; I = ``start`` and G = ``goal`` (:func:`window_end`) in the sequence's
    frame. ``forces_only``: only the h_F part (a lower bound of h: h = h_N + h_F, both >= 0).

    :data:`planes.CHUNK_STATES` candidates at a time, so that the products stay in cache."""
    T = planes["q"].shape[1]
    k_start = np.arange(1, T - 1) if k_start is None else np.asarray(k_start)
    k_goal = np.arange(1, T - 1) if k_goal is None else np.asarray(k_goal)
    blocks = max(-(-len(k_start) // CHUNK_STATES), -(-len(k_goal) // CHUNK_STATES), 1)
    chunks = [slice(n * CHUNK_STATES, (n + 1) * CHUNK_STATES) for n in range(blocks)]
    return tuple(np.concatenate([_window_estimates(planes, body, dt, end, _as_range(k[chunk]), toward_goal, forces_only)
                                 for chunk in chunks])
                 for end, k, toward_goal in ((start, k_start, False), (goal, k_goal, True)))


def _as_range(k: np.ndarray):
    """States ``k`` as a slice where they are consecutive (the planes' views then, not copies)."""
    if len(k) > 1 and k[-1] - k[0] == len(k) - 1 and np.all(np.diff(k) == 1):
        return slice(int(k[0]), int(k[-1]) + 1)
    return k


def _shift(k, by: int):
    """States ``k`` (a slice or indices) moved on by ``by``."""
    return slice(k.start + by, k.stop + by) if isinstance(k, slice) else k + by


def _window_estimates(planes: dict, body, dt: float, end: WindowEnd, k, toward_goal: bool,
                      forces_only: bool) -> np.ndarray:
    """``(K,)`` h of identify's windows for the states ``k`` (indices or a slice): (I, I, S_k, S_k+1)
    with ``end`` = I, or with ``toward_goal`` (S_k-1, S_k, G, G) with ``end`` = G."""
    if (k.stop - k.start if isinstance(k, slice) else len(k)) == 0:
        return np.zeros(0)
    q, p, c, mass = (planes[n] for n in ("q", "p", "c", "mass"))
    sign = -1 if toward_goal else 1
    # h_F: f . dp = m (acc . dp - g . dp) at the end state and at S_k, dp from I to S_k or from S_k to G
    ck, pk = c[:, k], p[:, k]
    dp = end.p - pk if toward_goal else pk - end.p
    to_end, to_neighbour = ck - end.c, c[:, _shift(k, sign)] - ck  # dt^2 acc: at the end to_end, at S_k the difference
    at_end = _dot(to_end, dp)
    at_state = _dot(to_neighbour, dp) - at_end
    weight = -GRAVITY[2] * dp[2]
    h = mass ** 2 * (np.square(at_end / dt ** 2 + weight) + np.square(at_state / dt ** 2 + weight))
    if forces_only:
        return h.sum(-1) * (0.5 / dt ** 2)
    # h_N: N at S_k (between its half steps) and at the end state (still), on the joint steps
    f_end, f_state = _force_planes(mass, to_end / dt ** 2), _force_planes(mass, (to_neighbour - to_end) / dt ** 2)
    qk = q[:, k]
    step = qmul_planes(end.q, qk, conj_b=True) if toward_goal else qmul_planes(qk, end.q, conj_b=True)
    w1 = qrotvec_planes(step, 1.0 / dt)
    if toward_goal:  # the half step into S_k from S_k-1
        w_before, w_after = qrotvec_planes(qmul_planes(qk, q[:, _shift(k, -1)], conj_b=True), 1.0 / dt), w1
    else:  # the half step from S_k on to S_k+1
        w_before, w_after = w1, qrotvec_planes(qmul_planes(q[:, _shift(k, 1)], qk, conj_b=True), 1.0 / dt)
    iw = _world_inertia_planes(body, qk)
    parents = np.maximum(body.parents, 0)
    # over all B segments (contiguous planes; the root's entry is replaced), as kinematics does
    joint = qrotvec_planes(qmul_planes(step[..., parents], step, conj_a=True))
    joint[..., 0] = qrotvec_planes(step[..., 0])
    n_state = _sym_times(iw, (w_after - w_before) / dt)
    omega = 0.5 * (w_before + w_after)
    n_state += cross_planes(omega, _sym_times(iw, omega))
    n_state += cross_planes(ck - pk, f_state)
    omega_end = 0.5 * w1
    n_end = _sym_times(end.iw, sign * w1 / dt)
    n_end += cross_planes(omega_end, _sym_times(end.iw, omega_end))
    n_end += cross_planes(end.lever, f_end)
    h += np.square(_dot(n_state, joint)) + np.square(_dot(n_end, joint))
    return h.sum(-1) * (0.5 / dt ** 2)


def sequence_planes(body, states: WorldStates) -> dict:
    """The per-state quantities of a sequence :func:`identify_estimates` reads, in component-first
    layout ``(k, T, B)``: world rotations ``q``, joint origins ``p`` and COM ``c``; and the masses.
    (What else a window needs, world inertias, COM levers and half-step angular velocities, is made
    from these for the candidates evaluated in full only.)"""
    return {"q": np.ascontiguousarray(np.moveaxis(states.quaternion, -1, 0)),
            "p": np.ascontiguousarray(np.moveaxis(states.position, -1, 0)),
            "c": np.ascontiguousarray(np.moveaxis(states.com, -1, 0)), "mass": body.mass}
