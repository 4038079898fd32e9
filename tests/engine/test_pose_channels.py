"""States back to an armature's pose channels: the round trip through Blender's pose evaluation."""
import numpy as np

from assimilate.engine.body import body_from_skeleton
from assimilate.engine.mapping import map_bones
from assimilate.engine.motion import Motion, motion_from_animation
from assimilate.engine.parts import standard_preset
from assimilate.engine.playback import pose_channels
from assimilate.engine.rotations import quat_multiply, quat_conjugate, quat_to_rotvec, rotvec_to_quat
from assimilate.engine.skeleton import SkeletonAnimation, world_matrices

from skeletons import cmu_bones, make_skeleton, scale_matrix


def _random_motion(body, states=40, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(states) / 30.0
    rotvec = 0.3 * np.sin(2 * np.pi * 0.7 * t[:, None, None] + rng.uniform(0, 6, (1, body.segment_count, 3)))
    root = body.joint_offset[0] + np.stack((0.5 * t, 0.1 * np.sin(t), 0.02 * np.cos(3 * t)), -1)
    return Motion(1 / 30.0, root, rotvec_to_quat(rotvec))


def test_pose_channels_replay_the_motion_through_blenders_pose_evaluation():
    # a centimetre armature under an object scale of 0.01, with a root bone above the pelvis
    skeleton = make_skeleton(cmu_bones(root=True), unit=1.0, object_matrix=scale_matrix(0.01))
    body, binding = body_from_skeleton(skeleton, map_bones(skeleton), standard_preset())
    motion = _random_motion(body)
    location, rotation, driven = pose_channels(body, binding, skeleton, motion)
    assert driven.sum() == body.segment_count and not driven.all()  # fingers and the root bone hold still
    np.testing.assert_allclose(rotation[:, ~driven], np.broadcast_to([1.0, 0, 0, 0], rotation[:, ~driven].shape))
    animation = SkeletonAnimation(30.0, 1.0, 1.0, location, rotation)
    again, _ = motion_from_animation(body, binding, skeleton, animation, rate=30.0, cutoff=None)
    np.testing.assert_allclose(again.root_position, motion.root_position, atol=1e-9)
    difference = quat_to_rotvec(quat_multiply(quat_conjugate(motion.rotation), again.rotation))
    assert np.abs(difference).max() < 1e-9
    # and Blender's own formula places the pelvis bone where the motion's root is (metres -> units)
    world = world_matrices(skeleton, animation)
    np.testing.assert_allclose(world[:, binding.bone_index[0], :3, 3] * binding.unit_scale, motion.root_position,
                               atol=1e-9)
