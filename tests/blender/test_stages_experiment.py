"""The paper's experiment and other real clips through all four stages (Blender's importer)."""
import json
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.ends  # the engine's stages on real clips: see tests/conftest.py

from conftest import REPO, require_clip  # noqa: E402

from assimilate.blender.bvh import new_empty_scene  # noqa: E402
from assimilate.blender.clips import clip_of, import_clip  # noqa: E402
from assimilate.engine.contact import sole_positions  # noqa: E402
from assimilate.engine.kinematics import forward_kinematics  # noqa: E402
from assimilate.engine.parts import load_preset  # noqa: E402
from assimilate.engine.rotations import quat_conjugate, quat_multiply, quat_to_rotvec  # noqa: E402
from assimilate.engine.run import RunRequest, StateChoice, run_clip  # noqa: E402
from assimilate.engine.stages.gap import STEP_CROUCH, Footing  # noqa: E402
from assimilate.engine.stages.transitions import Evaluator, hold_ends  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
ARMS = ("upperarm_l", "upperarm_r", "forearm_l", "forearm_r")
LEGS = ("thigh_l", "thigh_r", "calf_l", "calf_r")
HIPS_AND_LEGS = LEGS + ("pelvis",)
_cache = {}


def experiment(path=WALK, offset=(0.0, 3.0, 0.0), presets=("strong-muscles", "weak-segments")):
    key = (str(path), offset, presets)
    if key not in _cache:
        new_empty_scene()
        obj = import_clip(path)
        characters = {name: load_preset(name) for name in ("standard",) + presets}
        result = run_clip(RunRequest(clip_of(obj, obj.animation_data.action), goal_offset=offset,
                                     characters=characters))
        _cache[key] = result.analysis, result.start, result.goal, result.generation
    return _cache[key]


def test_the_papers_experiment_ends_at_the_goal_with_a_contiguous_reused_part():
    analysis, start, goal, generation = experiment()
    report = generation.report.to_json()
    for name, motion in generation.adapted.items():
        assert np.linalg.norm(motion.root_position[-1] - goal.root_position[0]) < 0.01, name
        angle = np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(goal.rotation[0]), motion.rotation[-1])),
                               axis=-1)
        assert np.degrees(angle).max() < 1.0, name
        np.testing.assert_allclose(motion.root_position[0], start.root_position[0], atol=1e-9)
    composition = generation.composition
    reused = composition.source_index[composition.reused[0]:composition.reused[1]]
    ident = generation.identification
    np.testing.assert_array_equal(reused, np.arange(ident.s_star, ident.s_star_star + 1))
    assert 0 < ident.s_star < ident.s_star_star < analysis.motion.state_count - 1
    assert report["lengths"]["M_T"] == composition.motion.state_count
    assert report["lengths"]["M_R"] >= 0.5 * report["lengths"]["M_S"]  # most of the walk is reused


def test_the_walk_is_bent_toward_the_goal_so_that_it_ends_nearer_it():
    """The walk was captured some 10 degrees off the way its first frame faces, so G, 3 m ahead of
    I, lies 0.69 m from its straight path; bent toward G, it passes 0.31 m from it."""
    _, start, goal, generation = experiment()
    placement = generation.report.to_json()["placement"]
    assert 0.0 < placement["bend_deg"] <= 30.0
    assert placement["goal_distance_m"]["bent"] < 0.6 * placement["goal_distance_m"]["straight"]
    placed = generation.placed_source
    np.testing.assert_allclose(placed.root_position[0], start.root_position[0], atol=1e-9)  # still starts at I
    reach = np.linalg.norm(placed.root_position[:, :2] - goal.root_position[0, :2], axis=-1).min()
    assert reach == pytest.approx(placement["goal_distance_m"]["bent"], abs=0.05)


