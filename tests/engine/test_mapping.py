"""Bone-name mapping: every naming scheme detected on a realistic rig, overrides and errors.

The bone lists are written from the rigs themselves (the real BVH files in /work/shared/mocap for
CMU, Daz and ACCAD; the published Mixamo, Rigify, Unreal mannequin, VRoid and VRM 1.0 humanoid
bone sets), with fingers, toes, twist, helper and end bones, not from the code's tables.
"""
import pytest

from assimilate.engine.mapping import CLASSES, MappingError, map_bones, parse_map_arguments, schemes
from assimilate.engine.parts import PART_NAMES


def sided(template, sides=("Left", "Right")):
    return [template.format(side=s) for s in sides]


# --- CMU MotionBuilder (cgspeed), bones of cmu/12_01_walk.bvh in file order
CMU_MB = ("Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg RightFoot "
          "RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm LeftForeArm LeftHand "
          "LeftFingerBase LeftHandIndex1 LThumb RightShoulder RightArm RightForeArm RightHand RightFingerBase "
          "RightHandIndex1 RThumb").split()
CMU_MB_EXPECTED = {
    "pelvis": ["Hips", "LHipJoint", "RHipJoint"], "lumbar": ["LowerBack"], "thoracic": ["Spine", "Spine1"],
    "neck": ["Neck", "Neck1"], "head": ["Head"],
    **{f"{part}_{s[0].lower()}": [f"{s}{bone}"] for s in ("Left", "Right") for part, bone in (
        ("clavicle", "Shoulder"), ("upperarm", "Arm"), ("forearm", "ForeArm"), ("hand", "Hand"),
        ("thigh", "UpLeg"), ("calf", "Leg"), ("foot", "Foot"), ("toe", "ToeBase"))},
}

# --- CMU 3dsMax, bones of cmu/131_01_start_walk_stop_metres.bvh
CMU_MAX = ("Hips LHipJoint LeftHip LeftKnee LeftAnkle LeftToe RHipJoint RightHip RightKnee RightAnkle RightToe "
           "lowerback Chest Chest2 lowerneck Neck Head LeftCollar LeftShoulder LeftElbow LeftWrist lhand LFingers "
           "LThumb RightCollar RightShoulder RightElbow RightWrist rhand RFingers RThumb").split()
CMU_MAX_EXPECTED = {
    "pelvis": ["Hips", "LHipJoint", "RHipJoint"], "lumbar": ["lowerback"], "thoracic": ["Chest", "Chest2"],
    "neck": ["lowerneck", "Neck"], "head": ["Head"],
    "hand_l": ["LeftWrist", "lhand"], "hand_r": ["RightWrist", "rhand"],
    **{f"{part}_{s[0].lower()}": [f"{s}{bone}"] for s in ("Left", "Right") for part, bone in (
        ("clavicle", "Collar"), ("upperarm", "Shoulder"), ("forearm", "Elbow"),
        ("thigh", "Hip"), ("calf", "Knee"), ("foot", "Ankle"), ("toe", "Toe"))},
}

# --- Daz / Poser, bones of cmu/08_01_walk_daz.bvh (eyes and fingers, no toes)
DAZ = ("hip abdomen chest neck head leftEye rightEye rCollar rShldr rForeArm rHand rThumb1 rThumb2 rIndex1 "
       "rIndex2 rMid1 rMid2 rRing1 rRing2 rPinky1 rPinky2 lCollar lShldr lForeArm lHand lThumb1 lThumb2 lIndex1 "
       "lIndex2 lMid1 lMid2 lRing1 lRing2 lPinky1 lPinky2 rButtock rThigh rShin rFoot lButtock lThigh lShin "
       "lFoot").split()
