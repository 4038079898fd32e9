"""Retargeting onto another body: rest poses factored out, chains matched, root scaled, feet planted."""
import numpy as np
import pytest

from assimilate.engine.body import body_from_skeleton
from assimilate.engine.contact import ContactModel, rest_clearance, sole_positions
from assimilate.engine.kinematics import forward_kinematics
from assimilate.engine.mapping import map_bones
from assimilate.engine.motion import Motion
from assimilate.engine.parts import standard_preset
from assimilate.engine.rotations import matrix_to_quat, quat_conjugate, quat_multiply, quat_rotate
from assimilate.engine.skeleton import Skeleton
from assimilate.engine.stages import retarget
from assimilate.engine.stages.states import slerp
from skeletons import cmu_bones, make_skeleton
from synthetic import smooth_random

ARM_WORDS = ("Arm", "Hand", "Finger", "Thumb")
LEG_WORDS = ("UpLeg", "Leg", "Foot", "Toe")


def _body(bones, roll=0.0):
    """The body of a rig of ``bones``, each bone's rest frame turned ``roll`` rad further about its axis."""
    skeleton = make_skeleton(bones)
    c, s = np.cos(roll), np.sin(roll)
    about_y = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])
    skeleton = Skeleton(skeleton.names, skeleton.parents, skeleton.rest_matrix @ about_y, skeleton.tail,
                        skeleton.object_matrix)
    return body_from_skeleton(skeleton, map_bones(skeleton), standard_preset())[0]


def _turned_about_y(point, centre, angle):
    v = np.subtract(point, centre)
    c, s = np.cos(angle), np.sin(angle)
    return tuple(np.asarray(centre) + [c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]])


def a_pose(bones, degrees=40.0):
    """The arms (below the clavicles) turned down by ``degrees`` about each shoulder."""
    out = []
    for name, parent, head, tail in bones:
        if any(w in name for w in ARM_WORDS) and "Shoulder" not in name:
            sign = 1.0 if name.startswith("L") else -1.0
            shoulder = (sign * 0.17, 0.0, 1.40)
            head, tail = (_turned_about_y(p, shoulder, sign * np.radians(degrees)) for p in (head, tail))
        out.append((name, parent, head, tail))
    return out


def legs_scaled(bones, factor):
    """Thighs and calves ``factor`` as long (the body above lowered or raised to keep the feet down)."""
    hip_z, ankle_z = 0.88, 0.08
    drop = (1.0 - factor) * (hip_z - ankle_z)
    out = []
    for name, parent, head, tail in bones:
        def moved(p):
            z = p[2]
            if z <= ankle_z + 1e-9:
                return p
            if z <= hip_z + 1e-9 and any(w in name for w in LEG_WORDS):
                return (p[0], p[1], ankle_z + factor * (z - ankle_z))
            return (p[0], p[1], z - drop)
        out.append((name, parent, moved(head), moved(tail)))
    return out


def turned(bones, degrees):
    """The whole rig turned about the vertical through the origin."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))

    def turn(p):
        return (c * p[0] - s * p[1], s * p[0] + c * p[1], p[2])
    return [(name, parent, turn(head), turn(tail)) for name, parent, head, tail in bones]


def _directions(body, quat, cls):
    b = retarget.chain(body, cls)[0]
    return quat_rotate(quat[..., b, :], np.broadcast_to(body.axis[b], quat.shape[:-2] + (3,)))


def _angle_deg(a, b):
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_a_body_retargeted_onto_itself_keeps_every_chain_and_turns_side_bones_with_their_class():
    body = _body(cmu_bones())
    plan = retarget.plan(body, body)
    assert plan.leg_ratio == pytest.approx(1.0)
    assert np.allclose(np.abs(plan.alignment[:, 0]), 1.0)
    quat, _, _ = forward_kinematics(body, smooth_random(body, states=30))
    world = retarget.world_rotations(plan, quat)
    chains = sorted({b for c in set(body.segment_class) - {"link"} for b in retarget.chain(body, c)})
    assert len(chains) == body.segment_count - 2  # all but the hip joints (LHipJoint, RHipJoint)
    assert np.allclose(np.abs(np.sum(world[:, chains] * quat[:, chains], -1)), 1.0, atol=1e-9)
    change = _from_rest(body, world)
    for hip_joint in set(range(body.segment_count)) - set(chains):  # they turn with the pelvis
        assert np.allclose(np.abs(np.sum(change[:, hip_joint] * change[:, 0], -1)), 1.0, atol=1e-9)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0])
def test_an_a_pose_target_with_other_rolls_points_every_limb_where_the_capture_points_it(yaw_deg):
    """Legs 20 % shorter, arms 40 degrees down, every bone rolled 1.1 rad, facing ``yaw_deg`` away."""
    source = _body(cmu_bones())
    target = _body(turned(a_pose(legs_scaled(cmu_bones(), 0.8)), yaw_deg), roll=1.1)
    plan = retarget.plan(source, target)
    assert plan.leg_ratio == pytest.approx(0.8, rel=0.02)
    quat, _, _ = forward_kinematics(source, smooth_random(source, states=40, amplitude=0.6))
    world = retarget.world_rotations(plan, quat)
    rest_gap = _angle_deg(*(_directions(b, matrix_to_quat(b.rest_world_rotations())[None], "upperarm_l")
                            for b in (target, source)))
    assert rest_gap.min() > 30.0  # the rest poses really differ
    for cls in ("upperarm_l", "forearm_r", "hand_l", "thigh_r", "calf_l", "head", "lumbar", "foot_l"):
        assert _angle_deg(_directions(target, world, cls), _directions(source, quat, cls)).max() < 1e-3, cls
    facing = [_left_hip(b, q) for b, q in ((target, world), (source, quat))]  # the pelvis faces as the capture's
    assert _angle_deg(*facing).max() < 1e-3


def _left_hip(body, world):
    """``(T, 3)``: the pelvis's rest direction from the right hip to the left, turned as ``world`` turns it."""
    heads = body.rest_heads()
    left = heads[retarget.chain(body, "thigh_l")[0]] - heads[retarget.chain(body, "thigh_r")[0]]
    change = _from_rest(body, world)[:, 0]
    return quat_rotate(change, np.broadcast_to(left, change.shape[:-1] + (3,)))


