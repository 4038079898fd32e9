"""Armature Objects and Actions to engine arrays (``Skeleton``, ``SkeletonAnimation``) and back.

Works headless (no UI context) on Blender 4.2 to 5.x:

* Blender 4.2/4.3: an Action holds its F-Curves directly (``Action.fcurves``).
* Blender 4.4+: slotted (layered) Actions. F-Curves live in a channelbag per slot on a keyframe
  strip of a layer; an Object is animated by ``animation_data.action`` *and*
  ``animation_data.action_slot``. ``Action.fcurves`` is a first-slot proxy on 4.4/4.5 and is
  gone on 5.0. This module uses slots whenever the Action has them (capability check, not a
  version check), else the legacy F-Curves.
"""
from __future__ import annotations

import numpy as np

import bpy

from ..engine.rotations import euler_to_quat, quat_make_continuous, quat_normalize
from ..engine.skeleton import Skeleton, SkeletonAnimation

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
# rotation_mode -> (F-Curve property, its values at rest)
_ROTATION_CHANNELS = {
    "QUATERNION": ("rotation_quaternion", (1.0, 0.0, 0.0, 0.0)),
    "AXIS_ANGLE": ("rotation_axis_angle", (0.0, 0.0, 1.0, 0.0)),
    **{order: ("rotation_euler", (0.0, 0.0, 0.0)) for order in EULER_ORDERS},
}
_KEYFRAME = bpy.types.Keyframe.bl_rna.properties
_LINEAR = _KEYFRAME["interpolation"].enum_items["LINEAR"].value
_CONSTANT = _KEYFRAME["interpolation"].enum_items["CONSTANT"].value
_BEZIER = _KEYFRAME["interpolation"].enum_items["BEZIER"].value
_AUTO_CLAMPED = _KEYFRAME["handle_left_type"].enum_items["AUTO_CLAMPED"].value


# --- actions, slots, channelbags -------------------------------------------------------------

def is_slotted(action) -> bool:
    """True for a slotted (layered) Action, Blender 4.4+."""
    return hasattr(action, "slots")


def object_slot(obj, action):
    """The slot of ``action`` that animates ``obj``, or None (legacy action, or no such slot).

    The slot assigned to ``obj`` when ``action`` is its action; otherwise the slot ``obj`` last
    used, else the first slot meant for Objects.
    """
    if not is_slotted(action):
        return None
    anim = obj.animation_data
    if anim is not None and anim.action == action and anim.action_slot is not None:
        return anim.action_slot
    last = getattr(anim, "last_slot_identifier", "") if anim is not None else ""
    for slot in action.slots:
        if last and slot.identifier == last:
            return slot
    for slot in action.slots:
        if slot.target_id_type in ("OBJECT", "UNSPECIFIED"):
            return slot
    return None


def _channelbag(action, slot, *, create: bool = False):
    """The channelbag for ``slot`` (4.4+), created with its layer and strip if ``create``."""
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    if not create:
        return None
    try:
        from bpy_extras.anim_utils import action_ensure_channelbag_for_slot
    except ImportError:
        layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
        strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
        return strip.channelbags.new(slot)
    return action_ensure_channelbag_for_slot(action, slot)


def action_fcurves(action, slot) -> list:
    """F-Curves of ``action`` for ``slot`` (legacy actions: all of them; ``slot=None`` on a
    slotted action: those of every slot)."""
    if not is_slotted(action):
        return list(action.fcurves)
    if slot is None:
        return [fc for layer in action.layers for strip in layer.strips
                for bag in strip.channelbags for fc in bag.fcurves]
    bag = _channelbag(action, slot)
    return list(bag.fcurves) if bag is not None else []


