"""Stage 4, adapt: the target motion for a character with other C_m, C_b (and masses, lengths).

The paper's objective: for each interior state S_i of M_T, the adapted S'_i should make the
character's normalised loads of the transition (S'_i-1, S'_i) match the standard character's:

    sum_m | g_tau_m(S_i-1, S_i) / C_m - g_tau'_m(S'_i-1, S'_i) / C'_m |
  + sum_b | g_phi_b(S_i-1, S_i) / C_b - g_phi'_b(S'_i-1, S'_i) / C'_b |

Choices (docs/MODEL.md):

- The objective is summed over all transitions and solved for the whole motion at once. The
  variables are, per part, an *amplitude*: how far that part's joints move away from the motion's
  mean pose (1 = as in M_T); the pelvis's amplitude scales the root's rotation about its own
  smoothed path (Gaussian, 0.3 s), so the walk keeps its heading and only the sway is scaled. Two
  more variables scale the root's position about its smoothed path: the *bob* its height (how
  much the body rises and falls with each step), the *surge* its horizontal deviation (the
  speeding up and slowing down within each step, and the side-to-side shift). A strong character
  can afford wider swings, a weak one narrower ones and a steadier walk. All ease in after I and
  out before G (0.3 s cosine ramps), so I and G stay exactly as they are, and so does the root's
  route (its smoothed ground path): the character still goes where M_T goes, when M_T does.
  A limb part's left and right amplitudes are one variable when the character differs from the
  standard alike on both sides (:func:`variable_groups`): two like legs are used alike.
  A part stronger than the standard's never moves less than M_T has it move, a weaker one never
  more (:func:`variable_bounds`): the objective cannot trade one part against another.
- The feet follow the body: each leg is solved analytically (hip, knee, ankle) so that its ankle
  and foot go to M_T's while the foot is down there (soles planted exactly where M_T plants them,
  wherever the hip now is, as far as the leg reaches), and through each swing ease from the
  scaled leg's own path (halfway) back to the next foothold (a cosine over the whole swing): the
  knee bends about the plane of thigh and shank until hip and ankle are as far apart as needed
  (always the way the knee bends: a captured knee overextended by a degree that must bend bends
  forward, see :func:`.legs.flexion_to_take`), then the leg turns about the hip by the least rotation onto
  the point; the toes go with the foot. A leg's amplitudes therefore shape its swing; its stance
  follows the pelvis, the bob and the surge, except that a leg M_T keeps straight on its foothold
  holds the hip up: the root first rises or falls until that leg is as long as in M_T
  (:func:`.legs.hip_rise`), since a near-straight knee cannot reach further and bends several
  degrees for a hip a millimetre nearer. The feet keep M_T's contacts too: the ground
  reaction of every candidate is shared among the sole points M_T has planted (detecting them
  again would switch a contact on and off with every millimetre the IK leaves, and make the
  objective jump).
  Solving for all states together (rather than state after state) keeps neighbouring states
  consistent: scaling one state alone would only make its accelerations jump.
- The terms are made dimensionless by reference loads (:func:`load_references`): a muscle's
  against the peak (90th percentile over M_T's transitions) of its own part's muscle loads, since
  each part's muscles are sized for that part (a strong character's forearm can afford to swing
  wider as much as its thigh); a segment's against an even share, over the 16 parts, of the peak of
  the whole skeleton's load, since the segments form one load path that carries the body's weight
  and momentum to the ground (segments half as strong must lighten that path, which runs through
  the legs and hips; an arm carries only itself). The absolute values are smoothed
  (``sqrt(x^2 + d^2) - d``, d = 0.5), and a weak pull, 0.01 x sum (a - 1)^2, keeps a variable the
  loads do not care about (a foot's rotation in the air) where M_T has it. Sole points are kept
  from sinking deeper into the floor than in M_T: a soft term in the objective, and no step may
  push one more than 1.5 mm deeper. Nor may a step make a junction of M_T (where its pieces meet)
  pop: change a joint's angular velocity more abruptly than the source's own 95th percentile of
  that change, or than M_T does there. The loads hardly see it (a knee near straight that the
  scaled swing and the leg IK turn at once), an animator does.
- Optimiser: Gauss-Newton steps within bounds (amplitudes 0.25-3 or the part's one-sided bound, at
  most 0.3 per step). Each
  iteration linearises every term of the objective (each muscle's and segment's normalised load
  in every transition, each sole point's depth in every state) in the amplitudes from one batch
  of forward-nudged motions (one part each, 0.05), minimises the objective on that linear model
  (it is convex there: a few projected Newton steps, no motion evaluated), then evaluates the
  model's step at full, half and quarter length in one batch; the best is kept only if it lowers
  the objective. The model sees how the variables interact (a leg's amplitude changes the hip's
  load), which a per-part parabola does not, so few iterations are needed: at most 6, stopping
  when one gains less than 1 %. The objective is not smooth everywhere (a foot touching down or
  lifting off switches the ground reaction): when the combined step fails, each part's own best
  step on the model is tried instead, and a part whose own step fails is held from then on.
  The motions of a batch share what they can: a part's rotations at an amplitude are computed
  once.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy.ndimage import maximum_filter1d

from ..body import Body
from ..costs import transition_costs
from ..dynamics import Dynamics
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..parts import PART_NAMES
from ..report import Adaptation as AdaptationFigures
from ..rotations import matrix_to_quat, quat_conjugate, quat_make_continuous, quat_mean, quat_multiply, \
    quat_normalize, quat_to_rotvec, rotvec_to_quat
from .legs import ankle_aims, hip_rise, ik_flexion, legs_of, solve_legs, straightness
from .transitions import Evaluator, velocity_jumps

SMOOTHING = 0.5        # of the normalised residual (a load over its reference): smooth near the optimum
PEAK_PERCENTILE = 90   # a load's reference: this percentile over M_T's transitions (a peak that spikes do not decide)
IDLE_SHARE = 1e-7      # of the body's peak muscle load: the least reference of a part's muscles (see load_references)
PULL = 0.01            # weight of sum (a - 1)^2: a variable the loads do not care about stays as M_T has it
FLOOR_WEIGHT = 1e3     # per m^2 of sole point below the floor (mean over states)
BOUNDS = (0.25, 3.0)
SAME = 1e-3            # ratios of C_m, C_b or mass this close count as equal (presets round mass shares)
RAMP_SECONDS = 0.3     # amplitudes ease in after I and out before G
NUDGE = 0.05           # amplitude change of the forward differences that linearise the terms
LARGEST_STEP = 0.3     # largest change of one amplitude in one iteration
TOLERANCE = 1e-2       # stop when an iteration lowers the objective by less than this fraction
TRIAL_LENGTHS = (1.0, 0.5, 0.25)
SINK_TOLERANCE = 1.5e-3  # m: no step may push a sole point deeper below the floor than M_T has it, beyond this
SMOOTH_SECONDS = 0.3   # the root's height and rotation are scaled about paths low-passed this much (Gaussian sigma)
HOLD_SECONDS = 0.067   # a leg M_T keeps straight holds the hip up from this long before to this long after
BOB, SURGE = len(PART_NAMES), len(PART_NAMES) + 1  # the root's variables, after the parts' amplitudes
VARIABLES = len(PART_NAMES) + 2


@dataclass(frozen=True)
class Adaptation:
    """The adapted motion and the per-state, per-part amplitudes chosen."""

    motion: Motion
    amplitude: np.ndarray  # (T, 16) per part, 1 at I and G
    bob: np.ndarray        # (T,) the root height's deviation from its smoothed path, 1 at I and G
    surge: np.ndarray      # (T,) the root's horizontal deviation from its smoothed path, likewise
    objective_before: float
    objective_after: float

    def summary(self) -> AdaptationFigures:
        """The chosen variables between the ramps (their full values) and the objective, for a report."""
        middle = len(self.bob) // 2
        return AdaptationFigures(float(self.objective_before), float(self.objective_after),
                                 {p: float(a) for p, a in zip(PART_NAMES, self.amplitude[middle])},
                                 float(self.bob[middle]), float(self.surge[middle]))


def _part_index(body: Body) -> np.ndarray:
    """``(B,)`` index into PART_NAMES of each segment's host part (the root belongs to the pelvis)."""
    return np.array([PART_NAMES.index(h) for h in body.host_part])


