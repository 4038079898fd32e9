"""The extension's operators, settings and presets in real Blender (headless bpy), as a user drives them.

The classes are registered from the working tree (``assimilate.blender.addon``, the code the zip
ships; installing the zip itself is tested in test_addon_install.py). A clip is imported with
the Import BVH operator (Blender's importer), properties are set on ``Object.assimilate`` as the
panel sets them, and every operator runs through ``bpy.ops``. In background mode an operator
that reports an ERROR raises RuntimeError carrying the message, after returning CANCELLED.
"""
from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO, extension_in_empty_file, require_clip  # noqa: E402

from assimilate.blender import operators, pipeline, properties, user_presets  # noqa: E402
from assimilate.blender.armature_data import action_fcurves, is_slotted, object_slot  # noqa: E402
from assimilate.blender.clips import analyse_action  # noqa: E402
from assimilate.blender.targets import character_rig  # noqa: E402
from assimilate.engine import run as engine_run  # noqa: E402
from assimilate.engine.options import AnalysisOptions  # noqa: E402
from assimilate.engine.parts import PART_NAMES, load_preset  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
STAGE_OPS = ("identify", "complement", "compose", "adapt", "generate")


def curves(action, obj=None):
    slot = object_slot(obj, action) if obj is not None else None
    return {(fc.data_path, fc.array_index): fc for fc in action_fcurves(action, slot)}


def keys_of(action):
    """Every key's (co, handles, interpolation) of every F-Curve, as bytes."""
    out = {}
    for (path, index), fc in curves(action).items():
        n = len(fc.keyframe_points)
        arrays = []
        for prop in ("co", "handle_left", "handle_right"):
            a = np.empty(2 * n, dtype=np.float32)
            fc.keyframe_points.foreach_get(prop, a)
            arrays.append(a.tobytes())
        out[(path, index)] = tuple(arrays)
    return out


def key_values(fc):
    co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co.reshape(-1, 2)


def state_of_file(scene):
    return (sorted(a.name for a in bpy.data.actions), sorted((m.name, m.frame) for m in scene.timeline_markers))


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """A fresh file with the bundled walk imported through the extension's Import BVH button."""
    require_clip("cmu", WALK.name)
    with extension_in_empty_file(tmp_path_factory) as user:
        assert bpy.ops.assimilate.import_bvh(filepath=str(WALK)) == {"FINISHED"}
        yield bpy.context.active_object.name, user


def armature(name):
    obj = bpy.data.objects[name]
    bpy.context.view_layer.objects.active = obj
    return obj


def test_registration_gives_the_operators_and_the_settings(walk):
    for op in STAGE_OPS + ("import_bvh", "preset_load", "preset_save", "preset_delete", "find_source"):
        assert hasattr(bpy.types, f"ASSIMILATE_OT_{op}"), op
    obj = armature(walk[0])
    s = obj.assimilate
    assert s.source_action == obj.animation_data.action
    assert s.start_frame == 1.0 and tuple(s.goal_offset) == (0.0, 3.0, 0.0)
    assert [p.name for p in s.parts] == list(PART_NAMES)
    assert s.parts["thigh_l"].C_m == 1.0 and s.parts["thigh_l"].C_b == 1.0
    std = load_preset("standard")
    assert s.mass == std.mass and abs(s.parts["head"].mass_share - std.parts["head"].mass_share) < 1e-6
    assert bpy.ops.assimilate.generate.poll()


def test_left_and_right_together_and_the_panel_character(walk):
    s = armature(walk[0]).assimilate
    s.mirror_sides = True
    s.parts["thigh_l"].C_m = 1.7
    assert s.parts["thigh_r"].C_m == pytest.approx(1.7) and s.character_name == "custom"
    s.parts["calf_r"].C_b = 0.4
    assert s.parts["calf_l"].C_b == pytest.approx(0.4)
    s.mirror_sides = False
    s.parts["foot_l"].C_m = 3.0
    assert s.parts["foot_r"].C_m == 1.0
    s.parts["head"].mass_share *= 2  # shares are normalised into the character
    character = properties.character(s)
    assert character.name == "custom" and character.parts["thigh_r"].C_m == pytest.approx(1.7)
    assert sum(p.mass_share for p in character.parts.values()) == pytest.approx(1.0)
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
    assert s.character_name == "standard" and s.parts["thigh_r"].C_m == 1.0 and s.parts["foot_l"].C_m == 1.0
    s.mirror_sides = True