DAZ_EXPECTED = {
    "pelvis": ["hip", "rButtock", "lButtock"], "lumbar": ["abdomen"], "thoracic": ["chest"], "neck": ["neck"],
    "head": ["head"],
    **{f"{part}_{s}": [f"{s}{bone}"] for s in "lr" for part, bone in (
        ("clavicle", "Collar"), ("upperarm", "Shldr"), ("forearm", "ForeArm"), ("hand", "Hand"),
        ("thigh", "Thigh"), ("calf", "Shin"), ("foot", "Foot"))},
}
# Poser figures with two abdomen / chest / neck bones and toes
POSER = ["hip", "abdomen", "abdomen2", "chest", "chest2", "neck", "neck2", "head", "lEye", "rEye"] + \
    [n for s in "lr" for n in (f"{s}Collar", f"{s}Shldr", f"{s}ForeArm", f"{s}Hand", f"{s}Thumb1", f"{s}Index1",
                               f"{s}Index2", f"{s}Buttock", f"{s}Thigh", f"{s}Shin", f"{s}Foot", f"{s}Toe")]
POSER_EXPECTED = {**DAZ_EXPECTED, "pelvis": ["hip", "lButtock", "rButtock"], "lumbar": ["abdomen", "abdomen2"],
                  "thoracic": ["chest", "chest2"], "neck": ["neck", "neck2"], "toe_l": ["lToe"], "toe_r": ["rToe"]}

# --- ACCAD MotionBuilder, bones of accad/Male1_B3_Walk.bvh
ACCAD = ("Hips ToSpine Spine Spine1 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand RightShoulder RightArm "
         "RightForeArm RightHand LeftUpLeg LeftLeg LeftFoot LeftToeBase RightUpLeg RightLeg RightFoot "
         "RightToeBase").split()
ACCAD_EXPECTED = {**CMU_MB_EXPECTED, "pelvis": ["Hips"], "lumbar": ["ToSpine", "Spine"], "thoracic": ["Spine1"],
                  "neck": ["Neck"]}

# --- Mixamo (FBX import), with fingers, eyes and end bones
MIXAMO_BASE = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End", "LeftEye", "RightEye"] + [
    n for s in ("Left", "Right") for n in (
        [f"{s}Shoulder", f"{s}Arm", f"{s}ForeArm", f"{s}Hand"]
        + [f"{s}Hand{f}{i}" for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for i in range(1, 5)]
        + [f"{s}UpLeg", f"{s}Leg", f"{s}Foot", f"{s}ToeBase", f"{s}Toe_End"])]
MIXAMO_EXPECTED = {**CMU_MB_EXPECTED, "pelvis": ["Hips"], "lumbar": ["Spine"], "thoracic": ["Spine1", "Spine2"],
                   "neck": ["Neck"]}


def prefixed(names, prefix):
    return [prefix + n for n in names]


def prefixed_expected(expected, prefix):
    return {cls: [prefix + b for b in bones] for cls, bones in expected.items()}


# --- Rigify deform bones (DEF-), with twist segments, fingers, pelvis helpers, breasts and face bits
def rigify(prefix, twist=True):
    names = [f"{prefix}spine"] + [f"{prefix}spine.{i:03d}" for i in range(1, 7)]
    names += [f"{prefix}{n}" for n in ("jaw", "tongue", "eye.L", "eye.R", "ear.L", "ear.R")]
    for s in ("L", "R"):
        names += [f"{prefix}pelvis.{s}", f"{prefix}breast.{s}", f"{prefix}shoulder.{s}",
                  f"{prefix}upper_arm.{s}"] + ([f"{prefix}upper_arm.{s}.001"] if twist else []) + \
                 [f"{prefix}forearm.{s}"] + ([f"{prefix}forearm.{s}.001"] if twist else []) + \
                 [f"{prefix}hand.{s}", f"{prefix}palm.01.{s}", f"{prefix}thumb.01.{s}", f"{prefix}f_index.01.{s}",
                  f"{prefix}f_index.02.{s}", f"{prefix}f_pinky.01.{s}",
                  f"{prefix}thigh.{s}"] + ([f"{prefix}thigh.{s}.001"] if twist else []) + \
                 [f"{prefix}shin.{s}"] + ([f"{prefix}shin.{s}.001"] if twist else []) + \
                 [f"{prefix}foot.{s}", f"{prefix}toe.{s}"] + ([] if twist else [f"{prefix}heel.02.{s}"])
    return names


