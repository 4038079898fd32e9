"""A capture onto the animator's own character: rigs made in the test (Mixamo and Unreal names, an
A-pose with rolled bones, legs 20 % shorter and longer, a child, Blender's human metarig and the
Rigify rig generated from it), two real captures, the stages run on each rig's own body."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from character_rigs import humanoid, rolled  # noqa: E402
from conftest import REPO, require_clip  # noqa: E402

from assimilate.blender import addon, pipeline  # noqa: E402
from assimilate.blender.armature_data import action_fcurves, object_slot  # noqa: E402
from assimilate.blender.clips import import_clip  # noqa: E402
from assimilate.blender.rigs import new_armature  # noqa: E402
from assimilate.engine.contact import rest_clearance, sole_positions  # noqa: E402
from assimilate.engine.kinematics import forward_kinematics  # noqa: E402
from assimilate.engine.parts import load_preset  # noqa: E402
from assimilate.engine.stages.quality import foot_skate  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
RIGS = ("mixamo", "unreal", "a_pose_rolled", "legs_short", "legs_long", "child", "metarig", "rigify")
LEG_CLASSES = {f"{p}_{s}" for p in ("thigh", "calf", "foot", "toe") for s in "lr"}


def _keys(action, obj):
    """Every key of every F-Curve of ``action`` (for ``obj``'s slot), as bytes."""
    out = {}
    for fc in action_fcurves(action, object_slot(obj, action)):
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[(fc.data_path, fc.array_index)] = co.tobytes()
    return out


def _make_rigs() -> dict:
    rigs = {}
    for name, scheme, legs, arms in (("mixamo", "mixamo", 1.0, 0.0), ("unreal", "unreal", 1.0, 0.0),
                                     ("a_pose_rolled", "mixamo", 1.0, 45.0), ("legs_short", "unreal", 0.8, 0.0),
                                     ("legs_long", "unreal", 1.2, 0.0)):
        bones = humanoid(scheme, leg_scale=legs, arm_down_deg=arms)
        rigs[name] = new_armature(name, bones, rolls=rolled(bones) if name == "a_pose_rolled" else None)
    rigs["child"] = new_armature("child", humanoid("mixamo", leg_scale=0.62 / 0.68, height_scale=0.68))
    bpy.ops.object.armature_human_metarig_add()
    rigs["metarig"] = bpy.context.active_object
    bpy.ops.pose.rigify_generate()  # about 4-10 s: once for the module
    rigs["rigify"] = next(o for o in bpy.data.objects if o.type == "ARMATURE" and o.name == "rig")
    return rigs


@pytest.fixture(scope="module")
def scene(mocap_clip=None):
    """A fresh file: the bundled walk and the CMU 12_01 walk imported, and the rigs."""
    import addon_utils

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("rigify", default_set=True)
    addon.register()
    clips = {"131_01": import_clip(require_clip("cmu", WALK.name)),
             "12_01": import_clip(require_clip("cmu", "12_01_walk.bvh"))}
    rigs = _make_rigs()
    yield clips, rigs
    addon.unregister()


@pytest.fixture(scope="module")
def runs(scene):
    """Each capture onto each rig, 2 m ahead, for the standard character: ``{(clip, rig): (run, source keys
    before, after, the rig's action after the run)}``."""
    clips, rigs = scene
    out = {}
    for clip, source in clips.items():
        action = source.animation_data.action
        for rig in RIGS:
            before = _keys(action, source)
            request = pipeline.StageRequest(goal_offset=(0.0, 2.0, 0.0), target=rigs[rig],
                                            characters={"standard": load_preset("standard")})
            run = pipeline.run_stages(source, action, request)
            out[clip, rig] = run, before, _keys(action, source), run.rig.obj.animation_data.action.name
    return out


@pytest.mark.parametrize("rig", RIGS)
@pytest.mark.parametrize("clip", ("131_01", "12_01"))
def test_the_capture_goes_onto_the_rig_reaching_g_with_its_feet_planted_and_its_stride_scaled(runs, clip, rig):
    run, before, after, assigned = runs[clip, rig]
    assert after == before  # the source action's keys, bit for bit
    assert run.rig.obj.name == (rig if rig != "rigify" else "rig")
    assert assigned == f"{run.report['source']['action']} on {run.rig.obj.name} | compose | M_T"  # plays on the rig
    quality, retarget = run.report["quality"]["standard"], run.report["retarget"]
    assert quality["goal_root_error_cm"] < 1.0 and quality["goal_joint_error_deg"] < 1.0
    assert quality["junction_jump_ratio"] <= 1.0  # no junction pops more than the capture's 95th percentile
    own = run.rig.source.dynamics
    assert quality["foot_skate_cm_per_frame"] <= foot_skate(own.soles, own.planted)
    ratio = retarget["leg_length_ratio"]
    assert abs(retarget["stride_ratio"] / ratio - 1.0) < 0.1
    assert abs(quality["planted_sole_height_cm"]["median"]) < 1.0
    assert _reused_standing_height(run) < 0.01  # where the capture stands, the rig's soles are on the floor


def _reused_standing_height(run) -> float:
    """m: the largest height above or below the floor (as the foot stands at rest) of a foot's lowest
    sole point, over the reused states where the capture has that foot planted."""
    generation, rig = run.generation, run.rig
    ident, composition = generation.identification, generation.composition
    first = composition.reused[0]
    count = ident.s_star_star - ident.s_star + 1
    motion = generation.adapted["standard"]
    _, frames, position = forward_kinematics(rig.analysis.body, motion)
    soles = sole_positions(rig.analysis.body, position, frames)[first:first + count]
    height = soles[..., 2] - generation.contact.floor_height(soles[..., :2]) - rest_clearance(rig.analysis.body)
    planted = rig.source.dynamics.planted[ident.s_star:ident.s_star_star + 1].any(axis=-1)
    return float(np.abs(height.min(axis=-1)[planted]).max())


def test_a_stronger_shorter_character_still_steps_into_g_3_m_ahead(scene):
    clips, rigs = scene
    source = clips["131_01"]
    request = pipeline.StageRequest(goal_offset=(0.0, 3.0, 0.0), target=rigs["child"],
                                    characters={"standard": load_preset("standard"),
                                                "strong-muscles": load_preset("strong-muscles")})
    run = pipeline.run_stages(source, source.animation_data.action, request)
    for name, quality in run.report["quality"].items():
        assert quality["goal_root_error_cm"] < 1.0, name
    assert set(run.report["adaptation"]) == {"strong-muscles"}
    assert run.report["retarget"]["leg_length_ratio"] < 0.7