def test_generate_writes_the_stages_actions_markers_and_cost_without_touching_the_source(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    scene = bpy.context.scene
    source = s.source_action
    before = keys_of(source)
    old_actions = {a.name for a in bpy.data.actions}
    assert bpy.ops.assimilate.preset_load(name="strong-muscles") == {"FINISHED"}
    assert bpy.ops.assimilate.generate() == {"FINISHED"}
    new = {a.name: a for a in bpy.data.actions if a.name not in old_actions}
    stem = source.name
    assert set(new) == {f"{stem} | identify | M_R", f"{stem} | complement | M_C0", f"{stem} | complement | M_C1",
                        f"{stem} | compose | M_T", f"{stem} | adapt | strong-muscles"}
    assert keys_of(source) == before, "the source action changed"
    assert source.use_fake_user
    final = new[f"{stem} | adapt | strong-muscles"]
    assert obj.animation_data.action == final
    if is_slotted(final):  # 4.4+: assigned through its slot
        assert obj.animation_data.action_slot is not None and obj.animation_data.action_slot == final.slots[0]
    else:
        assert bpy.app.version < (4, 4, 0)
    marks = {m.name: m.frame for m in scene.timeline_markers}
    assert set(marks) >= {"I", "S*", "S**", "G"} and marks["I"] < marks["S*"] < marks["S**"] < marks["G"]
    fig = json.loads(s.last_report)["report"]
    assert fig["notes"] == []  # I and G stand on the floor; the paper's characters have the standard's proportions
    assert marks["S*"] == round(fig["identify"]["s_star"]) and marks["S**"] == round(fig["identify"]["s_star_star"])
    assert fig["quality"]["strong-muscles"]["goal_root_error_cm"] < 1.0 and 0 < fig["costs"]["h_over_g"] < 1
    for name in (f"{stem} | compose | M_T", f"{stem} | adapt | strong-muscles"):
        fcs = curves(new[name], obj)
        bones = {p.split('"')[1] for p, _ in fcs if p.startswith("pose.bones")}
        assert len(bones) >= 16
        for bone in bones:  # 3 location + 4 quaternion channels per written bone
            path = f'pose.bones["{bone}"]'
            assert {(f"{path}.location", i) for i in range(3)} <= set(fcs)
            assert {(f"{path}.rotation_quaternion", i) for i in range(4)} <= set(fcs)
        counts = {len(fc.keyframe_points) for (p, _), fc in fcs.items() if p.startswith("pose.bones")}
        assert counts == {round((marks["G"] - marks["I"]) / 4) + 1}  # keys at the states: 120 fps, 30 a second
        assert new[name].frame_range[:] == pytest.approx((marks["I"], marks["G"]), abs=0.5)
        for fc in fcs.values():
            assert np.isfinite(key_values(fc)).all()
    cost = curves(new[f"{stem} | compose | M_T"], obj)[('["assimilate_cost_g"]', 0)]
    g = key_values(cost)
    assert g[0, 0] == marks["I"] and g[-1, 0] == marks["G"]
    assert g[0, 1] == 0.0 and (g[:, 1] >= 0).all() and g[:, 1].max() > 0
    own = key_values(curves(final, obj)[('["assimilate_cost_g"]', 0)])  # the character's own g, same frames
    np.testing.assert_array_equal(own[:, 0], g[:, 0])
    assert own[0, 1] == 0.0 and np.isfinite(own).all() and not np.allclose(own[:, 1], g[:, 1])


def test_the_panel_character_gives_what_the_pipeline_gives_for_that_preset(walk):
    """Generate with the strong-muscles preset loaded = run_stages with that preset (the CLI's path)."""
    obj = armature(walk[0])
    stem = obj.assimilate.source_action.name
    panel = bpy.data.actions[f"{stem} | adapt | strong-muscles"]
    request = pipeline.StageRequest(characters={"standard": load_preset("standard"),
                                                "strong-muscles": load_preset("strong-muscles")},
                                    keep_earlier=True)  # the panel's result stays, to compare with
    run = pipeline.run_stages(obj, obj.assimilate.source_action, request, write=("adapt",))
    direct = run.actions["adapt strong-muscles"]
    a, b = curves(panel, obj), curves(direct, obj)
    assert set(a) == set(b) and ('["assimilate_cost_g"]', 0) in b  # every front end writes the character's g
    worst = max(np.abs(key_values(a[k]) - key_values(b[k])).max() for k in a if k[0].startswith("pose.bones"))
    assert worst < 1e-5
    for action in (direct, run.actions["adapt standard"]):
        bpy.data.actions.remove(action)
    pipeline.assign(obj, panel)


@pytest.mark.parametrize("op, labels", [
    ("identify", ["identify | M_R"]),
    ("complement", ["complement | M_C0", "complement | M_C1"]),
    ("compose", ["compose | M_T"]),
    ("adapt", ["adapt | standard"]),
])
def test_each_stage_button_writes_its_own_actions(walk, op, labels):
    obj = armature(walk[0])
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
    stem = obj.assimilate.source_action.name
    old = {a.as_pointer() for a in bpy.data.actions}
    assert getattr(bpy.ops.assimilate, op)() == {"FINISHED"}
    new = [a for a in bpy.data.actions if a.as_pointer() not in old]
    assert sorted(a.name.split(".")[0] for a in new) == sorted(f"{stem} | {label}" for label in labels)
    assert obj.animation_data.action in new
    fig = json.loads(obj.assimilate.last_report)
    assert fig["stage"] == op
    if op == "identify":  # M_R spans S* .. S** of the source: one key per scene frame
        (action,) = new
        ident = fig["report"]["identify"]
        assert action.frame_range[1] - action.frame_range[0] == pytest.approx(
            round(ident["s_star_star"]) - round(ident["s_star"]), abs=2)


def test_current_pose_start_is_the_pose_at_that_frame(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    source = s.source_action
    pipeline.assign(obj, source)
    bpy.context.scene.frame_set(121)
    rig, standard, options = character_rig(obj), load_preset("standard"), AnalysisOptions()
    capture = analyse_action(obj, source, standard, options)

    def state(choice):
        chosen = pipeline.engine_choice(obj, source, rig, choice, options.rate)
        return engine_run.chosen_state(chosen, capture, capture, None, rig.skeleton, standard, options, "start")
    pose, frame = state(pipeline.StateChoice(pose=True)), state(pipeline.StateChoice(frame=121))
    assert np.linalg.norm(pose.root_position - frame.root_position) < 0.03  # the source states are filtered
    dots = np.abs(np.sum(pose.rotation * frame.rotation, axis=-1))
    assert np.degrees(2 * np.arccos(np.clip(dots, 0, 1))).max() < 10
    s.start_frame = 121
    try:
        assert bpy.ops.assimilate.identify() == {"FINISHED"}
        by_frame = json.loads(s.last_report)["report"]["identify"]
        pipeline.assign(obj, source)
        bpy.context.scene.frame_set(121)
        s.start_mode = "POSE"
        assert bpy.ops.assimilate.identify() == {"FINISHED"}
        by_pose = json.loads(s.last_report)["report"]["identify"]
        assert abs(by_pose["s_star"] - by_frame["s_star"]) <= 8  # within two states (4 frames each)
        assert by_pose["s_star_star"] == by_frame["s_star_star"]
    finally:
        s.start_mode, s.start_frame = "ACTION", 1
        bpy.context.scene.frame_set(1)


def test_presets_save_reload_delete_and_refuse_broken_files(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    user = walk[1]
    s.parts["upperarm_l"].C_m = 2.5
    s.mass = 72.0
    assert bpy.ops.assimilate.preset_save(name="my arms") == {"FINISHED"}
    data = json.loads((user / "my arms.json").read_text())
    assert data["mass_kg"] == 72.0 and data["parts"]["upperarm_r"]["C_m"] == 2.5
    assert ("my arms", "user") in user_presets.available()
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
    assert s.mass == 60.0 and s.parts["upperarm_r"].C_m == 1.0
    assert bpy.ops.assimilate.preset_load(name="my arms") == {"FINISHED"}
    assert s.mass == 72.0 and s.parts["upperarm_r"].C_m == 2.5 and s.character_name == "my arms"
    with pytest.raises(RuntimeError, match="shipped preset"):
        bpy.ops.assimilate.preset_save(name="standard")
    with pytest.raises(RuntimeError, match="shipped preset"):
        bpy.ops.assimilate.preset_delete(name="weak-segments")

    marker = user / "executed"
    (user / "code.json").write_text(f"__import__('pathlib').Path({str(marker)!r}).touch()")
    (user / "unknown-part.json").write_text(json.dumps({"name": "unknown-part", "parts": {"tail": {"C_m": 2}}}))
    for name, message in (("code", "not a valid JSON"), ("unknown-part", "unknown part 'tail'")):
        with pytest.raises(RuntimeError, match=message):
            bpy.ops.assimilate.preset_load(name=name)
        assert s.mass == 72.0 and s.character_name == "my arms"  # unchanged
    assert not marker.exists()
    assert bpy.ops.assimilate.preset_delete(name="my arms") == {"FINISHED"}
    assert not (user / "my arms.json").exists()
    for f in ("code.json", "unknown-part.json"):
        (user / f).unlink()
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}


def test_shipped_presets_are_valid_and_documented():
    readme = (REPO / "README.md").read_text()
    names = user_presets.shipped()
    assert {"standard", "strong-muscles", "weak-segments", "heavy", "light-slender", "child", "elderly"} <= set(names)
    for name in names:
        preset = load_preset(name)
        assert preset.name == name and f"`{name}`" in readme
    assert all(p.C_m == 2.0 for p in load_preset("strong-muscles").parts.values())
    assert all(p.C_b == 0.5 for p in load_preset("weak-segments").parts.values())


# --- bad input: greyed out with a reason, or CANCELLED with a message and nothing changed ---------

def _problem(obj):
    bpy.context.view_layer.objects.active = obj
    return operators.stage_problem(bpy.context)


def test_buttons_are_greyed_out_with_a_reason(walk, tmp_path):
    obj = armature(walk[0])
    bpy.context.view_layer.objects.active = None
    assert "no active object" in operators.stage_problem(bpy.context)
    assert not bpy.ops.assimilate.generate.poll()
    with pytest.raises(RuntimeError):
        bpy.ops.assimilate.generate()

    empty = bpy.data.objects.new("Empty", None)
    bpy.context.scene.collection.objects.link(empty)
    assert "not an armature" in _problem(empty)

    arm = bpy.data.objects.new("Still", bpy.data.armatures.new("Still"))
    bpy.context.scene.collection.objects.link(arm)
    assert "has no animation" in _problem(arm)
    assert not bpy.ops.assimilate.identify.poll()

    obj.assimilate.start_frame = 5000
    assert "outside" in _problem(obj)
    obj.assimilate.start_frame = 1

    linked = _linked(obj, tmp_path)  # a linked (library) armature
    assert linked.library is not None and "linked from" in _problem(linked)
    for op in STAGE_OPS:
        assert not getattr(bpy.ops.assimilate, op).poll()

    for other in (empty, arm, linked):
        bpy.context.scene.collection.objects.unlink(other)
    bpy.data.objects.remove(empty)
    bpy.data.objects.remove(arm)
    armature(walk[0])


def _linked(obj, folder):
    """``obj`` written to a library file in ``folder`` and linked back into the scene."""
    path = folder / "lib.blend"
    bpy.data.libraries.write(str(path), {obj})
    with bpy.data.libraries.load(str(path), link=True) as (_, linked):
        linked.objects = [obj.name]
    bpy.context.scene.collection.objects.link(linked.objects[0])
    return linked.objects[0]


def _cancelled(op, match):
    scene = bpy.context.scene
    before = state_of_file(scene)
    obj = bpy.context.active_object
    assigned = obj.animation_data.action if obj.animation_data else None
    with pytest.raises(RuntimeError, match=match):
        getattr(bpy.ops.assimilate, op)()
    assert state_of_file(scene) == before
    assert (obj.animation_data.action if obj.animation_data else None) == assigned


def test_bad_input_is_cancelled_with_a_message_and_nothing_changes(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    source = s.source_action

    s.goal_offset = (0.0, 25.0, 0.0)  # far beyond the walk
    _cancelled("generate", "from anywhere the source goes")
    s.goal_offset = (0.0, 0.0, 3.0)  # "3 m ahead" typed as Y-up
    _cancelled("generate", "3 m above the floor")
    s.goal_offset = (0.0, 3.0, 0.0)

    broken = source.copy()  # an action with a NaN key
    broken.name = "broken"
    fc = next(fc for fc in curves(broken).values() if fc.data_path.endswith("location"))
    fc.keyframe_points[3].co[1] = float("nan")
    s.source_action = broken
    _cancelled("identify", "NaN")
    s.source_action = source
    bpy.data.actions.remove(broken)

    s.also_adapt = "no-such-preset"
    _cancelled("adapt", "unknown preset 'no-such-preset'")
    s.also_adapt = ""

    # a skeleton that does not map: two bones, keyed
    data = bpy.data.armatures.new("Stick")
    stick = bpy.data.objects.new("Stick", data)
    bpy.context.scene.collection.objects.link(stick)
    bpy.context.view_layer.objects.active = stick
    bpy.ops.object.mode_set(mode="EDIT")
    for name, head, tail in (("a", (0, 0, 0), (0, 0, 1)), ("b", (0, 0, 1), (0, 0, 2))):
        bone = data.edit_bones.new(name)
        bone.head, bone.tail = head, tail
    bpy.ops.object.mode_set(mode="OBJECT")
    for frame in (1, 20):
        stick.pose.bones["a"].location = (0, 0, frame / 10)
        stick.pose.bones["a"].keyframe_insert("location", frame=frame)
    assert operators.stage_problem(bpy.context) is None
    _cancelled("generate", "(?i)map|bone|part")
    action = stick.animation_data.action
    bpy.data.objects.remove(stick)
    bpy.data.armatures.remove(data)
    bpy.data.actions.remove(action)
    armature(walk[0])


def test_undo_removes_what_a_stage_wrote(walk):
    """Headless bpy has a window manager and one window, and memfile undo works there. A call from
    Python pushes the operator's undo step only when asked (``undo=True``, as a button press does)
    and only for operators with the UNDO flag; ed.undo() then goes back to the step before."""
    for op in STAGE_OPS + ("import_bvh", "preset_load"):
        assert {"REGISTER", "UNDO"} <= set(getattr(bpy.types, f"ASSIMILATE_OT_{op}").bl_options), op
    obj = armature(walk[0])
    name = obj.name
    obj.assimilate.keep_earlier = True  # compose adds an Action (replacing the earlier M_T would keep the names)
    scene = bpy.context.scene
    before = state_of_file(scene)
    source_keys = keys_of(obj.assimilate.source_action)
    assigned = obj.animation_data.action.name
    assert bpy.ops.ed.undo_push(message="before compose") == {"FINISHED"}
    assert not bpy.ops.ed.undo.poll()  # nothing to undo yet
    assert bpy.ops.assimilate.compose("EXEC_DEFAULT", True) == {"FINISHED"}
    assert state_of_file(scene) != before
    assert bpy.ops.ed.undo.poll()
    assert bpy.ops.ed.undo() == {"FINISHED"}
    scene = bpy.context.scene  # undo reloads the data: fetch everything again
    assert state_of_file(scene) == before
    obj = bpy.data.objects[name]
    assert obj.animation_data.action.name == assigned
    assert keys_of(obj.assimilate.source_action) == source_keys
    obj.assimilate.keep_earlier = False


def test_a_start_in_mid_air_is_told_in_the_panel(walk):
    # the run-jump-walk's first frame is mid-stride in a run, both feet off the floor: nothing can
    # bear I or G (I moved), and the complements can only glide there
    path = require_clip("accad", "Male1_C20_Run2Jump2Walk.bvh")
    assert bpy.ops.assimilate.import_bvh(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.active_object
    try:
        assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
        assert bpy.ops.assimilate.identify() == {"FINISHED"}
        notes = json.loads(obj.assimilate.last_report)["report"]["notes"]
        assert [note.split(" ", 1)[0] for note in notes] == ["I", "G"]
        assert all("has no foot on the floor" in note and "mid-air" in note for note in notes)
    finally:
        armature(walk[0])


# --- what is kept, what is refused: issue 20 ----------------------------------------------------

def test_every_result_action_is_in_the_file_saved_and_opened_again(walk, tmp_path):
    obj = armature(walk[0])
    s = obj.assimilate
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
    s.also_adapt = "weak-segments"  # the last character: its Action is played by nothing
    try:
        assert bpy.ops.assimilate.generate() == {"FINISHED"}
    finally:
        s.also_adapt = ""
    written = set(json.loads(s.last_report)["report"]["actions"].values())
    assert len(written) == 5 and all(bpy.data.actions[name].use_fake_user for name in written)  # M_T is standard's
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    code = "import bpy, json, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); " \
           "print('ACTIONS' + json.dumps(sorted(a.name for a in bpy.data.actions)))"
    opened = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    names = json.loads(next(line for line in opened.stdout.splitlines() if line.startswith("ACTIONS"))[7:])
    assert set(written) <= set(names), set(written) - set(names)  # the last character's was lost


@pytest.mark.parametrize("name", ["../outside", "/tmp/outside", "C:outside", "a/b", "a\\b", "..", "x..y", "con",
                                  "NUL", "Com1", "lpt9.json", "aux.txt", "trailing."])
def test_preset_names_are_names_never_paths_nor_devices(walk, tmp_path, name):
    obj = armature(walk[0])
    s = obj.assimilate
    user = walk[1]
    outside = tmp_path / "outside.json"
    outside.write_text(json.dumps({"name": "outside", "mass_kg": 90}))
    before = sorted(user.iterdir())
    for op in ("preset_load", "preset_save", "preset_delete"):
        with pytest.raises(RuntimeError, match="is not a preset name"):
            getattr(bpy.ops.assimilate, op)(name=str(outside.with_suffix("")) if name == "/tmp/outside" else name)
    s.also_adapt = f"strong-muscles, {name}"
    try:
        _cancelled("adapt", "is not a preset name")
    finally:
        s.also_adapt = ""
    assert outside.exists() and sorted(user.iterdir()) == before and s.mass == 60.0


def test_a_saved_preset_has_the_users_umask_and_a_huge_or_deep_one_is_refused_in_one_line(walk):
    obj = armature(walk[0])
    user = walk[1]
    mask = os.umask(0o022)
    try:
        assert bpy.ops.assimilate.preset_save(name="mine") == {"FINISHED"}
    finally:
        os.umask(mask)
    assert stat.S_IMODE((user / "mine.json").stat().st_mode) == 0o644
    assert bpy.ops.assimilate.preset_delete(name="mine") == {"FINISHED"}
    (user / "deep.json").write_text('{"name": "deep", "parts": ' + "[" * 100_000 + "]" * 100_000 + "}")
    (user / "long.json").write_text('{"name": "long", "mass_kg": [' + ", ".join(["1.5"] * 200_000) + "]}")
    (user / "giant.json").write_text('{"name": "giant", "mass_kg": 1e308}')
    try:
        for name, words in (("deep", "nested more than 8 levels deep"),
                            ("long", "mass_kg must be a number, got [1.5"),
                            ("giant", "mass_kg must be a number from 1 to 1000")):
            with pytest.raises(RuntimeError, match=re.escape(words)) as error:
                bpy.ops.assimilate.preset_load(name=name)
            assert len(str(error.value)) < 300 and "Traceback" not in str(error.value)
        assert obj.assimilate.mass == 60.0
    finally:
        for name in ("deep", "long", "giant"):
            (user / f"{name}.json").unlink()


def test_a_source_with_an_infinite_key_is_refused_naming_the_cause(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    source = s.source_action
    broken = source.copy()
    broken.name = "infinite"
    fc = next(fc for fc in curves(broken).values() if fc.data_path.endswith("location"))
    fc.keyframe_points[3].co[1] = float("inf")  # Blender keeps it as the largest float32
    s.source_action = broken
    try:
        _cancelled("identify", "not a possible motion: in frame 4 joint .* m from where the root starts")
    finally:
        s.source_action = source
        bpy.data.actions.remove(broken)


def test_the_last_frame_of_the_source_is_a_start_inside_it(walk):
    obj = armature(walk[0])
    s = obj.assimilate
    last = s.source_action.frame_range[1]  # 995: the last state is at frame 993.04
    s.start_frame = last
    try:
        assert bpy.ops.assimilate.identify() == {"FINISHED"}
    finally:
        s.start_frame = 1


def test_a_library_override_runs_the_stages_and_a_linked_armature_is_told_to_make_one(walk, tmp_path):
    rig = _linked(armature(walk[0]), tmp_path)
    assert "make a library override of it first" in _problem(rig)
    override = rig.override_hierarchy_create(bpy.context.scene, bpy.context.view_layer, do_fully_editable=True)
    assert override.library is None and override.data.library is not None  # its armature data stays linked
    before = {a.as_pointer() for a in bpy.data.actions}
    try:
        assert _problem(override) is None and bpy.ops.assimilate.identify() == {"FINISHED"}
        (new,) = [a for a in bpy.data.actions if a.as_pointer() not in before]
        assert new.library is None and new.use_fake_user and override.animation_data.action == new
    finally:
        for action in [a for a in bpy.data.actions if a.as_pointer() not in before]:
            bpy.data.actions.remove(action)
        library = rig.library
        bpy.data.objects.remove(override)
        bpy.data.libraries.remove(library)
        armature(walk[0])


def test_a_process_that_registers_the_add_on_exits_cleanly():
    """Blender 4.2's bpy module crashes at exit with an operator, a menu entry or a CLI command still
    registered (4.5 hangs): the add-on unregisters itself when Python exits."""
    code = "import bpy; from assimilate.blender import addon; addon.register(); print('registered')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert done.returncode == 0 and "registered" in done.stdout, (done.returncode, done.stderr[-500:])
