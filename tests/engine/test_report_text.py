"""The report as the panel shows it: plain words, whole frame numbers, each figure beside the
capture's own with a mark where it is worse, what adapt chose, the notes."""
from assimilate.engine.parts import PART_NAMES
from assimilate.engine.report import (Adaptation, CaptureQuality, GoalDistance, Identified, Lengths, Placement,
                                      Quality, Report, SoleHeight)
from assimilate.engine.report_text import panel_lines


def _quality(skate: float, penetration: float, jump: float, residual: float) -> Quality:
    return Quality(goal_root_error_cm=0.42, goal_joint_error_deg=0.31, junction_jump_ratio=jump,
                   junction_jump_ratios={"12": jump}, foot_skate_cm_per_frame=skate, penetration_cm=penetration,
                   planted_sole_height_cm=SoleHeight(0.1, -0.2, 0.4), residual_force_peak_N=2 * residual,
                   residual_force_rms_N=residual)


def _report(**changes) -> Report:
    amplitude = dict.fromkeys(PART_NAMES, 1.0)
    values = dict(
        placement=Placement(2.0, GoalDistance(0.5, 0.1)),
        identify=Identified(s_star=5.00016, s_star_star=116.9996, s_star_state=1, s_star_star_state=29,
                            h_start=0.1, h_goal=0.2),
        lengths=Lengths(M_S=40, M_R=29, M_C0=3, M_C1=2, M_T=36),
        quality={"standard": _quality(0.25, 0.4, 0.8, 30.0), "strong-muscles": _quality(0.18, 1.6, 1.3, 29.6)},
        adaptation={"strong-muscles": Adaptation(0.2064, 0.1694, amplitude, 1.06, 0.866)},
        capture=CaptureQuality(foot_skate_cm_per_frame=0.2, penetration_cm=1.0, residual_force_peak_N=70.0,
                               residual_force_rms_N=30.0),
        markers={"I": 1, "S*": 17, "S**": 129, "G": 149},
        notes=("G has no foot on the floor",))
    values.update(changes)
    return Report(**values)


def _texts(report):
    return [line.text for line in panel_lines(report)]


def test_frames_are_whole_numbers_of_the_capture_and_of_the_markers():
    lines = panel_lines(_report())
    assert lines[0].text == "Reused frames 5-117 of the capture (29 of its 40 states)"
    assert lines[0].symbols == "S*, S**, M_R"
    assert lines[1].text == "In the result: they play at frames 17-129, the goal at frame 149"
    assert not any(". " in line.text.split("(")[0] and "5.0" in line.text for line in lines)
    # identify alone places no markers: no line about them
    assert not any(t.startswith("In the result") for t in _texts(_report(markers=None)))


def test_each_figure_stands_beside_the_capture_s_own_and_is_marked_where_it_is_worse():
    lines = panel_lines(_report())
    by_text = {line.text.strip(): line for line in lines}
    standard = [line.text.strip() for line in lines]
    assert "standard: reaches the goal within 0.4 cm and 0.3 degrees" in standard
    assert by_text["foot skate 0.25 cm a state (capture 0.20)"].worse
    assert not by_text["foot skate 0.18 cm a state (capture 0.20)"].worse
    assert not by_text["feet below the floor 0.4 cm (capture 1.0)"].worse
    assert by_text["feet below the floor 1.6 cm (capture 1.0)"].worse
    assert by_text["largest jump where pieces join 1.30 x the capture's own"].worse
    assert not by_text["largest jump where pieces join 0.80 x the capture's own"].worse
    # 29.6 N shows as 30, as the capture's 30: not marked worse for a difference no one can read
    assert [line.worse for line in lines if line.text.strip().startswith("unexplained force")] == [False, False]
    assert all(line.icon == "ERROR" for line in lines if line.worse)


def test_what_adapt_chose_and_the_notes_are_in_the_box():
    texts = _texts(_report())
    assert "What adapt chose for strong-muscles: objective 0.206 -> 0.169" in texts
    assert "    root bob 1.06, surge 0.87" in texts
    assert texts[-1] == "G has no foot on the floor"
    assert not any(t.startswith("What adapt chose for standard") for t in texts)  # the standard is not adapted


def test_a_report_without_the_capture_s_figures_shows_the_results_alone():
    texts = _texts(_report(capture=None))
    assert "    foot skate 0.25 cm a state" in texts
