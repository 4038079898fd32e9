"""The headless command line, run as a user would: ``python -m assimilate ...`` in a subprocess."""
import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

from assimilate.engine.report import Report  # noqa: E402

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


@pytest.fixture(scope="module")
def walk_dynamics(tmp_path_factory):
    out = tmp_path_factory.mktemp("walk") / "walk.npz"
    return out, run("dynamics", WALK, "--out", out)


def test_dynamics_writes_every_documented_array_with_its_shape(walk_dynamics):
    out, result = walk_dynamics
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


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One run of the paper's experiment into a folder it makes."""
    folder = tmp_path_factory.mktemp("demo")
    mask = os.umask(0o022)
    try:
        result = run("run", "--out", folder / "new" / "demo.blend")
    finally:
        os.umask(mask)
    return folder / "new", result


def test_run_prints_the_dynamics_summary_of_the_bundled_walk_and_its_stages(demo):
    out, result = demo
    assert result.returncode == 0, result.stderr
    assert "131_01_start_walk_stop_metres.bvh" in result.stdout and "x body weight" in result.stdout
    for stage in ("identify", "complement", "compose", "quality"):
        assert any(line.startswith(stage) for line in result.stdout.splitlines()), stage
    names = sorted(p.name for p in out.iterdir())
    assert names == ["demo.blend", "demo.json"]  # and no temporary left
    for name in names:  # the user's umask (022), not mkstemp's 0600
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o644, name
    report = json.loads((out / "demo.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the report"))
    assert Report.from_json(report).to_json() == report  # every key the typed report knows, and only those
    # the map, as a map file holds it
    assert report["mapping"]["classes"]["hand_l"] == {"bones": ["LeftWrist", "lhand"], "found_by": "table:cmu_3dsmax"}
    assert report["mapping"]["format"] == "assimilate-bone-map" and report["source"]["units"] == "m"


def test_the_blend_keeps_every_result_action(demo):
    out, _ = demo
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.open_mainfile(filepath=str(out / "demo.blend"))
    stem = WALK.stem
    names = {a.name for a in bpy.data.actions}
    assert {f"{stem} | identify | M_R", f"{stem} | complement | M_C0", f"{stem} | complement | M_C1",
            f"{stem} | compose | M_T", f"{stem} | adapt | strong-muscles", f"{stem} | adapt | weak-segments",
            stem} <= names  # only standard's is played: the others are kept by their fake users
    bpy.ops.wm.read_factory_settings(use_empty=True)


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


def _walk_saying(tmp_path, name, frames, rows):
    """The walk's first ``rows`` frames under a header that says ``Frames: frames``."""
    path = _walk_with_frames(tmp_path, name, rows)
    path.write_text(path.read_text().replace(f"Frames: {rows}\n", f"Frames: {frames}\n"))
    return path


def _moved_from(frame, by):
    def move(rows):
        for n in range(frame, len(rows)):
            values = rows[n].split()
            values[0] = f"{float(values[0]) + by:.6f}"
            rows[n] = " ".join(values)
        return rows
    return move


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
    "frames_more_than_rows": (lambda d: _walk_saying(d, "cut.bvh", 200, 150),
                              "says 'Frames: 200' but has 150 frame rows"),
    "rows_more_than_frames": (lambda d: _walk_saying(d, "added.bvh", 150, 200),
                              "says 'Frames: 150' but has 200 frame rows"),
    "root_at_1e30": (lambda d: _walk_with_frames(d, "far.bvh", 200, _edit_row(lambda v: ["1e30"] + v[1:])),
                     "frame 41: Hips Xposition is 1e+30, beyond any capture"),
    "root_2_km_away": (lambda d: _walk_with_frames(d, "away.bvh", 200, _moved_from(100, 2000.0)),
                       "is 2e+03 m from where the root starts (a capture stays within 1000 m)"),
    "root_jumps_60_m": (lambda d: _walk_with_frames(d, "jump.bvh", 200, _moved_from(100, 60.0)),
                        "jumps 60 m from frame 100 to frame 101"),
    "one_rotation_channel": (lambda d: _bvh(d / "one.bvh", [
        "ROOT Hips", "{", "OFFSET 0 0 0", "CHANNELS 4 Xposition Yposition Zposition Zrotation",
        "End Site", "{", "OFFSET 0 1 0", "}", "}"], [[0, 1, 0, i] for i in range(30)]),
        "1 rotation channel(s); Blender reads none or all three"),
}


@pytest.mark.ends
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


@pytest.mark.ends
@pytest.mark.parametrize("args,words", [
    (["--preset", "no-such-preset"], "unknown preset 'no-such-preset'"),
    (["--rate", "-5"], "--rate must be a positive number"),
    (["--mass", "1e308"], "--mass must be a number from 1 to 1000"),
    (["--height", "40"], "--height must be a number from 0.3 to 3"),
    (["--map", "wing_l=Hips"], "unknown part 'wing_l'"),
    (["--map", "hand_l=NoSuchBone"], "not in the armature"),
    (["--units", "furlongs"], "unknown units"),
])
def test_bad_options_get_one_line_exit_2(tmp_path, args, words):
    out = tmp_path / "result.npz"
    result = run("dynamics", WALK, "--out", out, *args)
    assert result.returncode == 2 and words in result.stderr, result.stderr
    assert not out.exists()


