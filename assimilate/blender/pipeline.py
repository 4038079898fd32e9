"""The stages on an armature: what the operators, the command line and batch jobs all call.

``run_stages`` reads the source action (never changing it), runs the engine's stages and writes
each stage's result as a new Action with a readable name (source | stage | detail), timeline
markers at I, S*, S** and G, and the per-state cost g as an animated custom property of the
composed motion, so the Graph Editor plots it next to the motion.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import bpy

from ..engine.clip import ClipAnalysis
from ..engine.motion import Motion, motion_from_animation
from ..engine.parts import Preset, standard_preset
from ..engine.placement import goal_from_offset, rest_state
from ..engine.skeleton import SkeletonAnimation
from ..engine.stages.experiment import STAGES, Generation, generate
from ..engine.stages.retarget import mean_stride
from ..engine.stages.states import take
from ..engine.stages.transitions import Evaluator, hold_ends
from . import stage_actions
from .armature_data import skeleton_from_armature, write_custom_property_curve
from .clips import AnalysisOptions, analyse_action
from .targets import CharacterRig, character_rig

COST_PROPERTY = "assimilate_cost_g"


@dataclass(frozen=True)
class StateChoice:
    """A state: a frame of an action played on the armature (None = the source action), the rest
    pose, or (``pose``) the armature's current pose as it stands in the viewport."""

    action: object = None
    frame: float | None = None  # scene frame; None = the action's first
    rest: bool = False
    pose: bool = False


@dataclass(frozen=True)
class StageRequest:
    """What to generate: start, goal, characters, search budget and how to read the clips."""

    start: StateChoice = StateChoice()
    goal_offset: tuple = (0.0, 3.0, 0.0)  # m: sideways to the right, forward, up, relative to I's facing
    goal_pose: StateChoice | None = None
    characters: dict = field(default_factory=lambda: {"standard": standard_preset()})  # name -> Preset
    budget: int = 400
    options: AnalysisOptions = AnalysisOptions()
    standard: Preset | None = None  # the stages' standard character; None = characters["standard"] or the paper's
    target: object = None  # the character rig (an armature Object); None = the capture's own armature
    target_map: dict | None = None  # {class: bone(s)} over the target's automatic bone map


@dataclass
class StageRun:
    """The result of :func:`run_stages`."""

    analysis: ClipAnalysis
    generation: Generation
    actions: dict  # label -> Action written
    report: dict
    rig: CharacterRig  # where the results went


def animation_rate() -> float:
    render = bpy.context.scene.render
    return render.fps / render.fps_base


def current_pose_animation(obj, count: int = 5) -> SkeletonAnimation:
    """The armature's current pose (pose-basis channels as they are now), held for ``count`` frames."""
    skeleton = skeleton_from_armature(obj)
    k = len(skeleton.names)
    location = np.zeros((k, 3))
    rotation = np.zeros((k, 4))
    for b, name in enumerate(skeleton.names):
        bone = obj.pose.bones[name]
        location[b] = bone.location
        rotation[b] = bone.matrix_basis.to_quaternion()  # whatever the rotation mode
    if not (np.isfinite(location).all() and np.isfinite(rotation).all()):
        raise ValueError(f"the current pose of '{obj.name}' has NaN or infinite values")
    render = bpy.context.scene.render
    return SkeletonAnimation(frame_rate=render.fps / render.fps_base, start_frame=float(bpy.context.scene.frame_current),
                             frame_step=1.0, location=np.repeat(location[None], count, axis=0),
                             rotation=np.repeat(rotation[None], count, axis=0))


