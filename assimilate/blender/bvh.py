"""BVH import and export through Blender's own add-on (``io_anim_bvh``), headless-safe."""
from __future__ import annotations

import os

import numpy as np

import bpy

BVH_ADDON = "io_anim_bvh"


def new_empty_scene() -> None:
    """Reset Blender to an empty factory state (no objects, no actions), for headless use."""
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _ensure_bvh_addon() -> None:
    """Enable ``io_anim_bvh`` if its operators are missing (it is a core add-on on 4.2+)."""
    if hasattr(bpy.types, "IMPORT_ANIM_OT_bvh"):
        return
    import addon_utils

    addon_utils.enable(BVH_ADDON, default_set=True)
    if not hasattr(bpy.types, "IMPORT_ANIM_OT_bvh"):
        raise RuntimeError(f"the Blender add-on {BVH_ADDON!r} could not be enabled")


def _first_line(path: str) -> str:
    with open(path, "r", encoding="utf-8", errors="replace") as file:
        for line in file:
            line = line.strip().lstrip("\ufeff")
            if line:
                return line
    return ""


def _frame_count(path: str):
    """The ``Frames:`` count after ``MOTION``, or None when there is no such line."""
    with open(path, "r", encoding="utf-8", errors="replace") as file:
        for line in file:
            key, _, value = line.partition(":")
            if key.strip().lower() == "frames":
                try:
                    return int(value.strip())
                except ValueError:
                    return None
    return None


def _check_motion_values(path: str) -> None:
    """Refuse a MOTION section with NaN/inf values or rows of the wrong length.

    Blender's importer silently turns such values into rest rotations, so they are checked on
    the text first (parsed by numpy; a file that fails is read again row by row for the message).
    Raises ``ValueError`` naming the frame and the channel.
    """
    channels, rows, in_motion = [], [], False
    joint = None
    with open(path, "r", encoding="utf-8", errors="replace") as file:
        for line in file:
            words = line.split()
            if not words:
                continue
            if in_motion:
                if not words[0].lower().startswith("frame"):  # the "Frames:" and "Frame Time:" lines
                    rows.append(line)
            elif words[0] in ("ROOT", "JOINT"):
                joint = words[1] if len(words) > 1 else "?"
            elif words[0] == "CHANNELS":
                channels += [f"{joint} {name}" for name in words[2:]]
            elif words[0] == "MOTION":
                in_motion = True
    try:
        values = np.loadtxt(rows, ndmin=2, comments=None) if rows else None
        if values is not None and values.shape[1] == len(channels) and np.isfinite(values).all():
            return
    except ValueError:
        pass
    for frame, row in enumerate(rows, start=1):
        try:
            values = [float(word) for word in row.split()]
        except ValueError:
            raise ValueError(f"BVH frame {frame} has a value that is not a number: {path}") from None
        if len(values) != len(channels):
            raise ValueError(f"BVH frame {frame} has {len(values)} values for {len(channels)} channels: {path}")
        bad = [i for i, v in enumerate(values) if v != v or v in (float("inf"), float("-inf"))]
        if bad:
            raise ValueError(f"BVH frame {frame} has a NaN or infinite value ({channels[bad[0]]}): {path}")


def _pointers(collection) -> set:
    return {item.as_pointer() for item in collection}


def _remove_new(before: dict) -> None:
    """Remove the objects, armatures and actions created since ``before`` was taken."""
    for name in ("objects", "armatures", "actions"):
        collection = getattr(bpy.data, name)
        for item in [i for i in collection if i.as_pointer() not in before[name]]:
            collection.remove(item)


def _has_keys(obj) -> bool:
    from .armature_data import action_fcurves, object_slot

    action = obj.animation_data.action if obj.animation_data else None
    if action is None:
        return False
    return any(len(fc.keyframe_points) for fc in action_fcurves(action, object_slot(obj, action)))


def import_bvh(path, *, rotate_mode: str = "QUATERNION", global_scale: float = 1.0,
               update_scene_fps: bool = False) -> bpy.types.Object:
    """Import a BVH file with Blender's importer and return the new armature Object.

    The scene's frame rate and range are left alone unless ``update_scene_fps`` (note that
    ``animation_from_action`` takes its frame rate from the scene, so a 120 Hz clip read with
    the default scene rate reports that rate, e.g. 24 Hz). Keys start at scene frame 1, one
    key per BVH frame (``use_fps_scale=False``). ``rotate_mode`` is the importer's:
    ``"QUATERNION"``, ``"NATIVE"`` (the file's Euler order) or an Euler order like ``"XYZ"``.

    Raises ``ValueError`` (and leaves no new data-blocks behind) on a missing file, a file
    that is not BVH, an importer failure, or a clip without frames.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"BVH file not found: {path}")
    first = _first_line(path)
    if first.upper() != "HIERARCHY":
        raise ValueError(f"not a BVH file (first line is {first[:40]!r}, expected HIERARCHY): {path}")
    if not _frame_count(path):
        raise ValueError(f"BVH file has no frames (missing or zero 'Frames:'): {path}")
    _check_motion_values(path)
    _ensure_bvh_addon()
    before = {name: _pointers(getattr(bpy.data, name)) for name in ("objects", "armatures", "actions")}
    try:
        result = bpy.ops.import_anim.bvh(
            filepath=path, rotate_mode=rotate_mode, global_scale=global_scale,
            use_fps_scale=False, update_scene_fps=update_scene_fps, update_scene_duration=False)
    except RuntimeError as error:
        _remove_new(before)
        last = [line for line in str(error).splitlines() if line.strip()]
        detail = next((line.strip() for line in reversed(last) if "Error" in line and "Location" not in line),
                      last[-1].strip() if last else "unknown error")
        raise ValueError(f"Blender's BVH importer failed on {path}: {detail}") from None
    new = [o for o in bpy.data.objects if o.as_pointer() not in before["objects"] and o.type == "ARMATURE"]
    if "FINISHED" not in result or len(new) != 1:
        _remove_new(before)
        raise ValueError(f"Blender's BVH importer did not create one armature from {path}")
    obj = new[0]
    if not _has_keys(obj):
        _remove_new(before)
        raise ValueError(f"BVH file has no frames: {path}")
    return obj


def export_bvh(obj, path, frame_start: int, frame_end: int, *, rotate_mode: str = "NATIVE",
               global_scale: float = 1.0) -> None:
    """Write the armature ``obj``'s evaluated animation over ``frame_start..frame_end`` to a BVH.

    Uses ``bpy.ops.export_anim.bvh``; ``obj`` is made the selected, active object (the export
    operator reads ``context.object``), also without a UI, through a context override.
    """
    if obj is None or obj.type != "ARMATURE":
        raise ValueError("export_bvh needs an armature object")
    _ensure_bvh_addon()
    view_layer = bpy.context.view_layer
    for other in view_layer.objects:
        other.select_set(other == obj)
    view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj],
                                   selected_editable_objects=[obj]):
        result = bpy.ops.export_anim.bvh(
            filepath=os.fspath(path), frame_start=int(frame_start), frame_end=int(frame_end),
            rotate_mode=rotate_mode, global_scale=global_scale)
    if "FINISHED" not in result:
        raise ValueError(f"Blender's BVH exporter failed on {path}")
