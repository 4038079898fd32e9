"""A gap of the target motion, in its context, and what a chain inserted into it is held to.

A :class:`Gap` is the pair (s0, s1) the complement fills (the start I and S*, or S** and the goal G)
with what is around it: the states just outside it, the natural threshold and junction limit the
source sets, and, where the feet are looked after, the source's legs and what the capture does
with the feet just after s0 and just before s1. It is built once per gap; what the repairs read of
it (the footholds at its ends, the capture's touchdown and take-off) is read from it once, when
first needed.

A chain is measured in the gap (:class:`Figures`), and :class:`Admissibility` holds every rule a
changed chain is held to against the chain it would replace: how abruptly it leaves s0 and
arrives at s1, what it may cost, how much force nothing bears, how deep its feet and how low its
root may go. :func:`best_admissible` picks, of the candidates a repair proposes, the one that
complement keeps.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from ..body import Body
from ..costs import transition_costs
from ..kinematics import forward_kinematics
from ..motion import Motion
from .legs import legs_of
from .states import batch, join, take
from .steps import GapEnds, Stepping, Takeoff, touchdowns
from .transitions import Evaluator, velocity_jumps

MAX_INSERTED = 90          # the most states the search inserts into a gap (and a stepping chain per step)
FOOTING_STATES = 256       # the source's knees are read from this many states spread over it
STEP_SUPPORT = 0.5         # a stepping chain's RMS residual force: at most this share of the chain's
STEP_DEPTH = 0.005         # m: how much deeper than the chain a stepping chain's soles may go (capture scatter)
STEP_CROUCH = 0.05         # of a leg's length: how much lower a stepping chain's root may go than the source's
FLOOR_EFFORT = 1.1         # a chain lifted out of the floor may cost this many times its g (last transition, all)


@dataclass(frozen=True)
class Footing:
    """What keeps inserted states' feet on the floor, taken from the source: its legs (which way
    each knee bends, :func:`~.legs.legs_of`), how abruptly its root's height changes pace (95th
    percentile of the change of its vertical velocity at a state, m/s) and how low its root ever
    goes (m, world z: a stepping chain crouches no lower, :meth:`Admissibility.no_lower`)."""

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
class Figures:
    """What the rules read of a chain s0, x_1 ... x_k, s1, or of a batch ``(N, ...)`` of them.

    Attributes:
        jumps: ``(..., k + 2)`` rad/s, the largest change of joint angular velocity at s0, at each
            inserted state and at s1 (:func:`~.transitions.velocity_jumps`).
        g: ``(..., k + 1)`` each transition's cost (:func:`chain_figures`), or None.
        unborne, residual, path_cost, depth, down, lowest_root: what :meth:`Gap.support` measures,
            or None.
    """

    jumps: np.ndarray
    g: np.ndarray | None = None
    unborne: np.ndarray | None = None
    residual: np.ndarray | None = None
    path_cost: np.ndarray | None = None
    depth: np.ndarray | None = None
    down: np.ndarray | None = None
    lowest_root: np.ndarray | None = None

    def row(self, n: int) -> "Figures":
        """The figures of the batch's chain ``n``."""
        return self.each(lambda value: value[n])

    def each(self, pick) -> "Figures":
        """The figures with ``pick`` applied to each one measured."""
        return Figures(**{f.name: None if getattr(self, f.name) is None else pick(getattr(self, f.name))
                          for f in fields(self)})


@dataclass(frozen=True)
class Chain:
    """Inserted states ``(k)`` (or a batch of chains, ``(N, k)``) and their :class:`Figures`."""

    states: Motion
    figures: Figures

    def row(self, n: int) -> "Chain":
        """The batch's chain ``n``."""
        return Chain(Motion(self.states.dt, self.states.root_position[n], self.states.rotation[n]),
                     self.figures.row(n))

    def batched(self) -> "Chain":
        """A single chain as a batch of one."""
        return Chain(Motion(self.states.dt, self.states.root_position[None], self.states.rotation[None]),
                     self.figures.each(lambda value: value[None]))


