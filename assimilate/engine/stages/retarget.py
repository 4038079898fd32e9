"""Retarget: a captured motion onto another body (the animator's rig), before the stages run.

The stages, the costs and adaptation must run on the character's own body (its rig's segment
lengths and rest pose, the preset's masses), so the capture's states are first carried onto that
body:

1. **Rotations** cross as world-space changes from each body's own rest pose. A target segment's
   world rotation at a state is ``D A R0_t``: ``D = R_s R0_s^-1`` is its matched source segment's
   change from the source's rest, ``R0_t`` the target segment's rest frame, and ``A`` the rest
   alignment: the turn about the vertical that brings the target's facing onto the source's, then
   the least rotation of the segment's rest direction onto the source segment's. Each rig's rest
   is factored out and ``D`` acts in the world, so other bone rolls and axes do not matter, and a
   T-pose goes onto an A-pose. Feet and toes align about the vertical only: a foot that stands
   flat at rest stands flat where the capture's does, whatever the two feet's rest directions.
   The root (pelvis) takes the facing turn alone: both rigs stand upright at rest.
2. **Matching.** Along a class's chain (its segments from its top towards the next class: pelvis
   to lumbar, thigh to calf, ...; unmapped links skipped) each target segment takes the source's
   change at the same fraction of the chain (a spine of four bones from a capture's two). Where the
   two chains have as many segments, each pair aligns on its own directions; otherwise the chain's
   overall direction aligns. A class's segments off its chain (a capture's hip joints, a rig's
   second pelvis bone below its spine) turn with the class's top; unmapped links and classes the
   source lacks move rigidly with their parent.
3. **The root.** The hip centre travels as the source's, scaled by the legs' length ratio (hip to
   knee to ankle at rest): horizontally from the first state, vertically about the floor, as
   proportion-aware retargeters scale the pelvis. Then the root is raised or lowered by one
   amount so that the planted feet stand on the floor as the target's feet stand at rest (their
   median).
4. **Feet.** Where the capture's feet are planted, each planted sole point of the target is held
   where it stands on average over its contact, and the foot's lowest sole point at its rest
   height above the floor (a toe tip that dips at push-off lifts the foot), by the leg IK
   (:func:`legs.solve_legs`; the foot keeps its rotation): a foot does not slide for the new
   stride. Between contacts the correction passes from one foothold's to the next with minimum
   jerk, so that the swing stays smooth.

Shapes follow the engine's: ``(T, B, 4)`` quaternions w-x-y-z, ``(T, B, 3)`` m, world.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..body import ArmatureBinding, Body
from ..clip import ClipAnalysis
from ..contact import ContactModel, rest_clearance, sole_positions
from ..costs import transition_costs
from ..dynamics import inverse_dynamics
from ..kinematics import forward_kinematics
from ..motion import Motion, local_rotations
from ..rotations import matrix_to_quat, quat_between, quat_conjugate, quat_multiply, quat_normalize, quat_rotate
from .legs import ik_flexion, legs_of, solve_legs
from .states import slerp
from .steps import minimum_jerk

UP = np.array([0.0, 0.0, 1.0])
SIDES = ("l", "r")
# The class each class's chain runs towards (the first one the body has).
NEXT_CLASS = {"pelvis": ("lumbar",), "lumbar": ("thoracic",), "thoracic": ("neck", "head"), "neck": ("head",),
              **{f"{a}_{s}": (f"{b}_{s}",) for s in SIDES for a, b in
                 (("clavicle", "upperarm"), ("upperarm", "forearm"), ("forearm", "hand"), ("thigh", "calf"),
                  ("calf", "foot"), ("foot", "toe"))}}
FLAT_CLASSES = {f"{c}_{s}" for c in ("foot", "toe") for s in SIDES}  # aligned about the vertical only
MIN_AXIS = 1e-3  # m: a segment shorter than this has no direction of its own (its chain's is used)
REACH_SHARE = 0.995  # of a leg's length: the farthest a planted ankle is put from its hip (knee a little bent)
DROP_SECONDS = 0.1  # s: how far either side a lowering of the root for the legs' reach is spread


@dataclass(frozen=True)
class Retarget:
    """How motions of ``source`` go onto ``target`` (:func:`plan`).

    Attributes:
        lower, upper: ``(B_t,)`` the source segments whose changes from rest a target segment
            takes (-1: it moves rigidly with its parent), and ``blend (B_t,)`` how far from
            ``lower`` to ``upper`` (its fraction along the chain).
        alignment: ``(B_t, 4)`` the rest alignment ``A`` of each target segment.
        leg_ratio: the target's leg length over the source's (hip to knee to ankle at rest).
    """

    source: Body
    target: Body
    lower: np.ndarray
    upper: np.ndarray
    blend: np.ndarray
    alignment: np.ndarray
    leg_ratio: float


def retarget_clip(source: ClipAnalysis, target: Body, binding: ArmatureBinding) -> tuple:
    """``(ClipAnalysis, Retarget)``: the source clip's states carried onto ``target`` (bound to its rig
    by ``binding``), with the target's own dynamics and costs: what the stages start from."""
    retarget = plan(source.body, target)
    floor = source.dynamics.contact_model
    motion = carry(retarget, source.motion, floor, source.dynamics.planted)
    # the floor the feet were put on, the target's soles standing on it as at rest
    dynamics = inverse_dynamics(target, motion, replace(floor, clearance=rest_clearance(target)))
    return ClipAnalysis(target, binding, motion, source.info, dynamics, transition_costs(dynamics)), retarget


