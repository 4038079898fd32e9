"""The body model against the paper's Fig. 4, de Leva's table and the documented mass rules.

Known answers come from outside the code: the paper's table (METHOD.md), de Leva (1996) Table 4
(male) as published, the mass rules written in body.py's docstring, and the geometry of the
synthetic skeletons in skeletons.py.
"""
import numpy as np
import pytest

from assimilate.engine.body import body_from_skeleton, detect_unit_scale, standard_body
from assimilate.engine.clip import standing_height
from assimilate.engine.mapping import map_bones
from assimilate.engine.parts import PART_NAMES, preset_from_json, standard_preset

from skeletons import CMU_UNIT, bone_lengths, cmu_3dsmax_bones, cmu_bones, make_skeleton, rotation_x, scale_matrix

# de Leva (1996), Table 4, male: centre of mass from the proximal joint and radii of gyration
# (sagittal, transverse, longitudinal), all as fractions of the segment length.
DE_LEVA = {
    "upperarm": (0.5772, 0.285, 0.269, 0.158),
    "forearm": (0.4574, 0.276, 0.265, 0.121),
    # de Leva's hand ends at the MET3 knuckle, 0.53 of the wrist-to-fingertip length used here
    "hand": (0.7900 * 0.53, 0.628 * 0.53, 0.513 * 0.53, 0.401 * 0.53),
    "thigh": (0.4095, 0.329, 0.329, 0.149),
    "calf": (0.4459, 0.255, 0.249, 0.103),
    "foot": (0.4415, 0.257, 0.245, 0.124),
}
# METHOD.md, Fig. 4: part -> (kg, m); limb rows per side.
FIG4 = {"head": (7.8, 0.18), "thoracic": (14.40, 0.27), "lumbar": (7.44, 0.13), "pelvis": (6.60, 0.24),
        "upperarm": (1.80, 0.29), "forearm": (0.60, 0.29), "hand": (0.48, 0.11),
        "thigh": (6.00, 0.43), "calf": (2.40, 0.52), "foot": (0.60, 0.14)}


def fig4(part):
    return FIG4[part[:-2] if part.endswith(("_l", "_r")) else part]


@pytest.fixture(scope="module")
def std():
    return standard_body(standard_preset())


def seg(body, name):
    return body.segment_names.index(name)


# ----------------------------------------------------------------------------------------------
# The analytic standard body


def test_standard_body_has_21_segments_and_20_joints(std):
    assert std.segment_count == 21
    assert int(np.sum(std.parents >= 0)) == 20
    assert list(std.parents).count(-1) == 1 and std.parents[0] == -1
    assert all(std.parents[b] < b for b in range(1, 21))  # parents first
    assert set(PART_NAMES) <= set(std.segment_class)
    assert set(std.segment_class) - set(PART_NAMES) == {"neck", "clavicle_l", "clavicle_r", "toe_l", "toe_r"}


def test_standard_body_masses_are_the_papers(std):
    assert std.total_mass == pytest.approx(60.0, abs=1e-12)
    masses = std.part_mass()
    for part in PART_NAMES:
        assert masses[part] == pytest.approx(fig4(part)[0], abs=1e-12), part
    # link shares (body.py): neck 20 % of the head, each clavicle 5 % of the thoracic, toe 20 % of the foot
    assert std.mass[seg(std, "neck")] == pytest.approx(0.2 * 7.8)
    assert std.mass[seg(std, "head")] == pytest.approx(0.8 * 7.8)
    assert std.mass[seg(std, "clavicle_l")] == pytest.approx(0.05 * 14.4)
    assert std.mass[seg(std, "clavicle_r")] == pytest.approx(0.05 * 14.4)
    assert std.mass[seg(std, "thoracic")] == pytest.approx(0.9 * 14.4)
    assert std.mass[seg(std, "toe_l")] == pytest.approx(0.2 * 0.6)
    assert std.mass[seg(std, "foot_r")] == pytest.approx(0.8 * 0.6)
    np.testing.assert_array_equal(std.C_m, 1.0)
    np.testing.assert_array_equal(std.C_b, 1.0)


