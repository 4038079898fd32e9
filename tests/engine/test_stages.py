"""The four stages on synthetic motions with known answers."""
import numpy as np
import pytest

from assimilate.engine.contact import ContactModel
from assimilate.engine.errors import StageError
from assimilate.engine.motion import Motion
from assimilate.engine.placement import goal_from_offset, heading, offset_in_world, turn_and_move
from assimilate.engine.rotations import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from assimilate.engine.stages import complement as C
from assimilate.engine.stages import gap as G
from assimilate.engine.stages import repairs as R
from assimilate.engine.stages.adapt import adapt
from assimilate.engine.stages.compose import compose
from assimilate.engine.stages.identify import identify
from assimilate.engine.stages.states import join, slerp, take
from assimilate.engine.stages.transitions import Evaluator

from synthetic import body, smooth_random, still, with_rotation

FLOOR = ContactModel()


def _slide(b, distance):
    s0 = still(b, 1)
    return s0, Motion(s0.dt, s0.root_position + [0.0, -distance, 0.0], s0.rotation.copy())


def test_search_with_h_finds_the_uniform_cost_optimum_expanding_fewer_nodes():
    b = body()
    s0, s1 = _slide(b, 0.12)
    evaluator = Evaluator(b, FLOOR)
    pace = C.Pace(0.05, np.full(b.segment_count, 0.05))
    for tau in (1e5, 3e5):
        states_h, expanded_h, cost_h = C.search(evaluator, s0, s0, s1, s1, tau, pace, budget=5000, beam=10 ** 6)
        states_0, expanded_0, cost_0 = C.search(evaluator, s0, s0, s1, s1, tau, pace, budget=5000, beam=10 ** 6,
                                                use_h=False)
        assert cost_h == pytest.approx(cost_0, rel=1e-9)
        assert expanded_h < expanded_0
        assert states_h.state_count == states_0.state_count > 0
        # the result is a real answer: every transition of the chain is natural at its end
        g = evaluator.costs(join(s0, s0, states_h, s1, s1)).g[0]
        assert g[-2] <= tau


def test_search_budget_too_small_ends_with_a_clear_message():
    b = body()
    s0, s1 = _slide(b, 0.5)
    pace = C.Pace(0.05, np.full(b.segment_count, 0.05))
    with pytest.raises(C.SearchBudgetError, match="within 3 expanded states"):
        C.search(Evaluator(b, FLOOR), s0, s0, s1, s1, 1e5, pace, budget=3)


def test_complement_lowers_the_gap_cost_and_keeps_its_ends():
    b = body()
    s0, s1 = _slide(b, 0.3)
    result = C.complement(G.Gap(Evaluator(b, FLOOR), s0, s0, s1, s1, 2e5), C.Pace(0.04, np.full(b.segment_count, 0.05)))
    assert result.states.state_count > 0
    assert result.gap_cost_after < result.gap_cost_before
    # the inserted states lie between the ends: the root moves forward monotonically
    y = np.concatenate((s0.root_position[:, 1], result.states.root_position[:, 1], s1.root_position[:, 1]))
    assert np.all(np.diff(y) < 0)


def _hand_wave(b):
    """A short slide with the left forearm swung 1.5 rad: natural in g within a few states, since a
    forearm is light, but only a longer chain slows the forearm down before s1."""
    s0 = still(b, 1)
    moved = Motion(s0.dt, s0.root_position + [0.0, -0.05, 0.0], s0.rotation.copy())
    return s0, with_rotation(moved, b.segment_class.index("forearm_l"), [0.0, 0.0, -1.5])


def test_the_search_ends_only_where_the_chain_reaches_s1_as_smoothly_as_the_limit_allows():
    b = body()
    s0, s1 = _hand_wave(b)
    evaluator = Evaluator(b, FLOOR)
    pace = C.Pace(0.04, np.full(b.segment_count, 0.5))
    tau = 2e5
    free, _, _ = C.search(evaluator, s0, s0, s1, s1, tau, pace)
    smooth, _, _ = C.search(evaluator, s0, s0, s1, s1, tau, pace, jump_limit=2.0)
    g_free, jumps_free = G.chain_figures(evaluator, s0, s0, free, s1, s1)
    g, jumps = G.chain_figures(evaluator, s0, s0, smooth, s1, s1)
    assert jumps_free[-1] > 5.0  # without the limit the forearm stops dead at s1 (15 rad/s)
    assert jumps[-1] <= 2.0 and g[-1] <= tau  # with it, the chain slows it first, still naturally
    assert smooth.state_count > free.state_count


def test_the_steps_a_gap_needs_count_only_the_joints_the_source_moves():
    b = body()
    helper = b.segment_class.index("clavicle_l")
    s0, s1 = _slide(b, 0.2)
    s1 = with_rotation(s1, helper, [0.0, 0.0, 1.0])  # 1 rad of a bone the source never rotates
    moving = C.Pace(0.04, np.full(b.segment_count, 0.5))
    held = C.Pace(0.04, np.where(np.arange(b.segment_count) == helper, C.PACE_FLOOR, 0.5))
    assert moving.steps(C._batched(s0, 1), s1)[0] == 5  # 0.2 m at 0.04 m a state, 1 rad at 0.5
    assert held.steps(C._batched(s0, 1), s1)[0] == 5    # not 1000 steps of 1 mrad


def test_a_gap_into_a_state_that_already_moves_fast_is_still_closed_naturally():
    b = body()
    s0, s1 = _slide(b, 0.1)
    after = with_rotation(s1, b.segment_class.index("forearm_l"), [0.0, 0.0, -1.0])  # 30 rad/s out of s1
    evaluator = Evaluator(b, FLOOR)
    pace, tau = C.Pace(0.04, np.full(b.segment_count, 0.5)), 2e5
    with pytest.raises(C.SearchBudgetError):  # the successors ease into s1: no chain arrives that smoothly
        C.search(evaluator, s0, s0, s1, after, tau, pace, jump_limit=2.0)
    result = C.complement(G.Gap(evaluator, s0, s0, s1, after, tau, jump_limit=2.0), pace)
    g, _ = G.chain_figures(evaluator, s0, s0, result.states, s1, after)
    assert result.states.state_count > 0 and g[-1] <= tau  # but one that arrives naturally is found
    assert result.expanded > C.complement(G.Gap(evaluator, s0, s0, s1, after, tau), pace).expanded  # after trying


def test_easing_leaves_a_moving_s0_going_on_as_it_came_and_fades_out_before_s1():
    b = body()
    fore = b.segment_class.index("forearm_l")
    dt, limit = 1 / 30, 2.0
    s0 = still(b, 1)
    before = with_rotation(s0, fore, [0.0, 0.0, 0.1])  # the forearm comes into s0 at -3 rad/s about z
    inserted = still(b, 4)
    inserted.rotation[:, fore] = rotvec_to_quat(np.array([[0.0, 0.0, a] for a in (0.05, 0.1, 0.15, 0.2)]))
    eased = R.ease_departure(before, s0, inserted, limit)
    angle = lambda m: 2 * np.arctan2(m.rotation[:, fore, 3], m.rotation[:, fore, 0])  # about z
    into = (0.0 - 0.1) / dt
    out_of = (angle(eased)[0] - 0.0) / dt
    assert abs((0.05 / dt) - into) > limit  # the chain as found turns the forearm at s0 (by 4.5 rad/s)
    assert abs(out_of - into) == pytest.approx(0.9 * limit, rel=1e-9)  # eased, it leaves s0 nearly as it came
    offset = angle(eased) - angle(inserted)
    assert abs(offset[-1]) < abs(offset[0]) / 3  # and fades out towards s1
    others = np.arange(b.segment_count) != fore
    np.testing.assert_allclose(eased.rotation[:, others], inserted.rotation[:, others], atol=1e-15)
    np.testing.assert_array_equal(eased.root_position, inserted.root_position)
    # a segment that changes its velocity at s0 by no more than the limit is left as it is
    calm = R.ease_departure(before, s0, inserted, 1e3)
    np.testing.assert_allclose(calm.rotation, inserted.rotation, atol=1e-15)


def test_identify_finds_the_states_that_match_start_and_goal():
    b = body()
    source = smooth_random(b, states=60, seed=7, amplitude=0.5)
    start, goal = take(source, 12), take(source, 47)
    result = identify(Evaluator(b, FLOOR), source, start, goal)
    assert (result.s_star, result.s_star_star) == (12, 47)
    assert result.h_start[12] == pytest.approx(0.0, abs=1e-6) and result.h_goal[47] == pytest.approx(0.0, abs=1e-6)
    assert np.isnan(result.h_start[0]) and np.isnan(result.h_goal[-1])  # 1 < i < j < f


def test_identify_refuses_a_source_shorter_than_four_states():
    b = body()
    source = still(b, 3)
    with pytest.raises(StageError, match="at least 4"):
        identify(Evaluator(b, FLOOR), source, take(source, 0), take(source, 2))


def test_compose_joins_the_pieces_in_order_with_a_contiguous_reused_part():
    b = body()
    source = smooth_random(b, states=40, seed=1)
    start, goal = still(b, 1), still(b, 1)
    c0, c1 = take(source, [3, 4]), take(source, [30])
    composition = compose(start, c0, source, 10, 25, c1, goal)
    assert composition.motion.state_count == 1 + 2 + 16 + 1 + 1
    reused = composition.source_index[composition.reused[0]:composition.reused[1]]
    np.testing.assert_array_equal(reused, np.arange(10, 26))
    np.testing.assert_allclose(composition.motion.root_position[composition.reused[0]], source.root_position[10])


def test_adapting_to_the_standard_character_gives_back_the_input():
    b = body()
    motion = smooth_random(b, states=40, seed=2, amplitude=0.3)
    evaluator = Evaluator(b, FLOOR)
    adapted = adapt(evaluator, Evaluator(b.with_preset(b.preset), FLOOR), motion)
    np.testing.assert_allclose(adapted.motion.rotation, motion.rotation, atol=1e-12)
    np.testing.assert_allclose(adapted.motion.root_position, motion.root_position, atol=1e-12)
    np.testing.assert_allclose(adapted.amplitude, 1.0)


