"""Recursive Newton-Euler inverse dynamics, vectorised over states (and batches of motions).

For every segment b (world frame, SI):

    F_b = m_b (a_com,b - g)                                       what b's own motion needs
    N_b = I_b alpha_b + omega_b x (I_b omega_b)                   about its centre of mass

The force and torque its parent exerts on b at b's joint origin p_b balance b's whole subtree:

    joint_force[b]  = sum_{d in subtree(b)} (F_d - Fc_d)
    joint_torque[b] = sum_d (N_d + c_d x F_d - r_d x Fc_d) - p_b x joint_force[b]

with Fc_d the ground force on d applied at r_d (:mod:`contact`). The subtree sums are one matrix
product with the (B, B) subtree matrix, so the inward pass has no Python loop at all. For the root
the "parent" is nothing: its joint force and torque are the residual wrench that no contact
explains.

Implementation: the contact-free parts (segment wrenches, subtree sums of F and of the moments) are
computed chunk by chunk while :mod:`kinematics` has each chunk in cache; the contacts, which need
the whole clip (floor fit, hysteresis), come after, and only change the rows of the feet and their
ancestors: ``joint_force[b] -= sum_f Fc_f``, ``joint_torque[b] -= sum_f (r_f - p_b) x Fc_f`` over the
feet f in b's subtree.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from . import contact, workers
from .body import GRAVITY, Body
from .kinematics import Kinematics, kept_shapes, kinematics
from .motion import Motion
from .planes import CHUNK_STATES, chunks, components_last, cross_planes, put, rotate_planes


@dataclass(frozen=True)
class Dynamics:
    """Inverse-dynamics results; shapes ``(..., T, B, 3)`` unless said, world frame, SI.

    Attributes:
        kinematics: the motion's :class:`kinematics.Kinematics`.
        contact_model: floor and thresholds used.
        soles: ``(..., T, 2, 3, 3)`` m, world positions of the sole points (left, right; heel, ball, tip).
        planted: ``(..., T, 2, 3)`` which of them are on the ground.
        contact_force: N, ground force on each segment, applied at ``contact_point`` (m).
        joint_force: N, on segment b by its parent at b's joint origin (root: the residual).
        joint_torque: N m, likewise, about b's joint origin.
        segment_force: N, ``m (a_com - g)``: b on its own (gravity and inertia only).
        segment_torque: N m, what b alone needs about its joint origin (gravity and inertia only).
    """

    kinematics: Kinematics
    contact_model: contact.ContactModel
    soles: np.ndarray
    planted: np.ndarray
    contact_force: np.ndarray
    contact_point: np.ndarray
    joint_force: np.ndarray
    joint_torque: np.ndarray
    segment_force: np.ndarray
    segment_torque: np.ndarray

    @property
    def residual_force(self) -> np.ndarray:
        """``(..., T, 3)`` N, force at the root that no contact explains."""
        return self.joint_force[..., 0, :]

    @property
    def residual_torque(self) -> np.ndarray:
        """``(..., T, 3)`` N m, about the root joint."""
        return self.joint_torque[..., 0, :]


class _Constants:
    """Per-call constants of a body in component-plane layout."""

    def __init__(self, body: Body):
        self.mass = body.mass
        self.inertia = np.ascontiguousarray(np.moveaxis(body.inertia, 0, -1))  # (3, 3, B)
        self.subtree_t = np.ascontiguousarray(body.subtree.T)
        self._tiled = {}

    def tiled_inertia(self, shape: tuple) -> np.ndarray:
        """The inertia planes repeated over the states, ``(3, 3) + shape`` (shape ending in B), cached per shape:
        products with whole planes run faster than broadcasting a (B,) row over every state. Beyond
        a chunk's size the broadcast view itself is returned (no copy)."""
        if shape not in self._tiled:
            lead = (1,) * (len(shape) - 1)
            tiled = np.broadcast_to(self.inertia.reshape((3, 3) + lead + self.inertia.shape[-1:]), (3, 3) + shape)
            small = int(np.prod(shape, dtype=int)) <= 4 * CHUNK_STATES * self.inertia.shape[-1]
            self._tiled[shape] = np.ascontiguousarray(tiled) if small else tiled
        return self._tiled[shape]


