"""Every panel, sub-panel, list and dynamic menu of the extension drawn in real Blender, in every state
an animator meets (no armature, an armature without animation, a source, after Generate, after an
error), through a layout that records what is drawn and checks every call against Blender's own
UILayout (its functions, their keywords, the properties and operators named). The character rig's
bone map rows: found, edited by hand, used by Generate, saved and loaded into another rig."""
from __future__ import annotations

import ast
import json
import re
from types import SimpleNamespace

import pytest

bpy = pytest.importorskip("bpy")

from character_rigs import humanoid  # noqa: E402
from conftest import REPO, extension_in_empty_file, require_clip  # noqa: E402

from assimilate.blender import addon, panel, properties, user_presets  # noqa: E402
from assimilate.blender.rigs import new_armature  # noqa: E402
from assimilate.engine.mapping import read_map_file  # noqa: E402
from assimilate.engine.options import STATE_RATE  # noqa: E402
from assimilate.engine.parts import PART_NAMES, load_preset  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
UI = bpy.types.UILayout.bl_rna


def operator_properties(idname: str):
    """The properties operator ``idname`` takes (AssertionError when there is no such operator)."""
    module, op = idname.split(".")
    assert hasattr(bpy.types, f"{module.upper()}_OT_{op}"), f"no operator {idname}"
    return getattr(getattr(bpy.ops, module), op).get_rna_type().properties


class Recorder:
    """Stands in for a UILayout (none exists in background mode): each call is checked against
    ``UILayout``'s RNA (function, keywords, the data's property, the operator and its properties)
    and logged as ``(function, what, keywords)``; containers return recorders, ``operator`` an
    object that takes only the operator's own properties. Lists draw their items."""

    def __init__(self, log, context):
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "_context", context)

    def __setattr__(self, name, value):
        assert name in UI.properties, f"UILayout has no attribute {name}"
        self._log.append(("set", name, value))
        object.__setattr__(self, name, value)

    def __getattr__(self, name):
        assert name in UI.functions, f"UILayout has no function {name}"

        def call(*args, **kwargs):
            self._check(name, kwargs)
            self._log.append((name, None, kwargs))
            return Recorder(self._log, self._context)
        return call

    def _check(self, name, kwargs):
        parameters = UI.functions[name].parameters
        unknown = set(kwargs) - set(parameters.keys())
        assert not unknown, f"UILayout.{name} takes no {unknown}"

    def _child(self):
        return Recorder(self._log, self._context)

    def label(self, **kwargs):
        self._check("label", kwargs)
        self._log.append(("label", kwargs.get("text", ""), kwargs))

    def prop(self, data, name, **kwargs):
        self._check("prop", kwargs)
        assert name in data.bl_rna.properties, f"{data} has no property {name}"
        self._log.append(("prop", name, kwargs))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        self._check("prop_search", kwargs)
        assert name in data.bl_rna.properties and search_name in search_data.bl_rna.properties
        self._log.append(("prop_search", name, kwargs))

    def operator(self, idname, **kwargs):
        self._check("operator", kwargs)
        known = operator_properties(idname)
        self._log.append(("operator", idname, kwargs))

        class OperatorProperties:
            def __setattr__(self, key, value):
                assert key in known, f"{idname} has no property {key}"
                object.__setattr__(self, key, value)
        return OperatorProperties()

    def operator_menu_enum(self, idname, prop, **kwargs):
        self._check("operator_menu_enum", kwargs)
        assert prop in operator_properties(idname)
        self._log.append(("operator", idname, kwargs))

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kwargs):
        self._check("template_list", kwargs)
        ui_list = getattr(bpy.types, list_type)
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self._log.append(("template_list", prop, kwargs))
        for index, item in enumerate(getattr(data, prop)):
            ui_list.draw_item(SimpleNamespace(), self._context, self._child(), data, item, 0, active_data,
                              active_prop, index)


def panels():
    return [cls for cls in panel.CLASSES if issubclass(cls, bpy.types.Panel)]