def test_goal_offset_is_relative_to_where_the_start_faces():
    b = body()
    start = still(b, 1)  # the standard body faces -Y
    assert heading(b, start)[0] == pytest.approx(-np.pi / 2)
    goal = goal_from_offset(b, start, (0.0, 3.0, 0.0))
    np.testing.assert_allclose(goal.root_position[0] - start.root_position[0], [0.0, -3.0, 0.0], atol=1e-12)
    turned = turn_and_move(b, start, np.pi / 2, start.root_position[0], np.zeros(3))  # now faces +X
    assert heading(b, turned)[0] == pytest.approx(0.0, abs=1e-12)
    right = goal_from_offset(b, turned, (1.0, 0.0, 0.04))
    np.testing.assert_allclose(right.root_position[0] - turned.root_position[0], [0.0, -1.0, 0.04], atol=1e-12)
    np.testing.assert_allclose(offset_in_world(0.0, (0, 1, 0)), [1, 0, 0], atol=1e-12)


def _lowest_sole(b, state):
    from assimilate.engine.contact import sole_positions
    from assimilate.engine.kinematics import forward_kinematics
    _, frames, position = forward_kinematics(b, state)
    return sole_positions(b, position, frames)[0, ..., 2].min()


def test_a_goal_pose_stands_on_the_floor_where_the_start_does_and_an_offset_cannot_lift_it_off():
    b = body()
    start = still(b, 1)
    crouch = start
    for part in ("calf_l", "calf_r"):  # knees bent 70 degrees: the feet come up towards the root
        crouch = with_rotation(crouch, b.segment_class.index(part), [np.radians(70.0), 0.0, 0.0])
    assert _lowest_sole(b, crouch) - _lowest_sole(b, start) > 0.05  # placed naively, it would float
    for up in (0.0, 0.03):
        goal = goal_from_offset(b, start, (0.0, 2.0, up), crouch)
        assert _lowest_sole(b, goal) == pytest.approx(_lowest_sole(b, start) + up, abs=1e-12)
        np.testing.assert_array_equal(goal.rotation, crouch.rotation)
    with pytest.raises(StageError, match="3 m above the floor"):
        goal_from_offset(b, start, (0.0, 0.0, 3.0))  # a Y-up habit: "3 m ahead" typed as Z
    with pytest.raises(StageError, match="0.2 m below the floor"):
        goal_from_offset(b, start, (0.0, 2.0, -0.2))


def test_adapt_smoothing_keeps_straight_lines_and_the_stance_weight_eases_through_each_swing():
    from assimilate.engine.stages.adapt import smoothed, stance_weight
    dt = 1 / 30
    line = np.arange(100) * 0.1
    inner = slice(30, 70)  # the Gaussian (sigma 0.3 s = 9 states) reaches 27 states: the ends are held
    np.testing.assert_allclose(smoothed(line, dt)[inner], line[inner], atol=1e-12)
    np.testing.assert_allclose(smoothed(np.full((50, 3), 2.5), dt), 2.5, atol=1e-12)
    planted = np.ones(40, bool)
    np.testing.assert_array_equal(stance_weight(planted), 1.0)
    planted[10:19] = False  # a swing of 9 states
    weight = stance_weight(planted)
    assert np.all(weight[:10] == 1.0) and np.all(weight[19:] == 1.0)
    swing = weight[10:19]
    assert swing.min() == pytest.approx(0.0, abs=0.07) and np.argmin(swing) == 4  # the leg is free halfway
    np.testing.assert_allclose(swing, swing[::-1], atol=1e-12)  # leaves and lands alike
    first = stance_weight(np.concatenate((np.zeros(5, bool), np.ones(5, bool))))  # starts in the air
    assert np.all(np.diff(first[:6]) > 0) and first[5] == 1.0


def test_adapt_measures_muscles_against_their_parts_peak_and_segments_against_the_skeletons():
    from assimilate.engine.stages.adapt import IDLE_SHARE, PEAK_PERCENTILE, load_references
    rng = np.random.default_rng(3)
    part_of = np.array([3, 3, 7, 7, 7, 12])  # the root (pelvis), one more pelvis segment, two parts of three and one
    tau = rng.exponential(size=(50, 6))
    phi = rng.exponential(size=(50, 6)) * [1e6, 1.0, 2.0, 3.0, 4.0, 5.0]  # the root's residual is no load
    scale_tau, scale_phi = load_references(tau, phi, part_of)
    assert scale_tau[1] == pytest.approx(np.percentile(tau[:, 1], PEAK_PERCENTILE))  # the root left out
    np.testing.assert_allclose(scale_tau[2:5], np.percentile(tau[:, 2:5].sum(axis=1), PEAK_PERCENTILE))
    assert scale_tau[5] == pytest.approx(np.percentile(tau[:, 5], PEAK_PERCENTILE))
    np.testing.assert_allclose(scale_phi, np.percentile(phi[:, 1:].sum(axis=1), PEAK_PERCENTILE) / 16)
    # a part whose muscles do no work is measured against a small share of the body's peak, not its noise
    idle = tau.copy()
    idle[:, 5] = 0.0
    body_peak = np.percentile(idle[:, 1:].sum(axis=1), PEAK_PERCENTILE)
    assert load_references(idle, phi, part_of)[0][5] == pytest.approx(IDLE_SHARE * body_peak)
    # a part twice as loaded has twice the reference: its muscles are sized for it
    doubled = tau.copy()
    doubled[:, 5] *= 2
    assert load_references(doubled, phi, part_of)[0][5] == pytest.approx(2 * scale_tau[5])


