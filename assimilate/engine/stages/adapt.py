"""Stage 4, adapt: the target motion for a character with other C_m, C_b (and masses, lengths).

The paper's objective: for each interior state S_i of M_T, the adapted S'_i should make the
character's normalised loads of the transition (S'_i-1, S'_i) match the standard character's:

    sum_m | g_tau_m(S_i-1, S_i) / C_m - g_tau'_m(S'_i-1, S'_i) / C'_m |
  + sum_b | g_phi_b(S_i-1, S_i) / C_b - g_phi'_b(S'_i-1, S'_i) / C'_b |

Choices (docs/MODEL.md):

- The objective is summed over all transitions and solved for the whole motion at once. The
  variables are, per part, an *amplitude*: how far that part's joints move away from the motion's
  mean pose (1 = as in M_T). A strong character can afford wider swings, a weak one narrower. The
  amplitudes ease in after I and out before G (0.3 s cosine ramps), so I and G stay exactly as
  they are, and so does the root's ground path (horizontal position and heading): the character
  still goes where M_T goes. The root's height follows the planted feet (scaled legs still stand on
  the floor). Solving for all states together (rather than state after state) keeps neighbouring states
  consistent: scaling one state alone would only make its accelerations jump.
- Each muscle's and segment's term is divided by its own mean load in M_T (the objective is
  dimensionless and a hand counts as much as a thigh), and the absolute values are smoothed
  (``sqrt(x^2 + d^2) - d``, d = 0.5). Sole points are kept from sinking deeper into the floor
  than in M_T.
- Optimiser: diagonal Newton steps within bounds (amplitudes 0.25-3): a parabola per part from
  one batch of nudged motions, then a batch of steps (all parts at three lengths, and each part
  alone); a step is kept only if it helps.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import Body
from ..contact import sole_positions
from ..costs import transition_costs
from ..kinematics import forward_kinematics, kinematics
from ..motion import Motion
from ..parts import PART_NAMES
from ..rotations import quat_conjugate, quat_make_continuous, quat_multiply, quat_normalize, quat_to_rotvec, \
    rotvec_to_quat
from .transitions import Evaluator

SMOOTHING = 0.5        # of the normalised residual (a load over its mean): smooth near the optimum
FLOOR_WEIGHT = 1e3     # per m^2 of sole point below the floor (mean over states)
BOUNDS = (0.25, 3.0)
RAMP_SECONDS = 0.3     # amplitudes ease in after I and out before G


@dataclass(frozen=True)
class Adaptation:
    """The adapted motion and the per-state, per-part amplitudes chosen."""

    motion: Motion
    amplitude: np.ndarray  # (T, 16) per part, 1 at I and G
    objective_before: float
    objective_after: float


def _part_index(body: Body) -> np.ndarray:
    """``(B,)`` index into PART_NAMES of each segment's host part (the root keeps -1: never scaled)."""
    index = np.array([PART_NAMES.index(h) for h in body.host_part])
    index[0] = -1
    return index


def _mean_pose(rotation: np.ndarray) -> np.ndarray:
    """``(B, 4)`` the mean rotation of each segment over a sequence ``(T, B, 4)`` (normalised average)."""
    continuous = quat_make_continuous(rotation, axis=0)
    return quat_normalize(continuous.mean(axis=0))


def _apply(mean: np.ndarray, deviation: np.ndarray, part_of: np.ndarray, amplitude: np.ndarray,
           rotation: np.ndarray) -> np.ndarray:
    """Rotations ``(N, B, 4)`` with each segment's deviation from ``mean`` scaled by its part's amplitude."""
    scale = np.where(part_of >= 0, amplitude[..., np.maximum(part_of, 0)], 1.0)  # (N, B)
    scaled = quat_multiply(mean, rotvec_to_quat(deviation * scale[..., None]))
    return np.where((part_of < 0)[:, None], rotation, scaled)


def ramp(T: int, dt: float, seconds: float = RAMP_SECONDS) -> np.ndarray:
    """``(T,)`` 0 at I and G, 1 in between, with smooth (cosine) ramps of ``seconds``."""
    t = np.arange(T) * dt
    edge = np.minimum(t, t[-1] - t) / max(seconds, 1e-9)
    return np.where(edge >= 1.0, 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(edge, 0.0, 1.0)))


