"""Generate in steps (progress and cancel), the results in the file (a re-run replacing the earlier
one, Keep Earlier Results, the NLA, characters side by side), live adjustment and a goal Empty, in
real Blender (headless bpy).

One Generate of the bundled walk for two characters serves the module (:func:`generated`); the
tests after it reuse its Actions and its stored M_T, so only the goal Empty runs Generate again.
"""
from __future__ import annotations

import json
import time
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO, extension_in_empty_file, require_clip  # noqa: E402

from assimilate.blender import live, operators, panel, pipeline, results  # noqa: E402
from assimilate.blender.armature_data import action_fcurves, is_slotted, object_slot  # noqa: E402
from assimilate.engine.placement import facing_frame, heading  # noqa: E402
from assimilate.engine.stages import experiment  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
CHARACTERS = ("strong-muscles", "weak-segments")  # the panel's, then Also Adapt To


def keys(action, obj):
    """``{(data path, index): (n, 2) keys}`` of ``action``'s F-Curves on ``obj``."""
    out = {}
    for fc in action_fcurves(action, object_slot(obj, action)):
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[(fc.data_path, fc.array_index)] = co.reshape(-1, 2)
    return out


def same(a, b) -> bool:
    """Two :func:`keys` results bit for bit."""
    return a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)


def file_state():
    """What a cancelled run must leave as it was: the Actions (by pointer and name), the objects,
    the markers, the scene's end frame and each armature's assigned Action."""
    scene = bpy.context.scene
    return ({(a.as_pointer(), a.name, a.users) for a in bpy.data.actions}, {o.name for o in bpy.data.objects},
            sorted((m.name, m.frame) for m in scene.timeline_markers), scene.frame_end,
            {o.name: o.animation_data.action.name if o.animation_data and o.animation_data.action else None
             for o in bpy.data.objects})


def settle():
    """Call the live timer as Blender does (again after the interval it returns) until it stops."""
    wait = live.update_pending()
    while wait is not None:
        time.sleep(wait)
        wait = live.update_pending()


def result_names(stem):
    return sorted(a.name for a in bpy.data.actions if a.name.startswith(f"{stem} |"))


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """The walk imported and generated once for two characters; yields the armature's name."""
    require_clip("cmu", WALK.name)
    with extension_in_empty_file(tmp_path_factory):
        assert bpy.ops.assimilate.import_bvh(filepath=str(WALK)) == {"FINISHED"}
        obj = bpy.context.active_object
        assert bpy.ops.assimilate.preset_load(name=CHARACTERS[0]) == {"FINISHED"}
        obj.assimilate.also_adapt = CHARACTERS[1]
        assert bpy.ops.assimilate.generate() == {"FINISHED"}
        yield obj.name


def active(name):
    obj = bpy.data.objects[name]
    bpy.context.view_layer.objects.active = obj
    return obj


def test_generate_runs_in_named_steps_and_stopping_between_any_two_changes_nothing(generated):
    obj = active(generated)
    request = operators.request_for(obj, "adapt")
    before = file_state()
    steps, labels = pipeline.stage_steps(obj, obj.assimilate.source_action, request), []
    for step in steps:
        assert file_state() == before, f"the file changed before the step '{step.label}'"
        labels.append(step.label)
        if step.stage == "write":
            break
    steps.close()  # what Esc does: the generator stops where it is
    assert labels == ["analyse", "identify", "complement", "compose", *(f"adapt {c}" for c in CHARACTERS), "write"]
    assert file_state() == before
    modal = operators.ASSIMILATE_OT_generate
    assert callable(getattr(modal, "modal", None)) and callable(getattr(modal, "invoke", None))


class _Pressed(operators._StageOperator):
    """The Identify button's own code as the interface runs it: its ``modal`` fed one event at a
    time (Blender's event loop does not run in background mode, so the test sends the events; the
    set-up is ``invoke``'s with a window, without the modal handler only a registered operator gets)."""

    bl_label, stage, write = "Identify", "identify", ("identify",)

    def __init__(self, context):
        self.reports = []
        self._work = self._begin(context)
        self._timer = context.window_manager.event_timer_add(0.01, window=context.window)

    def report(self, kind, text):
        self.reports.append((next(iter(kind)), text))

    def events(self, context, *types):
        return [next(iter(self.modal(context, SimpleNamespace(type=t, value="PRESS")))) for t in types]


