"""BVH import and export through Blender's own add-on (``io_anim_bvh``), headless-safe."""
from __future__ import annotations

import io
import os
import tempfile

import bpy
from bpy_extras.io_utils import axis_conversion

from ..engine.bvh_text import BvhFile, read_bvh
from ..engine.options import STATE_RATE

BVH_ADDON = "io_anim_bvh"
# Blender's axes (Z up, -Y forward) into a BVH file's (Y up, Z forward): the inverse of the matrix
# Blender's importer turns a file into Blender's axes with (``axis_conversion(from_forward='-Z',
# from_up='Y')``, its defaults).
TO_FILE = axis_conversion(from_forward="Y", from_up="Z", to_forward="-Z", to_up="Y").to_4x4()


def holds_animation(scene) -> bool:
    """True when an armature of ``scene`` plays an Action or NLA strips (a capture or a result), whose
    timing a new frame rate would change."""
    return any(obj.type == "ARMATURE" and obj.animation_data is not None
               and (obj.animation_data.action is not None or len(obj.animation_data.nla_tracks))
               for obj in scene.objects)


def new_empty_scene() -> None:
    """A new empty file from the factory startup (no objects, no actions), for headless use. The
    preferences stay as they are: loading the factory ones would disable the installed extension
    that runs this."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def _ensure_bvh_addon() -> None:
    """Enable ``io_anim_bvh`` if its operators are missing (it is a core add-on on 4.2+)."""
    if hasattr(bpy.types, "IMPORT_ANIM_OT_bvh"):
        return
    import addon_utils

    addon_utils.enable(BVH_ADDON, default_set=True)
    if not hasattr(bpy.types, "IMPORT_ANIM_OT_bvh"):
        raise RuntimeError(f"the Blender add-on {BVH_ADDON!r} could not be enabled")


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
               update_scene_fps: bool = False, fit_scene_rate: bool = False, frames: tuple | None = None,
               rate: float | None = STATE_RATE) -> bpy.types.Object:
    """Import a BVH file with Blender's importer and return the new armature Object.

    The scene's frame rate and range are left alone unless ``update_scene_fps``. Keys start at scene
    frame 1, one key per BVH frame; with ``frames=(first, last)`` only those frames are read, keyed
    at their own frame numbers. Note that ``animation_from_action`` takes its frame rate from the
    scene, so a 120 Hz clip read in a 24 fps scene would play 5 times slower: ``fit_scene_rate``
    (without ``update_scene_fps``) spaces the keys for the scene's rate instead (the importer's
    ``use_fps_scale``), so the clip plays at its own speed whatever the scene's rate. ``rotate_mode`` is the importer's:
    ``"QUATERNION"``, ``"NATIVE"`` (the file's Euler order) or an Euler order like ``"XYZ"``.

    The file is checked first (:func:`engine.bvh_text.read_bvh`: a clip of more states at
    ``rate`` than the engine reads is refused before Blender reads it). Raises ``ValueError``
    (and leaves no new data-blocks behind) on a missing file, a file that is not BVH or not one
    Blender's importer reads as written, an importer failure, or a clip without frames.
    """
    checked = read_bvh(path, frames=frames, rate=rate)
    _ensure_bvh_addon()
    text = checked.import_text()
    if text is None:
        return _import_checked(checked.path, checked, rotate_mode, global_scale, update_scene_fps, fit_scene_rate)
    with tempfile.TemporaryDirectory(prefix="assimilate-bvh-") as folder:
        copy = os.path.join(folder, os.path.basename(checked.path))  # the armature is named after the file
        with open(copy, "w", encoding=io.text_encoding(None)) as file:  # as the importer reads it
            file.write(text)
        return _import_checked(copy, checked, rotate_mode, global_scale, update_scene_fps, fit_scene_rate)


def _import_checked(path: str, checked: BvhFile, rotate_mode: str, global_scale: float,
                    update_scene_fps: bool, fit_scene_rate: bool) -> bpy.types.Object:
    """Blender's importer on ``path`` (the text of ``checked``); see :func:`import_bvh`."""
    before = {name: _pointers(getattr(bpy.data, name)) for name in ("objects", "armatures", "actions")}
    try:
        result = bpy.ops.import_anim.bvh(
            filepath=path, rotate_mode=rotate_mode, global_scale=global_scale, frame_start=checked.frames[0],
            use_fps_scale=fit_scene_rate, update_scene_fps=update_scene_fps, update_scene_duration=False)
    except RuntimeError as error:
        _remove_new(before)
        last = [line for line in str(error).splitlines() if line.strip()]
        detail = next((line.strip() for line in reversed(last) if "Error" in line and "Location" not in line),
                      last[-1].strip() if last else "unknown error")
        raise ValueError(f"Blender's BVH importer failed on {checked.path}: {detail}") from None
    new = [o for o in bpy.data.objects if o.as_pointer() not in before["objects"] and o.type == "ARMATURE"]
    if "FINISHED" not in result or len(new) != 1:
        _remove_new(before)
        raise ValueError(f"Blender's BVH importer did not create one armature from {checked.path}")
    obj = new[0]
    if not _has_keys(obj):
        _remove_new(before)
        raise ValueError(f"BVH file has no frames: {checked.path}")
    return obj


def export_bvh(obj, path, frame_start: int, frame_end: int, *, rotate_mode: str = "NATIVE",
               global_scale: float = 1.0) -> None:
    """Write the armature ``obj``'s evaluated animation over ``frame_start..frame_end`` to a BVH file
    in the BVH convention, Y up (as Blender's importer reads it back: where it was).

    Blender's exporter (``bpy.ops.export_anim.bvh``) writes armature space as it is, Z up; so it is
    run on a copy of ``obj`` whose armature is turned from Blender's axes into the file's
    (:data:`TO_FILE`, the inverse of the importer's conversion) and playing the same action. The
    copy is made the selected, active object (the exporter reads ``context.object``), also without
    a UI, through a context override, and removed again.
    """
    if obj is None or obj.type != "ARMATURE":
        raise ValueError("export_bvh needs an armature object")
    _ensure_bvh_addon()
    copy = obj.copy()
    copy.data = obj.data.copy()
    bpy.context.scene.collection.objects.link(copy)
    try:
        copy.matrix_world = TO_FILE @ obj.matrix_world
        view_layer = bpy.context.view_layer
        for other in view_layer.objects:
            other.select_set(other == copy)
        view_layer.objects.active = copy
        with bpy.context.temp_override(object=copy, active_object=copy, selected_objects=[copy],
                                       selected_editable_objects=[copy]):
            bpy.ops.object.transform_apply(location=False, rotation=True, scale=False)
            result = bpy.ops.export_anim.bvh(
                filepath=os.fspath(path), frame_start=int(frame_start), frame_end=int(frame_end),
                rotate_mode=rotate_mode, global_scale=global_scale)
    finally:
        data = copy.data
        bpy.data.objects.remove(copy)
        bpy.data.armatures.remove(data)
        view_layer = bpy.context.view_layer
        obj.select_set(True)
        view_layer.objects.active = obj
    if "FINISHED" not in result:
        raise ValueError(f"Blender's BVH exporter failed on {path}")