def adaptation_problem(standard: Evaluator, character: Evaluator, motion: Motion) -> tuple:
    """``(objective, rotations)``: the batched objective of amplitudes ``(N, 16) -> (N,)`` and the
    rotations ``(N, T, B, 4)`` they give."""
    body_std, body = standard.body, character.body
    T, dt = motion.state_count, motion.dt
    parts = len(PART_NAMES)
    part_of = _part_index(body)
    mean = _mean_pose(motion.rotation)
    deviation = quat_to_rotvec(quat_multiply(quat_conjugate(mean), motion.rotation))  # (T, B, 3)
    weight = ramp(T, dt)
    root = motion.root_position
    std = standard.costs(motion)
    target_tau = std.g_tau[0] / body_std.C_m   # (T-1, B)
    target_phi = std.g_phi[0] / body_std.C_b
    # each muscle and segment measured against its own mean load in M_T, so small parts count too
    scale_tau = np.maximum(target_tau.mean(axis=0), 1e-9 * max(float(target_tau.mean()), 1e-30) + 1e-30)
    scale_phi = np.maximum(target_phi.mean(axis=0), 1e-9 * max(float(target_phi.mean()), 1e-30) + 1e-30)
    terms = (T - 1) * (len(scale_tau) - 1)
    floor = character.contact
    std_kin = kinematics(body_std, motion)
    std_soles = sole_positions(body_std, std_kin.position, std_kin.rotation)
    std_depth = np.clip(floor.floor_height(std_soles[..., :2]) + floor.clearance - std_soles[..., 2], 0.0, None)

    planted = standard.dynamics(motion).planted  # (T, 2, 3)
    times = np.arange(T)
    has_contact = planted.any(axis=(-1, -2))

    def candidates(amplitude: np.ndarray) -> Motion:
        """The motions ``(N, T)`` for N amplitude vectors ``(N, 16)``, ramped to 1 at I and G.

        The root keeps its ground path; its height follows the planted sole points back to where
        they are in M_T (interpolated through flight), so scaled legs still stand on the floor.
        """
        n = len(amplitude)
        per_state = 1.0 + (amplitude[:, None, :] - 1.0) * weight[None, :, None]  # (N, T, 16)
        rotation = _apply(mean, deviation[None], part_of, per_state, motion.rotation[None])
        moved = Motion(dt, np.broadcast_to(root, (n,) + root.shape), rotation)
        _, frames, position = forward_kinematics(body, moved)
        rise = (std_soles[..., 2] - sole_positions(body, position, frames)[..., 2])  # (N, T, 2, 3)
        lift = np.where(planted, rise, 0.0).sum((-1, -2)) / np.maximum(planted.sum((-1, -2)), 1)
        if has_contact.any() and not has_contact.all():
            lift = np.stack([np.interp(times, times[has_contact], row[has_contact]) for row in lift])
        lift = lift * weight[None]
        new_root = np.broadcast_to(root, (n,) + root.shape).copy()
        new_root[..., 2] += lift
        return Motion(dt, new_root, rotation)

    def objective(amplitude: np.ndarray) -> np.ndarray:
        """``(N,)`` the paper's normalised mismatch summed over transitions, plus the floor term."""
        candidate = candidates(amplitude)
        dyn = character.dynamics(candidate)
        costs = transition_costs(dyn)
        r_tau = (costs.g_tau / body.C_m - target_tau) / scale_tau
        r_phi = (costs.g_phi / body.C_b - target_phi) / scale_phi
        r_tau, r_phi = r_tau[..., 1:], r_phi[..., 1:]  # muscles and segments; the root's residual is no muscle
        mismatch = (np.sqrt(r_tau ** 2 + SMOOTHING ** 2).sum((-1, -2))
                    + np.sqrt(r_phi ** 2 + SMOOTHING ** 2).sum((-1, -2)) - 2 * terms * SMOOTHING) / terms
        kin = dyn.kinematics
        soles = sole_positions(body, kin.position, kin.rotation)
        depth = floor.floor_height(soles[..., :2]) + floor.clearance - soles[..., 2] - std_depth
        return mismatch + FLOOR_WEIGHT * np.sum(np.clip(depth, 0.0, None) ** 2, axis=(-1, -2, -3)) / T

    return objective, candidates


def adapt(standard: Evaluator, character: Evaluator, motion: Motion, *, iterations: int = 6) -> Adaptation:
    """Adapt ``motion`` (made for ``standard.body``) to ``character.body``.

    Each iteration is a diagonal Newton step: one batch evaluates the objective with every part's
    amplitude nudged down and up (a parabola per part), a second batch the combined step at full,
    half and quarter length and each part's step alone; the best is taken when it lowers the
    objective.
    """
    objective, candidates = adaptation_problem(standard, character, motion)
    T, dt, parts = motion.state_count, motion.dt, len(PART_NAMES)
    weight = ramp(T, dt)
    amplitude = np.ones(parts)
    nudge, largest = 0.05, 0.3
    first = last = float(objective(amplitude[None])[0])
    for _ in range(iterations):
        probes = np.vstack((amplitude - nudge * np.eye(parts), amplitude + nudge * np.eye(parts)))
        values = objective(np.clip(probes, *BOUNDS))
        down, up = values[:parts], values[parts:]
        slope = (up - down) / (2 * nudge)
        curvature = (up - 2 * last + down) / nudge ** 2
        newton = np.where(curvature > 0, -slope / np.maximum(curvature, 1e-12), -np.sign(slope) * largest)
        step = np.clip(newton, -largest, largest)
        combined = np.array([1.0, 0.5, 0.25])[:, None] * step[None]
        alone = np.diag(step)  # when the parts interact, one part's step on its own may still help
        trial = np.clip(amplitude[None] + np.vstack((combined, alone)), *BOUNDS)
        trial_values = objective(trial)
        best = int(np.argmin(trial_values))
        if trial_values[best] >= last:
            break
        amplitude, last = trial[best], float(trial_values[best])
    adapted = candidates(amplitude[None])
    per_state = 1.0 + (amplitude[None, :] - 1.0) * weight[:, None]
    return Adaptation(Motion(dt, adapted.root_position[0], adapted.rotation[0]), per_state, first, last)
