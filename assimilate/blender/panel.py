"""The 3D Viewport sidebar panel (tab "Assimilate"): source, start, goal, character, stages, last run."""
from __future__ import annotations

import bpy

from ..engine.report_text import panel_lines
from . import library_ops, properties, user_presets


class ASSIMILATE_UL_parts(bpy.types.UIList):
    """The character's parts: mass share, C_m and C_b per part."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.label(text=item.name)
        row.prop(item, "mass_share", text="")
        row.prop(item, "C_m", text="")
        row.prop(item, "C_b", text="")


def draw_keying(layout, settings) -> None:
    """How the results are keyed (smooth keys at the states, or every frame)."""
    layout.prop(settings, "key_every_frame")


class VIEW3D_PT_assimilate(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Assimilate"
    bl_label = "Assimilate"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        layout.operator("assimilate.import_bvh", icon="IMPORT")
        if obj is None or obj.type != "ARMATURE":
            layout.label(text="Select an armature", icon="INFO")
            return
        s = obj.assimilate

        box = layout.box()
        box.label(text="Motion", icon="ACTION")
        box.prop(s, "source_action")
        box.prop(s, "target")
        box.prop(s, "start_mode", expand=True)
        if s.start_mode == "ACTION":
            col = box.column(align=True)
            col.prop(s, "start_action", text="Start Action")
            col.prop(s, "start_frame")
        box.prop(s, "goal_mode", expand=True)
        if s.goal_mode == "ACTION":
            col = box.column(align=True)
            col.prop(s, "goal_action", text="Goal Action")
            col.prop(s, "goal_frame")
        box.prop(s, "goal_offset", text="Offset (side, fwd, up)")

        box = layout.box()
        box.label(text=f"Character: {s.character_name}", icon="ARMATURE_DATA")
        row = box.row(align=True)
        row.prop(s, "preset", text="")
        row.operator("assimilate.preset_load", text="", icon="IMPORT")
        row.operator("assimilate.preset_save", text="", icon="ADD")
        delete = row.row(align=True)
        delete.enabled = s.preset in user_presets.user() and s.preset not in user_presets.shipped()
        delete.operator("assimilate.preset_delete", text="", icon="REMOVE")
        col = box.column(align=True)
        col.prop(s, "mass")
        col.prop(s, "height")
        if len(s.parts):
            box.prop(s, "mirror_sides")
            head = box.row()
            for text in ("Part", "Mass", "C_m", "C_b"):
                head.label(text=text)
            box.template_list("ASSIMILATE_UL_parts", "", s, "parts", s, "active_part", rows=4)
        else:
            box.label(text="Standard character (load a preset to edit parts)")
        box.prop(s, "also_adapt")

        col = layout.column(align=True)
        row = col.row(align=True)
        for stage in ("identify", "complement", "compose", "adapt"):
            row.operator(f"assimilate.{stage}")
        col.operator("assimilate.generate", icon="PLAY")
        draw_keying(layout, s)

        box = layout.box()
        box.operator("assimilate.find_source", icon="VIEWZOOM")
        library_ops.draw_candidates(box, context)

        document, report = properties.last_run(s)
        if report is not None:
            box = layout.box()
            box.label(text=f"Last run: {document['stage']} ({document['seconds_total']:.2f} s)", icon="INFO")
            for text, icon in panel_lines(report):
                box.label(text=text, icon=icon)


CLASSES = (ASSIMILATE_UL_parts, VIEW3D_PT_assimilate)
