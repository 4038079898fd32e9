"""The whole method on one request: place the source, identify, complement, compose, then adapt
to each character.

The source is placed at I and bent toward G first (:mod:`placement`); a goal farther than
:data:`placement.GOAL_REACH` from its path is refused. Every stage then works in that placement.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..body import Body
from ..contact import ContactModel
from ..costs import transition_costs
from ..errors import StageError
from ..motion import Motion
from ..options import SEARCH_BUDGET
from ..stepping import Step, drive
from ..report import Adaptation, Costs, GoalDistance, Identified, Lengths, Placement, Quality, Report, Search, Seconds
# check_goal_offset, goal_from_offset and rest_state are re-exported ("x as x") for cli.py and
# blender/pipeline.py, which import them from here, until they import them from placement (issue 21)
from ..placement import GOAL_REACH, bend_toward, level_and_place, path_distance
from ..placement import check_goal_offset as check_goal_offset, goal_from_offset as goal_from_offset
from ..placement import rest_state as rest_state
from .adapt import adapt
from .complement import Pace, complement
from .compose import Composition, compose
from .gap import Footing, Gap
from .identify import Identification, identify
from .legs import sole_depth
from .quality import quality, range_of_motion
from .states import join, take
from .transitions import Evaluator, hold_ends, natural_jump, natural_threshold

LEAD_IN = 30      # states of M_R before S** whose contacts say which of its feet are down (hysteresis)
FOLLOW_ON = 15    # states of the source after S** and before S*: where a foot in the air there comes down
                  # (:attr:`.gap.Gap.touchdown`) or went up (:attr:`.gap.Gap.takeoff`)


STAGES = ("identify", "complement", "compose", "adapt")


@dataclass
class Generation:
    """Everything the stages made, for the Blender layer and the report (later stages' fields stay
    None when the run stopped early).

    Attributes:
        state_cost: ``(T,)`` g of the transition into each state of M_T (0 for I), W^2.
    """

    placed_source: Motion
    contact: ContactModel
    threshold: float
    jump_limit: float  # rad/s: the largest velocity change at a junction the source's own motion makes
    identification: Identification
    complements: tuple | None = None
    composition: Composition | None = None
    state_cost: np.ndarray | None = None
    adapted: dict = field(default_factory=dict)   # character -> Motion
    report: Report | None = None


def generate(standard: Body, source: Motion, source_contact: ContactModel, start: Motion, goal: Motion,
             characters: dict, *, source_frames: np.ndarray | None = None, budget: int = SEARCH_BUDGET,
             stop_after: str = "adapt", progress=None, reach: float = GOAL_REACH) -> Generation:
    """Run the stages up to ``stop_after`` (one of :data:`STAGES`) through: :func:`generation_steps`
    driven to its end, ``progress(fraction, label)`` called before each stage."""
    return drive(generation_steps(standard, source, source_contact, start, goal, characters,
                                  source_frames=source_frames, budget=budget, stop_after=stop_after, reach=reach),
                 progress)


def generation_steps(standard: Body, source: Motion, source_contact: ContactModel, start: Motion, goal: Motion,
                     characters: dict, *, source_frames: np.ndarray | None = None, budget: int = SEARCH_BUDGET,
                     stop_after: str = "adapt", reach: float = GOAL_REACH):
    """The stages up to ``stop_after`` (one of :data:`STAGES`) as a generator of
    :class:`stepping.Step` (one before each stage, one before each character's adapt) that returns
    the :class:`Generation`.

    ``characters`` maps names to bodies (same geometry, other presets); ``reach`` (m) is how far
    from the source's path G may lie.
    """
    if stop_after not in STAGES:
        raise ValueError(f"unknown stage '{stop_after}' (stages: {', '.join(STAGES)})")
    last = STAGES.index(stop_after)
    seconds = {}
    yield Step("identify", fraction=0.05)
    clock = time.perf_counter()
    if source.state_count < 4:
        raise StageError(f"the source has {source.state_count} states; at least 4 are needed (1 < i < j < f)")
    placed, contact = level_and_place(standard, source, source_contact, start)
    straight = float(path_distance(placed.root_position[:, :2], goal.root_position[0, :2]))
    placed, bent_by = bend_toward(standard, placed, goal)
    path = np.linalg.norm(placed.root_position[:, :2] - start.root_position[0, :2], axis=-1)
    nearest = float(path_distance(placed.root_position[:, :2], goal.root_position[0, :2]))
    if nearest > reach:
        raise StageError(f"the goal is {nearest:.1f} m from anywhere the source goes (it reaches "
                         f"{path.max():.1f} m from the start); choose a goal within {reach:.2g} m of its path")
    notes = airborne_notes(standard, contact, start, goal)
    evaluator = Evaluator(standard, contact)
    source_dynamics = evaluator.dynamics(placed)  # once: the threshold, the pace and the jumps come from it
    threshold = natural_threshold(transition_costs(source_dynamics).g)
    jump_limit = natural_jump(source_dynamics)
    ident = identify(evaluator, placed, start, goal)
    seconds["identify"] = time.perf_counter() - clock
    frames = source_frames if source_frames is not None else np.arange(source.state_count)
    i, j = ident.s_star, ident.s_star_star
    report = Report(Placement(float(np.degrees(bent_by)), GoalDistance(straight, nearest)),
                    Identified(float(frames[i]), float(frames[j]), i, j, float(ident.h_start[i]), float(ident.h_goal[j])),
                    Lengths(source.state_count, j - i + 1), Seconds(seconds["identify"]), tuple(notes))
    generation = Generation(placed, contact, threshold, jump_limit, ident, report=report)
    if last == 0:
        return generation

    yield Step("complement", fraction=0.1)
    clock = time.perf_counter()
    i, j = ident.s_star, ident.s_star_star
    pace = Pace.of(placed, source_dynamics.kinematics.joint_step)
    footing = Footing.of(standard, placed)
    gap0 = Gap(evaluator, start, start, take(placed, i), take(placed, i + 1), threshold, jump_limit, footing,
               lead_up=take(placed, np.arange(max(0, i - FOLLOW_ON), i)))
    gap1 = Gap(evaluator, take(placed, j - 1), take(placed, j), goal, goal, threshold, jump_limit, footing,
               lead_in=take(placed, np.arange(max(i, j - LEAD_IN), j)),
               follow_on=take(placed, np.arange(j + 1, min(j + 1 + FOLLOW_ON, placed.state_count))))
    c0, c1 = (complement(gap, pace, budget=budget) for gap in (gap0, gap1))
    seconds["complement"] = time.perf_counter() - clock
    generation.complements = (c0, c1)
    generation.report = report = replace(
        report, lengths=replace(report.lengths, M_C0=c0.states.state_count, M_C1=c1.states.state_count),
        search=Search((c0.expanded, c1.expanded), (c0.gap_cost_before, c1.gap_cost_before),
                      (c0.gap_cost_after, c1.gap_cost_after), budget),
        seconds=Seconds(seconds["identify"], seconds["complement"]))
    if last == 1:
        return generation

    yield Step("compose", fraction=0.5)
    clock = time.perf_counter()
    composition = compose(start, c0.states, placed, i, j, c1.states, goal)
    seconds["compose"] = time.perf_counter() - clock
    generation.composition = composition
    motion = composition.motion
    costs = evaluator.costs(hold_ends(motion))
    generation.state_cost = np.concatenate(([0.0], costs.g[0, 1:-1]))
    generation.report = report = replace(
        report, lengths=replace(report.lengths, M_T=motion.state_count),
        costs=Costs(float(costs.g.sum()), float(costs.h.sum()), float(costs.h.sum() / max(costs.g.sum(), 1e-30)),
                    threshold),
        seconds=Seconds(seconds["identify"], seconds["complement"], seconds["compose"]))
    if last == 2:
        return generation

    adapted = {}
    for done, (name, body) in enumerate(characters.items()):
        yield Step("adapt", name, 0.6 + 0.4 * done / len(characters))
        adapted[name] = adapt_to(generation, standard, body, goal, is_standard=name == "standard")
        generation.adapted[name] = adapted[name].motion
    generation.report = with_adapted(report, adapted)
    return generation


@dataclass(frozen=True)
class Adapted:
    """One character's adapt: its motion, what adaptation chose (None: the standard's M_T itself),
    its quality figures and range of motion, and the seconds it took."""

    motion: Motion
    adaptation: Adaptation | None
    quality: Quality
    range_of_motion: dict  # part -> degrees
    seconds: float


def adapt_to(generation: Generation, standard: Body, body: Body, goal: Motion, *, is_standard: bool) -> Adapted:
    """Adapt M_T (``generation.composition``, composed on ``standard``) to ``body``: the fourth
    stage for one character, and the whole of the fifth (modify: a character changed after the
    run is adapted again from the same M_T, no other stage runs)."""
    clock = time.perf_counter()
    composition, contact, jump_limit = generation.composition, generation.contact, generation.jump_limit
    motion, summary = composition.motion, None
    if not (is_standard and body is standard):
        adaptation = adapt(Evaluator(standard, contact), Evaluator(body, contact), motion,
                           junctions=composition.junctions, jump_limit=jump_limit)
        motion, summary = adaptation.motion, adaptation.summary()
    seconds = time.perf_counter() - clock
    dyn = Evaluator(body, contact).dynamics(hold_ends(motion))
    return Adapted(motion, summary, quality(body, dyn, motion, goal, composition.junctions, jump_limit),
                   range_of_motion(body, motion), seconds)


def with_adapted(report: Report, adapted: dict) -> Report:
    """``report`` with the adapt figures of ``adapted`` (character -> :class:`Adapted`) in, over
    those it holds of the same characters."""
    seconds = report.seconds
    return replace(report, quality={**(report.quality or {}), **{n: a.quality for n, a in adapted.items()}},
                   range_of_motion={**(report.range_of_motion or {}),
                                    **{n: a.range_of_motion for n, a in adapted.items()}},
                   adaptation={**(report.adaptation or {}),
                               **{n: a.adaptation for n, a in adapted.items() if a.adaptation is not None}},
                   seconds=replace(seconds, adapt={**(seconds.adapt or {}),
                                                   **{n: a.seconds for n, a in adapted.items()}}))


def airborne_notes(body: Body, contact: ContactModel, start: Motion, goal: Motion) -> list:
    """Lines for people about I and G when one has no foot on the floor (every sole point more
    than ``contact.height_on`` above its planted height: a frame of a run or a jump): nothing
    bears the body there, so the motion starts or ends in mid-air and its complement cannot step
    into it."""
    height = -sole_depth(body, contact, join(take(start, 0), take(goal, 0)))  # (2, 2) m: each foot's lowest point
    notes = []
    for label, feet, hint in (("I", height[0], "a start frame"), ("G", height[1], "a goal pose")):
        if feet.min() > contact.height_on:
            notes.append(f"{label} has no foot on the floor (its feet {100 * feet[0]:.0f} and {100 * feet[1]:.0f} cm "
                         f"above it): nothing bears the body there, so the motion {'starts' if label == 'I' else 'ends'} "
                         f"in mid-air; choose {hint} with a foot down")
    return notes