def chosen_state(source_obj, rig: CharacterRig, choice: StateChoice, preset: Preset, options, what: str):
    """The state ``choice`` names, on the rig's body: the rig's current pose, the rest pose, or a
    frame of an action of the capture's armature ``source_obj`` (carried onto the rig)."""
    analysis = rig.analysis
    if choice.pose:
        animation = current_pose_animation(rig.obj, max(3, int(np.ceil(2 * animation_rate() / analysis.motion.rate)) + 2))
        motion, _ = motion_from_animation(analysis.body, analysis.binding, rig.skeleton, animation,
                                          rate=analysis.motion.rate, cutoff=None)
        return take(motion, 0)
    if choice.rest:
        return rest_state(analysis.body, analysis.dynamics.contact_model, analysis.motion.root_position[0],
                          analysis.motion.dt)
    if choice.action is None:
        return take(analysis.motion, analysis.info.state_index(choice.frame, what))
    other = analyse_action(source_obj, choice.action, preset, options)
    return take(rig.carry(other), other.info.state_index(choice.frame, what))


def run_stages(obj, source_action, request: StageRequest, *, stop_after: str = "adapt", write=STAGES,
               progress=None) -> StageRun:
    """Run the stages up to ``stop_after`` and write the results of the stages named in ``write``.

    Raises ``ValueError`` (with a one-line message) on bad input, before anything is written.
    """
    if stop_after not in STAGES:
        raise ValueError(f"unknown stage '{stop_after}'")
    standard = request.standard or request.characters.get("standard") or standard_preset()
    rig = character_rig(obj, analyse_action(obj, source_action, standard, request.options), request.target,
                        override=request.target_map)
    analysis = rig.analysis
    start = chosen_state(obj, rig, request.start, standard, request.options, "the start frame")
    pose = (chosen_state(obj, rig, request.goal_pose, standard, request.options, "the goal frame")
            if request.goal_pose is not None else None)
    body = analysis.body
    goal = goal_from_offset(body, start, request.goal_offset, pose)
    bodies = {name: (body if name == "standard" else body.with_preset(preset))
              for name, preset in request.characters.items()}
    generation = generate(body, analysis.motion, analysis.dynamics.contact_model, start, goal, bodies,
                          source_frames=analysis.info.source_frames, budget=request.budget, stop_after=stop_after,
                          progress=progress, reach=rig.goal_reach())
    actions = write_results(rig, source_action, generation,
                            [s for s in write if s in STAGES[:STAGES.index(stop_after) + 1]], bodies)
    report = generation.report
    report["source"] = {"action": source_action.name, "frames": len(analysis.info.source_frames),
                        "rate_hz": analysis.info.source_rate, "states": analysis.motion.state_count,
                        "state_rate_hz": analysis.motion.rate, "units": analysis.binding.unit_name}
    report["mapping"] = analysis.binding.bone_map.to_json()  # a map file's document
    report["characters"] = {name: preset.to_json() for name, preset in request.characters.items()}
    report["actions"] = {label: action.name for label, action in actions.items()}
    if rig.retarget is not None:
        report["retarget"] = retarget_report(rig, generation)
    return StageRun(analysis, generation, actions, report, rig)


def retarget_report(rig: CharacterRig, generation: Generation) -> dict:
    """The report's ``retarget`` section: the rig, its bone map, its legs' length and its stride over
    the capture's (the reused states M_R, or the whole clip when it stopped before identify)."""
    ident = generation.identification
    reused = slice(ident.s_star, ident.s_star_star + 1)
    planted = rig.source.dynamics.planted[reused]
    strides = [mean_stride(body, Motion(motion.dt, motion.root_position[reused], motion.rotation[reused]), planted)
               for body, motion in ((rig.analysis.body, rig.analysis.motion),
                                    (rig.retarget.source, rig.source.motion))]
    return {"target": rig.obj.name, "map": rig.analysis.binding.bone_map.classes(),
            "found_by": rig.analysis.binding.bone_map.describe(), "baked_onto_controls": rig.baked,
            "leg_length_ratio": rig.retarget.leg_ratio,
            "stride_ratio": strides[0] / strides[1] if np.isfinite(strides).all() and strides[1] > 0 else None}