def test_the_pressed_button_runs_a_step_per_event_shows_it_and_esc_changes_nothing(generated):
    obj = active(generated)
    context = bpy.context
    before = file_state()
    pressed = _Pressed(context)
    statuses = []
    original = pressed._status
    pressed._status = lambda ctx, text: (statuses.append(text), original(ctx, text))
    assert pressed.events(context, "TIMER", "MOUSEMOVE", "TIMER") == ["RUNNING_MODAL"] * 3
    assert statuses[-1].startswith("Assimilate: Identify: identify") and "Esc to cancel" in statuses[-1]
    assert pressed.events(context, "ESC") == ["CANCELLED"]
    assert statuses[-1] is None and file_state() == before
    assert pressed.reports == [("INFO", "Identify cancelled: nothing was changed")]
    pressed = _Pressed(context)
    results_before = {a.as_pointer() for a in bpy.data.actions}
    outcome = pressed.events(context, *["TIMER"] * 4)
    assert outcome == ["RUNNING_MODAL"] * 3 + ["FINISHED"]  # analyse, identify, write; then it ends
    stem = obj.assimilate.source_action.name
    written = bpy.data.actions[f"{stem} | identify | M_R"]
    assert written.as_pointer() not in results_before and obj.animation_data.action == written
    assert json.loads(obj.assimilate.last_report)["stage"] == "identify"


def test_a_run_replaces_the_earlier_runs_results_and_goes_to_a_goal_empty(generated):
    """The second Generate (Live on, the Goal Empty moved 2 m ahead of I) leaves no .001: each result
    took the place of the earlier one, which nothing else used; an Action of the user's is kept."""
    obj = active(generated)
    s = obj.assimilate
    stem = s.source_action.name
    names = result_names(stem)
    earlier = {a.as_pointer() for a in bpy.data.actions if a.name.startswith(f"{stem} |")}
    mine = bpy.data.actions.new(f"{stem} | my own take")  # the user's, not ours: never removed
    mine.use_fake_user = True
    state = live.stored(obj)
    start = state.result.start
    forward = facing_frame(float(heading(state.result.analysis.body, start)[0]))[1]
    scale = state.result.analysis.binding.unit_scale  # m per Blender unit
    empty = bpy.data.objects.new("Goal", None)
    bpy.context.scene.collection.objects.link(empty)
    bpy.context.view_layer.update()
    s.goal_object, s.live = empty, True
    try:  # with Live on, moving the Empty and letting it go presses Generate
        empty.location = (start.root_position[0] + 2.0 * forward) / scale
        moved = time.monotonic()
        bpy.context.view_layer.update()  # the depsgraph handler sees the move
        assert bpy.app.timers.is_registered(live.generate_pending)
        assert live.generate_pending() is not None  # not yet: the Empty may still be moving
        time.sleep(max(0.0, live.GOAL_DEBOUNCE - (time.monotonic() - moved)) + 0.01)
        assert live.generate_pending() is None and live.stored(obj).problem is None
        bpy.app.timers.unregister(live.generate_pending)
    finally:
        s.goal_object, s.live = None, False
    assert result_names(stem) == sorted(names + [mine.name]) and not any(".0" in n for n in result_names(stem))
    assert not earlier & {a.as_pointer() for a in bpy.data.actions}, "an earlier result was kept"
    assert bpy.data.actions.get(mine.name) == mine
    goal = live.stored(obj).result.goal.root_position[0]
    np.testing.assert_allclose(goal[:2], np.array(empty.location[:2]) * scale, atol=1e-6)
    after = json.loads(s.last_report)["report"]
    assert after["quality"][CHARACTERS[0]]["goal_root_error_cm"] < 1.0
    bpy.data.actions.remove(mine)
    bpy.data.objects.remove(empty)