def test_a_character_with_like_sides_moves_them_alike_and_one_with_a_weak_leg_does_not():
    from assimilate.engine.parts import PART_NAMES
    from assimilate.engine.stages.adapt import BOB, SURGE, VARIABLES, variable_groups
    b = body()
    pairs = [(PART_NAMES.index(p), PART_NAMES.index(p[:-2] + "_r")) for p in PART_NAMES if p.endswith("_l")]
    strong = b.with_preset(b.preset.with_strengths(C_m={p: 2.0 for p in PART_NAMES}))
    group = variable_groups(b, strong)
    assert all(group[left] == group[right] for left, right in pairs)
    assert len(set(group)) == VARIABLES - len(pairs) and group[BOB] != group[SURGE]
    limping = b.with_preset(b.preset.with_strengths(C_m={"thigh_l": 0.5}))
    group = variable_groups(b, limping)
    thigh_l, thigh_r = PART_NAMES.index("thigh_l"), PART_NAMES.index("thigh_r")
    assert group[thigh_l] != group[thigh_r]
    assert all(group[left] == group[right] for left, right in pairs if left != thigh_l)
    # adapted, the weak thigh gets its own amplitude; the like calves share one
    motion = smooth_random(b, states=40, seed=2, amplitude=0.3)
    adapted = adapt(Evaluator(b, FLOOR), Evaluator(limping, FLOOR), motion)
    middle = adapted.amplitude[len(adapted.amplitude) // 2]
    assert middle[thigh_l] != middle[thigh_r]
    assert middle[PART_NAMES.index("calf_l")] == middle[PART_NAMES.index("calf_r")]
    assert np.isfinite(adapted.motion.rotation).all()


def test_refine_never_bends_a_bone_the_source_never_rotates():
    b = body()
    s0, s1 = _slide(b, 0.3)
    evaluator = Evaluator(b, FLOOR)
    states, _, _ = C.search(evaluator, s0, s0, s1, s1, 2e5, C.Pace(0.04, np.full(b.segment_count, 0.05)))
    free = C.refine(evaluator, s0, s0, states, s1, s1)
    bent = np.abs(free.rotation - states.rotation).max(axis=(0, 2)) > 0
    assert bent[1:].any()  # left free, the refinement bends some joint: that one is now held
    fixed = np.flatnonzero(bent[1:])[0] + 1
    joint_step = np.full((10, b.segment_count, 3), 0.01)
    joint_step[:, fixed] = 0.0  # a source that never rotates it (a capture's fixed helper bone)
    pace = C.Pace.of(still(b, 11), joint_step)
    assert not pace.moving[fixed] and pace.moving[np.arange(b.segment_count) != fixed].all()
    held = C.refine(evaluator, s0, s0, states, s1, s1, moving=pace.moving)
    np.testing.assert_array_equal(held.rotation[:, fixed], states.rotation[:, fixed])


def test_a_stronger_part_never_moves_less_and_a_weaker_one_never_more():
    from assimilate.engine.parts import PART_NAMES
    from assimilate.engine.stages.adapt import BOB, BOUNDS, variable_bounds
    b = body()
    strong = b.with_preset(b.preset.with_strengths(C_m={p: 2.0 for p in PART_NAMES}))
    low, high = variable_bounds(b, strong)
    np.testing.assert_array_equal(low, 1.0)
    np.testing.assert_array_equal(high, BOUNDS[1])
    weak = b.with_preset(b.preset.with_strengths(C_b={p: 0.5 for p in PART_NAMES}))
    low, high = variable_bounds(b, weak)
    np.testing.assert_array_equal(low, BOUNDS[0])
    np.testing.assert_array_equal(high, 1.0)
    mixed = b.with_preset(b.preset.with_strengths(C_m={"thigh_l": 2.0}, C_b={"thigh_l": 0.5, "calf_l": 0.5}))
    low, high = variable_bounds(b, mixed)
    thigh, calf, head = (PART_NAMES.index(p) for p in ("thigh_l", "calf_l", "head"))
    assert (low[thigh], high[thigh]) == BOUNDS  # stronger muscles, weaker bones: free both ways
    assert (low[calf], high[calf]) == (BOUNDS[0], 1.0)
    assert (low[head], high[head]) == BOUNDS  # as the standard's: free
    assert (low[BOB], high[BOB]) == BOUNDS  # the whole body is mixed
    # adapted, the strong character moves no part less than M_T does
    motion = smooth_random(b, states=40, seed=2, amplitude=0.3)
    adapted = adapt(Evaluator(b, FLOOR), Evaluator(strong, FLOOR), motion)
    assert adapted.amplitude.min() >= 1.0 and adapted.bob.min() >= 1.0 and adapted.surge.min() >= 1.0


def test_a_leg_that_must_bend_more_never_folds_its_knee_the_wrong_way():
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.rotations import matrix_to_quat
    from assimilate.engine.stages.legs import flexion_to_take, knee_flexion, legs_of, solve_legs
    b = body()
    motion = still(b, 10)
    calf = next(s for s in range(b.segment_count)
                if b.host_part[s] == "calf_l" and b.host_part[b.parents[s]] == "thigh_l")
    rotation = motion.rotation.copy()
    rotation[:5, calf] = rotvec_to_quat(np.array([0.6, 0.0, 0.0]))     # bent: this says which way the knee bends
    rotation[5:, calf] = rotvec_to_quat(np.array([-0.023, 0.0, 0.0]))  # overextended by 1.3 degrees, as captures are
    motion = Motion(motion.dt, motion.root_position, rotation)
    quat, frames, position = forward_kinematics(b, motion)
    legs = [leg for leg in legs_of(b, frames, position) if leg.calf == calf]
    assert len(legs) == 1
    leg = legs[0]

    def flexion(quat, position):  # degrees, > 0 the way the knee bends
        return np.degrees(knee_flexion(b, [leg], quat, position)[0])

    assert np.all(flexion(quat, position)[5:] < -1.0)
    target = {0: (position[:, leg.foot], quat[:, leg.foot], rotation[:, leg.toes])}
    for drop in (0.0, 0.03):  # the hip as it is, and lower: the leg must bend about 20 degrees more
        lowered = Motion(motion.dt, motion.root_position - [0.0, 0.0, drop], rotation)
        q, _, p = forward_kinematics(b, lowered)
        solved = solve_legs(b, [leg], matrix_to_quat(b.rest_rotation), rotation[None], q[None], p[None],
                             target, {0: np.ones(10)}, {0: knee_flexion(b, [leg], quat, position)[0]})[0]
        q, _, p = forward_kinematics(b, Motion(motion.dt, lowered.root_position, solved))
        np.testing.assert_allclose(p[:, leg.foot], position[:, leg.foot], atol=1e-6)  # the ankle where it was
        bent = flexion(q, p)[5:]
        if drop == 0.0:
            np.testing.assert_allclose(bent, flexion(quat, position)[5:], atol=1e-6)  # nothing to change
        else:
            assert np.all(bent > 15.0)  # forward, not overextended by as much
    # the flexion chosen is continuous in how far the knee must bend (no jump through straight)
    needed = np.linspace(0.0, 0.5, 501)
    chosen = flexion_to_take(needed, np.full_like(needed, -0.023))
    assert np.max(np.abs(np.diff(chosen))) < 0.01 and chosen[0] == 0.0 and chosen[-1] > 0.49


def test_a_knee_passing_straight_while_bent_a_little_sideways_keeps_the_axis_it_bends_about():
    # the ACCAD walk's stop into the rest pose (G 2 m ahead, 1 m right): the search's knee,
    # straightening for G's straight legs, passed straight a degree or two off its hinge while
    # the steps' IK bent it 45 degrees; the plane it bent about flipped across the leg there, and
    # the knee swung 15 cm sideways in a state (258 N of residual force, what no friction gives)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.rotations import matrix_to_quat
    from assimilate.engine.stages.legs import solve_legs
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)  # which way the knees bend
    leg = legs[0]
    count = 21
    motion = still(b, count)
    rotation = motion.rotation.copy()
    flexion = np.linspace(0.03, -0.03, count)  # through straight about the hinge (local x) ...
    rotation[:, leg.calf] = rotvec_to_quat(flexion[:, None] * [1.0, 0.0, 0.0] + [0.0, 0.03, 0.0])  # ... and sideways
    quat, _, position = forward_kinematics(b, Motion(motion.dt, motion.root_position, rotation))
    hip = position[:, leg.thigh]
    aim = hip + 0.85 * (position[:, leg.foot] - hip)  # the knee must bend some 60 degrees
    solved = solve_legs(b, [leg], matrix_to_quat(b.rest_rotation), rotation[None], quat[None], position[None],
                        {leg.side: (aim[None], quat[None, :, leg.foot], rotation[None][:, :, leg.toes])},
                        {leg.side: np.ones(count)}, {leg.side: np.zeros((1, count))})[0]
    _, _, placed = forward_kinematics(b, Motion(motion.dt, motion.root_position, solved))
    np.testing.assert_allclose(placed[:, leg.foot], aim, atol=1e-6)
    steps = np.linalg.norm(np.diff(placed[:, leg.calf], axis=0), axis=-1)  # m a state
    assert steps.max() < 0.03  # (turned by the sign alone: 40 cm at straight)


def test_a_leg_the_capture_keeps_straight_holds_the_hip_up_where_the_pelvis_sways_more():
    # the ACCAD walk (G 2 m ahead): the strong character's pelvis swayed 1.65 times M_T's, its hip came
    # 5 mm nearer the foothold at heel strike, and a knee M_T has straight there bent 12 degrees;
    # further, a straight leg falls short of its foothold
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.parts import PART_NAMES
    from assimilate.engine.rotations import matrix_to_quat
    from assimilate.engine.stages.adapt import VARIABLES, adaptation_problem
    from assimilate.engine.stages.legs import STRAIGHT_KNEE, ik_flexion, legs_of, sole_depth, solve_legs
    b = body()
    _, legs, _ = _standing_with_bent_knees(b)  # which way the knees bend
    count = 61
    motion = still(b, count)
    rotation = motion.rotation.copy()
    roll = np.radians(3.0) * np.sin(np.linspace(0.0, 4 * np.pi, count))  # the pelvis rolls: a hip up, the other down
    rotation[:, 0] = rotvec_to_quat(roll[:, None] * [0.0, 1.0, 0.0])
    root = motion.root_position - [0.0, 0.0, 0.005]  # low enough for the upper hip's leg to reach, nearly straight
    quat0, _, position0 = forward_kinematics(b, motion)
    quat, _, position = forward_kinematics(b, Motion(motion.dt, root, rotation))
    feet = {leg.side: (position0[:, leg.foot], quat0[:, leg.foot], rotation[:, leg.toes]) for leg in legs}
    rotation = solve_legs(b, list(legs), matrix_to_quat(b.rest_rotation), rotation[None], quat[None], position[None],
                          feet, {leg.side: np.ones(count) for leg in legs}, ik_flexion(b, legs, quat, position))[0]
    captured = Motion(motion.dt, root, rotation)  # M_T: the feet planted where they stand, each knee straight in turn
    floor = ContactModel(floor=-float(sole_depth(b, FLOOR, captured).max()))
    quat, frames, position = forward_kinematics(b, captured)
    np.testing.assert_allclose(position[:, [leg.foot for leg in legs]], position0[:, [leg.foot for leg in legs]],
                               atol=1e-6)
    legs = legs_of(b, frames, position)
    knee = ik_flexion(b, legs, quat, position)
    straight = {leg.side: knee[leg.side] < STRAIGHT_KNEE for leg in legs}
    assert all(s[20:41].any() and not s[20:41].all() for s in straight.values())
    _, candidates = adaptation_problem(Evaluator(b, floor), Evaluator(b, floor), captured)
    swaying = np.ones((1, VARIABLES))
    swaying[0, PART_NAMES.index("pelvis")] = 1.6  # the roll about its smoothed path, 1.6 times as wide
    adapted = candidates(swaying)
    quat, _, position = forward_kinematics(b, Motion(motion.dt, adapted.root_position[0], adapted.rotation[0]))
    bent = ik_flexion(b, legs, quat, position)
    for leg in legs:
        held = straight[leg.side]
        # the foot on its foothold (a straight knee cannot reach further) and the knee as straight as M_T's
        np.testing.assert_allclose(position[held, leg.foot], position0[held, leg.foot], atol=1e-5)
        np.testing.assert_allclose(np.degrees(bent[leg.side][held]), np.degrees(knee[leg.side][held]), atol=0.5)
    assert np.abs(adapted.rotation[0, 20:41, 0, 2]).max() > 1.3 * np.abs(captured.rotation[20:41, 0, 2]).max()  # wider
    assert np.ptp(adapted.root_position[0, 20:41, 2]) > 1e-3  # the hip held up as the legs take turns


