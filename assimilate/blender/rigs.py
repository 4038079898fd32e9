"""Armatures made from bone lists or from the engine's bodies (a character of a preset's proportions).

Headless-safe: the bones are added in Edit Mode through a context override on the new object, and
the previous active object and mode are restored.
"""
from __future__ import annotations

import numpy as np

import bpy

from ..engine.body import Body


def new_armature(name: str, bones, *, rolls=None) -> bpy.types.Object:
    """A new armature Object ``name`` in the scene's collection with ``bones`` = ``[(name, parent or
    None, head (3,), tail (3,))]`` in metres (world = armature space), parents listed first, each
    bone ``rolls[name]`` rad about its axis (default 0)."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    view_layer = bpy.context.view_layer
    active = view_layer.objects.active
    view_layer.objects.active = obj
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode="EDIT")
        try:
            for bone_name, parent, head, tail in bones:
                bone = data.edit_bones.new(bone_name)
                bone.head, bone.tail = tuple(map(float, head)), tuple(map(float, tail))
                bone.roll = float((rolls or {}).get(bone_name, 0.0))
                if parent is not None:
                    bone.parent = data.edit_bones[parent]
                    bone.use_connect = np.allclose(data.edit_bones[parent].tail, bone.head, atol=1e-6)
        finally:
            bpy.ops.object.mode_set(mode="OBJECT")
    view_layer.objects.active = active
    return obj


def body_bones(body: Body) -> list:
    """``[(name, parent, head, tail)]`` of ``body``'s segments at rest (world, m): each from its joint to
    its distal point (a point segment is given a centimetre along its rest frame's Y axis)."""
    heads, distals, frames = body.rest_heads(), body.rest_distals(), body.rest_world_rotations()
    out = []
    for b, name in enumerate(body.segment_names):
        tail = distals[b] if body.length[b] >= 0.01 else heads[b] + 0.01 * frames[b][:, 1]
        parent = body.segment_names[body.parents[b]] if body.parents[b] >= 0 else None
        out.append((name, parent, heads[b], tail))
    return out


BODY_PRESET = "assimilate_body_of"  # custom property: the preset whose analytic body a rig was made of


def armature_from_body(body: Body, name: str) -> bpy.types.Object:
    """A rig of ``body``'s proportions (e.g. :func:`engine.body.standard_body` of a preset): one bone
    per segment, named after it, so that the bone maps read it back as the same body. The rig
    remembers the preset (:data:`BODY_PRESET`): that character has the rig's proportions."""
    obj = new_armature(name, body_bones(body))
    obj[BODY_PRESET] = body.preset.name
    return obj
