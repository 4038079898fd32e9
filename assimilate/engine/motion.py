"""Per-frame data of a body: the states of a motion, and how they are made from an armature's action.

A :class:`Motion` is a sequence of T states at a constant rate (the *working rate*, default
30 states per second: the paper's 82-state walk is about that). A state is the root joint's
position in world and every segment's rotation relative to its rest pose; positions of the other
joints follow by forward kinematics (:mod:`kinematics`). Arrays may carry leading batch axes
``(N, T, ...)`` so that many candidate motions are evaluated in one call.

From an action to states:
1. Blender's pose evaluation (reproduced by :func:`skeleton.world_matrices`) gives every bone's
   world matrix at every frame of the action; the segments' rotations are read from their bones.
2. Leading frames that jump away from the rest of the clip (the T-pose in frame 0 of CMU files)
   are dropped.
3. Noise filter: a 4th-order Butterworth low-pass, run forwards and backwards (zero phase), at
   6 Hz by default (Winter's usual cut-off for gait), on the root position and on the rotation
   quaternions (made sign-continuous first, renormalised after).
4. Resampling to the working rate: linear for positions, normalised linear (nlerp) for
   rotations, which is accurate at these small steps after the filter.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

from .body import ArmatureBinding, Body
from .options import CUTOFF, STATE_RATE
from .rotations import matrix_to_quat, quat_conjugate, quat_make_continuous, quat_multiply, quat_normalize, \
    quat_to_rotvec
from .skeleton import Skeleton, SkeletonAnimation, world_matrices



# A longer clip is refused (cut it with --frames), so that a run of any clip it lets through peaks
# under 2 GB: the stages hold about 0.2 MB a state (a 30 Hz clip of 10,000 states peaks at 2.4 GB,
# of 20,000 at 4.4 GB; see also bvh_text.MAX_JOINT_FRAMES, what Blender's importer is given).
MAX_STATES = 7_500
MAX_REACH_M = 1000.0  # m from where the root starts: no capture volume is larger
MAX_JUMP_M = 50.0  # m a joint may move between two frames (faster than anything a body does at any rate)


class MotionError(ValueError):
    """A motion that cannot be used; the message is one line meant for the user."""


@dataclass(frozen=True)
class Motion:
    """States at a constant rate.

    Attributes:
        dt: seconds between states.
        root_position: ``(..., T, 3)`` m, world position of the root joint.
        rotation: ``(..., T, B, 4)`` unit quaternions (w, x, y, z), each segment relative to its
            rest pose: ``R_world[b] = R_world[parent] @ rest_rotation[b] @ R(rotation[b])``.
    """

    dt: float
    root_position: np.ndarray
    rotation: np.ndarray

    @property
    def state_count(self) -> int:
        return self.root_position.shape[-2]

    @property
    def rate(self) -> float:
        return 1.0 / self.dt

    def slice(self, start: int, stop: int) -> "Motion":
        return Motion(self.dt, self.root_position[..., start:stop, :], self.rotation[..., start:stop, :, :])


@dataclass(frozen=True)
class MotionInfo:
    """How a motion was made from an action."""

    source_frames: np.ndarray  # (T,) scene frame number of every state (fractional after resampling)
    dropped_leading_frames: int
    cutoff_hz: float
    source_rate: float
    frame_range: tuple  # (first, last) scene frame of the action read, dropped frames included

    def state_index(self, frame: float | None, what: str = "frame") -> int:
        """The state nearest a scene frame (None: the first); a frame outside the clip is refused."""
        return nearest_state(self.source_frames, self.frame_range, frame, what)


def nearest_state(source_frames: np.ndarray, frame_range: tuple, frame: float | None, what: str = "frame") -> int:
    """The index of the state nearest scene frame ``frame`` (None: 0). A frame outside ``frame_range``
    (the clip's first and last frame: the states' frames end up to a working step before its last)
    is refused with a MotionError."""
    if frame is None:
        return 0
    first, last = frame_range
    if not (np.isfinite(frame) and first - 1e-6 <= frame <= last + 1e-6):
        raise MotionError(f"{what} {frame:g} is outside the clip (frames {first:g} to {last:g})")
    return int(np.argmin(np.abs(np.asarray(source_frames) - frame)))


def segment_world_poses(binding: ArmatureBinding, skeleton: Skeleton, animation: SkeletonAnimation) -> tuple:
    """``(joint positions (F, B, 3) m, segment world rotations (F, B, 4))`` at every sampled frame."""
    world = world_matrices(skeleton, animation)[:, binding.bone_index]
    rot = world[..., :3, :3]
    rot = rot / np.linalg.norm(rot, axis=-2, keepdims=True)
    return world[..., :3, 3] * binding.unit_scale, matrix_to_quat(rot)


def state_count(frame_count: int, source_rate: float, rate: float) -> int:
    """How many states at ``rate`` a clip of ``frame_count`` frames at ``source_rate`` gives."""
    return int(np.floor((frame_count - 1) * rate / source_rate + 1e-9)) + 1


def check_state_count(frame_count: int, source_rate: float, rate: float, first_frame: float = 1.0) -> None:
    """Refuse (MotionError) a clip of more than :data:`MAX_STATES` states, saying how to cut it."""
    states = state_count(frame_count, source_rate, rate)
    if states > MAX_STATES:
        last = int(first_frame + np.floor((MAX_STATES - 1) * source_rate / rate))
        raise MotionError(f"the clip gives {states} states at {rate:g} per second ({frame_count} frames at "
                          f"{source_rate:.4g} Hz), more than {MAX_STATES}: use a part of it, e.g. --frames "
                          f"{int(first_frame)}-{last} (in Blender: the action's Manual Frame Range)")


def check_possible(position: np.ndarray, frames: np.ndarray, names) -> None:
    """Refuse (MotionError) joint positions ``(F, B, 3)`` m no capture can give: a joint farther than
    :data:`MAX_REACH_M` from where the root starts, or one that moves more than :data:`MAX_JUMP_M`
    between two frames (``frames (F,)``: their scene frame numbers, for the message)."""
    reach = np.linalg.norm(position - position[0, 0], axis=-1)
    if reach.max() > MAX_REACH_M:
        f, b = np.unravel_index(np.argmax(reach), reach.shape)
        raise MotionError(f"the clip is not a possible motion: in frame {frames[f]:g} joint {names[b]} is "
                          f"{reach[f, b]:.3g} m from where the root starts (a capture stays within "
                          f"{MAX_REACH_M:g} m)")
    jump = np.linalg.norm(np.diff(position, axis=0), axis=-1)
    if jump.size and jump.max() > MAX_JUMP_M:
        f, b = np.unravel_index(np.argmax(jump), jump.shape)
        raise MotionError(f"the clip is not a possible motion: joint {names[b]} jumps {jump[f, b]:.3g} m from "
                          f"frame {frames[f]:g} to frame {frames[f + 1]:g} (more than {MAX_JUMP_M:g} m)")


def local_rotations(body: Body, world_rotation: np.ndarray) -> np.ndarray:
    """Segment rotations relative to rest ``(..., B, 4)`` from world rotations ``(..., B, 4)``."""
    rest = matrix_to_quat(body.rest_rotation)
    parent_world = world_rotation[..., np.maximum(body.parents, 0), :]
    frame = np.where((body.parents < 0)[:, None], rest, quat_multiply(parent_world, rest))
    return quat_normalize(quat_multiply(quat_conjugate(frame), world_rotation))


def motion_from_animation(body: Body, binding: ArmatureBinding, skeleton: Skeleton, animation: SkeletonAnimation,
                          *, rate: float = STATE_RATE, cutoff: float | None = CUTOFF) -> tuple:
    """States of an armature's action at the working rate: ``(Motion, MotionInfo)``."""
    if animation.frame_count < 2:
        raise MotionError(f"the clip has {animation.frame_count} frame(s); at least 2 are needed")
    if not (np.isfinite(animation.location).all() and np.isfinite(animation.rotation).all()):
        raise MotionError("the clip has NaN or infinite channel values")
    check_state_count(animation.frame_count, animation.frame_rate, rate, animation.start_frame)
    position, world = segment_world_poses(binding, skeleton, animation)
    check_possible(position, animation.scene_frames(), body.segment_names)
    root = position[:, 0]
    local = quat_make_continuous(local_rotations(body, world), axis=0)
    dropped = _leading_outliers(local)
    root, local = root[dropped:], local[dropped:]
    source_rate = animation.frame_rate
    if cutoff is not None and cutoff < 0.5 * source_rate and len(root) > 3:
        root, local = lowpass(root, source_rate, cutoff), quat_normalize(lowpass(local, source_rate, cutoff))
    frames = animation.scene_frames()
    motion, where = resample(root, local, source_rate, rate)
    info = MotionInfo(np.interp(where, np.arange(len(frames) - dropped), frames[dropped:]), dropped, cutoff or 0.0,
                      source_rate, (float(frames[0]), float(frames[-1])))
    if motion.state_count < 3:
        raise MotionError(f"the clip gives {motion.state_count} state(s) at {rate:g} per second; at least 3 are needed")
    return motion, info