def test_a_gap_s_floor_lifts_a_sinking_foot_straight_up_by_bending_the_knee():
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages.legs import legs_of, sole_depth
    b = body()
    stand = still(b, 1)
    rotation = stand.rotation.copy()
    for side in ("l", "r"):  # knees a little bent: this says which way they bend
        calf = next(s for s in range(b.segment_count)
                    if b.host_part[s] == f"calf_{side}" and b.host_part[b.parents[s]] == f"thigh_{side}")
        rotation[:, calf] = rotvec_to_quat(np.array([0.2, 0.0, 0.0]))
    stand = Motion(stand.dt, stand.root_position, rotation)
    floor = ContactModel(floor=-float(sole_depth(b, FLOOR, stand).max()))  # the lowest sole point's height
    assert sole_depth(b, floor, stand).max() == pytest.approx(0.0, abs=1e-12)
    drop = np.array([0.0, 0.01, 0.02, 0.03, 0.02, 0.01])  # m: the root lowered, the legs as they were
    inserted = Motion(stand.dt, np.repeat(stand.root_position, 6, axis=0) - drop[:, None] * [0.0, 0.0, 1.0],
                      np.repeat(stand.rotation, 6, axis=0))
    assert sole_depth(b, floor, inserted).max() == pytest.approx(0.03, abs=1e-9)  # through the floor
    _, frames, position = forward_kinematics(b, stand)
    legs = legs_of(b, frames, position)
    assert len(legs) == 2
    footing = G.Footing(tuple(legs), root_jump=0.0)
    lifted = R.Floor.of_gap(Evaluator(b, floor), footing, stand, stand)(inserted)
    depth = sole_depth(b, floor, lifted)  # (T, 2) m
    assert np.all(depth <= 1e-9) and np.all(depth[1:] >= -1e-6)  # on the floor, not above it
    np.testing.assert_array_equal(lifted.root_position, inserted.root_position)
    np.testing.assert_array_equal(lifted.rotation[0], inserted.rotation[0])  # not sinking: as it was
    q0, _, p0 = forward_kinematics(b, inserted)
    q1, _, p1 = forward_kinematics(b, lifted)
    feet = [s for s in range(b.segment_count) if b.host_part[s] in ("foot_l", "foot_r")
            and b.host_part[b.parents[s]] != b.host_part[s]]
    np.testing.assert_allclose(p1[:, feet, :2], p0[:, feet, :2], atol=1e-6)  # straight up: same place on the floor
    np.testing.assert_allclose(p1[:, feet, 2] - p0[:, feet, 2], np.repeat(drop[:, None], 2, axis=1), atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(q1[:, feet] * q0[:, feet], axis=-1)), 1.0, atol=1e-9)  # feet as turned
    # lifted part of the way: the rest of the depth stays
    np.testing.assert_allclose(sole_depth(b, floor, R.Floor.of_gap(Evaluator(b, floor), footing, stand, stand)(
        inserted, strength=0.25)).max(axis=1), 0.75 * drop, atol=1e-6)
    # a gap whose end sinks is held only to that depth
    low = Motion(stand.dt, stand.root_position - [0.0, 0.0, 0.014], stand.rotation)
    floor_of_gap = R.Floor.of_gap(Evaluator(b, floor), footing, low, stand)
    np.testing.assert_allclose(floor_of_gap.allowed, 0.014, atol=1e-9)
    np.testing.assert_allclose(sole_depth(b, floor, floor_of_gap(inserted)).max(axis=1), np.minimum(drop, 0.014),
                               atol=1e-6)


def _standing_with_bent_knees(b):
    """The rest pose with both knees bent 0.2 rad (which says which way they bend), its legs, and
    a floor under its lowest sole point."""
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages.legs import legs_of, sole_depth
    stand = still(b, 1)
    rotation = stand.rotation.copy()
    for side in ("l", "r"):
        calf = next(s for s in range(b.segment_count)
                    if b.host_part[s] == f"calf_{side}" and b.host_part[b.parents[s]] == f"thigh_{side}")
        rotation[:, calf] = rotvec_to_quat(np.array([0.2, 0.0, 0.0]))
    stand = Motion(stand.dt, stand.root_position, rotation)
    _, frames, position = forward_kinematics(b, stand)
    floor = ContactModel(floor=-float(sole_depth(b, FLOOR, stand).max()))
    return stand, tuple(legs_of(b, frames, position)), floor


def _stepping(b, legs, before, s0, s1, floor=ContactModel(), landing=None, after=None, rising=None):
    """A gap's stepping from its ends alone (no touchdown or take-off of the capture's)."""
    from assimilate.engine.stages import steps
    return steps.Stepping.of(steps.GapEnds.of(b, legs, before, s0, s1, floor, after, rising), landing)


def test_feet_that_must_move_between_a_gap_s_ends_step_there_one_at_a_time():
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)  # the same stance 30 cm on
    stepping = _stepping(b, legs, stand, stand, ahead)
    assert stepping.moves.tolist() == [True, True] and len(stepping.orders()) == 2
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))  # both feet slide along with the root
    count = 29
    chains = stepping(steps.stretched(stand, glide, ahead, count), [steps.Variant(order) for order in stepping.orders()])
    assert chains.root_position.shape == (2, count, 3)
    feet = [leg.foot for leg in legs]
    _, _, start = forward_kinematics(b, stand)
    _, _, end = forward_kinematics(b, ahead)
    for order, root, rotation in zip(stepping.orders(), chains.root_position, chains.rotation):
        _, _, position = forward_kinematics(b, Motion(stand.dt, root, rotation))
        ankle = position[:, feet]  # (T, 2, 3)
        at_start = np.linalg.norm(ankle - start[0, feet], axis=-1) < 1e-6
        at_end = np.linalg.norm(ankle - end[0, feet], axis=-1) < 1e-6
        down = at_start | at_end  # (T, 2): each foot exactly on one of its footholds
        assert np.all(down.any(axis=1))  # never both in the air
        first, second = order
        # the first foot leaves s0's foothold and lands on s1's before the second one leaves
        assert at_start[0].all() and at_end[-1].all()
        assert np.flatnonzero(~down[:, first]).max() < np.flatnonzero(~down[:, second]).min()
        assert np.all(np.diff(at_end[:, first].astype(int)) >= 0)  # once down, it stays down
        # each step rises 0.2 of its length (6 cm) at mid-swing, straight between the footholds
        for foot in order:
            lift = ankle[:, foot, 2] - start[0, feet[foot], 2]
            assert lift.max() == pytest.approx(0.06, abs=2e-3) and lift.min() >= -1e-9
            np.testing.assert_allclose(ankle[:, foot, 0], start[0, feet[foot], 0], atol=1e-6)
        # the root goes on as the feet do (halfway when one has stepped), never back, never higher
        assert np.all(np.diff(root[:, 1]) >= -1e-12) and np.all(root[:, 2] <= stand.root_position[0, 2] + 1e-12)
        middle = np.flatnonzero(at_end[:, first] & at_start[:, second])
        np.testing.assert_allclose(root[middle, 1], 0.15, atol=1e-9)


def test_feet_that_must_go_far_take_as_many_steps_as_keep_them_within_a_stride_of_each_other():
    # 1 m to the side in one step each: the first foot to step would stand 1 m and more from the
    # other, and the body would lunge to reach both (27 cm on CMU 08_01 with G 1 m to the side)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)
    side = Motion(stand.dt, stand.root_position + [1.0, 0.0, 0.0], stand.rotation)
    stepping = _stepping(b, legs, stand, stand, side)
    allowed = steps.STEP_SPREAD * stepping.ends.length.mean()
    assert all(steps.widest(stepping.ankle, order) > allowed for order in ([0, 1], [1, 0]))
    assert stepping.most_steps() == 2 and stepping.orders() and all(
        order == order[:2] * 2 and steps.widest(stepping.ankle, order) <= allowed for order in stepping.orders())
    glide = join(*(Motion(stand.dt, stand.root_position + [1.0 * f, 0.0, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    chains = stepping(steps.stretched(stand, glide, side, 59), [steps.Variant(order) for order in stepping.orders()])
    feet = [leg.foot for leg in legs]
    for order, root, rotation in zip(stepping.orders(), chains.root_position, chains.rotation):
        _, _, position = forward_kinematics(b, Motion(stand.dt, root, rotation))
        ankle = position[:, feet]  # (T, 2, 3)
        on = []  # (T, 2): which of its footholds each foot stands on (-1: in the air)
        for index in range(2):
            holds, _ = stepping.footholds(index, stepping.steps_of(order))
            near = np.linalg.norm(ankle[:, index, None] - holds[None], axis=-1) < 1e-6  # (T, 3)
            assert near.any(axis=0).all()  # it stands on each of its three footholds in turn
            on.append(np.where(near.any(axis=1), near.argmax(axis=1), -1))
        on = np.array(on).T
        assert np.all((on >= 0).any(axis=1))  # one foot down at every state
        both = (on >= 0).all(axis=1)
        assert np.linalg.norm(ankle[both, 0, :2] - ankle[both, 1, :2], axis=-1).max() <= allowed + 1e-6


def test_a_foot_in_the_air_at_s0_steps_down_onto_the_floor_on_its_way():
    # a foot mid-swing at s0 is not a foothold: halfway to s1's, it would stand in the air
    from assimilate.engine.kinematics import forward_kinematics
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)
    leg = legs[0]
    swinging = with_rotation(stand, leg.calf, [0.9, 0.0, 0.0])  # its knee bent: the foot up and tilted
    side = Motion(stand.dt, stand.root_position + [1.0, 0.0, 0.0], stand.rotation)
    stepping = _stepping(b, legs, swinging, swinging, side)
    quat, _, position = forward_kinematics(b, join(swinging, side))
    assert position[0, leg.foot, 2] > position[1, leg.foot, 2] + 0.05 and stepping.most_steps() == 2
    ankles, feet = stepping.footholds(0, 2)
    np.testing.assert_allclose(ankles[[0, -1]], position[:, leg.foot], atol=1e-12)
    assert ankles[1, 2] == pytest.approx(position[1, leg.foot, 2], abs=1e-12)  # down on the floor
    np.testing.assert_allclose(ankles[1, :2], position[:, leg.foot, :2].mean(axis=0), atol=1e-12)  # halfway
    assert abs(np.sum(feet[1] * quat[1, leg.foot])) == pytest.approx(1.0, abs=1e-12)  # flat, as at s1


def test_a_stepping_chain_can_go_on_as_it_came_into_s0():
    # leaving a walk, the root need not stop dead at s0: with a horizon it goes on at the pace it
    # came in (the first inserted state one step on), the feet standing still where they stood
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)
    came = np.array([0.0, 0.04, 0.0])  # m per state: 1.2 m/s
    before = Motion(stand.dt, stand.root_position - came, stand.rotation)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    stepping = _stepping(b, legs, before, stand, ahead)
    np.testing.assert_allclose(stepping.came.root, came)
    np.testing.assert_allclose(stepping.came.ankle, np.tile(came, (2, 1)), atol=1e-12)  # feet carried along
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    count = 29
    order = stepping.orders()[0]
    chains = stepping(steps.stretched(stand, glide, ahead, count), [steps.Variant(order, 0), steps.Variant(order, 5)])
    first = chains.root_position[:, 0] - stand.root_position[0]
    assert np.linalg.norm(first[0]) < 1e-3  # no horizon: from rest
    np.testing.assert_allclose(first[1], came, atol=1e-12)  # horizon 5: one step on, as it came
    assert np.all(np.diff(chains.root_position[1, :, 1]) > -1e-12)  # and never back
    np.testing.assert_allclose(chains.root_position[:, -1, :2], np.tile(ahead.root_position[0, :2], (2, 1)), atol=1e-3)


def test_a_stepping_chain_turns_every_joint_on_as_it_came_into_s0():
    # the chain is slower than the search's glide: without the carry, an arm swinging into s0
    # would stop dead there, whatever the glide did
    from assimilate.engine.rotations import quat_conjugate, quat_to_rotvec
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)
    arm = b.segment_class.index("upperarm_l")
    came = np.array([0.05, 0.0, 0.0])  # rad per state into s0
    before = with_rotation(stand, arm, -came)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    stepping = _stepping(b, legs, before, stand, ahead)
    np.testing.assert_allclose(stepping.came.turn[arm], came, atol=1e-12)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))  # the arm held where s0 has it
    order = stepping.orders()[0]
    chains = stepping(steps.stretched(stand, glide, ahead, 29), [steps.Variant(order, 0), steps.Variant(order, 5)])
    turned = quat_to_rotvec(quat_multiply(quat_conjugate(stand.rotation[0, arm]), chains.rotation[:, :, arm]))
    np.testing.assert_allclose(turned[0], 0.0, atol=1e-12)      # no horizon: as the glide has it
    np.testing.assert_allclose(turned[1, 0], came, atol=1e-12)  # horizon 5: one step on, as it came
    assert np.all(turned[1, :, 0] >= -1e-12)  # never back past s0
    assert turned[1, :, 0].max() > 2 * came[0]  # it slows down over the horizon ...
    assert abs(turned[1, -1, 0]) < 0.01 * turned[1, :, 0].max()  # ... and is given back by s1


