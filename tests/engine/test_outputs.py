"""Output plans: an output never overwrites an input, and a command's files are written all or nothing."""
import json
import os
import stat

import pytest

from assimilate.engine.outputs import OutputError, OutputPlan, Writing, json_text, temporaries_of, write_atomic


def plan_of(inputs, outputs):
    plan = OutputPlan()
    plan.read(*inputs)
    for path, what in outputs:
        plan.write(path, what)
    return plan


@pytest.fixture
def clip(tmp_path):
    path = tmp_path / "walk.bvh"
    path.write_text("HIERARCHY\n")
    return path


def test_an_output_that_is_an_input_is_refused_by_path_link_and_hard_link(tmp_path, clip):
    (tmp_path / "link.bvh").symlink_to(clip)
    os.link(clip, tmp_path / "hard.bvh")
    (tmp_path / "folder").symlink_to(tmp_path, target_is_directory=True)
    for output in (clip, tmp_path / "." / "walk.bvh", tmp_path / "link.bvh", tmp_path / "hard.bvh",
                   tmp_path / "folder" / "walk.bvh"):
        with pytest.raises(OutputError, match=f"--bvh would overwrite an input, {clip}"):
            plan_of([clip], [(output, "--bvh")]).check()
    relative = os.path.relpath(clip)
    with pytest.raises(OutputError, match="would overwrite an input"):
        plan_of([relative], [(clip, "--out")]).check()
    assert clip.read_text() == "HIERARCHY\n"
    plan_of([clip], [(tmp_path / "other.bvh", "--bvh")]).check()  # a new file is fine


def test_folders_files_in_the_way_and_two_outputs_in_one_file_are_refused(tmp_path, clip):
    with pytest.raises(OutputError, match="--out names a folder, not a file"):
        plan_of([clip], [(tmp_path, "--out")]).check()
    with pytest.raises(OutputError, match=f"--out lies under a file, {clip}"):
        plan_of([], [(clip / "x.blend", "--out")]).check()
    with pytest.raises(OutputError, match="the report and --json would be one file"):
        plan_of([], [(tmp_path / "a.json", "the report"), (tmp_path / "A.JSON", "--json")]).check()
    os.chmod(tmp_path, 0o500)
    try:
        if not os.access(tmp_path, os.W_OK):  # root may write anywhere
            with pytest.raises(OutputError, match="is not writable"):
                plan_of([], [(tmp_path / "new" / "x.blend", "--out")]).check()
    finally:
        os.chmod(tmp_path, 0o700)


def test_outputs_are_written_all_or_nothing_and_folders_only_at_the_end(tmp_path):
    old_a, b = tmp_path / "a.json", tmp_path / "new" / "deeper" / "b.bvh"
    old_a.write_text("earlier")
    plan = plan_of([], [(old_a, "the report"), (b, "--bvh")])
    plan.check()
    assert not (tmp_path / "new").exists()  # checking makes no folder
    with pytest.raises(RuntimeError, match="the exporter failed"):
        with plan.writing() as writing:
            writing.text(old_a, "new")
            writing.temporary(b).write_text("half a BVH")
            raise RuntimeError("the exporter failed")
    assert old_a.read_text() == "earlier" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    with plan.writing() as writing:
        writing.text(old_a, "new")
        writing.text(b, "a BVH")
        assert old_a.read_text() == "earlier" and not b.exists()  # nothing renamed before the end
    assert old_a.read_text() == "new" and b.read_text() == "a BVH"
    assert not temporaries_of(old_a) and not temporaries_of(b)


def test_files_are_created_with_the_users_umask(tmp_path):
    mask = os.umask(0o022)
    try:
        write_atomic(tmp_path / "x.json", lambda file: file.write(b"{}"))
        with plan_of([], [(tmp_path / "y.tsv", "the summary")]).writing() as writing:
            writing.text(tmp_path / "y.tsv", "a\tb\n")
    finally:
        os.umask(mask)
    for name in ("x.json", "y.tsv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name


def test_the_temporaries_a_stopped_writer_left_are_found(tmp_path):
    target = tmp_path / "walk.blend"
    left = Writing().temporary(target)  # as a writer killed before it could commit or discard
    left.write_text("half")
    (left.parent / (left.name + "@")).write_text("Blender's own")
    (tmp_path / "walk2.x1234567.part.blend").write_text("another file's")
    assert temporaries_of(target) == sorted([left, left.parent / (left.name + "@")])


def test_json_text_refuses_what_json_cannot_hold_and_names_where():
    assert json.loads(json_text({"a": [1, 2.5, {"b": None}]})) == {"a": [1, 2.5, {"b": None}]}
    for value in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(OutputError, match=r"quality\.standard\.residual_force_peak_N is (nan|inf|-inf), not a "
                                              "finite number: nothing written"):
            json_text({"quality": {"standard": {"goal": 1.0, "residual_force_peak_N": value}}})


def test_nothing_goes_into_the_protected_folder_by_any_path_to_it(tmp_path):
    extension = tmp_path / "extension"
    (extension / "assimilate").mkdir(parents=True)
    (tmp_path / "link").symlink_to(extension)
    for path in (extension / "out" / "a.blend", extension / "assimilate" / ".." / "a.blend",
                 tmp_path / "link" / "a.blend"):
        plan = OutputPlan(protected=extension)
        plan.write(path, "--out")
        with pytest.raises(OutputError, match="--out would go into the extension's own folder"):
            plan.check()
    beside = OutputPlan(protected=extension)
    beside.write(tmp_path / "extension-notes" / "a.blend", "--out")  # a name that starts alike is elsewhere
    beside.check()