def chain_figures(evaluator: Evaluator, before: Motion, s0: Motion, inserted: Motion, s1: Motion,
                  after: Motion) -> tuple:
    """``(g (k+1,), jumps (k+2,))`` of the chain s0 -> inserted ... -> s1 in context: each
    transition's cost, and the largest change of joint angular velocity (rad/s,
    :func:`~.transitions.velocity_jumps`) at s0, at each inserted state and at s1."""
    chain = join(before, s0, inserted, s1, after) if inserted.state_count else join(before, s0, s1, after)
    costs, jumps = evaluator.costs_and_jumps(chain)
    return costs.g[0, 1:-1], jumps[0, 1:-1]


@dataclass(frozen=True)
class Gap:
    """A gap (s0, s1) in its context: what the complement fills and what it is held to there.

    Attributes:
        evaluator: the costs on the standard character and the target floor.
        before: the state before s0; after: the state after s1 (context for accelerations).
        s0, s1: the gap's ends (single states).
        threshold: tau, the natural threshold of a transition's cost g.
        jump_limit: rad/s, the most a joint's angular velocity may change at a junction (inf: no limit).
        footing: the source's legs and root (:class:`Footing`); None leaves the feet as the search
            puts them (no stepping, no lifting out of the floor).
        lead_in: the states of the whole motion before s0, ending with ``before``: their contacts say
            which of s0's feet are down (default: ``before`` alone).
        follow_on: the source's states after s0: where a foot in the air at s0 comes down.
        lead_up: the source's states before s1: where a foot in the air at s1 went up.
    """

    evaluator: Evaluator
    before: Motion
    s0: Motion
    s1: Motion
    after: Motion
    threshold: float
    jump_limit: float = np.inf
    footing: Footing | None = None
    lead_in: Motion | None = None
    follow_on: Motion | None = None
    lead_up: Motion | None = None

    def chain(self, inserted: Motion) -> Chain:
        """The inserted states and their figures g and jumps in the gap (:func:`chain_figures`)."""
        g, jumps = chain_figures(self.evaluator, self.before, self.s0, inserted, self.s1, self.after)
        return Chain(inserted, Figures(jumps, g))

    def support(self, states: Motion) -> Figures:
        """How the floor bears a batch of chains ``(N, k)``, their contacts detected from
        :attr:`lead_in` on (so that a foot down at s0 stays down): junction jumps ``(N, k + 2)`` at
        s0 ... s1, how many of those states no foot bears (``unborne``, ``(N,)``), their RMS
        residual force (``(N,)`` N), the path cost (``(N,)``, sum of ``1 + g / threshold``), each
        foot's depth below its planted height ``(N, k + 2, 2)`` m, which feet are down at s0
        (``down``, ``(N, 2)``) and the root's lowest height over the inserted states (``(N,)`` m)."""
        lead_in = self.leading
        lead, count = lead_in.state_count, states.state_count
        chains = (join(lead_in, self.s0, Motion(states.dt, root, rotation), self.s1, self.after)
                  for root, rotation in zip(states.root_position, states.rotation))
        dyn = self.evaluator.dynamics(batch(chains))
        chain = slice(lead, lead + count + 2)
        unborne = np.sum(~dyn.planted[:, chain].any(axis=(-1, -2)), axis=-1)
        residual = np.sqrt(np.mean(np.sum(dyn.residual_force[:, chain] ** 2, axis=-1), axis=-1))
        cost = np.sum(1.0 + transition_costs(dyn).g[:, lead:lead + count + 1] / self.threshold, axis=-1)
        depth = self.evaluator.contact.depth(dyn.soles[:, chain]).max(axis=-1)  # (N, k + 2, 2) m below planted
        lowest_root = np.min(states.root_position[..., 2], axis=-1, initial=np.inf)  # a chain of no states: inf
        return Figures(velocity_jumps(dyn)[:, chain], unborne=unborne, residual=residual, path_cost=cost, depth=depth,
                       down=dyn.planted[:, lead].any(axis=-1), lowest_root=lowest_root)

    @property
    def leading(self) -> Motion:
        """The states before s0 whose contacts say which of its feet are down: :attr:`lead_in`, or
        :attr:`before` alone."""
        return self.before if self.lead_in is None else self.lead_in

    @cached_property
    def lead_up_planted(self) -> np.ndarray | None:
        """``(k + 1, L, 3)`` which sole points of the legs are on the floor over :attr:`lead_up` and
        at s1, as the capture has them (None without a lead-up)."""
        if self.lead_up is None or not self.lead_up.state_count:
            return None
        sides = [leg.side for leg in self.footing.legs]
        return self.evaluator.dynamics(join(self.lead_up, self.s1, self.after)).planted[:-1][:, sides]

    @cached_property
    def ends(self) -> GapEnds:
        """The footholds and the body's motion at the gap's ends (:class:`~.steps.GapEnds`), the feet
        in the air at s1 as the capture has them."""
        planted = self.lead_up_planted
        before = take(self.leading, self.leading.state_count - 1)
        return GapEnds.of(self.evaluator.body, self.footing.legs, before, self.s0, self.s1,
                          self.evaluator.contact, after=take(self.after, 0),
                          rising=None if planted is None else ~planted[-1].any(axis=-1))

    @cached_property
    def touchdown(self) -> tuple | None:
        """Per leg, the capture's own landing after s0 (:func:`~.steps.touchdowns`: flat, heel and
        ball planted), or None without a follow-on."""
        if self.follow_on is None or not self.follow_on.state_count:
            return None
        sides = [leg.side for leg in self.footing.legs]
        dyn = self.evaluator.dynamics(join(self.leading, self.s0, self.follow_on))
        planted = dyn.planted[self.leading.state_count + 1:]
        return touchdowns(self.evaluator.body, self.footing.legs, self.follow_on, planted[:, sides, :2].all(axis=-1))

    @cached_property
    def takeoff(self) -> Takeoff | None:
        """The capture's own take-off before s1 of the feet in the air there
        (:meth:`~.steps.Takeoff.of`), or None."""
        planted = self.lead_up_planted
        return None if planted is None else Takeoff.of(self.evaluator.body, self.footing.legs, self.lead_up, planted)

    def steppings(self, landing: np.ndarray) -> list:
        """The ways the gap's feet may step (:class:`~.steps.Stepping`), the feet of ``landing`` in
        the air at s0: from the ends' footholds; a foot in the air at s0 coming down as the capture
        brings it down; a foot in the air at s1 going up as the capture lifts it; both. None where
        no foot must move between the ends' footholds."""
        first = Stepping.of(self.ends, landing)
        if not first.moves.any():
            return []
        downs = [None] + ([self.touchdown] if landing.any() and self.touchdown is not None else [])
        ups = [None] + ([self.takeoff] if self.takeoff is not None else [])
        found = (Stepping.of(self.ends, landing, down, up) for up in ups for down in downs
                 if down is not None or up is not None)
        return [first] + [stepping for stepping in found if stepping is not None]


