"""The whole method on one request: identify, complement, compose, then adapt to each character.

Placement of the source (docs/MODEL.md): the capture's floor plane is levelled (each state's root
height is corrected by the plane's rise under it), then the source is turned about the vertical
and moved on the ground so that its first state stands where I stands, facing where I faces. The
target motion's floor is level, at the height of the source's floor under I. Then the source is
bent toward G (:func:`bend_toward`): a walk captured a few degrees off the way I faces is steered
so that it passes as near G as it can, rather than gliding to G at its end.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..body import Body
from ..contact import ContactModel, sole_positions
from ..costs import transition_costs
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..parts import proportions_note
from .adapt import adapt
from .complement import DEFAULT_BUDGET, Footing, Pace, complement
from .compose import Composition, compose
from .identify import Identification, StageError, identify
from .legs import sole_depth
from .quality import quality, range_of_motion
from .states import bend, bent_ground_path, heading, join, offset_in_world, take, turn_and_move
from .transitions import Evaluator, hold_ends, natural_jump, natural_threshold

GOAL_REACH = 1.0  # m: how far beyond the source's own path a goal may lie
GOAL_LIFT = 0.05   # m: how far an offset may raise or lower G (held at rest, it stands on the floor;
                   # a sole point this high still bears weight: ContactModel.height_off)
LEAD_IN = 30      # states of M_R before S** whose contacts say which of its feet are down (hysteresis)
FOLLOW_ON = 15    # states of the source after S** and before S*: where a foot in the air there comes down
                  # (:meth:`.steps.Stepping.landed`) or went up (:meth:`.steps.Stepping.lifted`)
BEND_LIMIT = np.radians(30.0)  # the most the source is bent toward G
BEND_PER_STATE = 2e-3  # rad: a planted foot half a metre from the root slides at most 1 mm a state
BEND_STEPS = 241       # bends tried from -limit to +limit (a quarter of a degree apart at 30 degrees)
BEND_COARSE = 16       # every 16th of them first, then halving (BEND_STEPS - 1 is a multiple of it)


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
    identification: Identification
    complements: tuple | None = None
    composition: Composition | None = None
    state_cost: np.ndarray | None = None
    adapted: dict = field(default_factory=dict)   # character -> Motion
    report: dict = field(default_factory=dict)


def level_and_place(body: Body, source: Motion, source_contact: ContactModel, start: Motion) -> tuple:
    """The source levelled and placed at I (see the module docstring), and the target floor."""
    xy = source.root_position[:, :2]
    rise = source_contact.floor_height(xy) - source_contact.floor_height(start.root_position[0, :2])
    levelled = Motion(source.dt, source.root_position - np.stack((0 * rise, 0 * rise, rise), -1), source.rotation)
    yaw = float(heading(body, take(start, 0))[0] - heading(body, take(levelled, 0))[0])
    pivot = levelled.root_position[0].copy()
    shift = np.array([*(start.root_position[0, :2] - pivot[:2]), 0.0])
    placed = turn_and_move(body, levelled, yaw, pivot, shift)
    floor = float(source_contact.floor_height(start.root_position[0, :2]))
    return placed, replace(source_contact, floor=floor, slope=np.zeros(2))


def nearest_bend(path: np.ndarray, goal: np.ndarray) -> tuple:
    """``(yaw, distance)``: the bend (rad) of a ground path ``path (T, 2)`` m (see :func:`bend_toward`)
    that brings it nearest ``goal (2,)``, and how near (m; to the path between its states too).
    Bends from -limit to +limit are tried (:data:`BEND_STEPS`); of those within 1 mm of the
    nearest, the least.

    The answer is that of trying every bend on the whole path, found with less work (the motion
    library bends every clip it ranks). A bend of y moves state t by at most y L_t, where L_t, m per
    rad, is the length of the path up to t weighted by the ramp, up to the state nearest G, and
    beyond it (where the path only turns about that state) L there plus the distance from there.
    So only the segments that some bend could bring within 1 mm of the unbent path's distance
    count, and a path's distance changes by at most the largest of their L per rad: every
    :data:`BEND_COARSE`-th bend is tried first, then, halving the spacing, the bends around those
    that could still come within 1 mm of the nearest found."""
    ramp = bend_ramp(path, goal)
    limit = min(BEND_LIMIT, BEND_PER_STATE / max(np.diff(ramp).max(initial=0.0), 1e-12))
    half = BEND_STEPS // 2
    yaws = limit * np.arange(-half, half + 1) / half  # 0 exactly among them
    z, target = path[:, 0] + 1j * path[:, 1], goal[0] + 1j * goal[1]
    steps = np.abs(np.diff(z))
    pivot = int(np.argmax(ramp >= 1.0)) if ramp[-1] >= 1.0 else len(z) - 1  # where the whole bend is taken
    sensitivity = np.concatenate(([0.0], np.cumsum(ramp[1:] * steps)))  # L_t
    sensitivity[pivot:] = sensitivity[pivot] + np.abs(z[pivot:] - z[pivot])
    margin = _distance(z, target) + 1e-3 + steps.max(initial=0.0)
    reachable = np.abs(z - target) - limit * sensitivity <= margin  # (T,) states some bend could bring near
    segments = np.flatnonzero(reachable[:-1] | reachable[1:]) if len(z) > 1 else np.zeros(0, int)
    if not segments.size:  # one state
        return 0.0, float(np.abs(z[0] - target))
    z = z[:segments[-1] + 2]
    slope = float(np.maximum(sensitivity[segments], sensitivity[segments + 1]).max())  # m per rad, at most
    distance = np.full(len(yaws), np.inf)  # of each bend tried (inf: not tried)

    def measure(index: np.ndarray) -> None:
        index = index[np.isinf(distance[index])]
        bent = bent_ground_path(z, yaws[index, None] * ramp[:len(z)])
        distance[index] = _segments_distance(bent[:, segments], bent[:, segments + 1], target)

    spacing = BEND_COARSE
    points = np.arange(0, len(yaws), spacing)
    measure(points)
    while spacing > 1:  # every bend that could come within 1 mm of the nearest is within spacing / 2 of a point
        reach = slope * 0.5 * spacing * (yaws[1] - yaws[0])
        kept = points[distance[points] - reach <= distance.min() + 1e-3]
        spacing //= 2
        points = np.unique(np.clip(kept[:, None] + np.array([-spacing, 0, spacing]), 0, len(yaws) - 1))
        measure(points)
    near = distance <= distance.min() + 1e-3
    best = int(np.argmin(np.where(near, np.abs(yaws), np.inf)))
    return float(yaws[best]), float(distance[best])


def bend_ramp(path: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``(T,)`` how much of the bend each state of a ground path ``path (T, 2)`` takes: from 0 at its
    first state, linearly, to all of it at the state nearest ``goal (2,)``, and all of it beyond."""
    nearest = int(np.argmin(np.linalg.norm(path - goal, axis=-1)))
    return np.clip(np.arange(len(path)) / max(nearest, 1), 0.0, 1.0) if nearest else np.zeros(len(path))


