"""The one run entry without Blender: a clip as arrays in, the stages' results and a typed report out."""
import json

import numpy as np
import pytest

from assimilate.engine.report import Report
from assimilate.engine.run import Clip, Rig, RunRequest, StateChoice, run_clip
from assimilate.engine.skeleton import SkeletonAnimation
from skeletons import cmu_bones, make_skeleton


def _swaying_clip(frames: int = 90) -> Clip:
    """A CMU-named figure standing in its rest pose while its hips sway 2 cm sideways."""
    skeleton = make_skeleton(cmu_bones())
    location = np.zeros((frames, len(skeleton.names), 3))
    rotation = np.zeros((frames, len(skeleton.names), 4))
    rotation[..., 0] = 1.0
    location[:, 0, 0] = 0.02 * np.sin(2 * np.pi * np.arange(frames) / 30.0)
    return Clip("sway", skeleton, SkeletonAnimation(30.0, 1.0, 1.0, location, rotation))


@pytest.fixture(scope="module")
def identified():
    return run_clip(RunRequest(_swaying_clip(), goal_offset=(0.0, 0.0, 0.0), stop_after="identify"))


def test_a_run_from_arrays_reports_its_source_its_bone_map_and_s_star(identified):
    report = identified.report
    assert report.source.action == "sway" and report.source.units == "m" and report.source.states == 90
    assert report.mapping["classes"]["thigh_l"]["bones"] == ["LeftUpLeg"]
    assert 0 <= report.identify.s_star_state < report.identify.s_star_star_state < 90
    assert report.lengths.M_S == 90 and report.lengths.M_T is None  # stopped after identify
    assert report.retarget is None and identified.retarget is None
    assert identified.start.state_count == identified.goal.state_count == 1


def test_the_report_reads_back_from_its_json_as_it_was(identified):
    document = json.loads(json.dumps(identified.report.to_json()))
    assert Report.from_json(document) == identified.report
    assert "quality" in document and "search" not in document  # empty figures kept, missing ones left out


def test_a_rig_of_the_capture_s_own_skeleton_carries_it_over_unchanged_in_length():
    clip = _swaying_clip()
    result = run_clip(RunRequest(clip, goal_offset=(0.0, 0.0, 0.0), stop_after="identify",
                                 target=Rig("copy", clip.skeleton)))
    assert result.report.retarget.target == "copy"
    assert result.report.retarget.leg_length_ratio == pytest.approx(1.0)
    assert result.analysis.body.segment_count == result.capture.body.segment_count


def test_a_start_from_the_rest_pose_stands_on_the_floor_where_the_source_starts():
    result = run_clip(RunRequest(_swaying_clip(), StateChoice(rest=True), goal_offset=(0.0, 0.0, 0.0),
                                 stop_after="identify"))
    assert np.allclose(result.start.rotation[..., 0], 1.0)  # every segment at rest
    first = result.capture.motion.root_position[0]
    assert np.allclose(result.start.root_position[0, :2], first[:2])


def test_an_unknown_stage_is_refused_before_anything_runs():
    with pytest.raises(ValueError, match="unknown stage 'dance'"):
        run_clip(RunRequest(_swaying_clip(), stop_after="dance"))


def test_the_capture_s_own_figures_are_those_of_its_reused_states(identified):
    # the figure stands in its rest pose and the hips carry it sideways, feet and all: every planted
    # sole point slides as the root does, so the capture's own foot skate is the root's mean step
    report, motion = identified.report, identified.analysis.motion
    reused = slice(report.identify.s_star_state, report.identify.s_star_star_state + 1)
    assert identified.analysis.dynamics.planted[reused].all()
    step = np.linalg.norm(np.diff(motion.root_position[reused, :2], axis=0), axis=-1)
    assert step.mean() > 1e-3  # m a state: a slide the figure could miss
    assert report.capture.foot_skate_cm_per_frame == pytest.approx(100 * step.mean(), rel=1e-6)
    assert report.capture.residual_force_peak_N >= report.capture.residual_force_rms_N >= 0
