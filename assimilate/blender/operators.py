"""The panel's buttons: the stages on the active armature, BVH import, character presets.

Each stage operator reads ``Object.assimilate`` (see ``properties.py``), runs
``pipeline.run_stages`` (the engine's work happens before anything is written) and writes new
Actions, markers and the cost curve. Any ``ValueError`` from the engine (bad preset, a skeleton
that does not map, a frame outside the clip, NaN keys, a goal the source cannot reach) becomes
one ``report({'ERROR'})`` line and ``CANCELLED``, with nothing in the file changed.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..engine.messages import one_line
from ..engine.parts import PresetError, proportions_note
from ..engine.report_text import operator_summary
from ..engine.stages.experiment import STAGES
from ..engine.stepping import drive
from . import adapt_list, live, pipeline, properties, targets, user_presets
from .rigs import BODY_PRESET


# --- what the stage buttons need ---------------------------------------------------------------

def source_action(obj):
    """The source the stages read: ``obj.assimilate.source_action``, else the assigned action."""
    settings = obj.assimilate
    if settings.source_action is not None:
        return settings.source_action
    return obj.animation_data.action if obj.animation_data else None


def _frame_problem(action, frame: float, what: str) -> str | None:
    lo, hi = action.frame_range
    if not (math.isfinite(frame) and lo - 1e-6 <= frame <= hi + 1e-6):
        return f"The {what} {frame:g} is outside '{action.name}' (frames {lo:g} to {hi:g})"
    return None


def stage_problem(context) -> str | None:
    """Why the stage buttons cannot run now (None = they can)."""
    obj = context.active_object
    if obj is None:
        return "Select an armature (there is no active object)"
    if obj.type != "ARMATURE":
        return f"'{obj.name}' is not an armature: select the character's armature"
    if obj.library is not None:  # a library override, and its linked armature data and actions, are fine: only read
        return (f"'{obj.name}' is linked from {obj.library.filepath}: make a library override of it first "
                "(Object > Library Override > Make)")
    if obj.override_library is not None and obj.override_library.is_system_override:
        return (f"'{obj.name}' is a library override that cannot be edited: make it editable first "
                "(Object > Library Override > Make Editable)")
    if context.mode not in ("OBJECT", "POSE"):
        return "Leave Edit Mode first (the stages read the armature in Object or Pose Mode)"
    source = source_action(obj)
    if source is None:
        return f"'{obj.name}' has no animation: import a BVH or pick a source action"
    settings = obj.assimilate
    if settings.start_mode == "ACTION":
        problem = _frame_problem(settings.start_action or source, settings.start_frame, "start frame")
        if problem:
            return problem
    if settings.goal_mode == "ACTION":
        problem = _frame_problem(settings.goal_action or source, settings.goal_frame, "goal frame")
        if problem:
            return problem
    if not all(math.isfinite(v) for v in settings.goal_offset):
        return "The goal offset is not a number"
    if settings.target is not None and settings.target != obj:
        problem = targets.target_problem(settings.target)
        if problem:
            return problem[0].upper() + problem[1:]
    return None


def request_for(obj, stage: str) -> pipeline.StageRequest:
    """The :class:`pipeline.StageRequest` for ``obj``'s settings (ValueError when they cannot be used)."""
    settings = obj.assimilate
    source = source_action(obj)
    standard = properties.standard_character(settings)
    if len(settings.parts):
        panel = properties.character(settings)
    else:
        panel = standard
    characters = {panel.name: panel}
    for name in adapt_list.chosen(settings):
        if name not in characters:
            characters[name] = user_presets.load(name)
    if settings.start_mode == "POSE":
        start = pipeline.StateChoice(pose=True)
    else:
        start = pipeline.StateChoice(None if settings.start_action in (None, source) else settings.start_action,
                                     settings.start_frame)
    goal_pose = None
    if settings.goal_mode == "ACTION":
        goal_pose = pipeline.StateChoice(settings.goal_action or source, settings.goal_frame)
    if STAGES.index(stage) < STAGES.index("adapt"):  # identify, complement, compose: the standard motion
        characters = {"standard": standard}
    rig = settings.target if settings.target not in (None, obj) else None
    return pipeline.StageRequest(start=start, goal_offset=tuple(float(v) for v in settings.goal_offset),
                                 goal_pose=goal_pose, characters=characters, budget=settings.budget,
                                 options=properties.analysis_options(settings), standard=standard,
                                 target=settings.target, goal_object=settings.goal_object,
                                 keep_earlier=settings.keep_earlier, key_every_frame=settings.key_every_frame,
                                 goal_in_world_units=True,  # a length in the scene's units
                                 target_map=properties.bone_map_override(rig.assimilate) if rig else None)


