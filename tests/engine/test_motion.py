"""States from an armature's action: T-pose removal, sign flips, filtering, resampling, refusals.

The synthetic clips are built in pose channels (as Blender stores them) on the CMU-like skeleton
of skeletons.py; the answers are the trajectories the channels were made from.
"""
import numpy as np
import pytest

from assimilate.engine.body import body_from_skeleton
from assimilate.engine.kinematics import forward_kinematics
from assimilate.engine.mapping import map_bones
from assimilate.engine.motion import MAX_STATES, Motion, MotionError, local_rotations, motion_from_animation
from assimilate.engine.parts import standard_preset
from assimilate.engine.rotations import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from assimilate.engine.skeleton import SkeletonAnimation, world_matrices

from skeletons import cmu_bones, make_skeleton, scale_matrix
from synthetic import body as standard_body, smooth_random

RATE = 120.0


def rig(unit=1.0, object_matrix=None):
    skeleton = make_skeleton(cmu_bones(root=True), unit=unit, object_matrix=object_matrix)
    body, binding = body_from_skeleton(skeleton, map_bones(skeleton), standard_preset())
    return skeleton, body, binding


def about_x(angle):
    """Quaternions (..., 4) of rotations by ``angle`` about the bone's local X."""
    angle = np.asarray(angle, float)
    return np.stack([np.cos(angle / 2), np.sin(angle / 2), 0 * angle, 0 * angle], axis=-1)


def animation(skeleton, frames, rotations=None, root_offset=None, unit=1.0, rate=RATE, start=1.0, step=1.0):
    """Pose channels: ``rotations`` {bone: (F, 4)} basis quaternions, ``root_offset`` (F, 3) m in world
    for the Hips bone (its location channel is in its rest frame, armature units)."""
    k = len(skeleton.names)
    location = np.zeros((frames, k, 3))
    rotation = np.zeros((frames, k, 4))
    rotation[..., 0] = 1.0
    for bone, q in (rotations or {}).items():
        rotation[:, skeleton.index(bone)] = q
    if root_offset is not None:
        hips = skeleton.index("Hips")
        rest = skeleton.rest_matrix[hips, :3, :3]
        location[:, hips] = np.asarray(root_offset) @ rest / unit  # rest^T @ d for every frame
    return SkeletonAnimation(rate, start, step, location, rotation)


def walk_pose(frames, t, tpose_first=False):
    """Arms down, knees and spine bent, all swinging slowly; frame 0 optionally the rest T-pose."""
    swing = 0.25 * np.sin(2 * np.pi * 0.9 * t)
    rotations = {
        "LeftArm": about_x(1.3 + swing), "RightArm": about_x(1.3 - swing),
        "LeftForeArm": about_x(0.3 + 0.5 * swing), "RightForeArm": about_x(0.3 - 0.5 * swing),
        "LeftUpLeg": about_x(0.2 - swing), "RightUpLeg": about_x(0.2 + swing),
        "LeftLeg": about_x(0.4 + swing), "RightLeg": about_x(0.4 - swing),
        "LeftShoulder": about_x(0.3 + 0 * t), "RightShoulder": about_x(0.3 + 0 * t),
        "Spine": about_x(0.1 + 0.1 * swing), "Neck": about_x(-0.2 + 0 * t),
    }
    if tpose_first:
        for q in rotations.values():
            q[0] = (1.0, 0.0, 0.0, 0.0)
    return rotations


def angle_between(a, b):
    return np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(a), b)), axis=-1)


def test_a_leading_t_pose_frame_is_dropped():
    skeleton, body, binding = rig()
    frames = 361
    t = np.arange(frames) / RATE
    anim = animation(skeleton, frames, walk_pose(frames, t, tpose_first=True))
    motion, info = motion_from_animation(body, binding, skeleton, anim)
    assert info.dropped_leading_frames == 1
    assert info.source_frames[0] == pytest.approx(2.0)  # scene frame of sample 1
    np.testing.assert_allclose(info.source_frames, 2.0 + 4.0 * np.arange(motion.state_count))
    assert motion.state_count == 90  # 360 frames left: (360 - 1) / 4 + 1
    arm = body.segment_names.index("LeftArm")
    # the first state is the pose of frame 1, not the T-pose nor a blend of the two
    expected = about_x(1.3 + 0.25 * np.sin(2 * np.pi * 0.9 * t[1]))
    assert angle_between(motion.rotation[0, arm], expected) < 2e-3
    # the same clip without its T-pose keeps every frame
    clean = animation(skeleton, frames, walk_pose(frames, t, tpose_first=False))
    _, info = motion_from_animation(body, binding, skeleton, clean)
    assert info.dropped_leading_frames == 0