def test_standard_body_is_185_m_tall_with_the_papers_segment_lengths(std):
    assert standing_height(std) == pytest.approx(1.85, abs=1e-9)
    for part in PART_NAMES:
        if part == "head":  # the head part is the neck link plus the head segment
            total = std.length[seg(std, "neck")] + std.length[seg(std, "head")]
            assert total == pytest.approx(0.18)
        else:
            assert std.length[seg(std, part)] == pytest.approx(fig4(part)[1]), part
    heads = std.rest_heads()
    # documented heights: ankle 0.08, knee 0.60, hip 1.03, lumbar 1.27, thoracic 1.40, neck 1.67
    for name, z in (("foot_l", 0.08), ("calf_r", 0.60), ("thigh_l", 1.03), ("lumbar", 1.27),
                    ("thoracic", 1.40), ("neck", 1.67)):
        assert heads[seg(std, name), 2] == pytest.approx(z), name
    # facing -Y, left towards +X
    assert heads[seg(std, "upperarm_l"), 0] > 0 > heads[seg(std, "upperarm_r"), 0]
    assert std.rest_distals()[seg(std, "toe_l"), 1] < heads[seg(std, "foot_l"), 1]


@pytest.mark.parametrize("part", [f"{k}_{s}" for k in DE_LEVA for s in "lr"])
def test_limb_centre_of_mass_and_inertia_follow_de_leva(std, part):
    b = seg(std, part)
    fraction, r_sag, r_trans, r_long = DE_LEVA[part[:-2]]
    length, mass = std.length[b], std.mass[b]
    axis = std.axis[b]
    np.testing.assert_allclose(std.com[b], fraction * length * axis, atol=1e-12)
    # in world at rest: along the segment from its joint
    world_com = std.rest_heads()[b] + std.rest_world_rotations()[b] @ std.com[b]
    distal = std.rest_distals()[b]
    np.testing.assert_allclose(world_com, std.rest_heads()[b] + fraction * (distal - std.rest_heads()[b]),
                               atol=1e-12)
    inertia = std.inertia[b]
    np.testing.assert_allclose(inertia, inertia.T, atol=1e-15)
    assert np.linalg.eigvalsh(inertia).min() > 0
    # axially symmetric (body.py): longitudinal radius about the axis, mean of the others across it
    assert axis @ inertia @ axis == pytest.approx(mass * (r_long * length) ** 2, rel=1e-12)
    across = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    r_t = 0.5 * (r_sag + r_trans)
    assert across @ inertia @ across == pytest.approx(mass * (r_t * length) ** 2, rel=1e-12)


def test_every_inertia_is_symmetric_positive_definite(std):
    np.testing.assert_allclose(std.inertia, np.swapaxes(std.inertia, 1, 2), atol=1e-15)
    assert np.linalg.eigvalsh(std.inertia).min(axis=1).min() > 0


def test_subtree_matrix(std):
    expected = np.zeros((21, 21))
    for d in range(21):
        a = d
        while a >= 0:  # d is in the subtree of each of its ancestors, and of itself
            expected[a, d] = 1
            a = std.parents[a]
    np.testing.assert_array_equal(std.subtree, expected)
    assert std.subtree[0].sum() == 21  # the root carries everything
    hand = seg(std, "hand_l")
    assert std.subtree[hand].sum() == 1
    assert std.subtree[seg(std, "upperarm_l")].sum() == 3  # upper arm, forearm, hand


# ----------------------------------------------------------------------------------------------
# Bodies from armatures


def cmu_body(unit=1.0, root=True, object_matrix=None, unit_scale=None, bones=None, preset=None):
    bones = cmu_bones(root=root) if bones is None else bones
    skeleton = make_skeleton(bones, unit=unit, object_matrix=object_matrix)
    return body_from_skeleton(skeleton, map_bones(skeleton), preset or standard_preset(), unit_scale)