def _snapshot(obj, scene) -> dict:
    anim = obj.animation_data
    return {"actions": {a.as_pointer() for a in bpy.data.actions},
            "action": anim.action if anim else None,
            "slot": getattr(anim, "action_slot", None) if anim else None,
            "markers": [(m.name, m.frame) for m in scene.timeline_markers],
            "frame_end": scene.frame_end,
            "rotation_modes": {b.name: b.rotation_mode for b in obj.pose.bones},
            "fake_users": {a.as_pointer(): a.use_fake_user for a in bpy.data.actions}}


def _restore(obj, scene, before: dict) -> None:
    """Undo whatever a failed write managed to do."""
    for action in [a for a in bpy.data.actions if a.as_pointer() not in before["actions"]]:
        bpy.data.actions.remove(action)
    if obj.animation_data is not None:
        obj.animation_data.action = before["action"]
        if before["slot"] is not None and hasattr(obj.animation_data, "action_slot"):
            obj.animation_data.action_slot = before["slot"]
    scene.timeline_markers.clear()
    for name, frame in before["markers"]:
        scene.timeline_markers.new(name, frame=frame)
    scene.frame_end = before["frame_end"]
    for name, mode in before["rotation_modes"].items():
        obj.pose.bones[name].rotation_mode = mode
    for action in bpy.data.actions:
        if action.as_pointer() in before["fake_users"] and action.library is None:  # a linked one is not ours
            action.use_fake_user = before["fake_users"][action.as_pointer()]


@dataclass
class _StageWork:
    """A stage button's run under way: what it runs on, the file as it was, and its steps
    (:func:`pipeline.stage_steps`, which writes nothing before its last step)."""

    obj: object
    source: object
    request: pipeline.StageRequest
    rigs: list
    before: list
    steps: object
    clock: float


