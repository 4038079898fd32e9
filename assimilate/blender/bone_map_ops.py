"""A character rig's bone map, editable in the panel: one row per (part, bone) on the rig's own
settings (``rig.assimilate.bone_rows``), filled from the automatic map, saved and loaded as JSON
map files (:func:`engine.mapping.write_map_file`; data, never executed).

When a rig has rows they are the override of its automatic map for every run onto it
(:func:`properties.bone_map_override`, through ``operators.request_for``).
"""
from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..engine.mapping import (CLASSES, MAP_FORMAT, MAP_VERSION, OVERRIDE, BoneMap, MappingError, bone_map_from_json,
                              map_bones, read_map_file, write_map_file)
from ..engine.parts import PART_NAMES
from . import properties, rigify
from .armature_data import skeleton_from_armature

MAP_SUFFIX = ".map.json"
PART_ITEMS = [(cls, cls, f"A bone {cls} drives") for cls in CLASSES]


def character_rig_of(context):
    """The active armature's character rig (None when it has none, or it is the armature itself)."""
    obj = context.active_object
    if obj is None or obj.type != "ARMATURE":
        return None
    target = obj.assimilate.target
    return target if target not in (None, obj) else None


def automatic_map(rig) -> BoneMap:
    """The rig's bone map as the stages find it without rows (a generated Rigify rig's ORG bones)."""
    if rigify.is_generated_rig(rig):
        return rigify.body_skeleton(rig)[1]
    return map_bones(skeleton_from_armature(rig))


def rows_map(rig) -> BoneMap:
    """The rig's rows as a :class:`BoneMap` (checked as a map file is; MappingError in one line)."""
    override = properties.bone_map_override(rig.assimilate) or {}
    return bone_map_from_json({"format": MAP_FORMAT, "version": MAP_VERSION, "scheme": OVERRIDE,
                               "classes": {cls: {"bones": bones} for cls, bones in override.items()}},
                              origin=f"the bone map of '{rig.name}'")


def set_rows(rig, classes: dict) -> None:
    """Replace the rig's rows with ``classes`` (``{class: [bones]}``), in :data:`CLASSES` order; a
    class with no bones gets one empty row (it stays unmapped)."""
    rows = rig.assimilate.bone_rows
    rows.clear()
    for cls in CLASSES:
        for bone in classes.get(cls, None) or ([""] if cls in classes else []):
            row = rows.add()
            row.name, row.bone = cls, bone


def unmapped_parts(rig) -> list:
    """The parts the rig's rows give no bone of this rig (a bone renamed or removed counts)."""
    bones = rig.data.bones
    mapped = {row.name for row in rig.assimilate.bone_rows if row.bone in bones}
    return [part for part in PART_NAMES if part not in mapped]


def map_file_problem(path: str, rig, *, writing: bool) -> str | None:
    """Why ``path`` cannot be a map file to read or write (None = it can): a ``.json`` file in an
    existing folder, never a folder itself."""
    if not path:
        return "choose a map file"
    file = Path(bpy.path.abspath(path))
    if not file.name.endswith(".json"):
        return f"'{file.name}' is not a map file (a .json file such as '{rig.name}{MAP_SUFFIX}')"
    if file.is_dir():
        return f"'{file}' is a folder, not a map file"
    if writing and not file.parent.is_dir():
        return f"the folder '{file.parent}' does not exist"
    if not writing and not file.is_file():
        return f"no map file '{file}'"
    return None


class _RigOperator:
    """The bone map buttons act on the active armature's character rig."""

    @classmethod
    def poll(cls, context):
        rig = character_rig_of(context)
        if rig is None:
            cls.poll_message_set("Pick a Character Rig other than this armature first")
            return False
        if rig.library is not None:
            cls.poll_message_set(f"'{rig.name}' is linked: its bone map cannot be edited")
            return False
        return True


