"""Motion library: the cached features' h equals the engine's, ranking, cache validity."""
import dataclasses
import weakref
from types import SimpleNamespace

import numpy as np
import pytest

from assimilate.engine import library
from assimilate.engine.body import Body
from assimilate.engine.contact import ContactModel, sole_positions
from assimilate.engine.estimate import world_states
from assimilate.engine.files import load_arrays, save_arrays_atomic
from assimilate.engine.kinematics import forward_kinematics, kinematics
from assimilate.engine.motion import Motion
from assimilate.engine.placement import goal_from_offset, level_and_place, nearest_bend, turn_and_move
from assimilate.engine.stages.identify import identify
from assimilate.engine.stages.states import take
from assimilate.engine.stages.transitions import Evaluator

from synthetic import body, smooth_random

SLOPED = ContactModel(floor=0.04, slope=np.array([0.02, -0.015]))


def walk(b, states=80, seed=0, speed=1.2, yaw=0.0, shift=(0.0, 0.0)):
    """A clip that travels forward (the standard body faces -Y) while its joints swing."""
    motion = smooth_random(b, states=states, seed=seed, amplitude=0.5)
    root = motion.root_position.copy()
    root[:, 1] -= speed * np.arange(states) * motion.dt
    moved = Motion(motion.dt, root, motion.rotation)
    return turn_and_move(b, moved, yaw, root[0], np.array([*shift, 0.0]))


def features_of(b, motion, name, contact=SLOPED):
    kin = kinematics(b, motion)
    analysis = SimpleNamespace(body=b, motion=motion, dynamics=SimpleNamespace(kinematics=kin, contact_model=contact),
                               info=SimpleNamespace(source_frames=np.arange(motion.state_count) + 1.0,
                                                    source_rate=30.0, frame_range=(1.0, motion.state_count + 0.5)),
                               binding=SimpleNamespace(scheme="standard"))
    return library.features_from_analysis(analysis, name, f"key-{name}", b.segment_names)


def test_identify_costs_equal_identify_on_the_placed_source():
    """Placement by moving I and G into the clip's frame gives identify's h exactly (sloped floor, turned clip)."""
    b = body()
    source = walk(b, seed=1, yaw=0.7, shift=(2.0, -1.0))
    reference = walk(b, seed=2, yaw=-0.4, shift=(-3.0, 5.0))
    start = take(reference, 5)
    goal = goal_from_offset(b, start, (0.3, 1.5, 0.0))
    placed, contact = level_and_place(b, source, SLOPED, start)
    expected = identify(Evaluator(b, contact), placed, start, goal)
    h_start, h_goal, distance = library.identify_costs(features_of(b, source, "s"), start, goal)
    scale = np.nanmax(expected.h_start)
    np.testing.assert_allclose(h_start, expected.h_start, rtol=1e-9, atol=1e-9 * scale, equal_nan=True)
    np.testing.assert_allclose(h_goal, expected.h_goal, rtol=1e-9, atol=1e-9 * np.nanmax(expected.h_goal),
                               equal_nan=True)
    bend, nearest = nearest_bend(placed.root_position[:, :2], goal.root_position[0, :2])  # as run bends it
    straight = np.linalg.norm(placed.root_position[:, :2] - goal.root_position[0, :2], axis=-1).min()
    assert distance == pytest.approx(nearest, abs=1e-9) and nearest < straight - 0.01 and bend != 0.0
    ranked = library.rank([features_of(b, source, "s")], start, (0.3, 1.5, 0.0))
    assert (ranked[0].s_star, ranked[0].s_star_star) == (expected.s_star, expected.s_star_star)
    assert ranked[0].score == pytest.approx(expected.h_start[expected.s_star] + expected.h_goal[expected.s_star_star],
                                            rel=1e-9)


def lowest_sole(b, state):
    _, frames, position = forward_kinematics(b, state)
    return float(sole_positions(b, position, frames)[0, ..., 2].min())


def test_the_clip_that_holds_i_and_g_ranks_first_and_says_why():
    b = body()
    level = ContactModel(floor=0.04)  # on a sloped floor G (levelled at I) is not the placed state 60
    clips = [features_of(b, walk(b, seed=s, speed=v), f"clip{s}", level) for s, v in ((10, 1.2), (11, 0.6), (12, 1.5))]
    source = clips[1]
    start = source.state(0)  # run's default I: placing the clip at I leaves it where it is
    goal_pose = source.state(60)
    offset = goal_pose.root_position[0] - start.root_position[0]  # G = the clip's own state 60, at rest
    yaw = library._heading(source.body, world_states(source.body, start).position[0])
    right, forward = np.array([np.sin(yaw), -np.cos(yaw)]), np.array([np.cos(yaw), np.sin(yaw)])
    rise = lowest_sole(source.body, goal_pose) - lowest_sole(source.body, start)  # up lifts G's soles over I's
    local = (float(offset[:2] @ right), float(offset[:2] @ forward), rise)
    ranked = library.rank(clips, start, local, goal_pose)
    assert [c.rank for c in ranked] == [1, 2, 3]
    best = ranked[0]
    assert best.name == "clip11" and best.s_star_star == 60 and best.h_goal == pytest.approx(0.0, abs=1e-9)
    assert best.score < 0.5 * ranked[1].score
    assert best.goal_distance == pytest.approx(0.0, abs=1e-9)
    assert best.reusable_states == 61 - best.s_star
    assert f"frame {best.s_star + 1}" in best.explain() and "frame 61" in best.explain()
    assert f"{best.reusable_states} of 80" in best.explain()


