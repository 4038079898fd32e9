"""Motion library: the cached features' h equals the engine's, ranking, cache validity."""
from types import SimpleNamespace

import numpy as np
import pytest

from assimilate.engine import library
from assimilate.engine.contact import ContactModel
from assimilate.engine.kinematics import kinematics
from assimilate.engine.motion import Motion
from assimilate.engine.stages.experiment import goal_from_offset, level_and_place
from assimilate.engine.stages.identify import identify
from assimilate.engine.stages.states import take, turn_and_move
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
                                                    source_rate=30.0),
                               binding=SimpleNamespace(scheme="standard"))
    return library.features_from_analysis(analysis, name, f"key-{name}", b.segment_names)


def test_window_h_equals_the_engines_h_of_the_same_windows():
    b = body()
    motion = smooth_random(b, states=10, seed=3, amplitude=0.6, batch=(7,))
    windows = Motion(motion.dt, motion.root_position[:, 2:6], motion.rotation[:, 2:6])
    expected = Evaluator(b, ContactModel()).costs(windows).h[:, 1]
    states = [library.world_states(b, Motion(motion.dt, windows.root_position[:, k], windows.rotation[:, k]))
              for k in range(4)]
    got = library.window_h(b.mass[None], b.inertia[None], b.parents, motion.dt, *states)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * expected.max())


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
    nearest = np.linalg.norm(placed.root_position[:, :2] - goal.root_position[0, :2], axis=-1).min()
    assert distance == pytest.approx(nearest, abs=1e-9)
    ranked = library.rank([features_of(b, source, "s")], start, (0.3, 1.5, 0.0))
    assert (ranked[0].s_star, ranked[0].s_star_star) == (expected.s_star, expected.s_star_star)
    assert ranked[0].score == pytest.approx(expected.h_start[expected.s_star] + expected.h_goal[expected.s_star_star],
                                            rel=1e-9)


def test_the_clip_that_holds_i_and_g_ranks_first_and_says_why():
    b = body()
    level = ContactModel(floor=0.04)  # on a sloped floor G (levelled at I) is not the placed state 60
    clips = [features_of(b, walk(b, seed=s, speed=v), f"clip{s}", level) for s, v in ((10, 1.2), (11, 0.6), (12, 1.5))]
    source = clips[1]
    start = source.state(0)  # run's default I: placing the clip at I leaves it where it is
    goal_pose = source.state(60)
    offset = goal_pose.root_position[0] - start.root_position[0]  # G = the clip's own state 60, at rest
    yaw = library._heading(source.body, library.world_states(source.body, start).position[0])
    right, forward = np.array([np.sin(yaw), -np.cos(yaw)]), np.array([np.cos(yaw), np.sin(yaw)])
    local = (float(offset[:2] @ right), float(offset[:2] @ forward), float(offset[2]))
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
    assert library.load_features(tmp_path / "missing.npz", "key-c") is None
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    assert library.load_features(corrupt, "key-c") is None
    old = tmp_path / "old.npz"
    library.save_features(old, features)
    with np.load(old) as data:
        arrays = dict(data)
    import json
    header = json.loads(bytes(arrays["header"]).decode())
    header["version"] = library.FORMAT_VERSION - 1
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(old, **arrays)
    assert library.load_features(old, "key-c") is None
    assert not list(tmp_path.glob("*.part"))


def test_cache_key_follows_content_and_settings(tmp_path):
    clip = tmp_path / "a.bvh"
    clip.write_text("HIERARCHY\n")
    key = library.cache_key(library.file_digest(clip), {"rate": 30})
    assert key == library.cache_key(library.file_digest(clip), {"rate": 30})
    assert key != library.cache_key(library.file_digest(clip), {"rate": 24})
    clip.write_text("HIERARCHY \n")
    assert key != library.cache_key(library.file_digest(clip), {"rate": 30})
