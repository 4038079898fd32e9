"""A run from files (:class:`runfiles.FileRun`) in a fresh Blender file: what the command line's
``run`` and each clip of a batch do. The clips are imported with Blender's BVH importer, the
character rig appended from its .blend or imported from its BVH, the stages run through
:func:`pipeline.run_stages` (as the panel runs them), the clips that only lent I or G removed,
and the .blend, the report and the BVH files written all or nothing."""
from __future__ import annotations

import contextlib
import io
from dataclasses import replace
from pathlib import Path

import bpy

from ..engine.body import standard_body
from ..engine.outputs import OutputPlan, json_text
from ..engine.parts import load_preset
from ..runfiles import FileRun, Target
from . import pipeline
from .bvh import export_bvh, new_empty_scene
from .clips import import_clip
from .rigs import armature_from_body
from .targets import append_armature


def load_target(target: Target, options):
    """The character rig of ``target`` in the current file: the armature appended from its .blend
    (its own action kept with a fake user), a capture's skeleton imported from its BVH (in its
    rest pose: the imported action is removed), or a rig made of a preset's analytic body."""
    if target.body is not None:
        return armature_from_body(standard_body(load_preset(target.body)), f"{target.body} rig")
    if target.blend is not None:
        obj = append_armature(target.blend, target.object_name)
        if obj.animation_data is not None and obj.animation_data.action is not None:
            obj.animation_data.action.use_fake_user = True
        return obj
    obj = import_clip(target.bvh, options, all_frames=True, set_scene_rate=False)
    action = obj.animation_data.action
    obj.animation_data.action = None
    bpy.data.actions.remove(action)
    for bone in obj.pose.bones:  # the rest pose
        bone.matrix_basis.identity()
    return obj


def run_files(run: FileRun, plan: OutputPlan) -> pipeline.StageRun:
    """Carry out ``run`` (its outputs already checked in ``plan``, :meth:`runfiles.FileRun.plan`) and
    write its files; raises ValueError (one line) on bad input, with nothing written."""
    new_empty_scene()
    options = run.options.for_clip(run.source)
    obj = import_clip(run.source, options)
    source_action = obj.animation_data.action
    lenders = []  # armatures imported only to lend an action to I or G

    def action_of(path):
        other = import_clip(path, options, all_frames=True, set_scene_rate=False)
        if [b.name for b in other.data.bones] != [b.name for b in obj.data.bones]:
            raise ValueError(f"{Path(path).name} has another skeleton than the source (the bone names differ)")
        lenders.append(other)
        return other.animation_data.action

    start = pipeline.StateChoice(rest=True) if run.start_rest else pipeline.StateChoice(
        action_of(run.start_clip) if run.start_clip else None, run.start_frame)
    goal_pose = pipeline.StateChoice(action_of(run.goal_clip), run.goal_frame) if run.goal_clip else None
    target = load_target(run.target, options) if run.target is not None else None
    request = pipeline.StageRequest(start, tuple(run.goal_offset), goal_pose, run.characters, run.budget, options,
                                    target=target, target_map=run.target.override if run.target else None)
    pipeline.assign(obj, source_action)
    result = pipeline.run_stages(obj, source_action, request)
    retarget = result.report.retarget
    if retarget is not None:  # named as the user gave it (a .bvh's rig is named after its clip's stem)
        retarget = replace(retarget, target=run.target.describe())
    result.report = replace(result.report, source=replace(result.report.source, clip=run.source.name),
                            seconds=result.report.seconds if run.timings else None, retarget=retarget)
    for other in lenders:  # not part of the result
        data, action = other.data, other.animation_data.action
        bpy.data.objects.remove(other)
        bpy.data.armatures.remove(data)
        bpy.data.actions.remove(action)
    save_outputs(plan, run, result)
    return result


def adapted_actions(result: pipeline.StageRun) -> dict:
    """``{character: Action}`` of the characters' final motions."""
    return {label.split(" ", 1)[1]: action for label, action in result.actions.items() if label.startswith("adapt")}


def save_outputs(plan: OutputPlan, run: FileRun, result: pipeline.StageRun) -> None:
    """Write the .blend (the rig playing the first character's motion), the report and each
    character's BVH (of the rig's skeleton), all or nothing: the report is refused before anything is
    written if it holds a non-finite number."""
    obj, written = result.rig.obj, adapted_actions(result)
    report = json_text(result.report.to_json())
    first = written.get("standard") or next(iter(written.values()))
    scene, last = bpy.context.scene, pipeline.last_frame(result)
    with plan.writing() as writing:
        for name, path in run.outputs.bvh.items():
            pipeline.assign(obj, written[name])
            export_bvh(obj, writing.temporary(path), scene.frame_start, last)
        pipeline.assign(obj, first)
        writing.text(run.outputs.report, report)
        with contextlib.redirect_stdout(io.StringIO()):  # Blender's "Info: Saved copy as ..." line
            # absolute: Blender resolves a relative path against $PWD, not the process's folder
            bpy.ops.wm.save_as_mainfile(filepath=str(writing.temporary(run.outputs.blend).absolute()), copy=True)