class _StageOperator:
    """A stage button. From a script or in background mode it runs through (``execute``); pressed
    in the interface (``invoke`` with a window) it runs a step per timer event, showing the step
    and the progress in the status bar, and Esc stops it between two steps with nothing changed."""

    bl_options = {"REGISTER", "UNDO"}
    stage = "adapt"
    write = ()
    stop_after = None  # default: stage

    @classmethod
    def poll(cls, context):
        problem = stage_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def execute(self, context):
        work = self._begin(context)
        if work is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            run = drive(work.steps, lambda fraction, label: wm.progress_update(fraction))
        except ValueError as error:  # PresetError, MappingError, MotionError, StageError, bad frames
            return self._failed(context, work, error)
        finally:
            wm.progress_end()
        return self._finish(context, work, run)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:  # no interface to show progress in
            return self.execute(context)
        self._work = self._begin(context)
        if self._work is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        self._status(context, f"Assimilate: {self.bl_label} (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._work.steps.close()
            self._stop(context)
            self.report({"INFO"}, f"{self.bl_label} cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"RUNNING_MODAL"}  # the run has the interface until it ends or Esc
        try:
            step = next(self._work.steps)
        except StopIteration as done:
            self._stop(context)
            return self._finish(context, self._work, done.value)
        except ValueError as error:
            self._stop(context)
            return self._failed(context, self._work, error)
        context.window_manager.progress_update(step.fraction)
        self._status(context, f"Assimilate: {self.bl_label}: {step.label} ({100 * step.fraction:.0f} %), "
                              "Esc to cancel")
        return {"RUNNING_MODAL"}

    def cancel(self, context):
        """Blender ends the run (a file loaded, the window closed): stop it where it is."""
        self._work.steps.close()
        self._stop(context)

    @staticmethod
    def _status(context, text) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _stop(self, context) -> None:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)

    def _begin(self, context) -> _StageWork | None:
        """The run's steps, with the file as it is now (None after an ERROR report when it cannot run)."""
        obj = context.active_object
        problem = stage_problem(context)  # also when called from a script with another context
        if problem:
            self.report({"ERROR"}, problem)
            return None
        settings = obj.assimilate
        source = source_action(obj)
        rigs = [obj] + ([settings.target] if settings.target not in (None, obj) else [])
        try:
            request = request_for(obj, self.stage)
        except ValueError as error:  # a preset of Also Adapt To that does not load
            self.report({"ERROR"}, one_line(error))
            return None
        steps = pipeline.stage_steps(obj, source, request, stop_after=self.stop_after or self.stage, write=self.write)
        return _StageWork(obj, source, request, rigs, [_snapshot(rig, context.scene) for rig in rigs], steps,
                          time.perf_counter())

    def _failed(self, context, work: _StageWork, error) -> set:
        for rig, snapshot in zip(work.rigs, work.before):
            _restore(rig, context.scene, snapshot)
        self.report({"ERROR"}, one_line(error))
        return {"CANCELLED"}

    def _finish(self, context, work: _StageWork, run: pipeline.StageRun) -> set:
        settings = work.obj.assimilate
        character = next(iter(work.request.characters))
        final = run.actions.get(f"adapt {character}") or (list(run.actions.values())[-1] if run.actions else None)
        if final is not None:
            pipeline.assign(run.rig.obj, final)
        if settings.source_action is None:
            settings.source_action = work.source
        if self.stage == "adapt":
            live.remember(work.obj, run, work.source, character)
        seconds = time.perf_counter() - work.clock
        settings.last_report = json.dumps(properties.last_run_document(run.report, self.stage, character, seconds))
        self.report({"INFO"}, operator_summary(run.report, self.stage, character, seconds))
        for note in run.report.notes:  # I or G in mid-air, proportions not applied
            self.report({"WARNING"}, note)
        return {"FINISHED"}


class ASSIMILATE_OT_identify(_StageOperator, bpy.types.Operator):
    """Find S* and S**, the source's states nearest the start and the goal, and write the reused part M_R"""
    bl_idname = "assimilate.identify"
    bl_label = "Identify"
    stage, write = "identify", ("identify",)


class ASSIMILATE_OT_complement(_StageOperator, bpy.types.Operator):
    """Search the gaps I -> S* and S** -> G (A* over inserted states) and write M_C0 and M_C1"""
    bl_idname = "assimilate.complement"
    bl_label = "Complement"
    stage, write = "complement", ("complement",)
    stop_after = "compose"  # the pieces' frames are placed where M_T puts them (compose itself costs < 1 ms)


class ASSIMILATE_OT_compose(_StageOperator, bpy.types.Operator):
    """Join M_C0, M_R and M_C1 into the standard character's motion M_T, with markers and the cost curve g"""
    bl_idname = "assimilate.compose"
    bl_label = "Compose"
    stage, write = "compose", ("compose",)


class ASSIMILATE_OT_adapt(_StageOperator, bpy.types.Operator):
    """Adapt the composed motion to the panel's character (per-part C_m / C_b) and write its Action"""
    bl_idname = "assimilate.adapt"
    bl_label = "Adapt"
    stage, write = "adapt", ("adapt",)


class ASSIMILATE_OT_generate(_StageOperator, bpy.types.Operator):
    """All four stages: identify, complement, compose and adapt to the panel's character"""
    bl_idname = "assimilate.generate"
    bl_label = "Generate"
    stage, write = "adapt", STAGES


# --- BVH -------------------------------------------------------------------------------------

class ASSIMILATE_OT_import_bvh(bpy.types.Operator, ImportHelper):
    """Import a BVH clip with Blender's importer and make it the source of the stages"""
    bl_idname = "assimilate.import_bvh"
    bl_label = "Import BVH"
    bl_options = {"REGISTER", "UNDO"}
    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={"HIDDEN"})
    set_scene_rate: BoolProperty(
        name="Set Scene Frame Rate", description="Give the scene the clip's frame rate. Off: the scene keeps "
        "its rate and the clip's keys are spaced for it, so what is already animated keeps its speed (the "
        "default when an armature in the scene is animated: a capture or a result)")

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to import")
            return False
        return True

    def _choose_scene_rate(self, context) -> None:
        """Set the scene's frame rate only for a scene with nothing animated, unless told otherwise."""
        from .bvh import holds_animation

        if not self.properties.is_property_set("set_scene_rate"):
            self.set_scene_rate = not holds_animation(context.scene)

    def invoke(self, context, event):
        self._choose_scene_rate(context)  # shown so in the file browser's options
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        from .bvh import import_bvh
        from .clips import stand_in_metres

        self._choose_scene_rate(context)
        try:
            obj = import_bvh(self.filepath, update_scene_fps=self.set_scene_rate,
                             fit_scene_rate=not self.set_scene_rate)
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        stand_in_metres(obj)  # so that the goal's metres are the scene's
        for other in context.view_layer.objects:
            other.select_set(other == obj)
        context.view_layer.objects.active = obj
        action = obj.animation_data.action
        settings = obj.assimilate
        settings.source_action = action
        settings.start_frame = settings.goal_frame = action.frame_range[0]
        properties.ensure_parts(settings)
        self.report({"INFO"}, f"Imported '{obj.name}' ({int(action.frame_range[1] - action.frame_range[0]) + 1} "
                              f"frames) as the source")
        return {"FINISHED"}