def test_each_complement_lowers_its_gap_cost_and_junctions_stay_within_the_source():
    _, _, _, generation = experiment()
    for gap in generation.complements:
        assert gap.gap_cost_after <= gap.gap_cost_before
        if gap.states.state_count:
            assert gap.gap_cost_after < 0.01 * gap.gap_cost_before
    assert any(gap.states.state_count for gap in generation.complements)  # the 3 m goal needs M_C1
    junctions = generation.composition.junctions
    for name, quality in generation.report.to_json()["quality"].items():
        assert quality["junction_jump_ratio"] <= 1.0, name
        per_junction = quality["junction_jump_ratios"]
        assert [int(j) for j in per_junction] == junctions  # every junction, by its state in M_T
        assert max(per_junction.values()) == quality["junction_jump_ratio"]
        figures = [v for v in quality.values() if not isinstance(v, dict)] + list(quality["planted_sole_height_cm"].values())
        assert np.isfinite(figures).all()


def test_adapted_characters_keep_the_feet_where_the_standard_character_plants_them():
    from assimilate.engine.stages.legs import legs_of
    analysis, _, _, generation = experiment()
    body = analysis.body
    standard = generation.adapted["standard"]
    planted = Evaluator(body, generation.contact).dynamics(standard).planted.all(axis=-1)  # (T, 2) whole soles down
    _, frames, standard_position = forward_kinematics(body, standard)
    reference = sole_positions(body, standard_position, frames)  # (T, 2, 3, 3)
    legs = legs_of(body, frames, standard_position)
    assert len(legs) == 2 and planted.sum() > 20  # the walk's feet are down most of the time
    for name in ("strong-muscles", "weak-segments"):
        motion = generation.adapted[name]
        _, frames, position = forward_kinematics(body, motion)
        slip = np.linalg.norm(sole_positions(body, position, frames) - reference, axis=-1).max(axis=-1)  # (T, 2)
        for leg in legs:  # exactly where the leg reaches; where even a straight leg cannot, as near as it gets
            down = planted[:, leg.side]
            length = sum(np.linalg.norm(standard_position[0, b] - standard_position[0, a])
                         for a, b in ((leg.thigh, leg.calf), (leg.calf, leg.foot)))
            short = np.maximum(np.linalg.norm(position[:, leg.thigh] - standard_position[:, leg.foot], axis=-1)
                               - length, 0.0)  # (T,) m the hip is too far from M_T's ankle for a straight leg
            assert np.all(slip[down, leg.side] < short[down] + 1e-6), name
            assert short[down].max() < 0.01 and np.mean(short[down] == 0.0) > 0.9, name
        turned = quat_to_rotvec(quat_multiply(quat_conjugate(standard.rotation), motion.rotation))
        assert np.degrees(np.linalg.norm(turned, axis=-1)).max() > 2.0, name  # the body did change


@pytest.mark.parametrize("path", [WALK, "12_01_walk.bvh"])
def test_adapted_knees_never_fold_further_back_than_the_capture(path):
    from assimilate.engine.stages.legs import knee_flexion, legs_of
    if isinstance(path, str):
        path = require_clip("cmu", path)
    analysis, _, _, generation = experiment(path, offset=(0.0, 3.0 if path == WALK else 2.0, 0.0))
    body, standard = analysis.body, generation.composition.motion
    _, frames, position = forward_kinematics(body, standard)
    legs = legs_of(body, frames, position)
    assert len(legs) == 2
    def flexion(motion):  # (2, T) degrees
        quat, _, position = forward_kinematics(body, motion)
        return np.degrees(knee_flexion(body, legs, quat, position))

    captured = np.minimum(flexion(standard), 0.0)  # the capture's own overextension
    for name in ("strong-muscles", "weak-segments"):
        assert np.all(flexion(generation.adapted[name]) > captured - 0.5), name


