"""Repairs of a searched chain: what the costs g cannot see, mended where the chain allows it.

The search moves the root and every joint towards s1 at once; three things an animator sees and
the loads hardly do follow from that, and a repair each mends them:

- :func:`eased`: a segment turning abruptly where the chain leaves s0 (a swinging leg sent
  straight towards the pose at s1) goes on as it came and turns over the gap instead
  (:func:`ease_departure`, inertialization).
- :func:`stepped`: feet that go from s0's footholds to s1's glide there together, neither planted,
  and only the residual force holds the body up; they step there one at a time instead
  (:mod:`.steps`), the chain taking longer.
- :func:`lifted`: a foot pushed into the floor is lifted out of it by the leg IK (:class:`Floor`).

Each proposes candidate chains from the gap (:class:`~.gap.Gap`) and the chain as it is, and
returns the best of them that :class:`~.gap.Admissibility` admits against that chain, or None.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import GRAVITY
from ..motion import Motion
from ..rotations import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from .gap import FLOOR_EFFORT, MAX_INSERTED, Admissibility, Chain, Footing, Gap, best_admissible
from .legs import lift_feet, sole_depth
from .states import batch, join
from .steps import STEP_STRETCHES, stretched
from .transitions import Evaluator

EASE_STRENGTHS = (1.0, 0.75, 0.5, 0.25)  # of the offsets that ease a chain out of s0, strongest first
EASE_MARGIN = 0.9          # easing aims a segment's velocity change at s0 at this share of the limit
FLOOR_STRENGTHS = (1.0, 0.75, 0.5, 0.25)  # of a sinking foot's lift out of the floor, strongest first
STEP_RESIDUAL_BAND = 0.05  # of the body's weight: stepping chains whose residuals are this close count as alike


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


@dataclass(frozen=True)
class Floor:
    """Keeps the feet of a gap's inserted states out of the floor: no foot deeper below its
    planted height (:func:`~.legs.sole_depth`) than ``allowed`` ``(2,)`` m, the deeper of the gap's
    two ends (0 where both are above it); a sinking foot is raised straight up by the leg IK
    (:func:`~.legs.lift_feet`: the knee bends, the foot keeps its place and turn). The search's
    successors move the root and the joints towards s1 regardless of the floor, so a chain may
    sink a foot into it, the more where s1 is lower than s0."""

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
        :attr:`~.gap.Footing.root_jump`, the excess goes on as it came and fades out over the gap.
        A stance leg then bends as the body lowers instead of all at once at s0."""
        climb_in = s0.root_position[0, 2] - before.root_position[0, 2]
        mismatch = climb_in - (states.root_position[0, 2] - s0.root_position[0, 2])  # m per state
        excess = np.sign(mismatch) * max(abs(mismatch) - EASE_MARGIN * self.footing.root_jump * s0.dt, 0.0)
        root = states.root_position.copy()
        root[:, 2] += _fade(states.state_count) * excess
        return Motion(states.dt, root, states.rotation)


def eased(gap: Gap, chain: Chain) -> Chain | None:
    """The chain eased out of s0 (:func:`ease_departure`), as strongly as :data:`EASE_STRENGTHS`
    allow: it must leave s0 more smoothly than the chain, arrive at s1 as smoothly, and cost at most
    one natural transition's worth more (:class:`~.gap.Admissibility`). None without a junction limit."""
    if not np.isfinite(gap.jump_limit):
        return None
    rules = Admissibility(gap, chain)
    candidates = (gap.chain(ease_departure(gap.before, gap.s0, chain.states, gap.jump_limit, strength)).batched()
                  for strength in EASE_STRENGTHS)
    return best_admissible([candidates], lambda figures: rules.leaves_smoother(figures.jumps)
                           & rules.arrives(figures.jumps) & rules.costs_within(figures.g))


