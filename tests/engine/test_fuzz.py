"""Fuzz: broken BVH texts and presets fed to the BVH reader and the preset parser. Each is
refused with one line of the project's own errors (or read, when the damage left it valid),
in well under 5 s, and nothing is written."""
import random
import time

import pytest

from assimilate.engine.bvh_text import MAX_JOINT_FRAMES, BvhError, read_bvh
from assimilate.engine.motion import MAX_STATES
from assimilate.engine.parts import Preset, PresetError, load_preset

from fuzz import broken_bvh, broken_preset, small_bvh, walk_bvh

SECONDS = 5.0


def _check_one_line(error: Exception) -> None:
    message = str(error)
    assert message and "\n" not in message and "Traceback" not in message
    assert len(message) < 500, message[:200]  # it names the problem, not the input


def test_1200_broken_bvh_texts_are_read_or_refused_in_one_line(tmp_path):
    rng = random.Random(20)
    bases = [small_bvh(), walk_bvh()]
    outcomes = {"read": 0, "refused": 0}
    for n in range(1200):
        path = tmp_path / f"case{n}.bvh"
        path.write_bytes(broken_bvh(rng, bases[n % 7 == 0]))
        clock = time.perf_counter()
        try:
            clip = read_bvh(path, rate=30.0)
        except BvhError as error:  # nothing else may come out
            _check_one_line(error)
            outcomes["refused"] += 1
        else:
            assert clip.frame_count == len(clip._rows) and clip.channels
            outcomes["read"] += 1
        assert time.perf_counter() - clock < SECONDS, n
        path.unlink()
    assert list(tmp_path.iterdir()) == []  # nothing written beside the inputs
    assert outcomes["refused"] > 800 and outcomes["read"] > 20, outcomes  # both kinds were exercised


def test_1000_broken_presets_are_loaded_or_refused_in_one_line(tmp_path):
    rng = random.Random(21)
    outcomes = {"loaded": 0, "refused": 0}
    for n in range(1000):
        path = tmp_path / f"case{n}.json"
        path.write_bytes(broken_preset(rng))
        clock = time.perf_counter()
        try:
            preset = load_preset(path)
        except PresetError as error:
            _check_one_line(error)
            outcomes["refused"] += 1
        else:
            assert isinstance(preset, Preset) and 1 <= preset.mass <= 1000
            outcomes["loaded"] += 1
        assert time.perf_counter() - clock < SECONDS, n
        path.unlink()
    assert list(tmp_path.iterdir()) == []
    assert outcomes["refused"] > 600 and outcomes["loaded"] > 20, outcomes


@pytest.mark.parametrize("text, message", [
    ("\ufeff" + small_bvh(), None),  # a byte-order mark is read past
    (small_bvh().replace("Frames: 12", "Frames: 11"), "says 'Frames: 11' but has 12 frame rows"),
    (small_bvh().replace("Frames: 12", "Frames: 13"), "says 'Frames: 13' but has 12 frame rows"),
    (small_bvh().replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation", 1),
     "CHANNELS says '3' but names 2 channels"),
    (small_bvh().replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 1 Zrotation", 1),
     "1 rotation channel(s); Blender reads none or all three"),
    (small_bvh().replace("OFFSET 0.0 40.0 0.0", "OFFSET 0.0 1e30 0.0"), "longer than any body's bone"),
    (small_bvh().replace("Frame Time: 0.033333", "Frame Time: 0"), "Frame Time 0 s is not"),
    (small_bvh().replace("0.000 90.000", "1e30 90.000", 1), "Hips Xposition is 1e+30, beyond any capture"),
    (small_bvh().replace("JOINT Head", "JOINT", 1), "JOINT without a name"),
    (small_bvh().replace("\tEnd Site", "\tEnd", 1), "expected JOINT, End Site or '}'"),
    (small_bvh().replace("Xrotation", "Wrotation", 1), "unknown channel 'Wrotation'"),
    ("HIERARCHY\nROOT \x00Hips\n", "control character"),
])
def test_what_blenders_importer_would_stumble_on_is_named(tmp_path, text, message):
    path = tmp_path / "clip.bvh"
    path.write_bytes(text.encode())
    if message is None:
        clip = read_bvh(path)
        assert clip.byte_order_mark and clip.import_text() == small_bvh().replace("0.033333", "0.033333", 1)
        return
    with pytest.raises(BvhError) as error:
        read_bvh(path)
    assert message in str(error.value)


def test_frames_a_to_b_keep_only_those_rows_and_the_state_limit_names_the_cut(tmp_path):
    path = tmp_path / "clip.bvh"
    path.write_text(small_bvh(12))
    clip = read_bvh(path, frames=(3, 7))
    assert clip.frames == (3, 7) and clip.frame_count == 12
    text = clip.import_text()
    assert "Frames: 5\n" in text and text.splitlines()[-5].startswith("1.000 90.000") and text.endswith("\n")
    with pytest.raises(BvhError, match="--frames 3-13 is not within the clip's frames 1 to 12"):
        read_bvh(path, frames=(3, 13))
    long = tmp_path / "long.bvh"  # one state more than the limit at 30 per second: refused before its rows are parsed
    rows = small_bvh(2).split("Frame Time: 0.033333\n")[1].splitlines()[0]
    frames = MAX_STATES + 2  # a frame time of 0.033333 s: 30.0003 Hz
    long.write_text(small_bvh(1).split("Frames:")[0] + f"Frames: {frames}\nFrame Time: 0.033333\n"
                    + (rows + "\n") * frames)
    with pytest.raises(BvhError, match=rf"{MAX_STATES + 1} states at 30 per second .* more than {MAX_STATES}: use a "
                                       rf"part of it, e\.g\. --frames 1-{MAX_STATES}"):
        read_bvh(long, rate=30.0)
    assert read_bvh(long, rate=30.0, frames=(1, MAX_STATES)).frames == (1, MAX_STATES)


def test_a_clip_of_more_frames_x_joints_than_the_importer_reads_in_2_gb_is_refused_at_its_header(tmp_path):
    header, rows = small_bvh(2).split("Frames:")
    joints = header.count("ROOT") + header.count("JOINT")
    frames = MAX_JOINT_FRAMES // joints + 1
    path = tmp_path / "long.bvh"
    path.write_text(header + f"Frames: {frames}\nFrame Time: 0.033333\n")  # no rows: the header alone is refused
    last = MAX_JOINT_FRAMES // joints
    with pytest.raises(BvhError, match=rf"the clip has {frames} frames of {joints} joints, more than Blender's "
                                       rf"importer reads in 2 GB .*--frames 1-{last} "):
        read_bvh(path)