def test_a_stepping_chain_reaches_s1_moving_as_the_root_goes_on_from_there():
    # from the rest pose into a walk's S*: reached at rest, the root changed pace at once at S*
    # (12_01: 735 N of residual force there, the ACCAD walk 1598 N)
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    onward = np.array([0.0, 0.04, 0.0])  # m per state: S* walks on
    after = Motion(stand.dt, ahead.root_position + onward, ahead.rotation)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    order = _stepping(b, legs, stand, stand, ahead, floor).orders()[0]
    variants = [steps.Variant(order, 0), steps.Variant(order, 5)]
    held = _stepping(b, legs, stand, stand, ahead, floor)(steps.stretched(stand, glide, ahead, 29), variants)
    going = _stepping(b, legs, stand, stand, ahead, floor, after=after)
    np.testing.assert_allclose(going.ends.onward.root, onward, atol=1e-12)
    chains = going(steps.stretched(stand, glide, ahead, 29), variants)
    np.testing.assert_allclose(chains.root_position[0], held.root_position[0], atol=1e-12)  # no horizon: as before
    np.testing.assert_allclose(chains.root_position[1, 0], held.root_position[1, 0], atol=5e-4)  # leaving s0 as before
    last = ahead.root_position[0] - chains.root_position[:, -1]
    np.testing.assert_allclose(last[1, :2], onward[:2], atol=1e-12)  # horizon 5: into s1 as it goes on
    assert abs(last[1, 2]) < 1e-3  # (the root's drop for the legs to reach eases out before s1)
    assert np.linalg.norm(last[0]) < 0.2 * onward[1]          # (held: nearly at rest)
    y = np.concatenate((chains.root_position[1, :, 1], ahead.root_position[:, 1]))
    assert np.all(np.diff(y) > -1e-12)  # never back


def test_a_stepping_chain_reaches_a_moving_s1_as_its_joints_and_a_foot_in_the_air_go_on():
    # from the rest pose into 08_01's S* (its second state, the right foot swinging, no take-off
    # in the capture to follow): reached at rest, the swinging leg stopped dead at S* (3.9 times
    # the capture's 95th percentile of velocity change), so every stepping chain was refused and
    # the glide changed the root's pace at once there (2327 N of residual force)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    arm, thigh = b.segment_names.index("upperarm_l"), b.segment_names.index("thigh_r")
    swung = stand.rotation.copy()
    swung[:, thigh] = rotvec_to_quat(np.array([-0.4, 0.0, 0.0]))  # the right foot in the air, ahead
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], swung)
    rotation = swung.copy()
    rotation[:, arm] = rotvec_to_quat(np.array([0.05, 0.0, 0.0]))  # the arm swings on ...
    rotation[:, thigh] = rotvec_to_quat(np.array([-0.45, 0.0, 0.0]))  # ... and so does the leg
    after = Motion(stand.dt, ahead.root_position + [0.0, 0.04, 0.0], rotation)
    rising = np.array([leg.side == 1 for leg in legs])
    going = _stepping(b, legs, stand, stand, ahead, floor, after=after, rising=rising)
    np.testing.assert_allclose(going.ends.onward.turn[arm], [0.05, 0.0, 0.0], atol=1e-9)
    order = going.orders()[0]
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], slerp(stand.rotation, swung, f))
                   for f in np.linspace(0, 1, 9)[1:-1]))
    chains = going(steps.stretched(stand, glide, ahead, 29), [steps.Variant(order, 0),
                                                                             steps.Variant(order, 5)])
    held = _stepping(b, legs, stand, stand, ahead, floor)(steps.stretched(stand, glide, ahead, 29), [steps.Variant(order, 0)])
    np.testing.assert_allclose(chains.rotation[0], held.rotation[0], atol=1e-12)  # no horizon: as before
    last = quat_to_rotvec(quat_multiply(quat_conjugate(chains.rotation[1, -1, arm]), ahead.rotation[0, arm]))
    np.testing.assert_allclose(last, going.ends.onward.turn[arm], atol=1e-9)  # horizon 5: into s1 as the arm goes on
    leg = next(leg for leg in legs if leg.side == 1)
    _, _, position = forward_kinematics(b, join(Motion(stand.dt, chains.root_position[1], chains.rotation[1]), ahead))
    step_in = position[-1, leg.foot] - position[-2, leg.foot]
    index = legs.index(leg)
    assert np.linalg.norm(going.ends.onward.ankle[index]) > 0.01  # the foot goes on from s1 ...
    np.testing.assert_allclose(step_in, going.ends.onward.ankle[index], atol=2e-3)  # ... and reaches it so
    _, _, position = forward_kinematics(b, join(Motion(stand.dt, held.root_position[0], held.rotation[0]), ahead))
    assert np.linalg.norm(position[-1, leg.foot] - position[-2, leg.foot]) < 0.2 * np.linalg.norm(step_in)


def test_a_stepping_root_leaves_s0_s_height_smoothly_where_a_straight_leg_makes_it_come_down():
    # the rest pose's legs are straight: a root carried on from s0 must come down for the feet to
    # stay on their footholds, and it eases down from s0's height, where it came in level (it had
    # dropped 6 % of the way at the first state; leaving a walk's straight leg, half of it)
    from assimilate.engine.stages import steps
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages.legs import legs_of
    b = body()
    stand = still(b, 1)
    _, frames, position = forward_kinematics(b, _standing_with_bent_knees(b)[0])
    legs = tuple(legs_of(b, frames, position))  # which way the knees bend
    came = np.array([0.0, 0.04, 0.0])
    before = Motion(stand.dt, stand.root_position - came, stand.rotation)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    stepping = _stepping(b, legs, before, stand, ahead)
    assert np.all(stepping.ends.reach > 0.999)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    chain = stepping(steps.stretched(stand, glide, ahead, 29), [steps.Variant(stepping.orders()[0], 5)])
    height = np.concatenate(([0.0], chain.root_position[0, :, 2] - stand.root_position[0, 2], [0.0]))
    assert height.min() < -0.003  # it comes down a few millimetres or more ...
    assert -height[1] < 0.01 * -height.min() and -height[-2] < 0.01 * -height.min()  # ... not at once
    assert np.abs(np.diff(height, 2)).max() < 0.25 * -height.min()


def test_a_foot_that_comes_into_s0_flattening_stops_rolling_where_it_is_flat():
    # carried on, a foot turning its toes down into s0 would go on into the floor
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    from assimilate.engine.stages.legs import foot_soles
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    leg = legs[0]
    quat, _, position = forward_kinematics(b, stand)
    soles = foot_soles(b, leg, position[0, leg.foot], quat[0, leg.foot], stand.rotation[0, leg.toes])

    def tip(turn):  # the toe tip's height with the foot turned by ``turn`` (rad, its own axes)
        turned = quat_multiply(quat[0, leg.foot], rotvec_to_quat(turn))
        return foot_soles(b, leg, position[0, leg.foot], turned, stand.rotation[0, leg.toes])[2, 2]
    down = np.array([0.05, 0.0, 0.0]) * (1.0 if tip([0.05, 0.0, 0.0]) < soles[2, 2] else -1.0)
    before = with_rotation(stand, leg.foot, -down)  # toes up a state before: flattening into s0
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    stepping = _stepping(b, legs, before, stand, ahead, floor)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    order = [leg.side] + [other.side for other in legs if other is not leg]
    chain = stepping(steps.stretched(stand, glide, ahead, 29), [steps.Variant(order[::-1], 5)])
    quat, _, position = forward_kinematics(b, Motion(stand.dt, chain.root_position[0], chain.rotation[0]))
    held = foot_soles(b, leg, position[:, leg.foot], quat[:, leg.foot], chain.rotation[0, :, leg.toes])
    assert tip(3 * down) < soles[2, 2] - 0.01  # carried on unchecked, the tip would sink a centimetre
    assert held[..., 2].min() > soles[..., 2].min() - 1e-3 and held[:, 2, 2].min() > soles[2, 2] - 1e-3


