import pytest
bpy = pytest.importorskip("bpy", reason="needs Blender's Python module (pip wheel 'bpy')")

# Known-answer tests of the Blender layer against Blender's own evaluation, on real clips.
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from assimilate.blender import armature_data, bvh  # noqa: E402
from assimilate.engine.skeleton import world_matrices  # noqa: E402

CLIPS = [
    ("cmu", "12_01_walk.bvh"),
    ("cmu", "08_01_walk_daz.bvh"),
    ("cmu", "131_01_start_walk_stop_metres.bvh"),
    ("cmu", "01_01_jumps.bvh"),
    ("accad", "Female1_A01_Stand.bvh"),
    ("accad", "Male1_B3_Walk.bvh"),
    ("accad", "Female1_B09_WalkTurnLeft90.bvh"),
    ("accad", "Male1_B25_CrouchToWalk.bvh"),
    ("accad", "Male1_C20_Run2Jump2Walk.bvh"),
]


def bvh_frame_count(path) -> int:
    """The ``Frames:`` count written in a BVH file."""
    with open(path, "r", encoding="utf-8", errors="replace") as file:
        for line in file:
            if line.strip().lower().startswith("frames:"):
                return int(line.split(":", 1)[1])
    raise ValueError(f"no Frames: line in {path}")


@pytest.fixture(autouse=True)
def empty_scene():
    bvh.new_empty_scene()
    yield


def data_counts():
    return {name: len(getattr(bpy.data, name)) for name in ("objects", "armatures", "actions")}


def blender_world(obj, names, frame):
    """``(K, 4, 4)`` Blender's own pose bone world matrices at an integer scene frame."""
    bpy.context.scene.frame_set(int(frame))
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    world = np.array(evaluated.matrix_world)
    return np.array([world @ np.array(evaluated.pose.bones[n].matrix) for n in names])


def skeleton_size(skeleton):
    points = np.concatenate((skeleton.head, skeleton.tail))
    return float(np.ptp(points, axis=0).max())