def path_distance(points: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``(...)`` m: how near ``goal (2,)`` the ground paths through ``points (..., T, 2)`` pass
    (between their states too)."""
    return _distance(points[..., 0] + 1j * points[..., 1], goal[0] + 1j * goal[1])


def _distance(z: np.ndarray, target: complex) -> np.ndarray:
    """:func:`path_distance` of ground paths as complex numbers ``z (..., T)`` (x + iy, m)."""
    if z.shape[-1] < 2:
        return np.abs(z[..., 0] - target)
    return _segments_distance(z[..., :-1], z[..., 1:], target)


def _segments_distance(a: np.ndarray, b: np.ndarray, target: complex) -> np.ndarray:
    """``(...)`` m: how near ``target`` the segments from ``a`` to ``b`` (complex, ``(..., n)``) pass."""
    ab, to = b - a, target - a
    t = np.clip((to.real * ab.real + to.imag * ab.imag) / np.maximum(ab.real ** 2 + ab.imag ** 2, 1e-18), 0.0, 1.0)
    return np.abs(to - t * ab).min(axis=-1)


def bend_toward(body: Body, placed: Motion, goal: Motion) -> tuple:
    """``(motion, yaw)``: the placed source bent toward G, and by how much (rad).

    The source turns about the vertical progressively, linearly in its states, from 0 at its first
    state (which still stands at I) to ``yaw`` at the state where it passes nearest G
    (:func:`bend_ramp`), each state about its own root, and its path bends to match
    (:func:`states.bend`). ``yaw`` brings the path nearest G (:func:`nearest_bend`), within
    :data:`BEND_LIMIT` and :data:`BEND_PER_STATE` per state (turning a tenth of a degree a state, a
    walk's planted feet slide by under a millimetre). A path that already passes through G is not
    bent.
    """
    path, target = placed.root_position[:, :2], goal.root_position[0, :2]
    yaw, _ = nearest_bend(path, target)
    if yaw == 0.0:
        return placed, 0.0
    return bend(body, placed, yaw * bend_ramp(path, target)), yaw


def generate(standard: Body, source: Motion, source_contact: ContactModel, start: Motion, goal: Motion,
             characters: dict, *, source_frames: np.ndarray | None = None, budget: int = DEFAULT_BUDGET,
             stop_after: str = "adapt", progress=None) -> Generation:
    """Run the stages up to ``stop_after`` (one of :data:`STAGES`).

    ``characters`` maps names to bodies (same geometry, other presets); ``progress(fraction,
    label)`` is called between stages.
    """
    if stop_after not in STAGES:
        raise ValueError(f"unknown stage '{stop_after}' (stages: {', '.join(STAGES)})")
    last = STAGES.index(stop_after)
    tick = progress or (lambda fraction, label: None)
    seconds = {}
    clock = time.perf_counter()
    if source.state_count < 4:
        raise StageError(f"the source has {source.state_count} states; at least 4 are needed (1 < i < j < f)")
    placed, contact = level_and_place(standard, source, source_contact, start)
    straight = float(path_distance(placed.root_position[:, :2], goal.root_position[0, :2]))
    placed, bent_by = bend_toward(standard, placed, goal)
    path = np.linalg.norm(placed.root_position[:, :2] - start.root_position[0, :2], axis=-1)
    nearest = float(path_distance(placed.root_position[:, :2], goal.root_position[0, :2]))
    if nearest > GOAL_REACH:
        raise StageError(f"the goal is {nearest:.1f} m from anywhere the source goes (it reaches "
                         f"{path.max():.1f} m from the start); choose a goal within {GOAL_REACH:g} m of its path")
    notes = airborne_notes(standard, contact, start, goal)
    evaluator = Evaluator(standard, contact)
    source_dynamics = evaluator.dynamics(placed)  # once: the threshold, the pace and the jumps come from it
    threshold = natural_threshold(transition_costs(source_dynamics).g)
    jump_limit = natural_jump(source_dynamics)
    ident = identify(evaluator, placed, start, goal)
    seconds["identify"] = time.perf_counter() - clock
    frames = source_frames if source_frames is not None else np.arange(source.state_count)
    i, j = ident.s_star, ident.s_star_star
    report = {
        "placement": {"bend_deg": float(np.degrees(bent_by)), "goal_distance_m": {"straight": straight,
                                                                                  "bent": nearest}},
        "identify": {"s_star": float(frames[i]), "s_star_star": float(frames[j]),
                     "s_star_state": i, "s_star_star_state": j,
                     "h_start": float(ident.h_start[i]), "h_goal": float(ident.h_goal[j])},
        "lengths": {"M_S": source.state_count, "M_R": j - i + 1},
        "seconds": seconds,
        "notes": notes,
    }
    generation = Generation(placed, contact, threshold, ident, report=report)
    tick(0.1, "identify")
    if last == 0:
        return generation

    clock = time.perf_counter()
    i, j = ident.s_star, ident.s_star_star
    pace = Pace.of(placed, source_dynamics.kinematics.joint_step)
    footing = Footing.of(standard, placed)
    c0 = complement(evaluator, start, start, take(placed, i), take(placed, i + 1), threshold, pace, budget=budget,
                    jump_limit=jump_limit, footing=footing, lead_up=take(placed, np.arange(max(0, i - FOLLOW_ON), i)))
    c1 = complement(evaluator, take(placed, j - 1), take(placed, j), goal, goal, threshold, pace, budget=budget,
                    jump_limit=jump_limit, footing=footing,
                    lead_in=take(placed, np.arange(max(i, j - LEAD_IN), j)),
                    follow_on=take(placed, np.arange(j + 1, min(j + 1 + FOLLOW_ON, placed.state_count))))
    seconds["complement"] = time.perf_counter() - clock
    generation.complements = (c0, c1)
    report["lengths"].update({"M_C0": c0.states.state_count, "M_C1": c1.states.state_count})
    report["search"] = {"expanded": [c0.expanded, c1.expanded],
                        "gap_cost_before": [c0.gap_cost_before, c1.gap_cost_before],
                        "gap_cost_after": [c0.gap_cost_after, c1.gap_cost_after], "budget": budget}
    tick(0.5, "complement")
    if last == 1:
        return generation

    clock = time.perf_counter()
    composition = compose(start, c0.states, placed, i, j, c1.states, goal)
    seconds["compose"] = time.perf_counter() - clock
    generation.composition = composition
    motion = composition.motion
    costs = evaluator.costs(hold_ends(motion))
    generation.state_cost = np.concatenate(([0.0], costs.g[0, 1:-1]))
    report["lengths"]["M_T"] = motion.state_count
    report["costs"] = {"g": float(costs.g.sum()), "h": float(costs.h.sum()),
                       "h_over_g": float(costs.h.sum() / max(costs.g.sum(), 1e-30)), "natural_threshold": threshold}
    tick(0.6, "compose")
    if last == 2:
        return generation

    seconds["adapt"] = {}
    report["quality"], report["range_of_motion"], report["adaptation"] = {}, {}, {}
    report["notes"] += [note for note in (proportions_note(body.preset) for body in characters.values()) if note]
    for done, (name, body) in enumerate(characters.items()):
        clock = time.perf_counter()
        if name == "standard" and body is standard:
            adapted = motion
        else:
            adaptation = adapt(evaluator, Evaluator(body, contact), motion, junctions=composition.junctions,
                               jump_limit=jump_limit)
            adapted = adaptation.motion
            report["adaptation"][name] = adaptation.summary()
        seconds["adapt"][name] = time.perf_counter() - clock
        generation.adapted[name] = adapted
        dyn = Evaluator(body, contact).dynamics(hold_ends(adapted))
        report["quality"][name] = quality(body, dyn, adapted, goal, composition.junctions, jump_limit)
        report["range_of_motion"][name] = range_of_motion(body, adapted)
        tick(0.6 + 0.4 * (done + 1) / max(len(characters), 1), f"adapt {name}")
    return generation



def rest_state(body: Body, contact: ContactModel, at: np.ndarray, dt: float) -> Motion:
    """The rest pose as a state (of a motion ``dt`` s a state): root above ``at`` (3,)
    horizontally, soles on the floor."""
    rotation = np.zeros((1, body.segment_count, 4))
    rotation[..., 0] = 1.0
    state = Motion(1.0, np.array([[at[0], at[1], 0.0]]), rotation)
    _, frames, position = forward_kinematics(body, state)
    soles = sole_positions(body, position, frames)[0]
    lift = float(np.max(contact.depth(soles)))
    return Motion(dt, state.root_position + [0.0, 0.0, lift], rotation)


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


def check_goal_offset(offset) -> None:
    """Refuse (:class:`StageError`) an offset ``(right, forward, up)`` m whose up would hold G off the
    floor: G is held at rest, so it stands on the floor (which is level, see the module docstring)."""
    up = float(offset[2])
    if abs(up) > GOAL_LIFT:
        raise StageError(f"a goal offset of {up:g} m up would hold G {abs(up):g} m {'above' if up > 0 else 'below'} "
                         f"the floor, but G stands at rest on it: keep up within {GOAL_LIFT:g} m (the offset is "
                         f"right, forward, up: 3 m ahead is 0,3,0)")


def _root_above_soles(body: Body, state: Motion) -> float:
    """m: how high the root of ``state``'s first state is above its lowest sole point."""
    _, frames, position = forward_kinematics(body, take(state, 0))
    return float(state.root_position[0, 2] - sole_positions(body, position, frames)[0, ..., 2].min())


def goal_from_offset(body: Body, start: Motion, offset, pose: Motion | None = None) -> Motion:
    """G: ``pose`` (default: I's) with its root at I's moved by ``offset`` = (right, forward, up) m,
    relative to the direction I faces, and raised or lowered so that its lowest sole point is where
    I's is (plus the up): a crouching or tiptoeing pose stands on the floor as I does. An up beyond
    :data:`GOAL_LIFT` is refused (:func:`check_goal_offset`)."""
    check_goal_offset(offset)
    pose = start if pose is None else pose
    yaw = float(heading(body, take(start, 0))[0])
    root = start.root_position[:1] + offset_in_world(yaw, offset)
    root[0, 2] += _root_above_soles(body, pose) - _root_above_soles(body, start)
    return Motion(start.dt, root, pose.rotation[:1].copy())
