"""A run in steps (what the panel's Generate advances between events, and cancels between) and the
fifth stage, modify: one character adapted again from the run's M_T, without Blender."""
import numpy as np
import pytest

from assimilate.engine.parts import load_preset
from assimilate.engine.placement import goal_from_offset, offset_toward
from assimilate.engine.run import RunRequest, readapt, run_clip, run_steps
from assimilate.engine.stages import experiment
from test_run import _swaying_clip

CHARACTERS = {"standard": load_preset("standard"), "strong-muscles": load_preset("strong-muscles")}


def steps_and_result(request):
    steps, labels = run_steps(request), []
    while True:
        try:
            step = next(steps)
        except StopIteration as done:
            return labels, done.value
        labels.append((step.label, step.fraction))


@pytest.fixture(scope="module")
def stepped():
    return steps_and_result(RunRequest(_swaying_clip(), goal_offset=(0.0, 0.0, 0.0), characters=CHARACTERS))


def test_a_run_announces_each_stage_and_character_in_order_and_returns_what_run_clip_returns(stepped):
    labels, result = stepped
    assert [label for label, _ in labels] == ["analyse", "identify", "complement", "compose", "adapt standard",
                                              "adapt strong-muscles"]
    fractions = [fraction for _, fraction in labels]
    assert fractions == sorted(fractions) and 0 <= fractions[0] and fractions[-1] < 1
    through = run_clip(RunRequest(_swaying_clip(), goal_offset=(0.0, 0.0, 0.0), characters=CHARACTERS))
    for name in CHARACTERS:
        np.testing.assert_array_equal(through.generation.adapted[name].rotation,
                                      result.generation.adapted[name].rotation)
    assert through.report.quality == result.report.quality


def test_a_run_stopped_after_a_stage_announces_no_later_one():
    labels, result = steps_and_result(RunRequest(_swaying_clip(), goal_offset=(0.0, 0.0, 0.0), stop_after="complement"))
    assert [label for label, _ in labels] == ["analyse", "identify", "complement"]
    assert result.generation.composition is None
    with pytest.raises(ValueError, match="generate first"):
        readapt(result, "standard", load_preset("standard"))


def test_modify_adapts_one_character_again_from_m_t_and_runs_no_other_stage(stepped, monkeypatch):
    _, result = stepped

    def never(*args, **kwargs):
        raise AssertionError("modify ran an earlier stage")

    for stage in ("identify", "complement", "compose", "level_and_place"):
        monkeypatch.setattr(experiment, stage, never)
    again = readapt(result, "strong-muscles", load_preset("strong-muscles"))
    np.testing.assert_array_equal(again.generation.adapted["strong-muscles"].rotation,
                                  result.generation.adapted["strong-muscles"].rotation)  # same character: same motion
    assert again.generation.composition is result.generation.composition
    assert again.generation.adapted["standard"] is result.generation.adapted["standard"]
    weak = load_preset("weak-segments")
    changed = readapt(result, "strong-muscles", weak)
    assert changed.report.characters["strong-muscles"] == weak.to_json()
    assert changed.bodies["strong-muscles"].preset == weak and result.bodies["strong-muscles"].preset != weak
    assert changed.report.seconds.adapt["strong-muscles"] > 0
    assert changed.report.quality["standard"] == result.report.quality["standard"]


@pytest.mark.parametrize("point", [(0.0, 2.0, 0.0), (-1.5, 0.5, 0.3), (3.0, -2.0, -0.1)])
def test_a_goal_point_gives_the_offset_that_puts_g_above_it(stepped, point):
    _, result = stepped
    body, start = result.analysis.body, result.start
    world = start.root_position[0] + np.asarray(point)
    offset = offset_toward(body, start, world)
    assert offset[2] == 0.0 and np.hypot(*offset[:2]) == pytest.approx(np.hypot(*point[:2]))
    goal = goal_from_offset(body, start, offset)
    np.testing.assert_allclose(goal.root_position[0, :2], world[:2], atol=1e-9)


def test_a_run_toward_a_goal_point_puts_g_there():
    clip = _swaying_clip()
    first = run_clip(RunRequest(clip, goal_offset=(0.0, 0.0, 0.0), stop_after="identify"))
    point = first.start.root_position[0] + [0.05, -0.03, 0.0]  # armature units = m for this clip
    result = run_clip(RunRequest(clip, goal_offset=(0.0, 3.0, 0.0), goal_point=tuple(point), stop_after="identify"))
    np.testing.assert_allclose(result.goal.root_position[0, :2], point[:2], atol=1e-9)
