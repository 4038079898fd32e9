"""The one way through a run: a source clip, a start and a goal, characters and (optionally) a
character rig in; the four stages' results and their report out. Pure numpy: the Blender layer
reads armatures and actions into :class:`Clip` and :class:`Rig` and writes the results back
(``blender.pipeline``); the command line, the batch, the panel, the tools and the tests all come
through :func:`run_clip`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .clip import ClipAnalysis, analyse_clip
from .body import Body, body_from_skeleton
from .mapping import BoneMap, map_bones
from .motion import Motion, motion_from_animation
from .options import GOAL_OFFSET, SEARCH_BUDGET, AnalysisOptions
from .parts import Preset, proportions_note, standard_preset
from .placement import GOAL_REACH, goal_from_offset, offset_toward, rest_state
from .report import Report, Retargeting, Source
from .skeleton import Skeleton, SkeletonAnimation
from .stepping import Step, drive
from .stages.experiment import STAGES, Generation, adapt_to, generation_steps, with_adapted
from .stages.quality import contact_figures
from .stages.retarget import Retarget, carry, goal_reach, mean_stride, retarget_clip
from .stages.states import take


@dataclass(frozen=True)
class Clip:
    """A clip as the engine reads it: its armature at rest and its sampled pose channels."""

    name: str
    skeleton: Skeleton
    animation: SkeletonAnimation


@dataclass(frozen=True)
class StateChoice:
    """A state: a frame of a clip of the capture's skeleton (``clip`` None = the source; ``frame``
    None = its first), the rest pose, or ``pose``: a pose held (the rig's current pose, sampled
    for a few frames, on the rig's skeleton)."""

    clip: Clip | None = None
    frame: float | None = None
    rest: bool = False
    pose: SkeletonAnimation | None = None


@dataclass(frozen=True)
class Rig:
    """The character rig the results go onto: its bones at rest as its body reads them, and their
    map (None: found from ``override`` and the tables and structure, :func:`mapping.map_bones`)."""

    name: str
    skeleton: Skeleton
    bone_map: BoneMap | None = None
    override: dict | None = None
    body_of: str | None = None  # the preset whose analytic body the rig was made of (it has its proportions)


@dataclass(frozen=True)
class RunRequest:
    """Everything a run needs (defaults: :mod:`options`)."""

    source: Clip
    start: StateChoice = StateChoice()
    goal_offset: tuple = GOAL_OFFSET  # m: right, forward, up relative to I's facing
    goal_point: tuple | None = None  # (3,) where G's root stands, in the armature's world units (a goal
                                     # Empty's position); over goal_offset when given
    goal_pose: StateChoice | None = None
    characters: dict = field(default_factory=lambda: {"standard": standard_preset()})  # name -> Preset
    budget: int = SEARCH_BUDGET
    options: AnalysisOptions = AnalysisOptions()
    standard: Preset | None = None  # the stages' standard character; None = characters["standard"] or the paper's
    target: Rig | None = None  # None: the capture's own skeleton
    stop_after: str = "adapt"
    goal_in_world_units: bool = False  # goal_offset in the armature's world units (Blender's), not the body's metres


@dataclass
class RunResult:
    """What :func:`run_clip` made.

    Attributes:
        capture: the source clip on the capture's own body.
        analysis: the source clip on the body the stages ran on (``capture``, or carried onto the rig).
        retarget: how the capture went onto the rig (None without one).
        start, goal: I and G (single states, on that body).
        bodies: character -> the body it was adapted on.
        report: the run's report.
    """

    capture: ClipAnalysis
    analysis: ClipAnalysis
    retarget: Retarget | None
    start: Motion
    goal: Motion
    generation: Generation
    bodies: dict
    report: Report


def analyse(clip: Clip, preset: Preset, options: AnalysisOptions) -> ClipAnalysis:
    """``clip`` on its own body (masses of ``preset``), read as ``options`` say."""
    return analyse_clip(clip.skeleton, clip.animation, preset, rate=options.rate, cutoff=options.cutoff,
                        bone_override=options.override_for(clip.skeleton.names), scheme=options.scheme,
                        unit_scale=options.unit_scale(), height=options.height)


def onto_rig(capture: ClipAnalysis, rig: Rig | None) -> tuple:
    """``(analysis, retarget)``: the capture as it is without a rig, else carried onto its body."""
    if rig is None:
        return capture, None
    bone_map = rig.bone_map or map_bones(rig.skeleton, override=rig.override)
    body, binding = body_from_skeleton(rig.skeleton, bone_map, capture.body.preset)
    return retarget_clip(capture, body, binding)


def chosen_state(choice: StateChoice, capture: ClipAnalysis, analysis: ClipAnalysis, retarget: Retarget | None,
                 rig_skeleton: Skeleton, preset: Preset, options: AnalysisOptions, what: str) -> Motion:
    """The state ``choice`` names, on the body the stages run on (``analysis``'s)."""
    if choice.pose is not None:
        motion, _ = motion_from_animation(analysis.body, analysis.binding, rig_skeleton, choice.pose,
                                          rate=analysis.motion.rate, cutoff=None)
        return take(motion, 0)
    if choice.rest:
        return rest_state(analysis.body, analysis.dynamics.contact_model, analysis.motion.root_position[0],
                          analysis.motion.dt)
    if choice.clip is None:
        return take(analysis.motion, analysis.info.state_index(choice.frame, what))
    other = analyse(choice.clip, preset, options)
    motion = other.motion if retarget is None else carry(retarget, other.motion, other.dynamics.contact_model,
                                                         other.dynamics.planted)
    return take(motion, other.info.state_index(choice.frame, what))


def run_clip(request: RunRequest, progress=None) -> RunResult:
    """Run the stages up to ``request.stop_after`` on the rig's body (or the capture's): :func:`run_steps`
    through, ``progress(fraction, label)`` called before each step. Raises ``ValueError`` with a
    one-line message on bad input (nothing is made then)."""
    return drive(run_steps(request), progress)


def run_steps(request: RunRequest):
    """:func:`run_clip` as a generator of :class:`stepping.Step`: ``analyse`` (the clips and the rig
    read, I and G placed), then the stages' (:func:`stages.experiment.generation_steps`); returns
    the :class:`RunResult`."""
    if request.stop_after not in STAGES:
        raise ValueError(f"unknown stage '{request.stop_after}' (stages: {', '.join(STAGES)})")
    yield Step("analyse")
    standard = request.standard or request.characters.get("standard") or standard_preset()
    capture = analyse(request.source, standard, request.options)
    analysis, retarget = onto_rig(capture, request.target)
    skeleton = request.target.skeleton if request.target is not None else request.source.skeleton

    def state(choice, what):
        return chosen_state(choice, capture, analysis, retarget, skeleton, standard, request.options, what)

    start = state(request.start, "the start frame")
    pose = state(request.goal_pose, "the goal frame") if request.goal_pose is not None else None
    body = analysis.body
    offset = goal_metres(request, analysis)
    if request.goal_point is not None:
        offset = offset_toward(body, start, np.asarray(request.goal_point, float) * analysis.binding.unit_scale)
    goal = goal_from_offset(body, start, offset, pose)
    bodies = {name: character_body(body, name, preset) for name, preset in request.characters.items()}
    reach = GOAL_REACH if retarget is None else goal_reach(retarget, capture.motion, GOAL_REACH)
    generation = yield from generation_steps(body, analysis.motion, analysis.dynamics.contact_model, start, goal,
                                             bodies, source_frames=analysis.info.source_frames,
                                             budget=request.budget, stop_after=request.stop_after, reach=reach)
    info = analysis.info
    rig = request.target
    notes = [proportions_note(preset, "the capture's armature" if rig is None else rig.name)
             for preset in request.characters.values() if rig is None or preset.name != rig.body_of]
    notes += [one_sided_note(capture.binding.bone_map, "the capture's"),
              None if rig is None else one_sided_note(analysis.binding.bone_map, f"{rig.name}'s")]
    report = replace(generation.report, notes=generation.report.notes + tuple(n for n in notes if n),
                     source=Source(request.source.name, len(info.source_frames), info.source_rate,
                                   analysis.motion.state_count, analysis.motion.rate, capture.binding.unit_name),
                     mapping=capture.binding.bone_map.to_json(),
                     characters={name: preset.to_json() for name, preset in request.characters.items()},
                     retarget=None if retarget is None else retargeting(request.target.name, analysis, capture,
                                                                        retarget, generation),
                     capture=contact_figures(analysis.dynamics, slice(generation.identification.s_star,
                                                                      generation.identification.s_star_star + 1)))
    return RunResult(capture, analysis, retarget, start, goal, generation, bodies, report)


def one_sided_note(bone_map: BoneMap, whose: str) -> str | None:
    """A line for people when ``bone_map`` maps a part on one side of the body only (:meth:`BoneMap.one_sided`)."""
    parts = bone_map.one_sided()
    if not parts:
        return None
    mapped = ", ".join(f"{p}: {'left' if f'{p}_l' in bone_map.found_by else 'right'} only" for p in parts)
    return (f"{whose} bone map has parts on one side only ({mapped}): the two sides may be mapped differently; "
            f"check the map (report 'mapping') and give the bones by hand if so (--map PART=BONE)")


def character_body(standard: Body, name: str, preset: Preset) -> Body:
    """The body a character is adapted on: the stages' own for ``standard``, else its geometry with
    ``preset``'s masses and strengths."""
    return standard if name == "standard" else standard.with_preset(preset)


def readapt(result: RunResult, name: str, preset: Preset) -> RunResult:
    """The paper's fifth stage, modify: ``result`` with character ``name`` adapted again, as
    ``preset`` now says, from the same M_T (no other stage runs; every other character's result
    stays as it was). ``result`` must have run through compose."""
    generation = result.generation
    if generation.composition is None:
        raise ValueError("there is no composed motion M_T to adapt: generate first")
    body = character_body(result.analysis.body, name, preset)
    adapted = adapt_to(generation, result.analysis.body, body, result.goal, is_standard=name == "standard")
    generation = replace(generation, adapted={**generation.adapted, name: adapted.motion},
                         report=with_adapted(generation.report, {name: adapted}))
    report = replace(with_adapted(result.report, {name: adapted}),
                     characters={**result.report.characters, name: preset.to_json()})
    return replace(result, generation=generation, bodies={**result.bodies, name: body}, report=report)


def goal_metres(request: RunRequest, analysis: ClipAnalysis) -> tuple:
    """The goal offset in the body's metres: as given, or from the world's units by the metres per
    unit the figure's standing height gave (``binding.unit_scale``): in a world whose units are
    metres a centimetre armature scaled by 0.01 and one standing 1.8 units tall both go 5 units
    for 5 m."""
    if not request.goal_in_world_units:
        return request.goal_offset
    return tuple(float(v) * analysis.binding.unit_scale for v in request.goal_offset)


def retargeting(name: str, analysis: ClipAnalysis, capture: ClipAnalysis, retarget: Retarget,
                generation: Generation) -> Retargeting:
    """The report's ``retarget`` section: the rig, its bone map, its legs' length and its stride over
    the capture's over the reused states M_R."""
    ident = generation.identification
    reused = slice(ident.s_star, ident.s_star_star + 1)
    planted = capture.dynamics.planted[reused]
    strides = [mean_stride(body, Motion(motion.dt, motion.root_position[reused], motion.rotation[reused]), planted)
               for body, motion in ((analysis.body, analysis.motion), (capture.body, capture.motion))]
    ratio = strides[0] / strides[1] if np.isfinite(strides).all() and strides[1] > 0 else None
    bone_map = analysis.binding.bone_map
    return Retargeting(name, bone_map.classes(), bone_map.describe(), float(retarget.leg_ratio),
                       None if ratio is None else float(ratio))