def test_the_report_says_what_adapt_changed_and_weak_segments_walk_steadier():
    _, _, _, generation = experiment()
    adaptation = generation.report.to_json()["adaptation"]
    assert set(adaptation) == {"strong-muscles", "weak-segments"}
    for name, summary in adaptation.items():
        assert summary["objective_after"] <= summary["objective_before"], name
        assert len(summary["amplitude"]) == 16 and np.isfinite(list(summary["amplitude"].values())).all()
    weak = adaptation["weak-segments"]
    assert weak["objective_after"] < 0.8 * weak["objective_before"]
    assert weak["bob"] < 0.9  # segments half as strong: the body rises and falls less with each step


def test_strong_muscles_widen_the_arm_swing():
    _, _, _, generation = experiment()
    rom = generation.report.to_json()["range_of_motion"]
    assert sum(rom["strong-muscles"][p] for p in ARMS) > 1.01 * sum(rom["standard"][p] for p in ARMS)


def test_strong_muscles_widen_the_leg_swing():
    _, _, _, generation = experiment()
    rom = generation.report.to_json()["range_of_motion"]
    assert sum(rom["strong-muscles"][p] for p in LEGS) > 1.01 * sum(rom["standard"][p] for p in LEGS)


@pytest.mark.parametrize("sub, name, offset", [(None, WALK, (0.0, 3.0, 0.0)),
                                              ("accad", "Male1_B3_Walk.bvh", (0.0, 2.0, 0.0))])
def test_a_knee_the_capture_straightens_on_a_foothold_straightens_there_for_every_character(sub, name, offset):
    # a pelvis that sways or surges a little more brings the hip a few millimetres nearer the
    # foothold, and a nearly straight knee bends degrees for it: the bundled walk's weak character
    # bent a knee M_T has straight there by 13 degrees, the ACCAD walk's strong one by 12 (at heel
    # strike: it walked on bent knees)
    from assimilate.engine.stages.legs import STRAIGHT_KNEE, ik_flexion, legs_of
    path = WALK if sub is None else require_clip(sub, name)
    analysis, _, _, generation = experiment(path, offset=offset)
    body, motion = analysis.body, generation.adapted["standard"]
    quat, frames, position = forward_kinematics(body, motion)
    legs = legs_of(body, frames, position)
    straight = ik_flexion(body, legs, quat, position)
    planted = Evaluator(body, generation.contact).dynamics(motion).planted.any(axis=-1)  # (T, 2)
    held = {side: planted[:, side] & (flexion < STRAIGHT_KNEE) for side, flexion in straight.items()}
    assert any(h.any() for h in held.values())
    for character, adapted in generation.adapted.items():
        quat, _, position = forward_kinematics(body, adapted)
        for side, flexion in ik_flexion(body, legs, quat, position).items():
            if held[side].any():
                assert np.degrees(flexion[held[side]] - straight[side][held[side]]).max() < 3.0, (character, side)


def test_weak_segments_change_the_legs_and_hips_more_than_the_arms():
    _, _, _, generation = experiment()
    rom = generation.report.to_json()["range_of_motion"]

    def change(parts):
        return sum(abs(rom["weak-segments"][p] - rom["standard"][p]) / rom["standard"][p] for p in parts) / len(parts)

    assert change(HIPS_AND_LEGS) > change(ARMS)


@pytest.mark.parametrize("name", ["Male1_C20_Run2Jump2Walk.bvh", "Female1_B09_WalkTurnLeft90.bvh",
                                  "Male1_B25_CrouchToWalk.bvh"])
def test_other_real_clips_run_through_all_stages(name):
    path = require_clip("accad", name)
    analysis, start, goal, generation = experiment(path, offset=(0.0, 2.0, 0.0))
    for character, motion in generation.adapted.items():
        assert np.isfinite(motion.root_position).all() and np.isfinite(motion.rotation).all()
        assert np.linalg.norm(motion.root_position[-1] - goal.root_position[0]) < 0.01, character


