"""The panel's "Find source": rank the actions of the open .blend as sources, and choose one.

Operators (register with :func:`register`, from the add-on's ``register()``):

- ``assimilate.find_source``: ranks every action of the file that plays on the active armature as
  the source for its ``Object.assimilate`` settings (I = ``start_frame`` of ``source_action`` or of
  the armature's current action; G = I moved by ``goal_offset``), and stores the top candidates in
  ``WindowManager.assimilate_candidates`` (name, score, why); :func:`draw_candidates` lists them in a
  layout, each with a button to choose it.
- ``assimilate.use_source(action=NAME)``: sets ``Object.assimilate.source_action`` to that action.
"""
from __future__ import annotations

import bpy
from bpy.props import CollectionProperty, FloatProperty, IntProperty, StringProperty

TOP = 5


class AssimilateCandidate(bpy.types.PropertyGroup):
    action: StringProperty(name="Action")
    rank: IntProperty(name="Rank")
    score: FloatProperty(name="Score", description="h(I, S*) + h(S**, G) in W^2")
    why: StringProperty(name="Why")


def _settings(obj):
    return getattr(obj, "assimilate", None)


def find_candidates(obj, top: int = TOP) -> tuple:
    """``(candidates, skipped)`` for the actions of the file on armature ``obj``."""
    from ..engine import library as engine_library
    from ..engine.parts import standard_preset
    from . import library

    settings = _settings(obj)
    reference_action = getattr(settings, "source_action", None) or (obj.animation_data.action if obj.animation_data
                                                                    else None)
    if reference_action is None:
        raise ValueError("choose a source action (or give the armature an action) to take I from")
    frame = float(getattr(settings, "start_frame", 1.0)) if settings is not None else None
    offset = tuple(getattr(settings, "goal_offset", (0.0, 3.0, 0.0))) if settings is not None else (0.0, 3.0, 0.0)
    lib = library.action_features(obj, list(bpy.data.actions), standard_preset())
    reference = next((f for f in lib.features if f.name == reference_action.name), None)
    if reference is None:
        reason = dict(lib.skipped).get(reference_action.name, "it cannot be analysed")
        raise ValueError(f"the action '{reference_action.name}' gives no start state: {reason}")
    try:
        index = reference.state_index(frame)
    except ValueError:
        index = 0
    other = []
    ranked = engine_library.rank(library.with_structure(lib.features, reference, other), reference.state(index), offset)
    return ranked[:top], lib.skipped + other


class ASSIMILATE_OT_find_source(bpy.types.Operator):
    """Rank the actions of this file as the source for the start and goal (identification cost)"""

    bl_idname = "assimilate.find_source"
    bl_label = "Find Source"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "ARMATURE"

    def execute(self, context):
        try:
            ranked, skipped = find_candidates(context.active_object)
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        items = context.window_manager.assimilate_candidates
        items.clear()
        for candidate in ranked:
            item = items.add()
            item.action, item.rank, item.score, item.why = (candidate.name, candidate.rank, candidate.score,
                                                            candidate.explain())
        self.report({"INFO"}, f"{len(ranked)} candidates" + (f", {len(skipped)} actions skipped" if skipped else ""))
        return {"FINISHED"}


class ASSIMILATE_OT_use_source(bpy.types.Operator):
    """Use this action as the source"""

    bl_idname = "assimilate.use_source"
    bl_label = "Use as Source"
    bl_options = {"REGISTER", "UNDO"}

    action: StringProperty(name="Action")

    def execute(self, context):
        obj = context.active_object
        action = bpy.data.actions.get(self.action)
        if obj is None or action is None or _settings(obj) is None:
            self.report({"ERROR"}, f"cannot set the source to '{self.action}'")
            return {"CANCELLED"}
        obj.assimilate.source_action = action
        return {"FINISHED"}


def draw_candidates(layout, context) -> None:
    """The candidates of the last Find Source, best first, each with its score and a Use button."""
    for item in context.window_manager.assimilate_candidates:
        row = layout.row(align=True)
        row.label(text=f"{item.rank}. {item.action}  {item.score:.3g}")
        row.operator(ASSIMILATE_OT_use_source.bl_idname, text="Use").action = item.action


CLASSES = (AssimilateCandidate, ASSIMILATE_OT_find_source, ASSIMILATE_OT_use_source)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.WindowManager.assimilate_candidates = CollectionProperty(type=AssimilateCandidate)


def unregister() -> None:
    del bpy.types.WindowManager.assimilate_candidates
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
