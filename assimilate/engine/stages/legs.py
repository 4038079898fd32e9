"""The leg IK shared by the stages: hip, knee and ankle solved analytically so that an ankle
reaches a point and its foot a world rotation.

A leg (:class:`Leg`) is the chain of a thigh, a calf and a foot part's top segments. The knee
bends about the plane of thigh and shank (its hinge where the leg is nearly straight) until hip
and ankle are as far apart as needed, always the way it bends (:func:`flexion_to_take`); the leg
then turns about the hip by the least rotation onto the point; the foot and its toes go to their
target rotations. A leg whose knee the capture has nearly straight holds the hip up instead
(:func:`hip_rise`: the root rises or falls until that leg is as long as it was). Shapes:
``(..., T, B, 4)`` world quaternions w-x-y-z, ``(..., T, B, 3)`` joint origins in m, world.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import Body
from ..contact import ContactModel, sole_positions
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..rotations import matrix_to_quat, quat_conjugate, quat_multiply, quat_normalize, quat_rotate

HINGE_SHARE = 0.02     # a knee bends about its plane's normal, plus this much of its hinge (for a straight leg)
PLANE_SIDE = 0.05      # of |thigh| |shank|: a plane this far from the hinge's side (about 3 degrees of bend
                       # about the hinge) is turned to it in full; nearer, in proportion, so never flipped
STRAIGHT_KNEE = np.radians(5.0)  # a knee M_T has this straight (or past) holds the hip up in full (straightness);
BENT_KNEE = np.radians(15.0)     # one bent this far not at all (a millimetre of hip moves it a degree); between, in part


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12)


@dataclass(frozen=True)
class Leg:
    """One leg's chain: the top segments of thigh, calf and foot (their joint origins are hip,
    knee and ankle), their parents, the foot's index in ``planted`` and the knee's hinge axis in
    the frame of the calf's parent (from M_T, for a leg too straight to say which way it bends)."""

    side: int
    thigh: int
    calf: int
    foot: int
    hinge: np.ndarray
    toes: np.ndarray  # the foot's other segments (toes): their rotations go to M_T's with the foot's


def legs_of(body: Body, rotation_frames: np.ndarray, position: np.ndarray) -> list:
    """The legs of ``body`` whose thigh, calf and foot parts form a chain (M_T's world frames
    ``(T, B, 3, 3)`` and joint origins ``(T, B, 3)`` give each knee's hinge)."""
    legs = []
    host, parents = body.host_part, body.parents
    for side, suffix in enumerate(("_l", "_r")):
        def top(part, parent_part):
            tops = [b for b in range(body.segment_count)
                    if host[b] == part + suffix and parents[b] >= 0 and host[parents[b]] == parent_part]
            return tops[0] if len(tops) == 1 else None
        thigh = top("thigh", "pelvis")
        calf = top("calf", "thigh" + suffix)
        foot = top("foot", "calf" + suffix)
        if None in (thigh, calf, foot):
            continue
        hip, knee, ankle = position[:, thigh], position[:, calf], position[:, foot]
        normal = np.cross(knee - hip, ankle - knee)  # (T, 3), longer the more the knee bends
        local = np.einsum("tji,tj->i", rotation_frames[:, parents[calf]], normal)
        if np.linalg.norm(local) < 1e-9:
            continue  # a leg that never bends: nothing to say how it would
        toes = np.array([b for b in range(body.segment_count) if host[b] == "foot" + suffix and b != foot], int)
        legs.append(Leg(side, thigh, calf, foot, local / np.linalg.norm(local), toes))
    return legs


def knee_flexion(body: Body, legs: list, quat: np.ndarray, position: np.ndarray) -> np.ndarray:
    """``(len(legs), ..., T)`` rad: how far each leg's knee is bent the way it bends (< 0:
    overextended), from world quaternions and joint origins ``(..., T, B, 4 | 3)``."""
    out = []
    for leg in legs:
        v, u = position[..., leg.calf, :] - position[..., leg.thigh, :], \
            position[..., leg.foot, :] - position[..., leg.calf, :]
        hinge = quat_rotate(quat[..., body.parents[leg.calf], :], np.broadcast_to(leg.hinge, v.shape))
        out.append(np.arctan2(np.sum(np.cross(v, u) * hinge, -1), np.sum(v * u, -1)))
    return np.array(out)


