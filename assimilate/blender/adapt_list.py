"""The panel's "Also Adapt To" checklist: every preset, shipped and the user's, with a check each.

The choice is stored as ``Object.assimilate.also_adapt`` (preset names, comma-separated: what a
script sets); the checklist is drawn from the preset list as it is now, so a new preset shows
up at once, and a chosen name that no longer names a preset is shown so that it can be unchecked.
"""
from __future__ import annotations

import bpy
from bpy.props import StringProperty

from . import user_presets


def chosen(settings) -> list:
    """The presets ``settings`` adapts to besides the panel's character, in the order given."""
    names = [n.strip() for n in settings.also_adapt.split(",") if n.strip()]
    return list(dict.fromkeys(names))


def toggled(settings, name: str) -> None:
    """Check ``name`` in the checklist, or uncheck it when it is checked."""
    names = chosen(settings)
    settings.also_adapt = ", ".join([n for n in names if n != name] if name in names else names + [name])


class ASSIMILATE_OT_toggle_adapt(bpy.types.Operator):
    """Adapt to this preset too (each character gets an Action of its own); click again to leave it out"""
    bl_idname = "assimilate.toggle_adapt"
    bl_label = "Also Adapt To"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}
    name: StringProperty(name="Preset", description="The preset checked or unchecked")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "ARMATURE" or obj.library is not None:
            cls.poll_message_set("Select a local armature")
            return False
        return True

    def execute(self, context):
        toggled(context.active_object.assimilate, self.name)
        return {"FINISHED"}


def draw_checklist(layout, settings) -> None:
    """Each preset with a check box (the presets of the last Also Adapt To that are gone too)."""
    names = chosen(settings)
    presets = [name for name, _ in user_presets.available()]
    flow = layout.grid_flow(row_major=True, columns=2, even_columns=True, align=True)
    for name in presets + [n for n in names if n not in presets]:
        checked = name in names
        flow.operator(ASSIMILATE_OT_toggle_adapt.bl_idname, text=name if name in presets else f"{name} (missing)",
                      icon="CHECKBOX_HLT" if checked else "CHECKBOX_DEHLT", depress=checked).name = name


CLASSES = (ASSIMILATE_OT_toggle_adapt,)
