"""A capture onto the animator's own character: rigs made in the test (Mixamo and Unreal names, an
A-pose with rolled bones, legs 20 % shorter and longer, a child, Blender's human metarig and the
Rigify rig generated from it), two real captures, the stages run on each rig's own body."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from character_rigs import humanoid, rolled  # noqa: E402
from conftest import REPO, append_rigify_rigs, require_clip  # noqa: E402

from assimilate.blender import addon, pipeline, stage_actions  # noqa: E402
from assimilate.blender.armature_data import action_fcurves, object_slot  # noqa: E402
from assimilate.blender.clips import import_clip  # noqa: E402
from assimilate.blender.rigify import CONTROL_OF  # noqa: E402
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


def _make_rigs(rigify_blend) -> dict:
    rigs = {}
    for name, scheme, legs, arms in (("mixamo", "mixamo", 1.0, 0.0), ("unreal", "unreal", 1.0, 0.0),
                                     ("a_pose_rolled", "mixamo", 1.0, 45.0), ("legs_short", "unreal", 0.8, 0.0),
                                     ("legs_long", "unreal", 1.2, 0.0)):
        bones = humanoid(scheme, leg_scale=legs, arm_down_deg=arms)
        rigs[name] = new_armature(name, bones, rolls=rolled(bones) if name == "a_pose_rolled" else None)
    rigs["child"] = new_armature("child", humanoid("mixamo", leg_scale=0.62 / 0.68, height_scale=0.68))
    rigs["metarig"], rigs["rigify"] = append_rigify_rigs(rigify_blend)
    return rigs


@pytest.fixture(scope="module")
def scene(rigify_blend):
    """A fresh file: the bundled walk and the CMU 12_01 walk imported, and the rigs."""
    import addon_utils

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("rigify", default_set=True)
    addon.register()
    clips = {"131_01": import_clip(require_clip("cmu", WALK.name)),
             "12_01": import_clip(require_clip("cmu", "12_01_walk.bvh"))}
    rigs = _make_rigs(rigify_blend)
    yield clips, rigs
    addon.unregister()
    addon_utils.disable("rigify", default_set=True)


class _Runs(dict):
    """Each capture onto each rig, 2 m ahead, for the standard character, run when first asked for:
    ``{(clip, rig): (run, source keys before, after, the rig's action after the run)}``."""

    def __init__(self, clips, rigs):
        super().__init__()
        self.clips, self.rigs = clips, rigs

    def __missing__(self, key):
        clip, rig = key
        source = self.clips[clip]
        action = source.animation_data.action
        before = _keys(action, source)
        request = pipeline.StageRequest(goal_offset=(0.0, 2.0, 0.0), target=self.rigs[rig],
                                        characters={"standard": load_preset("standard")})
        run = pipeline.run_stages(source, action, request)
        self[key] = run, before, _keys(action, source), run.rig.obj.animation_data.action.name
        return self[key]


@pytest.fixture(scope="module")
def runs(scene):
    return _Runs(*scene)


@pytest.mark.parametrize("rig", RIGS)
@pytest.mark.parametrize("clip", ("131_01", pytest.param("12_01", marks=pytest.mark.ends)))
def test_the_capture_goes_onto_the_rig_reaching_g_with_its_feet_planted_and_its_stride_scaled(runs, clip, rig):
    run, before, after, assigned = runs[clip, rig]
    assert after == before  # the source action's keys, bit for bit
    assert run.rig.obj.name == (rig if rig != "rigify" else "rig")
    assert assigned == f"{run.report.source.action} on {run.rig.obj.name} | compose | M_T"  # plays on the rig
    quality, retarget = run.report.quality["standard"], run.report.retarget
    assert quality.goal_root_error_cm < 1.0 and quality.goal_joint_error_deg < 1.0
    assert quality.junction_jump_ratio <= 1.0  # no junction pops more than the capture's 95th percentile
    own = run.result.capture.dynamics
    assert quality.foot_skate_cm_per_frame <= foot_skate(own.soles, own.planted)
    assert abs(retarget.stride_ratio / retarget.leg_length_ratio - 1.0) < 0.1
    assert retarget.baked_onto_controls == (rig == "rigify")
    assert abs(quality.planted_sole_height_cm.median) < 1.0
    assert _reused_standing_height(run) < 0.01  # where the capture stands, the rig's soles are on the floor


def test_the_rigify_controls_are_keyed_at_the_states_with_smooth_curves(runs):
    run = runs["131_01", "rigify"][0]
    step = stage_actions.scene_fps(bpy.context.scene) / run.analysis.motion.rate
    controls = [fc for fc in action_fcurves(run.actions["compose"], None) if fc.data_path.startswith("pose.bones[")
                and len(fc.keyframe_points) > 1]  # not the IK/FK switches' one key
    assert len(controls) >= 3 * len(CONTROL_OF)
    for fc in controls:
        frames = np.array([k.co[0] for k in fc.keyframe_points])
        assert np.all(np.diff(frames) == round(step)), fc.data_path  # 120 fps: every 4th frame, 30 a second
        assert {k.interpolation for k in fc.keyframe_points} == {"BEZIER"}
        assert {(k.handle_left_type, k.handle_right_type) for k in fc.keyframe_points} == {("AUTO_CLAMPED",) * 2}


def _reused_standing_height(run) -> float:
    """m: the largest height above or below the floor (as the foot stands at rest) of a foot's lowest
    sole point, over the reused states where the capture has that foot planted."""
    generation, analysis = run.generation, run.analysis
    ident, composition = generation.identification, generation.composition
    first = composition.reused[0]
    count = ident.s_star_star - ident.s_star + 1
    motion = generation.adapted["standard"]
    _, frames, position = forward_kinematics(analysis.body, motion)
    soles = sole_positions(analysis.body, position, frames)[first:first + count]
    height = soles[..., 2] - generation.contact.floor_height(soles[..., :2]) - rest_clearance(analysis.body)
    planted = run.result.capture.dynamics.planted[ident.s_star:ident.s_star_star + 1].any(axis=-1)
    return float(np.abs(height.min(axis=-1)[planted]).max())


def test_a_stronger_shorter_character_still_steps_into_g_3_m_ahead(scene):
    clips, rigs = scene
    source = clips["131_01"]
    request = pipeline.StageRequest(goal_offset=(0.0, 3.0, 0.0), target=rigs["child"],
                                    characters={"standard": load_preset("standard"),
                                                "strong-muscles": load_preset("strong-muscles")})
    run = pipeline.run_stages(source, source.animation_data.action, request)
    for name, quality in run.report.quality.items():
        assert quality.goal_root_error_cm < 1.0, name
    assert set(run.report.adaptation) == {"strong-muscles"}
    assert run.report.retarget.leg_length_ratio < 0.7


def _segment_axes(obj, analysis, names, frames):
    """``(F, N, 3)``: where bones ``names`` of ``obj`` point, played by Blender at ``frames``: each
    segment's long axis (its joint towards the next joint, the body's ``axis`` in the bone's frame)."""
    body = analysis.body
    axis = {body.segment_names[b]: body.axis[b] for b in range(body.segment_count)}
    out = []
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        world = np.array(obj.matrix_world)
        out.append([(world @ np.array(obj.pose.bones[n].matrix))[:3, :3] @ axis[n] for n in names])
    axes = np.array(out)
    return axes / np.linalg.norm(axes, axis=-1, keepdims=True)


@pytest.mark.parametrize("rig", ("a_pose_rolled", "legs_short", "metarig", "rigify"))
def test_every_mapped_bone_points_where_the_capture_s_bone_points(scene, runs, rig):
    """Played by Blender, each mapped bone of the rig that has one capture bone to follow points
    where that bone points, at every state, whatever the two rest poses (T or A, bone rolls): the
    trunk, neck, head and arms; the legs are the leg IK's (they plant the feet), the feet turn about
    the vertical only. Rigify's FK spine cannot bend its lower spine apart from its pelvis, so there
    the limbs and the head are checked."""
    from assimilate.blender import stage_actions
    from assimilate.blender.targets import character_rig

    clips, _ = scene
    source = clips["131_01"]
    run = runs["131_01", rig][0]
    capture, captured = character_rig(source), run.result.capture  # the capture on its own armature
    frames = [1 + 4 * t for t in range(0, run.analysis.motion.state_count, 12)]
    ours = stage_actions.write_motion(run.rig, run.analysis, run.analysis.motion, "carried", frame_start=1.0)
    theirs = stage_actions.write_motion(capture, captured, captured.motion, "captured", frame_start=1.0)
    skipped = LEG_CLASSES | {"pelvis"} | ({"lumbar", "thoracic", "neck"} if rig == "rigify" else set())
    theirs_of = captured.binding.bone_map.classes()
    checked = {cls: (bones[0], theirs_of[cls][0]) for cls, bones in run.analysis.binding.bone_map.classes().items()
               if cls not in skipped and len(bones) == 1 and len(theirs_of.get(cls, ())) == 1}
    assert {"head", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r", "clavicle_l"} <= set(checked), checked
    pairs = list(checked.values())
    mine = _segment_axes(run.rig.obj, run.analysis, [a for a, _ in pairs], frames)
    theirs_axes = _segment_axes(source, captured, [b for _, b in pairs], frames)
    assert _degrees(mine, theirs_axes).max() < 2.0
    for action in (ours, theirs):
        bpy.data.actions.remove(action)


def _degrees(a, b):
    a, b = np.asarray(a), np.asarray(b)
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_the_capture_s_own_armature_as_the_rig_gives_the_same_results_as_no_rig(scene):
    clips, _ = scene
    source = clips["12_01"]
    action = source.animation_data.action
    reports, keys = [], []
    for target in (None, source):
        request = pipeline.StageRequest(goal_offset=(0.0, 2.0, 0.0), target=target,
                                        characters={"standard": load_preset("standard")})
        run = pipeline.run_stages(source, action, request)
        report = {k: v for k, v in run.report.to_json().items() if k not in ("seconds", "actions")}
        reports.append(report)
        keys.append({label: _keys(a, source) for label, a in run.actions.items()})
    assert "retarget" not in reports[0]
    assert reports[1] == reports[0]
    assert keys[1] == keys[0]


def _refused(source, target, words):
    before = sorted(a.name for a in bpy.data.actions)
    request = pipeline.StageRequest(goal_offset=(0.0, 2.0, 0.0), target=target,
                                    characters={"standard": load_preset("standard")})
    with pytest.raises(ValueError, match=words) as error:
        pipeline.run_stages(source, source.animation_data.action, request)
    assert "\n" not in str(error.value)
    assert sorted(a.name for a in bpy.data.actions) == before  # nothing written


def test_a_rig_that_cannot_take_the_results_is_refused_in_one_line_and_nothing_is_written(scene, tmp_path):
    clips, _ = scene
    source = clips["12_01"]
    mesh = bpy.data.objects.new("Plane", bpy.data.meshes.new("Plane"))
    _refused(source, mesh, "'Plane' is not an armature")
    squashed = new_armature("squashed", humanoid("mixamo"))
    squashed.scale = (1.0, 1.0, 0.5)
    bpy.context.view_layer.update()
    _refused(source, squashed, "non-uniform scale")
    tied = new_armature("tied", humanoid("mixamo"))
    tied.pose.bones["mixamorig:LeftForeArm"].constraints.new("COPY_ROTATION")
    _refused(source, tied, "mixamorig:LeftForeArm.*constraint")
    driven = new_armature("driven", humanoid("mixamo"))
    driven.pose.bones["mixamorig:Head"].driver_add("rotation_quaternion", 1)
    _refused(source, driven, "mixamorig:Head.*driver")
    legless = new_armature("legless", [b for b in humanoid("mixamo") if "Leg" not in b[0] and "Foot" not in b[0]
                                       and "Toe" not in b[0]])
    _refused(source, legless, "(?i)leg")
    library = tmp_path / "hero.blend"
    hero = new_armature("LinkedHero", humanoid("unreal"))
    bpy.data.libraries.write(str(library), {hero})
    bpy.data.objects.remove(hero)
    with bpy.data.libraries.load(str(library), link=True) as (data_from, data_to):
        data_to.objects = ["LinkedHero"]
    linked = data_to.objects[0]
    _refused(source, linked, "linked from .*make a library override")
    for obj in (mesh, squashed, tied, driven, legless, linked):
        bpy.data.objects.remove(obj)


def test_a_generated_rigify_rig_s_found_bones_as_rows_keep_it_baked_onto_its_controls(scene):
    # the panel's Find Bones rows of a generated rig name its ORG- bones; as the override they must
    # keep the results on the FK controls (not keys on ORG- bones, which the rig's constraints override)
    from assimilate.blender.bone_map_ops import automatic_map
    from assimilate.blender.targets import character_rig

    clips, rigs = scene
    rows = automatic_map(rigs["rigify"]).classes()
    assert all(bone.startswith("ORG-") for bones in rows.values() for bone in bones)
    rows["toe_l"] = []  # one edit by hand: the left toe unmapped
    rig = character_rig(clips["131_01"], rigs["rigify"], override=rows)
    assert rig.baked and rig.rig.bone_map.classes() == {cls: bones for cls, bones in rows.items() if bones}
