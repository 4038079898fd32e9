"""Clips into the engine: a BVH file or an armature's Action -> ``ClipAnalysis``.

The only place where the command line and the operators meet Blender data on the way in.
"""
from __future__ import annotations

import contextlib
import io

import bpy

from ..engine.body import detect_unit_scale
from ..engine.clip import ClipAnalysis
from ..engine.mapping import map_bones
from ..engine.options import AnalysisOptions
from ..engine.parts import Preset
from ..engine.run import Clip, analyse
from .armature_data import animation_from_action, skeleton_from_armature
from .bvh import import_bvh


def import_clip(path, options: AnalysisOptions = AnalysisOptions(), *, all_frames: bool = False,
                set_scene_rate: bool = True) -> bpy.types.Object:
    """Import a BVH file with Blender's importer (the frames of ``options``, unless ``all_frames``: a
    clip lending I or G); the scene takes the file's frame rate, or (not ``set_scene_rate``: a clip
    imported after the source) keeps its own and the clip's keys are spaced for it.

    The importer's progress chatter on stdout is kept out of the command's own output.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        return import_bvh(path, update_scene_fps=set_scene_rate, fit_scene_rate=not set_scene_rate, rate=options.rate,
                          frames=None if all_frames else options.frames)


def clip_of(obj, action) -> Clip:
    """``action`` played on the armature ``obj``, as the engine reads a clip (nothing is changed)."""
    if obj is None or obj.type != "ARMATURE":
        raise ValueError("the object is not an armature")
    if action is None:
        raise ValueError(f"armature '{obj.name}' has no action to analyse")
    return Clip(action.name, skeleton_from_armature(obj), animation_from_action(obj, action))


def stand_in_metres(obj) -> float:
    """Scale the armature Object ``obj`` (its animation too) so that its figure stands in the scene's
    metres as tall as its units say: a centimetre capture 1.8 m, not 180 units (object scale 0.01).
    Returns the factor applied: 1 when it stands so already, or when its units cannot be told."""
    clip = clip_of(obj, obj.animation_data.action if obj.animation_data else None)
    try:
        metres_per_unit, _ = detect_unit_scale(clip.skeleton, map_bones(clip.skeleton), clip.animation)
    except ValueError:  # bones that do not map, or no human height in any unit: left as it is
        return 1.0
    factor = metres_per_unit / bpy.context.scene.unit_settings.scale_length
    if abs(factor - 1.0) > 1e-9:
        obj.scale = obj.scale * factor
    return factor


def analyse_action(obj, action, preset: Preset, options: AnalysisOptions = AnalysisOptions()) -> ClipAnalysis:
    """Analyse ``action`` played on the armature ``obj`` (nothing in Blender is changed)."""
    return analyse(clip_of(obj, action), preset, options)


def analyse_bvh(path, preset: Preset, options: AnalysisOptions = AnalysisOptions()) -> tuple:
    """Import a BVH file and analyse it (with its map file, if any): ``(armature Object, ClipAnalysis)``."""
    options = options.for_clip(path)
    obj = import_clip(path, options)
    return obj, analyse_action(obj, obj.animation_data.action, preset, options)
