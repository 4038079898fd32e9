"""Units from the figure's standing height: every unit, a root or a prop far from the body, a rest
pose that does not stand, heights two units could explain."""
import numpy as np
import pytest
from rigs import LAYOUTS, Y_UP, build, rotate
from skeletons import make_skeleton

from assimilate.engine.body import ADULT_HEIGHT_M, UNITS, body_chain_height, detect_unit_scale, unit_from_height
from assimilate.engine.mapping import map_bones
from assimilate.engine.rotations import matrix_to_quat
from assimilate.engine.skeleton import SkeletonAnimation

RIG = build(LAYOUTS["unity_humanoid"])  # under a static root at the origin
MEASURED = 1.71  # m: the crown (1.73) above the balls and toe tips (0.02), the feet's lowest points


@pytest.mark.parametrize("unit", list(UNITS))
def test_each_unit_is_detected_from_the_standing_height(unit):
    skeleton = make_skeleton(RIG.bones, unit=UNITS[unit])
    bone_map = map_bones(skeleton)
    assert body_chain_height(skeleton, bone_map) * UNITS[unit] == pytest.approx(MEASURED)
    assert detect_unit_scale(skeleton, bone_map) == (UNITS[unit], unit)


def test_a_root_far_from_the_body_does_not_make_it_taller():
    # the static root stays at the origin while the hips' offset puts the body 4.5 m away (in cm)
    bones = [(n, p, tuple(np.add(h, (4.0, 2.0, 0.0))), tuple(np.add(t, (4.0, 2.0, 0.0)))) if n != "Root" else
             (n, p, h, t) for n, p, h, t in RIG.bones]
    skeleton = make_skeleton(bones, unit=0.01)
    points = np.vstack([skeleton.head, skeleton.tail])
    assert np.ptp(points, axis=0).max() > 400  # what an extent of every bone would call its height
    assert detect_unit_scale(skeleton, map_bones(skeleton)) == (0.01, "cm")


def test_a_prop_does_not_make_it_taller():
    # a 2.5 m pole held up in the left hand, in inches
    bones = RIG.bones + [("pole", "Hand_L", (0.72, 0.0, 1.42), (0.72, 0.0, 3.9))]
    skeleton = make_skeleton(bones, unit=0.0254)
    assert detect_unit_scale(skeleton, map_bones(skeleton)) == (0.0254, "in")


def _standing_up(skeleton, frames=5):
    """An animation whose first frame keeps the rest pose and the others turn the root bone by
    +90 degrees about X in the world (a rest lying along Y stands up)."""
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rest = skeleton.rest_matrix[0, :3, :3]
    basis = rest.T @ turn @ rest  # world = rest @ basis = turn @ rest
    rotation = np.tile([1.0, 0.0, 0.0, 0.0], (frames, len(skeleton.names), 1))
    rotation[1:, 0] = matrix_to_quat(basis)
    return SkeletonAnimation(30.0, 1.0, 1.0, np.zeros((frames, len(skeleton.names), 3)), rotation)


def test_a_rest_pose_lying_along_y_is_measured_in_the_most_upright_frame():
    bones = rotate(build(LAYOUTS["daz_genesis"]).bones, Y_UP)  # no root: the hip bone is the first
    skeleton = make_skeleton(bones, unit=0.01)
    bone_map = map_bones(skeleton)
    with pytest.raises(ValueError, match="its rest pose does not stand upright; give --units"):
        detect_unit_scale(skeleton, bone_map)
    animation = _standing_up(skeleton)
    assert body_chain_height(skeleton, bone_map, animation) * 0.01 == pytest.approx(MEASURED)
    assert detect_unit_scale(skeleton, bone_map, animation) == (0.01, "cm")


def test_a_height_two_units_explain_is_refused_with_both():
    child = [(n, p, tuple(0.52 * np.asarray(h)), tuple(0.52 * np.asarray(t))) for n, p, h, t in RIG.bones]
    skeleton = make_skeleton(child, unit=0.01)  # 0.89 m tall in cm, or 2.26 m in inches
    with pytest.raises(ValueError) as error:
        detect_unit_scale(skeleton, map_bones(skeleton))
    message = str(error.value)
    assert "it stands 88.9 units tall, 0.89 m in cm or 2.26 m in in; give --units cm or --units in" in message
    assert "\n" not in message


@pytest.mark.parametrize("height, unit", [(71.6, "in"), (30.0, "cmu"), (24.2, "cmu"), (1.37, "m"), (152.7, "cm"),
                                          (1710.0, "mm"), (5.6, "ft"), (17.1, "dm"), (110.0, "cm")])
def test_the_unit_that_makes_an_adult_wins_else_the_only_human_one(height, unit):
    # 71.6 units: 1.82 m in inches (an adult) or a 72 cm child in cm; 24.2: the CMU 12_01 skeleton;
    # 110 units: a 1.1 m child in cm (2.8 m in inches is no human)
    assert unit_from_height(height) == (UNITS[unit], unit)


def test_no_two_units_make_one_height_an_adult():
    for height in np.geomspace(1e-3, 1e5, 4000):
        adults = [u for u, s in UNITS.items() if ADULT_HEIGHT_M[0] <= height * s <= ADULT_HEIGHT_M[1]]
        assert len(adults) <= 1, (height, adults)


@pytest.mark.parametrize("height", [0.17, 4570.0 * 100])
def test_a_height_no_unit_makes_human_is_refused(height):
    with pytest.raises(ValueError, match="no human height \\(0.5-2.6 m\\) in m, cm, mm, in, ft, dm, cmu; give --units"):
        unit_from_height(height)
