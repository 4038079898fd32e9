"""Stage 2, complement: insert states into a gap (s0, s1) until every transition is natural.

:func:`complement` searches, refines, then applies each repair of :mod:`.repairs`, keeping the
best candidate of each that the gap's rules admit (:class:`~.gap.Admissibility`).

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
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..errors import StageError
from ..motion import Motion
from ..options import SEARCH_BUDGET
from ..rotations import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from .gap import MAX_INSERTED, Admissibility, Gap, chain_figures
from .repairs import REPAIRS
from .states import batch, interpolate, join, slerp, take
from .transitions import Evaluator

TOP_JOINTS = 2
BEAM = 256
SEARCH_WEIGHT = 3.0  # weighted A*: within 3x of the optimal path cost, and fast on running starts
PROBE_STEPS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 90)
PROBE_BATCHES = (6, 4, 3)  # PROBE_STEPS in batches of similar lengths, shortest first
REFINE_SCREEN = 0.99       # refine the segments carrying this share of the gradient's squared norm
REFINE_STEPS = tuple(np.geomspace(3e-4, 0.1, 8))  # line search, m / rad along the unit direction
REFINE_MIN_GAIN = 0.01     # stop sweeping when a sweep lowers the chain's g by less than this fraction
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


def search(evaluator: Evaluator, before: Motion, s0: Motion, s1: Motion, after: Motion, threshold: float,
           pace: Pace, *, budget: int = SEARCH_BUDGET, use_h: bool = True, steps_scale: float = 1.0,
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
      root's position (the root's position usually carries nearly all of it). Only segments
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


def complement(gap: Gap, pace: Pace, *, budget: int = SEARCH_BUDGET, refine_sweeps: int = 2) -> Complement:
    """The inserted states of ``gap``: search, refine, then each repair (:data:`~.repairs.REPAIRS`).

    A gap whose direct transition is natural already (and leaves s0 and arrives at s1 within the
    gap's junction limit, see :func:`search`) gets no states (what the search would return),
    without probing or searching. Where no chain arrives that smoothly within the budget, the
    search runs again for a natural arrival alone (``expanded`` counts both). The refined states
    replace the searched ones only if the chain costs no more with them and arrives at s1 as
    smoothly (:class:`~.gap.Admissibility`). Then each repair's best admissible candidate, if it
    has one, replaces the chain: eased out of s0, stepping in turn, lifted out of the floor.
    """
    direct = gap.chain(take(gap.s0, []))
    cost_before = float(direct.figures.g.sum())
    if cost_before <= gap.threshold and direct.figures.jumps.max() <= gap.jump_limit:
        return Complement(direct.states, 0, 1.0 + cost_before / float(gap.threshold), cost_before, cost_before)
    states, expanded, path_cost = _searched(gap, pace, budget)
    chain = gap.chain(states)
    refined = gap.chain(refine(gap.evaluator, gap.before, gap.s0, states, gap.s1, gap.after, sweeps=refine_sweeps,
                               moving=pace.moving))
    rules = Admissibility(gap, chain)
    if rules.costs_no_more(refined.figures.g) and rules.arrives(refined.figures.jumps):
        chain = refined
    for repair in REPAIRS:
        chain = repair(gap, chain) or chain
    return Complement(chain.states, expanded, path_cost, cost_before, float(chain.figures.g.sum()))


def _searched(gap: Gap, pace: Pace, budget: int) -> tuple:
    """:func:`search` on the gap, ``(states, expanded, path cost)``: its estimate scaled by the
    steps an evenly spaced chain needs (:func:`steps_by_uniform_probe`), arriving within the gap's
    junction limit, or, where no chain does within the budget, naturally alone."""
    needed = int(pace.steps(_batched(gap.s0, 1), gap.s1)[0])

    def searched(limit: float) -> tuple:
        uniform = steps_by_uniform_probe(gap.evaluator, gap.before, gap.s0, gap.s1, gap.after, gap.threshold, limit)
        # the successors take about `needed` steps (a share of what is left each), the probe `uniform`
        return search(gap.evaluator, gap.before, gap.s0, gap.s1, gap.after, gap.threshold, pace, budget=budget,
                      steps_scale=max(1.0, uniform / needed), weight=SEARCH_WEIGHT,
                      max_inserted=max(8, 2 * max(uniform, needed)), jump_limit=limit)

    try:
        return searched(gap.jump_limit)
    except SearchBudgetError as smooth:
        if not np.isfinite(gap.jump_limit):
            raise
        # The successors ease into s1 (a share of what is left each): a target that already moves
        # fast (a clip whose first frames walk, reached from the rest pose) is then reached
        # naturally, but not as smoothly.
        states, expanded, path_cost = searched(np.inf)
        return states, expanded + smooth.expanded, path_cost