@dataclass(frozen=True)
class Admissibility:
    """The rules a changed chain is held to against the chain it would replace (``base``), in one
    gap. Each repair holds its candidates to some of them (:mod:`.repairs`), measured as the base
    is; a rule takes a candidate's figures, or a batch's, and says which pass.

    - Junctions: a chain leaves s0 (s0 and the first inserted state are junctions) and arrives at
      s1 within the gap's limit or no more abruptly than the base (:meth:`leaves`,
      :meth:`arrives`), or, easing, more smoothly than the base (:meth:`leaves_smoother`).
    - Cost: no more than the base (:meth:`costs_no_more`), or (:meth:`costs_within`) a last
      transition as natural (within the threshold, or no costlier than the base's) and in all at
      most one natural transition's worth more, each allowing ``effort`` times the base.
    - Support: an RMS residual force at most :data:`STEP_SUPPORT` of the base's (:meth:`supported`).
    - Depth: no foot deeper below its planted height than the base's feet go (or the floor), and
      :data:`STEP_DEPTH` (:meth:`no_deeper`).
    - Crouch: the root no more than :data:`STEP_CROUCH` of a leg lower than the source's lowest,
      the gap's ends or the base go (:meth:`no_lower`): a lunge the capture never makes.
    """

    gap: Gap
    base: Chain

    def leaves(self, jumps: np.ndarray) -> np.ndarray:
        """Within the limit or no more abruptly than the base, at s0 and the first inserted state."""
        return np.max(jumps[..., :2], axis=-1) <= max(self.gap.jump_limit, self.base.figures.jumps[:2].max())

    def leaves_smoother(self, jumps: np.ndarray) -> np.ndarray:
        """More smoothly than the base, at s0 and the first inserted state."""
        return np.max(jumps[..., :2], axis=-1) < self.base.figures.jumps[:2].max()

    def arrives(self, jumps: np.ndarray, states: int = 1) -> np.ndarray:
        """Within the limit or no more abruptly than the base, at s1 (``states`` = 1) or at the last
        inserted state too (2)."""
        return np.max(jumps[..., -states:], axis=-1) <= max(self.gap.jump_limit,
                                                              self.base.figures.jumps[-states:].max())

    def costs_no_more(self, g: np.ndarray) -> np.ndarray:
        """In all, no more than the base."""
        return np.sum(g, axis=-1) <= self.base.figures.g.sum()

    def costs_within(self, g: np.ndarray, effort: float = 1.0) -> np.ndarray:
        """A last transition within the threshold or no costlier than the base's, and in all at most
        one threshold more than the base; each allowing ``effort`` times the base."""
        base, threshold = self.base.figures.g, self.gap.threshold
        return (g[..., -1] <= effort * max(threshold, base[-1])) \
            & (np.sum(g, axis=-1) <= max(base.sum() + threshold, effort * base.sum()))

    def supported(self, residual: np.ndarray) -> np.ndarray:
        """An RMS residual force at most :data:`STEP_SUPPORT` of the base's."""
        return residual <= STEP_SUPPORT * self.base.figures.residual

    def no_deeper(self, depth: np.ndarray) -> np.ndarray:
        """No foot deeper below its planted height (``depth (..., k + 2, 2)`` m) than the base's foot
        goes, or its planted height, and :data:`STEP_DEPTH` (capture scatter)."""
        deepest = np.maximum(self.base.figures.depth.max(axis=0), 0.0) + STEP_DEPTH  # (2,) per foot
        return np.all(depth <= deepest, axis=(-2, -1))

    def no_lower(self, lowest_root: np.ndarray) -> np.ndarray:
        """The root's lowest height (m) no more than :data:`STEP_CROUCH` of a leg's length lower
        than the lowest of the source (:attr:`Footing.lowest_root`), the gap's ends and the base."""
        gap = self.gap
        lowest = min(gap.footing.lowest_root, gap.s0.root_position[0, 2], gap.s1.root_position[0, 2],
                     self.base.figures.lowest_root) - STEP_CROUCH * float(gap.ends.length.mean())
        return lowest_root >= lowest


def best_admissible(tiers, admits, rank=None, base_rank=None) -> Chain | None:
    """The best admissible candidate of the first tier that has one, or None.

    ``tiers`` yields, tier by tier, candidate batches (:class:`Chain` of ``(N, k)`` states), each
    made only when it is reached; ``admits(figures) -> (N,) bool`` holds them to their rules.
    Without ``rank``, the first admissible candidate is the best (a repair proposes its candidates
    best first); with one, ``rank(figures, n)`` orders them (lower first, the earlier of equals),
    and a candidate counts only if it ranks before ``base_rank``, the chain as it is.
    """
    for tier in tiers:
        best, best_key = None, base_rank
        for candidates in tier:
            for n in np.flatnonzero(admits(candidates.figures)):
                if rank is None:
                    return candidates.row(n)
                key = rank(candidates.figures, n)
                if key < best_key:
                    best, best_key = candidates.row(n), key
        if best is not None:
            return best
    return None