@pytest.mark.parametrize("pace", [0.25, 1.0])
def test_a_landing_foot_flattens_down_to_the_floor_even_where_both_ends_have_its_toes_up(pace):
    # CMU 08_01 stops into G's heel-first stance: its right foot lands at S** with the toes up
    # (3.7 cm, 8.2 cm at G) and flattening; held to its ends' heights it stopped dead at S** (1.17
    # of the capture's 95th percentile of velocity change), now it rolls on until flat on the floor.
    # Rolling fast (``pace`` 1: 0.4 rad a state), the toes go round an arc, and a share of the roll
    # taken as if they went down in a line dug the ACCAD crouch-to-walk's toes 1.9 cm into the floor
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    from assimilate.engine.stages.legs import foot_soles
    b = body()
    stand, legs, _ = _standing_with_bent_knees(b)
    leg = legs[0]
    quat, _, position = forward_kinematics(b, stand)

    def soles_turned(turn):  # the foot's sole points with the foot turned by ``turn`` (rad, its own axes)
        turned = quat_multiply(quat[0, leg.foot], rotvec_to_quat(turn))
        return foot_soles(b, leg, position[0, leg.foot], turned, stand.rotation[0, leg.toes])
    flat = soles_turned([0.0, 0.0, 0.0])
    up = np.array([0.4, 0.0, 0.0]) * (1.0 if soles_turned([0.4, 0.0, 0.0])[2, 2] > flat[2, 2] else -1.0)
    heel_down = with_rotation(stand, leg.foot, up)  # toes up, the heel on the floor
    soles = soles_turned(up)  # at s0, and as high at s1
    assert soles[2, 2] > soles[0, 2] + 0.02
    floor = ContactModel(floor=float(soles[0, 2]))
    came = pace * up  # rad per state: flattening into s0
    before = with_rotation(stand, leg.foot, up + came)
    ahead = Motion(stand.dt, heel_down.root_position + [0.0, 0.3, 0.0], heel_down.rotation)  # toes up there too
    stepping = _stepping(b, legs, before, heel_down, ahead, floor)
    glide = join(*(Motion(stand.dt, heel_down.root_position + [0.0, 0.3 * f, 0.0], heel_down.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    order = [other.side for other in legs if other is not leg] + [leg.side]  # it stays down first
    chain = stepping(steps.stretched(heel_down, glide, ahead, 29), [steps.Variant(order, 5)])
    world, _, origin = forward_kinematics(b, Motion(stand.dt, chain.root_position[0], chain.rotation[0]))
    held = foot_soles(b, leg, origin[:, leg.foot], world[:, leg.foot], chain.rotation[0, :, leg.toes])
    assert held[:, 2, 2].min() < soles[2, 2] - 0.01  # it flattens (held to the ends' heights: not at all) ...
    assert held[..., 2].min() > floor.floor - 1e-3  # ... and stops on the floor
    assert held[:8, 2, 2].min() < floor.floor + 3e-3


def _a_foot_landing_at_s0():
    """A gap 30 cm ahead whose s0 has the left foot in the air, its knee straightening at 0.1 rad a
    state: the body, the stance, its legs, the floor, the left leg, its knee's rest turn, the states
    before s0, s0, s1 and a glide between."""
    from assimilate.engine.rotations import quat_to_rotvec
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    leg = legs[0]
    knee = quat_to_rotvec(stand.rotation[0, leg.calf])
    s0 = with_rotation(stand, leg.calf, 3.0 * knee)          # the foot up, the knee straightening ...
    before = with_rotation(stand, leg.calf, 3.5 * knee)      # ... at 0.1 rad per state
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], s0.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    return b, stand, legs, floor, leg, knee, before, s0, ahead, glide


def test_a_foot_in_the_air_at_s0_is_taken_over_by_the_leg_ik_gradually():
    # the ACCAD turn stops into G's stance with its left foot in the air at S**, the knee still
    # straightening for the landing; put at once where the steps say, the knee stopped dead there
    # (1.66 of the capture's 95th percentile of velocity change; 2.3 with the carry)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.rotations import quat_to_rotvec
    from assimilate.engine.stages import steps
    b, stand, legs, floor, leg, knee, before, s0, ahead, glide = _a_foot_landing_at_s0()
    at_once = _stepping(b, legs, before, s0, ahead, floor)
    landing = _stepping(b, legs, before, s0, ahead, floor, landing=[True, False])
    assert len(landing.variants(29)) == 3 * len(at_once.variants(29)) // 2  # carried on: at once, or gradually
    order = [leg.side] + [other.side for other in legs if other is not leg]
    stretched = steps.stretched(s0, glide, ahead, 29)
    chains = landing(stretched, [steps.Variant(order, 5, 0), steps.Variant(order, 5, 5)])
    np.testing.assert_allclose(chains.rotation[0], at_once(stretched, [steps.Variant(order, 5)]).rotation[0],
                               atol=1e-12)  # taken over at once: as without a landing foot

    def knee_change(rotation):  # rad per state: how the knee's turn changes at s0
        turns = quat_to_rotvec(np.concatenate((before.rotation[:, leg.calf], s0.rotation[:, leg.calf],
                                               rotation[:1, leg.calf])))
        return float(np.linalg.norm(turns[2] - 2 * turns[1] + turns[0]))
    assert knee_change(chains.rotation[1]) < 0.5 * knee_change(chains.rotation[0])
    feet = []
    for root, rotation in zip(chains.root_position, chains.rotation):
        _, _, position = forward_kinematics(b, Motion(stand.dt, root, rotation))
        feet.append(position[:, leg.foot])
    np.testing.assert_allclose(feet[1][5:], feet[0][5:], atol=1e-9)  # then exactly where the steps put it


def test_a_foot_in_the_air_at_s0_can_come_down_where_the_capture_brings_it_down():
    # the ACCAD walk from the rest pose with G 1 m ahead: its right foot swings at 3.5 m/s at S**;
    # carried on at its own pace over the root's horizon it landed 30 to 90 cm ahead of where the
    # capture lands it, the root came down for the legs to reach, and the gap glided (1720 N at S**)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b, stand, legs, floor, leg, knee, before, s0, ahead, glide = _a_foot_landing_at_s0()
    coming = join(*(with_rotation(stand, leg.calf, f * knee) for f in (2.2, 1.5, 1.0, 1.0)))  # then down, flat
    stepping = _stepping(b, legs, before, s0, ahead, floor, landing=[True, False])
    flat = np.array([[False, True], [False, True], [True, True], [True, True]])  # (k, L)
    never = steps.touchdowns(b, legs, coming, np.zeros_like(flat) | [False, True])
    assert steps.Stepping.of(stepping.ends, stepping.landing, never) is None  # it never comes down flat
    landed = steps.Stepping.of(stepping.ends, stepping.landing, steps.touchdowns(b, legs, coming, flat))
    assert landed.captured_states() == 3 and not landed.landing.any()
    quat, _, position = forward_kinematics(b, coming)
    np.testing.assert_allclose(landed.ankle[0, 0], position[2, leg.foot], atol=1e-12)  # its foothold: flat
    np.testing.assert_allclose(landed.ankle[:, 1], stepping.ankle[:, 1], atol=1e-12)  # the other foot's: as they were
    order = [leg.side] + [other.side for other in legs if other is not leg]
    count = 29
    assert landed.double_support(count, order) >= landed.captured_states()
    chains = landed(steps.stretched(s0, glide, ahead, count), [steps.Variant(order, 5)])
    _, _, chain = forward_kinematics(b, Motion(stand.dt, chains.root_position[0], chains.rotation[0]))
    ankle = chain[:, leg.foot]
    np.testing.assert_allclose(ankle[:3], position[:3, leg.foot], atol=1e-6)  # down as the capture comes down
    lifts = np.flatnonzero(np.linalg.norm(ankle - position[2, leg.foot], axis=-1) > 1e-6)
    assert lifts[lifts > 2].min() >= landed.double_support(count, order)  # and stands there until it steps
    # carried on as it came (the foot's and the knee's pace at s0), it lands further on
    carried = stepping(steps.stretched(s0, glide, ahead, count), [steps.Variant(order, 5, 5)])
    _, _, free = forward_kinematics(b, Motion(stand.dt, carried.root_position[0], carried.rotation[0]))
    assert np.linalg.norm(free[5, leg.foot] - position[2, leg.foot]) > 0.01


def test_a_foot_in_the_air_at_s1_can_leave_the_floor_as_the_capture_lifts_it():
    # into a walk's S* with a foot swinging there, the steps brought it to S*'s foothold in the air
    # and it arrived at rest (from the rest pose into the ACCAD walk: 0.97 of the capture's 95th
    # percentile of velocity change at S*; lifted as captured 0.57)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b, stand, legs, floor, leg, knee, _, rising, _, _ = _a_foot_landing_at_s0()
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], rising.rotation)  # s1: the left foot up
    lifting = join(*(Motion(stand.dt, ahead.root_position, with_rotation(stand, leg.calf, f * knee).rotation)
                     for f in (1.0, 1.0, 1.5, 2.2)))  # the capture before s1: standing, then going up
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    stepping = _stepping(b, legs, stand, stand, ahead, floor)
    planted = np.ones((5, 2, 3), bool)
    planted[2:, 0] = [[False, True, True], [False, False, False], [False, False, False]]  # heel off, then up
    assert steps.Takeoff.of(b, legs, lifting, np.ones((5, 2, 3), bool)) is None  # no foot in the air at s1
    lifted = steps.Stepping.of(stepping.ends, takeoff=steps.Takeoff.of(b, legs, lifting, planted))
    assert lifted.captured_states() == 1  # it last stands (on its ball) at the lead-up's third state
    quat, _, position = forward_kinematics(b, lifting)
    np.testing.assert_allclose(lifted.ankle[1, 0], position[2, leg.foot], atol=1e-12)  # its foothold: where it last stood
    np.testing.assert_allclose(lifted.ankle[:, 1], stepping.ankle[:, 1], atol=1e-12)  # the other foot's: as they were
    order = [leg.side] + [other.side for other in legs if other is not leg]
    count = 29
    chains = lifted(steps.stretched(stand, glide, ahead, count), [steps.Variant(order)])
    _, _, chain = forward_kinematics(b, Motion(stand.dt, chains.root_position[0], chains.rotation[0]))
    np.testing.assert_allclose(chain[-1, leg.foot], position[3, leg.foot], atol=1e-6)  # up as the capture goes up
    standing = np.linalg.norm(chain[:, leg.foot] - position[2, leg.foot], axis=-1) < 1e-6
    assert standing[count - lifted.double_support(count, order):count - 1].all()  # from its step on
    assert not standing[0]  # it steps there from s0's foothold