def goal_reach(retarget: Retarget, source: Motion, reach: float) -> float:
    """m: how far from the carried source's path G may lie, for the same goals as ``reach`` from the
    capture's: a shorter character's walk covers less ground, and the complement steps the rest
    (3 m ahead stays 3 m for every rig)."""
    travel = np.linalg.norm(np.diff(source.root_position[:, :2], axis=0), axis=-1).sum()
    return reach + max(0.0, 1.0 - retarget.leg_ratio) * float(travel)


def leg_length(body: Body) -> float:
    """m: hip to knee to ankle at rest, the mean of the two legs."""
    heads = body.rest_heads()
    lengths = []
    for side in SIDES:
        hip, knee, ankle = (heads[chain(body, f"{part}_{side}")[0]] for part in ("thigh", "calf", "foot"))
        lengths.append(np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee))
    return float(np.mean(lengths))


def chain(body: Body, cls: str) -> list:
    """The segments of class ``cls`` from its top towards the next class (:data:`NEXT_CLASS`), parents
    first; without a next class, the top segment and its only same-class children. Empty when the
    body has no such class."""
    classes, parents = body.segment_class, body.parents
    members = [b for b, c in enumerate(classes) if c == cls]
    if not members:
        return []
    following = next((c for c in NEXT_CLASS.get(cls, ()) if c in classes), None)
    if following is not None:
        out, b = [], parents[classes.index(following)]
        while b >= 0 and classes[b] in (cls, "link"):
            if classes[b] == cls:
                out.append(int(b))
            b = parents[b]
        if out:
            return out[::-1]
    out = [members[0]]
    while True:
        children = [c for c in np.flatnonzero(parents == out[-1]) if classes[c] == cls]
        if len(children) != 1:
            return out
        out.append(int(children[0]))


def _chain_direction(body: Body, segments: list, heads: np.ndarray, distals: np.ndarray) -> np.ndarray:
    """Unit rest direction (world) of a chain: its first joint to where the next class starts (else
    to its last segment's distal point)."""
    cls = body.segment_class[segments[0]]
    following = next((c for c in NEXT_CLASS.get(cls, ()) if c in body.segment_class), None)
    end = heads[chain(body, following)[0]] if following is not None and chain(body, following) else distals[segments[-1]]
    return _unit(end - heads[segments[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12)


def _yaw_quat(angle: float) -> np.ndarray:
    return np.array([np.cos(0.5 * angle), 0.0, 0.0, np.sin(0.5 * angle)])


def _yaw_between(a: np.ndarray, b: np.ndarray) -> float:
    """rad: the turn about the vertical that takes ``a``'s horizontal direction onto ``b``'s (0 where
    either is nearly vertical)."""
    if np.hypot(*a[:2]) < 1e-6 or np.hypot(*b[:2]) < 1e-6:
        return 0.0
    return float(np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0]))