@pytest.mark.parametrize("name", ["01_01_jumps.bvh", "08_01_walk_daz.bvh"])
def test_a_generated_motion_reaches_s_star_and_g_as_smoothly_as_the_capture_moves(name):
    # the loads barely see a light segment stopping dead: the jumps' left forearm reached G at 4.9
    # times the capture's 95th percentile of velocity change, the daz walk's left foot at 2.8
    _, _, _, generation = experiment(require_clip("cmu", name), offset=(0.0, 2.0, 0.0))
    composition = generation.composition
    arrivals = (composition.reused[0], composition.motion.state_count - 1)  # S*, G
    for character, quality in generation.report.to_json()["quality"].items():
        for state in arrivals:
            assert quality["junction_jump_ratios"][str(state)] <= 1.0, (character, state)


@pytest.mark.parametrize("sub, name", [("cmu", "12_01_walk.bvh"), ("accad", "Male1_B25_CrouchToWalk.bvh")])
def test_a_generated_motion_leaves_s_star_star_without_turning_a_leg_at_it(sub, name):
    # sent straight towards G's pose, 12_01's swinging right calf turned at S** at 1.66 times the
    # capture's 95th percentile of velocity change, the crouch's at 1.21; eased out, it goes on first
    _, _, _, generation = experiment(require_clip(sub, name), offset=(0.0, 2.0, 0.0))
    s_star_star = generation.composition.reused[1] - 1
    for character, quality in generation.report.to_json()["quality"].items():
        assert quality["junction_jump_ratios"][str(s_star_star)] <= 1.0, character


@pytest.mark.parametrize("sub, name", [(None, WALK), ("cmu", "12_01_walk.bvh"), ("accad", "Male1_B25_CrouchToWalk.bvh"),
                                       ("accad", "Male1_B3_Walk.bvh")])
def test_complemented_states_keep_the_feet_out_of_the_floor(sub, name):
    # the search moves the root and joints towards G regardless of the floor: the walk's M_C1 (G
    # 3 m ahead) had a foot 1.3 cm into it; with G 2 m ahead, 12_01's 2.3 cm, ACCAD's walk's 4.2 cm,
    # and the crouch-to-walk's straight stance leg, lowered towards the crouch at G, 12 cm
    from assimilate.engine.stages.legs import sole_depth
    path, offset = (WALK, (0.0, 3.0, 0.0)) if sub is None else (require_clip(sub, name), (0.0, 2.0, 0.0))
    analysis, _, _, generation = experiment(path, offset=offset)
    composition = generation.composition
    for character, motion in generation.adapted.items():
        depth = sole_depth(analysis.body, generation.contact, motion)  # (T, 2) m below the planted height
        T, (s_star, after_s_star_star) = motion.state_count, composition.reused
        for ends, inner in (((0, s_star), slice(1, s_star)), ((after_s_star_star - 1, T - 1), slice(after_s_star_star, T - 1))):
            deepest = np.maximum(depth[list(ends)].max(axis=0), 0.0)  # per foot, the gap's ends
            assert np.all(depth[inner] <= deepest + 5e-3), (character, ends)  # within the capture's own scatter


@pytest.mark.parametrize("sub, name, offset", [(None, WALK, (0.0, 3.0, 0.0)),
                                              ("accad", "Male1_B3_Walk.bvh", (0.0, 2.0, 0.0)),
                                              ("cmu", "12_01_walk.bvh", (1.0, 2.0, 0.0)),
                                              ("cmu", "08_01_walk_daz.bvh", (0.0, 4.0, 0.0)),
                                              ("accad", "Female1_B09_WalkTurnLeft90.bvh", (0.0, 4.0, 0.0)),
                                              ("accad", "Male1_B25_CrouchToWalk.bvh", (0.0, 2.0, 0.0))])