def ramp(T: int, dt: float, seconds: float = RAMP_SECONDS) -> np.ndarray:
    """``(T,)`` 0 at I and G, 1 in between, with smooth (cosine) ramps of ``seconds``."""
    t = np.arange(T) * dt
    edge = np.minimum(t, t[-1] - t) / max(seconds, 1e-9)
    return np.where(edge >= 1.0, 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(edge, 0.0, 1.0)))


def smoothed(values: np.ndarray, dt: float, seconds: float = SMOOTH_SECONDS) -> np.ndarray:
    """``values (T, ...)`` low-passed along the states: a Gaussian of ``seconds`` standard deviation,
    the first and last states repeated beyond the ends."""
    sigma = seconds / dt
    radius = int(np.ceil(3.0 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / max(sigma, 1e-9)) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate((np.repeat(values[:1], radius, 0), values, np.repeat(values[-1:], radius, 0)))
    windows = np.lib.stride_tricks.sliding_window_view(padded, len(kernel), axis=0)  # (T, ..., K)
    return windows @ kernel


def stance_weight(planted: np.ndarray) -> np.ndarray:
    """``(T,)`` 1 while a foot is down (``planted (T,)``); through each swing it eases to 0 and back
    (a cosine over the whole swing, 0 halfway), so the foot leaves and reaches its footholds smoothly.
    A swing at an end of the motion eases only towards its foothold."""
    T = len(planted)
    weight = planted.astype(float)
    if not planted.any():
        return weight
    edges = np.diff(np.concatenate(([0], (~planted).astype(int), [0])))
    for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # swing states [start, end)
        phase = (np.arange(start, end) - start + 1) / (end - start + 1)  # (0, 1) through the swing
        if start == 0:      # the foot reaches its first foothold
            weight[start:end] = 0.5 - 0.5 * np.cos(np.pi * phase)
        elif end == T:      # it leaves its last one
            weight[start:end] = 0.5 + 0.5 * np.cos(np.pi * phase)
        else:
            weight[start:end] = 0.5 + 0.5 * np.cos(2 * np.pi * phase)
    return weight


def load_references(target_tau: np.ndarray, target_phi: np.ndarray, part_of: np.ndarray) -> tuple:
    """``(scale_tau, scale_phi)``, each ``(B,)``: what each muscle's and segment's normalised load
    ``target (T-1, B)`` (M_T's loads over the standard's strengths) is measured against.

    Muscles are separate actuators, each sized for its own part: a muscle's load is measured against
    the peak of its part's muscle loads (the :data:`PEAK_PERCENTILE` of the part's summed load over
    the transitions), so a forearm's muscles count as much as a thigh's. The segments are one load
    path: the body's weight and momentum pass through them from segment to segment to the ground,
    so they are measured together, each against an even share (over the 16 parts) of the peak of
    the whole skeleton's summed load. The root's residual is no load of either (left out).

    A part whose muscles do no measurable work in M_T (the pelvis of a CMU skeleton, whose hip
    joint bones the capture never rotates) is measured against :data:`IDLE_SHARE` of the body's
    peak muscle load instead of its own peak, which is rounding noise.
    """
    parts = len(PART_NAMES)
    tau = target_tau.copy()
    tau[:, 0] = 0.0
    per_part = np.zeros((len(tau), parts))
    np.add.at(per_part.T, part_of, tau.T)  # (T-1, 16) each part's summed muscle load
    peak = np.percentile(per_part, PEAK_PERCENTILE, axis=0)
    skeleton = np.percentile(target_phi[:, 1:].sum(axis=1), PEAK_PERCENTILE) / parts
    idle = IDLE_SHARE * np.percentile(per_part.sum(axis=1), PEAK_PERCENTILE) + 1e-30
    return np.maximum(peak[part_of], idle), np.full(len(part_of), max(skeleton, 1e-30))


def _strength_ratios(standard: Body, character: Body) -> np.ndarray:
    """``(B, 3)`` per segment: C_m' / C_m, C_b' / C_b and m / m' of the character against the
    standard, each above 1 where the character is the stronger (a massless helper bone: 1)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([np.where(s != 0, c / s, 1.0) for c, s in ((character.C_m, standard.C_m),
                         (character.C_b, standard.C_b), (standard.mass, character.mass))], 1)


def variable_groups(standard: Body, character: Body) -> np.ndarray:
    """``(VARIABLES,)`` the group of each variable: a limb part's left and right amplitudes are one
    variable when the character differs from the standard alike on both sides (the same ratios of
    C_m, C_b and mass), so a character with two like legs uses them alike; every other variable
    is its own group. Groups are numbered in order of their first variable."""
    part_of = _part_index(character)
    per_part = np.zeros((len(PART_NAMES), 3))
    count = np.bincount(part_of, minlength=len(PART_NAMES))
    np.add.at(per_part, part_of, _strength_ratios(standard, character))
    per_part /= np.maximum(count, 1)[:, None]
    group = np.arange(VARIABLES)
    for p, name in enumerate(PART_NAMES):
        if name.endswith("_r"):
            left = PART_NAMES.index(name[:-2] + "_l")
            if np.all(np.abs(per_part[p] - per_part[left]) <= SAME * np.abs(per_part[left])):
                group[p] = group[left]
    return np.unique(group, return_inverse=True)[1]


def variable_bounds(standard: Body, character: Body) -> tuple:
    """``(low, high)``, each ``(VARIABLES,)``: the range of each variable. A part stronger than the
    standard's (C_m and C_b no lower, mass no higher, one of them strictly) never moves less than
    M_T has it move (low 1); a weaker one never moves more (high 1); the others range over
    :data:`BOUNDS`. The bob and the surge follow the whole body."""
    part_of = _part_index(character)
    up = _strength_ratios(standard, character)
    low, high = np.full(VARIABLES, BOUNDS[0]), np.full(VARIABLES, BOUNDS[1])
    covers = [part_of == p for p in range(len(PART_NAMES))] + [np.ones(len(part_of), bool)] * 2
    for v, segments in enumerate(covers):
        ratios = up[segments]
        if not ratios.size or np.all(np.abs(ratios - 1.0) <= SAME):
            continue
        if ratios.min() >= 1.0 - SAME:
            low[v] = 1.0
        elif ratios.max() <= 1.0 + SAME:
            high[v] = 1.0
    return low, high


@dataclass(frozen=True)
class _Problem:
    """The adaptation objective in pieces (see :func:`adaptation_problem`).

    ``terms(amplitude (N, V)) -> (N, R)``: every term before it is summed: the normalised load
    mismatch of each muscle and segment in each transition (the first ``smooth_count``, smoothed
    absolute values), each sole point's depth below the floor beyond M_T's in each state (the next
    ``depth_count``, squared where positive), each variable's distance from 1 times
    ``sqrt(PULL)`` (the next :data:`VARIABLES`, squared), and last how far the largest change of
    joint angular velocity at each of M_T's junctions exceeds what is allowed there (rad/s,
    ``jump_count`` of them, :func:`_junction_jumps`: a bound on steps, not part of the objective). ``value(terms (N, R)) ->
    (N,)`` sums the first three blocks into the objective.
    """

    candidates: object
    terms: object
    smooth_count: int
    depth_count: int
    norm: float        # the smoothed terms' sum is divided by this
    floor_scale: float  # the squared depths' sum is multiplied by this
    jump_count: int

    def split(self, terms: np.ndarray) -> tuple:
        """The three blocks of ``terms`` the objective sums: load mismatches, sole depths, pulls."""
        k, d = self.smooth_count, self.smooth_count + self.depth_count
        return terms[..., :k], terms[..., k:d], terms[..., d:terms.shape[-1] - self.jump_count]

    def value(self, terms: np.ndarray) -> np.ndarray:
        x, depth, pull = self.split(terms)
        smooth = np.sqrt(x ** 2 + SMOOTHING ** 2).sum(-1) - self.smooth_count * SMOOTHING
        return smooth / self.norm + self.floor_scale * np.sum(np.clip(depth, 0.0, None) ** 2, axis=-1) \
            + np.sum(pull ** 2, axis=-1)

    def objective(self, amplitude: np.ndarray) -> np.ndarray:
        return self.value(self.terms(amplitude))

    def sinking(self, terms: np.ndarray) -> np.ndarray:
        """``(N,)`` m, how much deeper than in M_T the deepest sole point goes (0 if none does)."""
        return np.maximum(self.split(terms)[1].max(axis=-1), 0.0)

    def popping(self, terms: np.ndarray) -> np.ndarray:
        """``(N,)`` rad/s, how far the most abrupt junction goes beyond what it is allowed
        (0 if none does)."""
        excess = terms[..., terms.shape[-1] - self.jump_count:]
        return np.maximum(excess.max(axis=-1, initial=0.0), 0.0)


def _problem(standard: Evaluator, character: Evaluator, motion: Motion, junctions=(),
             jump_limit: float = np.inf) -> _Problem:
    body_std, body = standard.body, character.body
    T, dt = motion.state_count, motion.dt
    part_of = _part_index(body)
    # each segment's rotation is scaled about a centre: its mean pose, the root about its own
    # smoothed path (so the walk keeps its heading and only the pelvis's sway is scaled)
    centre = np.broadcast_to(quat_mean(motion.rotation), motion.rotation.shape).copy()
    centre[:, 0] = quat_normalize(smoothed(quat_make_continuous(motion.rotation[:, 0], axis=0), dt))
    deviation = quat_to_rotvec(quat_multiply(quat_conjugate(centre), motion.rotation))  # (T, B, 3)
    weight = ramp(T, dt)
    root = motion.root_position
    route = smoothed(root, dt)  # (T, 3): bob and surge scale the root about it
    std_dyn = standard.dynamics(motion)
    std = transition_costs(std_dyn)
    target_tau = std.g_tau / body_std.C_m   # (T-1, B)
    target_phi = std.g_phi / body_std.C_b
    scale_tau, scale_phi = load_references(target_tau, target_phi, part_of)
    terms = (T - 1) * (body.segment_count - 1)
    floor = character.contact
    junction_jumps = partial(_junction_jumps, inner=np.array([j for j in junctions if 0 < j < T - 1], int),
                             ends=bool(len(junctions)))
    allowed_jumps = np.maximum(junction_jumps(std_dyn), jump_limit)  # within the limit, or as M_T
    std_soles = std_dyn.soles
    std_depth = np.clip(floor.depth(std_soles), 0.0, None)

    quat0, frames0, position0 = forward_kinematics(body, motion)
    legs = legs_of(body, frames0, position0)
    rest = matrix_to_quat(body.rest_rotation)
    planted = std_dyn.planted.any(axis=-1)  # (T, 2) feet down in M_T
    stance = {leg.side: stance_weight(planted[:, leg.side]) for leg in legs}
    target = {leg.side: (position0[:, leg.foot], quat0[:, leg.foot], motion.rotation[:, leg.toes]) for leg in legs}
    captured = ik_flexion(body, legs, quat0, position0)  # M_T's knee flexion (T,) rad per leg
    reach = {leg.side: np.linalg.norm(position0[:, leg.foot] - position0[:, leg.thigh], axis=-1) for leg in legs}
    # the legs M_T keeps straight hold the hip up (legs.hip_rise), from a little before to a little
    # after: a knee that straightens or bends within a state or two would make the root jump
    spread = 2 * int(round(HOLD_SECONDS / dt)) + 1
    holding = {leg.side: smoothed(maximum_filter1d(stance[leg.side] * straightness(captured[leg.side]), spread,
                                                   mode="nearest"), dt, 0.5 * HOLD_SECONDS) for leg in legs}
    part_segments = [np.flatnonzero(part_of == p) for p in range(len(PART_NAMES))]
    blocks = {}  # (part, amplitude) -> the part's segment rotations (T, n, 4): nudges change one part

    def rotations(amplitude: np.ndarray) -> np.ndarray:
        """Each part's rotations with their deviations scaled, each (part, amplitude) computed once."""
        rotation = np.repeat(motion.rotation[None], len(amplitude), axis=0)
        for p, segments in enumerate(part_segments):
            if not segments.size:
                continue
            for row, value in enumerate(amplitude[:, p]):
                key = (p, float(value))
                if key not in blocks:
                    per_state = 1.0 + (value - 1.0) * weight  # (T,)
                    blocks[key] = quat_multiply(centre[:, segments], rotvec_to_quat(
                        deviation[:, segments] * per_state[:, None, None]))
                rotation[row][:, segments] = blocks[key]
        return rotation

    def candidates(amplitude: np.ndarray) -> Motion:
        """The motions ``(N, T)`` for N variable vectors ``(N, 18)`` (16 part amplitudes, then the
        root's bob and surge), ramped to 1 at I and G.

        The root's deviation from its route is scaled, vertically by the bob and horizontally by
        the surge; the root then rises or falls for the legs M_T keeps straight on a foothold
        (:func:`.legs.hip_rise`), and the legs reach for M_T's footholds (:func:`.legs.solve_legs`).
        """
        amplitude = np.asarray(amplitude, float)
        n = len(amplitude)
        rotation = rotations(amplitude[:, :len(PART_NAMES)])
        new_root = np.broadcast_to(root, (n,) + root.shape).copy()
        bob, surge = (1.0 + (amplitude[:, v, None] - 1.0) * weight[None] for v in (BOB, SURGE))  # (n, T)
        new_root[..., :2] = route[:, :2] + surge[..., None] * (root[:, :2] - route[:, :2])
        new_root[..., 2] = route[:, 2] + bob * (root[:, 2] - route[:, 2])
        unchanged = np.all(amplitude == 1.0, axis=1)  # all 1: M_T itself
        rotation[unchanged], new_root[unchanged] = motion.rotation, root
        moved = np.flatnonzero(~unchanged)
        if moved.size and legs:
            quat, _, position = forward_kinematics(body, Motion(dt, new_root[moved], rotation[moved]))
            rise = hip_rise(legs, position, ankle_aims(legs, position, target, stance), reach, holding)  # (n, T)
            new_root[moved, :, 2] += rise
            position = position + rise[..., None, None] * np.array([0.0, 0.0, 1.0])  # the whole body goes with the root
            rotation[moved] = solve_legs(body, legs, rest, rotation[moved], quat, position, target, stance, captured)
        return Motion(dt, new_root, rotation)

    def all_terms(amplitude: np.ndarray) -> np.ndarray:
        candidate = candidates(amplitude)
        dyn = character.dynamics(candidate, std_dyn.planted)  # M_T's contacts (see the module docstring)
        costs = transition_costs(dyn)
        n = len(candidate.root_position)
        # muscles and segments; the root's residual is no muscle
        r_tau = ((costs.g_tau / body.C_m - target_tau) / scale_tau)[..., 1:].reshape(n, -1)
        r_phi = ((costs.g_phi / body.C_b - target_phi) / scale_phi)[..., 1:].reshape(n, -1)
        soles = dyn.soles
        depth = (floor.depth(soles) - std_depth).reshape(n, -1)
        pull = np.sqrt(PULL) * (np.asarray(amplitude, float) - 1.0)
        popping = junction_jumps(dyn) - allowed_jumps
        return np.concatenate((r_tau, r_phi, depth, pull, popping), axis=1)

    return _Problem(candidates, all_terms, 2 * terms, std_depth.size, float(terms), FLOOR_WEIGHT / T,
                    allowed_jumps.shape[-1])