def facing_turn(source: Body, target: Body) -> float:
    """rad: the turn about the vertical from the target's rest facing to the source's (each from
    its right hip to its left)."""
    def left(body):
        heads = body.rest_heads()
        return heads[chain(body, "thigh_l")[0]] - heads[chain(body, "thigh_r")[0]]
    return _yaw_between(left(target), left(source))


def plan(source: Body, target: Body) -> Retarget:
    """Match ``target``'s segments with ``source``'s and align their rest poses (module docstring)."""
    turn = _yaw_quat(facing_turn(source, target))
    count = target.segment_count
    lower, upper, blend = np.full(count, -1), np.full(count, -1), np.zeros(count)
    alignment = np.tile(turn, (count, 1))
    geometry = {id(body): (body.rest_heads(), body.rest_distals(), body.rest_world_rotations())
                for body in (source, target)}
    for cls in sorted(set(target.segment_class) - {"link"}):
        ours, theirs = chain(target, cls), chain(source, cls)
        if not ours or not theirs:
            continue
        n, m = len(ours), len(theirs)
        where = np.clip((np.arange(n) + 0.5) * m / n - 0.5, 0.0, m - 1)
        low = np.floor(where).astype(int)
        lower[ours] = np.array(theirs)[low]
        upper[ours] = np.array(theirs)[np.minimum(low + 1, m - 1)]
        blend[ours] = where - low
        if cls != "pelvis":  # the pelvis takes the facing turn alone
            directions = [_directions(body, segments, *geometry[id(body)]) for body, segments in
                          ((target, ours), (source, theirs))]
            for i, b in enumerate(ours):
                mine, goal = (directions[0][i], directions[1][i]) if n == m else (directions[0][-1], directions[1][-1])
                alignment[b] = _alignment(cls, quat_rotate(turn, mine), goal, turn)
        # the class's other segments (a capture's hip joints, a rig's second pelvis bone below its
        # spine) turn with the class's top, as they do in any rig
        others = [b for b, c in enumerate(target.segment_class) if c == cls and b not in ours]
        lower[others], upper[others], alignment[others] = theirs[0], theirs[0], alignment[ours[0]]
    return Retarget(source, target, lower, upper, blend, alignment, leg_length(target) / leg_length(source))


