"""The 3D Viewport sidebar panel (tab "Assimilate").

Generate is the first, large button; then Import BVH, the motion (source, character rig, start,
goal) and the character (preset, mass, parts, "Also Adapt To"). Sub-panels below: the character
rig's bone map (when there is a rig), the last run's results, the four stages one by one
("Stages", closed) and the search and analysis settings ("Advanced", closed). Each part is drawn
by a function of its own, so that other controls go in their own places (the ``draw_*`` slots).
"""
from __future__ import annotations

import bpy

from ..engine.report_text import panel_lines
from ..engine.stages.experiment import STAGES
from . import adapt_list, bone_map_ops, library_ops, live, properties, user_presets

STAGE_SYMBOLS = {"identify": "S*, S**, M_R", "complement": "M_C0, M_C1", "compose": "M_T, g", "adapt": "C_m, C_b"}


def armature_settings(context):
    """``Object.assimilate`` of the active object when it is an armature, else None."""
    obj = context.active_object
    return obj.assimilate if obj is not None and obj.type == "ARMATURE" else None


class ASSIMILATE_UL_parts(bpy.types.UIList):
    """The character's parts: mass share, C_m and C_b per part."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.label(text=item.name)
        row.prop(item, "mass_share", text="")
        row.prop(item, "C_m", text="")
        row.prop(item, "C_b", text="")


class ASSIMILATE_UL_bone_rows(bpy.types.UIList):
    """A character rig's bone map: a part and a search field over the rig's bones per row."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.label(text=item.name)
        row.prop_search(item, "bone", data.id_data.data, "bones", text="")


# --- live adjustment and result management (issue 24 items 7 and 8) -----------------------------

def draw_goal_object(layout, settings) -> None:
    """The goal as an Empty of the scene, in the motion box."""
    layout.prop(settings, "goal_object")


def draw_live(layout, settings) -> None:
    """The Live toggle by the character's sliders, and what it will adapt."""
    layout.prop(settings, "live")
    if not settings.live:
        return
    state = live.stored(settings.id_data)
    if state is None:
        layout.label(text="Generate first: Live adapts the last Generate's motion", icon="INFO")
    elif state.problem:
        layout.label(text=state.problem, icon="ERROR")
    else:
        layout.label(text=f"Live: a character change adapts '{state.character}' again", icon="REC")


def draw_result_options(layout, settings) -> None:
    """How results are written and compared, at the top of Results."""
    row = layout.row()
    row.prop(settings, "keep_earlier")
    row.prop(settings, "key_every_frame")
    row = layout.row(align=True)
    row.operator("assimilate.push_to_nla", icon="NLA_PUSHDOWN")
    row.operator("assimilate.compare_characters", icon="OUTLINER_OB_ARMATURE")
    layout.operator("assimilate.remove_comparison", icon="X")


# --- the main panel --------------------------------------------------------------------------------

def draw_generate(layout) -> None:
    row = layout.row()
    row.scale_y = 1.6
    row.operator("assimilate.generate", icon="PLAY")


def draw_motion(layout, context, settings) -> None:
    layout.label(text="Motion", icon="ACTION")
    layout.prop(settings, "source_action")
    layout.operator("assimilate.find_source", text="Find a Source in This File", icon="VIEWZOOM")
    library_ops.draw_candidates(layout, context)
    layout.prop(settings, "target")
    layout.prop(settings, "start_mode", expand=True)
    if settings.start_mode == "ACTION":
        col = layout.column(align=True)
        col.prop(settings, "start_action", text="Start Action")
        col.prop(settings, "start_frame")
    layout.prop(settings, "goal_mode", expand=True)
    if settings.goal_mode == "ACTION":
        col = layout.column(align=True)
        col.prop(settings, "goal_action", text="Goal Action")
        col.prop(settings, "goal_frame")
    layout.prop(settings, "goal_offset", text="Offset (side, fwd, up)")
    draw_goal_object(layout, settings)


def draw_presets(layout, settings) -> None:
    """The preset menu and its buttons, each with its words."""
    layout.prop(settings, "preset", text="Preset")
    row = layout.row(align=True)
    row.operator("assimilate.preset_load", text="Load", icon="CHECKMARK")
    row.operator("assimilate.preset_save", text="Save As", icon="FILE_TICK")
    delete = row.row(align=True)
    delete.enabled = settings.preset in user_presets.user() and settings.preset not in user_presets.shipped()
    delete.operator("assimilate.preset_delete", text="Delete", icon="TRASH")


