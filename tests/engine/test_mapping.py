"""Bone mapping: every naming scheme's rig, the same rigs by structure alone, nameless rigs, extra
bones, Y-up, any bone order, sides, overrides, map files, and the skeletons that are refused.

The rigs are the corpus of tests/engine/rigs.py (hierarchies and rest offsets written there, with
the classes each scheme gives its bones).
"""
import time

import numpy as np
import pytest
from rigs import LAYOUTS, SCHEME_OF, Y_UP, build, nameless, quadruped, reorder, rigify_generated, rotate, snake
from skeletons import make_skeleton, rotation_x

from assimilate.engine.mapping import (CLASSES, MAP_FORMAT, BoneMap, MappingError, bone_map_from_json, map_bones,
                                       parse_map_arguments, present_override, read_map_file, schemes, write_map_file)
from assimilate.engine.parts import PART_NAMES
from assimilate.engine.run import one_sided_note
from assimilate.engine.structure import name_side, name_tokens


def sorted_classes(bone_map):
    return {cls: sorted(bones) for cls, bones in bone_map.classes().items()}


def expected_of(rig):
    return {cls: sorted(bones) for cls, bones in rig.expected.items()}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_each_schemes_rig_maps_by_its_names(layout):
    rig = build(LAYOUTS[layout])
    assert set(PART_NAMES) <= set(rig.expected)  # the expectation covers all 16 parts
    bone_map = map_bones(rig.skeleton())
    assert bone_map.scheme == SCHEME_OF[layout]
    assert sorted_classes(bone_map) == expected_of(rig)  # fingers, twist, IK, face, hair ... are not mapped
    assert set(bone_map.found_by.values()) == {f"table:{SCHEME_OF[layout]}"}
    names = [b[0] for b in rig.bones]
    assert list(bone_map.bone_class) == [n for n in names if n in bone_map.bone_class]  # armature order


def test_every_scheme_in_the_tables_has_a_rig_here():
    assert set(SCHEME_OF.values()) | {"rigify_fk"} == set(schemes())


def test_every_table_maps_all_16_parts_and_only_known_classes():
    for name, scheme in schemes().items():
        assert set(PART_NAMES) <= set(scheme["bones"].values()), name
        assert set(scheme["bones"].values()) <= set(CLASSES), name
        assert scheme["description"]