def test_armature_body_masses_follow_the_documented_rules():
    body, binding = cmu_body()
    preset = standard_preset()
    length = bone_lengths(cmu_bones())
    assert body.total_mass == pytest.approx(preset.mass, abs=1e-12)
    for part, kg in body.part_mass().items():
        assert kg == pytest.approx(preset.part_mass(part), abs=1e-12), part
    m = dict(zip(body.segment_names, body.mass))
    # Hips: its children all start at its head, so it is a zero-length segment with no mass; the
    # pelvis is carried by the two hip-joint bones (equal lengths).
    assert body.length[seg(body, "Hips")] == pytest.approx(0.0, abs=1e-12)
    assert m["Hips"] == 0.0
    assert m["LHipJoint"] == pytest.approx(3.3) and m["RHipJoint"] == pytest.approx(3.3)
    # thoracic: 2 x 5 % to the clavicles, the rest split by length over Spine and Spine1
    assert m["LeftShoulder"] == pytest.approx(0.72) and m["RightShoulder"] == pytest.approx(0.72)
    own = 14.4 * 0.9
    spine, spine1 = length["Spine"], length["Spine1"]
    assert m["Spine"] == pytest.approx(own * spine / (spine + spine1))
    assert m["Spine1"] == pytest.approx(own * spine1 / (spine + spine1))
    # the neck bones share 20 % of the head by length (equal here)
    assert m["Neck"] == pytest.approx(0.78) and m["Neck1"] == pytest.approx(0.78)
    assert m["Head"] == pytest.approx(6.24)
    assert m["LeftToeBase"] == pytest.approx(0.12) and m["LeftFoot"] == pytest.approx(0.48)
    assert m["LeftHand"] == pytest.approx(0.48) and m["RightArm"] == pytest.approx(1.8)
    assert binding.scheme == "cmu_motionbuilder"


def test_fingers_are_not_segments_and_the_hand_reaches_the_fingertip():
    body, _ = cmu_body()
    for finger in ("LeftFingerBase", "LeftHandIndex1", "LThumb", "RThumb"):
        assert finger not in body.segment_names
    assert "root" not in body.segment_names  # folded into the pelvis' world placement
    assert body.segment_names[0] == "Hips"
    assert body.segment_count == 25  # 32 bones - root - 6 finger bones
    assert body.length[seg(body, "LeftHand")] == pytest.approx(0.16)  # wrist (x 0.71) to fingertip (x 0.87)
    assert body.length[seg(body, "RightHand")] == pytest.approx(0.16)
    assert body.length[seg(body, "Head")] == pytest.approx(0.20)  # a leaf reaches to its own tail
    np.testing.assert_allclose(body.rest_distals()[seg(body, "LeftHand")], (0.87, 0, 1.40), atol=1e-12)


def test_zero_length_bones_carry_no_mass():
    bones = cmu_3dsmax_bones()
    body, binding = cmu_body(bones=bones)
    assert binding.scheme == "cmu_3dsmax"
    m = dict(zip(body.segment_names, body.mass))
    for name in ("Chest2", "LeftWrist", "RightWrist", "Hips"):
        assert body.length[seg(body, name)] == pytest.approx(0.0, abs=1e-12), name
        assert m[name] == 0.0, name
    assert m["Chest"] == pytest.approx(14.4 * 0.9)
    assert m["lhand"] == pytest.approx(0.48) and m["rhand"] == pytest.approx(0.48)
    assert body.total_mass == pytest.approx(60.0, abs=1e-12)
    assert np.isfinite(body.inertia).all() and np.isfinite(body.com).all()


@pytest.mark.parametrize("unit, name", [(1.0, "m"), (0.01, "cm"), (CMU_UNIT, "cmu")])
def test_units_are_detected_and_give_the_same_body(unit, name):
    reference, _ = cmu_body()
    body, binding = cmu_body(unit=unit)
    assert binding.unit_name == name
    assert binding.unit_scale == pytest.approx(unit)
    assert body.segment_names == reference.segment_names
    np.testing.assert_allclose(body.rest_heads(), reference.rest_heads(), atol=1e-9)
    np.testing.assert_allclose(body.length, reference.length, atol=1e-9)
    np.testing.assert_allclose(body.mass, reference.mass, atol=1e-9)
    np.testing.assert_allclose(body.inertia, reference.inertia, atol=1e-9)
    assert standing_height(body) == pytest.approx(1.72)  # head top 1.74 m, toes 0.02 m above ground


