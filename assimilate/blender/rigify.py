"""Rigify's generated rig as a character rig: its body read from the ORG- bones, its keys baked onto
the FK controls an animator keys.

A generated rig (``bpy.ops.pose.rigify_generate``) drives its deforming DEF- bones through ORG-,
MCH- and tweak bones by constraints, and its controls hang from MCH- bones that blend other
controls (the lower spine follows ``hips`` half-way, the upper spine copies ``chest``), so pose
channels computed through the armature's hierarchy would not play as computed. So:

- **the body** is read from the ORG- bones, which keep the metarig's shape, given the metarig's
  hierarchy (:data:`METARIG_PARENT`), and mapped by the metarig's names (:data:`METARIG_CLASS`);
- **the keys** go on the FK controls (:data:`CONTROL_OF`), each placed where its ORG bone's motion
  takes it (rigidly attached as at rest), by Blender's own evaluation: a helper armature plays
  the controls' world transforms, the controls copy them, and ``nla.bake`` keys what they do
  (visual keying), once per state; then the helper and the constraints go;
- **the limbs' IK/FK switches** (``IK_FK`` on ``thigh_parent`` and ``upper_arm_parent``: 1 = FK) are
  keyed to FK in the result, so the FK keys are what plays; the rig's own values are untouched.
"""
from __future__ import annotations

import contextlib
import io

import numpy as np

import bpy

from ..engine.mapping import BoneMap
from ..engine.rotations import matrix_to_quat
from ..engine.skeleton import Skeleton
from .armature_data import action_fcurves, object_slot, set_interpolation, write_action

SIDES = ("L", "R")
METARIG_PARENT = {"spine": None, "spine.001": "spine", "spine.002": "spine.001", "spine.003": "spine.002",
                  "spine.004": "spine.003", "spine.005": "spine.004", "spine.006": "spine.005",
                  **{k: v for s in SIDES for k, v in (
                      (f"shoulder.{s}", "spine.003"), (f"upper_arm.{s}", f"shoulder.{s}"),
                      (f"forearm.{s}", f"upper_arm.{s}"), (f"hand.{s}", f"forearm.{s}"), (f"thigh.{s}", "spine"),
                      (f"shin.{s}", f"thigh.{s}"), (f"foot.{s}", f"shin.{s}"), (f"toe.{s}", f"foot.{s}"))}}
METARIG_CLASS = {"spine": "pelvis", "spine.001": "lumbar", "spine.002": "thoracic", "spine.003": "thoracic",
                 "spine.004": "neck", "spine.005": "neck", "spine.006": "head",
                 **{k: v for s in SIDES for k, v in (
                     (f"shoulder.{s}", f"clavicle_{s.lower()}"), (f"upper_arm.{s}", f"upperarm_{s.lower()}"),
                     (f"forearm.{s}", f"forearm_{s.lower()}"), (f"hand.{s}", f"hand_{s.lower()}"),
                     (f"thigh.{s}", f"thigh_{s.lower()}"), (f"shin.{s}", f"calf_{s.lower()}"),
                     (f"foot.{s}", f"foot_{s.lower()}"), (f"toe.{s}", f"toe_{s.lower()}"))}}
CONTROL_OF = {"torso": "spine.001", "hips": "spine", "chest": "spine.002", "spine_fk": "spine",
              "spine_fk.001": "spine.001", "spine_fk.002": "spine.002", "spine_fk.003": "spine.003",
              "neck": "spine.004", "head": "spine.006",
              **{k: v for s in SIDES for k, v in (
                  (f"shoulder.{s}", f"shoulder.{s}"), (f"upper_arm_fk.{s}", f"upper_arm.{s}"),
                  (f"forearm_fk.{s}", f"forearm.{s}"), (f"hand_fk.{s}", f"hand.{s}"),
                  (f"thigh_fk.{s}", f"thigh.{s}"), (f"shin_fk.{s}", f"shin.{s}"), (f"foot_fk.{s}", f"foot.{s}"),
                  (f"toe_fk.{s}", f"toe.{s}"))}}
