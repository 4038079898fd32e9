"""Synthetic armatures (engine ``Skeleton``s) with known geometry for the body and motion tests.

Bones are given in metres in Blender's world (Z up, the figure faces -Y, its left side is +X),
as ``(name, parent, head, tail)``. :func:`make_skeleton` turns them into a ``Skeleton`` in any
armature unit and under any object matrix, with rest frames like Blender's ``Bone.matrix_local``
(Y along the bone, parents first). Each bone gets a different roll so that rest frames are not
all aligned with the world.
"""
import numpy as np

from assimilate.engine.skeleton import Skeleton

CMU_UNIT = 0.056444  # metres per CMU unit


def _leg(side, sign, hip_joint):
    x = sign * 0.09
    return [
        (f"{side[0].upper()}HipJoint", "Hips", (0, 0, 0.95), (x, 0, 0.88)),
        (f"{side}UpLeg", f"{side[0].upper()}HipJoint", (x, 0, 0.88), (x, 0, 0.46)),
        (f"{side}Leg", f"{side}UpLeg", (x, 0, 0.46), (x, 0.02, 0.08)),
        (f"{side}Foot", f"{side}Leg", (x, 0.02, 0.08), (x, -0.11, 0.02)),
        (f"{side}ToeBase", f"{side}Foot", (x, -0.11, 0.02), (x, -0.17, 0.02)),
    ] if hip_joint else []


def _arm(side, sign):
    def p(x, y=0.0):
        return (sign * x, y, 1.40)
    short = side[0].upper()
    return [
        (f"{side}Shoulder", "Spine1", (0, 0, 1.40), p(0.17)),
        (f"{side}Arm", f"{side}Shoulder", p(0.17), p(0.45)),
        (f"{side}ForeArm", f"{side}Arm", p(0.45), p(0.71)),
        (f"{side}Hand", f"{side}ForeArm", p(0.71), p(0.79)),
        (f"{side}FingerBase", f"{side}Hand", p(0.79), p(0.83)),
        (f"{side}HandIndex1", f"{side}FingerBase", p(0.83), p(0.87)),  # the fingertip: 0.16 m from the wrist
        (f"{short}Thumb", f"{side}Hand", p(0.79), p(0.82, -0.03)),
    ]


def cmu_bones(root=False):
    """A CMU MotionBuilder-style T-pose, 1.74 m tall, arm span 1.74 m.

    ``Hips`` is a zero-length segment (its children LHipJoint, RHipJoint and LowerBack all start
    at its head, as in the CMU files); fingers hang from the hands; ``root=True`` adds an
    Unreal-style ``root`` bone at the origin above the hips.
    """
    bones = [("root", None, (0, 0, 0), (0, 0.2, 0))] if root else []
    bones.append(("Hips", "root" if root else None, (0, 0, 0.95), (0, 0, 1.05)))
    bones += _leg("Left", 1.0, True) + _leg("Right", -1.0, True)
    bones += [
        ("LowerBack", "Hips", (0, 0, 0.95), (0, 0, 1.07)),
        ("Spine", "LowerBack", (0, 0, 1.07), (0, 0, 1.22)),
        ("Spine1", "Spine", (0, 0, 1.22), (0, 0, 1.40)),
        ("Neck", "Spine1", (0, 0, 1.40), (0, 0, 1.47)),
        ("Neck1", "Neck", (0, 0, 1.47), (0, 0, 1.54)),
        ("Head", "Neck1", (0, 0, 1.54), (0, 0, 1.74)),
    ]
    bones += _arm("Left", 1.0) + _arm("Right", -1.0)
    return parents_first(bones)