def test_keep_earlier_results_keeps_both_and_a_used_result_is_never_removed(generated):
    obj = active(generated)
    s = obj.assimilate
    stem = s.source_action.name
    request = operators.request_for(obj, "identify")
    old = bpy.data.actions[f"{stem} | identify | M_R"]
    pipeline.run_stages(obj, s.source_action, replace(request, keep_earlier=True), stop_after="identify",
                        write=("identify",))
    kept = [a for a in bpy.data.actions if a.name.startswith(f"{stem} | identify | M_R")]
    assert len(kept) == 2 and old in kept and f"{stem} | identify | M_R.001" in {a.name for a in kept}
    old.use_fake_user, holder = True, bpy.data.objects.new("holder", None)  # something else uses it
    holder.animation_data_create().action = old
    run = pipeline.run_stages(obj, s.source_action, request, stop_after="identify", write=("identify",))
    survivors = {a.as_pointer() for a in bpy.data.actions}
    assert old.as_pointer() in survivors and run.actions["identify"].as_pointer() in survivors
    assert len([a for a in bpy.data.actions if a.get(results.RESULT_TAG) == f"{stem} | identify | M_R"]) == 2
    bpy.data.objects.remove(holder)
    run = pipeline.run_stages(obj, s.source_action, request, stop_after="identify", write=("identify",))
    assert [a.name for a in bpy.data.actions if a.get(results.RESULT_TAG) == f"{stem} | identify | M_R"] == \
        [f"{stem} | identify | M_R"]
    assert bpy.ops.assimilate.generate.poll()


def test_a_characters_result_goes_onto_its_own_nla_track(generated):
    obj = active(generated)
    stem = obj.assimilate.source_action.name
    action = bpy.data.actions[f"{stem} | adapt | {CHARACTERS[1]}"]
    users = action.users
    assert bpy.ops.assimilate.push_to_nla(character=CHARACTERS[1]) == {"FINISHED"}
    assert bpy.ops.assimilate.push_to_nla(character=CHARACTERS[1]) == {"FINISHED"}  # again: the track is replaced
    tracks = [t for t in obj.animation_data.nla_tracks if t.name == f"Assimilate: {CHARACTERS[1]}"]
    assert len(tracks) == 1 and len(tracks[0].strips) == 1
    strip = tracks[0].strips[0]
    assert strip.action == action and strip.frame_start == action.frame_range[0] and action.users == users + 1
    if is_slotted(action):
        assert strip.action_slot == action.slots[0]
    with pytest.raises(RuntimeError, match="no result of 'nobody'"):
        bpy.ops.assimilate.push_to_nla(character="nobody")
    obj.animation_data.nla_tracks.remove(tracks[0])
    assert action.users == users


def test_compare_places_a_linked_duplicate_per_character_and_removal_leaves_the_scene_as_it_was(generated):
    obj = active(generated)
    stem = obj.assimilate.source_action.name
    before = file_state()
    data_users = obj.data.users
    assert not bpy.ops.assimilate.remove_comparison.poll()
    assert bpy.ops.assimilate.compare_characters() == {"FINISHED"}
    duplicates = results.comparison_of(obj)
    assert sorted(d.name for d in duplicates) == sorted(f"{obj.name} | {c}" for c in CHARACTERS)
    assert obj.data.users == data_users + len(CHARACTERS)
    for duplicate in duplicates:
        character = duplicate.name.split(" | ")[-1]
        assert duplicate.data == obj.data and duplicate.show_name
        assert duplicate.animation_data.action == bpy.data.actions[f"{stem} | adapt | {character}"]
        assert len(duplicate.animation_data.nla_tracks) == 0
    height = results.rest_height(obj)
    gaps = sorted(np.linalg.norm(np.array(d.matrix_world.translation) - np.array(obj.matrix_world.translation))
                  for d in duplicates)
    assert 0.4 * height < gaps[0] and gaps[1] - gaps[0] > 0.4 * height  # side by side, a body width apart
    assert bpy.ops.assimilate.compare_characters() == {"FINISHED"}  # again: the earlier comparison goes
    assert len(results.comparison_of(obj)) == len(CHARACTERS)
    assert bpy.ops.assimilate.remove_comparison() == {"FINISHED"}
    assert file_state() == before and obj.data.users == data_users


