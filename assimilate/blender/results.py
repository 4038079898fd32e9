"""The results in the file: which Actions are ours, a re-run replacing the earlier run's, a
character's result pushed to the NLA, and the characters compared side by side.

Every result Action carries :data:`RESULT_TAG` (its name as written), every comparison object
:data:`COMPARE_TAG` (the rig it duplicates), so that what this module removes is only what the
extension made: never an Action of the user's, the source, nor an Action something else uses.
"""
from __future__ import annotations

import bpy
from mathutils import Vector

from .armature_data import is_slotted

RESULT_TAG = "assimilate_result"    # on an Action: the name the extension wrote it with
COMPARE_TAG = "assimilate_compare"  # on a comparison object: the name of the rig it duplicates
NLA_PREFIX = "Assimilate: "         # an NLA track of a character's result: the prefix, then the character
SPACING = 0.5  # of the rig's height between characters side by side: a body's width with its arms swinging


def replace_earlier(written, keep=()) -> None:
    """Each Action of ``written`` (just written, tagged) takes the place of the earlier results of its
    name: those are removed when nothing but their fake user holds them (an NLA strip, a comparison,
    another object or a property using one keeps it), and the new Action takes the name without a
    ``.001``. Actions in ``keep`` (the source) are never removed."""
    fresh = {action.as_pointer() for action in written}
    kept = {action.as_pointer() for action in keep}
    for action in {a.as_pointer(): a for a in written}.values():
        label = action[RESULT_TAG]
        for earlier in [a for a in bpy.data.actions if a.get(RESULT_TAG) == label and a.library is None
                        and a.as_pointer() not in fresh | kept and a.users == int(a.use_fake_user)]:
            bpy.data.actions.remove(earlier)
        action.name = label  # the name is free unless an Action in use still holds it


def push_to_nla(obj, action, character: str):
    """Put ``action`` (a character's result) on the NLA track ``Assimilate: CHARACTER`` of ``obj``,
    replacing the strip that track held; the action stops being the active one, so the NLA plays
    it. Returns the track."""
    anim = obj.animation_data or obj.animation_data_create()
    name = NLA_PREFIX + character
    for track in [t for t in anim.nla_tracks if t.name == name]:
        anim.nla_tracks.remove(track)
    track = anim.nla_tracks.new()
    track.name = name
    strip = track.strips.new(action.name, int(action.frame_range[0]), action)
    if is_slotted(action) and strip.action_slot is None and len(action.slots):
        strip.action_slot = action.slots[0]
    if anim.action == action:
        anim.action = None
    return track


def rest_height(obj) -> float:
    """The armature's height at rest in world units (its bones' lowest to highest point)."""
    world = obj.matrix_world
    heights = [(world @ point).z for bone in obj.data.bones for point in (bone.head_local, bone.tail_local)]
    return max(heights) - min(heights) if heights else 1.0


def compare_characters(obj, characters) -> dict:
    """A duplicate of the rig ``obj`` per name in ``characters``, sharing its armature data, shown
    with its name, side by side along the rig's own sideways axis (:data:`SPACING` of its height
    apart, the first beside the rig), with no animation of its own yet (the caller assigns each
    its character's Action). An earlier comparison of ``obj`` is removed first. Returns
    ``{character: duplicate}``."""
    remove_comparison(obj)
    sideways = Vector(obj.matrix_world.col[0][:3])
    sideways.z = 0.0
    sideways = sideways.normalized() if sideways.length > 1e-9 else Vector((1.0, 0.0, 0.0))
    step = SPACING * rest_height(obj)
    duplicates = {}
    for n, character in enumerate(characters, start=1):
        duplicate = obj.copy()  # an object copy shares the armature data: a linked duplicate
        duplicate.property_unset("assimilate")  # a comparison is not a source of runs
        duplicate.name = f"{obj.name} | {character}"
        duplicate[COMPARE_TAG] = obj.name
        duplicate.show_name = True
        anim = duplicate.animation_data or duplicate.animation_data_create()
        anim.action = None  # the rig's action and NLA tracks are the rig's (its drivers stay: a Rigify rig's)
        for track in list(anim.nla_tracks):
            anim.nla_tracks.remove(track)
        for collection in obj.users_collection:
            collection.objects.link(duplicate)
        duplicate.matrix_world.translation = obj.matrix_world.translation + n * step * sideways
        duplicates[character] = duplicate
    return duplicates


def comparison_of(obj) -> list:
    """The comparison objects made of the rig ``obj``."""
    return [o for o in bpy.data.objects if o.get(COMPARE_TAG) == obj.name]


def remove_comparison(obj) -> int:
    """Remove the comparison objects of the rig ``obj`` (only those: tagged by
    :func:`compare_characters`); returns how many."""
    duplicates = comparison_of(obj)
    for duplicate in duplicates:
        bpy.data.objects.remove(duplicate)
    return len(duplicates)
