"""The settings a user (or a script) gives the stages: ``Object.assimilate`` on the armature.

Everything the panel shows lives here, so a script drives exactly what the panel drives::

    s = obj.assimilate
    s.source_action = bpy.data.actions["131_01"]
    s.start_mode, s.start_frame = "ACTION", 1
    s.goal_offset = (0.0, 3.0, 0.0)            # m: sideways (right), forward, up, from I's facing
    s.parts["thigh_l"].C_m = 2.0
    bpy.ops.assimilate.generate()

The character is the panel's: total mass, height and per part a mass share, C_m and C_b (the
lengths come from the loaded preset and only shape the analytic body). ``character_name`` is the
loaded preset's name, or ``custom`` once a value is edited.
"""
from __future__ import annotations

import json

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from ..engine.options import CUTOFF, SEARCH_BUDGET, STATE_RATE, AnalysisOptions
from ..engine.parts import PART_NAMES, PartParameters, Preset, standard_preset



def counterpart(part: str) -> str | None:
    """``thigh_l`` <-> ``thigh_r``; None for the axial parts."""
    if part.endswith("_l"):
        return part[:-2] + "_r"
    if part.endswith("_r"):
        return part[:-2] + "_l"
    return None


CHARACTER_LISTENERS = []  # f(obj) called after the panel's character changed (live.character_changed)


def _character_changed(obj) -> None:
    for listener in CHARACTER_LISTENERS:
        listener(obj)


def _edited(settings) -> None:
    if not settings.loading and settings.character_name != "custom":
        settings.character_name = "custom"


def _part_update(key: str):
    def update(self, context):
        settings = self.id_data.assimilate
        if settings.loading:
            return
        _edited(settings)
        other = counterpart(self.name)
        if settings.mirror_sides and other and other in settings.parts:
            twin = settings.parts[other]
            if abs(getattr(twin, key) - getattr(self, key)) > 1e-9:  # the twin's own update stops here
                setattr(twin, key, getattr(self, key))
        _character_changed(self.id_data)
    return update


def _settings_update(self, context):
    _edited(self)


_items_cache = []  # Blender needs the dynamic enum's strings kept alive


def preset_items(self, context) -> list:
    """The preset menu's items: the shipped presets, then the user's (a dynamic EnumProperty's
    items callback, defined before the class because the annotations are evaluated late)."""
    from . import user_presets

    items = []
    for n, (name, origin) in enumerate(user_presets.available()):
        items.append((name, name, f"{'Your' if origin == 'user' else 'Shipped'} preset '{name}'", n))
    _items_cache[:] = items or [("standard", "standard", "The paper's standard character", 0)]
    return _items_cache


class AssimilatePart(bpy.types.PropertyGroup):
    """One body part of the panel's character (``name`` is the part, e.g. ``thigh_l``)."""

    C_m: FloatProperty(name="C_m", description="Muscle strength of this part relative to the standard character: adapt "
                       "lets a stronger part move more and faster (the paper's C_m)",
                       default=1.0, min=0.01, soft_min=0.1, soft_max=4.0, precision=2, step=5,
                       update=_part_update("C_m"))
    C_b: FloatProperty(name="C_b", description="Bone strength of this part relative to the standard character: adapt "
                       "lets a part with stronger bones bear more load (the paper's C_b)",
                       default=1.0, min=0.01, soft_min=0.1, soft_max=4.0, precision=2, step=5,
                       update=_part_update("C_b"))
    mass_share: FloatProperty(name="Mass share", description="Fraction of the total mass in this part "
                              "(the shares are normalised to add up to 1)", default=0.05, min=1e-4, max=1.0,
                              precision=4, step=0.1, update=_part_update("mass_share"))
    length: FloatProperty(name="Length", description="Part length of the analytic body (m)", default=0.3,
                          min=1e-3, unit="LENGTH", options=set())


class AssimilateBoneRow(bpy.types.PropertyGroup):
    """One row of a character rig's bone map: ``name`` is the part (or link class, e.g. ``neck``)."""

    bone: StringProperty(name="Bone", description="The rig's bone this part drives (empty = the part is not mapped)")