def test_live_adapts_only_the_panels_character_again_from_m_t_after_a_slider_change(generated, monkeypatch):
    obj = active(generated)
    s = obj.assimilate
    stem = s.source_action.name
    composed = keys(bpy.data.actions[f"{stem} | compose | M_T"], obj)
    earlier = keys(bpy.data.actions[f"{stem} | adapt | {CHARACTERS[0]}"], obj)
    other = keys(bpy.data.actions[f"{stem} | adapt | {CHARACTERS[1]}"], obj)

    def never(*args, **kwargs):
        raise AssertionError("a live change ran a stage before adapt")

    for stage in ("identify", "complement", "compose", "level_and_place"):
        monkeypatch.setattr(experiment, stage, never)
    s.live = False
    s.parts["thigh_l"].C_m = 0.5
    assert not bpy.app.timers.is_registered(live.update_pending)  # Live off: nothing runs
    s.live = True
    assigned = obj.animation_data.action.name
    s.parts["thigh_l"].C_m = 0.3  # Left and Right Together: the right thigh's update comes too
    assert bpy.app.timers.is_registered(live.update_pending)
    assert live.update_pending() is not None  # too soon after the change: it waits (debounced)
    time.sleep(live.DEBOUNCE)
    clock = time.perf_counter()
    assert live.update_pending() == live.POLL  # adapt started, beside the interface
    started_in = time.perf_counter() - clock
    assert obj.animation_data.action.name == assigned  # not yet: nothing is written before adapt ends
    settle()  # the timer writes the Action once adapt is done
    bpy.app.timers.unregister(live.update_pending)
    action = obj.animation_data.action
    assert action.name == f"{stem} | adapt | custom" and action[results.RESULT_TAG] == action.name
    new = keys(action, obj)
    assert set(new) == set(earlier)
    assert max(np.abs(new[k] - earlier[k]).max() for k in new if k[0].startswith("pose.bones")) > 1e-4
    assert same(keys(bpy.data.actions[f"{stem} | compose | M_T"], obj), composed)  # M_T itself as it was
    assert same(keys(bpy.data.actions[f"{stem} | adapt | {CHARACTERS[1]}"], obj), other)  # the other character too
    report = json.loads(s.last_report)["report"]
    assert started_in < 0.5 * report["seconds"]["adapt"]["custom"]  # the timer did not wait for adapt
    assert report["characters"]["custom"]["parts"]["thigh_r"]["C_m"] == pytest.approx(0.3)
    assert report["actions"]["adapt custom"] == action.name
    name = action.name
    s.parts["thigh_l"].C_m = 0.4  # a second change: the Action of the same name is replaced, not piled up
    settle()
    bpy.app.timers.unregister(live.update_pending)
    assert [a.name for a in bpy.data.actions if a.name.startswith(f"{stem} | adapt | custom")] == [name]
    assert obj.animation_data.action.name == name
    assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}  # loading a preset: the same
    assert bpy.app.timers.is_registered(live.update_pending)
    settle()
    bpy.app.timers.unregister(live.update_pending)
    assert obj.animation_data.action.name == f"{stem} | adapt | standard"
    assert same(keys(obj.animation_data.action, obj), composed)  # the standard character's motion is M_T
    s.live = False


class _Recorder:
    """Stands in for UILayout in background mode: records the labels, properties and operators drawn."""

    def __init__(self, log):
        self.log = log

    def _child(self, *args, **kwargs):
        return _Recorder(self.log)

    row = column = box = _child

    def label(self, text="", icon="NONE"):
        self.log.append(text)

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, name
        self.log.append(name)

    def operator(self, idname, **kwargs):
        assert hasattr(bpy.types, "ASSIMILATE_OT_" + idname.split(".")[1]), idname
        self.log.append(idname)


def _draw_live_controls(layout, obj):
    """The panel's goal Empty, Live and result controls, as the panel draws them."""
    settings = obj.assimilate
    panel.draw_goal_object(layout, settings)
    panel.draw_live(layout, settings)
    panel.draw_result_options(layout, settings)


def test_the_panel_says_generate_first_when_live_has_no_motion_and_a_new_file_forgets_it(generated):
    obj = active(generated)
    obj.assimilate.live = True
    drawn = []
    _draw_live_controls(_Recorder(drawn), obj)
    assert {"goal_object", "live", "keep_earlier", "assimilate.push_to_nla", "assimilate.compare_characters",
            "assimilate.remove_comparison"} <= set(drawn)
    assert not any(text.startswith("Generate first") for text in drawn)
    live.forget_all()  # what opening a file does (a load_post handler)
    assert live.forget_all in bpy.app.handlers.load_post
    drawn.clear()
    _draw_live_controls(_Recorder(drawn), obj)
    assert any(text.startswith("Generate first") for text in drawn)
    obj.assimilate.parts["thigh_l"].C_m = 0.7
    assert not bpy.app.timers.is_registered(live.update_pending)  # nothing stored: nothing to adapt
    obj.assimilate.live = False