def test_quaternion_sign_flips_in_the_input_change_nothing():
    skeleton, body, binding = rig()
    frames = 241
    t = np.arange(frames) / RATE
    anim = animation(skeleton, frames, walk_pose(frames, t))
    flips = np.where(np.random.default_rng(1).random(anim.rotation.shape[:2]) < 0.3, -1.0, 1.0)
    flipped = SkeletonAnimation(RATE, 1.0, 1.0, anim.location, anim.rotation * flips[..., None])
    reference, _ = motion_from_animation(body, binding, skeleton, anim)
    motion, _ = motion_from_animation(body, binding, skeleton, flipped)
    np.testing.assert_allclose(np.abs(np.sum(motion.rotation * reference.rotation, -1)), 1.0, atol=1e-12)
    step = angle_between(motion.rotation[1:], motion.rotation[:-1])
    assert step.max() < 0.1  # no spikes: the fastest joint moves ~0.05 rad per state


def test_a_full_turn_stays_smooth_through_180_degrees():
    # the hips yaw about the vertical (their bone's Y) at pi rad/s: the read-back quaternions change
    # sign on the way, which must not reach the filter or the resampling as a jump
    skeleton, body, binding = rig()
    frames = 361
    t = np.arange(frames) / RATE
    yaw = np.pi * t
    q = np.stack([np.cos(yaw / 2), 0 * yaw, np.sin(yaw / 2), 0 * yaw], axis=-1)
    anim = animation(skeleton, frames, {"Hips": q})
    motion, _ = motion_from_animation(body, binding, skeleton, anim)
    root = motion.rotation[:, 0]
    step = angle_between(root[:-1], root[1:])
    np.testing.assert_allclose(step, np.pi / 30, atol=1e-4)
    expected = q[::4]
    assert np.abs(np.abs(np.sum(root * expected, -1)) - 1).max() < 1e-6
    assert yaw[-1] > 2 * np.pi  # more than a full turn


def test_resampling_keeps_a_constant_velocity_root_constant():
    skeleton, body, binding = rig(unit=0.01)
    frames = 481  # 4 s at 120 Hz
    t = np.arange(frames) / RATE
    velocity = np.array([0.3, -1.2, 0.0])
    anim = animation(skeleton, frames, root_offset=np.outer(t, velocity), unit=0.01)
    motion, info = motion_from_animation(body, binding, skeleton, anim)
    assert motion.dt == pytest.approx(1 / 30)
    assert motion.state_count == 121
    assert info.source_rate == RATE and info.cutoff_hz == 6.0
    hips = np.array([0.0, 0.0, 0.95])
    np.testing.assert_allclose(motion.root_position, hips + np.outer(np.arange(121) / 30, velocity), atol=1e-4)
    v = np.diff(motion.root_position, axis=0) / motion.dt
    np.testing.assert_allclose(v, np.broadcast_to(velocity, v.shape), atol=5e-3)


def test_a_slow_joint_sinusoid_survives_the_filter_and_resampling():
    skeleton, body, binding = rig()
    frames = 361
    t = np.arange(frames) / RATE
    knee = 0.6 + 0.4 * np.sin(2 * np.pi * 0.8 * t)  # 0.8 Hz, well under the 6 Hz cut-off
    anim = animation(skeleton, frames, {"LeftLeg": about_x(knee)})
    motion, _ = motion_from_animation(body, binding, skeleton, anim)
    b = body.segment_names.index("LeftLeg")
    ts = np.arange(motion.state_count) * motion.dt
    expected = about_x(0.6 + 0.4 * np.sin(2 * np.pi * 0.8 * ts))
    error = angle_between(motion.rotation[:, b], expected)
    assert error[5:-5].max() < 1e-3  # rad
    assert error.max() < 5e-3
    # and a 15 Hz tremor on top is removed
    noisy = anim.rotation.copy()
    noisy[:, skeleton.index("LeftLeg")] = about_x(knee + 0.05 * np.sin(2 * np.pi * 15 * t))
    motion, _ = motion_from_animation(body, binding, skeleton, SkeletonAnimation(RATE, 1, 1, anim.location, noisy))
    assert angle_between(motion.rotation[5:-5, b], expected[5:-5]).max() < 5e-3


def test_states_reproduce_blenders_pose_evaluation():
    # no filter, no resampling: the states' forward kinematics put every joint where Blender's pose
    # evaluation puts the bone heads, including the animated Unreal-style root bone above the hips,
    # here on a cm armature under a 0.01 object scale
    obj = scale_matrix(0.01)
    skeleton, body, binding = rig(object_matrix=obj)
    assert binding.unit_name == "m"
    frames = 40
    t = np.arange(frames) / RATE
    rotations = walk_pose(frames, t)
    rotations["root"] = rotvec_to_quat(np.outer(0.5 * t, [0.0, 0.0, 1.0]) @ skeleton.rest_matrix[0, :3, :3])
    anim = animation(skeleton, frames, rotations, root_offset=np.outer(t, [0.2, -1.0, 0.05]) / 0.01)
    motion, _ = motion_from_animation(body, binding, skeleton, anim, rate=RATE, cutoff=None)
    assert motion.state_count == frames
    _, rotation, position = forward_kinematics(body, motion)
    world = world_matrices(skeleton, anim)[:, binding.bone_index]
    np.testing.assert_allclose(position, world[..., :3, 3], atol=1e-9)
    np.testing.assert_allclose(rotation, world[..., :3, :3] / 0.01, atol=1e-9)


