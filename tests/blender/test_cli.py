"""The headless command line, run as a user would: ``python -m assimilate ...`` in a subprocess."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
SPEC_KEYS = {  # issue: the inspection command's keys, B segments, T states
    "segment_names": "B", "parents": "B", "joint_offset": "B3", "rest_rotation": "B33", "mass": "B", "com": "B3",
    "inertia": "B33", "C_m": "B", "C_b": "B", "dt": "", "root_position": "T3", "root_velocity": "T3",
    "root_acceleration": "T3", "rotation": "TB33", "position": "TB3", "com_position": "TB3",
    "com_acceleration": "TB3", "angular_velocity": "TB3", "angular_acceleration": "TB3", "contact_force": "TB3",
    "contact_point": "TB3", "joint_force": "TB3", "joint_torque": "TB3", "g_tau": "tB", "g_phi": "tB",
    "h_N": "tB", "h_F": "tB",
}


def run(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "assimilate", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_dynamics_writes_every_documented_array_with_its_shape(tmp_path):
    out = tmp_path / "walk.npz"
    result = run("dynamics", WALK, "--out", out)
    assert result.returncode == 0, result.stderr
    data = np.load(out)
    B, T = len(data["segment_names"]), len(data["root_position"])
    sizes = {"B": B, "T": T, "t": T - 1, "3": 3}
    for key, shape in SPEC_KEYS.items():
        assert data[key].shape == tuple(sizes[c] for c in shape), key
    assert T == 249 and B == 27  # 995 frames at 120 Hz -> 8.28 s at 30 states per second
    assert data["dt"] == pytest.approx(1 / 30)
    assert data["mass"].sum() == pytest.approx(60.0)
    assert data["parents"][0] == -1 and (data["parents"][1:] < np.arange(1, B)).all()
    # the bone map, a row per mapped bone, and how each class was found
    assert data["map_bone"].shape == data["map_class"].shape == data["map_found_by"].shape == (27,)
    assert set(data["map_found_by"]) == {"table:cmu_3dsmax"}
    assert dict(zip(data["map_bone"], data["map_class"]))["lhand"] == "hand_l"
    # the summary a user reads
    for words in ("60.0 kg", "27 segments", "mapped by table cmu_3dsmax (units m)", "x body weight", "residual",
                  "h / g", "wrote"):
        assert words in result.stdout, words


def test_preset_and_rate_options_change_the_body_and_states(tmp_path):
    out = tmp_path / "weak.npz"
    result = run("dynamics", WALK, "--out", out, "--preset", "weak-segments", "--rate", "60", "--mass", "80")
    assert result.returncode == 0, result.stderr
    data = np.load(out)
    assert np.allclose(data["C_b"], 0.5) and np.allclose(data["C_m"], 1.0)
    assert data["mass"].sum() == pytest.approx(80.0)
    assert len(data["root_position"]) == 497 and data["dt"] == pytest.approx(1 / 60)


def test_run_prints_the_dynamics_summary_of_the_bundled_walk_and_its_stages(tmp_path):
    result = run("run", "--out", tmp_path / "demo.blend")
    assert result.returncode == 0, result.stderr
    assert "131_01_start_walk_stop_metres.bvh" in result.stdout and "x body weight" in result.stdout
    for stage in ("identify", "complement", "compose", "quality"):
        assert any(line.startswith(stage) for line in result.stdout.splitlines()), stage
    assert (tmp_path / "demo.blend").is_file() and (tmp_path / "demo.json").is_file()
    report = json.loads((tmp_path / "demo.json").read_text())  # the map, as a map file holds it
    assert report["mapping"]["classes"]["hand_l"] == {"bones": ["LeftWrist", "lhand"], "found_by": "table:cmu_3dsmax"}
    assert report["mapping"]["format"] == "assimilate-bone-map" and report["source"]["units"] == "m"


def _bvh(path, hierarchy, frames):
    lines = ["HIERARCHY", *hierarchy, "MOTION", f"Frames: {len(frames)}", "Frame Time: 0.033333"]
    lines += [" ".join(str(v) for v in frame) for frame in frames]
    path.write_text("\n".join(lines) + "\n")
    return path


def _walk_with_frames(tmp_path, name, keep, edit=None):
    text = WALK.read_text().replace("\r\n", "\n")
    head, motion = text.split("MOTION\n", 1)
    rows = motion.splitlines()[2:]
    rows = rows[:keep]
    if edit:
        rows = edit(rows)
    path = tmp_path / name
    path.write_text(head + f"MOTION\nFrames: {len(rows)}\nFrame Time: 0.008333\n" + "\n".join(rows) + "\n")
    return path


def _nan_row(rows):
    values = rows[40].split()
    values[7] = "nan"
    rows[40] = " ".join(values)
    return rows


def _edit_row(edit):
    def change(rows):
        rows[40] = " ".join(edit(rows[40].split()))
        return rows
    return change


BAD_INPUT = {
    "not_bvh": (lambda d: (d / "notes.bvh").write_text("this is not motion capture\n") and d / "notes.bvh",
                "not a BVH file"),
    "no_frames": (lambda d: _walk_with_frames(d, "empty.bvh", 0), "no frames"),
    "one_frame": (lambda d: _walk_with_frames(d, "one.bvh", 1), "frame"),
    "nan": (lambda d: _walk_with_frames(d, "nan.bvh", 200, _nan_row), "frame 41 has a NaN"),
    "short_row": (lambda d: _walk_with_frames(d, "short.bvh", 200, _edit_row(lambda v: v[:-1])), "frame 41 has"),
    "not_a_number": (lambda d: _walk_with_frames(d, "word.bvh", 200, _edit_row(lambda v: v[:3] + ["1.#IND"] + v[4:])),
                     "frame 41 has a value that is not a number"),
    "not_humanoid": (lambda d: _bvh(d / "snake.bvh", [
        "ROOT Seg0", "{", "OFFSET 0 0 0", "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "JOINT Seg1", "{", "OFFSET 0 0.5 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
        "End Site", "{", "OFFSET 0 0.5 0", "}", "}", "}"], [[0, 1, 0, 0, 0, 0, i, 0, 0] for i in range(30)]),
        "no bone found for part(s)"),
    "missing": (lambda d: d / "nowhere.bvh", "not found"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_gets_one_line_exit_2_and_writes_nothing(tmp_path, case):
    make, words = BAD_INPUT[case]
    clip = make(tmp_path)
    out = tmp_path / "out" / "result.npz"
    out.parent.mkdir()
    result = run("dynamics", clip, "--out", out)
    assert result.returncode == 2, (result.stdout, result.stderr)
    message = [line for line in result.stderr.splitlines() if line.startswith("assimilate: error:")]
    assert len(message) == 1 and words in message[0], result.stderr
    assert "Traceback" not in result.stderr
    assert os.listdir(out.parent) == []


@pytest.mark.parametrize("args,words", [
    (["--preset", "no-such-preset"], "unknown preset 'no-such-preset'"),
    (["--rate", "-5"], "--rate must be a positive number"),
    (["--map", "wing_l=Hips"], "unknown part 'wing_l'"),
    (["--map", "hand_l=NoSuchBone"], "not in the armature"),
    (["--units", "furlongs"], "unknown units"),
])
def test_bad_options_get_one_line_exit_2(tmp_path, args, words):
    out = tmp_path / "result.npz"
    result = run("dynamics", WALK, "--out", out, *args)
    assert result.returncode == 2 and words in result.stderr, result.stderr
    assert not out.exists()


def test_a_broken_preset_file_is_refused(tmp_path):
    preset = tmp_path / "broken.json"
    preset.write_text("{ 'name': 'x', __import__('os').system('echo hacked') }")
    result = run("dynamics", WALK, "--out", tmp_path / "r.npz", "--preset", preset)
    assert result.returncode == 2 and "not a valid JSON preset" in result.stderr
    assert "hacked" not in result.stdout