def draw_all(context=None) -> dict:
    """``{panel: log}`` of every panel whose poll passes, drawn (``draw_header`` too) in ``context``."""
    context = context or bpy.context
    drawn = {}
    for cls in panels():
        if hasattr(cls, "poll") and not cls.poll(context):
            continue
        log = []
        fake = SimpleNamespace(layout=Recorder(log, context))
        if hasattr(cls, "draw_header"):
            cls.draw_header(fake, context)
        cls.draw(fake, context)
        drawn[cls.__name__] = log
    return drawn


def of(log, kind):
    return [what for k, what, _ in log if k == kind]


def enum_identifiers(data, name) -> tuple:
    """The items a (dynamic) EnumProperty offers now, as Blender asks its callback with a context:
    assigning an identifier no item has is refused with the list of those there are."""
    with pytest.raises(TypeError) as refused:
        setattr(data, name, "\x01")
    return ast.literal_eval(re.search(r"not found in (\(.*\))", str(refused.value)).group(1))


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A fresh file with the extension, one preset of the user's, and nothing else yet."""
    with extension_in_empty_file(tmp_path_factory):
        user_presets.save("my-hero", load_preset("heavy"))
        yield tmp_path_factory.mktemp("maps")


def active(obj):
    bpy.context.view_layer.objects.active = obj
    return obj


def test_every_dynamic_menu_lists_its_items_the_preset_menu_the_shipped_and_the_user_s(scene):
    dynamic = set()
    for cls in addon.CLASSES:
        for prop in cls.bl_rna.properties:
            if prop.type == "ENUM" and not prop.is_enum_flag and not len(prop.enum_items):
                dynamic.add((cls.__name__, prop.identifier))
    assert dynamic == {("AssimilateSettings", "preset")}  # a new one: call its items here too
    obj = new_armature("menu", humanoid("mixamo"))
    items = enum_identifiers(obj.assimilate, "preset")
    assert set(user_presets.shipped()) < set(items) and "my-hero" in items
    obj.assimilate.preset = "my-hero"
    assert bpy.ops.assimilate.preset_load.poll() is False  # not the active object yet
    active(obj)
    assert bpy.ops.assimilate.preset_load() == {"FINISHED"}  # the menu's pick, as Load with no name
    assert obj.assimilate.character_name == "my-hero" and obj.assimilate.mass == load_preset("heavy").mass


def test_with_no_armature_the_panel_offers_generate_greyed_and_import(scene):
    bpy.context.view_layer.objects.active = None
    drawn = draw_all()
    assert list(drawn) == ["VIEW3D_PT_assimilate"]  # the sub-panels need an armature
    ops = of(drawn["VIEW3D_PT_assimilate"], "operator")
    assert ops == ["assimilate.generate", "assimilate.import_bvh"]
    assert not bpy.ops.assimilate.generate.poll()
    assert "Select an armature, or import a BVH clip" in of(drawn["VIEW3D_PT_assimilate"], "label")


def test_an_armature_without_animation_draws_its_settings_and_every_sub_panel_closed(scene):
    obj = active(new_armature("still", humanoid("unreal")))
    drawn = draw_all()
    assert set(drawn) == {"VIEW3D_PT_assimilate", "VIEW3D_PT_assimilate_results", "VIEW3D_PT_assimilate_stages",
                          "VIEW3D_PT_assimilate_advanced"}  # no character rig: no bone map
    main = drawn["VIEW3D_PT_assimilate"]
    assert of(main, "operator")[0] == "assimilate.generate"
    assert not bpy.ops.assimilate.generate.poll()  # greyed: "'still' has no animation ..."
    assert of(drawn["VIEW3D_PT_assimilate_results"], "label") == ["No run yet: press Generate"]
    for name in ("VIEW3D_PT_assimilate_stages", "VIEW3D_PT_assimilate_advanced"):
        assert "DEFAULT_CLOSED" in getattr(bpy.types, name).bl_options
    assert of(drawn["VIEW3D_PT_assimilate_stages"], "operator") == [f"assimilate.{s}" for s in
                                                                    ("identify", "complement", "compose", "adapt")]
    assert of(drawn["VIEW3D_PT_assimilate_advanced"], "prop") == ["budget", "state_rate", "cutoff"]
    bpy.data.objects.remove(obj)


