"""The stages' results into Blender: one new Action per stage result and character, markers.

Never touches the source action: every result is written to a new Action (see
``armature_data.write_action``, which keeps the previously assigned one with a fake user), and
keeps a fake user itself.
"""
from __future__ import annotations

import numpy as np

import bpy

from ..engine.motion import Motion
from ..engine.playback import pose_channels
from ..engine.skeleton import SkeletonAnimation, world_matrices
from ..engine.stages.compose import resample_for_output
from . import rigify
from .armature_data import skeleton_from_armature, write_action
from .results import RESULT_TAG


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def write_motion(rig, analysis, motion: Motion, name: str, *, frame_start: float,
                 every_frame: bool = False) -> bpy.types.Action:
    """Write ``motion`` (states at the working rate, on the body of ``analysis``: the clip on the rig
    ``rig``, a :class:`targets.CharacterRig`) as a new Action on ``rig.obj`` for the scene's frame
    rate: pose channels of its bones, or on a generated Rigify rig its FK controls (:mod:`.rigify`).

    The keys go at the states (every ``scene fps / working rate`` frames), Bezier with automatic
    clamped handles, so velocities run on smoothly between them; ``every_frame`` keys every scene
    frame instead, LINEAR between the states as the engine resamples them. The Action keeps a fake
    user, so that it is saved with the file whether or not anything plays it."""
    fps = scene_fps(bpy.context.scene)
    if rig.baked:
        location, rotation, _ = pose_channels(analysis.body, analysis.binding, rig.skeleton, motion)
        world = world_matrices(rig.skeleton, SkeletonAnimation(motion.rate, frame_start, fps / motion.rate,
                                                               location, rotation))
        action = rigify.bake(rig.obj, rigify.control_worlds(rig.obj, rig.skeleton, world), name,
                             frame_start=frame_start, frame_step=fps / motion.rate, every_frame=every_frame)
        action.use_fake_user = True
        action[RESULT_TAG] = name
        return action
    skeleton = skeleton_from_armature(rig.obj)
    keyed = resample_for_output(motion, fps) if every_frame else motion
    location, rotation, driven = pose_channels(analysis.body, analysis.binding, skeleton, keyed)
    bones = rig.keyed_bones(analysis) or [skeleton.names[k] for k in np.flatnonzero(driven)]
    action = write_action(rig.obj, name, skeleton.names, location, rotation, frame_start=frame_start,
                          frame_step=1.0 if every_frame else fps / motion.rate, bone_names=bones,
                          smooth=not every_frame)
    action.use_fake_user = True  # saved with the file whether or not anything plays it
    action[RESULT_TAG] = name  # ours: a later run of the same name may replace it
    return action


def state_frame(state_index: int, motion_rate: float, frame_start: float) -> int:
    """The scene frame where a working-rate state lands."""
    return int(round(frame_start + state_index * scene_fps(bpy.context.scene) / motion_rate))


def add_markers(marks: dict, motion_rate: float, frame_start: float) -> None:
    """Timeline markers ``{name: state index}`` (replacing older ones of the same names)."""
    markers = bpy.context.scene.timeline_markers
    for name, index in marks.items():
        for old in [m for m in markers if m.name == name]:
            markers.remove(old)
        markers.new(name, frame=state_frame(index, motion_rate, frame_start))
