"""Stage 2, complement: insert states into a gap (s0, s1) until every transition is natural.

The search (the paper's A*-style procedure, made exact):

- A node is a chain s0, x_1, ..., x_k of inserted states. A transition costs ``1 + g / tau``:
  one state of time plus its effort measured against ``tau``, the *natural threshold* (the 95th
  percentile of the source clip's own transition costs g). The time term makes the search trade
  smoothness against length instead of inserting states forever.
- Nodes are expanded in order of cost so far + estimate to go (weighted A*, weight 3: the chain
  found costs at most three times the optimum, and the search stays fast). The estimate uses the
  paper's cheap cost h: ``k n (1 + h / tau)`` with h the cost of one natural step from x_k towards
  s1 at an even pace, n the fewest natural steps still needed (the root and every joint moving no
  faster than the source's 95th percentile) and k the gap's ratio of the steps an evenly spaced
  chain needs to n (measured once per gap, all probes in one batch).
- A node is a goal when its direct transition to s1 is natural (``g(x_k, s1) <= tau``) and
  arrives smoothly: no joint's angular velocity changes at x_k or at s1 by more than the source's
  own 95th percentile of that change (the quality figure "junction jump"). The loads cannot see a
  light forearm or foot stopping dead at G, an animator can.
- Successors of x_k (the paper's "change the angles of the joints adjacent to the joint with the
  largest transition cost"): the root and every joint move 1/m of the way to s1, m = n, n+1, n+2;
  then for each of the two joints with the largest cost in (x_k, s1), the joints adjacent to it
  (itself, its parent and its children) move at half or twice that pace instead.
- A transition inside the chain is costed in the window (x_k-1, x_k, x_k+1, extrapolated next),
  the last one in (x_k, s1 and the state after s1).
- A state reached again (same root, predecessor's root and joint angles, rounded) at no lower
  cost is dropped; the frontier keeps the best 256 nodes.
- The budget bounds the number of expanded nodes; running out raises :class:`SearchBudgetError`.

Steepest descent then refines the states found (:func:`refine`): block coordinates (one state
at a time), batched forward-difference gradients of the chain's total g over the parameters that
carry its gradient (the root's, and the few segments a screening picks), a batched line search.

Then a chain that turns a segment abruptly where it leaves s0 (a swinging leg at S** sent
straight towards G's pose) is eased out of it (:func:`ease_departure`, inertialization): the
segment goes on as it came and turns over the gap instead, as far as that keeps the chain
natural.

Then, where the chain has states that no foot bears (feet gliding from s0's footholds to s1's
together), the feet step there one at a time (:func:`step_in_turn`, :mod:`.steps`), the chain
taking longer, as far as it still leaves s0 and reaches s1 as smoothly.

Last, a foot the chain pushes into the floor (the successors move the root and the joints towards
s1 regardless of it) is lifted straight up by the leg IK, no deeper than the gap's ends
(:class:`Floor`), with the root's height as it is or eased out of s0 as segments are, as far as
the chain still leaves s0 and reaches s1 as smoothly and costs at most a tenth more.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..body import GRAVITY, Body
from ..costs import transition_costs
from ..errors import StageError
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..rotations import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from .legs import legs_of, lift_feet, sole_depth
from .states import batch, interpolate, join, slerp, take
from .steps import STEP_STRETCHES, Stepping, stretched
from .transitions import Evaluator, velocity_jumps

DEFAULT_BUDGET = 400
TOP_JOINTS = 2
MAX_INSERTED = 90
BEAM = 256
SEARCH_WEIGHT = 3.0  # weighted A*: within 3x of the optimal path cost, and fast on running starts
PROBE_STEPS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 90)
PROBE_BATCHES = (6, 4, 3)  # PROBE_STEPS in batches of similar lengths, shortest first
REFINE_SCREEN = 0.99       # refine the segments carrying this share of the gradient's squared norm
REFINE_STEPS = tuple(np.geomspace(3e-4, 0.1, 8))  # line search, m / rad along the unit direction
REFINE_MIN_GAIN = 0.01     # stop sweeping when a sweep lowers the chain's g by less than this fraction
EASE_STRENGTHS = (1.0, 0.75, 0.5, 0.25)  # of the offsets that ease a chain out of s0, strongest first
EASE_MARGIN = 0.9          # easing aims a segment's velocity change at s0 at this share of the limit
FLOOR_STRENGTHS = (1.0, 0.75, 0.5, 0.25)  # of a sinking foot's lift out of the floor, strongest first
FLOOR_EFFORT = 1.1         # a chain lifted out of the floor may cost this many times its g (last transition, all)
STEP_SUPPORT = 0.5         # a stepping chain is kept where its RMS residual force is at most this share of the glide's
STEP_DEPTH = 0.005         # m: how much deeper than the chain a stepping chain's soles may go (capture scatter)
STEP_CROUCH = 0.05         # of a leg's length: how much lower a stepping chain's root may go than the source's ever does
STEP_RESIDUAL_BAND = 0.05  # of the body's weight: stepping chains whose residuals are this close count as alike
FOOTING_STATES = 256       # the source's knees are read from this many states spread over it
PACE_FLOOR = 1e-3          # m or rad per state: a source that moves a joint less never moves it


class SearchBudgetError(StageError):
    """The complement search ran out of its budget before the gap became natural (``expanded``:
    the nodes it expanded)."""

    def __init__(self, message: str, expanded: int = 0):
        super().__init__(message)
        self.expanded = expanded


@dataclass(frozen=True)
class Complement:
    """Inserted states and what the search did.

    Attributes:
        states: the k inserted states (a Motion of length k, possibly 0).
        expanded: nodes expanded. path_cost: the search's cost of the chain (sum of max(g, tau)).
        gap_cost_before: g of the direct transition s0 -> s1 (in context).
        gap_cost_after: sum of g over the chain s0 -> x_1 ... -> s1 (in context), after refinement.
    """

    states: Motion
    expanded: int
    path_cost: float
    gap_cost_before: float
    gap_cost_after: float


@dataclass
class _Node:
    state: Motion          # x_k, one state
    previous: Motion       # x_k-1 (or the state before s0), for windows
    parent: "_Node | None"
    cost: float            # sum of step costs so far
    depth: int


def _extrapolate(a: Motion, b: Motion) -> Motion:
    """The state after b at constant velocity (batched over a leading axis)."""
    root = 2 * b.root_position - a.root_position
    rotation = slerp(a.rotation, b.rotation, np.full(a.rotation.shape[:-1], 2.0))
    return Motion(a.dt, root, rotation)


@dataclass(frozen=True)
class Pace:
    """How far the source moves in one natural step: root (m) and each segment's rotation (rad).

    95th percentiles of the source's own per-state steps; they set how many steps a gap needs.
    """

    root: float
    joint: np.ndarray  # (B,)

    @classmethod
    def of(cls, motion: Motion, joint_step: np.ndarray) -> "Pace":
        root = np.linalg.norm(np.diff(motion.root_position, axis=-2), axis=-1)
        angle = np.linalg.norm(joint_step, axis=-1)  # (T-1, B)
        return cls(max(float(np.percentile(root, 95)), PACE_FLOOR),
                   np.maximum(np.percentile(angle, 95, axis=0), PACE_FLOOR))

    @property
    def moving(self) -> np.ndarray:
        """``(B,)`` the joints the source moves; the others (a capture's fixed helper bones, such as
        CMU's hip joints between pelvis and thigh) are bone offsets, not joints to bend."""
        return self.joint > PACE_FLOOR

    def steps(self, a: Motion, b: Motion) -> np.ndarray:
        """``(N,)`` the fewest natural steps from each state of batch ``a (N, 1)`` to the single state b:
        the root and the joints the source moves (:attr:`moving`) at their natural pace. A bone the
        source never rotates goes along (from the rest pose to the capture's fixed offset of a helper
        bone, at 1e-3 rad a state, would take thousands of steps)."""
        root = np.linalg.norm(b.root_position[..., 0, :] - a.root_position[..., 0, :], axis=-1) / self.root
        relative = quat_multiply(quat_conjugate(a.rotation[..., 0, :, :]), b.rotation[..., 0, :, :])
        angle = np.linalg.norm(quat_to_rotvec(relative), axis=-1)[..., self.moving] / self.joint[self.moving]
        return np.maximum(np.ceil(np.maximum(root, angle.max(axis=-1, initial=0.0)) - 1e-9), 1.0)


@dataclass(frozen=True)
class Footing:
    """What keeps inserted states' feet on the floor, taken from the source: its legs (which way
    each knee bends, :func:`~.legs.legs_of`), how abruptly its root's height changes pace (95th
    percentile of the change of its vertical velocity at a state, m/s) and how low its root ever
    goes (m, world z: a stepping chain crouches no lower, :func:`step_in_turn`)."""

    legs: tuple
    root_jump: float
    lowest_root: float = -np.inf

    @classmethod
    def of(cls, body: Body, source: Motion) -> "Footing":
        """From the source ``(T)`` (its knees from at most :data:`FOOTING_STATES` states spread over it)."""
        climb = np.diff(source.root_position[:, 2]) / source.dt
        jump = float(np.percentile(np.abs(np.diff(climb)), 95)) if len(climb) > 1 else 0.0
        spread = np.unique(np.linspace(0, source.state_count - 1, FOOTING_STATES).astype(int))
        _, frames, position = forward_kinematics(body, take(source, spread))
        return cls(tuple(legs_of(body, frames, position)), jump, float(source.root_position[:, 2].min()))


@dataclass(frozen=True)
class Floor:
    """Keeps the feet of a gap's inserted states out of the floor: no foot deeper below its
    planted height (:func:`~.legs.sole_depth`) than ``allowed`` ``(2,)`` m, the deeper of the gap's
    two ends (0 where both are above it); a sinking foot is raised straight up by the leg IK
    (:func:`~.legs.lift_feet`: the knee bends, the foot keeps its place and turn). The successors
    move the root and the joints towards s1 regardless of the floor: 12_01's walk towards G 2 m
    ahead sank a foot 2.3 cm into it, and the crouch-to-walk's, lowered towards the crouch at G,
    12 cm, its root dropping at once at 0.9 m/s where the capture had it rising."""

    evaluator: Evaluator
    footing: Footing
    allowed: np.ndarray

    @classmethod
    def of_gap(cls, evaluator: Evaluator, footing: Footing, s0: Motion, s1: Motion) -> "Floor":
        ends = sole_depth(evaluator.body, evaluator.contact, join(s0, s1))  # (2 states, 2 feet)
        return cls(evaluator, footing, np.maximum(ends.max(axis=0), 0.0))

    def sinks(self, states: Motion) -> bool:
        """Whether a foot of the states ``(T)`` is deeper than allowed."""
        return bool(np.any(sole_depth(self.evaluator.body, self.evaluator.contact, states) > self.allowed))

    def __call__(self, states: Motion, strength: float = 1.0) -> Motion:
        """States ``(T)`` with every sinking foot lifted ``strength`` of the way out of the floor
        (the same arrays when none sinks)."""
        body, contact = self.evaluator.body, self.evaluator.contact
        allowed = np.maximum(self.allowed, (1.0 - strength) * sole_depth(body, contact, states))
        return lift_feet(body, list(self.footing.legs), contact, states, allowed)

    def settle(self, before: Motion, s0: Motion, states: Motion) -> Motion:
        """The states with the root's height eased out of s0 (as :func:`ease_departure` eases a
        segment): where its vertical velocity changes at s0 by more than the source's
        :attr:`Footing.root_jump`, the excess goes on as it came and fades out over the gap. A
        stance leg then bends as the body lowers instead of all at once at s0."""
        climb_in = s0.root_position[0, 2] - before.root_position[0, 2]
        mismatch = climb_in - (states.root_position[0, 2] - s0.root_position[0, 2])  # m per state
        excess = np.sign(mismatch) * max(abs(mismatch) - EASE_MARGIN * self.footing.root_jump * s0.dt, 0.0)
        root = states.root_position.copy()
        root[:, 2] += _fade(states.state_count) * excess
        return Motion(states.dt, root, states.rotation)


def search(evaluator: Evaluator, before: Motion, s0: Motion, s1: Motion, after: Motion, threshold: float,
           pace: Pace, *, budget: int = DEFAULT_BUDGET, use_h: bool = True, steps_scale: float = 1.0,
           weight: float = 1.0, jump_limit: float = np.inf,
           top_joints: int = TOP_JOINTS, max_inserted: int = MAX_INSERTED, beam: int = BEAM) -> tuple:
    """A* over inserted states between ``s0`` and ``s1``: ``(inserted states, expanded, path cost)``.

    ``before`` is the state before s0 and ``after`` the state after s1 (context for accelerations).
    A transition costs ``1 + g / tau`` (a state of time plus its effort against the natural
    threshold). The estimate to go from x is ``k n (1 + h / tau)``: n natural steps still needed,
    ``k = steps_scale`` the gap's measured ratio of steps needed to that count, and h the cheap cost
    of one natural step from x towards s1 taken at an even pace (no acceleration at its ends).
    With k = 1 it does not overestimate when h <= g. ``weight`` > 1 makes it weighted A* (a path at
    most that many times the optimum's cost, found much faster). ``use_h=False`` makes the estimate 0
    (uniform-cost search), for checks. The frontier keeps the ``beam`` best nodes; a state reached
    again (same root, predecessor's root and joint angles, rounded) at no lower cost is dropped.
    A chain ends when its transition into s1 is natural and arrives smoothly: no joint's angular
    velocity changes at its last state or at s1 by more than ``jump_limit`` rad/s
    (:func:`~.transitions.velocity_jumps`).
    The gap stays empty only if its direct transition also leaves s0 that smoothly.
    """
    tau = float(threshold)
    direct, direct_jumps = evaluator.costs_and_jumps(join(before, s0, s1, after))
    if direct.g[0, 1] <= tau and direct_jumps[0, 1:3].max() <= jump_limit:  # leaves s0 and reaches s1 smoothly
        return take(s0, []), 0, 1.0 + float(direct.g[0, 1]) / tau
    parents = np.asarray(evaluator.body.parents)
    count = len(parents)
    adjacent = [np.flatnonzero((np.arange(count) == j) | (parents == j) | (np.arange(count) == parents[j]))
                for j in range(count)]
    frontier = [(0.0, 0, _Node(s0, before, None, 0.0, 0), direct.g_tau[0, 1] + direct.g_phi[0, 1])]
    counter, expanded = 1, 0
    best_cost = {}  # closed set: a state (with its predecessor) reached again at no lower cost is dropped
    while frontier:
        f, _, node, cost_to_s1 = heapq.heappop(frontier)
        if cost_to_s1 is None:  # a goal: its last transition into s1 is natural
            return _chain_states(node), expanded, f
        if expanded >= budget:
            break
        expanded += 1
        if node.depth >= max_inserted:
            continue
        # successors: 1/m of the way to s1 for m around the steps still needed; the costliest
        # joints (and their neighbours) at half or twice that pace
        needed = int(pace.steps(_batched(node.state, 1), s1)[0])
        worst = np.argsort(cost_to_s1)[::-1][:top_joints]
        root_fraction, joint_fraction = [], []
        for m in range(max(needed, 2), max(needed, 2) + 3):
            alpha = 1.0 / m
            base = np.full(count, alpha)
            root_fraction.append(alpha)
            joint_fraction.append(base)
            for j in worst:
                for joint_pace in (0.5 * alpha, min(1.0, 2.0 * alpha)):
                    varied = base.copy()
                    varied[adjacent[j]] = joint_pace
                    root_fraction.append(alpha)
                    joint_fraction.append(varied)
        n = len(root_fraction)
        children = interpolate(node.state, s1, np.array(root_fraction), np.array(joint_fraction))  # (N, 1, ...)
        previous, here, target = _batched(node.previous, n), _batched(node.state, n), _batched(s1, n)
        remaining = pace.steps(children, s1)
        probe = interpolate_batch(children, target, 1.0 / remaining)   # one natural step towards s1
        windows = [join(previous, here, children, _extrapolate(here, children)),  # x_k -> child: g
                   join(here, children, target, _batched(after, n)),             # child -> s1: goal test
                   join(_extrapolate(probe, children), children, probe,          # one step at an
                        _extrapolate(children, probe))]                           # even pace: h
        costs, jumps = evaluator.costs_and_jumps(Motion(s0.dt, np.concatenate([w.root_position for w in windows]),
                                                        np.concatenate([w.rotation for w in windows])))
        step_g, final_g = costs.g[:n, 1], costs.g[n:2 * n, 1]
        arrives = (final_g <= tau) & (jumps[n:2 * n, 1:3].max(axis=-1) <= jump_limit)  # the goal test
        final_segments = costs.g_tau[n:2 * n, 1] + costs.g_phi[n:2 * n, 1]
        estimate = weight * steps_scale * remaining * (1.0 + costs.h[2 * n:, 1] / tau) if use_h else np.zeros(n)
        keys = _state_keys(children, here, target)
        for c in range(n):
            cost = node.cost + 1.0 + float(step_g[c]) / tau
            if best_cost.get(keys[c], np.inf) <= cost:
                continue
            best_cost[keys[c]] = cost
            child = _Node(Motion(s0.dt, children.root_position[c], children.rotation[c]),
                          node.state, node, cost, node.depth + 1)
            if arrives[c]:
                heapq.heappush(frontier, (child.cost + 1.0 + float(final_g[c]) / tau, counter, child, None))
            else:
                heapq.heappush(frontier, (child.cost + float(estimate[c]), counter, child, final_segments[c]))
            counter += 1
        if len(frontier) > 2 * beam:
            frontier = heapq.nsmallest(beam, frontier)
            heapq.heapify(frontier)
    raise SearchBudgetError(
        f"the complement search found no natural way into the gap within {budget} expanded states "
        "(raise the search budget, or choose a start or goal closer to the source motion)", expanded)


def _state_keys(children: Motion, here: Motion, target: Motion) -> list:
    """Hashable keys of candidate states: root (5 mm), predecessor's root (5 mm, so velocity counts)
    and every segment's rotation from s1 (0.02 rad), rounded."""
    relative = quat_to_rotvec(quat_multiply(quat_conjugate(target.rotation[:, 0]), children.rotation[:, 0]))
    grid = np.concatenate((children.root_position[:, 0] / 0.005, here.root_position[:, 0] / 0.005,
                           relative.reshape(len(relative), -1) / 0.02), axis=1)
    return [row.tobytes() for row in np.round(grid).astype(np.int64)]


def _batched(state: Motion, n: int) -> Motion:
    """A single state repeated as a batch ``(n, 1, ...)`` (views, no copies)."""
    return Motion(state.dt, np.broadcast_to(state.root_position, (n,) + state.root_position.shape),
                  np.broadcast_to(state.rotation, (n,) + state.rotation.shape))


def interpolate_batch(a: Motion, b: Motion, fraction: np.ndarray) -> Motion:
    """Batches of single states ``(N, 1)``: each a moved by ``fraction (N,)`` of the way to b."""
    root = a.root_position + fraction[:, None, None] * (b.root_position - a.root_position)
    rotation = slerp(a.rotation, b.rotation, np.broadcast_to(fraction[:, None, None], a.rotation.shape[:-1]))
    return Motion(a.dt, root, rotation)


def steps_by_uniform_probe(evaluator: Evaluator, before: Motion, s0: Motion, s1: Motion, after: Motion,
                           threshold: float, jump_limit: float = np.inf) -> int:
    """The fewest evenly spaced inserted states (of :data:`PROBE_STEPS`) that make every transition
    of the gap natural and arrive at s1 within ``jump_limit`` (see :func:`search`); the largest
    probe when none does.

    The probes go in a few batches of similar lengths (:data:`PROBE_BATCHES`), shortest first,
    and stop at the first batch with an answer. A shorter probe is padded with s1 held still
    (at least one state, so s1 always ends at rest in it), as if every probe were as long as
    the longest: its transitions up to s1 are costed the same in any batch.
    """
    longest = PROBE_STEPS[-1]
    start = 0
    for size in PROBE_BATCHES:
        group = PROBE_STEPS[start:start + size]
        start += size
        length = max(k + (k < longest) for k in group)  # inserted states plus padding
        chains = []
        for k in group:
            fraction = np.arange(1, k + 1) / (k + 1)
            inner = interpolate(s0, s1, fraction, np.tile(fraction[:, None], (1, s0.rotation.shape[-2])))
            inner = Motion(s0.dt, inner.root_position[:, 0], inner.rotation[:, 0])
            pad = take(s1, np.zeros(length - k, dtype=int))
            chains.append(join(before, s0, inner, s1, *([pad] if length > k else []), after))
        costs, jumps = evaluator.costs_and_jumps(batch(chains))
        for row, k in enumerate(group):
            if costs.g[row, 1:k + 2].max() <= threshold and jumps[row, k + 1:k + 3].max() <= jump_limit:
                return k
    return longest


def _chain_states(node: _Node) -> Motion:
    states = []
    while node.parent is not None:
        states.append(node.state)
        node = node.parent
    return join(*states[::-1]) if states else take(node.state, [])


def chain_cost(evaluator: Evaluator, before: Motion, s0: Motion, inserted: Motion, s1: Motion,
               after: Motion) -> float:
    """Sum of g over the transitions s0 -> inserted ... -> s1, in context."""
    return float(chain_figures(evaluator, before, s0, inserted, s1, after)[0].sum())


def chain_figures(evaluator: Evaluator, before: Motion, s0: Motion, inserted: Motion, s1: Motion,
                  after: Motion) -> tuple:
    """``(g (k+1,), jumps (k+2,))`` of the chain s0 -> inserted ... -> s1 in context: each
    transition's cost, and the largest change of joint angular velocity (rad/s,
    :func:`~.transitions.velocity_jumps`) at s0, at each inserted state and at s1."""
    chain = join(before, s0, inserted, s1, after) if inserted.state_count else join(before, s0, s1, after)
    costs, jumps = evaluator.costs_and_jumps(chain)
    return costs.g[0, 1:-1], jumps[0, 1:-1]


def ease_departure(before: Motion, s0: Motion, inserted: Motion, jump_limit: float, strength: float = 1.0) -> Motion:
    """The inserted states offset so that no segment's angular velocity changes at s0 by more than
    ``jump_limit`` (rad/s; :data:`EASE_MARGIN` of it, as each segment's own rotation measures it), the offsets
    fading out before s1: inertialization, as game engines blend one motion into the next.

    A segment whose rotation step (about its own axes) changes at s0 by more than the limit has
    the excess share of that change added to inserted state i (1..k) times
    ``i (1 - (i - 1) / k)^3``: all of it at the first, none and flat at s1; so the chain leaves
    s0 going on as it came, and turns towards s1 over the gap. ``strength`` scales the offsets (1:
    as much as needed). The other segments and the root's position stay as they are."""
    k = inserted.state_count
    if not k:
        return inserted

    def step(a, b):
        return quat_to_rotvec(quat_multiply(quat_conjugate(a), b))

    mismatch = step(before.rotation[0], s0.rotation[0]) - step(s0.rotation[0], inserted.rotation[0])  # (B, 3)
    change = np.linalg.norm(mismatch, axis=-1) / s0.dt  # rad/s
    excess = np.clip(1.0 - EASE_MARGIN * jump_limit / np.maximum(change, 1e-12), 0.0, 1.0)  # (B,)
    offset = _fade(k)[:, None, None] * (strength * excess[:, None] * mismatch)[None]
    return Motion(inserted.dt, inserted.root_position.copy(), quat_multiply(inserted.rotation, rotvec_to_quat(offset)))


def _fade(k: int) -> np.ndarray:
    """``(k,)`` how much of a change at s0 inserted state i (1..k) carries: ``i (1 - (i - 1) / k)^3``,
    all of it at the first (so the chain goes on as it came), none and flat at s1."""
    i = np.arange(1, k + 1)
    return i * (1.0 - (i - 1) / k) ** 3


def refine(evaluator: Evaluator, before: Motion, s0: Motion, inserted: Motion, s1: Motion, after: Motion, *,
           sweeps: int = 2, epsilon: float = 1e-3, moving: np.ndarray | None = None) -> Motion:
    """Steepest descent on the inserted states, one state at a time (block coordinates).

    A state's parameters are its root position (m) and its segment rotations (rad, as small
    rotation vectors); a sweep visits every inserted state and moves it along the negative
    forward-difference gradient of the chain's total g, with a line search over
    :data:`REFINE_STEPS` evaluated in one batch. A step is only taken when it lowers the cost.

    - Only the parameters that carry the gradient are refined: a screening computes the full
      gradient at the state whose transitions cost most and keeps the root (position and
      rotation) and the segments that make up :data:`REFINE_SCREEN` of its squared norm with the
      root's position (on the bundled walk the root position alone carries 98 %). Only segments
      in ``moving`` (``(B,)``, default all; :attr:`Pace.moving`) are candidates: a bone the
      source never rotates stays as it is, however much its rotation would lower g.
    - A state's cost is that of the transitions it changes, computed in its window of 7 states
      (3 on either side). States four apart share none of them, so the sweep visits every fourth
      state in one batch: states 0, 4, 8, ..., then 1, 5, 9, ... and so on.
    - Sweeps stop early when one lowers the chain's g by less than :data:`REFINE_MIN_GAIN`.
    """
    k = inserted.state_count
    if k == 0:
        return inserted
    cost = chain_cost(evaluator, before, s0, inserted, s1, after)
    chain = join(before, s0, inserted, s1, after)
    root, rotation = chain.root_position.copy(), chain.rotation.copy()
    T, B = rotation.shape[:2]

    def window(m: int) -> slice:
        return slice(max(0, m - 3), min(T, m + 4))

    def costs_of(moves: list) -> list:
        """``[(m, root deltas (N, 3), rotation vectors (N, B, 3))]`` -> each move's window costs ``(N,)``,
        windows of equal length in one batch."""
        out = [None] * len(moves)
        by_length = {}
        for i, (m, _, _) in enumerate(moves):
            by_length.setdefault(window(m).stop - window(m).start, []).append(i)
        for rows in by_length.values():
            r, q = [], []
            for i in rows:
                m, d_root, d_rot = moves[i]
                w, n = window(m), len(d_root)
                local_r = np.repeat(root[None, w], n, axis=0)
                local_q = np.repeat(rotation[None, w], n, axis=0)
                centre = m - w.start
                local_r[:, centre] += d_root
                local_q[:, centre] = quat_multiply(local_q[:, centre], rotvec_to_quat(d_rot))
                r.append(local_r)
                q.append(local_q)
            g = evaluator.costs(Motion(chain.dt, np.concatenate(r), np.concatenate(q))).g[:, 1:-1].sum(axis=1)
            at = 0
            for i in rows:
                n = len(moves[i][1])
                out[i] = g[at:at + n]
                at += n
        return out

    def probes(segments: np.ndarray) -> tuple:
        count = 3 + 3 * len(segments)
        delta = np.vstack((np.zeros(count), epsilon * np.eye(count)))
        d_rot = np.zeros((count + 1, B, 3))
        d_rot[:, segments] = delta[:, 3:].reshape(count + 1, len(segments), 3)
        return delta[:, :3], d_rot

    # screening: the full gradient where the chain costs most
    g = evaluator.costs(Motion(chain.dt, root, rotation)).g[0]
    worst = 2 + int(np.argmax([g[max(m - 2, 1):m + 2].sum() for m in range(2, 2 + k)]))
    values = costs_of([(worst, *probes(np.arange(B)))])[0]
    gradient = (values[1:] - values[0]) / epsilon
    if moving is not None:  # a bone the source never rotates is no candidate
        gradient[3:].reshape(B, 3)[~np.asarray(moving, bool)] = 0.0
    total = float(np.sum(gradient ** 2))
    segments = np.array([0])
    if np.isfinite(total) and total > 0:
        share = np.sum(gradient[3:].reshape(B, 3) ** 2, axis=1) / total
        order = np.argsort(share)[::-1]
        carried = np.sum(gradient[:3] ** 2) / total + np.cumsum(share[order])
        segments = np.union1d([0], order[:int(np.searchsorted(carried, REFINE_SCREEN)) + 1])
    d_root, d_rot = probes(segments)
    steps = np.asarray(REFINE_STEPS)

    for _ in range(sweeps):
        for colour in range(4):
            states = list(range(2 + colour, 2 + k, 4))  # chain indices, four apart
            if not states:
                continue
            values = costs_of([(m, d_root, d_rot) for m in states])
            directions = []
            for v in values:
                gradient = (v[1:] - v[0]) / epsilon
                norm = np.linalg.norm(gradient)
                directions.append(-gradient / norm if np.isfinite(norm) and norm > 0 else None)
            moving = [(m, v, u) for m, v, u in zip(states, values, directions) if u is not None]
            trials = costs_of([(m, steps[:, None] * u[None, :3], _rotvecs(B, segments, steps[:, None] * u[None, 3:]))
                               for m, _, u in moving])
            for (m, v, u), trial in zip(moving, trials):
                best = int(np.argmin(trial))
                if trial[best] < v[0]:
                    delta = steps[best] * u
                    root[m] += delta[:3]
                    rotation[m] = quat_multiply(rotation[m], rotvec_to_quat(_rotvecs(B, segments, delta[None, 3:])[0]))
        refined = Motion(chain.dt, root[2:2 + k], rotation[2:2 + k])
        previous, cost = cost, chain_cost(evaluator, before, s0, refined, s1, after)
        if previous - cost < REFINE_MIN_GAIN * previous:
            break
    return Motion(chain.dt, root[2:2 + k].copy(), rotation[2:2 + k].copy())


def _rotvecs(B: int, segments: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(N, B, 3)``: ``values (N, 3 len(segments))`` on ``segments``, 0 elsewhere."""
    out = np.zeros((len(values), B, 3))
    out[:, segments] = values.reshape(len(values), len(segments), 3)
    return out


def complement(evaluator: Evaluator, before: Motion, s0: Motion, s1: Motion, after: Motion, threshold: float,
               pace: Pace, *, budget: int = DEFAULT_BUDGET, refine_sweeps: int = 2,
               jump_limit: float = np.inf, footing: Footing | None = None, lead_in: Motion | None = None,
               follow_on: Motion | None = None, lead_up: Motion | None = None) -> Complement:
    """Search, then refine, ease and lift: the inserted states of the gap (s0, s1).

    A gap whose direct transition is natural already (and leaves s0 and arrives at s1 within
    ``jump_limit``, see :func:`search`) gets no states (what the search would return), without
    probing or searching. Where no chain arrives that smoothly within the budget, the search runs
    again for a natural arrival alone (``expanded`` counts both).
    The refined states replace the searched ones only if the chain's g is not higher with them,
    and they arrive at s1 within the limit or no more abruptly than the searched ones. The chain
    is then eased out of s0 where it turns there (:func:`ease_departure`), as strongly as
    :data:`EASE_STRENGTHS` allow without arriving less smoothly or unnaturally, or adding more than
    one natural transition's cost (``threshold``) to the chain.
    With a ``footing``, a foot the chain sinks into the floor is then lifted out of it
    (:class:`Floor`), the root's height first as it is, then eased out of s0
    (:meth:`Floor.settle`), as far as :data:`FLOOR_STRENGTHS` allow: the chain must leave s0
    within ``jump_limit`` or no more abruptly, arrive as smoothly, and cost at most a tenth more,
    its last transition and all of it (a foot through the floor is no motion, its loads no
    baseline to hold it to). Before that, feet that must go from one foothold to another step
    there in turn (:func:`step_in_turn`); ``lead_in`` (the states before s0 in the whole motion,
    ending with ``before``) says which of s0's feet are down.
    """
    g, jumps = chain_figures(evaluator, before, s0, take(s0, []), s1, after)
    cost_before = float(g.sum())
    if cost_before <= threshold and jumps.max() <= jump_limit:
        return Complement(take(s0, []), 0, 1.0 + cost_before / float(threshold), cost_before, cost_before)
    needed = int(pace.steps(_batched(s0, 1), s1)[0])

    def searched(limit: float) -> tuple:
        uniform = steps_by_uniform_probe(evaluator, before, s0, s1, after, threshold, limit)
        # the successors take about `needed` steps (a share of what is left each), the probe `uniform`
        return search(evaluator, before, s0, s1, after, threshold, pace, budget=budget,
                      steps_scale=max(1.0, uniform / needed), weight=SEARCH_WEIGHT,
                      max_inserted=max(8, 2 * max(uniform, needed)), jump_limit=limit)

    try:
        states, expanded, path_cost = searched(jump_limit)
    except SearchBudgetError as smooth:
        if not np.isfinite(jump_limit):
            raise
        # The successors ease into s1 (a share of what is left each): a target that already moves
        # fast (a clip whose first frames walk, reached from the rest pose) is then reached
        # naturally, but not as smoothly.
        states, expanded, path_cost = searched(np.inf)
        expanded += smooth.expanded
    refined = refine(evaluator, before, s0, states, s1, after, sweeps=refine_sweeps, moving=pace.moving)
    g, jumps = chain_figures(evaluator, before, s0, states, s1, after)
    g_refined, jumps_refined = chain_figures(evaluator, before, s0, refined, s1, after)
    if g_refined.sum() <= g.sum() and jumps_refined[-1] <= max(jump_limit, jumps[-1]):
        states, g, jumps = refined, g_refined, jumps_refined
    # eased out of s0: the strongest easing that leaves s0 more smoothly (s0 and the state after it
    # are junctions), still arrives smoothly and naturally, and costs the chain at most one natural
    # transition's worth (the threshold) more
    leaving = jumps[:2].max()
    for strength in EASE_STRENGTHS if np.isfinite(jump_limit) else ():
        eased = ease_departure(before, s0, states, jump_limit, strength)
        g_eased, jumps_eased = chain_figures(evaluator, before, s0, eased, s1, after)
        if jumps_eased[:2].max() < leaving and _still_arrives(g_eased, jumps_eased, g, jumps, threshold, jump_limit):
            states, g, jumps = eased, g_eased, jumps_eased
            break
    if footing is not None:
        stepped = step_in_turn(evaluator, footing, before if lead_in is None else lead_in, s0, states, s1, after,
                               threshold, jump_limit, follow_on, lead_up)
        if stepped is not states:
            states = stepped
            g, jumps = chain_figures(evaluator, before, s0, states, s1, after)
    # the feet out of the floor, as far as the chain still leaves s0 within the limit or no more
    # abruptly, and arrives as before
    floor = Floor.of_gap(evaluator, footing, s0, s1) if footing is not None else None
    if floor is not None and floor.sinks(states):
        bases = (states, floor.settle(before, s0, states))
        for lifted in (floor(base, strength) for strength in FLOOR_STRENGTHS for base in bases):
            g_lifted, jumps_lifted = chain_figures(evaluator, before, s0, lifted, s1, after)
            if jumps_lifted[:2].max() <= max(jump_limit, jumps[:2].max()) \
                    and _still_arrives(g_lifted, jumps_lifted, g, jumps, threshold, jump_limit, FLOOR_EFFORT):
                states, g = lifted, g_lifted
                break
    return Complement(states, expanded, path_cost, cost_before, float(g.sum()))


def step_in_turn(evaluator: Evaluator, footing: Footing, lead_in: Motion, s0: Motion, inserted: Motion, s1: Motion,
                 after: Motion, threshold: float, jump_limit: float, follow_on: Motion | None = None,
                 lead_up: Motion | None = None) -> Motion:
    """The inserted states with the feet that must move between s0's footholds and s1's stepping
    there in turn (:class:`~.steps.Stepping`), or the states as they are (the same object).

    The chain is resampled to :data:`~.steps.STEP_STRETCHES` times its length (two steps take
    longer than a glide; where each foot takes more steps, each is quicker), each foot that must
    move taking its turn first or second, the root and feet going on as they came into s0 over
    each horizon, a foot in the air at s0 taken over by the leg IK at once or gradually
    (:meth:`~.steps.Stepping.variants`), each foot taking the fewest steps that keep the stance
    within a stride; where none of those chains will do, each foot takes one more (a narrower
    stance, where the fewest steps stood the feet so wide that the root crouched to reach them).

    Only a chain with states where no foot is down, or whose RMS residual force over s0 ... s1
    exceeds :data:`STEP_RESIDUAL_BAND` of the body's weight (feet sliding slowly enough to count
    as down while nothing bears the body), is stepped. A stepping chain may replace it if
    it leaves s0 and reaches s1 within ``jump_limit`` or no more abruptly, puts no foot deeper
    below its planted height than the chain does (and :data:`STEP_DEPTH`; the floor lift comes
    after), takes the root no more than :data:`STEP_CROUCH` lower than the source's lowest
    (:attr:`Footing.lowest_root`), the gap's ends or the chain do (a lunge the capture never
    makes), has fewer states no foot bears, and an RMS residual force over s0 ... s1 at most
    :data:`STEP_SUPPORT` of the chain's. Of those, the one with the fewest states no foot bears,
    then the least residual (in bands of :data:`STEP_RESIDUAL_BAND` of the body's weight: a slower
    chain always needs a little less force), then the one the search would take (the least path
    cost, sum of ``1 + g / threshold``). Contacts are detected from ``lead_in`` (the states before
    s0, ending with the one just before it) on, so that a foot down at s0 stays down."""
    lead = lead_in.state_count

    def figures(states: Motion) -> tuple:
        """Of a batch ``(N, k)``: junction jumps ``(N, k + 2)`` at s0 ... s1, how many of those
        states no foot bears ``(N,)``, their RMS residual force ``(N,)``, the path cost ``(N,)``,
        each foot's depth below its planted height ``(N, k + 2, 2)`` m and which feet are down at
        s0 ``(N, 2)``."""
        count = states.state_count
        dyn = evaluator.dynamics(batch(join(lead_in, s0, Motion(states.dt, root, rotation), s1, after)
                                       for root, rotation in zip(states.root_position, states.rotation)))
        chain = slice(lead, lead + count + 2)
        unborne = np.sum(~dyn.planted[:, chain].any(axis=(-1, -2)), axis=-1)
        residual = np.sqrt(np.mean(np.sum(dyn.residual_force[:, chain] ** 2, axis=-1), axis=-1))
        cost = np.sum(1.0 + transition_costs(dyn).g[:, lead:lead + count + 1] / threshold, axis=-1)
        depth = evaluator.contact.depth(dyn.soles[:, chain]).max(axis=-1)  # (N, k + 2, 2) m below the planted height
        return velocity_jumps(dyn)[:, chain], unborne, residual, cost, depth, dyn.planted[:, lead].any(axis=-1)

    jumps, unborne, held, _, depth, down = figures(batch([inserted]))
    band = STEP_RESIDUAL_BAND * evaluator.body.total_mass * float(np.linalg.norm(GRAVITY))
    if not unborne[0] and held[0] <= band:
        return inserted  # the floor bears the chain already
    sides = [leg.side for leg in footing.legs]
    rising = None  # the legs whose foot is in the air at s1, as the capture has it (from lead_up on)
    if lead_up is not None and lead_up.state_count:
        planted_up = evaluator.dynamics(join(lead_up, s1, after)).planted[:-1][:, sides]  # (k + 1, L, 3)
        rising = ~planted_up[-1].any(axis=-1)
    stepping = Stepping.of_gap(evaluator.body, footing.legs, take(lead_in, lead - 1), s0, s1, evaluator.contact,
                               landing=~down[0, sides], after=take(after, 0), rising=rising)
    if not stepping.moves.any():
        return inserted
    steppings = [stepping]
    if follow_on is not None and follow_on.state_count and stepping.landing.any():
        # a foot in the air at s0 may come down as the capture brings it down: flat, heel and ball planted
        planted = evaluator.dynamics(join(lead_in, s0, follow_on)).planted[lead + 1:]
        landed = stepping.landed(follow_on, planted[:, sides, :2].all(axis=-1))
        steppings += [landed] if landed is not None else []
    if rising is not None:
        # a foot in the air at s1 may leave the floor as the capture lifts it
        steppings += [lifted for lifted in (stepper.lifted(lead_up, planted_up) for stepper in steppings)
                      if lifted is not None]
    leaving, arriving = max(jump_limit, jumps[0, :2].max()), max(jump_limit, jumps[0, -2:].max())
    deepest = np.maximum(depth[0].max(axis=0), 0.0) + STEP_DEPTH  # (2,) per foot: no deeper than the chain
    lowest = min(footing.lowest_root, s0.root_position[0, 2], s1.root_position[0, 2],
                 inserted.root_position[:, 2].min()) - STEP_CROUCH * float(stepping.length.mean())
    best, best_key = inserted, (unborne[0], np.inf, np.inf)
    for more in (0, 1):  # the fewest steps; where none of those will do, one more each
        if best is not inserted:
            break
        for stepper in steppings:
            if not stepper.orders(more):
                continue
            counts = sorted({min(int(round(stretch * (inserted.state_count + 1))) - 1,
                                 stepper.most_steps(more) * MAX_INSERTED)
                             for stretch in STEP_STRETCHES})  # a long glide's stretches all reach the cap
            for count in counts:
                variants = [v for v in stepper.variants(count, more)
                            if stepper.double_support(count, v.order) >= stepper.captured_states()]
                if not variants:
                    continue
                candidates = stepper(s0, stretched(s0, inserted, s1, count), s1, variants)
                jumps, unborne, residual, cost, depth, _ = figures(candidates)
                for n in np.flatnonzero((jumps[:, :2].max(axis=1) <= leaving) & (jumps[:, -2:].max(axis=1) <= arriving)
                                        & (residual <= STEP_SUPPORT * held[0]) & np.all(depth <= deepest, axis=(1, 2))
                                        & (candidates.root_position[..., 2].min(axis=-1) >= lowest)):
                    key = (unborne[n], np.floor(residual[n] / band), cost[n])
                    if key < best_key:
                        best, best_key = Motion(inserted.dt, candidates.root_position[n], candidates.rotation[n]), key
    return best


def _still_arrives(g_new: np.ndarray, jumps_new: np.ndarray, g: np.ndarray, jumps: np.ndarray, threshold: float,
                   jump_limit: float, effort: float = 1.0) -> bool:
    """Whether a changed chain (its :func:`chain_figures`) still arrives at s1 within ``jump_limit``
    or no more abruptly than before, with a last transition as natural (within ``threshold``, or
    no costlier than before, times ``effort``), and costs in all at most one natural transition's
    worth more, or ``effort`` times as much."""
    return jumps_new[-1] <= max(jump_limit, jumps[-1]) and g_new[-1] <= effort * max(threshold, g[-1]) \
        and g_new.sum() <= max(g.sum() + threshold, effort * g.sum())
