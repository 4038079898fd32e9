"""Forward kinematics and time derivatives of a motion, vectorised over states (and batches).

Derivatives are finite differences at the working rate, consistent with how the transition costs
see a motion: half-step velocities ``v[t+1/2] = (x[t+1] - x[t]) / dt`` (angular: the rotation
vector of ``R[t+1] R[t]^T`` over dt, world frame); state velocities are the mean of the two
neighbouring half steps (second-order one-sided at the ends); accelerations the difference of half
steps over dt. At the first and last state the neighbouring state's acceleration is used, so clip
ends show no spikes. Noise is removed
before this, when the states are made (:mod:`motion`).

Implementation: the work runs over chunks (:func:`planes.chunks`: whole short motions of a batch,
or overlapping windows of a long clip, each window carrying one neighbouring state on either side
for the derivatives), in component-first arrays (:mod:`planes`), so that the working set stays in
cache and long clips need little memory beyond their results. The results
are stored in that layout too (``(C..., M, T, B)``; the fields are views in the documented shapes),
and a caller can keep only the fields it reads (:class:`Kinematics` computes the others on demand).
"""
from __future__ import annotations

import numpy as np

from .body import Body
from .motion import Motion
from .planes import chunks, components_last, put, qmatrix_planes, qmul_planes, qrotvec_planes, rotate_planes
from .rotations import matrix_to_quat


