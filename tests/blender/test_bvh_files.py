"""BVH files through Blender: broken ones refused before Blender's importer sees them (no traceback
from it, no data-block left), and exported ones read back where they were (Y up)."""
import random
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

from assimilate.blender.bvh import export_bvh, import_bvh, new_empty_scene  # noqa: E402
from assimilate.blender.clips import analyse_action, analyse_bvh  # noqa: E402
from assimilate.engine.parts import standard_preset  # noqa: E402
from tests.engine.fuzz import broken_bvh, small_bvh, walk_bvh  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "12_01_walk.bvh"


def data_blocks() -> dict:
    return {name: len(getattr(bpy.data, name)) for name in ("objects", "armatures", "actions")}


def test_50_broken_bvh_files_are_imported_or_refused_without_a_traceback(tmp_path, capfd):
    new_empty_scene()
    rng = random.Random(22)
    bases = [small_bvh(), walk_bvh(12)]
    imported = refused = 0
    for n in range(50):
        path = tmp_path / f"case{n}.bvh"
        path.write_bytes(broken_bvh(rng, bases[n % 2]))
        before = data_blocks()
        clock = time.perf_counter()
        try:
            obj = import_bvh(path)
        except ValueError as error:
            assert "\n" not in str(error) and "Traceback" not in str(error)
            assert data_blocks() == before  # nothing of it is left in the file
            refused += 1
        else:
            assert obj.type == "ARMATURE" and obj.animation_data.action is not None
            imported += 1
        assert time.perf_counter() - clock < 5.0, n
        path.unlink()
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err and "Error" not in captured.err, captured.err[-2000:]
    assert list(tmp_path.iterdir()) == []
    print(f"{refused} refused, {imported} imported")
    assert refused > 25 and imported > 2, (refused, imported)


def test_a_byte_order_mark_and_a_frame_range_are_read_by_blenders_importer(tmp_path, capfd):
    new_empty_scene()
    marked = tmp_path / "marked.bvh"
    marked.write_bytes(b"\xef\xbb\xbf" + small_bvh(12).encode())
    obj = import_bvh(marked, frames=(3, 7))
    assert obj.name == "marked" and tuple(obj.animation_data.action.frame_range) == (3.0, 7.0)
    bpy.context.scene.frame_set(3)  # frame 3 of the file: its root X is 0.5 * 2
    assert obj.pose.bones["Hips"].matrix.translation.x == pytest.approx(1.0, abs=1e-6)
    assert "Traceback" not in capfd.readouterr().err


@pytest.fixture(scope="module")
def round_trip(tmp_path_factory):
    """The walk imported, exported with Blender's exporter, imported again."""
    new_empty_scene()
    original = import_bvh(WALK, update_scene_fps=True)
    path = tmp_path_factory.mktemp("export") / "walk.bvh"
    export_bvh(original, path, 1, 524)
    return original, path, import_bvh(path, update_scene_fps=True)


def test_an_exported_bvh_is_y_up_as_the_file_it_came_from(round_trip):
    _, path, _ = round_trip
    exported, source = path.read_text(), WALK.read_text()
    assert exported.split("\n", 12)[11].split() == ["OFFSET", "2.106600", "-1.592830", "1.117090"]  # LeftUpLeg
    assert "OFFSET 2.10660 -1.59283 1.11709" in source
    root = [float(v) for v in exported.split("Frame Time:", 1)[1].splitlines()[1].split()[:3]]
    assert root == pytest.approx([0.0265, 16.2134, -25.4911], abs=1e-4)  # the source's first row: Y is the height


def test_blenders_importer_reads_the_exported_motion_where_it_was(round_trip):
    original, _, back = round_trip
    assert len(bpy.data.objects) == 2  # the exporter's turned copy is gone
    worst_m, worst_deg = 0.0, 0.0
    for frame in range(1, 525, 11):
        bpy.context.scene.frame_set(frame)
        for bone in original.pose.bones:
            a, b = original.matrix_world @ bone.matrix, back.matrix_world @ back.pose.bones[bone.name].matrix
            worst_m = max(worst_m, (a.translation - b.translation).length * 0.056444)  # CMU units: 0.056444 m
            worst_deg = max(worst_deg, np.degrees(a.to_quaternion().rotation_difference(b.to_quaternion()).angle))
    assert worst_m < 1e-3 and worst_deg < 0.5, (worst_m, worst_deg)


def test_the_projects_reader_gets_the_same_motion_and_dynamics_upright(round_trip):
    original, path, _ = round_trip
    before = analyse_action(original, original.animation_data.action, standard_preset())
    _, after = analyse_bvh(path, standard_preset())
    np.testing.assert_allclose(after.motion.root_position, before.motion.root_position, atol=1e-3)
    dots = np.abs(np.sum(after.motion.rotation * before.motion.rotation, axis=-1))
    assert np.degrees(2 * np.arccos(np.clip(dots, 0.0, 1.0))).max() < 0.5
    assert 0.9 < after.summary()["mean_vertical_grf_over_weight"] < 1.1  # lying on its side it was 0.04
