"""The stages on an armature: what the operators, the command line and batch jobs all call.

``run_stages`` reads the source action (never changing it) and the character rig into the
engine's arrays, runs :func:`engine.run.run_clip`, and writes each stage's result as a new Action
on the rig with a readable name (source [on rig] | stage | detail), each character's with its cost
curve g (an animated custom property, so the Graph Editor plots it next to the motion), and
timeline markers at I, S*, S** and G.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

import bpy

from ..engine import run as engine_run
from ..engine.clip import ClipAnalysis
from ..engine.options import GOAL_OFFSET, SEARCH_BUDGET, AnalysisOptions
from ..engine.parts import Preset, standard_preset
from ..engine.report import Report
from ..engine.skeleton import SkeletonAnimation
from ..engine.stepping import Step, drive
from ..engine.stages.experiment import STAGES, Generation
from ..engine.stages.states import take
from ..engine.stages.transitions import Evaluator, hold_ends
from . import results, stage_actions
from .armature_data import skeleton_from_armature, write_custom_property_curve
from .clips import clip_of
from .targets import CharacterRig, character_rig

COST_PROPERTY = "assimilate_cost_g"


@dataclass(frozen=True)
class StateChoice:
    """A state: a frame of an action played on the capture's armature (None = the source action),
    the rest pose, or (``pose``) the character rig's current pose as it stands in the viewport."""

    action: object = None
    frame: float | None = None  # scene frame; None = the action's first
    rest: bool = False
    pose: bool = False


@dataclass(frozen=True)
class StageRequest:
    """What to generate: start, goal, characters, search budget, how to read the clips and the rig."""

    start: StateChoice = StateChoice()
    goal_offset: tuple = GOAL_OFFSET  # m: sideways to the right, forward, up, relative to I's facing
    goal_pose: StateChoice | None = None
    characters: dict = field(default_factory=lambda: {"standard": standard_preset()})  # name -> Preset
    budget: int = SEARCH_BUDGET
    options: AnalysisOptions = AnalysisOptions()
    standard: Preset | None = None  # the stages' standard character; None = characters["standard"] or the paper's
    target: object = None  # the character rig (an armature Object); None = the capture's own armature
    target_map: dict | None = None  # {class: bone(s)} over the target's automatic bone map
    goal_object: object = None  # an Object (an Empty) where G's root stands, over goal_offset
    keep_earlier: bool = False  # False: a result replaces the earlier one of its name (results.replace_earlier)
    key_every_frame: bool = False  # key every scene frame, LINEAR (default: the states, Bezier)
    goal_in_world_units: bool = False  # goal_offset in Blender units (the panel's length), else the body's metres


@dataclass
class StageRun:
    """The result of :func:`run_stages`: the engine's, the Actions written and where."""

    result: engine_run.RunResult
    actions: dict  # label -> Action written
    report: Report  # the result's, with the Actions' names
    rig: CharacterRig  # where the results went

    @property
    def analysis(self) -> ClipAnalysis:
        return self.result.analysis

    @property
    def generation(self) -> Generation:
        return self.result.generation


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


def engine_choice(source_obj, source_action, rig: CharacterRig, choice: StateChoice,
                  rate: float) -> engine_run.StateChoice:
    """A Blender :class:`StateChoice` as the engine's: actions read into clips, the rig's pose held
    long enough for the working ``rate`` (Hz) to sample it."""
    if choice.pose:
        count = max(3, int(np.ceil(2 * animation_rate() / rate)) + 2)
        return engine_run.StateChoice(pose=current_pose_animation(rig.obj, count))
    if choice.rest:
        return engine_run.StateChoice(rest=True)
    other = None if choice.action in (None, source_action) else clip_of(source_obj, choice.action)
    return engine_run.StateChoice(other, choice.frame)


def run_stages(obj, source_action, request: StageRequest, *, stop_after: str = "adapt", write=STAGES,
               progress=None) -> StageRun:
    """Run the stages up to ``stop_after`` on the rig and write the results of the stages named in
    ``write``: :func:`stage_steps` through, ``progress(fraction, label)`` called before each step.
    Raises ``ValueError`` (with a one-line message) on bad input, before anything is written."""
    return drive(stage_steps(obj, source_action, request, stop_after=stop_after, write=write), progress)