# Where a scheme's names and the structure disagree, and why (the structure's bones are the hand too).
STRUCTURE_DIFFERS = {
    # the 3dsMax rig's table counts the palm (lhand) in the hand; the structure ends the hand at the
    # wrist bone, where the thumb branches off (as the CMU MotionBuilder table does with its hand)
    "cmu_3dsmax": {"hand_l": ["LeftWrist"], "hand_r": ["RightWrist"]},
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_each_schemes_rig_maps_the_same_by_structure_alone(layout):
    rig = build(LAYOUTS[layout])
    bone_map = map_bones(rig.skeleton(), scheme="structure")
    assert bone_map.scheme == "structure" and set(bone_map.found_by.values()) == {"structure"}
    assert sorted_classes(bone_map) == {**expected_of(rig), **STRUCTURE_DIFFERS.get(layout, {})}


NAMELESS = {
    "T-pose": {}, "A-pose": {"arms": "A"}, "arms down": {"arms": "down"}, "no clavicles": {"clavicle": ()},
    "arms down, forearm as long as the upper arm": {"arms": "down", "forearm_length": 0.30},
    "no neck bone": {"neck": ()}, "two clavicle bones": {"clavicle": ("c{s}", "k{s}")},
    "five spine bones": {"spine": (("a", 0.99), ("b", 1.06), ("c", 1.14), ("d", 1.24), ("e", 1.34)), "lumbar": 2},
    "twist, fingers, roots": {
        "thigh": ("a{s}", "b{s}"), "calf": ("c{s}", "d{s}"), "upperarm": ("e{s}", "f{s}"), "forearm": ("g{s}", "h{s}"),
        "twist": {"thigh": ("t1{s}",), "upperarm": ("t2{s}", "t3{s}"), "forearm": ("t4{s}",)},
        "fingers": (("f1{s}", "f2{s}", "f3{s}"), ("g1{s}", "g2{s}", "g3{s}"), ("h1{s}", "h2{s}")), "thumb": "th{s}",
        "toe_end": "te{s}", "head_end": "he", "face": ("eye_a", "eye_b", "jaw"), "root": ("r1", "r2", "r3")},
    "IK targets, poles and a prop": {"root": ("r",), "extras": (
        ("foot_ik_a", "r", (0.09, 0.02, 0.08), (0.09, -0.1, 0.08)), ("foot_ik_b", "r", (-0.09, 0.02, 0.08),
                                                                     (-0.09, -0.1, 0.08)),
        ("pole_a", "Hips", (0.09, -0.6, 0.5), (0.09, -0.65, 0.5)), ("pole_b", "Hips", (-0.09, -0.6, 0.5),
                                                                    (-0.09, -0.65, 0.5)),
        ("sword", "RightHand", (-0.72, 0.0, 1.42), (-0.72, -0.9, 1.42)))},
}


@pytest.mark.parametrize("case", list(NAMELESS))
def test_nameless_rigs_map_by_structure(case):
    rig = nameless(**NAMELESS[case])
    bone_map = map_bones(rig.skeleton())
    assert bone_map.scheme == "structure"
    assert sorted_classes(bone_map) == expected_of(rig)


@pytest.mark.parametrize("seed", range(4))
def test_any_bone_order_maps_the_same(seed):
    rig = nameless(**NAMELESS["twist, fingers, roots"])
    assert sorted_classes(map_bones(rig.skeleton(order=seed))) == expected_of(rig)
    assert [b[0] for b in reorder(rig.bones, seed)] != [b[0] for b in rig.bones]  # really another order


@pytest.mark.parametrize("how", ["Y-up rest in world", "Y-up armature, Z-up object", "centimetres", "inches"])
def test_up_axis_and_units_do_not_change_the_mapping(how):
    rig = nameless(arms="A")
    bones, options = rig.bones, {}
    if how == "Y-up rest in world":
        bones = rotate(bones, Y_UP)
    elif how == "Y-up armature, Z-up object":
        options = {"object_matrix": rotation_x(np.pi / 2)}
    else:
        options = {"unit": 0.01 if how == "centimetres" else 0.0254}
    assert sorted_classes(map_bones(make_skeleton(bones, **options))) == expected_of(rig)


def test_left_and_right_come_from_the_names_where_they_say_so():
    # the rig's names say Left on the figure's right (a mirrored capture): the names win
    rig = build(LAYOUTS["unity_humanoid_left"])
    swapped = [(n.replace("Left", "Tmp").replace("Right", "Left").replace("Tmp", "Right"),
                p and p.replace("Left", "Tmp").replace("Right", "Left").replace("Tmp", "Right"), h, t)
               for n, p, h, t in rig.bones]
    bone_map = map_bones(make_skeleton(swapped), scheme="structure")
    assert bone_map.bones_of("hand_l") == ["LeftHand"] and bone_map.bones_of("thigh_r") == ["RightUpperLeg"]


def test_left_and_right_come_from_the_facing_when_the_names_do_not_say():
    rig = nameless()
    left_hand = rig.expected["hand_l"]
    # turned to face +Y: the same bones are still the figure's left (up x forward)
    turned = rotate(rig.bones, [[-1, 0, 0], [0, -1, 0], [0, 0, 1]])
    assert map_bones(make_skeleton(turned)).bones_of("hand_l") == left_hand
    # mirrored (x -> -x, still facing -Y): now they are its right
    mirrored = rotate(rig.bones, [[-1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert map_bones(make_skeleton(mirrored)).bones_of("hand_r") == left_hand


@pytest.mark.parametrize("name, side", [("LeftUpLeg", "l"), ("RHipJoint", "r"), ("lShin", "l"), ("r_thigh", "r"),
                                        ("CC_Base_L_Thigh", "l"), ("thigh.L.001", "l"), ("upperarm_r", "r"),
                                        ("UpperArm_L", "l"), ("leftUpperLeg", "l"), ("J_Bip_R_Foot", "r"),
                                        ("LowerBack", None), ("lowerneck", None), ("spine_L1", None),
                                        ("Bone.001", None), ("lhand", None)])
def test_the_side_a_name_says(name, side):
    assert name_side(name) == side


def test_names_split_into_words():
    assert name_tokens("LHipJoint") == ["l", "hip", "joint"]
    assert name_tokens("mixamorig:LeftForeArm") == ["mixamorig", "left", "fore", "arm"]
    assert name_tokens("CC_Base_R_UpperarmTwist01") == ["cc", "base", "r", "upperarm", "twist01"]


def test_a_table_whose_bones_are_not_a_humanoid_tree_gives_way_to_the_structure():
    # CMU names, but the arms hang from the hips and the legs are named as arms: the names lie
    rig = build(LAYOUTS["cmu_motionbuilder"])
    swap = {"LeftUpLeg": "LeftArm", "LeftArm": "LeftUpLeg", "RightUpLeg": "RightArm", "RightArm": "RightUpLeg"}
    bones = [(swap.get(n, n), swap.get(p, p), h, t) for n, p, h, t in rig.bones]
    bone_map = map_bones(make_skeleton(bones))
    assert bone_map.scheme == "structure"
    assert bone_map.bones_of("thigh_l") == ["LeftArm"] and bone_map.bones_of("upperarm_l") == ["LeftUpLeg"]


def test_a_generated_rigify_rig_maps_its_fk_controls_through_the_helper_bones():
    bones, fk = rigify_generated()
    skeleton = make_skeleton(bones)
    bone_map = map_bones(skeleton)
    assert bone_map.scheme == "rigify_fk" and sorted_classes(bone_map) == {c: sorted(b) for c, b in fk.items()}
    # its DEF- bones match the rigify table too, but do not hang from one pelvis: refused when asked for
    with pytest.raises(MappingError, match="the rigify bones do not form a humanoid body: DEF-.* is not below the "
                                           "pelvis \\(DEF-spine\\)"):
        map_bones(skeleton, scheme="rigify")


def test_the_fk_controls_win_over_deform_bones_that_form_a_body_too():
    # FK controls beside a complete DEF- tree (a deform skeleton kept for export): both tables name
    # every part; the DEF- table matches more bones, the controls are what an animator keys
    controls, fk = rigify_generated()
    bones = [b for b in controls if not b[0].startswith("DEF-")] + build(LAYOUTS["rigify"]).bones
    skeleton = make_skeleton(bones)
    assert map_bones(skeleton, scheme="rigify").scheme == "rigify"  # a humanoid tree of its own
    bone_map = map_bones(skeleton)
    assert bone_map.scheme == "rigify_fk" and sorted_classes(bone_map) == {c: sorted(b) for c, b in fk.items()}


def test_mapping_a_700_bone_rig_takes_well_under_50_ms():
    bones, _ = rigify_generated()
    face = []
    for i in range(640):  # a face rig: chains of small bones on the head
        parent = "head" if i % 8 == 0 else face[-1][0]
        x = 0.001 * (i % 80) - 0.04
        face.append((f"face_{i}", parent, (x, -0.08, 1.6 + 0.0001 * i), (x, -0.09, 1.6 + 0.0001 * i)))
    skeleton = make_skeleton(bones + face)
    assert len(skeleton.names) > 700
    for scheme in (None, "structure"):
        best = min(_seconds(lambda scheme=scheme: map_bones(skeleton, scheme=scheme)) for _ in range(5))
        assert best < 0.05, (scheme, best)


def _seconds(call):
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


# --- refusals

def parts_in_message(message):
    listed = message.split("part(s) ", 1)[1].split(": ", 1)[0]
    return [p.strip() for p in listed.split(",")]


@pytest.mark.parametrize("bones, why", [
    (quadruped(), "four legs, not a humanoid"),
    (snake(), "no two leg chains below a common pelvis"),
    ([b for b in nameless().bones if b[0] not in nameless().expected["upperarm_l"] + nameless().expected["forearm_l"]
      + nameless().expected["hand_l"]], "no two arm chains branching from a spine"),
    (nameless(spine=(("one", 1.0),)).bones, "1 spine bone\\(s\\) between the pelvis and the arms"),
], ids=["quadruped", "snake", "one arm", "one spine bone"])
def test_a_skeleton_that_is_not_humanoid_is_refused_saying_why(bones, why):
    with pytest.raises(MappingError, match=why) as error:
        map_bones(make_skeleton(bones))
    assert "\n" not in str(error.value) and "--map" in str(error.value)


def test_a_part_mapped_on_one_side_only_is_named_in_a_note():
    # a helper bone from the right forearm, reaching past the hand (seen in a capture with damaged
    # helpers): the right arm is cut without a clavicle, the left with one
    lopsided = map_bones(nameless(extras=(("helper", "RightLowerArm", (-1.51, 0.0, 1.42), (-1.51, 0.0, 1.45)),)
                                  ).skeleton())
    assert lopsided.one_sided() == ["clavicle"]
    note = one_sided_note(lopsided, "the capture's")
    assert note.startswith("the capture's bone map has parts on one side only (clavicle: left only)")
    symmetric = map_bones(nameless().skeleton())
    assert symmetric.one_sided() == [] and one_sided_note(symmetric, "the capture's") is None


def test_missing_parts_are_all_listed_and_only_them():
    rig = build(LAYOUTS["cmu_motionbuilder"])
    gone = ("LeftArm", "LeftForeArm", "LeftHand", "LeftFinger", "LeftHandIndex", "LThumb", "RightFoot", "RightToe")
    bones = [b for b in rig.bones if not b[0].startswith(gone)]
    with pytest.raises(MappingError) as error:
        map_bones(make_skeleton(bones))
    message = str(error.value)
    assert sorted(parts_in_message(message)) == sorted(["upperarm_l", "forearm_l", "hand_l", "foot_r"])
    assert "closest naming scheme cmu_motionbuilder" in message and "no two arm chains" in message
    with pytest.raises(MappingError) as error:  # unmapping a part by override is reported the same way
        map_bones(rig.skeleton(), override={"head": []})
    assert parts_in_message(str(error.value)) == ["head"] and "unmapped by the override" in str(error.value)


def test_unknown_scheme_is_refused_and_the_known_ones_listed():
    with pytest.raises(MappingError) as error:
        map_bones(build(LAYOUTS["mixamo"]).skeleton(), scheme="biped_3dsmax")
    message = str(error.value)
    assert "unknown bone naming scheme 'biped_3dsmax'" in message
    for scheme in list(schemes()) + ["structure"]:
        assert scheme in message


def test_a_forced_scheme_uses_its_names_only():
    cmu = build(LAYOUTS["cmu_motionbuilder"]).skeleton()
    bone_map = map_bones(cmu, scheme="accad_motionbuilder")  # the CMU rig read with the ACCAD table
    assert bone_map.scheme == "accad_motionbuilder"
    assert bone_map.bones_of("lumbar") == ["Spine"] and bone_map.bones_of("thoracic") == ["Spine1"]
    with pytest.raises(MappingError, match="the rigify table names no bone of this armature"):
        map_bones(cmu, scheme="rigify")


def test_matching_is_case_insensitive_and_ignores_a_namespace():
    rig = build(LAYOUTS["cmu_motionbuilder"])
    upper = [(n.upper(), p and p.upper(), h, t) for n, p, h, t in rig.bones]
    assert map_bones(make_skeleton(upper)).bones_of("thoracic") == ["SPINE", "SPINE1"]
    spaced = [("Take001:" + n, p and "Take001:" + p, h, t) for n, p, h, t in rig.bones]
    bone_map = map_bones(make_skeleton(spaced))
    assert bone_map.scheme == "cmu_motionbuilder" and bone_map.bones_of("hand_l") == ["Take001:LeftHand"]
    numbered = [(n.replace("mixamorig:", "mixamorig12:"), p and p.replace("mixamorig:", "mixamorig12:"), h, t)
                for n, p, h, t in build(LAYOUTS["mixamo"]).bones]
    assert map_bones(make_skeleton(numbered)).scheme == "mixamo"


# --- overrides

CMU = build(LAYOUTS["cmu_motionbuilder"])


def test_override_replaces_a_parts_bones_and_says_so():
    bone_map = map_bones(CMU.skeleton(), override={"thoracic": ["Spine1"]})
    assert bone_map.bones_of("thoracic") == ["Spine1"] and "Spine" not in bone_map.bone_class
    assert bone_map.found_by["thoracic"] == "override" and bone_map.found_by["head"] == "table:cmu_motionbuilder"
    assert bone_map.describe() == "table cmu_motionbuilder; override for thoracic"
    # a bone taken from another part leaves that part
    bone_map = map_bones(CMU.skeleton(), override={"lumbar": ["LowerBack", "Spine"]})
    assert bone_map.bones_of("lumbar") == ["LowerBack", "Spine"] and bone_map.bones_of("thoracic") == ["Spine1"]
    # a single name as a string; a finger bone made the hand
    bone_map = map_bones(CMU.skeleton(), override={"hand_l": "LeftFingerBase"})
    assert bone_map.bones_of("hand_l") == ["LeftFingerBase"] and "LeftHand" not in bone_map.bone_class
    # a link class can be unmapped with an empty list
    bone_map = map_bones(CMU.skeleton(), override={"toe_l": []})
    assert bone_map.bones_of("toe_l") == [] and "toe_l" not in bone_map.found_by
    assert bone_map.bones_of("toe_r") == ["RightToeBase"]


def test_override_completes_what_neither_the_names_nor_the_structure_find():
    # a quadruped is refused, but mapped by hand it reads (the user says which bone is which)
    override = {"pelvis": "pelvis", "lumbar": "spine", "thoracic": "chest", "head": "head"}
    for s in "lr":
        S = s.upper()
        override.update({f"upperarm_{s}": f"shoulder.{S}", f"forearm_{s}": f"elbow.{S}", f"hand_{s}": f"forepaw.{S}",
                         f"thigh_{s}": f"hip.{S}", f"calf_{s}": f"hock.{S}", f"foot_{s}": f"hindpaw.{S}"})
    bone_map = map_bones(make_skeleton(quadruped()), override=override)
    assert set(PART_NAMES) <= set(bone_map.bone_class.values())
    assert {cls for cls, how in bone_map.found_by.items() if how == "override"} == set(override)
    assert bone_map.found_by["neck"] == "table:unity_humanoid"  # the names give what they can: its "neck"


def test_override_with_a_bone_not_in_the_armature_is_refused():
    with pytest.raises(MappingError, match="bone\\(s\\) LeftWrist, lhand given for hand_l are not in the armature"):
        map_bones(CMU.skeleton(), override={"hand_l": ["LeftWrist", "lhand"]})
    with pytest.raises(MappingError, match="not in the armature"):
        map_bones(CMU.skeleton(), override={"hand_l": ["lefthand"]})  # bone names in overrides are exact
    with pytest.raises(MappingError, match="unknown part 'wrist_l'"):
        map_bones(CMU.skeleton(), override={"wrist_l": ["LeftHand"]})


def test_a_folders_map_applies_to_each_clip_only_where_it_has_the_bones():
    given = {"thoracic": ["Chest", "Chest2"], "hand_l": ["LeftWrist", "lhand"], "head": ["Head"]}
    assert present_override(given, [b[0] for b in CMU.bones]) == {"head": ["Head"]}
    three = ["Hips", "Chest", "Chest2", "LeftWrist", "lhand", "Head"]
    assert present_override(given, three) == given
    assert present_override(given, three[:2] + three[3:]) == {**given, "thoracic": ["Chest"]}
    assert present_override({"head": "Head"}, ["Hips"]) == {} and present_override(None, three) == {}


def test_parse_map_arguments():
    assert parse_map_arguments(["hand_l=LeftWrist", "hand_l=lhand", " thigh_r = Right Hip "]) == \
        {"hand_l": ["LeftWrist", "lhand"], "thigh_r": ["Right Hip"]}
    assert parse_map_arguments(["head=mixamorig:Head"]) == {"head": ["mixamorig:Head"]}
    assert parse_map_arguments(["neck=a=b"]) == {"neck": ["a=b"]}  # only the first '=' splits
    assert parse_map_arguments(None) == {} and parse_map_arguments([]) == {}
    for bad in ("hand_l", "=LeftHand", "hand_l=", ""):
        with pytest.raises(MappingError, match="--map takes PART=BONE"):
            parse_map_arguments([bad])
    assert map_bones(CMU.skeleton(), override=parse_map_arguments(["thoracic=Spine1"])).bones_of("thoracic") == \
        ["Spine1"]


# --- map files

def test_a_bone_map_round_trips_through_its_map_file(tmp_path):
    bone_map = map_bones(CMU.skeleton(), override={"hand_l": "LeftFingerBase"})
    path = tmp_path / "walk.map.json"
    write_map_file(path, bone_map)
    back = read_map_file(path)
    assert back == bone_map and back.found_by["hand_l"] == "override"
    assert back.to_json()["format"] == MAP_FORMAT and list(path.parent.iterdir()) == [path]
    # used as an override, it maps the rig the same (every class now by override)
    again = map_bones(CMU.skeleton(), override=back.classes())
    assert again.bone_class == bone_map.bone_class and set(again.found_by.values()) == {"override"}


def test_a_hand_written_map_file_needs_only_the_bones():
    doc = {"format": MAP_FORMAT, "version": 1, "classes": {"thoracic": {"bones": ["Spine1"]}, "toe_l": {"bones": []}}}
    bone_map = bone_map_from_json(doc)
    assert bone_map == BoneMap("override", {"Spine1": "thoracic"}, {"thoracic": "override", "toe_l": "override"})
    assert bone_map.classes() == {"thoracic": ["Spine1"], "toe_l": []}


@pytest.mark.parametrize("doc, words", [
    ([], "must be a JSON object"),
    ({"format": MAP_FORMAT, "version": 2, "classes": {}}, "not a bone map"),
    ({"format": "preset", "version": 1, "classes": {}}, "not a bone map"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {}, "extra": 1}, "unknown key"),
    ({"format": MAP_FORMAT, "version": 1, "classes": []}, "'classes' must be an object"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {"wing_l": {"bones": ["a"]}}}, "unknown class 'wing_l'"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {"head": ["Head"]}}, "class head must be an object"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {"head": {"bones": "Head"}}}, "a list of bone names"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {"head": {"bones": ["Head"], "found_by": "magic"}}},
     "'found_by' must be"),
    ({"format": MAP_FORMAT, "version": 1, "classes": {"head": {"bones": ["X"]}, "neck": {"bones": ["X"]}}},
     "given for both head and neck"),
], ids=["array", "version", "format", "key", "classes", "class", "entry", "bones", "found_by", "twice"])
def test_a_bad_map_document_is_refused_in_one_line(doc, words):
    with pytest.raises(MappingError, match=words) as error:
        bone_map_from_json(doc, origin="clip.map.json")
    assert str(error.value).startswith("clip.map.json: ") and "\n" not in str(error.value)


def test_a_map_file_that_is_not_json_is_refused_in_one_line(tmp_path):
    path = tmp_path / "walk.map.json"
    path.write_text("{'head': 'Head'}")
    with pytest.raises(MappingError, match="walk.map.json: not a readable JSON bone map"):
        read_map_file(path)


def test_a_huge_map_file_is_refused_in_one_line_before_it_is_read(tmp_path):
    from assimilate.engine.mapping import MAX_MAP_BYTES
    path = tmp_path / "huge.map.json"
    path.write_text('{"format": "assimilate-bone-map", "version": 1, "classes": {}, "pad": "'
                    + "x" * MAX_MAP_BYTES + '"}')
    with pytest.raises(MappingError, match="huge.map.json: .* bytes is too big for a bone map"):
        read_map_file(path)