def _junction_jumps(dyn: Dynamics, inner: np.ndarray, ends: bool) -> np.ndarray:
    """``(..., J)`` rad/s, the largest change of joint angular velocity at each ``inner`` state of a
    motion (or batch), then, with ``ends``, at its first and last states as the quality figures
    take them (held still before I and after G: the joints' largest speed leaving I and reaching G)."""
    jumps = velocity_jumps(dyn)[..., inner]
    if not ends:
        return jumps
    speed = np.linalg.norm(dyn.kinematics.joint_step, axis=-1).max(axis=-1) / dyn.kinematics.dt  # (..., T-1)
    return np.concatenate((jumps, speed[..., :1], speed[..., -1:]), axis=-1)


def adaptation_problem(standard: Evaluator, character: Evaluator, motion: Motion, junctions=(),
                       jump_limit: float = np.inf) -> tuple:
    """``(objective, candidates)``: the batched objective of variables ``(N, VARIABLES) -> (N,)`` (the
    paper's normalised mismatch summed over transitions, plus the floor term) and the motions
    ``(N, T)`` they give."""
    problem = _problem(standard, character, motion, junctions, jump_limit)
    return problem.objective, problem.candidates


def _model_step(problem: _Problem, terms: np.ndarray, jacobian: np.ndarray, low: np.ndarray,
                high: np.ndarray, iterations: int = 12) -> np.ndarray:
    """The step ``d`` within ``[low, high]`` minimising the objective of the linear model
    ``terms + jacobian @ d`` (convex: projected Newton steps with a backtracking search)."""
    d = np.zeros(jacobian.shape[1])
    model = lambda step: float(problem.value(terms + jacobian @ step))  # noqa: E731
    current = model(d)
    smooth_j, floor_j, pull_j = (block.T for block in problem.split(jacobian.T))
    for _ in range(iterations):
        x, depth, pull = problem.split(terms + jacobian @ d)
        s = np.sqrt(x ** 2 + SMOOTHING ** 2)
        below = depth > 0
        gradient = smooth_j.T @ (x / s) / problem.norm + 2 * problem.floor_scale * floor_j[below].T @ depth[below] \
            + 2 * pull_j.T @ pull
        hessian = (smooth_j.T * (SMOOTHING ** 2 / s ** 3)) @ smooth_j / problem.norm \
            + 2 * problem.floor_scale * floor_j[below].T @ floor_j[below] + 2 * pull_j.T @ pull_j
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
    values = lambda steps: problem.value((terms[:, None] + jacobian * steps[None]).T)  # noqa: E731
    step = np.zeros(jacobian.shape[1])
    current = values(step)
    smooth_j, floor_j, pull_j = (block.T for block in problem.split(jacobian.T))
    for _ in range(iterations):
        x, depth, pull = (block.T for block in problem.split((terms[:, None] + jacobian * step[None]).T))
        s = np.sqrt(x ** 2 + SMOOTHING ** 2)
        below = depth > 0
        slope = np.einsum("rk,rk->k", smooth_j, x / s) / problem.norm \
            + 2 * problem.floor_scale * np.einsum("rk,rk->k", floor_j, np.where(below, depth, 0.0)) \
            + 2 * np.einsum("rk,rk->k", pull_j, pull)
        curvature = np.einsum("rk,rk->k", smooth_j ** 2, SMOOTHING ** 2 / s ** 3) / problem.norm \
            + 2 * problem.floor_scale * np.einsum("rk,rk->k", floor_j ** 2, below) + 2 * np.einsum("rk->k", pull_j ** 2)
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


