"""Motions back into an armature's pose channels: what plays a motion on the armature it was read
from (the inverse of :func:`motion.motion_from_animation`)."""
from __future__ import annotations

import numpy as np

from .body import ArmatureBinding, Body
from .kinematics import forward_kinematics
from .motion import Motion
from .rotations import matrix_to_quat, quat_make_continuous
from .skeleton import Skeleton


def pose_channels(body: Body, binding: ArmatureBinding, skeleton: Skeleton, motion: Motion) -> tuple:
    """The armature's pose channels that play ``motion``: the inverse of :func:`motion.motion_from_animation`.

    Returns ``(location (T, K, 3), rotation (T, K, 4), driven (K,) bool)`` in the armature's units
    and bone rest frames (Blender's pose basis). Only the root bone gets a location; bones that
    are not segments (fingers, toes without a part, bones above the root) hold their rest pose.
    """
    _, world, position = forward_kinematics(body, motion)
    T, K = motion.state_count, len(skeleton.names)
    location = np.zeros((T, K, 3))
    rotation = np.zeros((T, K, 4))
    rotation[..., 0] = 1.0
    rest = skeleton.rest_matrix[:, :3, :3]
    rest = rest / np.linalg.norm(rest, axis=-2, keepdims=True)
    obj = skeleton.object_matrix
    obj_rotation = obj[:3, :3] / np.linalg.norm(obj[:3, :3], axis=0, keepdims=True)
    basis = np.empty((T, body.segment_count, 3, 3))
    for segment, bone in enumerate(binding.bone_index):
        if segment == 0:  # the root bone: its ancestors hold their rest pose, so M = object @ rest @ basis
            basis[:, 0] = np.einsum("ji,kj,tkl->til", rest[bone], obj_rotation, world[:, 0])
            head = (position[:, 0] / binding.unit_scale - obj[:3, 3]) @ np.linalg.inv(obj[:3, :3]).T
            location[:, bone] = (head - skeleton.rest_matrix[bone, :3, 3]) @ rest[bone]
        else:
            parent_bone = binding.bone_index[body.parents[segment]]
            relative = rest[parent_bone].T @ rest[bone]
            basis[:, segment] = np.einsum("ji,tkj,tkl->til", relative, world[:, body.parents[segment]],
                                          world[:, segment])
    rotation[:, binding.bone_index] = quat_make_continuous(matrix_to_quat(basis), axis=0)
    driven = np.zeros(K, dtype=bool)
    driven[binding.bone_index] = True
    return location, rotation, driven