class AssimilateSettings(bpy.types.PropertyGroup):
    """Source, start, goal and character for the stages; the last run's figures."""

    source_action: PointerProperty(type=bpy.types.Action, name="Source",
                                   description="The captured motion to reuse (never modified)")
    target: PointerProperty(type=bpy.types.Object, name="Character Rig", poll=lambda self, obj: obj.type == "ARMATURE",
                            description="The armature the results go on, with its own proportions and rest pose "
                            "(empty = this capture's armature)")
    start_mode: EnumProperty(name="Start", items=(
        ("ACTION", "Action Frame", "Start at a frame of an action (the source unless another is picked)"),
        ("POSE", "Current Pose", "Start at the armature's pose as it is now")), default="ACTION")
    start_action: PointerProperty(type=bpy.types.Action, name="Start Action",
                                  description="Action of the start state (empty = the source)")
    start_frame: FloatProperty(name="Start Frame", description="Scene frame of the start state I", default=1.0)
    goal_mode: EnumProperty(name="Goal", items=(
        ("OFFSET", "Offset", "The start pose moved by an offset relative to the character's facing"),
        ("ACTION", "Action Frame", "The pose of a frame of an action, placed at the offset")), default="OFFSET")
    goal_offset: FloatVectorProperty(name="Goal Offset", size=3, default=(0.0, 3.0, 0.0), subtype="XYZ",
                                     unit="LENGTH", description="Metres from I: sideways to the right, "
                                     "forward, up, relative to the direction I faces (as --goal-offset)")
    goal_action: PointerProperty(type=bpy.types.Action, name="Goal Action",
                                 description="Action whose pose the goal takes (empty = the source)")
    goal_frame: FloatProperty(name="Goal Frame", description="Scene frame of the goal pose", default=1.0)

    character_name: StringProperty(name="Character", default="standard",
                                   description="The loaded preset, or 'custom' once a value is edited")
    preset: EnumProperty(name="Preset", items=preset_items,
                        description="The character to load with Load: the shipped presets, then yours")
    mass: FloatProperty(name="Total Mass", description="Total body mass (kg): each part weighs its mass share of it, and the "
                        "forces the stages weigh scale with it", default=60.0, min=1.0, soft_max=200.0,
                        precision=1, update=_settings_update)
    height: FloatProperty(name="Height", description="The character's standing height, kept in its preset file "
                          "(m). It changes no result: the body has the bones of the rig it goes on",
                          default=1.85, min=0.3, soft_max=2.5, unit="LENGTH", update=_settings_update)
    parts: CollectionProperty(type=AssimilatePart)
    active_part: IntProperty(default=0, options={"HIDDEN"})
    mirror_sides: BoolProperty(name="Left and Right Together", default=True,
                               description="Editing a left part edits the right one too, and back")
    also_adapt: StringProperty(name="Also Adapt To", default="",
                               description="Presets adapted too, each to an Action of its own, comma-separated (the "
                               "panel's checklist sets it; 'strong-muscles, weak-segments' is the paper's experiment)")
    goal_object: PointerProperty(type=bpy.types.Object, name="Goal Empty", poll=lambda self, obj: obj.type == "EMPTY",
                                 description="An Empty where G stands: its position (on the floor below it) "
                                 "replaces the goal offset; empty = use the offset")
    keep_earlier: BoolProperty(name="Keep Earlier Results", default=False,
                               description="Keep the Actions of earlier runs; off: a run replaces the earlier "
                               "run's Actions of the same name (those nothing else uses)")
    live: BoolProperty(name="Live", default=False,
                       description="After Generate, a change of C_m, C_b or the preset adapts the motion again "
                       "(only the adapt stage, from the stored M_T) and updates the character's Action")
    budget: IntProperty(name="Search Budget", default=SEARCH_BUDGET, min=10, max=100000,
                        description="How many states the search for the way in and the way out may try per gap: "
                        "more finds cheaper joins and takes longer")
    state_rate: FloatProperty(name="State Rate", default=STATE_RATE, min=5.0, max=240.0, precision=0,
                              description="States per second the stages work at (Hz): the capture is sampled at "
                              "this rate before the search, and the results keyed at the scene's frames")
    cutoff: FloatProperty(name="Filter Cut-off", default=CUTOFF, min=0.0, soft_max=30.0, precision=1,
                          description="The capture is low-pass filtered at this frequency before its forces are "
                          "computed (Hz; 0 = not filtered)")
    bone_rows: CollectionProperty(type=AssimilateBoneRow, name="Bone Map",
                                  description="On a character rig: which of its bones each part drives (empty = "
                                  "found automatically)")
    active_bone_row: IntProperty(default=0, options={"HIDDEN"})
    key_every_frame: BoolProperty(name="Key Every Frame", default=False,
                                  description="Key the results at every frame, straight lines between the "
                                  "states (off: keys at the states only, 30 per second, with smooth curves "
                                  "between them)")
    last_report: StringProperty(default="", options={"HIDDEN"}, description="The last run's report (JSON)")
    loading: BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"},
                          description="True while a preset is copied in (no 'custom' renaming, no mirroring)")


