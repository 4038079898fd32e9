"""How results are keyed: at the states with smooth Bezier curves by default, or every frame.

One Generate on the bundled walk (120 fps) through the panel's settings; its standard character's
motion is then also written with "Key Every Frame", so both keyings of the same states are compared.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO, require_clip  # noqa: E402

from assimilate.blender import addon, key_quality, operators, pipeline, stage_actions  # noqa: E402
from assimilate.blender.armature_data import action_fcurves, object_slot, skeleton_from_armature  # noqa: E402
from assimilate.engine.playback import pose_channels  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
MAX_ANGLE_DEG, MAX_DISTANCE_M = 0.5, 0.002  # issue 24: keys within this of the states


@pytest.fixture(scope="module")
def keyed():
    """``(obj, run, smooth action, every-frame action)`` of one run on the walk."""
    require_clip("cmu", WALK.name)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    assert bpy.ops.assimilate.import_bvh(filepath=str(WALK)) == {"FINISHED"}
    obj = bpy.context.active_object
    settings = obj.assimilate
    settings.key_every_frame = True
    assert operators.request_for(obj, "adapt").key_every_frame  # the panel's option reaches the run
    settings.key_every_frame = False
    run = pipeline.run_stages(obj, settings.source_action, operators.request_for(obj, "adapt"))
    smooth = run.actions["adapt standard"]
    every = stage_actions.write_motion(run.rig, run.analysis, run.generation.adapted["standard"], "every frame",
                                       frame_start=float(bpy.context.scene.frame_start), every_frame=True)
    yield obj, run, smooth, every
    addon.unregister()


def curves(obj, action) -> dict:
    return {(fc.data_path, fc.array_index): fc for fc in action_fcurves(action, object_slot(obj, action))
            if fc.data_path.startswith("pose.bones[")}


def evaluated(obj, action, frames) -> dict:
    """``{(bone, property): (F, n) values}`` of ``action``'s pose channels at ``frames``, as Blender
    evaluates its F-Curves."""
    out = {}
    for (path, index), fc in sorted(curves(obj, action).items()):
        bone, prop = path.split('"')[1], path.rsplit(".", 1)[1]
        out.setdefault((bone, prop), []).append([fc.evaluate(f) for f in frames])
    return {key: np.array(values).T for key, values in out.items()}


def angle_deg(a, b) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)))


def state_frames(run) -> np.ndarray:
    step = stage_actions.scene_fps(bpy.context.scene) / run.analysis.motion.rate
    return bpy.context.scene.frame_start + step * np.arange(run.generation.adapted["standard"].state_count)


def test_keys_go_at_the_states_as_bezier_with_automatic_clamped_handles(keyed):
    obj, run, smooth, every = keyed
    states = state_frames(run)
    assert states[1] - states[0] == pytest.approx(4, abs=1e-3)  # 120 fps, 30 states a second
    for fc in curves(obj, smooth).values():
        co = np.array([k.co for k in fc.keyframe_points])
        assert np.allclose(co[:, 0], states, atol=1e-3)
        assert {k.interpolation for k in fc.keyframe_points} == {"BEZIER"}
        assert {k.handle_left_type for k in fc.keyframe_points} == {"AUTO_CLAMPED"}
        assert {k.handle_right_type for k in fc.keyframe_points} == {"AUTO_CLAMPED"}
    for fc in curves(obj, every).values():  # Key Every Frame: today's keys
        assert len(fc.keyframe_points) == int(states[-1] - states[0]) + 1
        assert {k.interpolation for k in fc.keyframe_points} == {"LINEAR"}
    assert key_quality.pose_key_count(obj, every) > 3.9 * key_quality.pose_key_count(obj, smooth)


def test_the_smooth_keys_play_the_states_and_the_engine_s_frames_between_them(keyed):
    obj, run, smooth, every = keyed
    motion = run.generation.adapted["standard"]
    skeleton = skeleton_from_armature(obj)
    unit = run.analysis.binding.unit_scale  # metres per armature unit
    location, rotation, _ = pose_channels(run.analysis.body, run.analysis.binding, skeleton, motion)
    played = evaluated(obj, smooth, state_frames(run))
    for (bone, prop), values in played.items():
        b = skeleton.names.index(bone)
        if prop == "location":
            assert np.linalg.norm(values - location[:, b], axis=-1).max() * unit <= MAX_DISTANCE_M, bone
        else:
            assert angle_deg(values, rotation[:, b]).max() <= MAX_ANGLE_DEG, bone


def test_quaternions_between_the_keys_stay_as_near_unit_length_as_straight_lines_between_them(keyed):
    obj, run, smooth, every = keyed
    frames = np.arange(state_frames(run)[0], state_frames(run)[-1] + 1)
    keys = {k: v for k, v in evaluated(obj, smooth, state_frames(run)).items() if k[1] == "rotation_quaternion"}
    played = evaluated(obj, smooth, frames)
    chord = max((1.0 - np.linalg.norm(q[1:] + q[:-1], axis=-1) / 2).max() for q in keys.values())  # LINEAR, half-way
    off = max(np.abs(1.0 - np.linalg.norm(played[k], axis=-1)).max() for k in keys)  # Blender normalises them
    assert chord > 0.005  # the walk turns some bones fast enough between states to tell
    assert off <= chord


def test_smooth_keys_are_lighter_and_their_largest_velocity_step_falls(keyed):
    obj, run, smooth, every = keyed
    first, last = state_frames(run)[[0, -1]]
    steps = {name: key_quality.max_velocity_step(obj, action, first, last)
             for name, action in (("smooth", smooth), ("every", every))}
    assert steps["smooth"] < 0.75 * steps["every"], steps


def test_a_second_import_keeps_the_scene_s_frame_rate_and_its_clip_plays_at_its_own_speed(keyed, tmp_path):
    obj = keyed[0]
    scene = bpy.context.scene
    rate = stage_actions.scene_fps(scene)
    assert rate == pytest.approx(120, rel=1e-3)  # the first import, into an empty scene, took the walk's rate
    slow = tmp_path / "walk_at_30.bvh"  # the walk's frames, 30 a second
    slow.write_text(re.sub(r"Frame Time:\s*\S+", "Frame Time: 0.0333333", WALK.read_text()))
    assert bpy.ops.assimilate.import_bvh(filepath=str(slow)) == {"FINISHED"}
    assert stage_actions.scene_fps(scene) == rate  # the results keep playing at their speed
    other = bpy.context.active_object
    walk_span = np.ptp(tuple(obj.assimilate.source_action.frame_range))
    span = np.ptp(tuple(other.animation_data.action.frame_range))
    assert span == pytest.approx(4 * walk_span, rel=1e-3)  # 4 scene frames per frame of the file
    assert bpy.ops.assimilate.import_bvh(filepath=str(slow), set_scene_rate=True) == {"FINISHED"}
    assert stage_actions.scene_fps(scene) == pytest.approx(30, rel=1e-3)  # when asked, it changes


@pytest.mark.parametrize("scene_metres_per_unit", [1.0, 0.01])
def test_a_centimetre_capture_comes_in_standing_in_metres_and_its_goal_is_metres_in_the_scene(
        keyed, scene_metres_per_unit):
    path = require_clip("accad", "Male1_B3_Walk.bvh")  # in centimetres: 180 units tall as the file has it
    units = bpy.context.scene.unit_settings
    units.scale_length = scene_metres_per_unit  # 0.01: a scene whose units are centimetres
    try:
        assert bpy.ops.assimilate.import_bvh(filepath=str(path)) == {"FINISHED"}
        obj = bpy.context.active_object
        assert tuple(obj.scale) == pytest.approx((0.01 / scene_metres_per_unit,) * 3)  # 1.8 m tall in the scene
        settings = obj.assimilate
        settings.goal_offset = (0.0, 5.0 / scene_metres_per_unit, 0.0)  # what the panel holds for "5 m"
        run = pipeline.run_stages(obj, settings.source_action, operators.request_for(obj, "identify"),
                                  stop_after="identify", write=())
    finally:
        units.scale_length = 1.0
    metres = np.linalg.norm(run.result.goal.root_position[0, :2] - run.result.start.root_position[0, :2])
    assert metres == pytest.approx(5.0, rel=1e-6)  # the body goes 5 m ...
    world = metres / run.analysis.binding.unit_scale * scene_metres_per_unit
    assert world == pytest.approx(5.0, rel=1e-6)  # ... and so does the figure in the scene, not 500 m