def knee_plane(body: Body, leg: Leg, quat: np.ndarray, position: np.ndarray) -> tuple:
    """The knee's geometry the leg IK bends it in, from world quaternions and joint origins
    ``(..., T, B, 4 | 3)``: thigh ``v`` and shank ``u`` (hip to knee, knee to ankle), the unit
    normal ``n`` it bends about (the plane of thigh and shank turned to the side the knee bends to,
    in proportion within :data:`PLANE_SIDE` of straight about the hinge, plus :data:`HINGE_SHARE`
    of the hinge, for a leg too straight to have a plane), the shank's part
    ``along`` it, and ``(a, b)``: the knee's flexion is ``-arctan2(b, a)``."""
    v = position[..., leg.calf, :] - position[..., leg.thigh, :]
    u = position[..., leg.foot, :] - position[..., leg.calf, :]
    hinge = quat_rotate(quat[..., body.parents[leg.calf], :], np.broadcast_to(leg.hinge, v.shape))
    hinge = _unit(hinge - np.sum(hinge * v, -1, keepdims=True) * v / np.sum(v * v, -1, keepdims=True))
    # the plane, turned to the side the knee bends to even where it is overextended: in full where
    # it bends a few degrees about its hinge, less as that goes to nothing, so that a knee passing
    # straight while bent a little sideways keeps its axis (turned by the sign alone, the axis
    # flipped across the leg there, and the bent knee swung 40 cm sideways in a state)
    plane = np.cross(v, u)
    size = np.linalg.norm(v, axis=-1, keepdims=True) * np.linalg.norm(u, axis=-1, keepdims=True)
    plane *= np.clip(np.sum(plane * hinge, axis=-1, keepdims=True) / (PLANE_SIDE * size), -1.0, 1.0)
    n = _unit(plane + HINGE_SHARE * size * hinge)
    along = np.sum(n * u, axis=-1, keepdims=True) * n
    across = u - along
    return v, u, n, along, np.sum(v * across, axis=-1), np.sum(v * np.cross(n, across), axis=-1)


def ik_flexion(body: Body, legs: list, quat: np.ndarray, position: np.ndarray) -> dict:
    """``{side: (..., T)}`` rad, each leg's knee flexion as :func:`solve_legs` measures it (about
    :func:`knee_plane`'s normal; < 0 overextended), from world quaternions and joint origins."""
    out = {}
    for leg in legs:
        *_, a, b = knee_plane(body, leg, quat, position)
        out[leg.side] = -np.arctan2(b, a)
    return out


def flexion_to_take(needed: np.ndarray, captured: np.ndarray) -> np.ndarray:
    """The knee's new flexion (rad; 0 straight, > 0 bent the way the knee bends), given how far it
    must be from straight to put hip and ankle as far apart as needed (``needed`` >= 0, either
    way) and its flexion in the capture (M_T's, ``captured``). A knee the capture bends bends to
    ``needed``. One the capture overextends by h (captures have a degree or two) stays overextended
    while the leg must be no shorter (``-needed``: as captured where the distance is as captured),
    and where the leg must shorten it bends forward through straight, reaching ``needed`` at 3 h
    (between, hip and ankle are up to a fraction of a millimetre off). Taking the smaller turn
    instead folds it the wrong way by as much as it should bend. The capture's flexion, not the
    candidate's, says how far a knee may overextend: a calf's amplitude above 1 scales a nearly
    straight knee's deviation from its (bent) mean pose past straight, further than it ever went."""
    over = np.maximum(-captured, 0.0)
    through = np.minimum(-over + 2.0 * (needed - over), needed)  # continuous: -h at h, needed from 3 h
    return np.where(needed <= over, -needed, through)


def straightness(flexion: np.ndarray) -> np.ndarray:
    """``(..., T)`` in [0, 1]: how far a knee of flexion ``flexion`` (rad, :func:`ik_flexion`) holds its hip
    up as a straight leg does: 1 up to :data:`STRAIGHT_KNEE` (or past straight), 0 from :data:`BENT_KNEE`."""
    return np.clip((BENT_KNEE - flexion) / (BENT_KNEE - STRAIGHT_KNEE), 0.0, 1.0)


def ankle_aims(legs: list, position: np.ndarray, target: dict, weight: dict) -> dict:
    """``{side: (..., T, 3)}`` m: where :func:`solve_legs` puts each leg's ankle, ``weight`` of the way
    from where the joint origins ``position (..., T, B, 3)`` have it to ``target``'s ankle."""
    return {leg.side: position[..., leg.foot, :] + weight[leg.side][..., None]
            * (target[leg.side][0] - position[..., leg.foot, :]) for leg in legs}