def adapt(standard: Evaluator, character: Evaluator, motion: Motion, *, junctions=(), jump_limit: float = np.inf,
          iterations: int = 6, tolerance: float = TOLERANCE) -> Adaptation:
    """Adapt ``motion`` (made for ``standard.body``) to ``character.body``.

    The search runs over the variable groups (:func:`variable_groups`: like sides share a value).
    Each iteration is a Gauss-Newton step (see the module docstring): one batch of motions, each
    free group's value nudged up, linearises the objective's terms; the model's best step is
    evaluated at full, half and quarter length in a second batch, and the best is taken when it
    lowers the objective without pushing a sole point more than :data:`SINK_TOLERANCE` deeper
    below the floor than M_T has it (or than it already is), nor making any of M_T's
    ``junctions`` (states of M_T where its pieces meet; I and G held still before and after) change
    a joint's angular velocity more abruptly than ``jump_limit`` rad/s, or than M_T does there (or
    than it already does). When none does, the model's best
    step of each free group alone is tried instead (one batch); the best is taken if it helps,
    and the groups whose own step does not help are held from then on (the objective is not
    smooth in them there: feet touch down or lift off).
    Stops after ``iterations``, when nothing helps, or when an iteration gains less than the
    fraction ``tolerance`` of the objective.
    """
    problem = _problem(standard, character, motion, junctions, jump_limit)
    group = variable_groups(standard.body, character.body)

    def terms_of(values: np.ndarray) -> np.ndarray:  # (N, groups) or (groups,) -> the terms of their variables
        return problem.terms(np.atleast_2d(values)[:, group])

    T, dt, parts = motion.state_count, motion.dt, int(group.max()) + 1
    first_of = np.unique(group, return_index=True)[1]  # each group's first variable (its bounds)
    floor, ceiling = (bound[first_of] for bound in variable_bounds(standard.body, character.body))
    weight = ramp(T, dt)
    amplitude = np.ones(parts)
    free = np.ones(parts, bool)
    terms = first = last = None  # M_T's terms are evaluated with the first nudges, in one batch
    for _ in range(iterations):
        if not free.any():
            break
        index = np.flatnonzero(free)
        nudge = np.where(amplitude[index] + NUDGE <= ceiling[index], NUDGE, -NUDGE)
        probes = np.repeat(amplitude[None], len(index), axis=0)
        probes[np.arange(len(index)), index] += nudge
        if terms is None:
            nudged = terms_of(np.vstack((amplitude[None], probes)))
            terms, nudged = nudged[0], nudged[1:]
            first = last = float(problem.value(terms))
        else:
            nudged = terms_of(probes)
        jacobian = ((nudged - terms[None]) / nudge[:, None]).T  # (R, free parts)
        low = np.maximum(floor[index] - amplitude[index], -LARGEST_STEP)
        high = np.minimum(ceiling[index] - amplitude[index], LARGEST_STEP)
        step = np.zeros(parts)
        step[index] = _model_step(problem, terms, jacobian, low, high)
        if not np.any(step):
            break
        trial = np.clip(amplitude[None] + np.array(TRIAL_LENGTHS)[:, None] * step[None], floor, ceiling)
        allowed = max(float(problem.sinking(terms)), SINK_TOLERANCE)
        allowed_pop = float(problem.popping(terms))

        def admissible(trial_terms):  # the objective, or inf where a sole point sinks deeper or a junction pops
            ok = (problem.sinking(trial_terms) <= allowed) & (problem.popping(trial_terms) <= allowed_pop)
            return np.where(ok, problem.value(trial_terms), np.inf)

        trial_terms = terms_of(trial)
        values = admissible(trial_terms)
        if values.min() >= last:  # the parts interact through a kink: each part's own step instead
            alone = np.zeros((len(index), parts))
            alone[np.arange(len(index)), index] = _model_steps_alone(problem, terms, jacobian, low, high)
            trial = np.clip(amplitude[None] + alone, floor, ceiling)
            trial_terms = terms_of(trial)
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
        first = last = float(problem.value(terms_of(amplitude))[0])
    amplitude = amplitude[group]
    adapted = problem.candidates(amplitude[None])
    per_state = 1.0 + (amplitude[None, :] - 1.0) * weight[:, None]
    return Adaptation(Motion(dt, adapted.root_position[0], adapted.rotation[0]), per_state[:, :len(PART_NAMES)],
                      per_state[:, BOB], per_state[:, SURGE], first, last)