def test_a_goal_far_from_a_clips_path_ranks_it_last_with_the_reason():
    b = body()
    near, far = features_of(b, walk(b, seed=20, speed=1.2), "near"), features_of(b, walk(b, seed=21, speed=0.1), "far")
    ranked = library.rank([far, near], near.state(0), (0.0, 2.5, 0.0))
    assert [c.name for c in ranked] == ["near", "far"]
    assert not ranked[1].reachable and "refuse" in ranked[1].explain()


def test_ranking_a_stream_of_clips_lets_each_go_once_it_is_scored():
    """A library of any size ranks holding a clip or two: rank keeps no clip's features."""
    b = body()
    made, alive_when_made = [], []

    def stream():
        for n in range(5):
            alive_when_made.append(sum(ref() is not None for ref in made))
            clip = features_of(b, walk(b, states=40, seed=30 + n), f"c{n}")
            made.append(weakref.ref(clip))
            yield clip
            del clip

    ranked = library.rank(stream(), take(walk(b, seed=30), 0), (0.0, 1.0, 0.0))
    assert sorted(c.name for c in ranked) == [f"c{n}" for n in range(5)]
    assert max(alive_when_made) <= 1  # the one rank is scoring when it asks for the next
    assert all(ref() is None for ref in made)


def test_cache_round_trip_and_what_is_never_trusted(tmp_path):
    b = body()
    features = features_of(b, walk(b, states=30, seed=4), "c")
    path = library.cache_path(tmp_path, "c.bvh", {"rate": 30})
    library.save_features(path, features)
    loaded = library.load_features(path, "key-c")
    assert loaded is not None and loaded.name == "c" and loaded.skeleton == tuple(b.segment_names)
    for name in ("quaternion", "position", "com_position", "rotation", "root_position"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(features, name))
    assert library.load_features(path, "key-other") is None  # changed content or settings
    assert library.load_features(tmp_path / "missing.features", "key-c") is None
    corrupt = tmp_path / "corrupt.features"
    corrupt.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    assert library.load_features(corrupt, "key-c") is None
    old = tmp_path / "old.features"
    library.save_features(old, features)
    rewrite(old, lambda header, arrays: header.update(version=library.FORMAT_VERSION - 1))
    assert library.load_features(old, "key-c") is None
    assert not list(tmp_path.glob("*.part"))


def test_caching_a_clip_again_removes_the_npz_an_older_version_kept_for_it(tmp_path):
    b = body()
    features = features_of(b, walk(b, states=20, seed=9), "c")
    path = library.cache_path(tmp_path, "c.bvh", {"rate": 30})
    old, other = path.with_suffix(".npz"), tmp_path / "d.bvh.0123456789abcdef.npz"
    np.savez(old, header=np.zeros(3, np.uint8))
    np.savez(other, header=np.zeros(3, np.uint8))
    assert library.load_features(old, "key-c") is None  # an .npz is never read as features
    library.save_features(path, features)
    assert path.exists() and not old.exists()
    assert other.exists()  # another clip's is left for that clip


def rewrite(path, change):
    """Edit a cache file's header and arrays in place: ``change(header, arrays)``."""
    header, arrays = load_arrays(path)
    change(header, arrays)
    save_arrays_atomic(path, header, arrays)


