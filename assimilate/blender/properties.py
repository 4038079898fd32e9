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

from ..engine.parts import PART_NAMES, PartParameters, Preset, standard_preset



def counterpart(part: str) -> str | None:
    """``thigh_l`` <-> ``thigh_r``; None for the axial parts."""
    if part.endswith("_l"):
        return part[:-2] + "_r"
    if part.endswith("_r"):
        return part[:-2] + "_l"
    return None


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
    return update


def _settings_update(self, context):
    _edited(self)


class AssimilatePart(bpy.types.PropertyGroup):
    """One body part of the panel's character (``name`` is the part, e.g. ``thigh_l``)."""

    C_m: FloatProperty(name="C_m", description="Muscle strength relative to the standard character",
                       default=1.0, min=0.01, soft_min=0.1, soft_max=4.0, precision=2, step=5,
                       update=_part_update("C_m"))
    C_b: FloatProperty(name="C_b", description="Segment (bone) strength relative to the standard character",
                       default=1.0, min=0.01, soft_min=0.1, soft_max=4.0, precision=2, step=5,
                       update=_part_update("C_b"))
    mass_share: FloatProperty(name="Mass share", description="Fraction of the total mass in this part "
                              "(the shares are normalised to add up to 1)", default=0.05, min=1e-4, max=1.0,
                              precision=4, step=0.1, update=_part_update("mass_share"))
    length: FloatProperty(name="Length", description="Part length of the analytic body (m)", default=0.3,
                          min=1e-3, unit="LENGTH", options=set())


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
    preset: EnumProperty(name="Preset", items=lambda self, context: _preset_items(), description="Character preset")
    mass: FloatProperty(name="Total Mass", description="Total body mass (kg)", default=60.0, min=1.0, soft_max=200.0,
                        precision=1, update=_settings_update)
    height: FloatProperty(name="Height", description="Standing height of the analytic body (m; clips keep their "
                          "captured size)", default=1.85, min=0.3, soft_max=2.5, unit="LENGTH", update=_settings_update)
    parts: CollectionProperty(type=AssimilatePart)
    active_part: IntProperty(default=0, options={"HIDDEN"})
    mirror_sides: BoolProperty(name="Left and Right Together", default=True,
                               description="Editing a left part edits the right one too, and back")
    also_adapt: StringProperty(name="Also Adapt To", default="",
                               description="Comma-separated preset names adapted too (e.g. 'strong-muscles, "
                               "weak-segments' for the paper's experiment)")
    budget: IntProperty(name="Search Budget", default=400, min=10, max=100000,
                        description="Node expansions per complement search")
    key_every_frame: BoolProperty(name="Key Every Frame", default=False,
                                  description="Key the results at every frame, straight lines between the "
                                  "states (off: keys at the states only, 30 per second, with smooth curves "
                                  "between them)")
    last_report: StringProperty(default="", options={"HIDDEN"}, description="The last run's report (JSON)")
    loading: BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"},
                          description="True while a preset is copied in (no 'custom' renaming, no mirroring)")


_items_cache = []  # Blender needs the dynamic enum's strings kept alive


def _preset_items():
    from . import user_presets

    items = []
    for n, (name, origin) in enumerate(user_presets.available()):
        items.append((name, name, f"{'Your' if origin == 'user' else 'Shipped'} preset '{name}'", n))
    _items_cache[:] = items or [("standard", "standard", "The paper's standard character", 0)]
    return _items_cache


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


CLASSES = (AssimilatePart, AssimilateSettings)


def register_properties() -> None:
    bpy.types.Object.assimilate = PointerProperty(type=AssimilateSettings, name="Assimilate")


def unregister_properties() -> None:
    if hasattr(bpy.types.Object, "assimilate"):
        del bpy.types.Object.assimilate


__all__ = ["AssimilatePart", "AssimilateSettings", "CLASSES", "PartParameters", "character", "counterpart",
           "ensure_parts", "last_run", "last_run_document", "set_character", "standard_character"]
