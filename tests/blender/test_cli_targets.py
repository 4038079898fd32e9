"""The command line's character rig (issue 23): ``run --target FILE.blend:OBJECT``, ``--target-bvh``
and ``--target-body``, run as a user would, in a subprocess."""
import hashlib
import json

import pytest

bpy = pytest.importorskip("bpy")

from character_rigs import humanoid  # noqa: E402
from conftest import require_clip  # noqa: E402
from test_cli import WALK, run  # noqa: E402

from assimilate.blender.rigs import new_armature  # noqa: E402

HERO = "MyHero"


def _sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def hero_blend(tmp_path_factory):
    """A .blend holding a Mixamo-named rig with legs 20 % shorter and an action of its own."""
    path = tmp_path_factory.mktemp("rig") / "hero.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = new_armature(HERO, humanoid("mixamo", leg_scale=0.8))
    obj.animation_data_create().action = bpy.data.actions.new("hero idle")
    obj.pose.bones["mixamorig:Head"].keyframe_insert("location", frame=1)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return path


@pytest.fixture(scope="module")
def onto_hero(hero_blend, tmp_path_factory):
    out = tmp_path_factory.mktemp("onto_hero")
    before = _sha256(hero_blend)
    result = run("run", "--target", f"{hero_blend}:{HERO}", "--goal-offset", "0,2,0", "--out", out / "hero.blend",
                 "--bvh", out / "hero.bvh")
    return out, result, before


def test_run_onto_a_rig_in_a_blend_reports_it_and_leaves_the_blend_as_it_was(onto_hero, hero_blend):
    out, result, before = onto_hero
    assert result.returncode == 0, result.stderr
    assert _sha256(hero_blend) == before  # an input, never written
    report = json.loads((out / "hero.json").read_text())
    retarget = report["retarget"]
    assert retarget["target"] == f"{hero_blend.name}:{HERO}"
    assert retarget["map"]["thigh_l"] == ["mixamorig:LeftUpLeg"]
    assert 0.75 < retarget["leg_length_ratio"] < 0.9  # thighs and calves 0.8 as long, feet as they were
    assert abs(retarget["stride_ratio"] / retarget["leg_length_ratio"] - 1.0) < 0.1
    sole = report["quality"]["standard"]["planted_sole_height_cm"]
    assert abs(sole["median"]) <= 1.0


def test_the_saved_blend_holds_the_rig_with_its_results_and_its_own_action(onto_hero):
    out, _, _ = onto_hero
    written = json.loads((out / "hero.json").read_text())["actions"]  # label -> name (4.2 cuts names at 63 bytes)
    assert {"identify", "compose", "adapt strong-muscles", "adapt weak-segments"} <= set(written)
    bpy.ops.wm.open_mainfile(filepath=str(out / "hero.blend"))
    try:
        rig = bpy.data.objects[HERO]
        names = {a.name for a in bpy.data.actions}
        for label, name in written.items():
            assert name in names and name.startswith(f"{WALK.stem} on {HERO} | "), label
        # the standard character is the analysis's own: its motion is M_T, which the rig plays
        assert rig.animation_data.action.name == written["compose"] == f"{WALK.stem} on {HERO} | compose | M_T"
        assert bpy.data.actions["hero idle"].use_fake_user  # the rig's own action is kept
    finally:
        bpy.ops.wm.read_factory_settings(use_empty=True)


def test_the_exported_bvh_has_the_rig_s_skeleton(onto_hero):
    out, _, _ = onto_hero
    text = (out / "hero-standard.bvh").read_text()
    assert "ROOT mixamorig:Hips" in text and "JOINT mixamorig:LeftUpLeg" in text


def test_run_onto_another_capture_s_skeleton_maps_it_by_its_own_names(tmp_path):
    other = require_clip("cmu", "08_01_walk_daz.bvh")
    result = run("run", "--target-bvh", other, "--goal-offset", "0,2,0", "--out", tmp_path / "daz.blend")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "daz.json").read_text())
    assert report["retarget"]["target"] == other.name
    assert report["retarget"]["found_by"] == "table daz_poser"
    assert report["retarget"]["map"]["thigh_l"] == ["lThigh"]
    assert "rest pose" not in result.stderr  # the imported capture's motion is not the rig's


def test_run_onto_a_preset_s_body_scales_the_stride_with_the_legs(tmp_path):
    result = run("run", "--target-body", "child", "--preset", "child", "--goal-offset", "0,2,0",
                 "--out", tmp_path / "child.blend")
    assert result.returncode == 0, result.stderr
    retarget = json.loads((tmp_path / "child.json").read_text())["retarget"]
    assert retarget["target"] == "the child body"
    assert retarget["leg_length_ratio"] < 0.85
    assert abs(retarget["stride_ratio"] / retarget["leg_length_ratio"] - 1.0) < 0.1


@pytest.mark.ends
@pytest.mark.parametrize("target, words", [
    ("--target=missing.blend:Hero", "missing.blend"),
    ("--target=hero-no-object", "FILE.blend:OBJECT"),
    ("--target-body=no-such-preset", "no-such-preset"),
])
def test_a_bad_target_gets_one_line_exit_2_and_writes_nothing(tmp_path, target, words):
    result = run("run", target, "--out", tmp_path / "x" / "x.blend")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.ends
def test_a_blend_without_the_named_armature_is_refused_in_one_line(hero_blend, tmp_path):
    result = run("run", "--target", f"{hero_blend}:Nobody", "--out", tmp_path / "x" / "x.blend")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Nobody" in lines[0], result.stderr
    assert not (tmp_path / "x").exists()
