"""Character rigs made in the tests: one humanoid (metres, Blender's world: Z up, facing -Y, left +X)
named as Mixamo, the Unreal mannequin or this project's parts, with legs or arms of other
proportions, an A-pose and rolled bones, built with :func:`assimilate.blender.rigs.new_armature`."""
from __future__ import annotations

import numpy as np

ANKLE_Z, HIP_Z, SHOULDER_Z = 0.08, 0.88, 1.40

NAMES = {  # our role -> the scheme's bone name ({s}: side)
    "mixamo": {"hips": "mixamorig:Hips", "spine": "mixamorig:Spine", "chest": "mixamorig:Spine1",
               "upper_chest": "mixamorig:Spine2", "neck": "mixamorig:Neck", "head": "mixamorig:Head",
               "clavicle": "mixamorig:{S}Shoulder", "upperarm": "mixamorig:{S}Arm", "forearm": "mixamorig:{S}ForeArm",
               "hand": "mixamorig:{S}Hand", "thigh": "mixamorig:{S}UpLeg", "calf": "mixamorig:{S}Leg",
               "foot": "mixamorig:{S}Foot", "toe": "mixamorig:{S}ToeBase", "finger": "mixamorig:{S}HandIndex1"},
    "unreal": {"root": "root", "hips": "pelvis", "spine": "spine_01", "chest": "spine_02", "upper_chest": "spine_03",
               "neck": "neck_01", "head": "head", "clavicle": "clavicle_{s}", "upperarm": "upperarm_{s}",
               "forearm": "lowerarm_{s}", "hand": "hand_{s}", "thigh": "thigh_{s}", "calf": "calf_{s}",
               "foot": "foot_{s}", "toe": "ball_{s}", "finger": "index_01_{s}"},
}


def humanoid(scheme: str = "mixamo", leg_scale: float = 1.0, arm_down_deg: float = 0.0,
             height_scale: float = 1.0) -> list:
    """``[(name, parent, head, tail)]``: a 1.74 m humanoid in a T-pose (or arms ``arm_down_deg``
    down), thighs and calves ``leg_scale`` as long (the body above lowered to keep the feet down),
    the whole figure ``height_scale`` as tall."""
    names = NAMES[scheme]
    drop = (1.0 - leg_scale) * (HIP_Z - ANKLE_Z)
    hip, chest, top = HIP_Z + 0.07 - drop, SHOULDER_Z - drop, 1.74 - drop
    bones = []

    def add(role, parent_role, head, tail, side=None):
        def name(r):
            return names[r].format(s=side[0].lower(), S=side) if side else names[r]
        parent = None if parent_role is None else (name(parent_role) if parent_role in _SIDED else names[parent_role])
        bones.append((name(role), parent, np.asarray(head, float) * height_scale,
                      np.asarray(tail, float) * height_scale))

    if "root" in names:
        add("root", None, (0, 0, 0), (0, 0.2, 0))
    add("hips", "root" if "root" in names else None, (0, 0, hip), (0, 0, hip + 0.12))
    add("spine", "hips", (0, 0, hip + 0.12), (0, 0, hip + 0.27))
    add("chest", "spine", (0, 0, hip + 0.27), (0, 0, chest - 0.08))
    add("upper_chest", "chest", (0, 0, chest - 0.08), (0, 0, chest))
    add("neck", "upper_chest", (0, 0, chest), (0, 0, chest + 0.12))
    add("head", "neck", (0, 0, chest + 0.12), (0, 0, top))
    down = np.radians(arm_down_deg)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        shoulder = np.array([sign * 0.17, 0.0, chest - 0.02])

        def arm(x):  # a point x metres out along the arm from the shoulder joint
            return shoulder + x * np.array([sign * np.cos(down), 0.0, -np.sin(down)])
        bones.append((names["clavicle"].format(s=side[0].lower(), S=side), names["upper_chest"],
                      np.array([sign * 0.02, 0.0, chest - 0.02]) * height_scale, shoulder * height_scale))
        for role, parent, a, b in (("upperarm", "clavicle", 0.0, 0.28), ("forearm", "upperarm", 0.28, 0.54),
                                   ("hand", "forearm", 0.54, 0.62), ("finger", "hand", 0.62, 0.70)):
            add(role, parent, arm(a), arm(b), side)
        x = sign * 0.09
        knee = ANKLE_Z + leg_scale * (0.46 - ANKLE_Z)
        add("thigh", "hips", (x, 0, hip - 0.07), (x, 0, knee), side)
        add("calf", "thigh", (x, 0, knee), (x, 0.02, ANKLE_Z), side)
        add("foot", "calf", (x, 0.02, ANKLE_Z), (x, -0.11, 0.02), side)
        add("toe", "foot", (x, -0.11, 0.02), (x, -0.17, 0.02), side)
    return bones


_SIDED = {"clavicle", "upperarm", "forearm", "hand", "finger", "thigh", "calf", "foot", "toe"}


def rolled(bones, step: float = 0.7) -> dict:
    """``{name: roll}``: every bone rolled differently about its axis (rad)."""
    return {name: (step * k) % (2 * np.pi) - np.pi for k, (name, *_) in enumerate(bones)}