def test_feet_that_must_move_into_g_s_stance_step_there_and_the_floor_bears_the_body(sub, name, offset):
    # the search moves both feet towards G's footholds at once: the bundled walk's M_C1 slid them
    # 30-50 cm in 8 states with neither planted, and only the residual force held the body up
    # (RMS 723 N, about its weight); the ACCAD walk's (G 2 m ahead) 601 N. 12_01 leaves its walk
    # mid-stride for a G 1 m to the side (483 N): the steps go on as the walk came into S**.
    # 08_01's right foot lands at S** with its toes up (731 N: it stopped dead where it was, not
    # on the floor); the turn's left foot is still in the air at S** (403 N: its knee stopped dead).
    # The crouch-to-walk's feet slide slowly enough to count as down at every state, but nothing
    # bears the body as it stops there (102 N)
    path = WALK if sub is None else require_clip(sub, name)
    analysis, _, _, generation = experiment(path, offset=offset)
    _, after_s_star_star = generation.composition.reused
    for character, motion in generation.adapted.items():
        body = analysis.body if character == "standard" else analysis.body.with_preset(load_preset(character))
        dyn = Evaluator(body, generation.contact).dynamics(hold_ends(motion))
        inner = slice(after_s_star_star + 1, motion.state_count + 1)  # M_C1 and G (dyn holds the ends still)
        assert np.all(dyn.planted[inner].any(axis=(-1, -2))), character  # a foot down at every state
        residual = np.linalg.norm(dyn.residual_force[inner], axis=-1)
        assert np.sqrt(np.mean(residual ** 2)) < 0.1 * body.total_mass * 9.81, character


def _from_the_rest_pose(path, offset=(0.0, 2.0, 0.0)):
    """The body, the first three stages from the rest pose to it moved by ``offset`` on the clip
    at ``path``, and M_T's dynamics with its ends held still."""
    new_empty_scene()
    obj = import_clip(path)
    result = run_clip(RunRequest(clip_of(obj, obj.animation_data.action), StateChoice(rest=True), goal_offset=offset,
                                 stop_after="compose"))
    body, generation = result.analysis.body, result.generation
    return body, generation, Evaluator(body, generation.contact).dynamics(hold_ends(generation.composition.motion))


@pytest.mark.parametrize("sub, name", [(None, WALK.name), ("cmu", "12_01_walk.bvh"), ("accad", "Male1_B3_Walk.bvh"),
                                       ("accad", "Female1_B09_WalkTurnLeft90.bvh"), ("cmu", "08_01_walk_daz.bvh")])
def test_from_the_rest_pose_the_steps_reach_the_walk_as_it_goes_on(sub, name):
    # reached at rest, a walk's S* changed the root's pace at once: 12_01's M_T needed 735 N of
    # residual force there, the ACCAD walk's 1598 N (about its weight and three times it); 08_01's
    # S* is its second state, its right foot swinging with no take-off to follow, and a chain
    # whose joints and foot reached it at rest was refused: the glide needed 2327 N there
    body, generation, dyn = _from_the_rest_pose(WALK if sub is None else require_clip(sub, name))
    s_star, _ = generation.composition.reused
    assert generation.report.to_json()["lengths"]["M_C0"] > 0
    assert np.all(dyn.planted[1:s_star + 2].any(axis=(-1, -2)))  # I, M_C0 and S*: a foot down at each
    assert np.linalg.norm(dyn.residual_force[s_star + 1]) < 0.1 * body.total_mass * 9.81


@pytest.mark.parametrize("name, offset", [("Male1_B3_Walk.bvh", (0.0, 2.0, 0.0)),
                                          ("Male1_B25_CrouchToWalk.bvh", (0.0, 1.0, 0.0)),
                                          ("Male1_B3_Walk.bvh", (0.0, 4.0, 0.0)),
                                          ("Male1_B25_CrouchToWalk.bvh", (0.0, 2.0, 0.0)),
                                          ("Male1_B25_CrouchToWalk.bvh", (1.0, 2.0, 0.0)),
                                          ("Male1_B3_Walk.bvh", (1.0, 2.0, 0.0))])