def rigify_expected(prefix, twist=True):
    extra = ".001"
    out = {"pelvis": [f"{prefix}spine"], "lumbar": [f"{prefix}spine.001"],
           "thoracic": [f"{prefix}spine.002", f"{prefix}spine.003"],
           "neck": [f"{prefix}spine.004", f"{prefix}spine.005"], "head": [f"{prefix}spine.006"]}
    for s in ("L", "R"):
        side = s.lower()
        out[f"clavicle_{side}"] = [f"{prefix}shoulder.{s}"]
        for part, bone in (("upperarm", "upper_arm"), ("forearm", "forearm"), ("thigh", "thigh"), ("calf", "shin")):
            out[f"{part}_{side}"] = [f"{prefix}{bone}.{s}"] + ([f"{prefix}{bone}.{s}{extra}"] if twist else [])
        out[f"hand_{side}"] = [f"{prefix}hand.{s}"]
        out[f"foot_{side}"] = [f"{prefix}foot.{s}"]
        out[f"toe_{side}"] = [f"{prefix}toe.{s}"]
    return out


# A generated Rigify rig holds the deform bones, the ORG- copies, MCH- helpers and the controls
# (some controls carry the bare metarig names, e.g. "shoulder.L"); the deform bones are the body.
RIGIFY_GENERATED = ["root", "torso", "hips", "chest", "neck", "head", "tweak_spine", "tweak_spine.001"] + \
    rigify("ORG-", twist=False) + rigify("DEF-") + \
    [n for s in ("L", "R") for n in (
        f"shoulder.{s}", f"upper_arm_fk.{s}", f"forearm_fk.{s}", f"hand_fk.{s}", f"upper_arm_ik.{s}", f"hand_ik.{s}",
        f"upper_arm_tweak.{s}", f"thigh_fk.{s}", f"shin_fk.{s}", f"foot_fk.{s}", f"toe_fk.{s}", f"thigh_ik.{s}",
        f"foot_ik.{s}", f"toe_ik.{s}", f"foot_heel_ik.{s}", f"MCH-shoulder_follow.{s}", f"MCH-upper_arm_ik.{s}",
        f"MCH-thigh_parent.{s}", f"MCH-foot_fk.{s}")]


# --- Unreal Engine mannequins: root above the pelvis, twist and IK bones, fingers
def unreal(version):
    spine = [f"spine_0{i}" for i in range(1, 4 if version == 4 else 6)]
    neck = ["neck_01"] if version == 4 else ["neck_01", "neck_02"]
    names = ["root", "pelvis"] + spine + neck + ["head"]
    for s in "lr":
        fingers = [f"{f}_0{i}_{s}" for f in ("thumb", "index", "middle", "ring", "pinky") for i in (1, 2, 3)]
        if version == 5:
            fingers += [f"{f}_metacarpal_{s}" for f in ("index", "middle", "ring", "pinky")]
        twists = [f"upperarm_twist_01_{s}", f"lowerarm_twist_01_{s}", f"thigh_twist_01_{s}", f"calf_twist_01_{s}"]
        if version == 5:
            twists += [f"upperarm_twist_02_{s}", f"lowerarm_twist_02_{s}", f"thigh_twist_02_{s}",
                       f"calf_twist_02_{s}", f"upperarm_correctiveRoot_{s}"]
        names += [f"clavicle_{s}", f"upperarm_{s}", f"lowerarm_{s}", f"hand_{s}"] + fingers + twists + \
                 [f"thigh_{s}", f"calf_{s}", f"foot_{s}", f"ball_{s}"]
    names += ["ik_foot_root", "ik_foot_l", "ik_foot_r", "ik_hand_root", "ik_hand_gun", "ik_hand_l", "ik_hand_r"]
    return names


def unreal_expected(version):
    out = {"pelvis": ["pelvis"], "lumbar": ["spine_01", "spine_02"],
           "thoracic": ["spine_03"] if version == 4 else ["spine_03", "spine_04", "spine_05"],
           "neck": ["neck_01"] if version == 4 else ["neck_01", "neck_02"], "head": ["head"]}
    for s in "lr":
        out.update({f"clavicle_{s}": [f"clavicle_{s}"], f"upperarm_{s}": [f"upperarm_{s}"],
                    f"forearm_{s}": [f"lowerarm_{s}"], f"hand_{s}": [f"hand_{s}"], f"thigh_{s}": [f"thigh_{s}"],
                    f"calf_{s}": [f"calf_{s}"], f"foot_{s}": [f"foot_{s}"], f"toe_{s}": [f"ball_{s}"]})
    return out


