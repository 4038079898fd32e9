"""Real clips through Blender's BVH importer and the engine: mapping, balance laws, ground reaction."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO, require_clip  # noqa: E402

from assimilate.blender.bvh import new_empty_scene  # noqa: E402
from assimilate.blender.clips import analyse_bvh  # noqa: E402
from assimilate.engine.body import GRAVITY  # noqa: E402
from assimilate.engine.parts import PART_NAMES, standard_preset  # noqa: E402

CMU = sorted(p.name for p in (REPO / "data" / "mocap" / "cmu").glob("*.bvh"))
ACCAD = ["Female1_A01_Stand.bvh", "Male1_B3_Walk.bvh", "Female1_B09_WalkTurnLeft90.bvh",
         "Male1_B25_CrouchToWalk.bvh", "Male1_C20_Run2Jump2Walk.bvh"]
CLIPS = [("cmu", n) for n in CMU] + [("accad", n) for n in ACCAD]
WALKS = [("cmu", "12_01_walk.bvh"), ("cmu", "08_01_walk_daz.bvh"), ("cmu", "131_01_start_walk_stop_metres.bvh"),
         ("accad", "Male1_B3_Walk.bvh"), ("accad", "Female1_B09_WalkTurnLeft90.bvh")]
_cache = {}


def analysis(sub, name):
    if (sub, name) not in _cache:
        path = require_clip(sub, name)
        new_empty_scene()
        _cache[(sub, name)] = analyse_bvh(path, standard_preset())[1]
    return _cache[(sub, name)]


def test_the_bundled_cmu_clips_are_all_there():
    assert {"12_01_walk.bvh", "08_01_walk_daz.bvh", "131_01_start_walk_stop_metres.bvh",
            "01_01_jumps_trimmed.bvh"} <= set(CMU)


@pytest.mark.parametrize("sub,name", CLIPS)
def test_every_clip_imports_maps_and_gives_finite_results(sub, name):
    a = analysis(sub, name)
    assert set(a.body.host_part) >= set(PART_NAMES)
    assert a.body.total_mass == pytest.approx(60.0)
    for part, mass in a.body.part_mass().items():
        assert mass == pytest.approx(standard_preset().part_mass(part)), part
    for key, value in a.arrays().items():
        if value.dtype.kind == "f":
            assert np.isfinite(value).all(), key
    # Figures of a real person (CMU's unit scale gives rather short ones): 1.3-2.1 m tall.
    assert 1.3 < a.figure_height() < 2.1
    assert a.motion.rate == pytest.approx(30.0)


@pytest.mark.parametrize("sub,name", CLIPS)
def test_momentum_balance_on_every_clip(sub, name):
    """External forces (ground, residual, gravity) = rate of change of the body's momentum."""
    a = analysis(sub, name)
    body, dyn = a.body, a.dynamics
    kin = dyn.kinematics
    com = (body.mass[:, None] * kin.com_position).sum(axis=-2) / body.total_mass
    dP = body.total_mass * (com[2:] - 2 * com[1:-1] + com[:-2]) / a.motion.dt ** 2
    external = dyn.contact_force.sum(axis=-2) + dyn.residual_force + body.total_mass * GRAVITY
    np.testing.assert_allclose(external[1:-1], dP, atol=1e-6 * body.total_mass * 9.81)


@pytest.mark.parametrize("sub,name", WALKS)
def test_walking_mean_vertical_ground_reaction_is_body_weight(sub, name):
    a = analysis(sub, name)
    vertical = a.dynamics.contact_force[..., 2].sum(axis=-1)
    assert vertical.mean() / (a.body.total_mass * 9.81) == pytest.approx(1.0, abs=0.05)
    # Walking: the feet take turns; no state has both feet in the air for long.
    feet = a.dynamics.planted.any(axis=-1)
    assert feet.any(axis=-1).mean() > 0.9
    assert (feet[:, 0] != feet[:, 1]).mean() > 0.2  # single support is common


def test_jumps_have_flight_phases_with_no_ground_force():
    a = analysis("cmu", "01_01_jumps_trimmed.bvh")
    airborne = ~a.dynamics.planted.any(axis=(-1, -2))
    assert airborne.mean() > 0.05
    assert np.abs(a.dynamics.contact_force[airborne]).max() == 0.0


def test_standing_clip_needs_almost_no_residual():
    a = analysis("accad", "Female1_A01_Stand.bvh")
    weight = a.body.total_mass * 9.81
    assert np.linalg.norm(a.dynamics.residual_force, axis=-1).max() < 0.05 * weight
    assert a.dynamics.planted.any(axis=-1).all()  # both feet down throughout


def test_h_over_g_on_the_real_clips_is_measured_and_printed(capsys):
    rows = []
    for sub, name in CLIPS:
        try:
            s = analysis(sub, name).summary()
        except pytest.skip.Exception:
            continue
        rows.append((name, s["h_over_g"], s["h_over_g_median"], s["share_h_above_g"]))
        assert 0.0 < s["h_over_g"] < 1.0  # h leaves out contact and propagation: it must be cheaper
    with capsys.disabled():
        print("\n  h/g on real clips (the paper found about 0.5):")
        for name, ratio, median, share in rows:
            print(f"    {name:40s} h/g {ratio:.3f}  median {median:.3f}  h > g in {100 * share:.1f}% of transitions")
    assert len(rows) >= len(CMU)