def _walk():
    require_clip("cmu", WALK.name)
    if "131_01_start_walk_stop_metres" not in bpy.data.objects:
        assert bpy.ops.assimilate.import_bvh(filepath=str(WALK)) == {"FINISHED"}
    return active(bpy.data.objects["131_01_start_walk_stop_metres"])


def test_with_a_source_the_layout_is_generate_first_presets_with_words_and_a_checklist(scene):
    obj = _walk()
    main = draw_all()["VIEW3D_PT_assimilate"]
    ops = [(what, kw) for k, what, kw in main if k == "operator"]
    assert ops[0][0] == "assimilate.generate" and ops[1][0] == "assimilate.import_bvh"
    assert [entry[:2] for entry in main[:3]] == [("row", None), ("set", "scale_y"), ("operator", "assimilate.generate")]
    assert main[1][2] > 1  # Generate's row is scaled up: the large first button
    buttons = {what: kw for what, kw in ops}
    for op, text in (("preset_load", "Load"), ("preset_save", "Save As"), ("preset_delete", "Delete")):
        assert buttons[f"assimilate.{op}"]["text"] == text
    assert buttons["assimilate.preset_load"]["icon"] != buttons["assimilate.import_bvh"]["icon"]
    checklist = [kw["text"] for what, kw in ops if what == "assimilate.toggle_adapt"]
    assert checklist == [name for name, _ in user_presets.available()] and "my-hero" in checklist
    assert {"source_action", "target", "start_mode", "start_frame", "goal_mode", "goal_offset", "preset", "mass",
            "height", "mirror_sides"} <= set(of(main, "prop"))
    assert "also_adapt" not in of(main, "prop")  # a checklist, not free text
    assert of(main, "template_list") == ["parts"]
    assert len([kw for k, _, kw in main if k == "prop" and kw.get("text") == ""]) >= 3 * len(PART_NAMES)
    # Find Source lists its candidates in the motion box, each with a button that sets it
    assert bpy.ops.assimilate.find_source() == {"FINISHED"}
    main = draw_all()["VIEW3D_PT_assimilate"]
    assert f"1. {obj.assimilate.source_action.name}" in " ".join(of(main, "label"))
    assert "assimilate.use_source" in of(main, "operator")
    # checking and unchecking presets is what Generate adapts to
    assert bpy.ops.assimilate.toggle_adapt(name="strong-muscles") == {"FINISHED"}
    assert bpy.ops.assimilate.toggle_adapt(name="my-hero") == {"FINISHED"}
    assert bpy.ops.assimilate.toggle_adapt(name="my-hero") == {"FINISHED"}
    assert obj.assimilate.also_adapt == "strong-muscles"
    main = draw_all()["VIEW3D_PT_assimilate"]
    depressed = [kw["text"] for k, what, kw in main if what == "assimilate.toggle_adapt" and kw["depress"]]
    assert depressed == ["strong-muscles"]


def test_tooltips_say_what_each_value_does_now(scene):
    settings = properties.AssimilateSettings.bl_rna.properties
    assert "captured size" not in settings["height"].description
    assert "changes no result" in settings["height"].description
    for name in ("budget", "state_rate", "cutoff", "also_adapt", "mass", "preset", "bone_rows"):
        assert len(settings[name].description) > 30, name


def test_after_identify_alone_the_results_name_the_reused_frames_and_adapt_nothing(scene):
    obj = _walk()
    obj.assimilate.state_rate = 20.0  # Advanced: the stages work at 20 states a second
    try:
        assert bpy.ops.assimilate.identify() == {"FINISHED"}
    finally:
        obj.assimilate.state_rate = STATE_RATE
    assert json.loads(obj.assimilate.last_report)["report"]["source"]["state_rate_hz"] == 20.0
    labels = of(draw_all()["VIEW3D_PT_assimilate_results"], "label")
    assert labels[0].startswith("Last run: identify for standard")
    assert labels[1].startswith("Reused frames ")
    assert not any(text.startswith(("In the result", "What adapt chose", "standard: reaches")) for text in labels)