# --- VRoid Studio (J_Bip_*), with J_Adj / J_Sec secondary bones, and the VRM 1.0 humanoid names
VROID = ["Root", "J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest", "J_Bip_C_Neck",
         "J_Bip_C_Head", "J_Adj_L_FaceEye", "J_Adj_R_FaceEye", "J_Sec_Hair1_01", "J_Sec_Hair2_01"] + [
    n for s in "LR" for n in (
        [f"J_Bip_{s}_Shoulder", f"J_Bip_{s}_UpperArm", f"J_Bip_{s}_LowerArm", f"J_Bip_{s}_Hand"]
        + [f"J_Bip_{s}_{f}{i}" for f in ("Thumb", "Index", "Middle", "Ring", "Little") for i in (1, 2, 3)]
        + [f"J_Sec_{s}_Bust1", f"J_Bip_{s}_UpperLeg", f"J_Bip_{s}_LowerLeg", f"J_Bip_{s}_Foot",
           f"J_Bip_{s}_ToeBase", f"J_Sec_{s}_SkirtBack0_01"])]
VROID_EXPECTED = {"pelvis": ["J_Bip_C_Hips"], "lumbar": ["J_Bip_C_Spine"],
                  "thoracic": ["J_Bip_C_Chest", "J_Bip_C_UpperChest"], "neck": ["J_Bip_C_Neck"],
                  "head": ["J_Bip_C_Head"],
                  **{f"{part}_{s.lower()}": [f"J_Bip_{s}_{bone}"] for s in "LR" for part, bone in (
                      ("clavicle", "Shoulder"), ("upperarm", "UpperArm"), ("forearm", "LowerArm"),
                      ("hand", "Hand"), ("thigh", "UpperLeg"), ("calf", "LowerLeg"), ("foot", "Foot"),
                      ("toe", "ToeBase"))}}
VRM_SPEC = ["hips", "spine", "chest", "upperChest", "neck", "head", "leftEye", "rightEye", "jaw"] + [
    n for s in ("left", "right") for n in (
        [f"{s}Shoulder", f"{s}UpperArm", f"{s}LowerArm", f"{s}Hand", f"{s}ThumbMetacarpal", f"{s}ThumbProximal",
         f"{s}ThumbDistal"] + [f"{s}{f}{j}" for f in ("Index", "Middle", "Ring", "Little")
                               for j in ("Proximal", "Intermediate", "Distal")]
        + [f"{s}UpperLeg", f"{s}LowerLeg", f"{s}Foot", f"{s}Toes"])]
VRM_SPEC_EXPECTED = {"pelvis": ["hips"], "lumbar": ["spine"], "thoracic": ["chest", "upperChest"],
                     "neck": ["neck"], "head": ["head"],
                     **{f"{part}_{s[0]}": [f"{s}{bone}"] for s in ("left", "right") for part, bone in (
                         ("clavicle", "Shoulder"), ("upperarm", "UpperArm"), ("forearm", "LowerArm"),
                         ("hand", "Hand"), ("thigh", "UpperLeg"), ("calf", "LowerLeg"), ("foot", "Foot"),
                         ("toe", "Toes"))}}

RIGS = {
    "cmu-motionbuilder": (CMU_MB, "cmu_motionbuilder", CMU_MB_EXPECTED),
    "cmu-3dsmax": (CMU_MAX, "cmu_3dsmax", CMU_MAX_EXPECTED),
    "daz": (DAZ, "daz_poser", DAZ_EXPECTED),
    "poser-toes": (POSER, "daz_poser", POSER_EXPECTED),
    "accad": (ACCAD, "accad_motionbuilder", ACCAD_EXPECTED),
    "mixamo": (prefixed(MIXAMO_BASE, "mixamorig:"), "mixamo", prefixed_expected(MIXAMO_EXPECTED, "mixamorig:")),
    "mixamo12": (prefixed(MIXAMO_BASE, "mixamorig12:"), "mixamo",
                 prefixed_expected(MIXAMO_EXPECTED, "mixamorig12:")),
    "rigify-def": (rigify("DEF-"), "rigify", rigify_expected("DEF-")),
    "rigify-org": (rigify("ORG-", twist=False), "rigify", rigify_expected("ORG-", twist=False)),
    "rigify-generated": (RIGIFY_GENERATED, "rigify", rigify_expected("DEF-")),
    "ue4": (unreal(4), "unreal_mannequin", unreal_expected(4)),
    "ue5": (unreal(5), "unreal_mannequin", unreal_expected(5)),
    "vroid": (VROID, "vrm_humanoid", VROID_EXPECTED),
    "vrm-spec": (VRM_SPEC, "vrm_humanoid", VRM_SPEC_EXPECTED),
}