def test_a_stepping_is_built_once_from_the_capture_s_touchdown_and_take_off_together():
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b, stand, legs, floor, leg, knee, before, s0, _, _ = _a_foot_landing_at_s0()
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], s0.rotation)  # s1: the left foot up too
    coming = join(*(with_rotation(stand, leg.calf, f * knee) for f in (2.2, 1.5, 1.0, 1.0)))  # down, flat at the third
    flat = np.array([[False, True], [False, True], [True, True], [True, True]])
    lifting = join(*(Motion(stand.dt, ahead.root_position, with_rotation(stand, leg.calf, f * knee).rotation)
                     for f in (1.0, 1.0, 1.5, 2.2)))  # it last stands at the second
    planted = np.ones((5, 2, 3), bool)
    planted[2:, 0] = False
    ends = steps.GapEnds.of(b, legs, before, s0, ahead, floor, rising=[True, False])
    touchdown, takeoff = steps.touchdowns(b, legs, coming, flat), steps.Takeoff.of(b, legs, lifting, planted)
    both = steps.Stepping.of(ends, [True, False], touchdown, takeoff)
    _, _, down = forward_kinematics(b, coming)
    _, _, up = forward_kinematics(b, lifting)
    np.testing.assert_allclose(both.ankle[:, 0], [down[2, leg.foot], up[1, leg.foot]], atol=1e-12)
    np.testing.assert_allclose(both.ankle[:, 1], ends.ankle[:, 1], atol=1e-12)  # the other foot's: as they were
    assert not both.landing.any() and not both.rising.any() and both.captured_states() == 3
    assert not both.came.ankle[0].any() and not both.came.turn[leg.calf].any()  # it comes down and stands
    np.testing.assert_array_equal(ends.came.turn[leg.calf] != 0, [True, False, False])  # the ends keep theirs
    # each alone as if the other were not used
    landed, lifted = steps.Stepping.of(ends, [True, False], touchdown), steps.Stepping.of(ends, takeoff=takeoff)
    np.testing.assert_array_equal(landed.ankle[0], both.ankle[0])
    np.testing.assert_array_equal(lifted.ankle[1], both.ankle[1])
    assert landed.rising[0] and lifted.ankle[0, 0].tolist() == ends.ankle[0, 0].tolist()
    # a touchdown no foot in the air at s0 needs, or that a landing foot never makes, is no stepping
    assert steps.Stepping.of(ends, [False, False], touchdown, takeoff) is None
    never = steps.touchdowns(b, legs, coming, np.zeros_like(flat))
    assert steps.Stepping.of(ends, [True, False], never, takeoff) is None


def test_a_stepping_chain_keeps_a_knee_no_further_past_straight_than_the_gap_s_ends():
    # the search's chain, easing out of S**, carried the ACCAD walk's right knee (straightening
    # for a landing) 34 degrees past straight; the leg IK keeps a knee that far past straight
    # while it need be no shorter, so the leg stayed too long and pushed its foot 6 cm into the floor
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.rotations import quat_to_rotvec
    from assimilate.engine.stages import steps
    from assimilate.engine.stages.legs import sole_depth
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    past = stand
    for leg in legs:  # the chain's knees 0.5 rad past straight
        past = with_rotation(past, leg.calf, -2.5 * quat_to_rotvec(stand.rotation[0, leg.calf]))
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], past.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    stepping = _stepping(b, legs, stand, stand, ahead, floor)
    chains = stepping(steps.stretched(stand, glide, ahead, 29), [steps.Variant(order) for order in stepping.orders()])
    _, _, start = forward_kinematics(b, stand)
    _, _, end = forward_kinematics(b, ahead)
    for root, rotation in zip(chains.root_position, chains.rotation):
        chain = Motion(stand.dt, root, rotation)
        _, _, position = forward_kinematics(b, chain)
        for leg in legs:  # each foot stands exactly on its footholds while down, on the floor
            ankle = position[:, leg.foot]
            down = np.minimum(np.linalg.norm(ankle - start[0, leg.foot], axis=-1),
                              np.linalg.norm(ankle - end[0, leg.foot], axis=-1)) < 1e-6
            assert down.sum() >= 10
        assert sole_depth(b, floor, chain).max() <= 1e-6


def test_a_gap_whose_feet_glide_steps_where_the_floor_then_bears_the_body():
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    ahead = Motion(stand.dt, stand.root_position + [0.0, 0.3, 0.0], stand.rotation)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.0, 0.3 * f, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    evaluator = Evaluator(b, floor)
    footing = G.Footing(legs, root_jump=0.0)

    def support(states):  # planted feet at each of s0 ... s1, and the RMS residual force there
        dyn = evaluator.dynamics(join(stand, stand, states, ahead, ahead))
        residual = np.linalg.norm(dyn.residual_force[1:-1], axis=-1)
        return dyn.planted[1:-1].any(axis=-1), float(np.sqrt(np.mean(residual ** 2)))

    gliding, held = support(glide)
    assert not gliding[1:-1].any() and held > 100.0  # nothing planted: the residual holds the body up
    gap = G.Gap(evaluator, stand, stand, ahead, ahead, 1e6, footing=footing)
    stepped = R.stepped(gap, gap.chain(glide)).states
    assert stepped.state_count > glide.state_count  # two steps take longer than the glide
    planted, borne = support(stepped)
    assert np.all(planted.any(axis=1)) and borne <= G.STEP_SUPPORT * held
    # feet that need not move do not step: no stepping chain
    still = G.Gap(evaluator, stand, stand, stand, stand, 1e6, footing=footing)
    assert R.stepped(still, still.chain(join(*(take(stand, 0) for _ in range(4))))) is None


def test_where_the_fewest_steps_would_crouch_too_low_each_foot_takes_one_more(monkeypatch):
    # from a walk into the rest pose half a metre to the side (the ACCAD walk from the rest pose
    # with G 2 m ahead), one step each left the feet so far apart that the root came down 8 cm
    # for the legs to reach; no such chain may crouch, so the gap glided and the root stopped
    # dead at S** (2068 N of residual force there)
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages import steps
    b = body()
    stand, legs, floor = _standing_with_bent_knees(b)
    side = Motion(stand.dt, stand.root_position + [0.5, 0.0, 0.0], stand.rotation)
    glide = join(*(Motion(stand.dt, stand.root_position + [0.5 * f, 0.0, 0.0], stand.rotation)
                   for f in np.linspace(0, 1, 9)[1:-1]))
    stepping = _stepping(b, legs, stand, stand, side)
    assert stepping.most_steps() == 1 and stepping.most_steps(1) == 2
    assert all(order == order[:2] * 2 for order in stepping.orders(1))
    for fewest, more in zip(stepping.orders(), stepping.orders(1)):  # the same foot first, a narrower stance
        assert more[0] == fewest[0] and steps.widest(stepping.ankle, more) < steps.widest(stepping.ankle, fewest)
    crouch = 0.02  # of a leg: tighter than the default, so that one step each crouches too low here
    monkeypatch.setattr(G, "STEP_CROUCH", crouch)
    top = float(stand.root_position[0, 2])
    footing = G.Footing(legs, root_jump=0.0, lowest_root=top)
    evaluator = Evaluator(b, floor)
    one_each = stepping(steps.stretched(stand, glide, side, 26), stepping.variants(26))
    assert np.all(top - one_each.root_position[..., 2].min(axis=-1) > crouch * stepping.ends.length.mean())
    gap = G.Gap(evaluator, stand, stand, side, side, 1e6, footing=footing)
    stepped = R.stepped(gap, gap.chain(glide)).states
    assert top - stepped.root_position[:, 2].min() <= crouch * stepping.ends.length.mean()
    _, _, position = forward_kinematics(b, stepped)
    for leg in legs:  # two steps each: the ankle leaves the floor twice
        lifted = position[:, leg.foot, 2] > position[0, leg.foot, 2] + 0.01
        assert np.count_nonzero(np.diff(lifted.astype(int)) == 1) == 2
    # where they do not, the fewest steps are kept
    monkeypatch.setattr(G, "STEP_CROUCH", 0.05)
    gap = G.Gap(evaluator, stand, stand, side, side, 1e6, footing=footing)
    fewest = R.stepped(gap, gap.chain(glide)).states
    _, _, position = forward_kinematics(b, fewest)
    lifted = position[:, legs[0].foot, 2] > position[0, legs[0].foot, 2] + 0.01
    assert np.count_nonzero(np.diff(lifted.astype(int)) == 1) == 1


def test_a_foot_s_soles_placed_alone_are_where_the_whole_body_s_kinematics_put_them():
    from assimilate.engine.contact import sole_positions
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.stages.legs import foot_soles, legs_of
    b = body()
    motion = smooth_random(b, states=20, batch=(2,))
    quat, frames, position = forward_kinematics(b, motion)
    legs = legs_of(b, frames[0], position[0])
    soles = sole_positions(b, position, frames)  # (2, T, 2, 3, 3)
    assert len(legs) == 2 and all(leg.toes.size for leg in legs)
    for leg in legs:
        alone = foot_soles(b, leg, position[..., leg.foot, :], quat[..., leg.foot, :],
                           motion.rotation[..., leg.toes, :])
        np.testing.assert_allclose(alone, soles[..., leg.side, :, :], atol=1e-12)