def _alignment(cls: str, mine: np.ndarray, goal: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """The rest alignment of a segment of class ``cls`` whose rest direction, turned to the source's
    facing, is ``mine``, onto the source's ``goal``: the least rotation, about the vertical for feet."""
    align = _yaw_quat(_yaw_between(mine, goal)) if cls in FLAT_CLASSES else quat_between(mine, goal)
    return quat_multiply(align, turn)


def _directions(body: Body, segments: list, heads, distals, rotations) -> list:
    """Each segment's unit rest direction in world (the chain's where it has none), then the chain's."""
    along = _chain_direction(body, segments, heads, distals)
    out = []
    for b in segments:
        axis = rotations[b] @ body.axis[b]
        out.append(axis if body.length[b] >= MIN_AXIS else along)
    return out + [along]


def world_rotations(retarget: Retarget, source_world: np.ndarray) -> np.ndarray:
    """``(T, B_t, 4)`` the target's world rotations from the source's ``(T, B_s, 4)``."""
    source, target = retarget.source, retarget.target
    change = quat_multiply(source_world, quat_conjugate(matrix_to_quat(source.rest_world_rotations())))
    rest = matrix_to_quat(target.rest_world_rotations())
    local_rest = matrix_to_quat(target.rest_rotation)
    out = np.empty(source_world.shape[:-2] + (target.segment_count, 4))
    for b in range(target.segment_count):  # parents first
        if retarget.lower[b] >= 0:
            delta = slerp(change[..., retarget.lower[b], :], change[..., retarget.upper[b], :],
                          np.full(change.shape[:-2], retarget.blend[b]))
            out[..., b, :] = quat_multiply(delta, quat_multiply(retarget.alignment[b], rest[b]))
        else:
            parent = target.parents[b]
            out[..., b, :] = rest[b] if parent < 0 else quat_multiply(out[..., parent, :], local_rest[b])
    return quat_normalize(out)


def hip_centre(body: Body, position: np.ndarray) -> np.ndarray:
    """``(..., 3)`` m: the mean of the two hip joints (the thighs' tops)."""
    return 0.5 * (position[..., chain(body, "thigh_l")[0], :] + position[..., chain(body, "thigh_r")[0], :])


def carry(retarget: Retarget, motion: Motion, contact: ContactModel, planted: np.ndarray) -> Motion:
    """``motion`` (the source's states) as the target's states: rotations, root and planted feet
    (module docstring). ``contact`` is the source's floor, ``planted (T, 2, 3)`` its contacts."""
    source, target = retarget.source, retarget.target
    source_world, _, source_position = forward_kinematics(source, motion)
    world = world_rotations(retarget, source_world)
    local = local_rotations(target, world)
    at_origin = Motion(motion.dt, np.zeros_like(motion.root_position), local)
    _, _, position = forward_kinematics(target, at_origin)
    hips = hip_centre(source, source_position)
    floor = contact.floor_height(hips[:, :2])
    scaled = np.empty_like(hips)
    scaled[:, :2] = hips[0, :2] + retarget.leg_ratio * (hips[:, :2] - hips[0, :2])
    scaled[:, 2] = floor + retarget.leg_ratio * (hips[:, 2] - floor)
    carried = Motion(motion.dt, scaled - hip_centre(target, position), local)
    return plant_feet(target, carried, contact, planted)


def plant_feet(body: Body, motion: Motion, contact: ContactModel, planted: np.ndarray) -> Motion:
    """``motion`` with its planted sole points (``planted (T, 2, 3)``) held in place and on the floor
    (``contact``'s) at their rest heights above it: first the root by one height for all states, then
    each foot by the leg IK (module docstring, point 4)."""
    clearance = rest_clearance(body)
    quat, frames, position = forward_kinematics(body, motion)
    soles = sole_positions(body, position, frames)
    height = soles[..., 2] - contact.floor_height(soles[..., :2]) - clearance  # (T, 2, 3)
    down = planted.any(axis=-1)
    if not down.any():
        return motion
    lift = float(np.median(height.min(axis=-1)[down]))
    motion = Motion(motion.dt, motion.root_position - [0.0, 0.0, lift], motion.rotation)
    soles[..., 2] -= lift
    position = position - [0.0, 0.0, lift]
    correction = _ankle_corrections(soles, height - lift, planted)  # (T, 2, 3)
    legs = legs_of(body, frames, position)
    if not legs:
        return motion
    aims = {leg.side: position[:, leg.foot] + correction[:, leg.side] for leg in legs}
    drop = _reaching_drop(body, legs, position, aims, down, motion.dt)
    motion = Motion(motion.dt, motion.root_position - drop[:, None] * UP, motion.rotation)
    position = position - drop[:, None, None] * UP
    target = {leg.side: (aims[leg.side], quat[:, leg.foot], motion.rotation[:, leg.toes]) for leg in legs}
    weight = {leg.side: np.ones(motion.state_count) for leg in legs}
    rotation = solve_legs(body, legs, matrix_to_quat(body.rest_rotation), motion.rotation[None], quat[None],
                          position[None], target, weight, ik_flexion(body, legs, quat, position))[0]
    return Motion(motion.dt, motion.root_position, rotation)


def _reaching_drop(body: Body, legs: list, position: np.ndarray, aims: dict, down: np.ndarray,
                   dt: float) -> np.ndarray:
    """``(T,)`` m: how far to lower the root so that every planted leg reaches its ankle's aim with
    its knee a little bent (:data:`REACH_SHARE` of its length): a target whose feet sit lower under
    the hip than the capture's would otherwise stand on tiptoe at heel strike. Spread over
    :data:`DROP_SECONDS` either side and smoothed, so that the hip does not bob for it."""
    need = np.zeros(len(position))
    for leg in legs:
        reach = REACH_SHARE * (np.linalg.norm(body.joint_offset[leg.calf]) + np.linalg.norm(body.joint_offset[leg.foot]))
        to_hip = position[:, leg.thigh] - aims[leg.side]
        across = np.sum(to_hip[:, :2] ** 2, axis=-1)
        highest = np.sqrt(np.maximum(reach ** 2 - across, 0.0))
        need = np.maximum(need, np.where(down[:, leg.side], to_hip[:, 2] - highest, 0.0))
    width = max(int(round(DROP_SECONDS / dt)), 1)
    padded = np.pad(np.maximum(need, 0.0), width, mode="edge")
    spread = np.lib.stride_tricks.sliding_window_view(padded, 2 * width + 1).max(axis=-1)
    kernel = np.hanning(2 * width + 3)[1:-1]
    return np.convolve(np.pad(spread, width, mode="edge"), kernel / kernel.sum(), mode="valid")


def _ankle_corrections(soles: np.ndarray, height: np.ndarray, planted: np.ndarray) -> np.ndarray:
    """``(T, 2, 3)`` m: how far to move each ankle so that its planted sole points stay at their mean
    place over each contact and its lowest sole point stands at its rest height (``height (T, 2, 3)``
    above it now); between contacts, passing from one's to the next's with minimum jerk."""
    T = len(soles)
    out = np.zeros((T, 2, 3))
    for side in range(2):
        shift = np.zeros((T, 3))
        count = np.zeros(T)
        for point in range(3):
            for start, stop in _runs(planted[:, side, point]):
                xy = soles[start:stop, side, point, :2]
                shift[start:stop, :2] += xy.mean(axis=0) - xy
                count[start:stop] += 1
        down = count > 0
        shift[down, :2] /= count[down, None]
        shift[down, 2] = -height[down, side].min(axis=-1)
        out[:, side] = _bridged(shift, down)
    return out


def _runs(flags: np.ndarray) -> list:
    """``[(start, stop)]`` of the runs of True in ``flags (T,)``."""
    edges = np.diff(np.concatenate(([0], flags.astype(int), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _bridged(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``values (T, 3)`` where ``known``; across each gap between known runs from the one's last value
    to the next's first with minimum jerk; before the first and after the last, held."""
    out = values.copy()
    runs = _runs(known)
    if not runs:
        return out
    out[:runs[0][0]] = values[runs[0][0]]
    out[runs[-1][1]:] = values[runs[-1][1] - 1]
    for (_, end), (start, _) in zip(runs[:-1], runs[1:]):
        fraction = minimum_jerk((np.arange(end, start) - end + 1) / (start - end + 1))
        out[end:start] = values[end - 1] + fraction[:, None] * (values[start] - values[end - 1])
    return out


def footholds(body: Body, motion: Motion, planted: np.ndarray) -> list:
    """Per foot, ``(n, 2)`` m: where its ankle stands (mean over each contact, horizontally)."""
    _, _, position = forward_kinematics(body, motion)
    out = []
    for side, suffix in enumerate(SIDES):
        ankle = position[:, chain(body, f"foot_{suffix}")[0], :2]
        out.append(np.array([ankle[a:b].mean(axis=0) for a, b in _runs(planted[:, side].any(axis=-1))]).reshape(-1, 2))
    return out


def mean_stride(body: Body, motion: Motion, planted: np.ndarray) -> float:
    """m: the mean distance between a foot's successive footholds (nan without two of them)."""
    steps = [np.linalg.norm(np.diff(holds, axis=0), axis=-1) for holds in footholds(body, motion, planted)]
    steps = np.concatenate(steps)
    return float(steps.mean()) if steps.size else float("nan")