def classes_of(bone_map):
    out = {}
    for bone, cls in bone_map.bone_class.items():
        out.setdefault(cls, []).append(bone)
    return out


@pytest.mark.parametrize("rig", list(RIGS))
def test_each_rig_is_detected_and_fully_mapped(rig):
    names, scheme, expected = RIGS[rig]
    assert set(PART_NAMES) <= set(expected)  # the expectation itself covers all 16 parts
    assert all(b in names for bones in expected.values() for b in bones)
    bone_map = map_bones(names)
    assert bone_map.scheme == scheme
    got = classes_of(bone_map)
    for cls in expected:
        assert sorted(got.get(cls, [])) == sorted(expected[cls]), cls
    assert set(got) == set(expected)  # nothing else (fingers, twist, IK, eyes ...) is mapped
    for part in PART_NAMES:
        assert bone_map.bones_of(part), part
    # the mapped bones come in armature order
    assert list(bone_map.bone_class) == [n for n in names if n in bone_map.bone_class]


def test_every_scheme_in_the_tables_has_a_rig_here():
    assert {scheme for _, scheme, _ in RIGS.values()} == set(schemes())


def test_every_table_maps_all_16_parts_and_only_known_classes():
    for name, scheme in schemes().items():
        assert set(PART_NAMES) <= set(scheme["bones"].values()), name
        assert set(scheme["bones"].values()) <= set(CLASSES), name
        assert scheme["description"]


def test_matching_is_case_insensitive_and_ignores_a_namespace():
    names = [n.upper() for n in CMU_MB]
    assert classes_of(map_bones(names))["thoracic"] == ["SPINE", "SPINE1"]
    names = ["Take001:" + n for n in CMU_MB]
    bone_map = map_bones(names)
    assert bone_map.scheme == "cmu_motionbuilder"
    assert bone_map.bones_of("hand_l") == ["Take001:LeftHand"]
    assert map_bones(["MIXAMORIG:" + n for n in MIXAMO_BASE]).scheme == "mixamo"


def test_a_scheme_can_be_forced():
    # the CMU file read with the ACCAD table: Spine is lumbar there
    bone_map = map_bones(CMU_MB, scheme="accad_motionbuilder")
    assert bone_map.scheme == "accad_motionbuilder"
    assert bone_map.bones_of("lumbar") == ["Spine"] and bone_map.bones_of("thoracic") == ["Spine1"]


def test_override_replaces_a_parts_bones():
    bone_map = map_bones(CMU_MB, override={"thoracic": ["Spine1"]})
    assert bone_map.bones_of("thoracic") == ["Spine1"]
    assert "Spine" not in bone_map.bone_class  # unmapped now: it becomes a massless link
    # a bone taken from another part leaves that part
    bone_map = map_bones(CMU_MB, override={"lumbar": ["LowerBack", "Spine"]})
    assert bone_map.bones_of("lumbar") == ["LowerBack", "Spine"] and bone_map.bones_of("thoracic") == ["Spine1"]
    # a single name as a string; a finger bone made the hand
    bone_map = map_bones(CMU_MB, override={"hand_l": "LeftFingerBase"})
    assert bone_map.bones_of("hand_l") == ["LeftFingerBase"]
    assert "LeftHand" not in bone_map.bone_class
    # a link class can be unmapped with an empty list
    bone_map = map_bones(CMU_MB, override={"toe_l": []})
    assert bone_map.bones_of("toe_l") == [] and "LeftToeBase" not in bone_map.bone_class
    assert bone_map.bones_of("toe_r") == ["RightToeBase"]