def test_into_the_rest_pose_the_walk_stops_in_steps_not_at_once(name, offset):
    # the gap glided and the root stopped dead at S** (1700-2100 N of residual force there):
    # G, the rest pose, stands half a metre to the side of the walk's S**, and one step each stood
    # the feet so wide that the root came down 8 cm (2 m ahead, 1 m on the crouch-to-walk; each foot
    # now takes two steps); with a foot still swinging at S** (4 m ahead, 2 m on the crouch-to-walk)
    # every chain carried it on far beyond where the capture lands it (it now comes down as captured);
    # with G 2 m ahead and 1 m right on the crouch-to-walk, a landing foot rolling flat dug its
    # toes 1.9 cm into the floor in every chain (its roll is now stopped where they touch it); the
    # ACCAD walk with G 2 m ahead and 1 m right: a knee the search straightened towards G's straight
    # legs passed straight a little sideways, and the IK, bending it for the steps, swung it 15 cm
    # across in a state (258 N; its axis now never flips)
    body, generation, dyn = _from_the_rest_pose(require_clip("accad", name), offset)
    _, after_s_star_star = generation.composition.reused
    assert generation.report.to_json()["lengths"]["M_C1"] > 0
    assert np.all(dyn.planted[after_s_star_star:-1].any(axis=(-1, -2)))  # S**, M_C1 and G: a foot down at each
    residual = np.linalg.norm(dyn.residual_force[after_s_star_star:-1], axis=-1)
    assert residual.max() < 0.1 * body.total_mass * 9.81


@pytest.mark.parametrize("sub, name, offset", [("cmu", "12_01_walk.bvh", (1.0, 2.0, 0.0)),
                                              ("accad", "Male1_B3_Walk.bvh", (0.0, 2.0, 0.0)),
                                              ("accad", "Female1_B09_WalkTurnLeft90.bvh", (0.0, 4.0, 0.0))])
def test_the_steps_into_g_crouch_no_lower_than_the_capture_does(sub, name, offset):
    # a stepping chain that goes on as the walk came into S** carries the body ahead of the feet,
    # and the root must come down for the legs to reach them: 12_01's trailing right leg, straight
    # through a double support, took it 8.4 cm below S** and G (the capture: 3.8 cm below them)
    analysis, _, goal, generation = experiment(require_clip(sub, name), offset=offset, presets=())
    _, after_s_star_star = generation.composition.reused
    motion, placed = generation.composition.motion, generation.placed_source
    lowest = min(placed.root_position[:, 2].min(), motion.root_position[after_s_star_star - 1, 2],
                 goal.root_position[0, 2])
    _, _, position = forward_kinematics(analysis.body, goal)
    leg = np.mean([np.linalg.norm(position[0, leg.calf] - position[0, leg.thigh])
                   + np.linalg.norm(position[0, leg.foot] - position[0, leg.calf])
                   for leg in Footing.of(analysis.body, placed).legs])
    assert generation.report.to_json()["lengths"]["M_C1"] > 0
    assert motion.root_position[after_s_star_star:, 2].min() >= lowest - STEP_CROUCH * leg


@pytest.mark.parametrize("sub, name, offset", [("accad", "Male1_B3_Walk.bvh", (0.0, 2.0, 0.0)),
                                              ("accad", "Male1_B25_CrouchToWalk.bvh", (0.0, 4.0, 0.0)),
                                              ("cmu", "01_01_jumps.bvh", (0.0, 2.0, 0.0))])
def test_adapted_characters_keep_the_junctions_as_smooth_as_m_t(sub, name, offset):
    # the loads do not see a junction pop: adapted, the heavy build's left knee turned at S** of
    # the ACCAD walk at 2.2 times the capture's 95th percentile of velocity change (M_T: 0.97),
    # the child's on the crouch-to-walk at 2.25 (0.93), the heavy one's on the jumps at 1.9 (0.90)
    _, _, _, generation = experiment(require_clip(sub, name), offset, presets=("heavy", "child", "light-slender"))
    standard = generation.report.to_json()["quality"]["standard"]["junction_jump_ratios"]
    for character, quality in generation.report.to_json()["quality"].items():
        for state, ratio in quality["junction_jump_ratios"].items():
            assert ratio <= max(1.0, standard[state]) + 1e-6, (character, state)


