"""The character rig a capture goes onto: found, loaded and checked before anything is written.

A target is an armature of the open file (the panel's "Character rig"), an armature appended from
a .blend (``run --target FILE.blend:OBJECT``) or the rest skeleton of another capture
(``run --target-bvh CLIP.bvh``). :func:`target_problem` says in one line why a rig cannot be one.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import bpy

from ..engine.clip import ClipAnalysis
from ..engine.mapping import map_bones
from ..engine.run import Rig
from ..engine.skeleton import Skeleton
from . import rigify
from .rigs import BODY_PRESET
from .armature_data import skeleton_from_armature


def append_armature(path, name: str) -> bpy.types.Object:
    """Append the armature Object ``name`` of the .blend ``path`` into the current scene (local data:
    it is written with the results; the file itself is only read)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"target file not found: {path}")
    try:
        with bpy.data.libraries.load(os.fspath(path), link=False) as (source, loaded):
            if name not in source.objects:
                armatures = ", ".join(sorted(source.objects)) or "none"
                raise ValueError(f"{path.name} has no object named '{name}' (objects: {armatures[:160]})")
            loaded.objects = [name]
    except OSError as error:
        raise ValueError(f"cannot read {path.name} as a .blend file ({error})") from None
    obj = loaded.objects[0]
    if obj is None:
        raise ValueError(f"{path.name}: the object '{name}' could not be appended")
    bpy.context.scene.collection.objects.link(obj)
    if obj.type != "ARMATURE":
        bpy.data.objects.remove(obj)
        raise ValueError(f"'{name}' in {path.name} is not an armature")
    return obj


def target_problem(obj, driven_bones=()) -> str | None:
    """Why ``obj`` cannot take the results (None = it can): not an armature, linked without an
    override, a non-uniform object scale, or constraints or drivers on the bones it would be keyed
    on (``driven_bones``: their keys would be overridden, so the result would not play)."""
    if obj is None or obj.type != "ARMATURE":
        return f"the character rig '{getattr(obj, 'name', obj)}' is not an armature"
    if obj.library is not None and obj.override_library is None:
        return f"the character rig '{obj.name}' is linked from {obj.library.filepath}: make a library override first"
    scale = np.asarray(obj.matrix_world.to_scale())
    if np.ptp(scale) > 1e-4 * np.abs(scale).max():
        return (f"the character rig '{obj.name}' has a non-uniform scale ({', '.join(f'{s:g}' for s in scale)}): "
                "apply it (Object > Apply > Scale) first")
    for name in driven_bones:
        bone = obj.pose.bones[name]
        active = [c.name for c in bone.constraints if c.enabled and c.influence > 0]
        if active:
            return (f"bone '{name}' of '{obj.name}' is driven by its constraint '{active[0]}': keys on it would "
                    "not play (map that part onto the bone an animator keys, or mute the constraint)")
    drivers = obj.animation_data.drivers if obj.animation_data else ()
    for fcurve in drivers:
        for name in driven_bones:
            if fcurve.data_path.startswith(f'pose.bones["{bpy.utils.escape_identifier(name)}"].'):
                return f"bone '{name}' of '{obj.name}' has a driver on {fcurve.data_path.rsplit('.', 1)[-1]}"
    return None


@dataclass(frozen=True)
class CharacterRig:
    """The armature the results go on.

    Attributes:
        obj: the armature Object (the capture's own, or the character rig).
        skeleton: its bones at rest as its body reads them (a generated Rigify rig's ORG bones).
        rig: the engine's :class:`engine.run.Rig` for it (None: the capture's own armature).
        baked: True for a generated Rigify rig: its keys are baked onto its FK controls
            (:mod:`.rigify`); otherwise pose channels are keyed on its bones.
    """

    obj: object
    skeleton: Skeleton
    rig: Rig | None = None
    baked: bool = False

    def keyed_bones(self, analysis: ClipAnalysis) -> list | None:
        """The bones results are keyed on (``analysis``: the clip on this rig's body): every segment's
        bone on the capture's own armature (None), the mapped bones on a character rig (its unmapped
        links keep their pose)."""
        return None if self.rig is None else list(analysis.binding.bone_map.bone_class)


def character_rig(source_obj, target=None, *, override: dict | None = None) -> CharacterRig:
    """The rig the results of a clip of ``source_obj`` go on: ``target``, or the capture's own
    armature when ``target`` is None or is it. A target is refused (ValueError, one line) when
    :func:`target_problem` says why, or when its bones do not map (``override`` as
    :func:`engine.mapping.map_bones`'s)."""
    if target is None or target == source_obj:
        return CharacterRig(source_obj, skeleton_from_armature(source_obj))
    problem = target_problem(target)
    if problem:
        raise ValueError(problem)
    if rigify.is_generated_rig(target):
        skeleton, bone_map = rigify.body_skeleton(target)
        named = {b for bones in (override or {}).values() for b in ([bones] if isinstance(bones, str) else bones)}
        if named <= set(skeleton.names):
            # its ORG bones (an override of them too): the results are baked onto its FK controls
            bone_map = map_bones(skeleton, override=override) if override else bone_map
            return CharacterRig(target, skeleton, Rig(target.name, skeleton, bone_map), baked=True)
    skeleton = skeleton_from_armature(target)
    bone_map = map_bones(skeleton, override=override)
    problem = target_problem(target, list(bone_map.bone_class))
    if problem:
        raise ValueError(problem)
    return CharacterRig(target, skeleton, Rig(target.name, skeleton, bone_map, body_of=target.get(BODY_PRESET)))