def test_a_four_bone_spine_takes_a_two_bone_spine_by_fractions_of_the_chain():
    bones = cmu_bones()
    spine = []  # Spine and Spine1 (1.07 -> 1.40 m) as four thoracic bones
    for name, parent, head, tail in bones:
        if name == "Spine":
            for k in range(4):
                z0, z1 = 1.07 + k * 0.33 / 4, 1.07 + (k + 1) * 0.33 / 4
                spine.append((f"Spine{k}" if k else "Spine", f"Spine{k - 1}" if k > 1 else ("Spine" if k else parent),
                              (0, 0, z0), (0, 0, z1)))
        elif name != "Spine1":
            spine.append((name, "Spine3" if parent == "Spine1" else parent, head, tail))
    skeleton = make_skeleton(spine)
    override = {"thoracic": ["Spine", "Spine1", "Spine2", "Spine3"]}
    target = body_from_skeleton(skeleton, map_bones(skeleton, override=override), standard_preset())[0]
    source = _body(bones)
    plan = retarget.plan(source, target)
    ours, theirs = retarget.chain(target, "thoracic"), retarget.chain(source, "thoracic")
    assert len(ours) == 4 and len(theirs) == 2
    assert list(plan.blend[ours]) == pytest.approx([0.0, 0.25, 0.75, 0.0])
    quat, _, _ = forward_kinematics(source, smooth_random(source, states=20, amplitude=0.6))
    change = [_from_rest(b, q) for b, q in ((target, retarget.world_rotations(plan, quat)), (source, quat))]
    for mine, theirs_at in ((ours[0], theirs[0]), (ours[-1], theirs[-1])):  # the ends take the ends' changes
        assert np.allclose(np.abs(np.sum(change[0][:, mine] * change[1][:, theirs_at], -1)), 1.0, atol=1e-9)
    middle = slerp(change[1][:, theirs[0]], change[1][:, theirs[1]], np.full(len(quat), 0.25))
    assert np.allclose(np.abs(np.sum(change[0][:, ours[1]] * middle, -1)), 1.0, atol=1e-9)


def _from_rest(body, world):
    """``(T, B, 4)``: each segment's world rotation relative to its rest frame (D = R R0^-1)."""
    return quat_multiply(world, quat_conjugate(matrix_to_quat(body.rest_world_rotations())))


def _sway_with_the_left_foot_planted(body, states=60):
    """The rest pose with the hips swaying 6 cm forwards and sideways and sinking 3 cm: its left foot
    slides with them, though the contacts say it is planted throughout."""
    t = np.arange(states) / 30.0
    rotation = np.zeros((states, body.segment_count, 4))
    rotation[..., 0] = 1.0
    root = body.joint_offset[0] + np.column_stack((0.06 * np.sin(2 * t), 0.06 * np.sin(3 * t), -0.03 * (1 - np.cos(t))))
    planted = np.zeros((states, 2, 3), bool)
    planted[:, 0] = True
    return Motion(1 / 30.0, root, rotation), planted


def test_a_planted_foot_is_held_where_it_stands_and_on_the_floor_whatever_the_hips_do():
    body = _body(legs_scaled(cmu_bones(), 0.9))
    motion, planted = _sway_with_the_left_foot_planted(body)
    floor = ContactModel(floor=0.0)
    held = retarget.plant_feet(body, motion, floor, planted)
    quat, frames, position = forward_kinematics(body, held)
    soles = sole_positions(body, position, frames)
    left = soles[:, 0]
    assert np.ptp(left[..., :2], axis=0).max() < 1e-3  # without the IK it slides 12 cm
    height = left[..., 2] - rest_clearance(body)[0]
    assert np.abs(height.min(axis=-1)).max() < 2e-3  # the lowest sole point stands on the floor
    _, frames, position = forward_kinematics(body, motion)
    before = sole_positions(body, position, frames)
    assert np.ptp(before[:, 0, :, :2], axis=0).max() > 0.1  # the test is not vacuous
    assert np.allclose(soles[:, 1], before[:, 1] + (soles[:, 1] - before[:, 1]).mean(axis=0), atol=1e-9)


def test_root_travel_scales_with_the_legs_and_the_planted_feet_stand_on_the_floor():
    source = _body(cmu_bones())
    target = _body(legs_scaled(cmu_bones(), 0.8))
    motion, planted = _sway_with_the_left_foot_planted(source)
    walk = np.column_stack((np.zeros(len(planted)), -0.01 * np.arange(len(planted)), np.zeros(len(planted))))
    moving = Motion(motion.dt, motion.root_position + walk, motion.rotation)  # sways and glides 0.6 m ahead
    plan = retarget.plan(source, target)
    carried = retarget.carry(plan, moving, ContactModel(floor=0.0), np.zeros_like(planted))
    hips = [retarget.hip_centre(b, forward_kinematics(b, m)[2]) for b, m in ((source, moving), (target, carried))]
    travel = [h[-1, :2] - h[0, :2] for h in hips]
    assert travel[1] == pytest.approx(plan.leg_ratio * travel[0], abs=1e-9)
    assert plan.leg_ratio == pytest.approx(0.8, rel=0.02)
