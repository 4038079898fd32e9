"""Transition costs of candidate state sequences, many at once.

A transition's g and h need the accelerations at its two states, so a transition (a, b) is
evaluated inside a short *window* (before a, a, b, after b). The engine's inverse dynamics runs on
a whole batch of windows ``(N, W)`` in one call; :func:`window_costs` returns the costs of every
transition of every window.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import Body
from ..contact import ContactModel
from ..costs import TransitionCosts, transition_costs
from ..dynamics import Dynamics, inverse_dynamics
from ..motion import Motion


@dataclass(frozen=True)
class Evaluator:
    """Costs on one body over one floor: what the stages call for every candidate.

    Attributes:
        body: the character. contact: the floor and contact thresholds of the target motion.
    """

    body: Body
    contact: ContactModel

    def dynamics(self, motion: Motion, planted: np.ndarray | None = None) -> Dynamics:
        """Inverse dynamics of a sequence ``(T)`` or batch ``(N, T)`` on this body and floor (contacts
        detected, or the sole points ``planted (T, 2, 3)`` given)."""
        return inverse_dynamics(self.body, motion, self.contact, planted)

    def costs(self, windows: Motion) -> TransitionCosts:
        """Per-transition, per-segment costs ``(N, W-1, B)`` of a batch of windows ``(N, W)``."""
        return transition_costs(self.dynamics(_as_batch(windows)))

    def costs_and_jumps(self, windows: Motion) -> tuple:
        """:meth:`costs`, and the largest change of joint angular velocity at each state of each
        window ``(N, W)`` rad/s (:func:`velocity_jumps`), from one inverse dynamics."""
        dyn = self.dynamics(_as_batch(windows))
        return transition_costs(dyn), velocity_jumps(dyn)


def _as_batch(windows: Motion) -> Motion:
    """A single sequence ``(W)`` as a batch of one ``(1, W)``; a batch as it is."""
    if windows.root_position.ndim == 2:
        return Motion(windows.dt, windows.root_position[None], windows.rotation[None])
    return windows


def hold_ends(chain: Motion) -> Motion:
    """The sequence with its first and last states repeated: it starts and ends at rest."""
    index = np.concatenate(([0], np.arange(chain.state_count), [chain.state_count - 1]))
    return Motion(chain.dt, chain.root_position[..., index, :], chain.rotation[..., index, :, :])


def natural_threshold(source_g: np.ndarray, percentile: float = 95.0) -> float:
    """The largest transition cost still called natural: a percentile of the source's own g."""
    return float(np.percentile(source_g, percentile))


def natural_jump(source: Dynamics, percentile: float = 95.0) -> float:
    """rad/s, the largest change of joint angular velocity at a state still called natural: a
    percentile of the source's own (:func:`velocity_jumps`, its end states left out)."""
    return float(np.percentile(velocity_jumps(source)[1:-1], percentile))


def velocity_jumps(dyn: Dynamics) -> np.ndarray:
    """``(..., T)`` largest change of joint angular velocity (rad/s) at each state of a sequence or
    batch (0 at the ends)."""
    kin = dyn.kinematics
    omega = kin.joint_step / kin.dt  # (..., T-1, B, 3)
    jumps = np.zeros(omega.shape[:-3] + (omega.shape[-3] + 1,))
    jumps[..., 1:-1] = np.linalg.norm(np.diff(omega, axis=-3), axis=-1).max(axis=-1)
    return jumps