class _Field:
    """A Kinematics result, read from the kept ones or, on first need, from all of them computed again."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, kin, owner=None):
        if kin is None:
            return self
        if self.name not in kin._fields:
            kin._fields.update(kin._complete())  # every field, by the same code: the same values
        return kin._fields[self.name]


class Kinematics:
    """Positions, rotations and their derivatives; shapes ``(..., T, B, ...)``, world frame, SI.

    Attributes:
        rotation: ``(..., T, B, 3, 3)`` segment frames. quaternion: the same as ``(..., T, B, 4)``.
        position: ``(..., T, B, 3)`` joint origins (m).
        com_position, com_velocity, com_acceleration: ``(..., T, B, 3)`` m, m/s, m/s^2.
        angular_velocity, angular_acceleration: ``(..., T, B, 3)`` rad/s, rad/s^2.
        root_velocity, root_acceleration: ``(..., T, 3)`` of the root joint.
        joint_step: ``(..., T-1, B, 3)`` rad, rotation of each segment relative to its parent over
            each transition, as a world-frame rotation vector (root: relative to world).
        position_step: ``(..., T-1, B, 3)`` m, displacement of each joint origin over each transition.

    The arrays are views of component-first storage (not C-contiguous). A pass that needs only some
    fields (inverse dynamics keeps what the costs read) keeps those; the others are computed from
    the motion, all together, when one is first read (so the motion's arrays must not be changed in
    place meanwhile: the engine never does).
    """

    rotation = _Field()
    quaternion = _Field()
    position = _Field()
    com_position = _Field()
    com_velocity = _Field()
    com_acceleration = _Field()
    angular_velocity = _Field()
    angular_acceleration = _Field()
    root_velocity = _Field()
    root_acceleration = _Field()
    joint_step = _Field()
    position_step = _Field()

    def __init__(self, dt: float, fields: dict, complete=None):
        """``fields``: name -> array, all of :data:`FIELDS` unless ``complete() -> dict`` can give them."""
        missing = set(FIELDS) - set(fields)
        if missing and complete is None:
            raise ValueError(f"kinematics without {sorted(missing)} and no way to compute them")
        self.dt = dt
        self._fields = dict(fields)
        self._complete = complete


FIELDS = tuple(name for name, value in vars(Kinematics).items() if isinstance(value, _Field))


def forward_kinematics(body: Body, motion: Motion) -> tuple:
    """World quaternions ``(..., T, B, 4)``, matrices ``(..., T, B, 3, 3)`` and joint origins ``(..., T, B, 3)``.

    One numpy step per tree depth: every segment at the same depth is placed at once.
    """
    tree = _Tree(body)
    rotation_in, root_in, batch, count = _flat_motion(motion)
    T, B = motion.state_count, body.segment_count
    quat, matrix, position = (np.empty(lead + (count, T, B)) for lead in ((4,), (3, 3), (3,)))
    for m0, m1, w0, w1, s0, s1 in chunks(count, T, overlap=0):
        q, rot, pos = _fk_planes(tree, rotation_in[m0:m1, w0:w1], root_in[m0:m1, w0:w1])
        where = (slice(m0, m1), slice(s0, s1))
        put(quat, where, q)
        put(matrix, where, rot)
        put(position, where, pos)
    return tuple(components_last(planes, batch) for planes in (quat, matrix, position))


class _Tree:
    """Per-call constants of a body in the layouts the chunk code wants."""

    def __init__(self, body: Body):
        self.body = body
        self.parents = np.maximum(body.parents, 0)
        self.rest_sm = np.moveaxis(matrix_to_quat(body.rest_rotation), -1, 0)[:, :, None, None].copy()  # (4, B, 1, 1)
        self.offset = np.ascontiguousarray(body.joint_offset.T)  # (3, B)
        self.com = np.ascontiguousarray(body.com.T)  # (3, B)
        self.levels = [(np.flatnonzero(body.depth == level), body.parents[body.depth == level])
                       for level in range(1, int(body.depth.max()) + 1)]
        self._tiled = {}

    def tiled(self, name: str, shape: tuple) -> np.ndarray:
        """Constant planes ``(3, B)`` (``offset``, ``com``) repeated to ``(3,) + shape`` (shape ending in B),
        cached per shape: products with whole planes run faster than broadcasting a (B,) row."""
        key = (name, shape)
        if key not in self._tiled:
            value = getattr(self, name)
            self._tiled[key] = np.ascontiguousarray(np.broadcast_to(
                value.reshape((3,) + (1,) * (len(shape) - 1) + value.shape[-1:]), (3,) + shape))
        return self._tiled[key]


def _flat_motion(motion: Motion) -> tuple:
    """``(rotation (M, T, B, 4), root (M, T, 3), batch shape, M)`` with the batch axes flattened."""
    rotation = np.asarray(motion.rotation, dtype=float)
    batch = rotation.shape[:-3]
    count = int(np.prod(batch, dtype=int))
    root = np.broadcast_to(np.asarray(motion.root_position, dtype=float), batch + rotation.shape[-3:-2] + (3,))
    return rotation.reshape((count,) + rotation.shape[-3:]), root.reshape((count,) + root.shape[-2:]), batch, count


def _fk_planes(tree: _Tree, rotation: np.ndarray, root: np.ndarray) -> tuple:
    """Planes of world quaternions ``(4, m, t, B)``, matrices ``(3, 3, m, t, B)``, joint origins ``(3, m, t, B)``
    from a window's rotations ``(m, t, B, 4)`` and root positions ``(m, t, 3)``.

    The walk down the tree runs in segment-major planes ``(C, B, m, t)``, where a depth's segments
    and their parents are whole blocks (cheap to gather and scatter), and the results are turned
    back to component-first planes once.
    """
    local = qmul_planes(tree.rest_sm, np.ascontiguousarray(np.moveaxis(rotation, (-1, -2), (0, 1))))
    quat = local  # segment frame in parent frame, turned into the world frame one depth at a time
    for segments, parents in tree.levels:
        quat[:, segments] = qmul_planes(quat[:, parents], local[:, segments])
    quat = np.ascontiguousarray(np.moveaxis(quat, 1, -1))
    matrix = qmatrix_planes(quat)
    # Every joint offset rotated into the world at once (each segment by its parent's frame), then
    # the origins accumulate down the tree one depth at a time: the same sums as placing each segment
    # at its parent's origin plus its rotated offset.
    offset = rotate_planes(matrix[..., tree.parents], tree.tiled("offset", matrix.shape[2:]))
    offset[..., 0] = np.moveaxis(root, -1, 0)
    position = np.ascontiguousarray(np.moveaxis(offset, -1, 1))
    for segments, parents in tree.levels:
        position[:, segments] += position[:, parents]
    return quat, matrix, np.ascontiguousarray(np.moveaxis(position, 1, -1))


def kept_shapes(keep_fields, count: int, T: int, B: int) -> dict:
    """Shapes of the planes :func:`kinematics` keeps: ``(C..., M, T or T-1[, B])``."""
    leads = {"rotation": (3, 3), "quaternion": (4,), "root_velocity": (3,), "root_acceleration": (3,)}
    return {name: leads.get(name, (3,)) + (count, T - 1 if name in ("joint_step", "position_step") else T)
            + (() if name.startswith("root_") else (B,)) for name in keep_fields}


def kinematics(body: Body, motion: Motion, visit=None, keep_fields=FIELDS, kept=None, span=None) -> Kinematics:
    """Forward kinematics plus finite-difference derivatives (see the module docstring).

    ``visit(chunk, where, keep)``, if given, is called on every chunk's planes while they are in
    cache (:mod:`dynamics` works on each chunk so): ``chunk`` maps Kinematics field names to the
    window's component planes (``(C, m, t, B)``, rotation ``(3, 3, m, t, B)``), ``where`` is the
    (motions, states) slice of the results it fills and ``keep`` the window's states kept.
    Only ``keep_fields`` are kept (the others are computed again if they are read); ``kept``: the
    planes to write them into (:func:`kept_shapes`; default: new arrays); ``span``: only the
    chunks that start in these states (two processes share a long clip this way).
    """
    if motion.state_count < 3:
        raise ValueError("a motion needs at least 3 states for accelerations")
    dt = motion.dt
    tree = _Tree(body)
    rotation_in, root_in, batch, count = _flat_motion(motion)
    T, B = motion.state_count, body.segment_count
    if kept is None:
        kept = {name: np.empty(shape) for name, shape in kept_shapes(keep_fields, count, T, B).items()}
    for m0, m1, w0, w1, s0, s1 in chunks(count, T, overlap=1):
        if span is not None and not span[0] <= s0 < span[1]:
            continue
        where, keep = (slice(m0, m1), slice(s0, s1)), slice(s0 - w0, s1 - w0)
        steps_where, kept_steps = (where[0], slice(s0, min(s1, T - 1))), slice(s0 - w0, min(s1, T - 1) - w0)
        chunk = {}

        def store(name, planes, states=keep, out_where=where):  # write each kept result while it is still in cache
            chunk[name] = planes
            if name in kept:
                put(kept[name], out_where, planes, states, segments=not name.startswith("root_"))

        quat, matrix, position = _fk_planes(tree, rotation_in[m0:m1, w0:w1], root_in[m0:m1, w0:w1])
        store("quaternion", quat)
        store("rotation", matrix)
        store("position", position)
        store("position_step", np.diff(position, axis=-2), kept_steps, steps_where)
        com = position + rotate_planes(matrix, tree.tiled("com", matrix.shape[2:]))
        store("com_position", com)
        com_velocity, com_acceleration = _linear_derivatives(com, dt, velocity="com_velocity" in kept)
        store("com_velocity", com_velocity)
        store("com_acceleration", com_acceleration)
        if "root_velocity" in kept or "root_acceleration" in kept:  # nothing in the chunk reads them
            root_velocity, root_acceleration = _linear_derivatives(position[..., 0], dt)
            store("root_velocity", root_velocity)
            store("root_acceleration", root_acceleration)
        # half-step rotations in world: q[t+1] = step[t] q[t]
        step = qmul_planes(quat[:, :, 1:], quat[:, :, :-1], conj_b=True)
        half_omega = qrotvec_planes(step, 1.0 / dt)
        # Joint step in world: R_t rotvec(rel_t^-1 rel_t+1) = rotvec(step[parent]^-1 step[b]) (rel = parent^-1 q).
        # Over all B segments (the root "relative to itself", then replaced): whole contiguous
        # planes run several times faster than the strided views of segments 1..B-1.
        joint_step = qrotvec_planes(qmul_planes(step[..., tree.parents], step, conj_a=True))
        joint_step[..., 0] = half_omega[..., 0] * dt
        store("joint_step", joint_step, kept_steps, steps_where)
        angular_velocity, angular_acceleration = _from_half_steps(half_omega, dt)
        store("angular_velocity", angular_velocity)
        store("angular_acceleration", angular_acceleration)
        if visit is not None:
            visit(chunk, where, keep)
    shaped = {name: components_last(out, batch, segments=not name.startswith("root_")) for name, out in kept.items()}
    return Kinematics(dt, shaped, None if len(kept) == len(FIELDS) else lambda: kinematics(body, motion)._fields)


def _linear_derivatives(x: np.ndarray, dt: float, velocity: bool = True) -> tuple:
    """Velocity and acceleration of planes ``x (..., t, [B])`` along the states axis (-2 for 4-D, else -1)."""
    axis = -2 if x.ndim == 4 else -1
    return _from_half_steps(np.diff(x, axis=axis) / dt, dt, axis, velocity)


def _from_half_steps(half: np.ndarray, dt: float, axis: int = -2, velocity: bool = True) -> tuple:
    """State velocity (None unless ``velocity``) and acceleration from half-step velocities
    ``(..., t-1, ...)`` along ``axis`` (negative)."""
    tail = (slice(None),) * (-axis - 1)

    def at(start, stop):  # states start:stop along the axis
        return (Ellipsis, slice(start, stop)) + tail

    shape = list(half.shape)
    shape[axis] += 1
    out_velocity = None
    if velocity:
        out_velocity = np.empty(shape)
        np.add(half[at(1, None)], half[at(None, -1)], out=out_velocity[at(1, -1)])
        out_velocity[at(1, -1)] *= 0.5
        out_velocity[at(None, 1)] = 1.5 * half[at(None, 1)] - 0.5 * half[at(1, 2)]
        out_velocity[at(-1, None)] = 1.5 * half[at(-1, None)] - 0.5 * half[at(-2, -1)]
    acceleration = np.empty(shape)
    np.subtract(half[at(1, None)], half[at(None, -1)], out=acceleration[at(1, -1)])
    acceleration[at(1, -1)] /= dt
    acceleration[at(None, 1)], acceleration[at(-1, None)] = acceleration[at(1, 2)], acceleration[at(-2, -1)]
    return out_velocity, acceleration
