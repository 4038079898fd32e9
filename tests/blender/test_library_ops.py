"""Find Source in Blender (the operators ranking the file's actions) and the ``assimilate`` CLI command."""
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

CMU = REPO / "data" / "mocap" / "cmu"


@pytest.fixture
def scene():
    from assimilate.blender import addon
    from assimilate.blender.bvh import new_empty_scene
    from assimilate.blender.clips import import_clip

    new_empty_scene()
    addon.register()  # Object.assimilate, Find Source and Use Source
    walk = import_clip(CMU / "12_01_walk.bvh")
    jumps = import_clip(CMU / "01_01_jumps_trimmed.bvh")
    yield walk, walk.animation_data.action, jumps.animation_data.action
    addon.unregister()


def test_find_source_ranks_the_files_actions_and_use_source_sets_it(scene):
    walk, walk_action, jump_action = scene
    bpy.context.view_layer.objects.active = walk
    walk.assimilate.source_action = walk_action
    walk.assimilate.start_frame = 1.0
    walk.assimilate.goal_offset = (0.0, 2.0, 0.0)
    assert bpy.ops.assimilate.find_source() == {"FINISHED"}
    items = bpy.context.window_manager.assimilate_candidates
    assert [i.action for i in items][:1] == [walk_action.name]
    assert {i.action for i in items} == {walk_action.name, jump_action.name}
    assert items[0].rank == 1 and items[0].score <= items[1].score and "h(I, S*)" in items[0].why
    walk.assimilate.source_action = None
    bpy.ops.assimilate.use_source(action=jump_action.name)
    assert walk.assimilate.source_action == jump_action


def test_the_cli_command_runs_the_command_line_and_registers(capsys):
    from assimilate.blender import cli_command

    assert cli_command.command(["presets"]) == 0
    assert "standard" in capsys.readouterr().out
    assert cli_command.command(["rank", "--library", "/nonexistent/lib", "--start", "a.bvh"]) == 2
    cli_command.register()
    try:
        assert cli_command._handle is not None
    finally:
        cli_command.unregister()
    assert cli_command._handle is None