def write_results(rig: CharacterRig, source_action, generation: Generation, stages, bodies: dict) -> dict:
    """New Actions on ``rig.obj`` for the results of ``stages`` (each character's with its own cost
    curve g on its body of ``bodies``); the last one written stays assigned."""
    obj, scene = rig.obj, bpy.context.scene
    frame_start = float(scene.frame_start)
    rate = rig.analysis.motion.rate
    stem = source_action.name if rig.retarget is None else f"{source_action.name} on {obj.name}"
    actions = {}
    ident = generation.identification
    composition = generation.composition
    reused_at = composition.reused[0] if composition is not None else 0
    if "identify" in stages:
        reused = take(generation.placed_source, np.arange(ident.s_star, ident.s_star_star + 1))
        actions["identify"] = stage_actions.write_motion(
            rig, reused, f"{stem} | identify | M_R",
            frame_start=stage_actions.state_frame(reused_at, rate, frame_start))
    if "complement" in stages and composition is not None:
        for label, (lo, hi) in (("M_C0", (0, composition.reused[0] + 1)),
                                ("M_C1", (composition.reused[1] - 1, composition.motion.state_count))):
            piece = take(composition.motion, np.arange(lo, hi))
            actions[f"complement {label}"] = stage_actions.write_motion(
                rig, piece, f"{stem} | complement | {label}",
                frame_start=stage_actions.state_frame(lo, rate, frame_start))
    if "compose" in stages and composition is not None:
        action = stage_actions.write_motion(rig, composition.motion, f"{stem} | compose | M_T",
                                            frame_start=frame_start)
        write_cost_curve(obj, action, generation.state_cost, rate, frame_start)
        actions["compose"] = action
    if "adapt" in stages:
        for name, motion in generation.adapted.items():
            if motion is composition.motion and "compose" in actions:  # the standard character: M_T itself
                actions[f"adapt {name}"] = actions["compose"]
                continue
            action = stage_actions.write_motion(rig, motion, f"{stem} | adapt | {name}", frame_start=frame_start)
            cost = Evaluator(bodies[name], generation.contact).costs(hold_ends(motion)).g[0]
            write_cost_curve(obj, action, np.concatenate(([0.0], cost[1:-1])), rate, frame_start)
            actions[f"adapt {name}"] = action
    if composition is not None:
        last = stage_actions.state_frame(composition.motion.state_count - 1, rate, frame_start)
        scene.frame_end = max(scene.frame_end, last)
        stage_actions.add_markers({"I": 0, "S*": composition.reused[0], "S**": composition.reused[1] - 1,
                                   "G": composition.motion.state_count - 1}, rate, frame_start)
    if source_action.library is None:  # a linked one (a library override's) is kept by its library
        source_action.use_fake_user = True
    return actions


def assign(obj, action) -> None:
    """Make ``action`` the armature's (through its slot on Blender 4.4+)."""
    obj.animation_data.action = action
    if hasattr(obj.animation_data, "action_slot") and len(getattr(action, "slots", ())):
        obj.animation_data.action_slot = action.slots[0]


def last_frame(run: StageRun) -> int:
    """The scene frame of G."""
    return stage_actions.state_frame(run.generation.composition.motion.state_count - 1, run.analysis.motion.rate,
                                     float(bpy.context.scene.frame_start))


def write_cost_curve(obj, action, state_cost: np.ndarray, rate: float, frame_start: float) -> None:
    """The per-state cost g ``(T,)`` at the working ``rate``, resampled to the scene's frames, as the
    animated custom property :data:`COST_PROPERTY` of ``action``."""
    fps = stage_actions.scene_fps(bpy.context.scene)
    frames = np.arange(int(round((len(state_cost) - 1) * fps / rate)) + 1)
    cost = np.interp(frames * rate / fps, np.arange(len(state_cost)), state_cost)
    write_custom_property_curve(obj, action, COST_PROPERTY, cost, frame_start)