def _new_fcurve(action, slot, data_path: str, index: int, group: str | None):
    """Create an F-Curve in ``action`` (in ``slot``'s channelbag on 4.4+), in group ``group``."""
    if not is_slotted(action):
        return action.fcurves.new(data_path, index=index, action_group=group or "")
    bag = _channelbag(action, slot, create=True)
    if not group:
        return bag.fcurves.new(data_path, index=index)
    if "group_name" in bag.fcurves.bl_rna.functions["new"].parameters:   # 5.0+
        return bag.fcurves.new(data_path, index=index, group_name=group)
    fcurve = bag.fcurves.new(data_path, index=index)                      # 4.4, 4.5
    fcurve.group = bag.groups.get(group) or bag.groups.new(group)
    return fcurve


def _bone_path(name: str, prop: str) -> str:
    return f'pose.bones["{bpy.utils.escape_identifier(name)}"].{prop}'


# --- armature -> Skeleton --------------------------------------------------------------------

def skeleton_from_armature(obj) -> Skeleton:
    """The armature Object's bones at rest as a ``Skeleton`` (armature units, parents first).

    ``rest_matrix (K, 4, 4)`` is ``Bone.matrix_local``, ``tail (K, 3)`` is ``Bone.tail_local``,
    ``object_matrix (4, 4)`` is ``obj.matrix_world``. Bones keep Blender's order, which lists
    parents first; a stable reorder enforces that in any case.
    """
    if obj is None or obj.type != "ARMATURE":
        raise ValueError(f"not an armature object: {getattr(obj, 'name', obj)!r}")
    bones = obj.data.bones
    k = len(bones)
    if k == 0:
        raise ValueError(f"armature {obj.name!r} has no bones")
    matrices = np.empty(k * 16, dtype=np.float32)
    bones.foreach_get("matrix_local", matrices)
    tails = np.empty(k * 3, dtype=np.float32)
    bones.foreach_get("tail_local", tails)
    names = [b.name for b in bones]
    parent_names = [b.parent.name if b.parent else None for b in bones]

    order, placed = [], set()        # parents first, otherwise Blender's order
    while len(order) < k:
        for i, parent in enumerate(parent_names):
            if i not in placed and (parent is None or names.index(parent) in placed):
                order.append(i)
                placed.add(i)
    position = {names[i]: n for n, i in enumerate(order)}
    parents = np.array([-1 if parent_names[i] is None else position[parent_names[i]] for i in order])
    # foreach_get gives Blender's column-major storage: transpose to row-major matrices.
    rest = matrices.reshape(k, 4, 4).transpose(0, 2, 1)[order].astype(float)
    return Skeleton(names=tuple(names[i] for i in order), parents=parents, rest_matrix=rest,
                    tail=tails.reshape(k, 3)[order].astype(float),
                    object_matrix=np.array(obj.matrix_world, dtype=float))


# --- action -> SkeletonAnimation -------------------------------------------------------------

def _keys(fcurve, bone: str, channel: str) -> np.ndarray:
    """``(N, 2)`` keyframe (frame, value) pairs of ``fcurve``; rejects NaN/inf."""
    n = len(fcurve.keyframe_points)
    co = np.empty(2 * n, dtype=np.float32)
    fcurve.keyframe_points.foreach_get("co", co)
    co = co.reshape(n, 2).astype(float)
    bad = ~np.isfinite(co).all(axis=1)
    if bad.any():
        raise ValueError(f"bone {bone!r}: {channel}[{fcurve.array_index}] has a non-finite key "
                         f"(NaN or inf) at key {int(np.flatnonzero(bad)[0])}")
    return co