@pytest.mark.parametrize("where", ["location", "rotation"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_nan_channels_are_refused(where, value):
    skeleton, body, binding = rig()
    anim = animation(skeleton, 50)
    getattr(anim, where)[20, 3, 1] = value
    with pytest.raises(MotionError, match="NaN or infinite"):
        motion_from_animation(body, binding, skeleton, anim)


@pytest.mark.parametrize("frames", [0, 1])
def test_a_clip_of_fewer_than_two_frames_is_refused(frames):
    skeleton, body, binding = rig()
    with pytest.raises(MotionError, match=f"the clip has {frames} frame"):
        motion_from_animation(body, binding, skeleton, animation(skeleton, frames))


def test_a_clip_too_short_for_three_states_is_refused():
    skeleton, body, binding = rig()
    with pytest.raises(MotionError, match="gives 2 state\\(s\\) at 30 per second; at least 3"):
        motion_from_animation(body, binding, skeleton, animation(skeleton, 6))  # 5 steps at 120 Hz
    motion, _ = motion_from_animation(body, binding, skeleton, animation(skeleton, 9))  # 8 steps: 3 states
    assert motion.state_count == 3


@pytest.mark.parametrize("offset, message", [
    ((1e30, 0.0, 0.0), "frame 31 joint Hips is 1e\\+30 m from where the root starts \\(a capture stays within "
                       "1000 m\\)"),
    ((1200.0, 0.0, 0.0), "frame 31 joint \\w+ is 1.2e\\+03 m from where the root starts"),
    ((0.0, 60.0, 0.0), "joint Hips jumps 60 m from frame 30 to frame 31 \\(more than 50 m\\)"),
])
def test_joint_positions_no_capture_can_give_are_refused(offset, message):
    skeleton, body, binding = rig()
    frames = 100
    root = np.zeros((frames, 3))
    root[30:] = offset  # from frame 31 (scene frames start at 1) the root is elsewhere
    with pytest.raises(MotionError, match=message):
        motion_from_animation(body, binding, skeleton, animation(skeleton, frames, root_offset=root))
    root[30:] = np.asarray(offset) * 40.0 / np.linalg.norm(offset)  # 40 m away: a long walk, possible
    motion_from_animation(body, binding, skeleton, animation(skeleton, frames, root_offset=root))


def test_a_clip_of_more_states_than_the_limit_is_refused_with_the_cut_to_make():
    skeleton, body, binding = rig()
    frames = 4 * MAX_STATES + 1  # 120 Hz: one state more than the limit at 30 per second
    with pytest.raises(MotionError, match=f"gives {MAX_STATES + 1} states at 30 per second .*more than {MAX_STATES}: "
                                          f"use a part of it, e.g. --frames 5-{5 + 4 * (MAX_STATES - 1)}"):
        motion_from_animation(body, binding, skeleton, animation(skeleton, frames, start=5.0))


def test_the_last_frame_of_the_clip_is_inside_it():
    skeleton, body, binding = rig()
    motion, info = motion_from_animation(body, binding, skeleton, animation(skeleton, 995))  # 995 frames at 120 Hz
    assert info.frame_range == (1.0, 995.0) and info.source_frames[-1] == pytest.approx(993.0)
    assert info.state_index(995) == motion.state_count - 1 and info.state_index(1) == 0
    assert info.state_index(None) == 0
    for frame in (995.5, 0.5, float("nan")):
        with pytest.raises(MotionError, match=r"is outside the clip \(frames 1 to 995\)"):
            info.state_index(frame, "the start frame")


def test_local_rotations_invert_forward_kinematics():
    b = standard_body()
    motion = smooth_random(b, states=30, seed=7, amplitude=2.0)
    world, _, _ = forward_kinematics(b, motion)
    local = local_rotations(b, world)
    np.testing.assert_allclose(np.abs(np.sum(local * motion.rotation, -1)), 1.0, atol=1e-12)
    # and on an armature body, whose rest frames are not the world's
    skeleton, body, binding = rig()
    rng = np.random.default_rng(2)
    rotation = rotvec_to_quat(rng.normal(0, 1.0, (5, body.segment_count, 3)))
    motion = Motion(1 / 30, np.zeros((5, 3)), rotation)
    world, _, _ = forward_kinematics(body, motion)
    np.testing.assert_allclose(np.abs(np.sum(local_rotations(body, world) * rotation, -1)), 1.0, atol=1e-12)