SWITCHES = tuple((f"{limb}_parent.{s}", "IK_FK") for limb in ("thigh", "upper_arm") for s in SIDES)
FK = 1.0
BAKE_CONSTRAINT = "Assimilate bake"


def is_generated_rig(obj) -> bool:
    """True for an armature Rigify generated from a human metarig (its ORG- bones and FK controls)."""
    if obj is None or obj.type != "ARMATURE":
        return False
    bones = obj.data.bones
    return all(f"ORG-{name}" in bones for name in METARIG_PARENT) and all(name in bones for name in CONTROL_OF)


def body_skeleton(obj) -> tuple:
    """``(Skeleton, BoneMap)`` of the ORG- bones in the metarig's hierarchy (armature space, as
    :func:`armature_data.skeleton_from_armature` gives a plain rig's)."""
    names = list(METARIG_PARENT)
    bones = obj.data.bones
    rest = np.array([np.array(bones[f"ORG-{n}"].matrix_local) for n in names])
    tail = np.array([np.array(bones[f"ORG-{n}"].tail_local) for n in names])
    parents = np.array([-1 if METARIG_PARENT[n] is None else names.index(METARIG_PARENT[n]) for n in names])
    skeleton = Skeleton(tuple(f"ORG-{n}" for n in names), parents, rest, tail, np.array(obj.matrix_world))
    classes = {f"ORG-{n}": METARIG_CLASS[n] for n in names}
    return skeleton, BoneMap("rigify_generated", classes, {c: "table:rigify_generated" for c in classes.values()})


def control_worlds(obj, skeleton: Skeleton, world: np.ndarray) -> dict:
    """``{control: (T, 4, 4)}`` armature-space matrices of the FK controls, each attached to its ORG
    bone as at rest, from the ORG bones' world matrices ``world (T, K, 4, 4)`` (order of ``skeleton``)."""
    to_armature = np.linalg.inv(np.array(obj.matrix_world))
    bones = obj.data.bones
    out = {}
    for control, org in CONTROL_OF.items():
        k = skeleton.names.index(f"ORG-{org}")
        out[control] = to_armature @ world[:, k] @ np.linalg.inv(skeleton.rest_matrix[k]) @ np.array(
            bones[control].matrix_local)
    return out


def bake(obj, worlds: dict, name: str, *, frame_start: float, frame_step: float,
         every_frame: bool = False) -> bpy.types.Action:
    """A new Action ``name`` on ``obj`` keying each control of ``worlds`` (``{control: (T, 4, 4)}``,
    armature space) where the matrices put it at frames ``frame_start + frame_step * t``, through
    Blender's evaluation of the rig (module docstring), with the IK/FK switches keyed to FK. The keys
    go at those frames, Bezier with automatic clamped handles (every frame when ``frame_step`` is not
    a whole number of frames), or with ``every_frame`` at every frame, LINEAR, as
    :func:`stage_actions.write_motion` keys a plain rig. Nothing else of the rig changes: the helper
    armature and the constraints are removed again."""
    controls = list(worlds)
    count = len(next(iter(worlds.values())))
    helper = _helper(obj, controls)
    try:
        rest = np.array([np.array(helper.data.bones[c].matrix_local) for c in controls])
        basis = np.linalg.inv(rest)[None] @ np.stack([worlds[c] for c in controls], axis=1)  # (T, C, 4, 4)
        rotation = basis[..., :3, :3] / np.linalg.norm(basis[..., :3, :3], axis=-2, keepdims=True)
        write_action(helper, f"{name} (helper)", controls, basis[..., :3, 3], matrix_to_quat(rotation),
                     frame_start=frame_start, frame_step=frame_step, smooth=not every_frame)
        for control in controls:
            constraint = obj.pose.bones[control].constraints.new("COPY_TRANSFORMS")
            constraint.name, constraint.target, constraint.subtarget = BAKE_CONSTRAINT, helper, control
        action = _visual_bake(obj, controls, frame_start, frame_start + frame_step * (count - 1),
                              1.0 if every_frame else frame_step)
    finally:
        for control in controls:
            bone = obj.pose.bones[control]
            if BAKE_CONSTRAINT in bone.constraints:
                bone.constraints.remove(bone.constraints[BAKE_CONSTRAINT])
        _remove_helper(helper)
    action.name = name
    for fcurve in action_fcurves(action, object_slot(obj, action)):  # whatever the user's keying preferences
        set_interpolation(fcurve, smooth=not every_frame)
    for bone, prop in SWITCHES:
        _key_switch(obj, bone, prop, frame_start)
    return action