def assert_same_body(got, expected):
    assert isinstance(got, Body)
    for field in dataclasses.fields(Body):
        a, b = getattr(got, field.name), getattr(expected, field.name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, field.name
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:
            assert type(a) is type(b) and a == b, field.name


def test_the_cache_holds_every_field_of_the_body():
    assert {f.name for f in dataclasses.fields(Body)} == {*library._BODY_NAMES, *library._BODY_ARRAYS, "preset"}


def test_features_saved_and_loaded_have_the_analysis_body_field_by_field(tmp_path):
    """The whole Body comes back: arrays bit for bit, names, host parts, sole points and the preset."""
    b = body()  # the built-in standard preset, whose shares to_json would round
    b = b.with_preset(dataclasses.replace(b.preset.with_strengths(C_m={"thigh_l": 1.5}, C_b={"head": 0.7}),
                                          name="custom", height=None))
    features = features_of(b, walk(b, states=20, seed=5), "c")
    assert features.body is b  # features_from_analysis keeps the analysis's own body
    path = tmp_path / "c.features"
    library.save_features(path, features)
    loaded = library.load_features(path, "key-c")
    assert_same_body(loaded.body, b)
    assert loaded.body.preset == b.preset and loaded.body.preset.height is None
    np.testing.assert_array_equal(loaded.body.rest_sole_points(), b.rest_sole_points())
    for name in ("q", "p", "c", "mass"):
        np.testing.assert_array_equal(loaded.planes[name], features.planes[name])
    start = take(walk(b, seed=6), 3)
    assert library.rank([loaded], start) == library.rank([features], start)


def test_a_cache_of_the_old_format_is_rebuilt(tmp_path):
    """Version 1 held only some body fields (no host parts, lengths, strengths, axes, soles, preset)."""
    b = body()
    features = features_of(b, walk(b, states=20, seed=7), "c")
    path = tmp_path / "c.features"

    def version_1(header, arrays):  # the body as version 1 wrote it
        body_fields = {"parents": b.parents, "joint_offset": b.joint_offset, "rest_rotation": b.rest_rotation,
                       "com": b.com, "mass": b.mass, "inertia": b.inertia}
        del arrays["body_integers"], arrays["body_reals"], header["host_part"], header["preset"]
        arrays.update({f"body_{name}": value for name, value in body_fields.items()})
        header["version"] = 1

    library.save_features(path, features)
    rewrite(path, version_1)
    assert library.load_features(path, "key-c") is None
    rewrite(path, lambda header, arrays: header.update(version=library.FORMAT_VERSION))  # and not by its contents
    assert library.load_features(path, "key-c") is None


@pytest.mark.parametrize("change", [
    lambda h, a: a.update(body_reals=a["body_reals"][:-1]),
    lambda h, a: a.update(body_reals=a["body_reals"].reshape(-1, 3)),
    lambda h, a: a.update(body_integers=np.append(a["body_integers"], 0)),
    lambda h, a: a.update(body_integers=a["body_integers"].astype(float)),
    lambda h, a: a["body_integers"].__setitem__(-1, 100),  # a sole segment
    lambda h, a: a["body_integers"].__setitem__(2, 5),  # a parent after its child
    lambda h, a: a["body_reals"].__setitem__(0, np.nan),
    lambda h, a: a.pop("body_reals"),
    lambda h, a: h.update(host_part=h["host_part"][:-1]),
    lambda h, a: h.update(segment_names=[]),
    lambda h, a: h["preset"].update(mass_kg=-1.0),
    lambda h, a: h["preset"]["parts"]["head"].update(mass_share=0.5),
    lambda h, a: h.update(preset="standard"),
], ids=["short arrays", "arrays not flat", "long integers", "float integers", "sole segment", "parents",
        "nan", "no arrays", "host parts", "no segments", "preset mass", "preset shares", "preset not a document"])
def test_a_cache_with_a_bad_body_is_rebuilt(tmp_path, change):
    b = body()
    path = tmp_path / "c.features"
    library.save_features(path, features_of(b, walk(b, states=20, seed=8), "c"))
    assert library.load_features(path, "key-c") is not None
    rewrite(path, change)
    assert library.load_features(path, "key-c") is None


def test_a_cache_is_current_only_for_its_clips_content_and_settings(tmp_path):
    b = body()
    settings = {"rate": 30}
    key = library.cache_key("digest", settings)
    path = library.cache_path(tmp_path, "c.bvh", settings)
    features = dataclasses.replace(features_of(b, walk(b, states=20, seed=12), "c"), key=key)
    assert not library.cache_is_current(path, key)  # none yet
    library.save_features(path, features)
    assert library.cache_is_current(path, key) and library.load_features(path, key) is not None  # the same rule
    assert not library.cache_is_current(path, library.cache_key("other digest", settings))  # the clip changed
    assert not library.cache_is_current(path, library.cache_key("digest", {"rate": 60}))
    rewrite(path, lambda header, arrays: header.update(version=library.FORMAT_VERSION - 1))
    assert not library.cache_is_current(path, key)


def test_a_damaged_cache_entry_is_rebuilt_though_well_formed(tmp_path):
    b = body()
    path = tmp_path / "c.features"
    library.save_features(path, features_of(b, walk(b, states=20, seed=13), "c"))
    data = bytearray(path.read_bytes())
    data[-100] ^= 0x10  # a bit of the last array: the file's layout, header and shapes are untouched
    path.write_bytes(bytes(data))
    assert library.cache_is_current(path, "key-c")  # its header still says it is
    assert library.load_features(path, "key-c") is None


def test_the_last_frame_of_a_clip_is_inside_it():
    b = body()
    features = features_of(b, walk(b, states=20, seed=14), "c")  # states at frames 1..20, the clip to 20.5
    assert features.state_index(20.5) == 19 and features.state_index(1) == 0
    with pytest.raises(ValueError, match=r"outside the clip \(frames 1 to 20\.5\)"):
        features.state_index(20.6)


def test_cache_key_follows_content_and_settings(tmp_path):
    clip = tmp_path / "a.bvh"
    clip.write_text("HIERARCHY\n")
    key = library.cache_key(library.file_digest(clip), {"rate": 30})
    assert key == library.cache_key(library.file_digest(clip), {"rate": 30})
    assert key != library.cache_key(library.file_digest(clip), {"rate": 24})
    clip.write_text("HIERARCHY \n")
    assert key != library.cache_key(library.file_digest(clip), {"rate": 30})