def _torque_planes(c: _Constants, rotation: np.ndarray, omega: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """N about each COM, planes ``(3, ...)``: ``R (I w + w x I w)`` with w, alpha in the segment frame."""
    inertia = c.tiled_inertia(rotation.shape[2:])
    omega_local = rotate_planes(rotation, omega, transpose=True)
    spin = rotate_planes(inertia, omega_local)
    local = rotate_planes(inertia, rotate_planes(rotation, alpha, transpose=True))
    local += cross_planes(omega_local, spin)
    return rotate_planes(rotation, local)


# What the contacts and the costs read of the kinematics; the other fields are computed again if read.
KEPT_KINEMATICS = ("position", "joint_step", "position_step")

BLAS_ROWS = 512  # (512, 21) @ (21, 21) stays under OpenBLAS's threading threshold (65536 * 4 multiply-adds)


def _subtree_planes(c: _Constants, planes: np.ndarray) -> np.ndarray:
    """Subtree sums of planes ``(3, m, t, B)``: BLAS products ``(rows, B) @ subtree.T``.

    In blocks of :data:`BLAS_ROWS` rows: small single-threaded products beat OpenBLAS's threaded
    path here, which stalls whenever the other core is busy.
    """
    flat = planes.reshape(-1, planes.shape[-1])
    out = np.empty_like(flat)
    for start in range(0, len(flat), BLAS_ROWS):
        np.matmul(flat[start:start + BLAS_ROWS], c.subtree_t, out=out[start:start + BLAS_ROWS])
    return out.reshape(planes.shape)


def _planes_of(kin: Kinematics, names, where=(Ellipsis,)) -> dict:
    """Component planes of some Kinematics fields (any batch shape: flattened to one axis)."""
    out = {}
    for name in names:
        x = getattr(kin, name)
        tail = 2 if name == "rotation" else 1
        x = x.reshape((-1,) + x.shape[-2 - tail:])[where]
        out[name] = np.ascontiguousarray(np.moveaxis(x, (-2, -1), (0, 1)) if tail == 2 else np.moveaxis(x, -1, 0))
    return out


PARALLEL_STATES = 4096  # a single motion this long shares its chunks with a second process (workers)
WORKER_SHARE = 0.45     # of its states: the worker also unpickles the motion


def _result_shapes(body: Body, count: int, T: int) -> dict:
    """Shapes of the per-chunk results: planes ``(3, M, T, B)``, totals ``(3, M, T)``, soles ``(M, T, 2, 3, 3)``."""
    B = body.segment_count
    shapes = {name: (3, count, T, B) for name in ("segment_force", "segment_torque", "joint_force", "joint_torque")}
    shapes.update(total_force=(3, count, T), total_moment=(3, count, T), soles=(count, T, 2, 3, 3))
    return shapes


def _visit(constants: _Constants, body: Body, out: dict, chunk: dict, where: tuple, keep: slice) -> None:
    """Everything that does not need the contacts, on one chunk of planes (see the module docstring),
    written into ``out`` (:func:`_result_shapes`) at ``where``."""
    seg = body.sole_segment
    rotation, position, com = chunk["rotation"], chunk["position"], chunk["com_position"]
    force = constants.mass * (chunk["com_acceleration"] - GRAVITY[:, None, None, None])
    torque_com = _torque_planes(constants, rotation, chunk["angular_velocity"], chunk["angular_acceleration"])
    moment_origin = torque_com + cross_planes(com, force)
    joint_force = _subtree_planes(constants, force)
    joint_torque = _subtree_planes(constants, moment_origin)
    total_moment = joint_torque[..., 0].copy()  # the root's subtree is the whole body
    joint_torque -= cross_planes(position, joint_force)
    segment_torque = torque_com + cross_planes(com - position, force)
    for name, planes in (("segment_force", force), ("segment_torque", segment_torque),
                         ("joint_force", joint_force), ("joint_torque", joint_torque),
                         ("total_force", joint_force[..., 0]), ("total_moment", total_moment)):
        put(out[name], where, planes, keep, segments=not name.startswith("total_"))
    # sole points: (3, m, t, 2, 3) planes
    soles = position[..., seg] + rotate_planes(rotation[..., seg], np.moveaxis(body.sole_point, -1, 0))
    for c in range(3):
        out["soles"][where + (Ellipsis, c)] = soles[c, :, keep]


def _chunk_phase(body: Body, constants: _Constants, motion: Motion, count: int, T: int) -> tuple:
    """``(kinematics, per-chunk results)`` of a motion: one process, or two for a single long motion.

    With two, the worker process computes the later chunks (:data:`WORKER_SHARE` of the states)
    into shared buffers (:mod:`workers`, kept from call to call so that their memory is touched
    once), this process the others into the results, and the worker's states are copied over when
    it is done. One call at a time uses the worker (a second thread's call meanwhile runs alone).
    """
    shapes = _result_shapes(body, count, T)
    out = {name: np.empty(shape) for name, shape in shapes.items()}
    visit = partial(_visit, constants, body, out)
    if count != 1 or T < PARALLEL_STATES or workers.count() < 2 or not workers.LOCK.acquire(blocking=False):
        return kinematics(body, motion, visit, keep_fields=KEPT_KINEMATICS), out
    try:
        shapes.update(kept_shapes(KEPT_KINEMATICS, count, T, body.segment_count))
        kept = {name: np.empty(shapes[name]) for name in KEPT_KINEMATICS}
        shared = {name: workers.shared_buffer(name, shape) for name, shape in shapes.items()}
        split = CHUNK_STATES * int(np.ceil((1.0 - WORKER_SHARE) * T / CHUNK_STATES))  # at a chunk boundary
        later = workers.submit(_fill_later_chunks, body, motion, (split, T),
                               {name: (path, shapes[name]) for name, (_, path) in shared.items()})
        try:
            kin = kinematics(body, motion, visit, keep_fields=KEPT_KINEMATICS, kept=kept, span=(0, split))
        finally:
            done = later.exception()  # waits: the buffers are not handed on while the worker writes them
        if done is not None:
            raise done
        for name, (buffer, _) in shared.items():  # the worker's states and steps
            _copy_states(kept[name] if name in kept else out[name], buffer, name, slice(split, None))
    finally:
        workers.LOCK.release()
    return kin, out


def _copy_states(target: np.ndarray, source: np.ndarray, name: str, states: slice) -> None:
    """``target[..., states, ...] = source[...]`` along the states axis of a result named ``name``."""
    axis = 1 if name == "soles" else target.ndim - (1 if name.startswith("total_") else 2)
    index = (slice(None),) * axis + (states,)
    target[index] = source[index]


def _fill_later_chunks(body: Body, motion: Motion, span: tuple, paths: dict) -> None:
    """In the worker process: the chunks of ``span`` into the shared arrays at ``paths``."""
    arrays = {name: workers.open_shared(path, shape) for name, (path, shape) in paths.items()}
    kept = {name: arrays.pop(name) for name in KEPT_KINEMATICS}
    kinematics(body, motion, partial(_visit, _Constants(body), body, arrays), keep_fields=KEPT_KINEMATICS,
                kept=kept, span=span)


def inverse_dynamics(body: Body, motion: Motion | Kinematics, contact_model: contact.ContactModel | None = None,
                     planted: np.ndarray | None = None) -> Dynamics:
    """Joint forces and torques, ground reaction and residual for a motion.

    Args:
        body: the body model.
        motion: states ``(..., T)`` or their precomputed kinematics.
        contact_model: floor and thresholds; ``None`` fits one to this motion (:func:`contact.calibrate`),
            which is right for a captured clip and wrong for a motion that never touches the ground.
        planted: ``(T, 2, 3)`` (or ``(..., T, 2, 3)``) which sole points are on the ground, instead
            of detecting them: for variations of a motion whose feet keep its contacts (adapt).
    """
    constants = _Constants(body)
    if isinstance(motion, Kinematics):
        kin = motion
        count, T = int(np.prod(kin.position.shape[:-3], dtype=int)), kin.position.shape[-3]
        out = {name: np.empty(shape) for name, shape in _result_shapes(body, count, T).items()}
        names = ("rotation", "position", "com_position", "com_acceleration", "angular_velocity",
                 "angular_acceleration")
        for m0, m1, w0, w1, s0, s1 in chunks(count, T, overlap=0):
            _visit(constants, body, out, _planes_of(kin, names, (slice(m0, m1), slice(w0, w1))),
                   (slice(m0, m1), slice(s0, s1)), slice(None))
    else:
        count, T = int(np.prod(np.shape(motion.rotation)[:-3], dtype=int)), motion.state_count
        kin, out = _chunk_phase(body, constants, motion, count, T)
    batch = kin.position.shape[:-3]
    soles = out["soles"].reshape(batch + out["soles"].shape[1:])
    total_force, total_moment = (components_last(out[name], batch, segments=False)
                                 for name in ("total_force", "total_moment"))
    speed = contact.horizontal_speed(soles, kin.dt)  # once, for the fit and the detection
    model = contact_model if contact_model is not None else contact.calibrate(soles, kin.dt, speed)
    if planted is None:
        planted = contact.detect(model, soles, kin.dt, speed)
    else:
        planted = np.broadcast_to(np.asarray(planted, bool), soles.shape[:-1])
    side_force, side_point = contact.ground_reaction(model, planted, soles, total_force, total_moment)
    contact_force, contact_point = _contact_planes(body, kin, side_force, side_point, count, T)
    _subtract_contacts(body, out["joint_force"], out["joint_torque"], contact_force, contact_point, kin, count, T)
    fields = (contact_force, contact_point, out["joint_force"], out["joint_torque"], out["segment_force"],
              out["segment_torque"])
    return Dynamics(kin, model, soles, planted, *(components_last(planes, batch) for planes in fields))


def _contact_planes(body: Body, kin: Kinematics, side_force: np.ndarray, side_point: np.ndarray, count: int,
                    T: int) -> tuple:
    """Contact force and point planes ``(3, M, T, B)``: the feet's from the two sides ``(..., T, 2, 3)``;
    no force elsewhere, applied at the joint origin."""
    B, feet = body.segment_count, body.sole_segment[:, 0]
    contact_force = np.zeros((3, count, T, B))
    contact_point = np.moveaxis(kin.position.reshape(count, T, B, 3), -1, 0).copy()
    contact_force[..., feet] = np.moveaxis(side_force.reshape(count, T, 2, 3), -1, 0)
    contact_point[..., feet] = np.moveaxis(side_point.reshape(count, T, 2, 3), -1, 0)
    return contact_force, contact_point


def _subtract_contacts(body: Body, joint_force: np.ndarray, joint_torque: np.ndarray, contact_force: np.ndarray,
                       contact_point: np.ndarray, kin: Kinematics, count: int, T: int) -> None:
    """The contact terms of the subtree sums, in place on planes ``(3, M, T, B)``: only the rows of
    the feet and their ancestors change (the cross products as np.cross forms them)."""
    B = body.segment_count
    position = np.moveaxis(kin.position.reshape(count, T, B, 3), -1, 0)
    feet = np.unique(body.sole_segment[:, 0])
    ground = {f: np.ascontiguousarray(contact_force[..., f]) for f in feet}
    lever = {f: np.ascontiguousarray(contact_point[..., f]) for f in feet}
    arm = np.empty(ground[feet[0]].shape)
    for row in np.flatnonzero(body.subtree[:, feet].any(axis=1)):
        origin = position[..., row]
        force_row, torque_row = joint_force[..., row], joint_torque[..., row]  # views: the updates land in the results
        for f in feet[body.subtree[row, feet] > 0]:
            force_row -= ground[f]
            np.subtract(lever[f], origin, out=arm)
            torque_row -= cross_planes(arm, ground[f])