def _key_switch(obj, bone: str, prop: str, frame: float) -> None:
    """Key the custom property ``prop`` of pose bone ``bone`` to :data:`FK` at ``frame`` in ``obj``'s
    action, leaving the rig's own value as it was."""
    pose_bone = obj.pose.bones[bone]
    old = pose_bone[prop]
    pose_bone[prop] = FK
    try:
        pose_bone.keyframe_insert(f'["{prop}"]', frame=frame)
    finally:
        pose_bone[prop] = old


def _helper(obj, controls) -> bpy.types.Object:
    """A helper armature at ``obj``'s place with one unparented bone per control at its rest frame."""
    data = bpy.data.armatures.new("Assimilate bake helper")
    helper = bpy.data.objects.new(data.name, data)
    bpy.context.scene.collection.objects.link(helper)
    helper.matrix_world = obj.matrix_world
    view_layer = bpy.context.view_layer
    active = view_layer.objects.active
    view_layer.objects.active = helper
    with bpy.context.temp_override(active_object=helper, object=helper):
        bpy.ops.object.mode_set(mode="EDIT")
        for control in controls:
            bone = data.edit_bones.new(control)
            source = obj.data.bones[control]
            bone.head, bone.tail = source.head_local, source.tail_local
            bone.matrix = source.matrix_local
        bpy.ops.object.mode_set(mode="OBJECT")
    view_layer.objects.active = active
    return helper


def _remove_helper(helper) -> None:
    action = helper.animation_data.action if helper.animation_data else None
    data = helper.data
    bpy.data.objects.remove(helper)
    bpy.data.armatures.remove(data)
    if action is not None:
        bpy.data.actions.remove(action)


def _visual_bake(obj, controls, first: float, last: float, step: float) -> bpy.types.Action:
    """``nla.bake`` of ``controls``' visual transforms into a new Action (returned, assigned to ``obj``)."""
    view_layer = bpy.context.view_layer
    before = {o.name: o.select_get() for o in view_layer.objects}
    active = view_layer.objects.active
    for other in view_layer.objects:
        other.select_set(other == obj)
    view_layer.objects.active = obj
    previous = obj.animation_data.action if obj.animation_data else None
    try:
        with bpy.context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
            bpy.ops.object.mode_set(mode="POSE")
            for bone in obj.pose.bones:
                _select(bone, bone.name in controls)
            # A whole step when rounding it moves no key by half a frame, else every frame (the helper
            # interpolates between the states).
            whole = step >= 1 and abs(step - round(step)) * (last - first) / step < 0.5
            with contextlib.redirect_stdout(io.StringIO()):
                bpy.ops.nla.bake(frame_start=int(np.floor(first)), frame_end=int(np.ceil(last)),
                                 step=int(round(step)) if whole else 1,
                                 only_selected=True, visual_keying=True, clear_constraints=False,
                                 use_current_action=False, bake_types={"POSE"})
            bpy.ops.object.mode_set(mode="OBJECT")
    finally:
        for name, selected in before.items():
            if name in view_layer.objects:
                view_layer.objects[name].select_set(selected)
        view_layer.objects.active = active
    action = obj.animation_data.action
    if previous is not None and previous != action:
        previous.use_fake_user = True
    return action


def _select(pose_bone, state: bool) -> None:
    """Select a pose bone (``PoseBone.select`` on 5.0+, ``Bone.select`` before)."""
    if hasattr(pose_bone, "select"):
        pose_bone.select = state
    else:
        pose_bone.bone.select = state