# --- presets ---------------------------------------------------------------------------------

def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" and obj.library is None else None


class _PresetOperator:
    """The preset buttons need a local armature; ``needs`` says what for when there is none."""

    needs = "Select a local armature"

    @classmethod
    def poll(cls, context):
        if _armature(context) is None:
            cls.poll_message_set(cls.needs)
            return False
        return True


class ASSIMILATE_OT_preset_load(_PresetOperator, bpy.types.Operator):
    """Load a character preset into the panel (mass, height, every part's C_m, C_b and mass share)"""
    bl_idname = "assimilate.preset_load"
    bl_label = "Load Preset"
    bl_options = {"REGISTER", "UNDO"}
    needs = "Select a local armature to load a character into"
    name: StringProperty(name="Preset", description="Preset name (empty = the one picked in the menu)")

    def execute(self, context):
        settings = _armature(context).assimilate
        name = self.name or settings.preset
        try:
            preset = user_presets.load(name)
        except PresetError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        properties.set_character(settings, preset)
        target = settings.target
        body_of = target.get(BODY_PRESET) if target is not None else None  # a rig of this preset's own body
        note = None if preset.name == body_of else proportions_note(
            preset, target.name if target is not None else "the capture's armature")
        self.report({"WARNING"} if note else {"INFO"}, note or f"Character '{preset.name}': {preset.mass:g} kg")
        return {"FINISHED"}


class ASSIMILATE_OT_preset_save(_PresetOperator, bpy.types.Operator):
    """Save the panel's character as a preset of yours (in Blender's user folder for this extension)"""
    bl_idname = "assimilate.preset_save"
    bl_label = "Save Preset As"
    bl_options = {"REGISTER"}
    needs = "Select a local armature whose character to save"
    name: StringProperty(name="Name", default="my-character")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        settings = _armature(context).assimilate
        try:
            path = user_presets.save(self.name, properties.character(settings))
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        settings.character_name = path.stem
        self.report({"INFO"}, f"Saved preset '{path.stem}' to {path}")
        return {"FINISHED"}


class ASSIMILATE_OT_preset_delete(_PresetOperator, bpy.types.Operator):
    """Delete one of your presets (shipped presets cannot be deleted)"""
    bl_idname = "assimilate.preset_delete"
    bl_label = "Delete Preset"
    bl_options = {"REGISTER"}
    name: StringProperty(name="Preset", description="Preset name (empty = the one picked in the menu)")

    def execute(self, context):
        name = self.name or _armature(context).assimilate.preset
        try:
            path = user_presets.delete(name)
        except PresetError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Deleted preset '{name}' ({path})")
        return {"FINISHED"}


CLASSES = (ASSIMILATE_OT_identify, ASSIMILATE_OT_complement, ASSIMILATE_OT_compose, ASSIMILATE_OT_adapt,
           ASSIMILATE_OT_generate, ASSIMILATE_OT_import_bvh, ASSIMILATE_OT_preset_load, ASSIMILATE_OT_preset_save,
           ASSIMILATE_OT_preset_delete)

__all__ = ["CLASSES", "request_for", "source_action", "stage_problem"]
