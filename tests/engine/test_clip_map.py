"""A clip's analysis says how its bones were mapped and in which units: the body, the summary and
the arrays the ``dynamics`` command writes."""
import numpy as np
import pytest
from rigs import LAYOUTS, Y_UP, build, nameless, rotate
from skeletons import make_skeleton
from test_units import _standing_up

from assimilate.engine.clip import analyse_clip
from assimilate.engine.parts import standard_preset
from assimilate.engine.skeleton import SkeletonAnimation


def held(skeleton, frames=40):
    """The rest pose held still for ``frames`` frames at 30 Hz."""
    k = len(skeleton.names)
    return SkeletonAnimation(30.0, 1.0, 1.0, np.zeros((frames, k, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (frames, k, 1)))


def test_a_clip_lists_its_map_and_how_each_class_was_found():
    rig = nameless()
    skeleton = make_skeleton(rig.bones, unit=0.0254)
    override = {"hand_l": rig.expected["hand_l"]}
    analysis = analyse_clip(skeleton, held(skeleton), standard_preset(), bone_override=override)
    assert analysis.binding.unit_name == "in" and analysis.binding.unit_scale == pytest.approx(0.0254)
    summary = analysis.summary()
    assert summary["mapping"] == "structure; override for hand_l" and summary["units"] == "in"
    arrays = analysis.arrays()
    rows = set(zip(arrays["map_bone"], arrays["map_class"], arrays["map_found_by"]))
    expected = {(b, c, "override" if c == "hand_l" else "structure")
                for c, bones in rig.expected.items() for b in bones}
    assert rows == expected and len(arrays["map_bone"]) == len(rows)


def test_a_clip_lying_at_rest_takes_its_units_from_its_most_upright_frame():
    skeleton = make_skeleton(rotate(build(LAYOUTS["daz_genesis"]).bones, Y_UP), unit=0.01)
    analysis = analyse_clip(skeleton, _standing_up(skeleton, frames=40), standard_preset())
    assert (analysis.binding.unit_name, analysis.binding.scheme) == ("cm", "daz_genesis")