def run(*args):
    return subprocess.run([sys.executable, "-m", "assimilate", "run", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("source", [WALK, "Female1_B09_WalkTurnLeft90.bvh", "Male1_B3_Walk.bvh", "12_01_walk.bvh"])
def test_a_motion_can_start_from_the_rest_pose(tmp_path, source):
    # from the rest pose (arms out) the complement must bring the arms down into S*; 12_01's first
    # frames already walk, so its S* cannot be reached as smoothly as the capture moves, only
    # naturally; the ACCAD walk's helper bones, which it never rotates, turn along
    if source != WALK:
        source = require_clip("cmu" if source[0].isdigit() else "accad", source)
    report_path = tmp_path / "rest.json"
    result = run("--source", source, "--start", "rest", "--goal-offset", "0,2,0", "--preset", "standard",
                 "--out", tmp_path / "rest.blend", "--report", report_path)
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    assert report["lengths"]["M_C0"] > 0 and report["quality"]["standard"]["goal_root_error_cm"] < 1.0


def test_the_run_command_writes_one_action_per_stage_and_character(tmp_path):
    out, report_path, bvh = tmp_path / "walk.blend", tmp_path / "walk.json", tmp_path / "walk.bvh"
    result = run("--out", out, "--report", report_path, "--bvh", bvh)
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    bend = report["placement"]["bend_deg"]
    assert f"placement  the source bent {bend:.1f} deg toward G" in result.stdout
    for name in ("strong-muscles", "weak-segments"):  # what adapt chose, a line each
        chose = report["adaptation"][name]
        line = next(x for x in result.stdout.splitlines() if x.split()[:2] == ["adapt", name])
        assert f"objective {chose['objective_before']:.3f} -> {chose['objective_after']:.3f}" in line
        assert f"bob {chose['bob']:.2f}" in line and "legs thigh" in line
    assert report["notes"] == []  # the paper's characters have the standard's proportions
    for key in ("s_star", "s_star_star"):
        assert key in report["identify"]
    for key in ("M_R", "M_C0", "M_C1", "M_T"):
        assert isinstance(report["lengths"][key], int)
    for key in ("identify", "complement", "compose"):
        assert report["seconds"][key] >= 0
    assert set(report["seconds"]["adapt"]) == {"standard", "strong-muscles", "weak-segments"}
    for key in ("g", "h", "h_over_g"):
        assert report["costs"][key] >= 0
    assert len(report["search"]["expanded"]) == len(report["search"]["gap_cost_before"]) == 2
    for name in ("standard", "strong-muscles", "weak-segments"):
        assert set(report["quality"][name]) >= {"goal_root_error_cm", "goal_joint_error_deg", "junction_jump_ratio",
                                                "foot_skate_cm_per_frame", "penetration_cm", "residual_force_peak_N",
                                                "residual_force_rms_N"}
        assert set(report["range_of_motion"][name]) >= set(ARMS + LEGS)
    for name in ("standard", "strong-muscles", "weak-segments"):
        assert (tmp_path / f"walk-{name}.bvh").stat().st_size > 10000
    # each is a Y-up BVH file, read back upright by the project's own reader
    first_row = (tmp_path / "walk-standard.bvh").read_text().split("Frame Time:", 1)[1].splitlines()[1].split()
    assert 0.8 < float(first_row[1]) < 1.1  # the hips' Y position: their height above the floor, in m
    back = subprocess.run([sys.executable, "-m", "assimilate", "dynamics", tmp_path / "walk-standard.bvh", "--out",
                           tmp_path / "back.npz"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert back.returncode == 0, back.stderr
    reaction = float(back.stdout.split("mean vertical reaction ")[1].split(" x")[0])
    contact = float(back.stdout.split("a foot on the ground in ")[1].split("%")[0])
    assert 0.9 < reaction < 1.1 and contact > 80, back.stdout  # lying on its side it was 0.038 and 5 %
    # the .blend: the source action untouched, one new action per stage result and character
    bpy.ops.wm.open_mainfile(filepath=str(out))
    names = {a.name for a in bpy.data.actions}
    stem = WALK.stem
    expected = {f"{stem} | identify | M_R", f"{stem} | complement | M_C0", f"{stem} | complement | M_C1",
                f"{stem} | compose | M_T", f"{stem} | adapt | strong-muscles", f"{stem} | adapt | weak-segments"}
    assert expected <= names and stem in names  # the source action is still there
    cost = bpy.data.actions[f"{stem} | compose | M_T"]
    from assimilate.blender.armature_data import action_fcurves
    curves = [fc for fc in action_fcurves(cost, cost.slots[0] if hasattr(cost, "slots") else None)
              if fc.data_path == '["assimilate_cost_g"]']
    assert len(curves) == 1 and len(curves[0].keyframe_points) > 100
    markers = {m.name: m.frame for m in bpy.context.scene.timeline_markers}
    assert set(markers) == {"I", "S*", "S**", "G"} and markers["I"] < markers["S*"] <= markers["S**"] < markers["G"]
    armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(armatures) == 1


@pytest.mark.parametrize("args,words", [
    (["--goal-offset", "0,100,0"], "the goal is"),
    (["--start-frame", "5000"], "outside the clip"),
    (["--preset", "no-such-preset"], "unknown preset"),
    (["--cm", "wing_l=2"], "unknown part 'wing_l'"),
    (["--cb", "thigh_l=0"], "--cb thigh_l must be a number from 0.01 to 100, got 0.0"),
    (["--cm", "thigh_l=nan"], "--cm thigh_l must be a number from 0.01 to 100, got nan"),
    (["--cm", "thigh_l=1e308"], "--cm thigh_l must be a number from 0.01 to 100, got 1e+308"),
    (["--frames", "400-995", "--start-frame", "300"], "the start frame 300 is outside the clip (frames 400 to 995)"),
    (["--start-frame", "995.5"], "the start frame 995.5 is outside the clip (frames 1 to 995)"),
    (["--goal-offset", "3"], "three"),
    (["--goal-offset", "0,0,3"], "3 m above the floor"),
])
def test_bad_input_to_run_gets_one_line_exit_2_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "x.blend"
    result = run("--out", out, *args)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert words in result.stderr and "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_source_shorter_than_four_states_is_refused(tmp_path):
    text = WALK.read_text().replace("\r\n", "\n")
    head, motion = text.split("MOTION\n", 1)
    rows = motion.splitlines()[2:12]  # 10 frames at 120 Hz: 3 states at 30 per second
    short = tmp_path / "short.bvh"
    short.write_text(head + f"MOTION\nFrames: {len(rows)}\nFrame Time: 0.008333\n" + "\n".join(rows) + "\n")
    out = tmp_path / "out"
    out.mkdir()
    result = run("--source", short, "--out", out / "x.blend")
    assert result.returncode == 2 and "at least 4" in result.stderr, result.stderr
    assert list(out.iterdir()) == []


def test_a_character_of_other_proportions_is_told_that_they_are_not_applied(tmp_path):
    report_path = tmp_path / "child.json"
    result = run("--preset", "child", "--out", tmp_path / "child.blend", "--report", report_path)
    assert result.returncode == 0, result.stderr
    notes = json.loads(report_path.read_text())["notes"]
    assert len(notes) == 1 and notes[0].startswith("child: its proportions (calf 0.91, thigh 0.91 x")
    assert f"note       {notes[0]}" in result.stdout