def test_settling_lets_the_root_s_height_go_on_as_it_came_into_s0_and_fade_out():
    b = body()
    s0 = still(b, 1)
    before = Motion(s0.dt, s0.root_position - [0.0, 0.0, 0.01], s0.rotation)  # rising 1 cm a state into s0
    drop = 0.03 * np.arange(1, 7)  # the chain falls 3 cm a state from s0
    inserted = Motion(s0.dt, np.repeat(s0.root_position, 6, axis=0) - drop[:, None] * [0.0, 0.0, 1.0],
                      np.repeat(s0.rotation, 6, axis=0))
    evaluator = Evaluator(b, FLOOR)
    settled = R.Floor.of_gap(evaluator, G.Footing((), root_jump=0.0), s0, s0).settle(before, s0, inserted)
    z = settled.root_position[:, 2] - s0.root_position[0, 2]
    assert z[0] == pytest.approx(0.01, abs=1e-12)  # the first state goes on as the root came
    assert abs(z[-1] + drop[-1]) < 0.1 * drop[-1]  # the last is nearly where the chain had it
    np.testing.assert_array_equal(settled.rotation, inserted.rotation)
    np.testing.assert_array_equal(settled.root_position[:, :2], inserted.root_position[:, :2])
    # a change of pace (here 0.04 m a state, 1.2 m/s) within 0.9 of the source's own is left as it is
    calm = R.Floor.of_gap(evaluator, G.Footing((), root_jump=2.0), s0, s0).settle(before, s0, inserted)
    np.testing.assert_allclose(calm.root_position, inserted.root_position, atol=1e-12)


def test_the_adaptation_summary_reads_part_by_part_with_sides_apart_only_where_they_differ():
    from assimilate.engine.parts import PART_NAMES
    from assimilate.engine.report import Adaptation
    from assimilate.engine.report_text import adaptation_lines
    amplitude = dict.fromkeys(PART_NAMES, 1.0)
    amplitude.update(head=1.258, upperarm_l=1.12, upperarm_r=1.121, thigh_l=0.91, thigh_r=1.0)
    lines = adaptation_lines(Adaptation(0.2064, 0.1694, amplitude, 1.06, 0.866))
    assert lines == ["objective 0.206 -> 0.169",
                     "trunk head 1.26, thoracic 1.00, lumbar 1.00, pelvis 1.00",
                     "arms upperarm 1.12, forearm 1.00, hand 1.00",
                     "legs thigh 0.91/1.00, calf 1.00, foot 1.00",
                     "root bob 1.06, surge 0.87"]


def test_bending_turns_each_state_about_its_root_and_bends_the_path_to_match():
    from assimilate.engine.placement import bend
    b = body()
    walk = still(b, 30)  # the standard body faces -Y: walk that way, 4 cm a state
    root = walk.root_position.copy()
    root[:, 1] -= 0.04 * np.arange(30)
    walk = Motion(walk.dt, root, walk.rotation)
    yaw = np.linspace(0.0, 0.3, 30)
    bent = bend(b, walk, yaw)
    np.testing.assert_allclose(bent.root_position[0], walk.root_position[0], atol=1e-12)
    steps = np.diff(bent.root_position[:, :2], axis=0)
    np.testing.assert_allclose(np.linalg.norm(steps, axis=-1), 0.04, atol=1e-12)  # the path keeps its length
    np.testing.assert_allclose(np.arctan2(steps[:, 1], steps[:, 0]), -np.pi / 2 + yaw[1:], atol=1e-12)
    np.testing.assert_allclose(heading(b, bent) - heading(b, walk), yaw, atol=1e-12)  # each state faces along it
    np.testing.assert_array_equal(bent.rotation[:, 1:], walk.rotation[:, 1:])  # the joints as they were
    np.testing.assert_array_equal(bent.root_position[:, 2], walk.root_position[:, 2])


def test_the_source_bends_toward_a_goal_off_its_path_within_its_limits_and_not_when_on_it():
    from assimilate.engine.placement import BEND_LIMIT, bend_toward, nearest_bend
    path = np.stack((np.linspace(0.0, 3.0, 300), np.zeros(300)), -1)  # 3 m straight ahead, along +X
    yaw, distance = nearest_bend(path, np.array([2.5, 0.4]))  # G 0.4 m to the left, 2.5 m ahead
    assert 0.0 < yaw < BEND_LIMIT and distance < 0.01
    assert nearest_bend(path, np.array([2.5, -0.4]))[0] == pytest.approx(-yaw)  # to the right: the other way
    assert nearest_bend(path, np.array([2.005, 0.0])) == (0.0, 0.0)  # on the path (between states): not bent
    assert nearest_bend(path, path[0])[0] == 0.0  # at the start, where any bend reaches it: not bent either
    assert 0.9 * BEND_LIMIT <= nearest_bend(path, np.array([2.9, 2.9]))[0] <= BEND_LIMIT  # far aside: the limit
    short = path[::30]  # 10 states, G nearest the 9th: at most 2 mrad a state up to it, so the feet barely slide
    assert 0.9 * 8 * 2e-3 <= nearest_bend(short, np.array([2.5, 0.4]))[0] <= 8 * 2e-3
    b = body()
    start = still(b, 1)
    walk = still(b, 60)
    root = walk.root_position.copy()
    root[:, 1] -= 0.04 * np.arange(60)
    walk = Motion(walk.dt, root, walk.rotation)
    assert bend_toward(b, walk, goal_from_offset(b, start, (0.0, 2.0, 0.0)))[0] is walk  # straight to G: as it is
    goal = goal_from_offset(b, start, (0.08, 2.0, 0.0))  # G 8 cm to the right, 2 m ahead
    bent, turn = bend_toward(b, walk, goal)
    assert turn < 0.0  # facing -Y, right is -X: a turn clockwise
    straight = np.linalg.norm(walk.root_position[:, :2] - goal.root_position[0, :2], axis=-1)
    assert np.linalg.norm(bent.root_position[:, :2] - goal.root_position[0, :2], axis=-1).min() < 0.02
    beyond = np.argmin(straight)  # the bend is all taken by the state nearest G, and kept after it
    np.testing.assert_allclose(heading(b, bent)[beyond:] - heading(b, walk)[beyond:], turn, atol=1e-12)


def _winding_walk(seed):
    """A walk of 20-300 states, 0.04 m a state, turning at random (the seed's own pace of turning),
    and a goal near one of its states."""
    rng = np.random.default_rng(seed)
    states = int(rng.integers(20, 300))
    facing = np.cumsum(rng.normal(0.0, rng.uniform(0.01, 0.3), states - 1))
    path = np.concatenate(([[0.0, 0.0]], np.cumsum(0.04 * np.stack((np.cos(facing), np.sin(facing)), -1), 0)))
    return path, path[rng.integers(0, states)] + rng.normal(0, 0.5, 2)


def test_the_bend_is_found_exactly_as_if_every_bend_of_the_whole_path_were_tried():
    from assimilate.engine.placement import BEND_LIMIT, BEND_PER_STATE, BEND_STEPS, bend_ramp, bent_path, \
        nearest_bend, path_distance

    def every_bend(path, goal):  # what nearest_bend promises, the long way
        ramp = bend_ramp(path, goal)
        limit = min(BEND_LIMIT, BEND_PER_STATE / max(np.diff(ramp).max(), 1e-12))
        yaws = limit * np.arange(-(BEND_STEPS // 2), BEND_STEPS // 2 + 1) / (BEND_STEPS // 2)
        distance = path_distance(bent_path(path, yaws[:, None] * ramp), goal)
        near = distance <= distance.min() + 1e-3
        best = int(np.argmin(np.where(near, np.abs(yaws), np.inf)))
        return float(yaws[best]), float(distance[best])

    rng = np.random.default_rng(3)
    facing = np.cumsum(rng.normal(0.0, 0.02, 5000))  # a wandering walk of 5000 states, 0.04 m a state
    walk = np.concatenate(([[0.0, 0.0]], np.cumsum(0.04 * np.stack((np.cos(facing), np.sin(facing)), -1), 0)))
    there_and_back = np.concatenate((walk[:120], walk[:120][::-1]))  # every state near G
    cases = [(walk, walk[80] + [0.0, 0.5]), (walk, walk[2500] + [0.3, -0.2]), (walk, walk[-1] + [1.0, 0.0]),
             (there_and_back, walk[119] + [0.2, 0.6]), (there_and_back, walk[60] + [-0.4, 0.1])]
    # winding paths that pass near G more than once: bends from far apart come within a millimetre
    # (trying too few of them, or too short a path, gave another bend on each of these)
    cases += [_winding_walk(seed) for seed in (45, 52, 100, 287, 419, 593, 650, 1657, 1938)]
    for path, goal in cases:
        assert nearest_bend(path, goal) == every_bend(path, goal)


def test_a_wider_calf_swing_never_takes_a_knee_further_past_straight_than_the_capture():
    from assimilate.engine.kinematics import forward_kinematics
    from assimilate.engine.parts import PART_NAMES
    from assimilate.engine.stages.adapt import VARIABLES, adaptation_problem
    from assimilate.engine.stages.legs import knee_flexion, legs_of
    b = body()
    motion = still(b, 30)
    rotation = motion.rotation.copy()
    flexion = 0.35 + 0.37 * np.cos(np.linspace(0.0, 4 * np.pi, 30))  # rad: from 41 degrees to 1.1 past straight
    for part in ("calf_l", "calf_r"):
        calf = next(s for s in range(b.segment_count) if b.host_part[s] == part and b.host_part[b.parents[s]] != part)
        rotation[:, calf] = rotvec_to_quat(np.stack((flexion, 0 * flexion, 0 * flexion), -1))
    motion = Motion(motion.dt, motion.root_position + [0.0, 0.0, 0.5], rotation)  # in the air: the legs swing free
    quat, frames, position = forward_kinematics(b, motion)
    legs = legs_of(b, frames, position)
    assert len(legs) == 2
    captured = knee_flexion(b, legs, quat, position)  # (2, T)
    assert captured.min() < np.radians(-1.0)
    _, candidates = adaptation_problem(Evaluator(b, FLOOR), Evaluator(b, FLOOR), motion)
    wider = np.ones((1, VARIABLES))
    wider[0, [PART_NAMES.index("calf_l"), PART_NAMES.index("calf_r")]] = 1.2  # scaled about the (bent) mean pose
    q, _, p = forward_kinematics(b, candidates(wider))
    adapted = knee_flexion(b, legs, q[0], p[0])
    assert np.all(adapted >= np.minimum(captured, 0.0) - 1e-6)  # never further past straight than captured
    assert adapted.max() > captured.max() + np.radians(3.0)  # while the swing does widen