def stepped(gap: Gap, chain: Chain) -> Chain | None:
    """The chain with the feet that must move between s0's footholds and s1's stepping there in
    turn (:class:`~.steps.Stepping`, :meth:`~.gap.Gap.steppings`), or None.

    Only a chain with states where no foot is down, or whose RMS residual force over s0 ... s1
    exceeds :data:`STEP_RESIDUAL_BAND` of the body's weight (feet sliding slowly enough to count
    as down while nothing bears the body), is stepped. It is resampled to
    :data:`~.steps.STEP_STRETCHES` times its length (two steps take longer than a glide; where each
    foot takes more steps, each is quicker), each stepping leg taking its turn first or second
    (:meth:`~.steps.Stepping.variants`), each foot taking the fewest steps that keep the stance
    within a stride; where none of those chains will do, each foot takes one more (a narrower
    stance). A stepping chain, measured as :meth:`~.gap.Gap.support` measures it, must leave s0
    and arrive at s1 (its last two states) within the limit or no more abruptly than the chain,
    bear the body (:meth:`~.gap.Admissibility.supported`), put no foot deeper and the root no lower
    than the rules allow (:meth:`~.gap.Admissibility.no_deeper`, :meth:`~.gap.Admissibility.no_lower`),
    and have no more states no foot bears. Of those, the one with the fewest such states, then the
    least residual (in bands of :data:`STEP_RESIDUAL_BAND` of the body's weight: a slower chain
    always needs a little less force), then the one the search would take (the least path cost)."""
    if gap.footing is None:
        return None
    inserted = chain.states
    base = Chain(inserted, gap.support(batch([inserted])).row(0))
    band = STEP_RESIDUAL_BAND * gap.evaluator.body.total_mass * float(np.linalg.norm(GRAVITY))
    if not base.figures.unborne and base.figures.residual <= band:
        return None  # the floor bears the chain already
    sides = [leg.side for leg in gap.footing.legs]
    steppings = gap.steppings(~base.figures.down[sides])
    rules = Admissibility(gap, base)

    def tier(more: int):  # the fewest steps (more = 0), or one more each
        for stepping in steppings:
            if not stepping.orders(more):
                continue
            counts = sorted({min(int(round(stretch * (inserted.state_count + 1))) - 1,
                                 stepping.most_steps(more) * MAX_INSERTED)
                             for stretch in STEP_STRETCHES})  # a long glide's stretches all reach the cap
            for count in counts:
                variants = [v for v in stepping.variants(count, more)
                            if stepping.double_support(count, v.order) >= stepping.captured_states()]
                if variants:
                    states = stepping(stretched(gap.s0, inserted, gap.s1, count), variants)
                    yield Chain(states, gap.support(states))

    def admits(figures):
        return rules.leaves(figures.jumps) & rules.arrives(figures.jumps, states=2) \
            & rules.supported(figures.residual) & rules.no_deeper(figures.depth) & rules.no_lower(figures.lowest_root)

    def rank(figures, n):
        return figures.unborne[n], np.floor(figures.residual[n] / band), figures.path_cost[n]

    best = best_admissible((tier(more) for more in (0, 1)), admits, rank, (base.figures.unborne, np.inf, np.inf))
    return None if best is None else gap.chain(best.states)


def lifted(gap: Gap, chain: Chain) -> Chain | None:
    """The chain with every foot it sinks into the floor lifted out of it (:class:`Floor`), the
    root's height first as it is, then eased out of s0 (:meth:`Floor.settle`), as far as
    :data:`FLOOR_STRENGTHS` allow: it must leave s0 and arrive at s1 within the limit or no more
    abruptly than the chain, and cost at most :data:`~.gap.FLOOR_EFFORT` times as much (its last
    transition and all of it: a foot through the floor is no motion, its loads no baseline to
    hold it to). None without a footing, or where no foot sinks."""
    if gap.footing is None:
        return None
    floor = Floor.of_gap(gap.evaluator, gap.footing, gap.s0, gap.s1)
    if not floor.sinks(chain.states):
        return None
    rules = Admissibility(gap, chain)
    bases = (chain.states, floor.settle(gap.before, gap.s0, chain.states))
    candidates = (gap.chain(floor(base, strength)).batched() for strength in FLOOR_STRENGTHS for base in bases)
    return best_admissible([candidates], lambda figures: rules.leaves(figures.jumps) & rules.arrives(figures.jumps)
                           & rules.costs_within(figures.g, FLOOR_EFFORT))


REPAIRS = (eased, stepped, lifted)  # in the order complement applies them
