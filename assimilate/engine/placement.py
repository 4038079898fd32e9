"""Placement: where the source and the request's I and G stand in the world.

Placement moves a motion on the ground plane and turns it about the vertical axis (Z up): the only
changes that keep its physics. The source is placed at I (:func:`level_and_place`): the capture's
floor plane is levelled (each state's root height is corrected by the plane's rise under it), then
the source is turned about the vertical and moved on the ground so that its first state stands
where I stands, facing where I faces. The target motion's floor is level, at the height of the
source's floor under I. Then the source is bent toward G (:func:`bend_toward`): a walk captured a
few degrees off the way I faces is steered so that it passes as near G as it can, rather than
gliding to G at its end. G itself is I moved by an offset relative to the way I faces
(:func:`goal_from_offset`), and a goal farther than :data:`GOAL_REACH` from the bent source's path
is refused.

The motion library (:mod:`library`) ranks clips by the same placement and bend as the stages
(:mod:`stages.experiment`) use, so both import it from here.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .body import Body
from .contact import ContactModel, sole_positions
from .errors import StageError
from .kinematics import forward_kinematics
from .motion import Motion
from .rotations import matrix_to_quat, quat_conjugate, quat_multiply

UP = np.array([0.0, 0.0, 1.0])
GOAL_REACH = 1.0  # m: how far beyond the source's own path a goal may lie
GOAL_LIFT = 0.05   # m: how far an offset may raise or lower G (held at rest, it stands on the floor;
                   # a sole point this high still bears weight: ContactModel.height_off)
BEND_LIMIT = np.radians(30.0)  # the most the source is bent toward G
BEND_PER_STATE = 2e-3  # rad: a planted foot half a metre from the root slides at most 1 mm a state
BEND_STEPS = 241       # bends tried from -limit to +limit (a quarter of a degree apart at 30 degrees)
BEND_COARSE = 16       # every 16th of them first, then halving (BEND_STEPS - 1 is a multiple of it)


def heading(body: Body, motion: Motion) -> np.ndarray:
    """Yaw (rad) of the direction each state faces, ``(..., T)``: forward = left-hip axis x up."""
    _, _, position = forward_kinematics(body, motion)
    left = position[..., body.segment_class.index("thigh_l"), :] - position[..., body.segment_class.index("thigh_r"), :]
    forward = np.cross(left, UP)
    return np.arctan2(forward[..., 1], forward[..., 0])


def _root_turned(body: Body, rotation: np.ndarray, yaw) -> np.ndarray:
    """``rotation (T, B, 4)`` with the root's world rotation turned about the vertical by ``yaw``
    (rad; a number or one per state, ``(T,)``)."""
    yaw = np.asarray(yaw, float)[..., None]
    rest = matrix_to_quat(body.rest_rotation[0])
    q_turn = np.concatenate((np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)), -1)
    # the root's world rotation is rest @ local: turning it in world is local' = rest^-1 turn rest local
    frame_turn = quat_multiply(quat_multiply(quat_conjugate(rest), q_turn), rest)
    out = rotation.copy()
    out[..., 0, :] = quat_multiply(frame_turn, rotation[..., 0, :])
    return out


def turn_and_move(body: Body, motion: Motion, yaw: float, pivot: np.ndarray, shift: np.ndarray) -> Motion:
    """Turn ``motion`` by ``yaw`` (rad) about the vertical through ``pivot`` (3,), then move it by ``shift`` (3,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    root = (motion.root_position - pivot) @ turn.T + pivot + shift
    return Motion(motion.dt, root, _root_turned(body, motion.rotation, yaw))


def bent_path(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """A ground path ``xy (T, 2)`` m bent by ``yaw (..., T)`` rad: each step into a state turned by
    that state's yaw, the first point kept. ``(..., T, 2)``."""
    bent = bent_ground_path(xy[:, 0] + 1j * xy[:, 1], yaw)
    return np.stack((bent.real, bent.imag), -1)


def bent_ground_path(z: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """:func:`bent_path` of a ground path as complex numbers ``z (T,)`` (x + iy, m): ``(..., T)``."""
    turn = np.empty(yaw[..., 1:].shape, complex)  # exp(i yaw), cos and sin being the cheaper
    turn.real, turn.imag = np.cos(yaw[..., 1:]), np.sin(yaw[..., 1:])
    turned = turn * np.diff(z)
    out = np.empty(turned.shape[:-1] + z.shape, complex)
    out[..., 0] = z[0]
    np.cumsum(turned, axis=-1, out=out[..., 1:])
    out[..., 1:] += z[0]
    return out


def bend(body: Body, motion: Motion, yaw: np.ndarray) -> Motion:
    """``motion`` bent about the vertical: each state turned by ``yaw (T,)`` rad about its own root,
    and the root's ground path bent to match (:func:`bent_path`; heights kept). With a constant yaw
    it is a turn about the first state's root."""
    root = motion.root_position.copy()
    root[:, :2] = bent_path(root[:, :2], yaw)
    return Motion(motion.dt, root, _root_turned(body, motion.rotation, yaw))


def facing_frame(yaw: float) -> tuple:
    """``(right, forward, up)`` unit vectors (3,) in world for a character facing ``yaw``."""
    forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return np.cross(forward, UP), forward, UP.copy()


def offset_in_world(yaw: float, offset) -> np.ndarray:
    """An offset ``(sideways to the right, forward, up)`` in metres, relative to a facing, in world (3,)."""
    right, forward, up = facing_frame(yaw)
    x, y, z = np.asarray(offset, float)
    return x * right + y * forward + z * up


def level_and_place(body: Body, source: Motion, source_contact: ContactModel, start: Motion) -> tuple:
    """The source levelled and placed at I (see the module docstring), and the target floor."""
    xy = source.root_position[:, :2]
    rise = source_contact.floor_height(xy) - source_contact.floor_height(start.root_position[0, :2])
    levelled = Motion(source.dt, source.root_position - np.stack((0 * rise, 0 * rise, rise), -1), source.rotation)
    yaw = float(heading(body, start.slice(0, 1))[0] - heading(body, levelled.slice(0, 1))[0])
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
    (:func:`bend`). ``yaw`` brings the path nearest G (:func:`nearest_bend`), within
    :data:`BEND_LIMIT` and :data:`BEND_PER_STATE` per state (turning a tenth of a degree a state, a
    walk's planted feet slide by under a millimetre). A path that already passes through G is not
    bent.
    """
    path, target = placed.root_position[:, :2], goal.root_position[0, :2]
    yaw, _ = nearest_bend(path, target)
    if yaw == 0.0:
        return placed, 0.0
    return bend(body, placed, yaw * bend_ramp(path, target)), yaw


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


def offset_toward(body: Body, start: Motion, point: np.ndarray) -> tuple:
    """The goal offset ``(right, forward, 0)`` m, relative to the direction I (``start``) faces, that
    puts G's root above the world ``point (3,)`` m (G stands on the floor: the point's height is not
    used); :func:`goal_from_offset` takes it back to the point."""
    right, forward, _ = facing_frame(float(heading(body, start.slice(0, 1))[0]))
    ahead = np.asarray(point, float) - start.root_position[0]
    ahead[2] = 0.0
    return float(ahead @ right), float(ahead @ forward), 0.0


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
    _, frames, position = forward_kinematics(body, state.slice(0, 1))
    return float(state.root_position[0, 2] - sole_positions(body, position, frames)[0, ..., 2].min())


def goal_from_offset(body: Body, start: Motion, offset, pose: Motion | None = None) -> Motion:
    """G: ``pose`` (default: I's) with its root at I's moved by ``offset`` = (right, forward, up) m,
    relative to the direction I faces, and raised or lowered so that its lowest sole point is where
    I's is (plus the up): a crouching or tiptoeing pose stands on the floor as I does. An up beyond
    :data:`GOAL_LIFT` is refused (:func:`check_goal_offset`)."""
    check_goal_offset(offset)
    pose = start if pose is None else pose
    yaw = float(heading(body, start.slice(0, 1))[0])
    root = start.root_position[:1] + offset_in_world(yaw, offset)
    root[0, 2] += _root_above_soles(body, pose) - _root_above_soles(body, start)
    return Motion(start.dt, root, pose.rotation[:1].copy())
