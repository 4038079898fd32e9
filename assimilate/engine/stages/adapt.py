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
  than in M_T: a soft term in the objective, and no step may push one more than 1.5 mm deeper.
- Optimiser: Gauss-Newton steps within bounds (amplitudes 0.25-3, at most 0.3 per step). Each
  iteration linearises every term of the objective (each muscle's and segment's normalised load
  in every transition, each sole point's depth in every state) in the amplitudes from one batch
  of forward-nudged motions (one part each, 0.05), minimises the objective on that linear model
  (it is convex there: a few projected Newton steps, no motion evaluated), then evaluates the
  model's step at full, half and quarter length in one batch; the best is kept only if it lowers
  the objective. The model sees how the parts interact (a leg's amplitude changes the hip's
  load), which a per-part parabola does not, so few iterations are needed: at most 6, stopping
  when one gains less than 1 %. The objective is not smooth everywhere (a foot touching down or
  lifting off switches the ground reaction): when the combined step fails, each part's own best
  step on the model is tried instead, and a part whose own step fails is held from then on.
  The motions of a batch share what they can: a part's rotations at an amplitude and the root's
  height for the legs' amplitudes are computed once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import Body
from ..contact import sole_positions
from ..costs import transition_costs
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..parts import PART_NAMES
from ..rotations import quat_conjugate, quat_make_continuous, quat_multiply, quat_normalize, quat_to_rotvec, \
    rotvec_to_quat
from .transitions import Evaluator

SMOOTHING = 0.5        # of the normalised residual (a load over its mean): smooth near the optimum
FLOOR_WEIGHT = 1e3     # per m^2 of sole point below the floor (mean over states)
BOUNDS = (0.25, 3.0)
RAMP_SECONDS = 0.3     # amplitudes ease in after I and out before G
NUDGE = 0.05           # amplitude change of the forward differences that linearise the terms
LARGEST_STEP = 0.3     # largest change of one amplitude in one iteration
TOLERANCE = 1e-2       # stop when an iteration lowers the objective by less than this fraction
TRIAL_LENGTHS = (1.0, 0.5, 0.25)
SINK_TOLERANCE = 1.5e-3  # m: no step may push a sole point deeper below the floor than M_T has it, beyond this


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


def _sole_parts(body: Body, part_of: np.ndarray) -> np.ndarray:
    """``(16,)`` bool: the parts on the way from the root to a sole point (only they move the soles)."""
    on_path = np.zeros(body.segment_count, bool)
    for seg in np.unique(body.sole_segment):
        while seg >= 0:
            on_path[seg] = True
            seg = body.parents[seg]
    parts = np.zeros(len(PART_NAMES), bool)
    parts[part_of[on_path & (part_of >= 0)]] = True
    return parts


@dataclass(frozen=True)
class _Problem:
    """The adaptation objective in pieces (see :func:`adaptation_problem`).

    ``terms(amplitude (N, 16)) -> (N, R)``: every term before it is summed: the normalised load
    mismatch of each muscle and segment in each transition (the first ``smooth_count``, smoothed
    absolute values) and each sole point's depth below the floor beyond M_T's in each state (the
    rest, squared where positive). ``value(terms (N, R)) -> (N,)`` sums them into the objective.
    """

    candidates: object
    terms: object
    smooth_count: int
    norm: float        # the smoothed terms' sum is divided by this
    floor_scale: float  # the squared depths' sum is multiplied by this

    def value(self, terms: np.ndarray) -> np.ndarray:
        x, depth = terms[..., :self.smooth_count], terms[..., self.smooth_count:]
        smooth = np.sqrt(x ** 2 + SMOOTHING ** 2).sum(-1) - self.smooth_count * SMOOTHING
        return smooth / self.norm + self.floor_scale * np.sum(np.clip(depth, 0.0, None) ** 2, axis=-1)

    def objective(self, amplitude: np.ndarray) -> np.ndarray:
        return self.value(self.terms(amplitude))

    def sinking(self, terms: np.ndarray) -> np.ndarray:
        """``(N,)`` m, how much deeper than in M_T the deepest sole point goes (0 if none does)."""
        return np.maximum(terms[..., self.smooth_count:].max(axis=-1), 0.0)


def _problem(standard: Evaluator, character: Evaluator, motion: Motion) -> _Problem:
    body_std, body = standard.body, character.body
    T, dt = motion.state_count, motion.dt
    part_of = _part_index(body)
    mean = _mean_pose(motion.rotation)
    deviation = quat_to_rotvec(quat_multiply(quat_conjugate(mean), motion.rotation))  # (T, B, 3)
    weight = ramp(T, dt)
    root = motion.root_position
    std_dyn = standard.dynamics(motion)
    std = transition_costs(std_dyn)
    target_tau = std.g_tau / body_std.C_m   # (T-1, B)
    target_phi = std.g_phi / body_std.C_b
    # each muscle and segment measured against its own mean load in M_T, so small parts count too
    scale_tau = np.maximum(target_tau.mean(axis=0), 1e-9 * max(float(target_tau.mean()), 1e-30) + 1e-30)
    scale_phi = np.maximum(target_phi.mean(axis=0), 1e-9 * max(float(target_phi.mean()), 1e-30) + 1e-30)
    terms = (T - 1) * (len(scale_tau) - 1)
    floor = character.contact
    std_soles = std_dyn.soles
    std_depth = np.clip(floor.floor_height(std_soles[..., :2]) + floor.clearance - std_soles[..., 2], 0.0, None)

    planted = std_dyn.planted  # (T, 2, 3)
    times = np.arange(T)
    has_contact = planted.any(axis=(-1, -2))
    sole_parts = _sole_parts(body, part_of)
    lifts = {}  # the root's lift depends only on the amplitudes of the parts that move the soles
    part_segments = [np.flatnonzero(part_of == p) for p in range(len(PART_NAMES))]
    blocks = {}  # (part, amplitude) -> the part's segment rotations (T, n, 4): nudges change one part

    def rotations(amplitude: np.ndarray) -> np.ndarray:
        """:func:`_apply` per part, each (part, amplitude) computed once."""
        rotation = np.repeat(motion.rotation[None], len(amplitude), axis=0)
        for p, segments in enumerate(part_segments):
            if not segments.size:
                continue
            for row, value in enumerate(amplitude[:, p]):
                key = (p, float(value))
                if key not in blocks:
                    per_state = 1.0 + (value - 1.0) * weight  # (T,)
                    blocks[key] = quat_multiply(mean[segments], rotvec_to_quat(
                        deviation[:, segments] * per_state[:, None, None]))
                rotation[row][:, segments] = blocks[key]
        return rotation

    def candidates(amplitude: np.ndarray) -> Motion:
        """The motions ``(N, T)`` for N amplitude vectors ``(N, 16)``, ramped to 1 at I and G.

        The root keeps its ground path; its height follows the planted sole points back to where
        they are in M_T (interpolated through flight), so scaled legs still stand on the floor.
        """
        amplitude = np.asarray(amplitude, float)
        n = len(amplitude)
        rotation = rotations(amplitude)
        keys = [row[sole_parts].tobytes() for row in amplitude]
        new = [c for c, key in enumerate(keys) if key not in lifts]
        new = [c for i, c in enumerate(new) if keys[c] not in [keys[d] for d in new[:i]]]
        if new:
            moved = Motion(dt, np.broadcast_to(root, (len(new),) + root.shape), rotation[new])
            _, frames, position = forward_kinematics(body, moved)
            rise = (std_soles[..., 2] - sole_positions(body, position, frames)[..., 2])  # (n, T, 2, 3)
            lift = np.where(planted, rise, 0.0).sum((-1, -2)) / np.maximum(planted.sum((-1, -2)), 1)
            if has_contact.any() and not has_contact.all():
                lift = np.stack([np.interp(times, times[has_contact], row[has_contact]) for row in lift])
            for c, row in zip(new, lift * weight[None]):
                lifts[keys[c]] = row
        new_root = np.broadcast_to(root, (n,) + root.shape).copy()
        new_root[..., 2] += np.stack([lifts[key] for key in keys])
        return Motion(dt, new_root, rotation)

    def all_terms(amplitude: np.ndarray) -> np.ndarray:
        candidate = candidates(amplitude)
        dyn = character.dynamics(candidate)
        costs = transition_costs(dyn)
        n = len(candidate.root_position)
        # muscles and segments; the root's residual is no muscle
        r_tau = ((costs.g_tau / body.C_m - target_tau) / scale_tau)[..., 1:].reshape(n, -1)
        r_phi = ((costs.g_phi / body.C_b - target_phi) / scale_phi)[..., 1:].reshape(n, -1)
        soles = dyn.soles
        depth = (floor.floor_height(soles[..., :2]) + floor.clearance - soles[..., 2] - std_depth).reshape(n, -1)
        return np.concatenate((r_tau, r_phi, depth), axis=1)

    return _Problem(candidates, all_terms, 2 * terms, float(terms), FLOOR_WEIGHT / T)


def adaptation_problem(standard: Evaluator, character: Evaluator, motion: Motion) -> tuple:
    """``(objective, candidates)``: the batched objective of amplitudes ``(N, 16) -> (N,)`` (the
    paper's normalised mismatch summed over transitions, plus the floor term) and the motions
    ``(N, T)`` they give."""
    problem = _problem(standard, character, motion)
    return problem.objective, problem.candidates


def _model_step(problem: _Problem, terms: np.ndarray, jacobian: np.ndarray, low: np.ndarray,
                high: np.ndarray, iterations: int = 12) -> np.ndarray:
    """The step ``d`` within ``[low, high]`` minimising the objective of the linear model
    ``terms + jacobian @ d`` (convex: projected Newton steps with a backtracking search)."""
    k = problem.smooth_count
    d = np.zeros(jacobian.shape[1])
    model = lambda step: float(problem.value(terms + jacobian @ step))  # noqa: E731
    current = model(d)
    smooth_j, floor_j = jacobian[:k], jacobian[k:]
    for _ in range(iterations):
        y = terms + jacobian @ d
        x, depth = y[:k], y[k:]
        s = np.sqrt(x ** 2 + SMOOTHING ** 2)
        below = depth > 0
        gradient = smooth_j.T @ (x / s) / problem.norm + 2 * problem.floor_scale * floor_j[below].T @ depth[below]
        hessian = (smooth_j.T * (SMOOTHING ** 2 / s ** 3)) @ smooth_j / problem.norm \
            + 2 * problem.floor_scale * floor_j[below].T @ floor_j[below]
        free = ~(((d <= low + 1e-12) & (gradient > 0)) | ((d >= high - 1e-12) & (gradient < 0)))
        if not free.any():
            break
        step = np.zeros_like(d)
        h = hessian[np.ix_(free, free)]
        step[free] = -np.linalg.solve(h + 1e-9 * max(np.trace(h), 1e-30) * np.eye(len(h)), gradient[free])
        for length in (1.0, 0.5, 0.25, 0.125):
            trial = np.clip(d + length * step, low, high)
            value = model(trial)
            if value < current:
                break
        else:
            break
        gain = current - value
        d, current = trial, value
        if gain <= 1e-6 * max(current, 1e-30):
            break
    return d


def _model_steps_alone(problem: _Problem, terms: np.ndarray, jacobian: np.ndarray, low: np.ndarray,
                       high: np.ndarray, iterations: int = 8) -> np.ndarray:
    """``(K,)`` for each column of ``jacobian (R, K)`` on its own, the step within its bounds that
    minimises the linear model ``terms + column * step`` (1-D Newton steps, all columns at once)."""
    k = problem.smooth_count
    values = lambda steps: problem.value((terms[:, None] + jacobian * steps[None]).T)  # noqa: E731
    step = np.zeros(jacobian.shape[1])
    current = values(step)
    for _ in range(iterations):
        y = terms[:, None] + jacobian * step[None]
        x, depth = y[:k], y[k:]
        s = np.sqrt(x ** 2 + SMOOTHING ** 2)
        below = depth > 0
        slope = np.einsum("rk,rk->k", jacobian[:k], x / s) / problem.norm \
            + 2 * problem.floor_scale * np.einsum("rk,rk->k", jacobian[k:], np.where(below, depth, 0.0))
        curvature = np.einsum("rk,rk->k", jacobian[:k] ** 2, SMOOTHING ** 2 / s ** 3) / problem.norm \
            + 2 * problem.floor_scale * np.einsum("rk,rk->k", jacobian[k:] ** 2, below)
        newton = -slope / np.maximum(curvature, 1e-30)
        moved = np.zeros(len(step), bool)
        for length in (1.0, 0.5, 0.25):
            trial = np.where(moved, step, np.clip(step + length * newton, low, high))
            value = values(trial)
            better = ~moved & (value < current)
            step, current = np.where(better, trial, step), np.where(better, value, current)
            moved |= better
        if not moved.any():
            break
    return step


def adapt(standard: Evaluator, character: Evaluator, motion: Motion, *, iterations: int = 6,
          tolerance: float = TOLERANCE) -> Adaptation:
    """Adapt ``motion`` (made for ``standard.body``) to ``character.body``.

    Each iteration is a Gauss-Newton step (see the module docstring): one batch of motions, each
    free part's amplitude nudged up, linearises the objective's terms; the model's best step is
    evaluated at full, half and quarter length in a second batch, and the best is taken when it
    lowers the objective without pushing a sole point more than :data:`SINK_TOLERANCE` deeper
    below the floor than M_T has it (or than it already is). When none does, the model's best step of each free part alone is tried
    instead (one batch); the best is taken if it helps, and the parts whose own step does not help
    are held from then on (the objective is not smooth in them there: feet touch down or lift off).
    Stops after ``iterations``, when nothing helps, or when an iteration gains less than the
    fraction ``tolerance`` of the objective.
    """
    problem = _problem(standard, character, motion)
    T, dt, parts = motion.state_count, motion.dt, len(PART_NAMES)
    weight = ramp(T, dt)
    amplitude = np.ones(parts)
    free = np.ones(parts, bool)
    terms = first = last = None  # M_T's terms are evaluated with the first nudges, in one batch
    for _ in range(iterations):
        if not free.any():
            break
        index = np.flatnonzero(free)
        nudge = np.where(amplitude[index] + NUDGE <= BOUNDS[1], NUDGE, -NUDGE)
        probes = np.repeat(amplitude[None], len(index), axis=0)
        probes[np.arange(len(index)), index] += nudge
        if terms is None:
            nudged = problem.terms(np.vstack((amplitude[None], probes)))
            terms, nudged = nudged[0], nudged[1:]
            first = last = float(problem.value(terms))
        else:
            nudged = problem.terms(probes)
        jacobian = ((nudged - terms[None]) / nudge[:, None]).T  # (R, free parts)
        low = np.maximum(BOUNDS[0] - amplitude[index], -LARGEST_STEP)
        high = np.minimum(BOUNDS[1] - amplitude[index], LARGEST_STEP)
        step = np.zeros(parts)
        step[index] = _model_step(problem, terms, jacobian, low, high)
        if not np.any(step):
            break
        trial = np.clip(amplitude[None] + np.array(TRIAL_LENGTHS)[:, None] * step[None], *BOUNDS)
        allowed = max(float(problem.sinking(terms)), SINK_TOLERANCE)

        def admissible(trial_terms):  # the objective, or inf where a sole point sinks deeper
            return np.where(problem.sinking(trial_terms) <= allowed, problem.value(trial_terms), np.inf)

        trial_terms = problem.terms(trial)
        values = admissible(trial_terms)
        if values.min() >= last:  # the parts interact through a kink: each part's own step instead
            alone = np.zeros((len(index), parts))
            alone[np.arange(len(index)), index] = _model_steps_alone(problem, terms, jacobian, low, high)
            trial = np.clip(amplitude[None] + alone, *BOUNDS)
            trial_terms = problem.terms(trial)
            values = admissible(trial_terms)
            free[index[values >= last]] = False
        best = int(np.argmin(values))
        if values[best] >= last:
            break
        gain = last - float(values[best])
        amplitude, last, terms = trial[best], float(values[best]), trial_terms[best]
        if gain < tolerance * abs(last):
            break
    if terms is None:
        first = last = float(problem.objective(amplitude[None])[0])
    adapted = problem.candidates(amplitude[None])
    per_state = 1.0 + (amplitude[None, :] - 1.0) * weight[:, None]
    return Adaptation(Motion(dt, adapted.root_position[0], adapted.rotation[0]), per_state, first, last)