def test_override_completes_a_rig_no_scheme_knows():
    names = ["pelvis_bone", "belly", "ribs", "skull"] + [f"{p}.{s}" for p in ("arm", "elbow", "paw", "leg", "shin",
                                                                              "hoof") for s in "lr"]
    override = {"pelvis": "pelvis_bone", "lumbar": "belly", "thoracic": "ribs", "head": "skull"}
    for s in "lr":
        override.update({f"upperarm_{s}": f"arm.{s}", f"forearm_{s}": f"elbow.{s}", f"hand_{s}": f"paw.{s}",
                         f"thigh_{s}": f"leg.{s}", f"calf_{s}": f"shin.{s}", f"foot_{s}": f"hoof.{s}"})
    bone_map = map_bones(names, override=override)
    assert {cls for cls in bone_map.bone_class.values()} == set(PART_NAMES)
    assert bone_map.bones_of("hand_r") == ["paw.r"]


def parts_in_message(message):
    listed = message.split("part(s) ", 1)[1].split(" (", 1)[0]
    return [p.strip() for p in listed.split(",")]


def test_missing_parts_are_all_listed_and_only_them():
    names = [n for n in CMU_MB if not n.startswith(("LeftArm", "LeftForeArm", "LeftHand", "LeftFinger", "LThumb",
                                                    "RightFoot", "RightToe"))]
    with pytest.raises(MappingError) as error:
        map_bones(names)
    message = str(error.value)
    assert sorted(parts_in_message(message)) == sorted(["upperarm_l", "forearm_l", "hand_l", "foot_r"])
    assert "cmu_motionbuilder" in message and "--map" in message
    # unmapping a part by override is reported the same way
    with pytest.raises(MappingError) as error:
        map_bones(CMU_MB, override={"head": []})
    assert parts_in_message(str(error.value)) == ["head"]


def test_nothing_recognised_lists_all_16_parts():
    with pytest.raises(MappingError) as error:
        map_bones(["Bone", "Bone.001", "Bone.002"])
    assert sorted(parts_in_message(str(error.value))) == sorted(PART_NAMES)


def test_unknown_scheme_is_refused_and_the_known_ones_listed():
    with pytest.raises(MappingError) as error:
        map_bones(CMU_MB, scheme="biped_3dsmax")
    message = str(error.value)
    assert "unknown bone naming scheme 'biped_3dsmax'" in message
    for scheme in schemes():
        assert scheme in message


def test_override_with_a_bone_not_in_the_armature_is_refused():
    with pytest.raises(MappingError, match="bone\\(s\\) LeftWrist, lhand given for hand_l are not in the armature"):
        map_bones(CMU_MB, override={"hand_l": ["LeftWrist", "lhand"]})
    with pytest.raises(MappingError, match="not in the armature"):
        map_bones(CMU_MB, override={"hand_l": ["lefthand"]})  # bone names in overrides are exact


def test_override_with_an_unknown_part_is_refused():
    with pytest.raises(MappingError, match="unknown part 'wrist_l'"):
        map_bones(CMU_MB, override={"wrist_l": ["LeftHand"]})


def test_parse_map_arguments():
    assert parse_map_arguments(["hand_l=LeftWrist", "hand_l=lhand", " thigh_r = Right Hip "]) == \
        {"hand_l": ["LeftWrist", "lhand"], "thigh_r": ["Right Hip"]}
    assert parse_map_arguments(["head=mixamorig:Head"]) == {"head": ["mixamorig:Head"]}
    assert parse_map_arguments(["neck=a=b"]) == {"neck": ["a=b"]}  # only the first '=' splits
    assert parse_map_arguments(None) == {} and parse_map_arguments([]) == {}
    for bad in ("hand_l", "=LeftHand", "hand_l=", ""):
        with pytest.raises(MappingError, match="--map takes PART=BONE"):
            parse_map_arguments([bad])
    override = parse_map_arguments(["thoracic=Spine1"])
    assert map_bones(CMU_MB, override=override).bones_of("thoracic") == ["Spine1"]