def hip_rise(legs: list, position: np.ndarray, aims: dict, reach: dict, share: dict) -> np.ndarray:
    """``(..., T)`` m: how far to raise the root (< 0: lower it) so that each leg's hip is ``reach``
    (per leg ``(T,)``: M_T's hip-to-ankle distance) from its ankle's aim ``aims`` (:func:`ankle_aims`),
    the legs weighed by ``share`` (per leg ``(T,)``; where the shares add up to less than 1, that share
    of the rise). A knee near straight cannot reach further, and bends several degrees for a hip a
    millimetre nearer: a leg M_T keeps straight holds the hip up where it is, as a walker's does at
    heel strike, rather than bend because the pelvis sways or surges a little more. A leg whose aim is
    further than ``reach`` across the floor has no say (no height would do)."""
    rise, total = 0.0, 0.0
    for leg in legs:
        to_hip = position[..., leg.thigh, :] - aims[leg.side]
        across = np.sum(to_hip[..., :2] ** 2, axis=-1)
        reachable = across < reach[leg.side] ** 2
        height = np.sqrt(np.where(reachable, reach[leg.side] ** 2 - across, 0.0))
        weight = np.where(reachable, share[leg.side], 0.0)
        rise = rise + weight * (height - to_hip[..., 2])
        total = total + weight
    return rise / np.maximum(total, 1.0)


def solve_legs(body: Body, legs: list, rest: np.ndarray, rotation: np.ndarray, quat: np.ndarray,
                position: np.ndarray, target: dict, weight: dict, captured: dict) -> np.ndarray:
    """Each leg's hip, knee and ankle rotations ``rotation (N, T, B, 4)`` changed so that its ankle
    goes ``weight`` (per leg, ``(T,)`` or ``(N, T)``) of the way from where the candidate (world quaternions
    ``quat`` and joint origins from its forward kinematics) has it to ``target`` (M_T's
    ankle position ``(T, 3)``, foot world rotation ``(T, 4)`` and toe rotations ``(T, n, 4)``):
    the knee bends about its hinge until hip and ankle are as far apart as needed (as near as it
    can, and no further past straight than ``captured``, M_T's knee flexion ``(T,)`` rad per leg,
    has it: :func:`flexion_to_take`), the leg then turns about the hip (the least rotation) onto
    the point, and the foot's
    world rotation and its toes' go the same share of the way to M_T's. Where ``weight`` is 1 and
    the hip is near enough, the foot is exactly where and as M_T has it."""
    out = rotation.copy()
    parents = body.parents
    aims = ankle_aims(legs, position, target, weight)
    for leg in legs:
        w = weight[leg.side][..., None]
        _, goal_foot, goal_toes = target[leg.side]
        hip, knee = position[..., leg.thigh, :], position[..., leg.calf, :]
        aim = aims[leg.side]
        # the knee: about the plane's normal (the hinge where the leg is nearly straight), by the
        # angle that makes |hip -> ankle| = |hip -> aim|
        v, u, n, along, a, b = knee_plane(body, leg, quat, position)
        wanted = 0.5 * (np.sum((aim - hip) ** 2, axis=-1) - np.sum(v * v, axis=-1) - np.sum(u * u, axis=-1)) \
            - np.sum(v * along, axis=-1)
        size = np.maximum(np.hypot(a, b), 1e-12)
        phase, spread = np.arctan2(b, a), np.arccos(np.clip(wanted / size, -1.0, 1.0))
        # the knee is straight at a turn of `phase`, so its flexion now is -phase; it may stay as far
        # past straight as both it and M_T are
        angle = (flexion_to_take(spread, np.maximum(captured[leg.side], -phase)) + phase + np.pi) % (2 * np.pi) - np.pi
        bend = np.concatenate((np.cos(0.5 * angle)[..., None], n * np.sin(0.5 * angle)[..., None]), axis=-1)
        bent = knee + quat_rotate(bend, u)
        # the leg about the hip: the least rotation taking the bent ankle onto the aim
        e1, e2 = _unit(bent - hip), _unit(aim - hip)
        swing = quat_normalize(np.concatenate(((1.0 + np.sum(e1 * e2, -1))[..., None], np.cross(e1, e2)), -1))
        # back to rotations relative to each parent (world = parent * rest * rotation)
        frame = quat_multiply(quat[..., parents[leg.thigh], :], rest[leg.thigh])
        out[..., leg.thigh, :] = quat_multiply(quat_multiply(quat_conjugate(frame), quat_multiply(swing, frame)),
                                               rotation[..., leg.thigh, :])
        frame = quat_multiply(quat[..., parents[leg.calf], :], rest[leg.calf])
        out[..., leg.calf, :] = quat_multiply(quat_multiply(quat_conjugate(frame), quat_multiply(bend, frame)),
                                              rotation[..., leg.calf, :])
        moved = quat_multiply(swing, bend)
        foot = quat_multiply(moved, quat[..., leg.foot, :])
        goal = goal_foot * np.where(np.sum(goal_foot * foot, -1, keepdims=True) < 0, -1.0, 1.0)
        foot = quat_normalize(foot + w * (goal - foot))
        frame = quat_multiply(quat_multiply(moved, quat[..., parents[leg.foot], :]), rest[leg.foot])
        out[..., leg.foot, :] = quat_multiply(quat_conjugate(frame), foot)
        if leg.toes.size:
            toes = rotation[..., leg.toes, :]
            goal = goal_toes * np.where(np.sum(goal_toes * toes, -1, keepdims=True) < 0, -1.0, 1.0)
            out[..., leg.toes, :] = quat_normalize(toes + w[..., None] * (goal - toes))
    return out


