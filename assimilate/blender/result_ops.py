"""The buttons for the last run's results: a character's result onto the NLA, and the characters
side by side (:mod:`.results` does the work)."""
from __future__ import annotations

import bpy
from bpy.props import StringProperty

from . import pipeline, properties, results


def result_rig(obj):
    """The armature the results of ``obj``'s runs go on: its character rig, else itself."""
    target = obj.assimilate.target
    return target if target is not None else obj


def character_actions(obj) -> dict:
    """``{character: Action}`` of the last run's adapted results that are still in the file."""
    _, report = properties.last_run(obj.assimilate)
    if report is None or not report.actions:
        return {}
    found = {label.split(" ", 1)[1]: bpy.data.actions.get(name) for label, name in report.actions.items()
             if label.startswith("adapt ")}
    return {character: action for character, action in found.items() if action is not None}


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" and obj.library is None else None


class _ResultOperator:
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None or not character_actions(obj):
            cls.poll_message_set("Generate first: there is no character's result of this armature")
            return False
        return True


class ASSIMILATE_OT_push_to_nla(_ResultOperator, bpy.types.Operator):
    """Put a character's result on its own NLA track of the rig ("Assimilate: CHARACTER"), to layer,
    blend or sequence it in the NLA Editor"""
    bl_idname = "assimilate.push_to_nla"
    bl_label = "Push to NLA"
    character: StringProperty(name="Character", description="The character whose result (empty = the last run's)")

    def execute(self, context):
        obj = _armature(context)
        actions = character_actions(obj)
        character = self.character or properties.last_run(obj.assimilate)[0].get("character", "")
        if character not in actions:
            self.report({"ERROR"}, f"The last run has no result of '{character}' (it has: {', '.join(actions)})")
            return {"CANCELLED"}
        track = results.push_to_nla(result_rig(obj), actions[character], character)
        self.report({"INFO"}, f"'{actions[character].name}' is on the NLA track '{track.name}'")
        return {"FINISHED"}


class ASSIMILATE_OT_compare_characters(_ResultOperator, bpy.types.Operator):
    """Place a linked duplicate of the rig per character of the last run beside it, each playing its
    character's result and showing its name"""
    bl_idname = "assimilate.compare_characters"
    bl_label = "Compare Characters"

    def execute(self, context):
        obj = _armature(context)
        actions = character_actions(obj)
        duplicates = results.compare_characters(result_rig(obj), actions)
        for character, duplicate in duplicates.items():
            pipeline.assign(duplicate, actions[character])
        self.report({"INFO"}, f"{len(duplicates)} character(s) side by side: {', '.join(duplicates)}")
        return {"FINISHED"}


class ASSIMILATE_OT_remove_comparison(bpy.types.Operator):
    """Remove the duplicates Compare Characters placed (only those)"""
    bl_idname = "assimilate.remove_comparison"
    bl_label = "Remove Comparison"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None or not results.comparison_of(result_rig(obj)):
            cls.poll_message_set("There is no comparison of this armature's characters")
            return False
        return True

    def execute(self, context):
        count = results.remove_comparison(result_rig(_armature(context)))
        self.report({"INFO"}, f"Removed {count} comparison object(s)")
        return {"FINISHED"}


CLASSES = (ASSIMILATE_OT_push_to_nla, ASSIMILATE_OT_compare_characters, ASSIMILATE_OT_remove_comparison)
