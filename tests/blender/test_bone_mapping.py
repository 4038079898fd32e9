"""Skeletons through Blender: the real clips map and read their units as before this mapping, BVH
files of the corpus's rigs (written here) through Blender's importer, map files and a folder of
mixed rigs, and Rigify's metarig and generated rig."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import MOCAP_ROOTS, REPO  # noqa: E402

sys.path.insert(0, str(REPO / "tests" / "engine"))  # the corpus of rigs written for the engine tests
from rigs import LAYOUTS, build, nameless  # noqa: E402

from assimilate.blender.armature_data import animation_from_action, skeleton_from_armature  # noqa: E402
from assimilate.blender.bvh import new_empty_scene  # noqa: E402
from assimilate.blender.clips import analyse_bvh, import_clip  # noqa: E402
from assimilate.engine.options import AnalysisOptions  # noqa: E402
from assimilate.blender.library import stale_files  # noqa: E402
from assimilate.engine.body import detect_unit_scale  # noqa: E402
from assimilate.engine.mapping import MappingError, map_bones  # noqa: E402
from assimilate.engine.parts import standard_preset  # noqa: E402


def run(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "assimilate", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


# --- the real clips: the maps and units the table mapping gave before the structure mapping came
# (computed with that code on every clip of data/mocap and ../shared/mocap)

def _sided(pairs):
    return {f"{cls}_{s[0].lower()}": [bone.format(s=s, S=s[0]) for bone in bones]
            for s in ("Left", "Right") for cls, bones in pairs}


_CMU_MB = {"pelvis": ["Hips", "LHipJoint", "RHipJoint"], "lumbar": ["LowerBack"], "thoracic": ["Spine", "Spine1"],
           "neck": ["Neck", "Neck1"], "head": ["Head"],
           **_sided([("clavicle", ["{s}Shoulder"]), ("upperarm", ["{s}Arm"]), ("forearm", ["{s}ForeArm"]),
                     ("hand", ["{s}Hand"]), ("thigh", ["{s}UpLeg"]), ("calf", ["{s}Leg"]), ("foot", ["{s}Foot"]),
                     ("toe", ["{s}ToeBase"])])}
_CMU_MAX = {"pelvis": ["Hips", "LHipJoint", "RHipJoint"], "lumbar": ["lowerback"], "thoracic": ["Chest", "Chest2"],
            "neck": ["lowerneck", "Neck"], "head": ["Head"], "hand_l": ["LeftWrist", "lhand"],
            "hand_r": ["RightWrist", "rhand"],
            **_sided([("clavicle", ["{s}Collar"]), ("upperarm", ["{s}Shoulder"]), ("forearm", ["{s}Elbow"]),
                      ("thigh", ["{s}Hip"]), ("calf", ["{s}Knee"]), ("foot", ["{s}Ankle"]), ("toe", ["{s}Toe"])])}
_DAZ = {"pelvis": ["hip", "rButtock", "lButtock"], "lumbar": ["abdomen"], "thoracic": ["chest"], "neck": ["neck"],
        "head": ["head"], **{f"{cls}_{s}": [f"{s}{bone}"] for s in "lr" for cls, bone in (
            ("clavicle", "Collar"), ("upperarm", "Shldr"), ("forearm", "ForeArm"), ("hand", "Hand"),
            ("thigh", "Thigh"), ("calf", "Shin"), ("foot", "Foot"))}}
_ACCAD = {**_CMU_MB, "pelvis": ["Hips"], "lumbar": ["ToSpine", "Spine"], "thoracic": ["Spine1"], "neck": ["Neck"]}
BEFORE = {  # clip name -> (scheme, units, classes)
    "01_01_jumps.bvh": ("cmu_motionbuilder", "cmu", _CMU_MB),
    "01_01_jumps_trimmed.bvh": ("cmu_motionbuilder", "cmu", _CMU_MB),
    "12_01_walk.bvh": ("cmu_motionbuilder", "cmu", _CMU_MB),
    "08_01_walk_daz.bvh": ("daz_poser", "cm", _DAZ),
    "131_01_start_walk_stop_metres.bvh": ("cmu_3dsmax", "m", _CMU_MAX),
    **{name: ("accad_motionbuilder", "cm", _ACCAD) for name in (
        "Female1_A01_Stand.bvh", "Female1_B09_WalkTurnLeft90.bvh", "Male1_B25_CrouchToWalk.bvh", "Male1_B3_Walk.bvh",
        "Male1_C20_Run2Jump2Walk.bvh")},
}
CLIPS = sorted((p for root in MOCAP_ROOTS for p in root.glob("*/*.bvh")), key=str)


def test_the_real_clips_are_all_known_here():
    if not CLIPS:
        pytest.skip("no mocap clips found")
    assert {p.name for p in CLIPS} <= set(BEFORE)


@pytest.mark.parametrize("path", CLIPS, ids=[f"{p.parent.parent.parent.name}/{p.parent.name}/{p.name}" for p in CLIPS])
def test_every_real_clip_maps_and_reads_its_units_as_before(path):
    new_empty_scene()
    obj = import_clip(path)
    skeleton = skeleton_from_armature(obj)
    bone_map = map_bones(skeleton)
    scheme, units, classes = BEFORE[path.name]
    assert bone_map.scheme == scheme
    assert {c: sorted(b) for c, b in bone_map.classes().items()} == {c: sorted(b) for c, b in classes.items()}
    animation = animation_from_action(obj, obj.animation_data.action)
    assert detect_unit_scale(skeleton, bone_map, animation)[1] == units


# --- BVH files of the corpus's rigs

def bvh_text(bones, unit=1.0, frames=12):
    """A BVH file of ``bones`` (the corpus's ``(name, parent, head, tail)``, metres, Blender's world)
    with its offsets in ``unit`` and Y up as BVH has them, holding its rest pose ``frames`` frames."""
    children = {}
    for bone in bones:
        children.setdefault(bone[1], []).append(bone)

    def file_axes(v):  # Blender's importer turns the file's Y up, -Z forward into Z up, -Y forward
        x, y, z = np.asarray(v, float) / unit
        return f"{x:.6f} {z:.6f} {-y:.6f}"

    lines, channels = ["HIERARCHY"], []

    def joint(bone, indent, parent_head):
        name, _, head, tail = bone
        pad = "  " * indent
        root = parent_head is None
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {file_axes(np.subtract(head, (0, 0, 0) if root else parent_head))}")
        lines.append(f"{pad}  CHANNELS {'6 Xposition Yposition Zposition' if root else '3'} Zrotation Xrotation "
                     "Yrotation")
        channels.append(file_axes(head) + " 0 0 0" if root else "0 0 0")
        for kid in children.get(name, []):
            joint(kid, indent + 1, head)
        if name not in children:
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {file_axes(np.subtract(tail, head))}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    (root,) = children[None]
    joint(root, 0, None)
    row = " ".join(channels)
    return "\n".join(lines + ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"] + [row] * frames) + "\n"


BVH_RIGS = {  # file -> (the rig, its unit, the scheme it maps by)
    "unity_in_inches.bvh": (build(LAYOUTS["unity_humanoid"]), "in", "unity_humanoid"),  # under a static root
    "character_creator.bvh": (build(LAYOUTS["character_creator"]), "cm", "character_creator"),  # twist, fingers
    "nameless_mm.bvh": (nameless(arms="A"), "mm", "structure"),
}
UNIT = {"in": 0.0254, "cm": 0.01, "mm": 0.001}


@pytest.fixture(scope="module")
def bvh_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rigs")
    for name, (rig, unit, _) in BVH_RIGS.items():
        (folder / name).write_text(bvh_text(rig.bones, UNIT[unit]))
    return folder


@pytest.mark.parametrize("name", list(BVH_RIGS))
def test_a_bvh_file_of_each_rig_maps_to_its_bones_in_its_units(bvh_folder, name):
    rig, unit, scheme = BVH_RIGS[name]
    new_empty_scene()
    _, analysis = analyse_bvh(bvh_folder / name, standard_preset())
    binding = analysis.binding
    assert (binding.scheme, binding.unit_name) == (scheme, unit)
    assert {c: sorted(b) for c, b in binding.bone_map.classes().items()} == \
        {c: sorted(b) for c, b in rig.expected.items()}
    assert analysis.body.rest_heads()[0, 2] == pytest.approx(0.95)  # the pelvis joint, in metres


@pytest.mark.ends
def test_dynamics_writes_the_map_and_says_how_it_was_found_and_a_map_file_beside_the_clip_applies(bvh_folder,
                                                                                                   tmp_path):
    rig = BVH_RIGS["nameless_mm.bvh"][0]
    clip = shutil.copy(bvh_folder / "nameless_mm.bvh", tmp_path / "walk.bvh")
    result = run("dynamics", clip, "--out", tmp_path / "walk.npz")
    assert result.returncode == 0, result.stderr
    assert "bones mapped by structure (units mm)" in result.stdout
    data = np.load(tmp_path / "walk.npz")
    rows = set(zip(data["map_bone"], data["map_class"], data["map_found_by"]))
    assert rows == {(b, c, "structure") for c, bones in rig.expected.items() for b in bones}
    # the clip's own map file: the forearm's bones made the hand, the hand's unmapped
    hand, forearm = rig.expected["hand_l"], rig.expected["forearm_l"]
    doc = {"format": "assimilate-bone-map", "version": 1, "classes": {"hand_l": {"bones": forearm},
                                                                     "forearm_l": {"bones": hand}}}
    (tmp_path / "walk.map.json").write_text(json.dumps(doc))
    result = run("dynamics", clip, "--out", tmp_path / "mapped.npz")
    assert result.returncode == 0, result.stderr
    assert "bones mapped by structure; override for forearm_l, hand_l (units mm)" in result.stdout
    data = np.load(tmp_path / "mapped.npz")
    found = {(b, c, f) for b, c, f in zip(data["map_bone"], data["map_class"], data["map_found_by"])}
    assert {(b, "hand_l", "override") for b in forearm} <= found
    # a broken map file is one line, exit 2, nothing written
    (tmp_path / "walk.map.json").write_text('{"format": "assimilate-bone-map", "version": 1, "classes": {"wing": {}}}')
    result = run("dynamics", clip, "--out", tmp_path / "broken.npz")
    assert result.returncode == 2 and not (tmp_path / "broken.npz").exists()
    assert result.stderr.strip().splitlines() == ["assimilate: error: walk.map.json: unknown class 'wing' (classes: "
                                                  + result.stderr.split("(classes: ", 1)[1].strip()]


@pytest.mark.ends
def test_a_folder_of_mixed_rigs_takes_the_map_where_each_clip_has_its_bones_and_each_clips_map_file(tmp_path):
    folder = tmp_path / "lib"
    folder.mkdir()
    cmu = REPO / "data" / "mocap" / "cmu"
    for name in ("12_01_walk.bvh", "131_01_start_walk_stop_metres.bvh"):
        shutil.copy(cmu / name, folder / name)
    # the map names the 3dsMax rig's chest bones; the MotionBuilder rig has none of them
    args = ["rank", "--library", folder, "--start", "12_01_walk.bvh", "--goal-offset", "0,2,0",
            "--map", "thoracic=Chest", "--map", "thoracic=Chest2", "--json", tmp_path / "rank.json"]
    first = run(*args)
    assert first.returncode == 0, first.stderr
    assert "2 clips (0 from the cache, 2 analysed)" in first.stdout
    ranking = json.loads((tmp_path / "rank.json").read_text())
    assert [c["name"] for c in ranking["candidates"]] == ["12_01_walk.bvh"]
    assert [s["clip"] for s in ranking["skipped"]] == ["131_01_start_walk_stop_metres.bvh"]
    assert "another body" in ranking["skipped"][0]["reason"]  # read, with its map; only its body differs
    # a map file beside one clip is part of that clip's settings: it alone is read again
    options = AnalysisOptions(bone_override={"thoracic": ["Chest", "Chest2"]}, map_where_present=True)
    assert stale_files(folder, standard_preset(), options) == []
    doc = {"format": "assimilate-bone-map", "version": 1, "classes": {"toe_l": {"bones": []}}}
    (folder / "12_01_walk.map.json").write_text(json.dumps(doc))
    assert [p.name for p in stale_files(folder, standard_preset(), options)] == ["12_01_walk.bvh"]
    second = run(*args)
    assert second.returncode == 0, second.stderr
    assert "2 clips (1 from the cache, 1 analysed)" in second.stdout


# --- Rigify

def rigs(path):
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects["metarig"], bpy.data.objects["rig"]


FK = {"pelvis": ["torso", "spine_fk.001", "spine_fk"], "lumbar": ["spine_fk.002"], "thoracic": ["spine_fk.003"],
      "neck": ["neck"], "head": ["head"],
      **{f"{cls}_{s.lower()}": [bone.format(s=s)] for s in "LR" for cls, bone in (
          ("clavicle", "shoulder.{s}"), ("upperarm", "upper_arm_fk.{s}"), ("forearm", "forearm_fk.{s}"),
          ("hand", "hand_fk.{s}"), ("thigh", "thigh_fk.{s}"), ("calf", "shin_fk.{s}"), ("foot", "foot_fk.{s}"),
          ("toe", "toe_fk.{s}"))}}
METARIG = {"pelvis": ["spine"], "lumbar": ["spine.001"], "thoracic": ["spine.002", "spine.003"],
           "neck": ["spine.004", "spine.005"], "head": ["spine.006"],
           **{f"{cls}_{s.lower()}": [bone.format(s=s)] for s in "LR" for cls, bone in (
               ("clavicle", "shoulder.{s}"), ("upperarm", "upper_arm.{s}"), ("forearm", "forearm.{s}"),
               ("hand", "hand.{s}"), ("thigh", "thigh.{s}"), ("calf", "shin.{s}"), ("foot", "foot.{s}"),
               ("toe", "toe.{s}"))}}


def test_blenders_human_metarig_maps_by_its_names_and_by_its_structure_alike(rigify_blend):
    metarig, _ = rigs(rigify_blend)
    skeleton = skeleton_from_armature(metarig)
    assert {"heel.02.L", "breast.L", "pelvis.L"} <= set(skeleton.names)
    for scheme, found_by in ((None, "table:rigify"), ("structure", "structure")):
        bone_map = map_bones(skeleton, scheme=scheme)
        assert bone_map.classes() == METARIG and set(bone_map.found_by.values()) == {found_by}


def test_a_generated_rigify_rig_maps_its_fk_controls_not_its_helpers(rigify_blend):
    _, rig = rigs(rigify_blend)
    skeleton = skeleton_from_armature(rig)
    assert len(skeleton.names) > 700
    bone_map = map_bones(skeleton)
    assert bone_map.scheme == "rigify_fk" and bone_map.classes() == FK
    with pytest.raises(MappingError, match="the rigify bones do not form a humanoid body: DEF-"):
        map_bones(skeleton, scheme="rigify")  # its DEF- bones hang from the root and from ORG- bones apart