def key_snapshot(obj, action):
    """Every F-Curve of the action for ``obj``: path, index, keys and interpolation, raw arrays."""
    snap = {}
    for fc in armature_data.action_fcurves(action, armature_data.object_slot(obj, action)):
        n = len(fc.keyframe_points)
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        handles = np.empty(4 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("handle_left", handles[: 2 * n])
        fc.keyframe_points.foreach_get("handle_right", handles[2 * n:])
        interp = np.empty(n, dtype=np.int32)
        fc.keyframe_points.foreach_get("interpolation", interp)
        snap[(fc.data_path, fc.array_index)] = (co.tobytes(), handles.tobytes(), interp.tobytes())
    return snap


@pytest.mark.parametrize("sub,name", CLIPS, ids=[c[1] for c in CLIPS])
def test_world_matrices_match_blender(sub, name, mocap_clip):
    path = mocap_clip(sub, name)
    obj = bvh.import_bvh(path)
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, obj.animation_data.action)

    assert animation.frame_count == bvh_frame_count(path)
    assert skeleton.names == tuple(b.name for b in obj.data.bones)
    assert animation.location.shape == (animation.frame_count, len(skeleton.names), 3)
    assert animation.rotation.shape == (animation.frame_count, len(skeleton.names), 4)
    np.testing.assert_allclose(np.linalg.norm(animation.rotation, axis=-1), 1.0, atol=1e-12)

    ours = world_matrices(skeleton, animation)
    tolerance = 1e-5 * skeleton_size(skeleton)
    count = animation.frame_count
    for i in sorted({0, 1, count // 3, count // 2, count - 1}):
        theirs = blender_world(obj, skeleton.names, animation.scene_frames()[i])
        np.testing.assert_allclose(ours[i], theirs, rtol=0, atol=tolerance, err_msg=f"frame {i}")


@pytest.mark.parametrize("sub,name", [("cmu", "12_01_walk.bvh"), ("accad", "Male1_B3_Walk.bvh")])
def test_euler_channels_match_blender(sub, name, mocap_clip):
    """``rotate_mode="NATIVE"`` keys ``rotation_euler`` in the file's order (ZYX, ZXY)."""
    obj = bvh.import_bvh(mocap_clip(sub, name), rotate_mode="NATIVE")
    assert obj.pose.bones[0].rotation_mode not in ("QUATERNION", "AXIS_ANGLE")
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, obj.animation_data.action)
    ours = world_matrices(skeleton, animation)
    for i in (0, animation.frame_count // 2, animation.frame_count - 1):
        theirs = blender_world(obj, skeleton.names, animation.scene_frames()[i])
        np.testing.assert_allclose(ours[i], theirs, atol=1e-5 * skeleton_size(skeleton))


def test_axis_angle_euler_and_bezier_keys_match_blender(mocap_clip):
    """Hand-keyed BEZIER curves (the ``FCurve.evaluate`` path) in three rotation modes."""
    obj = bvh.import_bvh(mocap_clip("accad", "Female1_A01_Stand.bvh"))
    obj.animation_data.action = None
    bones = obj.pose.bones
    for pb in bones:        # unkeyed channels hold their current value in Blender: make it rest
        pb.location, pb.rotation_quaternion = (0, 0, 0), (1, 0, 0, 0)
    modes = {bones[1].name: "AXIS_ANGLE", bones[2].name: "YZX", bones[3].name: "QUATERNION"}
    rng = np.random.default_rng(0)
    for frame in (1, 4, 9):
        for name, mode in modes.items():
            pb = bones[name]
            pb.rotation_mode = mode
            if mode == "AXIS_ANGLE":
                pb.rotation_axis_angle = (rng.uniform(-2, 2), *rng.normal(size=3))
                pb.keyframe_insert("rotation_axis_angle", frame=frame)
            elif mode == "QUATERNION":
                pb.rotation_quaternion = rng.normal(size=4)
                pb.keyframe_insert("rotation_quaternion", frame=frame)
            else:
                pb.rotation_euler = rng.uniform(-2, 2, size=3)
                pb.keyframe_insert("rotation_euler", frame=frame)
            pb.location = rng.normal(size=3)
            pb.keyframe_insert("location", frame=frame)
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, obj.animation_data.action)
    assert animation.frame_count == 9
    ours = world_matrices(skeleton, animation)
    for i, frame in enumerate(animation.scene_frames()):
        theirs = blender_world(obj, skeleton.names, frame)
        np.testing.assert_allclose(ours[i], theirs, atol=1e-5 * skeleton_size(skeleton))


def test_frame_step_and_range_interpolate_like_blender(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"))
    action = obj.animation_data.action
    full = armature_data.animation_from_action(obj, action)
    half = armature_data.animation_from_action(obj, action, frame_start=10, frame_end=20, frame_step=0.5)
    assert half.frame_count == 21 and half.frame_step == 0.5 and half.start_frame == 10
    assert half.frame_rate == pytest.approx(2 * full.frame_rate)
    np.testing.assert_allclose(half.location[::2], full.location[9:20], atol=1e-9)
    fc = next(f for f in armature_data.action_fcurves(action, armature_data.object_slot(obj, action))
              if f.data_path.endswith("location"))
    bone = armature_data.skeleton_from_armature(obj).index(fc.data_path.split('"')[1])
    expected = [fc.evaluate(f) for f in half.scene_frames()]
    np.testing.assert_allclose(half.location[:, bone, fc.array_index], expected, atol=1e-5)


def test_animation_from_action_is_fast(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "131_01_start_walk_stop_metres.bvh"))
    start = time.perf_counter()
    animation = armature_data.animation_from_action(obj, obj.animation_data.action)
    elapsed = time.perf_counter() - start
    print(f"animation_from_action: {animation.frame_count} frames x {animation.location.shape[1]} bones "
          f"in {elapsed * 1000:.1f} ms")
    assert animation.frame_count == 995
    assert elapsed < 0.5


@pytest.mark.parametrize("rotate_mode", ["QUATERNION", "NATIVE"])
def test_round_trip_through_a_new_action(rotate_mode, mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"), rotate_mode=rotate_mode)
    original = obj.animation_data.action
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, original)
    before_keys = key_snapshot(obj, original)
    counts = data_counts()

    new = armature_data.write_action(obj, "roundtrip", skeleton.names, animation.location,
                                     animation.rotation, frame_start=animation.start_frame)

    assert new != original and new.name.startswith("roundtrip")
    assert data_counts()["actions"] == counts["actions"] + 1
    assert obj.animation_data.action == new
    assert original.use_fake_user
    assert key_snapshot(obj, original) == before_keys
    assert all(pb.rotation_mode == "QUATERNION" for pb in obj.pose.bones)
    if armature_data.is_slotted(new):
        assert len(new.slots) == 1
        assert obj.animation_data.action_slot == new.slots[0]
        assert new.slots[0].identifier == "OB" + obj.name
        bag = new.layers[0].strips[0].channelbag(new.slots[0])
        assert {g.name for g in bag.groups} == set(skeleton.names)
    else:
        assert {g.name for g in new.groups} == set(skeleton.names)
    fcurves = armature_data.action_fcurves(new, armature_data.object_slot(obj, new))
    assert len(fcurves) == 7 * len(skeleton.names)
    assert all(kp.interpolation == "LINEAR" for fc in fcurves[:3] for kp in fc.keyframe_points)

    back = armature_data.animation_from_action(obj, new)
    assert back.frame_count == animation.frame_count and back.start_frame == animation.start_frame
    np.testing.assert_allclose(back.location, animation.location, rtol=0, atol=1e-6 * skeleton_size(skeleton))
    np.testing.assert_allclose(back.rotation, animation.rotation, rtol=0, atol=1e-6)
    # and Blender plays the new action as the original
    theirs = blender_world(obj, skeleton.names, animation.scene_frames()[100])
    np.testing.assert_allclose(world_matrices(skeleton, animation)[100], theirs,
                               atol=1e-5 * skeleton_size(skeleton))


def test_write_action_subset_of_bones_and_frame_step(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"))
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, obj.animation_data.action, frame_end=50)
    chosen = list(skeleton.names[:3])
    new = armature_data.write_action(obj, "subset", skeleton.names, animation.location, animation.rotation,
                                     frame_start=5, frame_step=2, bone_names=chosen)
    fcurves = armature_data.action_fcurves(new, armature_data.object_slot(obj, new))
    assert {fc.data_path.split('"')[1] for fc in fcurves} == set(chosen)
    assert len(fcurves) == 7 * len(chosen)
    assert tuple(fcurves[0].keyframe_points[1].co) == (7.0, pytest.approx(animation.location[1, 0, 0], abs=1e-6))


def test_custom_property_curve_evaluates_to_values(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"))
    skeleton = armature_data.skeleton_from_armature(obj)
    animation = armature_data.animation_from_action(obj, obj.animation_data.action, frame_end=30)
    new = armature_data.write_action(obj, "with_cost", skeleton.names, animation.location,
                                     animation.rotation, frame_start=1)
    values = np.random.default_rng(1).uniform(0, 10, size=30)
    fcurve = armature_data.write_custom_property_curve(obj, new, "assimilate_cost", values, 1, 1.0)
    assert fcurve.data_path == '["assimilate_cost"]'
    assert fcurve in armature_data.action_fcurves(new, armature_data.object_slot(obj, new))
    scene = bpy.context.scene
    for i, value in enumerate(values):
        scene.frame_set(1 + i)
        assert obj["assimilate_cost"] == pytest.approx(value, rel=1e-6)
    # writing again replaces the curve rather than adding a second one
    armature_data.write_custom_property_curve(obj, new, "assimilate_cost", values * 2, 1, 1.0)
    paths = [fc.data_path for fc in armature_data.action_fcurves(new, armature_data.object_slot(obj, new))]
    assert paths.count('["assimilate_cost"]') == 1
    scene.frame_set(3)
    assert obj["assimilate_cost"] == pytest.approx(2 * values[2], rel=1e-6)


def test_export_bvh_reimports(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("accad", "Female1_A01_Stand.bvh"))
    skeleton = armature_data.skeleton_from_armature(obj)
    path = bpy.app.tempdir + "assimilate_export_test.bvh"
    bvh.export_bvh(obj, path, 1, 40)
    assert bvh_frame_count(path) == 40
    again = bvh.import_bvh(path)
    assert again != obj
    assert armature_data.skeleton_from_armature(again).names == skeleton.names


# --- bad input -------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    counts = data_counts()
    with pytest.raises(ValueError, match="not found"):
        bvh.import_bvh(tmp_path / "nope.bvh")
    assert data_counts() == counts


@pytest.mark.parametrize("text", ["", "\n\n", "{\"json\": true}\n", "ROOT Hips\n{\n}\n", "\x00\x01binary"])
def test_not_a_bvh_file(tmp_path, text):
    path = tmp_path / "clip.bvh"
    path.write_text(text)
    counts = data_counts()
    with pytest.raises(ValueError, match="not a BVH file"):
        bvh.import_bvh(path)
    assert data_counts() == counts


def test_a_file_the_importer_would_fail_on_is_refused_before_it_and_leaves_nothing(tmp_path):
    path = tmp_path / "broken.bvh"
    path.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET a b c\n}\nMOTION\nFrames: 2\nFrame Time: 0.01\n")
    counts = data_counts()
    with pytest.raises(ValueError, match="BVH line 4: OFFSET has a value that is not a number") as info:
        bvh.import_bvh(path)
    assert "\n" not in str(info.value)
    assert data_counts() == counts


def test_no_frames(tmp_path, mocap_clip):
    text = mocap_clip("accad", "Female1_A01_Stand.bvh").read_text()
    path = tmp_path / "noframes.bvh"
    path.write_text(text[: text.index("MOTION")] + "MOTION\nFrames: 0\nFrame Time: 0.0333333\n")
    counts = data_counts()
    with pytest.raises(ValueError, match="no frames"):
        bvh.import_bvh(path)
    assert data_counts() == counts


def test_nan_key_is_rejected(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"))
    action = obj.animation_data.action
    fc = next(f for f in armature_data.action_fcurves(action, armature_data.object_slot(obj, action))
              if f.data_path == 'pose.bones["LeftLeg"].rotation_quaternion' and f.array_index == 2)
    fc.keyframe_points[10].co[1] = math.nan
    counts = data_counts()
    with pytest.raises(ValueError, match=r"bone 'LeftLeg': rotation_quaternion\[2\].*non-finite") as info:
        armature_data.animation_from_action(obj, action)
    assert "\n" not in str(info.value)
    assert data_counts() == counts


def test_write_action_rejects_bad_arrays(mocap_clip):
    obj = bvh.import_bvh(mocap_clip("cmu", "12_01_walk.bvh"))
    skeleton = armature_data.skeleton_from_armature(obj)
    k = len(skeleton.names)
    location, rotation = np.zeros((5, k, 3)), np.tile([1.0, 0, 0, 0], (5, k, 1))
    original = obj.animation_data.action
    counts = data_counts()
    bad = location.copy()
    bad[2, 4, 1] = np.inf
    with pytest.raises(ValueError, match=f"bone '{skeleton.names[4]}'.*non-finite"):
        armature_data.write_action(obj, "bad", skeleton.names, bad, rotation, frame_start=1)
    with pytest.raises(ValueError, match="expected location"):
        armature_data.write_action(obj, "bad", skeleton.names, location[:, :3], rotation, frame_start=1)
    with pytest.raises(ValueError, match="not in the skeleton"):
        armature_data.write_action(obj, "bad", skeleton.names, location, rotation, frame_start=1,
                                   bone_names=["NoSuchBone"])
    assert data_counts() == counts
    assert obj.animation_data.action == original