def _sample(fcurve, co: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """``(F,)`` values of ``fcurve`` at ``frames``: numpy when exact, else ``fcurve.evaluate``.

    numpy is exact (to float rounding) when the curve has no active modifiers, constant
    extrapolation (or no frames outside the keys), and either every segment is LINEAR or
    CONSTANT, or every sampled frame falls on a key. Any other curve (Bezier / easing between
    samples, linear extrapolation, modifiers) is evaluated by Blender frame by frame.
    """
    x, y = co[:, 0], co[:, 1]
    inside = frames.min() >= x[0] and frames.max() <= x[-1]
    plain = (not any(m.active and not m.mute for m in fcurve.modifiers)
             and (fcurve.extrapolation == "CONSTANT" or inside) and np.all(np.diff(x) > 0))
    if plain:
        interpolation = np.empty(len(x), dtype=np.int32)
        fcurve.keyframe_points.foreach_get("interpolation", interpolation)
        segments = interpolation[:-1]
        if np.all(segments == _LINEAR) or np.all(np.isin(frames, x)):
            return np.interp(frames, x, y)
        if np.all(segments == _CONSTANT):
            return y[np.clip(np.searchsorted(x, frames, side="right") - 1, 0, len(x) - 1)]
    return np.array([fcurve.evaluate(f) for f in frames], dtype=float)


def _frames(start: float, end: float, step: float) -> np.ndarray:
    if not (np.isfinite(start) and np.isfinite(end) and np.isfinite(step)) or step <= 0 or end < start:
        raise ValueError(f"bad frame range: start {start}, end {end}, step {step}")
    count = int(np.floor((end - start) / step + 1e-6)) + 1
    return start + step * np.arange(count)


def animation_from_action(obj, action, *, frame_start=None, frame_end=None,
                          frame_step: float = 1.0) -> SkeletonAnimation:
    """Sample ``action``'s pose channels for every bone of ``obj`` (order of
    ``skeleton_from_armature``).

    Samples scene frames ``frame_start, frame_start + frame_step, ...`` up to ``frame_end``
    (default: the action's manual frame range if set, else the range of its bone keys).
    Returns ``location (F, K, 3)`` (armature units) and ``rotation (F, K, 4)`` (unit w-x-y-z)
    with ``frame_rate = scene fps / fps_base / frame_step``.

    Each bone's rotation is read from the channel its ``rotation_mode`` uses, as Blender does
    (``rotation_quaternion``, ``rotation_euler`` in its order, or ``rotation_axis_angle``) and
    converted to quaternions. Missing or muted channels are at rest (zero / identity). Reads
    keys in bulk and interpolates with numpy when exact (see ``_sample``: all-LINEAR keys, as
    Blender's BVH importer writes, or every sampled frame keyed); other curves fall back to
    ``FCurve.evaluate``. On a slotted action (4.4+) the channels come from the slot assigned
    to ``obj``. NLA, drivers and constraints are not applied. The action is not modified.
    Raises ``ValueError`` on non-finite keys (naming bone and channel) or an empty range.
    """
    skeleton = skeleton_from_armature(obj)
    if action is None:
        raise ValueError(f"armature {obj.name!r} has no action to read")
    slot = object_slot(obj, action)
    if is_slotted(action) and slot is None:
        raise ValueError(f"action {action.name!r} has no slot for object {obj.name!r}")
    curves = {(fc.data_path, fc.array_index): fc for fc in action_fcurves(action, slot)
              if not fc.mute and len(fc.keyframe_points)}

    channels = []        # (bone index, property, rest values)
    for b, name in enumerate(skeleton.names):
        mode = obj.pose.bones[name].rotation_mode
        channels.append((b, "location", (0.0, 0.0, 0.0)))
        channels.append((b, *_ROTATION_CHANNELS[mode]))
    keys = {}
    for b, prop, rest in channels:
        for i in range(len(rest)):
            fc = curves.get((_bone_path(skeleton.names[b], prop), i))
            if fc is not None:
                keys[(b, prop, i)] = (fc, _keys(fc, skeleton.names[b], prop))

    if frame_start is None or frame_end is None:
        if action.use_frame_range:
            default = (action.frame_start, action.frame_end)
        elif keys:
            default = (min(co[0, 0] for _, co in keys.values()), max(co[-1, 0] for _, co in keys.values()))
        else:
            raise ValueError(f"action {action.name!r} has no keys for the bones of {obj.name!r}")
        frame_start = default[0] if frame_start is None else frame_start
        frame_end = default[1] if frame_end is None else frame_end
    frames = _frames(float(frame_start), float(frame_end), float(frame_step))

    f, k = len(frames), len(skeleton.names)
    location = np.zeros((f, k, 3))
    rotation = np.zeros((f, k, 4))
    rotation[..., 0] = 1.0
    for b, prop, rest in channels:
        values = np.tile(np.asarray(rest, dtype=float), (f, 1))
        for i in range(len(rest)):
            if (b, prop, i) in keys:
                values[:, i] = _sample(*keys[(b, prop, i)], frames)
        mode = obj.pose.bones[skeleton.names[b]].rotation_mode
        if prop == "location":
            location[:, b] = values
        elif mode == "QUATERNION":
            rotation[:, b] = quat_normalize(values)
        elif mode == "AXIS_ANGLE":
            rotation[:, b] = _axis_angle_to_quat(values)
        else:
            rotation[:, b] = euler_to_quat(values, mode)

    render = bpy.context.scene.render
    return SkeletonAnimation(frame_rate=render.fps / render.fps_base / float(frame_step),
                             start_frame=float(frames[0]), frame_step=float(frame_step),
                             location=location, rotation=rotation)


def _axis_angle_to_quat(values: np.ndarray) -> np.ndarray:
    """``(F, 4)`` quaternions from Blender axis-angle ``(F, 4)`` = (angle, x, y, z); the axis is
    normalised, a zero axis is the identity (as Blender does)."""
    angle, axis = values[:, 0], values[:, 1:]
    norm = np.linalg.norm(axis, axis=1)
    ok = norm > 1e-12
    unit = np.where(ok[:, None], axis / np.where(ok, norm, 1.0)[:, None], 0.0)
    half = np.where(ok, 0.5 * angle, 0.0)
    return np.concatenate((np.cos(half)[:, None], np.sin(half)[:, None] * unit), axis=1)


# --- arrays -> new action --------------------------------------------------------------------

def _write_keys(fcurve, frames: np.ndarray, values: np.ndarray, *, smooth: bool = False) -> None:
    """Key ``values (F,)`` at ``frames (F,)`` in bulk (see :func:`set_interpolation`)."""
    points = fcurve.keyframe_points
    points.add(len(frames))
    points.foreach_set("co", np.column_stack((frames, values)).astype(np.float32).ravel())
    set_interpolation(fcurve, smooth=smooth)


def set_interpolation(fcurve, *, smooth: bool) -> None:
    """Make every key of ``fcurve`` LINEAR, or (``smooth``) Bezier with automatic clamped handles, so
    that the velocity is continuous through each key and no segment overshoots its keys; in bulk.
    ``fcurve.update()`` then sorts the keys and computes the automatic handles."""
    points = fcurve.keyframe_points
    n = len(points)
    points.foreach_set("interpolation", np.full(n, _BEZIER if smooth else _LINEAR, dtype=np.int32))
    if smooth:
        for side in ("handle_left_type", "handle_right_type"):
            points.foreach_set(side, np.full(n, _AUTO_CLAMPED, dtype=np.int32))
    fcurve.update()


def _frame_numbers(count: int, frame_start: float, frame_step: float) -> np.ndarray:
    if not (np.isfinite(frame_start) and np.isfinite(frame_step)) or frame_step <= 0:
        raise ValueError(f"bad frame start {frame_start} or step {frame_step}")
    return float(frame_start) + float(frame_step) * np.arange(count)


def _assign(obj, action, slot) -> None:
    """Assign ``action`` (and ``slot`` on 4.4+) to ``obj``; the previous action gets a fake user."""
    anim = obj.animation_data or obj.animation_data_create()
    if anim.action is not None and anim.action != action:
        anim.action.use_fake_user = True
    anim.action = action
    if slot is not None:
        anim.action_slot = slot


def write_action(obj, name: str, skeleton_names, location, rotation, *, frame_start: float,
                 frame_step: float = 1.0, bone_names=None, smooth: bool = False) -> bpy.types.Action:
    """Key a NEW action with pose-basis channels and assign it to ``obj``; returns the action.

    ``location (F, K, 3)`` (armature units) and ``rotation (F, K, 4)`` (w-x-y-z, normalised
    here) follow ``skeleton_names (K,)``; keys go at frames ``frame_start + frame_step * i``
    for the bones in ``bone_names`` (default: all), written in bulk, LINEAR (``smooth``: Bezier with
    automatic clamped handles, :func:`set_interpolation`), one F-Curve group per bone. Consecutive
    quaternions are kept on one hemisphere, so neither interpolation turns the long way round. On 4.4+ the action gets an Object slot named after ``obj`` (layer, keyframe strip
    and channelbag) assigned with it. Existing actions are never modified, except that the
    previously assigned one gets ``use_fake_user = True`` so it is kept. Side effect: the
    written pose bones' ``rotation_mode`` is set to ``'QUATERNION'`` (a pose-bone setting on
    the armature object, not part of any action).
    """
    names = list(skeleton_names)
    location = np.asarray(location, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    f, k = len(location), len(names)
    if location.shape != (f, k, 3) or rotation.shape != (f, k, 4) or f == 0:
        raise ValueError(f"expected location (F, {k}, 3) and rotation (F, {k}, 4) with F > 0, "
                         f"got {location.shape} and {rotation.shape}")
    write = names if bone_names is None else list(bone_names)
    missing = [n for n in write if n not in names or n not in obj.pose.bones]
    if missing:
        raise ValueError(f"bones not in the skeleton or armature {obj.name!r}: {missing}")
    for n in write:
        b = names.index(n)
        if not (np.isfinite(location[:, b]).all() and np.isfinite(rotation[:, b]).all()):
            raise ValueError(f"bone {n!r}: non-finite (NaN or inf) location or rotation values")
    frames = _frame_numbers(f, frame_start, frame_step)

    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type="OBJECT", name=obj.name) if is_slotted(action) else None
    for n in write:
        b = names.index(n)
        quats = quat_make_continuous(quat_normalize(rotation[:, b]), axis=0)
        for prop, values in (("location", location[:, b]), ("rotation_quaternion", quats)):
            path = _bone_path(n, prop)
            for i in range(values.shape[1]):
                _write_keys(_new_fcurve(action, slot, path, i, n), frames, values[:, i], smooth=smooth)
        obj.pose.bones[n].rotation_mode = "QUATERNION"
    _assign(obj, action, slot)
    return action


def write_custom_property_curve(obj, action, prop_name: str, values, frame_start: float,
                                frame_step: float = 1.0) -> bpy.types.FCurve:
    """Set ``obj[prop_name]`` and key its F-Curve ``'["prop_name"]'`` in ``action`` (in the slot
    animating ``obj`` on 4.4+) with ``values (F,)`` at ``frame_start + frame_step * i``, LINEAR.

    Meant for a per-frame cost to plot in the Graph Editor; ``action`` is normally the one
    ``write_action`` made. An existing F-Curve for the property in that action is replaced.
    """
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0 or not np.isfinite(values).all():
        raise ValueError(f"custom property {prop_name!r}: values must be non-empty and finite")
    frames = _frame_numbers(len(values), frame_start, frame_step)
    slot = object_slot(obj, action)
    if is_slotted(action) and slot is None:
        slot = action.slots.new(id_type="OBJECT", name=obj.name)
    path = f'["{bpy.utils.escape_identifier(prop_name)}"]'
    for fc in action_fcurves(action, slot):
        if fc.data_path == path:
            (action.fcurves if slot is None else _channelbag(action, slot).fcurves).remove(fc)
    obj[prop_name] = float(values[0])
    fcurve = _new_fcurve(action, slot, path, 0, None)
    _write_keys(fcurve, frames, values)
    return fcurve