@pytest.mark.ends
def test_a_clip_with_a_byte_order_mark_is_read_as_the_same_clip(tmp_path, walk_dynamics):
    marked = tmp_path / WALK.name
    marked.write_bytes(b"\xef\xbb\xbf" + WALK.read_bytes())
    result = run("dynamics", marked, "--out", tmp_path / "marked.npz")
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "marked.npz")["joint_force"],
                                  np.load(walk_dynamics[0])["joint_force"])


@pytest.mark.ends
def test_a_clip_too_long_is_refused_fast_and_frames_a_to_b_read_a_part(tmp_path):
    long = _walk_with_frames(tmp_path, "long.bvh", 995, lambda rows: (rows * 81)[:80010])  # 20,003 states
    out = tmp_path / "out" / "long.npz"
    refused = run("dynamics", long, "--out", out)
    assert refused.returncode == 2 and not out.parent.exists(), refused.stderr
    assert ("the clip has 80010 frames of 31 joints, more than Blender's importer reads in 2 GB (900,000 frames x "
            "joints): use a part of it, e.g. --frames 1-29032 (in Blender: the action's Manual Frame Range)"
            ) in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    states = run("dynamics", long, "--out", out, "--frames", "1-29032", "--rate", "120")
    assert states.returncode == 2 and "more than 7500: use a part of it, e.g. --frames 1-7500" in states.stderr
    part = run("dynamics", long, "--out", out, "--frames", "101-500")
    assert part.returncode == 0, part.stderr
    data = np.load(out)
    assert len(data["root_position"]) == 100 and data["source_frames"][0] == 101  # (500 - 101) / 4 + 1 states
    for frames, words in (("500-101", "--frames takes A-B"), ("1-99999", "not within the clip's frames 1 to 80010")):
        bad = run("dynamics", long, "--out", tmp_path / "x.npz", "--frames", frames)
        assert bad.returncode == 2 and words in bad.stderr and "Traceback" not in bad.stderr, frames


@pytest.mark.ends
def test_an_output_that_is_an_input_is_refused_and_the_input_kept(tmp_path):
    source = tmp_path / "walk.bvh"
    source.write_bytes(WALK.read_bytes())
    (tmp_path / "walk.npz").symlink_to(source)
    os.link(source, tmp_path / "hard.bvh")
    cases = [("dynamics", source, "--out", tmp_path / "walk.npz"),  # through a link
             ("run", "--source", source, "--bvh", source, "--preset", "standard", "--out", tmp_path / "x.blend"),
             ("run", "--source", source, "--bvh", tmp_path / "hard.bvh", "--preset", "standard",  # a hard link
              "--out", tmp_path / "x.blend")]
    for args in cases:
        result = run(*args)
        assert result.returncode == 2 and "would overwrite an input" in result.stderr, result.stderr
    assert source.read_bytes() == WALK.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hard.bvh", "walk.bvh", "walk.npz"]


@pytest.mark.ends
def test_a_run_that_cannot_write_one_output_writes_none_and_makes_no_folder(tmp_path):
    (tmp_path / "x.json").write_text("earlier report")
    (tmp_path / "y.bvh").write_text("earlier motion")
    (tmp_path / "x.blend").mkdir()  # the .blend's name is taken by a folder
    result = run("run", "--out", tmp_path / "x.blend", "--bvh", tmp_path / "y.bvh", "--preset", "standard")
    assert result.returncode == 2 and "--out names a folder, not a file" in result.stderr, result.stderr
    assert (tmp_path / "x.json").read_text() == "earlier report"
    assert (tmp_path / "y.bvh").read_text() == "earlier motion"
    bad = run("run", "--source", tmp_path / "y.bvh", "--out", tmp_path / "new" / "deeper" / "z.blend")
    assert bad.returncode == 2 and "not a BVH file" in bad.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.blend", "x.json", "y.bvh"]  # no "new" folder


@pytest.mark.ends
@pytest.mark.parametrize("document, words", [
    ('{"name": "big", "mass_kg": 1e308}', "mass_kg must be a number from 1 to 1000, got 1e+308"),
    ('{"name": "big", "parts": {"head": {"C_m": 1e308}}}', "head.C_m must be a number from 0.01 to 100"),
    ('{"name": "big", "parts": {"head": {"C_b": 1e-308}}}', "head.C_b must be a number from 0.01 to 100"),
    ('{"name": "deep", "parts": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested more than 8 levels deep"),
    ('{"name": "long", "mass_kg": [' + ", ".join(["1.5"] * 200_000) + "]}", "mass_kg must be a number, got [1.5,"),
])
def test_a_preset_out_of_bounds_is_refused_in_one_short_line(tmp_path, document, words):
    preset = tmp_path / "odd.json"
    preset.write_text(document)
    result = run("dynamics", WALK, "--out", tmp_path / "r.npz", "--preset", preset)
    assert result.returncode == 2 and words in result.stderr, result.stderr[:300]
    assert len(result.stderr) < 300 and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.json"]


@pytest.mark.ends
def test_a_broken_preset_file_is_refused(tmp_path):
    preset = tmp_path / "broken.json"
    preset.write_text("{ 'name': 'x', __import__('os').system('echo hacked') }")
    result = run("dynamics", WALK, "--out", tmp_path / "r.npz", "--preset", preset)
    assert result.returncode == 2 and "not a valid JSON preset" in result.stderr
    assert "hacked" not in result.stdout