def cmu_3dsmax_bones():
    """A CMU 3dsMax-style skeleton with truly zero-length bones (``Chest2``, the wrists)."""
    rename = {"LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle", "LeftToeBase": "LeftToe",
              "RightUpLeg": "RightHip", "RightLeg": "RightKnee", "RightFoot": "RightAnkle",
              "RightToeBase": "RightToe", "LowerBack": "lowerback", "Spine": "Chest", "Spine1": "Chest2",
              "Neck": "lowerneck", "Neck1": "Neck", "LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder",
              "LeftForeArm": "LeftElbow", "LeftHand": "LeftWrist", "RightShoulder": "RightCollar",
              "RightArm": "RightShoulder", "RightForeArm": "RightElbow", "RightHand": "RightWrist",
              "LeftFingerBase": "LFingers", "RightFingerBase": "RFingers"}
    old = cmu_bones()
    bones = []
    for name, parent, head, tail in old:
        if name in ("LeftHandIndex1", "RightHandIndex1"):
            continue
        new = rename.get(name, name)
        parent = rename.get(parent, parent)
        if name == "Spine":  # Chest reaches all the way up; Chest2 is a point at its tail
            tail = (0, 0, 1.40)
        if name == "Spine1":
            head = tail = (0, 0, 1.40)
        if name in ("LeftHand", "RightHand"):  # zero-length wrist, then the hand proper
            tail = head
            bones.append((new, parent, head, tail))
            hand = "lhand" if name.startswith("Left") else "rhand"
            sign = 1.0 if name.startswith("Left") else -1.0
            bones.append((hand, new, head, (sign * 0.79, 0, 1.40)))
            continue
        if name in ("LeftFingerBase", "RightFingerBase"):
            parent = "lhand" if name.startswith("Left") else "rhand"
            tail = (np.sign(head[0]) * 0.87, 0, 1.40)
        if name in ("LThumb", "RThumb"):
            parent = "lhand" if name.startswith("L") else "rhand"
        bones.append((new, parent, head, tail))
    return parents_first(bones)


def parents_first(bones):
    order, placed = [], set()
    pending = list(bones)
    while pending:
        for bone in pending:
            if bone[1] is None or bone[1] in placed:
                order.append(bone)
                placed.add(bone[0])
                pending.remove(bone)
                break
        else:
            raise ValueError("bone list has a missing parent")
    return order


def bone_matrix(head, tail, roll=0.0):
    """A rest frame like Blender's ``Bone.matrix_local``: Y along the bone, turned by ``roll`` about it."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    d = tail - head
    m = np.eye(4)
    m[:3, 3] = head
    if np.linalg.norm(d) < 1e-12:
        return m  # a zero-length bone: any frame will do
    y = d / np.linalg.norm(d)
    ref = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(y, ref)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    c, s = np.cos(roll), np.sin(roll)
    x, z = c * x - s * z, s * x + c * z
    m[:3, 0], m[:3, 1], m[:3, 2] = x, y, z
    return m


def make_skeleton(bones, unit=1.0, object_matrix=None):
    """A ``Skeleton`` of ``bones`` (metres, world) in armature units of ``unit`` metres.

    ``object_matrix`` is the armature Object's ``matrix_world``; the armature-space data is made
    so that the bones land at the given world positions when it is applied together with
    ``unit`` (so ``unit=0.01`` with ``object_matrix=diag(0.01)`` puts a cm armature under a 0.01
    object scale, whose world is metres again: then pass ``unit=1.0`` for the world).
    """
    obj = np.eye(4) if object_matrix is None else np.asarray(object_matrix, float)
    to_armature = np.linalg.inv(obj)
    names = tuple(b[0] for b in bones)
    parents = np.array([-1 if b[1] is None else names.index(b[1]) for b in bones])
    rest = np.empty((len(bones), 4, 4))
    tail = np.empty((len(bones), 3))
    for k, (name, _, head, tl) in enumerate(bones):
        world = bone_matrix(np.asarray(head) / unit, np.asarray(tl) / unit, roll=0.37 * k)
        rest[k] = to_armature @ world
        rest[k][:3, :3] /= np.linalg.norm(rest[k][:3, :3], axis=0)  # matrix_local has no scale
        tail[k] = (to_armature @ np.append(np.asarray(tl) / unit, 1.0))[:3]
    return Skeleton(names, parents, rest, tail, obj)


def scale_matrix(s):
    m = np.eye(4)
    m[:3, :3] *= s
    return m


def rotation_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def bone_lengths(bones):
    return {name: float(np.linalg.norm(np.subtract(tail, head))) for name, _, head, tail in bones}


def heads(bones):
    return {name: np.asarray(head, float) for name, _, head, _ in bones}