def draw_character(layout, settings) -> None:
    layout.label(text=f"Character: {settings.character_name}", icon="ARMATURE_DATA")
    draw_presets(layout, settings)
    col = layout.column(align=True)
    col.prop(settings, "mass")
    col.prop(settings, "height")
    draw_live(layout, settings)
    if len(settings.parts):
        layout.prop(settings, "mirror_sides")
        head = layout.row()
        for text in ("Part", "Mass", "C_m", "C_b"):
            head.label(text=text)
        layout.template_list("ASSIMILATE_UL_parts", "", settings, "parts", settings, "active_part", rows=4)
    else:
        layout.label(text="Standard character (load a preset to edit parts)")
    layout.label(text="Also Adapt To")
    adapt_list.draw_checklist(layout, settings)


class VIEW3D_PT_assimilate(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Assimilate"
    bl_label = "Assimilate"

    def draw(self, context):
        layout = self.layout
        draw_generate(layout)
        layout.operator("assimilate.import_bvh", icon="IMPORT")
        settings = armature_settings(context)
        if settings is None:
            layout.label(text="Select an armature, or import a BVH clip", icon="INFO")
            return
        draw_motion(layout.box(), context, settings)
        draw_character(layout.box(), settings)


class _SubPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Assimilate"
    bl_parent_id = "VIEW3D_PT_assimilate"

    @classmethod
    def poll(cls, context):
        return armature_settings(context) is not None


class VIEW3D_PT_assimilate_bone_map(_SubPanel, bpy.types.Panel):
    """The character rig's bones per part: found automatically, or given by hand."""
    bl_label = "Character Rig Bones"

    @classmethod
    def poll(cls, context):
        return bone_map_ops.character_rig_of(context) is not None

    def draw(self, context):
        layout = self.layout
        rig = bone_map_ops.character_rig_of(context)
        rows = rig.assimilate.bone_rows
        row = layout.row(align=True)
        row.operator("assimilate.rig_find_bones", icon="VIEWZOOM")
        row.operator("assimilate.rig_clear_map", icon="X")
        row = layout.row(align=True)
        row.operator("assimilate.rig_load_map", icon="FILE_FOLDER")
        row.operator("assimilate.rig_save_map", icon="FILE_TICK")
        if not len(rows):
            layout.label(text=f"Bones of '{rig.name}' found automatically (Find Bones to see and edit them)")
            return
        layout.template_list("ASSIMILATE_UL_bone_rows", "", rig.assimilate, "bone_rows", rig.assimilate,
                             "active_bone_row", rows=6)
        layout.operator_menu_enum("assimilate.rig_add_row", "part", text="Add a Bone for", icon="ADD")
        missing = bone_map_ops.unmapped_parts(rig)
        if missing:
            layout.label(text=f"No bone of '{rig.name}' for {', '.join(missing)}", icon="ERROR")


class VIEW3D_PT_assimilate_results(_SubPanel, bpy.types.Panel):
    """How results are written, and what the last run found, in plain words."""
    bl_label = "Results"

    def draw(self, context):
        layout = self.layout
        settings = armature_settings(context)
        draw_result_options(layout, settings)
        draw_last_run(layout, settings)


def draw_last_run(layout, settings) -> None:
    document, report = properties.last_run(settings)
    if report is None:
        layout.label(text="No run yet: press Generate")
        return
    box = layout.box()
    box.label(text=f"Last run: {document['stage']} for {document['character']} "
                   f"({document['seconds_total']:.1f} s)", icon="INFO")
    for line in panel_lines(report):
        row = box.row()
        row.label(text=line.text, icon=line.icon)
        if line.symbols:  # the paper's symbols in small print after the words
            small = row.row()
            small.alignment = "RIGHT"
            small.active = False
            small.label(text=line.symbols)


class VIEW3D_PT_assimilate_stages(_SubPanel, bpy.types.Panel):
    """The four stages one at a time, each writing its own Actions (Generate runs all four)."""
    bl_label = "Stages"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        col = self.layout.column(align=True)
        for stage in STAGES:
            row = col.row(align=True)
            row.operator(f"assimilate.{stage}")
            small = row.row()
            small.active = False
            small.label(text=STAGE_SYMBOLS[stage])


class VIEW3D_PT_assimilate_advanced(_SubPanel, bpy.types.Panel):
    """The search budget and how the capture is read."""
    bl_label = "Advanced"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = armature_settings(context)
        col = self.layout.column(align=True)
        col.prop(settings, "budget")
        col.prop(settings, "state_rate")
        col.prop(settings, "cutoff")


CLASSES = (ASSIMILATE_UL_parts, ASSIMILATE_UL_bone_rows, VIEW3D_PT_assimilate, VIEW3D_PT_assimilate_bone_map,
           VIEW3D_PT_assimilate_results, VIEW3D_PT_assimilate_stages, VIEW3D_PT_assimilate_advanced)
