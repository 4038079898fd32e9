"""A corpus of humanoid skeletons for the mapping and unit tests, written here: hierarchies and rest
offsets, no capture data.

Every rig is one figure standing in Blender's world (metres, Z up, facing -Y, its left side at +X,
1.73 m from the soles to the crown) laid out the way a naming scheme lays it out: its bone names,
how many spine and neck bones, hip links and clavicles, twist bones in series or beside the limb,
fingers, toes, end bones, face bones, a static root above the hips, IK targets, props. The layout
also says which class each of its bones is: that is the expectation, written per rig here from
the published bone sets (and the real files in ../shared/mocap for CMU, Daz and ACCAD), not
computed by the code under test.

``build(layout)`` gives a :class:`Rig` (bones as ``(name, parent, head, tail)`` for
``skeletons.make_skeleton``, and the expected ``{class: [bones]}``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from skeletons import make_skeleton, parents_first

HEIGHT = 1.73  # m: the crown; the heels are at the floor (z = 0.0), the balls and toe tips 2 cm above it
SIDES = {"l": {"Side": "Left", "side": "left", "S": "L", "s": "l", "x": 1.0},
         "r": {"Side": "Right", "side": "right", "S": "R", "s": "r", "x": -1.0}}


@dataclass(frozen=True)
class Layout:
    """How a scheme lays the figure out. Names may hold {Side} (Left), {side} (left), {S} (L),
    {s} (l). Heights (z, m) place the spine and neck joints; ``lumbar`` says how many spine bones
    are lumbar. Limb lists are the bones of a part in series (twist bones in the chain)."""

    pelvis: tuple = ("Hips",)  # the pelvis bone, then bones below it from which the legs hang
    root: tuple = ()  # static bones above the pelvis, at the origin (a root, several levels)
    hip_link: str | None = None  # a bone from the pelvis to the hip joint (CMU's LHipJoint)
    thigh: tuple = ("{Side}UpLeg",)
    calf: tuple = ("{Side}Leg",)
    foot: tuple = ("{Side}Foot",)  # two: the foot and the metatarsals
    toe: str | None = "{Side}ToeBase"
    toe_end: str | None = None
    spine: tuple = (("Spine", 1.00), ("Spine1", 1.13), ("Spine2", 1.27))  # (name, head height); the neck base 1.45
    lumbar: int = 1
    neck: tuple = (("Neck", 1.45),)
    head: str = "Head"
    crown: float = HEIGHT  # the top of the head bones (a BVH end site may stop short of the crown)
    head_end: str | None = None
    face: tuple = ()  # bones on the head: eyes, jaw
    clavicle: tuple = ("{Side}Shoulder",)
    upperarm: tuple = ("{Side}Arm",)
    forearm: tuple = ("{Side}ForeArm",)
    hand: str = "{Side}Hand"
    zero_hand: bool = False  # the hand bone is a point at the wrist (a BVH joint)
    fingers: tuple = ()  # chains of names from the hand's end (the first chain along the hand)
    thumb: str | None = None  # a bone from the hand's joint
    twist: dict = field(default_factory=dict)  # part -> names of twist bones beside it (children)
    arms: str = "T"  # T, A (45 degrees down) or down
    forearm_length: float = 0.25  # m (the upper arm 0.30)
    extras: tuple = ()  # (name, parent, head, tail) more bones (IK, props, helpers), no class
    also: dict = field(default_factory=dict)  # name -> class of a bone the scheme counts in a class


@dataclass(frozen=True)
class Rig:
    bones: list
    expected: dict

    def skeleton(self, unit=1.0, object_matrix=None, order=None):
        bones = self.bones if order is None else reorder(self.bones, order)
        return make_skeleton(bones, unit=unit, object_matrix=object_matrix)


def _v(*xyz):
    return np.array(xyz, float)


def _arm_direction(pose):
    angle = {"T": 0.0, "A": 45.0, "down": 85.0}[pose]
    return _v(np.cos(np.radians(angle)), 0.0, -np.sin(np.radians(angle)))


def _chain(names, start, end, parent):
    """Bones splitting start..end evenly, each the child of the one before: [(name, parent, head, tail)]."""
    if not names:
        return []
    points = [start + (end - start) * i / len(names) for i in range(len(names) + 1)]
    out = []
    for name, head, tail in zip(names, points[:-1], points[1:]):
        out.append((name, parent, tuple(head), tuple(tail)))
        parent = name
    return out


def build(layout: Layout) -> Rig:
    bones, expected = [], {}

    def add(cls, new):
        bones.extend(new)
        if cls:
            expected.setdefault(cls, []).extend(b[0] for b in new)
        return new[-1][0] if new else None

    parent = None
    for i, name in enumerate(layout.root):
        parent = add(None, [(name, parent, (0.0, 0.0, 0.0), (0.0, 0.2 if i == 0 else 0.1, 0.0))])
    pelvis_top = layout.spine[0][1]
    parent = add("pelvis", _chain(layout.pelvis[:1], _v(0, 0, 0.95), _v(0, 0, max(pelvis_top, 1.0)), parent))
    pelvis = parent
    legs_from = add("pelvis", [(n, pelvis, (0.0, 0.0, 0.95), (0.0, 0.0, 0.88)) for n in layout.pelvis[1:]]) or pelvis
    # the spine: bones from each height to the next, the last to the neck base
    heights = [h for _, h in layout.spine] + [layout.neck[0][1] if layout.neck else 1.56]
    spine_parent = pelvis
    for j, ((name, h0), h1) in enumerate(zip(layout.spine, heights[1:])):
        spine_parent = add("lumbar" if j < layout.lumbar else "thoracic",
                           [(name, spine_parent, (0.0, 0.0, h0), (0.0, 0.0, h1))])
    chest = spine_parent
    neck_heights = [h for _, h in layout.neck] + [1.56]
    neck = chest
    for (name, h0), h1 in zip(layout.neck, neck_heights[1:]):
        neck = add("neck", [(name, neck, (0.0, 0.0, h0), (0.0, 0.0, h1))])
    top = 1.68 if layout.head_end else layout.crown
    head = add("head", [(layout.head, neck, (0.0, 0.0, 1.56), (0.0, 0.0, top))])
    if layout.head_end:
        add(None, [(layout.head_end, head, (0.0, 0.0, top), (0.0, 0.0, layout.crown))])
    for name in layout.face:
        x = 0.03 if name.lower().startswith("l") else -0.03 if name.lower().startswith("r") else 0.0
        add(None, [(name, head, (x, -0.07, 1.64), (x, -0.10, 1.64))])
    for side, words in SIDES.items():
        x = words["x"]

        def named(template, words=words):
            return template.format(**words)

        def twist(part, bones, start, end):  # beside the part's first bone, inside it
            end = start + (end - start) / len(bones)
            for name in layout.twist.get(part, ()):
                add(None, [(named(name), named(bones[0]), tuple(start + 0.1 * (end - start)),
                            tuple(start + 0.6 * (end - start)))])

        # leg
        hip, knee = _v(0.09 * x, 0, 0.90), _v(0.09 * x, -0.01, 0.50)
        ankle, ball, tip = _v(0.09 * x, 0.02, 0.08), _v(0.09 * x, -0.11, 0.02), _v(0.09 * x, -0.17, 0.02)
        parent = legs_from
        if layout.hip_link:
            parent = add("pelvis", [(named(layout.hip_link), parent, (0.0, 0.0, 0.95), tuple(hip))])
        thigh = add(f"thigh_{side}", _chain([named(n) for n in layout.thigh], hip, knee, parent))
        twist("thigh", layout.thigh, hip, knee)
        calf = add(f"calf_{side}", _chain([named(n) for n in layout.calf], knee, ankle, thigh))
        twist("calf", layout.calf, knee, ankle)
        foot_end = ball if layout.toe else tip
        foot = add(f"foot_{side}", _chain([named(n) for n in layout.foot], ankle, foot_end, calf))
        if layout.toe:
            toe_end = _v(0.09 * x, -0.15, 0.02) if layout.toe_end else tip
            toe = add(f"toe_{side}", [(named(layout.toe), foot, tuple(ball), tuple(toe_end))])
            if layout.toe_end:
                add(None, [(named(layout.toe_end), toe, tuple(toe_end), tuple(tip))])
        # arm
        d = _arm_direction(layout.arms) * _v(x, 1, 1)
        sternum, shoulder = _v(0.02 * x, 0, 1.42), _v(0.17 * x, 0, 1.42)
        elbow = shoulder + 0.30 * d
        wrist = elbow + layout.forearm_length * d
        parent = add(f"clavicle_{side}", _chain([named(n) for n in layout.clavicle], sternum, shoulder, chest)) \
            or chest
        upper = add(f"upperarm_{side}", _chain([named(n) for n in layout.upperarm], shoulder, elbow, parent))
        twist("upperarm", layout.upperarm, shoulder, elbow)
        fore = add(f"forearm_{side}", _chain([named(n) for n in layout.forearm], elbow, wrist, upper))
        twist("forearm", layout.forearm, elbow, wrist)
        knuckles = wrist if layout.zero_hand else wrist + 0.09 * d
        hand = add(f"hand_{side}", [(named(layout.hand), fore, tuple(wrist), tuple(knuckles))])
        for k, chain in enumerate(layout.fingers):
            spread = _v(0, -0.03 + 0.02 * k, 0)
            add(None, _chain([named(n) for n in chain], knuckles + spread, wrist + 0.19 * d + spread, hand))
        if layout.thumb:
            add(None, [(named(layout.thumb), hand, tuple(wrist), tuple(wrist + 0.05 * d + _v(0, -0.05, 0)))])
    for name, parent, head, tail in layout.extras:
        add(None, [(name, parent, head, tail)])
    for side, words in SIDES.items():  # bones of another role that the scheme counts in a class
        for name, cls in layout.also.items():
            name, cls = name.format(**words), cls.format(**words)
            for bones_of in expected.values():
                if name in bones_of:
                    bones_of.remove(name)
            expected.setdefault(cls, []).append(name)
    return Rig(parents_first(bones), {cls: names for cls, names in expected.items() if names})


def reorder(bones, seed):
    """The same bones in another order (parents still first): a shuffled file."""
    rng = np.random.default_rng(seed)
    shuffled = [bones[i] for i in rng.permutation(len(bones))]
    return parents_first(shuffled)


FIVE_FINGERS = tuple((f"{{Side}}Hand{f}1", f"{{Side}}Hand{f}2", f"{{Side}}Hand{f}3")
                     for f in ("Index", "Middle", "Ring", "Pinky"))

LAYOUTS = {
    # CMU cgspeed BVH (12_01_walk.bvh): a zero-length hand with a finger base, an index and a thumb
    "cmu_motionbuilder": Layout(
        hip_link="{S}HipJoint", spine=(("LowerBack", 0.95), ("Spine", 1.07), ("Spine1", 1.22)),
        neck=(("Neck", 1.40), ("Neck1", 1.47)), zero_hand=True,
        fingers=(("{Side}FingerBase", "{Side}HandIndex1"),), thumb="{S}Thumb"),
    # CMU 3dsMax BVH (131_01): arms hanging down, a zero-length wrist, then the hand
    "cmu_3dsmax": Layout(
        hip_link="{S}HipJoint", thigh=("{Side}Hip",), calf=("{Side}Knee",), foot=("{Side}Ankle",), toe="{Side}Toe",
        spine=(("lowerback", 0.95), ("Chest", 1.10)), neck=(("lowerneck", 1.40), ("Neck", 1.48)),
        clavicle=("{Side}Collar",), upperarm=("{Side}Shoulder",), forearm=("{Side}Elbow",),
        crown=1.62, hand="{Side}Wrist", zero_hand=True, fingers=(("{s}hand", "{S}Fingers"),), thumb="{S}Thumb",
        arms="down", also={"{s}hand": "hand_{s}"}),
    # Daz / Poser BVH (08_01_walk_daz.bvh): eyes and fingers, no toes
    "daz_poser": Layout(
        pelvis=("hip",), hip_link="{s}Buttock", thigh=("{s}Thigh",), calf=("{s}Shin",), foot=("{s}Foot",), toe=None,
        spine=(("abdomen", 1.02), ("chest", 1.17)), neck=(("neck", 1.45),), head="head", face=("leftEye", "rightEye"),
        clavicle=("{s}Collar",), upperarm=("{s}Shldr",), forearm=("{s}ForeArm",), hand="{s}Hand",
        fingers=(("{s}Index1", "{s}Index2"), ("{s}Mid1", "{s}Mid2"), ("{s}Ring1", "{s}Ring2")), thumb="{s}Thumb1"),
    # ACCAD MotionBuilder BVH (Male1_B3_Walk.bvh)
    "accad_motionbuilder": Layout(spine=(("ToSpine", 0.97), ("Spine", 1.05), ("Spine1", 1.22)), lumbar=2),
    # Mixamo FBX: the mixamorig: prefix, five fingers, end bones, eyes
    "mixamo": Layout(
        pelvis=("mixamorig:Hips",), thigh=("mixamorig:{Side}UpLeg",), calf=("mixamorig:{Side}Leg",),
        foot=("mixamorig:{Side}Foot",), toe="mixamorig:{Side}ToeBase", toe_end="mixamorig:{Side}Toe_End",
        spine=(("mixamorig:Spine", 1.00), ("mixamorig:Spine1", 1.13), ("mixamorig:Spine2", 1.27)),
        neck=(("mixamorig:Neck", 1.45),), head="mixamorig:Head", head_end="mixamorig:HeadTop_End",
        face=("mixamorig:LeftEye", "mixamorig:RightEye"), clavicle=("mixamorig:{Side}Shoulder",),
        upperarm=("mixamorig:{Side}Arm",), forearm=("mixamorig:{Side}ForeArm",), hand="mixamorig:{Side}Hand",
        fingers=tuple(tuple("mixamorig:" + n for n in chain) for chain in FIVE_FINGERS),
        thumb="mixamorig:{Side}HandThumb1", arms="A"),
    # Rigify deform bones of an exported game rig: the twist halves in series, pelvis and breast helpers
    "rigify": Layout(
        pelvis=("DEF-spine",), thigh=("DEF-thigh.{S}", "DEF-thigh.{S}.001"), calf=("DEF-shin.{S}", "DEF-shin.{S}.001"),
        foot=("DEF-foot.{S}",), toe="DEF-toe.{S}",
        spine=(("DEF-spine.001", 1.00), ("DEF-spine.002", 1.12), ("DEF-spine.003", 1.27)),
        neck=(("DEF-spine.004", 1.45), ("DEF-spine.005", 1.51)), head="DEF-spine.006",
        clavicle=("DEF-shoulder.{S}",), upperarm=("DEF-upper_arm.{S}", "DEF-upper_arm.{S}.001"),
        forearm=("DEF-forearm.{S}", "DEF-forearm.{S}.001"), hand="DEF-hand.{S}",
        fingers=(("DEF-f_index.01.{S}", "DEF-f_index.02.{S}"), ("DEF-f_middle.01.{S}", "DEF-f_middle.02.{S}")),
        thumb="DEF-thumb.01.{S}", arms="A",
        extras=(("DEF-pelvis.L", "DEF-spine", (0.0, 0.0, 0.95), (0.11, -0.1, 1.1)),
                ("DEF-pelvis.R", "DEF-spine", (0.0, 0.0, 0.95), (-0.11, -0.1, 1.1)),
                ("DEF-breast.L", "DEF-spine.003", (0.1, -0.05, 1.32), (0.1, -0.17, 1.32)),
                ("DEF-breast.R", "DEF-spine.003", (-0.1, -0.05, 1.32), (-0.1, -0.17, 1.32)))),
    # Unreal Engine 5 mannequin: root, five spine bones, two neck bones, twist and IK bones
    "unreal_mannequin": Layout(
        root=("root",), pelvis=("pelvis",), thigh=("thigh_{s}",), calf=("calf_{s}",), foot=("foot_{s}",),
        toe="ball_{s}",
        spine=(("spine_01", 0.99), ("spine_02", 1.06), ("spine_03", 1.14), ("spine_04", 1.24), ("spine_05", 1.34)),
        lumbar=2, neck=(("neck_01", 1.45), ("neck_02", 1.50)), head="head", clavicle=("clavicle_{s}",),
        upperarm=("upperarm_{s}",), forearm=("lowerarm_{s}",), hand="hand_{s}",
        fingers=tuple(tuple(f"{f}_0{i}_{{s}}" for i in (1, 2, 3)) for f in ("index", "middle", "ring", "pinky")),
        thumb="thumb_01_{s}", arms="A",
        twist={"upperarm": ("upperarm_twist_01_{s}", "upperarm_twist_02_{s}"), "forearm": ("lowerarm_twist_01_{s}",),
               "thigh": ("thigh_twist_01_{s}",), "calf": ("calf_twist_01_{s}",)},
        extras=(("ik_foot_root", "root", (0.0, 0.0, 0.0), (0.0, 0.1, 0.0)),
                ("ik_foot_l", "ik_foot_root", (0.09, 0.02, 0.08), (0.09, -0.08, 0.08)),
                ("ik_foot_r", "ik_foot_root", (-0.09, 0.02, 0.08), (-0.09, -0.08, 0.08)),
                ("ik_hand_root", "root", (0.0, 0.0, 0.0), (0.0, 0.1, 0.0)),
                ("ik_hand_gun", "ik_hand_root", (-0.56, 0.0, 1.03), (-0.56, -0.1, 1.03)),
                ("ik_hand_l", "ik_hand_gun", (0.56, 0.0, 1.03), (0.56, -0.1, 1.03)),
                ("ik_hand_r", "ik_hand_gun", (-0.56, 0.0, 1.03), (-0.56, -0.1, 1.03)))),
    # VRoid Studio: a root, J_Bip_ body bones, J_Adj_ and J_Sec_ hair, bust and skirt bones
    "vrm_humanoid": Layout(
        root=("Root",), pelvis=("J_Bip_C_Hips",), thigh=("J_Bip_{S}_UpperLeg",), calf=("J_Bip_{S}_LowerLeg",),
        foot=("J_Bip_{S}_Foot",), toe="J_Bip_{S}_ToeBase",
        spine=(("J_Bip_C_Spine", 1.00), ("J_Bip_C_Chest", 1.12), ("J_Bip_C_UpperChest", 1.27)),
        neck=(("J_Bip_C_Neck", 1.45),), head="J_Bip_C_Head", face=("J_Adj_L_FaceEye", "J_Adj_R_FaceEye"),
        clavicle=("J_Bip_{S}_Shoulder",), upperarm=("J_Bip_{S}_UpperArm",), forearm=("J_Bip_{S}_LowerArm",),
        hand="J_Bip_{S}_Hand", fingers=(("J_Bip_{S}_Index1", "J_Bip_{S}_Index2", "J_Bip_{S}_Index3"),
                                        ("J_Bip_{S}_Middle1", "J_Bip_{S}_Middle2", "J_Bip_{S}_Middle3")),
        thumb="J_Bip_{S}_Thumb1",
        extras=(("J_Sec_Hair1_01", "J_Bip_C_Head", (0.0, 0.08, 1.70), (0.0, 0.12, 1.55)),
                ("J_Sec_Hair1_02", "J_Sec_Hair1_01", (0.0, 0.12, 1.55), (0.0, 0.13, 1.40)),
                ("J_Sec_L_Bust1", "J_Bip_C_UpperChest", (0.09, -0.06, 1.32), (0.09, -0.14, 1.32)),
                ("J_Sec_R_Bust1", "J_Bip_C_UpperChest", (-0.09, -0.06, 1.32), (-0.09, -0.14, 1.32)),
                ("J_Sec_L_SkirtBack0_01", "J_Bip_C_Hips", (0.1, 0.08, 0.95), (0.12, 0.1, 0.75)),
                ("J_Sec_L_SkirtBack0_02", "J_Sec_L_SkirtBack0_01", (0.12, 0.1, 0.75), (0.13, 0.11, 0.6)),
                ("J_Sec_R_SkirtBack0_01", "J_Bip_C_Hips", (-0.1, 0.08, 0.95), (-0.12, 0.1, 0.75)),
                ("J_Sec_R_SkirtBack0_02", "J_Sec_R_SkirtBack0_01", (-0.12, 0.1, 0.75), (-0.13, 0.11, 0.6)))),
    # Unity humanoid with the side after the name, under a static root (the dataset)
    "unity_humanoid": Layout(
        root=("Root",), thigh=("UpperLeg_{S}",), calf=("LowerLeg_{S}",), foot=("Foot_{S}",), toe="Toes_{S}",
        spine=(("Spine", 1.00), ("Chest", 1.20)), clavicle=("Shoulder_{S}",), upperarm=("UpperArm_{S}",),
        forearm=("LowerArm_{S}",), hand="Hand_{S}"),
    # Character Creator 3/4: a bone root, hip and pelvis, twist, share and finger bones, breasts
    "character_creator": Layout(
        root=("CC_Base_BoneRoot",), pelvis=("CC_Base_Hip", "CC_Base_Pelvis"), thigh=("CC_Base_{S}_Thigh",),
        calf=("CC_Base_{S}_Calf",), foot=("CC_Base_{S}_Foot",), toe="CC_Base_{S}_ToeBase",
        spine=(("CC_Base_Waist", 1.00), ("CC_Base_Spine01", 1.12), ("CC_Base_Spine02", 1.27)),
        neck=(("CC_Base_NeckTwist01", 1.45), ("CC_Base_NeckTwist02", 1.50)), head="CC_Base_Head",
        face=("CC_Base_L_Eye", "CC_Base_R_Eye", "CC_Base_JawRoot"), clavicle=("CC_Base_{S}_Clavicle",),
        upperarm=("CC_Base_{S}_Upperarm",), forearm=("CC_Base_{S}_Forearm",), hand="CC_Base_{S}_Hand",
        fingers=tuple(tuple(f"CC_Base_{{S}}_{f}{i}" for i in (1, 2, 3)) for f in ("Index", "Mid", "Ring", "Pinky")),
        thumb="CC_Base_{S}_Thumb1",
        twist={"upperarm": ("CC_Base_{S}_UpperarmTwist01", "CC_Base_{S}_UpperarmTwist02"),
               "forearm": ("CC_Base_{S}_ForearmTwist01", "CC_Base_{S}_ForearmTwist02"),
               "thigh": ("CC_Base_{S}_ThighTwist01", "CC_Base_{S}_ThighTwist02"),
               "calf": ("CC_Base_{S}_CalfTwist01", "CC_Base_{S}_CalfTwist02")},
        extras=(("CC_Base_L_Breast", "CC_Base_Spine02", (0.09, -0.06, 1.32), (0.09, -0.15, 1.32)),
                ("CC_Base_R_Breast", "CC_Base_Spine02", (-0.09, -0.06, 1.32), (-0.09, -0.15, 1.32)))),
    # Daz Genesis 8: bend and twist halves in series, metatarsals, four spine and two neck bones
    "daz_genesis": Layout(
        pelvis=("hip", "pelvis"), thigh=("{s}ThighBend", "{s}ThighTwist"), calf=("{s}Shin",),
        foot=("{s}Foot", "{s}Metatarsals"), toe="{s}Toe",
        spine=(("abdomenLower", 1.00), ("abdomenUpper", 1.08), ("chestLower", 1.18), ("chestUpper", 1.30)), lumbar=2,
        neck=(("neckLower", 1.45), ("neckUpper", 1.50)), head="head", face=("lEye", "rEye"),
        clavicle=("{s}Collar",), upperarm=("{s}ShldrBend", "{s}ShldrTwist"),
        forearm=("{s}ForearmBend", "{s}ForearmTwist"),
        hand="{s}Hand", fingers=(("{s}Index1", "{s}Index2", "{s}Index3"), ("{s}Mid1", "{s}Mid2", "{s}Mid3")),
        thumb="{s}Thumb1"),
    # MakeHuman's default skeleton: root at the hips, five spine bones, three neck bones, a shoulder
    # link after the clavicle, halves in series, five toes from the foot
    "makehuman": Layout(
        pelvis=("root",), hip_link="pelvis.{S}", thigh=("upperleg01.{S}", "upperleg02.{S}"),
        calf=("lowerleg01.{S}", "lowerleg02.{S}"), foot=("foot.{S}",), toe=None,
        spine=(("spine05", 0.97), ("spine04", 1.04), ("spine03", 1.14), ("spine02", 1.26), ("spine01", 1.36)),
        lumbar=2, neck=(("neck01", 1.45), ("neck02", 1.49), ("neck03", 1.53)), head="head",
        clavicle=("clavicle.{S}", "shoulder01.{S}"), upperarm=("upperarm01.{S}", "upperarm02.{S}"),
        forearm=("lowerarm01.{S}", "lowerarm02.{S}"), hand="wrist.{S}",
        fingers=(("finger2-1.{S}", "finger2-2.{S}", "finger2-3.{S}"), ("finger3-1.{S}", "finger3-2.{S}")),
        thumb="finger1-1.{S}", arms="A"),
}

# The Unity humanoid in its other spelling (Left before the name), VRM's too
LAYOUTS["unity_humanoid_left"] = replace(
    LAYOUTS["unity_humanoid"], root=(), thigh=("{Side}UpperLeg",), calf=("{Side}LowerLeg",), foot=("{Side}Foot",),
    toe="{Side}Toes", spine=(("Spine", 1.00), ("Chest", 1.15), ("UpperChest", 1.30)), clavicle=("{Side}Shoulder",),
    upperarm=("{Side}UpperArm",), forearm=("{Side}LowerArm",), hand="{Side}Hand")
# Daz Genesis 9: l_ prefixes, twist bones beside the limbs
LAYOUTS["daz_genesis_9"] = replace(
    LAYOUTS["daz_genesis"], thigh=("{s}_thigh",), calf=("{s}_shin",), foot=("{s}_foot", "{s}_metatarsal"),
    toe="{s}_toes", spine=(("spine1", 1.00), ("spine2", 1.08), ("spine3", 1.18), ("spine4", 1.30)),
    neck=(("neck1", 1.45), ("neck2", 1.50)), face=("l_eye", "r_eye"), clavicle=("{s}_shoulder",),
    upperarm=("{s}_upperarm",), forearm=("{s}_forearm",), hand="{s}_hand",
    fingers=(("{s}_index1", "{s}_index2", "{s}_index3"),), thumb="{s}_thumb1",
    twist={"upperarm": ("{s}_upperarmtwist1", "{s}_upperarmtwist2"), "forearm": ("{s}_forearmtwist1",),
           "thigh": ("{s}_thightwist1",)})
# Blender's human metarig (Add > Armature > Human): the rigify table's bare names
LAYOUTS["blender_metarig"] = replace(
    LAYOUTS["rigify"], pelvis=("spine",), thigh=("thigh.{S}",), calf=("shin.{S}",), foot=("foot.{S}",),
    clavicle=("shoulder.{S}",), upperarm=("upper_arm.{S}",), forearm=("forearm.{S}",), toe="toe.{S}",
    spine=(("spine.001", 1.00), ("spine.002", 1.12), ("spine.003", 1.27)),
    neck=(("spine.004", 1.45), ("spine.005", 1.51)), head="spine.006", hand="hand.{S}",
    fingers=(("f_index.01.{S}", "f_index.02.{S}"),), thumb="thumb.01.{S}",
    extras=(("pelvis.L", "spine", (0.0, 0.0, 0.95), (0.11, -0.1, 1.1)),
            ("pelvis.R", "spine", (0.0, 0.0, 0.95), (-0.11, -0.1, 1.1)),
            ("breast.L", "spine.003", (0.1, -0.05, 1.32), (0.1, -0.17, 1.32)),
            ("breast.R", "spine.003", (-0.1, -0.05, 1.32), (-0.1, -0.17, 1.32)),
            ("heel.02.L", "foot.L", (0.06, 0.05, 0.0), (0.12, 0.05, 0.0)),
            ("heel.02.R", "foot.R", (-0.06, 0.05, 0.0), (-0.12, 0.05, 0.0))))

SCHEME_OF = {name: name.replace("_left", "").replace("_9", "").replace("blender_metarig", "rigify") for name in LAYOUTS}


def nameless(**changes) -> Rig:
    """The figure with Blender's default bone names (Bone, Bone.001, ...): only its structure says
    which bone is which. ``changes`` are Layout fields (e.g. ``arms="A"``, ``clavicle=()``)."""
    rig = build(replace(LAYOUTS["unity_humanoid_left"], **changes))
    rename = {}
    for name, *_ in rig.bones:
        rename[name] = "Bone" if not rename else f"Bone.{len(rename):03d}"
    bones = [(rename[n], rename.get(p), h, t) for n, p, h, t in rig.bones]
    return Rig(bones, {cls: [rename[b] for b in names] for cls, names in rig.expected.items()})


def rotate(bones, matrix):
    """The bones turned by a 3x3 matrix about the origin (a rest pose lying another way)."""
    m = np.asarray(matrix, float)
    return [(n, p, tuple(m @ np.asarray(h)), tuple(m @ np.asarray(t))) for n, p, h, t in bones]


Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Z up, -Y forward -> Y up, -Z forward


def quadruped():
    """A dog: hind legs from the pelvis, the spine level, front legs from the chest to the floor,
    neck and head forward, a tail."""
    bones = [("pelvis", None, (0, 0.3, 0.6), (0, 0.1, 0.62)), ("spine", "pelvis", (0, 0.1, 0.62), (0, -0.2, 0.62)),
             ("chest", "spine", (0, -0.2, 0.62), (0, -0.4, 0.62)), ("neck", "chest", (0, -0.4, 0.62), (0, -0.55, 0.8)),
             ("head", "neck", (0, -0.55, 0.8), (0, -0.75, 0.78)), ("tail", "pelvis", (0, 0.3, 0.6), (0, 0.6, 0.5))]
    for s, x in (("L", 0.1), ("R", -0.1)):
        bones += [(f"hip.{s}", "pelvis", (x, 0.3, 0.6), (x, 0.25, 0.3)), (f"hock.{s}", f"hip.{s}", (x, 0.25, 0.3),
                                                                         (x, 0.3, 0.08)),
                  (f"hindpaw.{s}", f"hock.{s}", (x, 0.3, 0.08), (x, 0.22, 0.0)),
                  (f"shoulder.{s}", "chest", (x, -0.4, 0.6), (x, -0.38, 0.3)),
                  (f"elbow.{s}", f"shoulder.{s}", (x, -0.38, 0.3), (x, -0.4, 0.08)),
                  (f"forepaw.{s}", f"elbow.{s}", (x, -0.4, 0.08), (x, -0.48, 0.0))]
    return parents_first(bones)


def snake(count=20):
    bones, parent = [], None
    for i in range(count):
        name = "Bone" if i == 0 else f"Bone.{i:03d}"
        bones.append((name, parent, (0.0, -0.1 * i, 0.05), (0.0, -0.1 * (i + 1), 0.05)))
        parent = name
    return bones


# (bone, parent, the metarig bone it lies on) for each side of a generated rig's limbs
_RIGIFY_LIMBS = (
    ("shoulder.{s}", "ORG-spine.003", "shoulder.{s}"), ("ORG-shoulder.{s}", "ORG-spine.003", "shoulder.{s}"),
    ("DEF-shoulder.{s}", "ORG-shoulder.{s}", "shoulder.{s}"),
    ("MCH-upper_arm_parent.{s}", "ORG-shoulder.{s}", "upper_arm.{s}"),
    ("upper_arm_fk.{s}", "MCH-upper_arm_parent.{s}", "upper_arm.{s}"),
    ("forearm_fk.{s}", "upper_arm_fk.{s}", "forearm.{s}"),
    ("MCH-hand_fk.{s}", "forearm_fk.{s}", "hand.{s}"), ("hand_fk.{s}", "MCH-hand_fk.{s}", "hand.{s}"),
    ("DEF-upper_arm.{s}", "ORG-shoulder.{s}", "upper_arm.{s}"), ("DEF-forearm.{s}", "DEF-upper_arm.{s}", "forearm.{s}"),
    ("DEF-hand.{s}", "DEF-forearm.{s}", "hand.{s}"), ("MCH-thigh_parent.{s}", "ORG-spine", "thigh.{s}"),
    ("thigh_fk.{s}", "MCH-thigh_parent.{s}", "thigh.{s}"), ("shin_fk.{s}", "thigh_fk.{s}", "shin.{s}"),
    ("MCH-foot_fk.{s}", "shin_fk.{s}", "foot.{s}"), ("foot_fk.{s}", "MCH-foot_fk.{s}", "foot.{s}"),
    ("MCH-toe_fk.{s}", "foot_fk.{s}", "toe.{s}"), ("toe_fk.{s}", "MCH-toe_fk.{s}", "toe.{s}"),
    ("DEF-thigh.{s}", "ORG-spine", "thigh.{s}"), ("DEF-shin.{s}", "DEF-thigh.{s}", "shin.{s}"),
    ("DEF-foot.{s}", "DEF-shin.{s}", "foot.{s}"), ("DEF-toe.{s}", "DEF-foot.{s}", "toe.{s}"))


def rigify_generated():
    """A generated Rigify rig's hierarchy, cut down to the torso, limb and spine chains: the FK
    controls hang through MCH- and ORG- helpers (the clavicle control beside the arm's chain), the
    ORG- and DEF- copies of the limbs beside them, the DEF- spine from the root apart from the rest.
    Returns ``(bones, {class: [FK control names]})``."""
    rig = build(LAYOUTS["blender_metarig"])
    at = {name: (head, tail) for name, _, head, tail in rig.bones}
    bones = [
        ("root", None, (0, 0, 0), (0, 0.3, 0)),
        ("MCH-torso.parent", None, (0, 0, 1.0), (0, 0.1, 1.0)),
        ("torso", "MCH-torso.parent", (0, 0, 1.0), (0, 0.3, 1.0)),
        ("hips", "torso", (0, 0, 1.12), (0, 0.15, 1.12)),
        ("chest", "torso", (0, 0, 1.12), (0, 0.2, 1.12)),
        ("MCH-spine.001", "torso", (0, 0, 1.12), (0, 0.05, 1.12)),
        ("spine_fk.001", "MCH-spine.001", (0, 0, 1.12), (0, 0, 1.0)),
        ("MCH-spine", "spine_fk.001", (0, 0, 1.0), (0, 0.05, 1.0)),
        ("spine_fk", "MCH-spine", (0, 0, 1.0), (0, 0, 0.95)),
        ("tweak_spine", "spine_fk", (0, 0, 0.95), (0, 0, 1.0)),
        ("ORG-spine", "tweak_spine", *at["spine"]),
        ("MCH-spine.002", "torso", (0, 0, 1.12), (0, 0.05, 1.12)),
        ("spine_fk.002", "MCH-spine.002", *at["spine.002"]),
        ("MCH-spine.003", "spine_fk.002", *at["spine.003"]),
        ("spine_fk.003", "MCH-spine.003", *at["spine.003"]),
        ("MCH-ROT-neck", "spine_fk.003", *at["spine.004"]),
        ("neck", "MCH-ROT-neck", at["spine.004"][0], at["spine.005"][1]),
        ("MCH-ROT-head", "neck", *at["spine.006"]),
        ("head", "MCH-ROT-head", *at["spine.006"]),
        ("tweak_spine.003", "spine_fk.003", *at["spine.003"]),
        ("ORG-spine.003", "tweak_spine.003", *at["spine.003"])]
    bones += [(f"DEF-{n}", "root" if n == "spine" else f"DEF-{p}", *at[n]) for n, p in (
        ("spine", None), ("spine.001", "spine"), ("spine.002", "spine.001"), ("spine.003", "spine.002"),
        ("spine.004", "spine.003"), ("spine.005", "spine.004"), ("spine.006", "spine.005"))]
    for s in "LR":
        bones += [(name.format(s=s), parent.format(s=s), *at[bone.format(s=s)]) for name, parent, bone in _RIGIFY_LIMBS]
    fk = {"pelvis": ["torso", "spine_fk.001", "spine_fk"], "lumbar": ["spine_fk.002"], "thoracic": ["spine_fk.003"],
          "neck": ["neck"], "head": ["head"]}
    for s in "LR":
        fk.update({f"{cls}_{s.lower()}": [control.format(s=s)] for cls, control in (
            ("clavicle", "shoulder.{s}"), ("upperarm", "upper_arm_fk.{s}"), ("forearm", "forearm_fk.{s}"),
            ("hand", "hand_fk.{s}"), ("thigh", "thigh_fk.{s}"), ("calf", "shin_fk.{s}"), ("foot", "foot_fk.{s}"),
            ("toe", "toe_fk.{s}"))})
    return parents_first(bones), fk