def test_rest_heads_are_the_bone_heads_in_metres():
    bones = cmu_bones(root=True)
    skeleton = make_skeleton(bones, unit=0.01)
    body, binding = body_from_skeleton(skeleton, map_bones(skeleton), standard_preset())
    expected = {name: np.asarray(head, float) for name, _, head, _ in bones}
    for b, name in enumerate(body.segment_names):
        np.testing.assert_allclose(body.rest_heads()[b], expected[name], atol=1e-9, err_msg=name)
        assert skeleton.names[binding.bone_index[b]] == name


@pytest.mark.parametrize("unit", [10.0, 1e-5])
def test_a_skeleton_of_absurd_size_is_refused(unit):
    skeleton = make_skeleton(cmu_bones(), unit=unit)  # 0.172 and 172000 units tall: no unit makes it human
    with pytest.raises(ValueError, match="cannot tell the skeleton's units.*units tall.*--units"):
        detect_unit_scale(skeleton, map_bones(skeleton))
    with pytest.raises(ValueError, match="cannot tell the skeleton's units"):
        body_from_skeleton(skeleton, map_bones(skeleton), standard_preset())
    # given explicitly, the same skeleton is fine
    body, binding = body_from_skeleton(skeleton, map_bones(skeleton), standard_preset(), unit_scale=unit)
    assert binding.unit_name == "given"
    assert standing_height(body) == pytest.approx(1.72)


@pytest.mark.parametrize("object_matrix", [scale_matrix(0.01), rotation_x(np.pi / 2) @ scale_matrix(0.01)],
                         ids=["scale", "fbx-rotation-scale"])
def test_object_scale_on_a_cm_skeleton_behaves_as_metres(object_matrix):
    reference, _ = cmu_body()
    # armature data in cm (and Y-up for the FBX case), the object's matrix brings it to metres, Z up
    body, binding = cmu_body(unit=1.0, object_matrix=object_matrix)
    skeleton = make_skeleton(cmu_bones(root=True), object_matrix=object_matrix)
    assert np.ptp(skeleton.head, axis=0).max() > 100  # really in centimetres in armature space
    assert binding.unit_name == "m" and binding.unit_scale == 1.0
    np.testing.assert_allclose(body.rest_heads(), reference.rest_heads(), atol=1e-9)
    np.testing.assert_allclose(body.rest_world_rotations(), reference.rest_world_rotations(), atol=1e-9)
    np.testing.assert_allclose(body.mass, reference.mass, atol=1e-9)
    np.testing.assert_allclose(body.rest_sole_points(), reference.rest_sole_points(), atol=1e-9)


def test_with_preset_keeps_the_geometry_and_takes_the_new_masses():
    body, _ = cmu_body()
    heavy = preset_from_json({"name": "heavy", "mass_kg": 90.0,
                              "parts": {"thigh_l": {"C_m": 2.0}, "calf_r": {"C_b": 0.5}}})
    other = body.with_preset(heavy)
    for attr in ("segment_names", "segment_class", "host_part"):
        assert getattr(other, attr) == getattr(body, attr)
    for getter in ("rest_heads", "rest_distals", "rest_world_rotations", "rest_sole_points"):
        np.testing.assert_allclose(getattr(other, getter)(), getattr(body, getter)(), atol=1e-12)
    np.testing.assert_allclose(other.joint_offset, body.joint_offset, atol=1e-12)
    np.testing.assert_allclose(other.length, body.length, atol=1e-12)
    np.testing.assert_allclose(other.mass, body.mass * 1.5, atol=1e-12)
    np.testing.assert_allclose(other.inertia, body.inertia * 1.5, atol=1e-12)
    assert other.total_mass == pytest.approx(90.0)
    for b, host in enumerate(other.host_part):
        assert other.C_m[b] == (2.0 if host == "thigh_l" else 1.0)
        assert other.C_b[b] == (0.5 if host == "calf_r" else 1.0)
    assert other.preset is heavy


def test_standard_body_with_strong_muscles():
    strong = standard_preset().with_strengths(C_m={p: 2.0 for p in PART_NAMES})
    body = standard_body(strong)
    np.testing.assert_array_equal(body.C_m, 2.0)
    np.testing.assert_array_equal(body.C_b, 1.0)
    assert body.total_mass == pytest.approx(60.0)