def lowpass(signal: np.ndarray, rate: float, cutoff: float, axis: int = 0) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass of ``signal`` along ``axis`` (time).

    The ends are padded (odd extension, which continues a linear trend exactly) over six cut-off
    periods, long enough for the filter's start-up transient to die out inside the padding.
    """
    sos = butter(4, cutoff, fs=rate, output="sos")
    padlen = min(max(3 * (2 * len(sos) + 1), int(np.ceil(6.0 * rate / cutoff))), signal.shape[axis] - 1)
    return sosfiltfilt(sos, signal, axis=axis, padlen=padlen)


def resample(root: np.ndarray, local: np.ndarray, source_rate: float, rate: float) -> tuple:
    """Resample ``root (F, 3)`` and sign-continuous ``local (F, B, 4)`` to ``rate``.

    Returns ``(Motion, where)`` where ``where (T,)`` is each state's fractional source index.
    """
    count = state_count(len(root), source_rate, rate)
    where = np.arange(count) * source_rate / rate
    lo = np.minimum(np.floor(where).astype(int), len(root) - 2) if len(root) > 1 else np.zeros(count, int)
    w = (where - lo)
    hi = np.minimum(lo + 1, len(root) - 1)
    position = root[lo] * (1 - w)[:, None] + root[hi] * w[:, None]
    rotation = quat_normalize(local[lo] * (1 - w)[:, None, None] + local[hi] * w[:, None, None])
    return Motion(1.0 / rate, position, rotation), where


def _leading_outliers(local: np.ndarray, limit: int = 3) -> int:
    """How many leading frames jump to the next one far more than the clip ever does after."""
    step = np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(local[:-1]), local[1:])), axis=-1).mean(axis=1)
    if len(step) < 8:
        return 0
    typical = np.median(step)
    dropped = 0
    while dropped < limit and step[dropped] > max(0.1, 8.0 * typical):
        dropped += 1
    return dropped
