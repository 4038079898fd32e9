"""How a result's keys play: how many there are, and how smoothly the bones move between them."""
from __future__ import annotations

import numpy as np

from ..engine.skeleton import world_matrices
from .armature_data import action_fcurves, animation_from_action, object_slot, skeleton_from_armature


def pose_key_count(obj, action) -> int:
    """The keys of ``action``'s pose-bone F-Curves (for ``obj``'s slot on Blender 4.4+)."""
    return sum(len(fc.keyframe_points) for fc in action_fcurves(action, object_slot(obj, action))
               if fc.data_path.startswith("pose.bones["))


def max_velocity_step(obj, action, frame_start: float, frame_end: float) -> float:
    """The largest change of a bone head's world velocity from one scene frame to the next (units/s)
    while ``action`` plays on the armature ``obj`` over ``frame_start..frame_end``: its F-Curves as
    Blender evaluates them, through the armature's hierarchy (no constraints)."""
    animation = animation_from_action(obj, action, frame_start=frame_start, frame_end=frame_end)
    heads = world_matrices(skeleton_from_armature(obj), animation)[..., :3, 3]  # (F, K, 3)
    velocity = np.diff(heads, axis=0) * animation.frame_rate
    return float(np.linalg.norm(np.diff(velocity, axis=0), axis=-1).max())