def stage_steps(obj, source_action, request: StageRequest, *, stop_after: str = "adapt", write=STAGES):
    """:func:`run_stages` as a generator of :class:`engine.stepping.Step`: the engine's steps
    (:func:`engine.run.run_steps`), then ``write``; returns the :class:`StageRun`. Nothing in the
    file changes before the last step, so a caller that stops between two steps leaves it as it was."""
    rig = character_rig(obj, request.target, override=request.target_map)
    goal_point = None
    if request.goal_object is not None:
        goal_point = tuple(request.goal_object.matrix_world.translation)
    engine_request = engine_run.RunRequest(
        source=clip_of(obj, source_action),
        start=engine_choice(obj, source_action, rig, request.start, request.options.rate),
        goal_offset=request.goal_offset, goal_point=goal_point, goal_in_world_units=request.goal_in_world_units,
        goal_pose=(None if request.goal_pose is None else
                   engine_choice(obj, source_action, rig, request.goal_pose, request.options.rate)),
        characters=request.characters, budget=request.budget, options=request.options, standard=request.standard,
        target=rig.rig, stop_after=stop_after)
    result = yield from engine_run.run_steps(engine_request)
    yield Step("write", fraction=0.95)
    actions = write_results(rig, result, source_action, [s for s in write if s in STAGES[:STAGES.index(stop_after) + 1]],
                            keep_earlier=request.keep_earlier, every_frame=request.key_every_frame)
    report = replace(result.report, actions={label: action.name for label, action in actions.items()},
                     markers=written_markers() if result.generation.composition is not None else None)
    if report.retarget is not None:
        report = replace(report, retarget=replace(report.retarget, baked_onto_controls=rig.baked))
    return StageRun(result, actions, report, rig)


def write_results(rig: CharacterRig, result: engine_run.RunResult, source_action, stages, *,
                  keep_earlier: bool = False, every_frame: bool = False) -> dict:
    """New Actions on ``rig.obj`` for the results of ``stages`` (each character's with its own cost
    curve g on its body), keyed as :func:`stage_actions.write_motion` says; the last one written
    stays assigned. Each replaces the earlier result of its name unless ``keep_earlier``
    (:func:`results.replace_earlier`)."""
    obj, scene, analysis, generation = rig.obj, bpy.context.scene, result.analysis, result.generation
    frame_start = float(scene.frame_start)
    rate = analysis.motion.rate
    stem = result_stem(rig, source_action)
    actions = {}
    ident = generation.identification
    composition = generation.composition
    reused_at = composition.reused[0] if composition is not None else 0

    def written(motion, name, start):
        return stage_actions.write_motion(rig, analysis, motion, f"{stem} | {name}", frame_start=start,
                                          every_frame=every_frame)

    if "identify" in stages:
        reused = take(generation.placed_source, np.arange(ident.s_star, ident.s_star_star + 1))
        actions["identify"] = written(reused, "identify | M_R", stage_actions.state_frame(reused_at, rate, frame_start))
    if "complement" in stages and composition is not None:
        for label, (lo, hi) in (("M_C0", (0, composition.reused[0] + 1)),
                                ("M_C1", (composition.reused[1] - 1, composition.motion.state_count))):
            piece = take(composition.motion, np.arange(lo, hi))
            actions[f"complement {label}"] = written(piece, f"complement | {label}",
                                                     stage_actions.state_frame(lo, rate, frame_start))
    if "compose" in stages and composition is not None:
        action = written(composition.motion, "compose | M_T", frame_start)
        write_cost_curve(obj, action, generation.state_cost, rate, frame_start)
        actions["compose"] = action
    if "adapt" in stages:
        for name, motion in generation.adapted.items():
            if motion is composition.motion and "compose" in actions:  # the standard character: M_T itself
                actions[f"adapt {name}"] = actions["compose"]
                continue
            actions[f"adapt {name}"] = write_character(rig, result, stem, name, every_frame=every_frame)
    if composition is not None:
        last = stage_actions.state_frame(composition.motion.state_count - 1, rate, frame_start)
        scene.frame_end = max(scene.frame_end, last)
        stage_actions.add_markers({"I": 0, "S*": composition.reused[0], "S**": composition.reused[1] - 1,
                                   "G": composition.motion.state_count - 1}, rate, frame_start)
    if source_action.library is None:  # a linked one (a library override's) is kept by its library
        source_action.use_fake_user = True
    if not keep_earlier:
        results.replace_earlier(actions.values(), keep=(source_action,))
    return actions


def written_markers() -> dict:
    """``{marker: scene frame}`` of the markers :func:`write_results` places (I, S*, S**, G)."""
    return {m.name: m.frame for m in bpy.context.scene.timeline_markers if m.name in ("I", "S*", "S**", "G")}


def result_stem(rig: CharacterRig, source_action) -> str:
    """The start of every result Action's name: the source [on the rig]."""
    return source_action.name if rig.rig is None else f"{source_action.name} on {rig.obj.name}"


def write_character(rig: CharacterRig, result: engine_run.RunResult, stem: str, name: str, *,
                    every_frame: bool = False):
    """A new Action on ``rig.obj`` of character ``name``'s adapted motion (keyed as
    :func:`stage_actions.write_motion` says), with its cost curve g on its own body."""
    motion, frame_start = result.generation.adapted[name], float(bpy.context.scene.frame_start)
    action = stage_actions.write_motion(rig, result.analysis, motion, f"{stem} | adapt | {name}",
                                        frame_start=frame_start, every_frame=every_frame)
    cost = Evaluator(result.bodies[name], result.generation.contact).costs(hold_ends(motion)).g[0]
    write_cost_curve(rig.obj, action, np.concatenate(([0.0], cost[1:-1])), result.analysis.motion.rate, frame_start)
    return action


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
