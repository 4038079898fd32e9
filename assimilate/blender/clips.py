"""Clips into the engine: a BVH file or an armature's Action -> ``ClipAnalysis``.

The only place where the command line and the operators meet Blender data on the way in.
"""
from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, replace
from pathlib import Path

import bpy

from ..engine.body import UNITS
from ..engine.clip import ClipAnalysis, analyse_clip
from ..engine.mapping import present_override, read_map_file
from ..engine.parts import Preset
from .armature_data import animation_from_action, skeleton_from_armature
from .bvh import import_bvh


@dataclass(frozen=True)
class AnalysisOptions:
    """How to read a clip: state rate (Hz), filter cut-off (Hz, None = off), units, bone map, and
    which frames of a BVH file (``(first, last)``, 1-based; None = all).

    ``bone_override`` is the ``--map``; with ``map_where_present`` (a folder of clips) each clip
    takes only the entries whose bones it has. ``map_file`` is the clip's own map file's classes
    (``CLIP.map.json`` beside it, see :func:`clip_options`), applied over the ``--map``.
    """

    rate: float = 30.0
    cutoff: float | None = 6.0
    units: str = "auto"  # auto or a key of body.UNITS
    scheme: str | None = None
    bone_override: dict | None = None
    height: float | None = None
    map_where_present: bool = False
    map_file: dict | None = None
    frames: tuple | None = None


def map_file_of(path) -> Path:
    """Where a clip's own map file is: ``CLIP.map.json`` beside ``CLIP.bvh``."""
    path = Path(path)
    return path.with_name(path.stem + ".map.json")


def clip_options(path, options: AnalysisOptions) -> AnalysisOptions:
    """``options`` for the clip file ``path``: with its map file's classes when it has one (a bad
    map file is a ``MappingError``, one line)."""
    map_file = map_file_of(path)
    if not map_file.is_file():
        return options
    return replace(options, map_file=read_map_file(map_file).classes())


def bone_override(options: AnalysisOptions, names) -> dict | None:
    """The override for an armature with bones ``names``: the ``--map`` (only the bones it has,
    in a folder), then the clip's map file."""
    given = present_override(options.bone_override, names) if options.map_where_present else options.bone_override
    return {**(given or {}), **(options.map_file or {})} or None


def unit_scale(units: str) -> float | None:
    """Metres per armature unit for a ``--units`` value (None = detect)."""
    if units == "auto":
        return None
    if units not in UNITS:
        raise ValueError(f"unknown units '{units}' (use auto, {', '.join(UNITS)})")
    return UNITS[units]


def import_clip(path, options: AnalysisOptions = AnalysisOptions(), *, all_frames: bool = False) -> bpy.types.Object:
    """Import a BVH file with Blender's importer (the frames of ``options``, unless ``all_frames``: a
    clip lending I or G); the scene takes the file's frame rate.

    The importer's progress chatter on stdout is kept out of the command's own output.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        return import_bvh(path, update_scene_fps=True, rate=options.rate,
                          frames=None if all_frames else options.frames)


def analyse_action(obj, action, preset: Preset, options: AnalysisOptions = AnalysisOptions()) -> ClipAnalysis:
    """Analyse ``action`` played on the armature ``obj`` (nothing in Blender is changed)."""
    if obj is None or obj.type != "ARMATURE":
        raise ValueError("the object is not an armature")
    if action is None:
        raise ValueError(f"armature '{obj.name}' has no action to analyse")
    skeleton = skeleton_from_armature(obj)
    animation = animation_from_action(obj, action)
    return analyse_clip(skeleton, animation, preset, rate=options.rate, cutoff=options.cutoff,
                        bone_override=bone_override(options, skeleton.names), scheme=options.scheme,
                        unit_scale=unit_scale(options.units), height=options.height)


def analyse_bvh(path, preset: Preset, options: AnalysisOptions = AnalysisOptions()) -> tuple:
    """Import a BVH file and analyse it (with its map file, if any): ``(armature Object, ClipAnalysis)``."""
    options = clip_options(path, options)
    obj = import_clip(path, options)
    return obj, analyse_action(obj, obj.animation_data.action, preset, options)