def test_after_generate_the_results_read_in_words_with_the_markers_frames(scene):
    obj = _walk()
    obj.assimilate.also_adapt = "strong-muscles"
    assert bpy.ops.assimilate.generate() == {"FINISHED"}
    results = draw_all()["VIEW3D_PT_assimilate_results"]
    labels = of(results, "label")
    report = json.loads(obj.assimilate.last_report)["report"]
    markers = {m.name: m.frame for m in bpy.context.scene.timeline_markers}
    ident = report["identify"]
    assert f"Reused frames {round(ident['s_star'])}-{round(ident['s_star_star'])} of the capture" in labels[1]
    assert (f"In the result: they play at frames {markers['S*']}-{markers['S**']}, the goal at frame "
            f"{markers['G']}") in labels
    assert "S*, S**, M_R" in labels  # the paper's symbols after the words, greyed (small print)
    symbols = next(n for n, (kind, what, _) in enumerate(results) if kind == "label" and what == "S*, S**, M_R")
    assert ("set", "active", False) in results[symbols - 3:symbols]
    assert not any(re.search(r"frames? \d+\.\d", text) for text in labels)  # whole frame numbers only
    for character in ("standard", "strong-muscles"):
        assert any(text.startswith(f"{character}: reaches the goal within") for text in labels)
    skate = [text for text in labels if text.strip().startswith("foot skate")]
    assert len(skate) == 2 and all("(capture " in text for text in skate)
    assert any(text.startswith("What adapt chose for strong-muscles: objective") for text in labels)


def test_after_an_error_the_panel_still_draws_the_last_run_and_the_missing_preset(scene):
    obj = _walk()
    before = obj.assimilate.last_report
    obj.assimilate.also_adapt = "strong-muscles, no-such-preset"
    try:
        with pytest.raises(RuntimeError, match="unknown preset 'no-such-preset'"):
            bpy.ops.assimilate.generate()
        assert obj.assimilate.last_report == before
        drawn = draw_all()
        checklist = [kw["text"] for k, what, kw in drawn["VIEW3D_PT_assimilate"] if what == "assimilate.toggle_adapt"]
        assert checklist[-1] == "no-such-preset (missing)"
        assert any(text.startswith("Reused frames") for text in of(drawn["VIEW3D_PT_assimilate_results"], "label"))
        obj.assimilate.last_report = '{"stage": "adapt", "report": {"from": "another version"}}'
        assert of(draw_all()["VIEW3D_PT_assimilate_results"], "label") == ["No run yet: press Generate"]
    finally:
        obj.assimilate.also_adapt = ""
        obj.assimilate.last_report = before


# --- the character rig's bone map (issue 23 item 2) ----------------------------------------------

UNUSUAL = {"mixamorig:Hips": "Becken", "mixamorig:LeftUpLeg": "Oberschenkel.L", "mixamorig:RightUpLeg": "Oberschenkel.R",
           "mixamorig:LeftLeg": "Wade.L", "mixamorig:RightLeg": "Wade.R", "mixamorig:LeftFoot": "Fuss.L",
           "mixamorig:RightFoot": "Fuss.R"}


def _unusual_rig(name):
    """A Mixamo-proportioned rig whose pelvis and legs have German names no table knows."""
    return new_armature(name, [(UNUSUAL.get(b, b), UNUSUAL.get(p, p), head, tail)
                               for b, p, head, tail in humanoid("mixamo")])