def foot_soles(body: Body, leg: Leg, ankle: np.ndarray, foot: np.ndarray, toes: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` m: the leg's heel, ball and toe-tip points (world) where its foot's origin
    is ``ankle (..., 3)``, its world rotation ``foot (..., 4)`` and its toes' rotations ``toes
    (..., n, 4)`` (as :func:`~..kinematics.forward_kinematics` places them, for the foot alone)."""
    rest = matrix_to_quat(body.rest_rotation)
    world, origin = {leg.foot: foot}, {leg.foot: ankle}
    for k in np.argsort(body.depth[leg.toes], kind="stable"):
        b = int(leg.toes[k])
        parent = int(body.parents[b])
        origin[b] = origin[parent] + quat_rotate(world[parent], np.broadcast_to(body.joint_offset[b], ankle.shape))
        world[b] = quat_multiply(world[parent], quat_multiply(np.broadcast_to(rest[b], foot.shape), toes[..., k, :]))
    return np.stack([origin[int(b)] + quat_rotate(world[int(b)], np.broadcast_to(point, ankle.shape))
                     for b, point in zip(body.sole_segment[leg.side], body.sole_point[leg.side])], axis=-2)


def sole_depth(body: Body, contact: ContactModel, motion: Motion) -> np.ndarray:
    """``(..., T, 2)`` m: how far each foot's deepest sole point is below its planted height
    (``contact.clearance`` above the floor); < 0 where the foot is above it."""
    _, frames, position = forward_kinematics(body, motion)
    return _depth(body, contact, frames, position)


def _depth(body: Body, contact: ContactModel, frames: np.ndarray, position: np.ndarray) -> np.ndarray:
    """:func:`sole_depth` from the motion's world frames and joint origins."""
    soles = sole_positions(body, position, frames)  # (..., T, 2, 3, 3)
    return contact.depth(soles).max(axis=-1)


def lift_feet(body: Body, legs: list, contact: ContactModel, motion: Motion, allowed: np.ndarray) -> Motion:
    """``motion (T)`` with every foot that sinks deeper than ``allowed`` (m, ``(2,)`` or ``(T, 2)``)
    below its planted height (:func:`sole_depth`) raised straight up by the leg IK until it is that
    deep: the hip stays, the knee bends (the way ``legs``, :func:`legs_of`, say it bends), the foot
    keeps its world rotation and its place on the floor. Each state on its own: the other states
    and legs are as they were (the same arrays when nothing sinks)."""
    quat, frames, position = forward_kinematics(body, motion)
    lift = np.maximum(_depth(body, contact, frames, position) - allowed, 0.0)  # (T, 2)
    if not legs or not np.any(lift > 0.0):
        return motion
    up = np.array([0.0, 0.0, 1.0])
    target = {leg.side: (position[:, leg.foot] + lift[:, leg.side, None] * up, quat[:, leg.foot],
                         motion.rotation[:, leg.toes]) for leg in legs}
    weight = {leg.side: (lift[:, leg.side] > 0.0).astype(float) for leg in legs}
    rotation = solve_legs(body, legs, matrix_to_quat(body.rest_rotation), motion.rotation[None], quat[None],
                          position[None], target, weight, ik_flexion(body, legs, quat, position))[0]
    return Motion(motion.dt, motion.root_position, rotation)