def ensure_parts(settings) -> None:
    """Give ``settings`` the 16 parts with the standard character's values when it has none."""
    if [p.name for p in settings.parts] != list(PART_NAMES):
        set_character(settings, standard_preset())


def set_character(settings, preset: Preset) -> None:
    """Copy a preset into the properties (character name, mass, height, every part)."""
    settings.loading = True
    try:
        settings.parts.clear()
        for part in PART_NAMES:
            values = preset.parts[part]
            item = settings.parts.add()
            item.name = part
            item.mass_share, item.length, item.C_m, item.C_b = (values.mass_share, values.length, values.C_m,
                                                                values.C_b)
        settings.mass = preset.mass
        settings.height = preset.height if preset.height is not None else standard_preset().height
        settings.character_name = preset.name
    finally:
        settings.loading = False
    _character_changed(settings.id_data)


def character(settings) -> Preset:
    """The panel's character as a validated :class:`Preset` (mass shares normalised)."""
    from ..engine.parts import preset_from_json

    parts = {p.name: p for p in settings.parts}
    missing = [name for name in PART_NAMES if name not in parts]
    if missing:
        raise ValueError(f"the character has no values for {', '.join(missing)}")
    total = sum(parts[name].mass_share for name in PART_NAMES)
    data = {"name": settings.character_name or "custom", "mass_kg": settings.mass, "height_m": settings.height,
            "parts": {name: {"mass_share": parts[name].mass_share / total, "length_m": parts[name].length,
                             "C_m": parts[name].C_m, "C_b": parts[name].C_b} for name in PART_NAMES}}
    return preset_from_json(data, origin="the panel's character")


def standard_character(settings) -> Preset:
    """The stages' standard character: the paper's, with the panel's total mass."""
    from dataclasses import replace

    return replace(standard_preset(), mass=settings.mass)


def last_run_document(report, stage: str, character: str, seconds: float) -> dict:
    """What :attr:`AssimilateSettings.last_report` stores of a run: its report and which button ran
    for which character, in how long."""
    return {"stage": stage, "character": character, "seconds_total": seconds, "report": report.to_json()}


def last_run(settings) -> tuple:
    """``(document, Report)`` of the last run stored on ``settings`` (``({}, None)`` when there is none
    or it cannot be read: a file saved by another version)."""
    from ..engine.report import Report

    try:
        document = json.loads(settings.last_report) if settings.last_report else {}
        return document, Report.from_json(document["report"]) if document else None
    except (ValueError, KeyError, TypeError):
        return {}, None


def analysis_options(settings) -> AnalysisOptions:
    """How the stages read the clip: the Advanced sub-panel's state rate and filter cut-off."""
    return AnalysisOptions(rate=settings.state_rate, cutoff=settings.cutoff if settings.cutoff > 0 else None)


def bone_map_override(settings) -> dict | None:
    """A character rig's bone map rows as the override of its automatic map (``{class: [bones]}``;
    a row without a bone unmaps its class), None when there are no rows."""
    override = {}
    for row in settings.bone_rows:
        override.setdefault(row.name, [])
        if row.bone:
            override[row.name].append(row.bone)
    return override or None


CLASSES = (AssimilatePart, AssimilateBoneRow, AssimilateSettings)


def register_properties() -> None:
    bpy.types.Object.assimilate = PointerProperty(type=AssimilateSettings, name="Assimilate")


def unregister_properties() -> None:
    if hasattr(bpy.types.Object, "assimilate"):
        del bpy.types.Object.assimilate


__all__ = ["AssimilateBoneRow", "AssimilatePart", "AssimilateSettings", "CLASSES", "PartParameters",
           "analysis_options", "bone_map_override", "character", "counterpart", "ensure_parts", "last_run", "last_run_document", "set_character", "standard_character"]