def test_a_rig_s_bones_found_edited_by_hand_used_by_generate_saved_and_loaded_into_another(scene):
    obj = _walk()
    rig = _unusual_rig("Held")
    obj.assimilate.target = rig
    try:
        drawn = draw_all()
        assert "VIEW3D_PT_assimilate_bone_map" in drawn
        assert bpy.ops.assimilate.rig_find_bones() == {"FINISHED"}
        rows = {row.name: row.bone for row in rig.assimilate.bone_rows}
        assert rows["thigh_l"] == "Oberschenkel.L" and rows["pelvis"] == "Becken"  # found by its structure
        # by hand: the left thigh's row points at the right thigh's bone, and back (a mistake
        # the map shows and the run follows)
        for row in rig.assimilate.bone_rows:
            if row.name in ("thigh_l", "thigh_r"):
                row.bone = {"thigh_l": "Oberschenkel.R", "thigh_r": "Oberschenkel.L"}[row.name]
        bone_map = draw_all()["VIEW3D_PT_assimilate_bone_map"]
        assert of(bone_map, "template_list") == ["bone_rows"]
        assert of(bone_map, "prop_search").count("bone") == len(rig.assimilate.bone_rows)
        assert not [t for t in of(bone_map, "label") if t.startswith("No bone")]
        assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
        assert bpy.ops.assimilate.generate() == {"FINISHED"}
        mapped = json.loads(obj.assimilate.last_report)["report"]["retarget"]["map"]
        assert mapped["thigh_l"] == ["Oberschenkel.R"] and mapped["thigh_r"] == ["Oberschenkel.L"]
        assert rig.animation_data.action.name.startswith(f"{obj.assimilate.source_action.name} on {rig.name} | ")

        path = scene / "Held.map.json"
        assert bpy.ops.assimilate.rig_save_map(filepath=str(path)) == {"FINISHED"}
        assert read_map_file(path).classes()["thigh_l"] == ["Oberschenkel.R"]
        other = _unusual_rig("Zweiter")
        obj.assimilate.target = other
        assert bpy.ops.assimilate.rig_load_map(filepath=str(path)) == {"FINISHED"}
        assert [(r.name, r.bone) for r in other.assimilate.bone_rows] == [(r.name, r.bone) for r in
                                                                           rig.assimilate.bone_rows]
        # a part without a bone is named in one line, and Generate says which; saved and loaded, it
        # stays without one
        for row in other.assimilate.bone_rows:
            if row.name == "hand_l":
                row.bone = ""
        assert bpy.ops.assimilate.rig_save_map(filepath=str(scene / "Zweiter.map.json")) == {"FINISHED"}
        assert read_map_file(scene / "Zweiter.map.json").classes()["hand_l"] == []
        assert bpy.ops.assimilate.rig_load_map(filepath=str(scene / "Zweiter.map.json")) == {"FINISHED"}
        assert [r.bone for r in other.assimilate.bone_rows if r.name == "hand_l"] == [""]
        assert "No bone of 'Zweiter' for hand_l" in of(draw_all()["VIEW3D_PT_assimilate_bone_map"], "label")
        with pytest.raises(RuntimeError, match="hand_l"):
            bpy.ops.assimilate.generate()
        assert bpy.ops.assimilate.rig_clear_map() == {"FINISHED"} and not len(other.assimilate.bone_rows)
    finally:
        obj.assimilate.target = None
        active(obj)


def test_a_bad_map_file_is_refused_in_one_line_and_changes_no_row(scene):
    obj = _walk()
    rig = _unusual_rig("Dritter")
    obj.assimilate.target = rig
    try:
        assert bpy.ops.assimilate.rig_find_bones() == {"FINISHED"}
        rows = [(r.name, r.bone) for r in rig.assimilate.bone_rows]
        broken = scene / "broken.map.json"
        broken.write_text('{"format": "assimilate-bone-map", "version": 1, "classes": {"thigh_l": {"bones": '
                          '["NoSuchBone"]}}}')
        with pytest.raises(RuntimeError, match="'Dritter' has no bone"):
            bpy.ops.assimilate.rig_load_map(filepath=str(broken))
        (scene / "code.json").write_text("__import__('os').system('true')")
        with pytest.raises(RuntimeError, match="not a readable JSON bone map"):
            bpy.ops.assimilate.rig_load_map(filepath=str(scene / "code.json"))
        with pytest.raises(RuntimeError, match="is not a map file"):
            bpy.ops.assimilate.rig_save_map(filepath=str(scene / "map.txt"))
        with pytest.raises(RuntimeError, match="does not exist"):
            bpy.ops.assimilate.rig_save_map(filepath=str(scene / "no" / "such" / "x.json"))
        assert [(r.name, r.bone) for r in rig.assimilate.bone_rows] == rows
        assert not (scene / "map.txt").exists()
    finally:
        obj.assimilate.target = None