class ASSIMILATE_OT_rig_find_bones(_RigOperator, bpy.types.Operator):
    """Fill the character rig's bone map with the bones the stages find on it by themselves"""
    bl_idname = "assimilate.rig_find_bones"
    bl_label = "Find Bones"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        rig = character_rig_of(context)
        try:
            found = automatic_map(rig)
        except MappingError as error:
            self.report({"ERROR"}, f"{error}: give those parts a bone each by hand")
            return {"CANCELLED"}
        set_rows(rig, found.classes())
        self.report({"INFO"}, f"'{rig.name}': {len(found.bone_class)} bones found ({found.describe()})")
        return {"FINISHED"}


class ASSIMILATE_OT_rig_add_row(_RigOperator, bpy.types.Operator):
    """Add a row for a part to the character rig's bone map (a part may drive several bones, as a spine)"""
    bl_idname = "assimilate.rig_add_row"
    bl_label = "Add Bone"
    bl_options = {"REGISTER", "UNDO"}
    part: EnumProperty(name="Part", items=PART_ITEMS, description="The part the new row's bone belongs to")

    def execute(self, context):
        rig = character_rig_of(context)
        classes = {}
        for row in rig.assimilate.bone_rows:
            classes.setdefault(row.name, []).append(row.bone)
        classes.setdefault(self.part, []).append("")
        set_rows(rig, classes)
        return {"FINISHED"}


class ASSIMILATE_OT_rig_clear_map(_RigOperator, bpy.types.Operator):
    """Remove the character rig's bone map rows: the stages find its bones by themselves again"""
    bl_idname = "assimilate.rig_clear_map"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        character_rig_of(context).assimilate.bone_rows.clear()
        return {"FINISHED"}


class ASSIMILATE_OT_rig_save_map(_RigOperator, bpy.types.Operator, ExportHelper):
    """Save the character rig's bone map rows as a JSON map file"""
    bl_idname = "assimilate.rig_save_map"
    bl_label = "Save Map"
    bl_options = {"REGISTER"}
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        self.filepath = character_rig_of(context).name + MAP_SUFFIX
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        rig = character_rig_of(context)
        problem = map_file_problem(self.filepath, rig, writing=True)
        try:
            if problem:
                raise MappingError(problem)
            if not len(rig.assimilate.bone_rows):
                raise MappingError(f"'{rig.name}' has no bone map rows to save (press Find Bones first)")
            bone_map = rows_map(rig)
            write_map_file(bpy.path.abspath(self.filepath), bone_map)
        except (MappingError, OSError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved the bone map of '{rig.name}' to {bpy.path.abspath(self.filepath)}")
        return {"FINISHED"}


class ASSIMILATE_OT_rig_load_map(_RigOperator, bpy.types.Operator, ImportHelper):
    """Load a JSON map file into the character rig's bone map rows (every bone must be in the rig)"""
    bl_idname = "assimilate.rig_load_map"
    bl_label = "Load Map"
    bl_options = {"REGISTER", "UNDO"}
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        rig = character_rig_of(context)
        problem = map_file_problem(self.filepath, rig, writing=False)
        try:
            if problem:
                raise MappingError(problem)
            loaded = read_map_file(bpy.path.abspath(self.filepath))
            missing = [bone for bone in loaded.bone_class if bone not in rig.data.bones]
            if missing:
                raise MappingError(f"{Path(self.filepath).name}: '{rig.name}' has no bone(s) "
                                   f"{', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}")
        except MappingError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        set_rows(rig, loaded.classes())
        self.report({"INFO"}, f"Loaded {len(loaded.bone_class)} bones into the bone map of '{rig.name}'")
        return {"FINISHED"}


OPERATORS = (ASSIMILATE_OT_rig_find_bones, ASSIMILATE_OT_rig_add_row, ASSIMILATE_OT_rig_clear_map,
           ASSIMILATE_OT_rig_save_map, ASSIMILATE_OT_rig_load_map)
