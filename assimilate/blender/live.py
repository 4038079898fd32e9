"""Live adjustment, the paper's fifth stage (modify): with ``Live`` on, a change of the panel's
character (a C_m or C_b slider, a mass share, a preset loaded) adapts the last Generate's M_T to
it again, and only that (:func:`engine.run.readapt`), and writes the character's Action.

The last Generate of each armature is kept in memory (:data:`_runs`, by the armature's name: the
motion M_T and everything adapt needs); a file load forgets them (a ``load_post`` handler), and
the panel says "Generate first" when there is none. Changes are debounced: a slider drag is many
changes, and adapt runs once, :data:`DEBOUNCE` s after the last, started by a ``bpy.app.timers``
timer in a thread of its own (the engine reads no Blender data), and the timer writes the Action
when it is done: the interface never waits on adapt, only on writing one Action.

With Live on, moving the Goal Empty (a ``depsgraph_update_post`` handler sees it) presses Generate
once it is let go: :data:`GOAL_DEBOUNCE` s after its last move and no transform under way. In the
interface that Generate runs in steps with progress, and Esc stops it, as the button does.
"""
from __future__ import annotations

import json
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import bpy

from ..engine import run as engine_run
from ..engine.messages import one_line
from ..engine.report import Report
from . import pipeline, properties, results
from .targets import CharacterRig

DEBOUNCE = 0.05  # s after the last change before adapt runs again: a slider drag sends a change per frame
                 # drawn (17 ms at 60 Hz), so 50 ms without one means the hand has stopped
GOAL_DEBOUNCE = 0.3  # s without a move of the Goal Empty before Generate runs toward it
POLL = 0.01  # s between the timer's looks at an adapt under way


@dataclass
class LiveRun:
    """An armature's last Generate, by names where Blender's objects may be made anew (an undo
    does): the engine's result, the rig it went on (its Object looked up again by ``rig_name``),
    the source action's name, the report (with the Actions' names), the character the panel's
    Action is of, and why the last live update failed (None: it worked), for the panel."""

    result: engine_run.RunResult
    rig: CharacterRig
    rig_name: str
    source_name: str
    report: Report
    character: str
    problem: str | None = None


_runs = {}     # armature Object name -> LiveRun
_pending = {}  # armature Object name -> time.monotonic() of its character's last change
_goal_pending = {}  # armature Object name -> time.monotonic() of its Goal Empty's last move
_adapting = {}  # armature Object name -> (Future of engine.run.readapt, the LiveRun it adapts, the Preset,
               # perf_counter at its start)
_executor = None  # the thread adapt runs in, made at the first live change


def remember(obj, run: pipeline.StageRun, source_action, character: str) -> None:
    """Keep ``run`` (a Generate or Adapt through compose) of ``obj`` for live updates."""
    if run.generation.composition is not None:
        _runs[obj.name] = LiveRun(run.result, run.rig, run.rig.obj.name, source_action.name, run.report, character)


def stored(obj) -> LiveRun | None:
    """The live state of ``obj`` (None: no Generate since the file was opened)."""
    return _runs.get(obj.name)


@bpy.app.handlers.persistent
def forget_all(*_args) -> None:
    """Forget every stored run (another file is open: its objects are others)."""
    _runs.clear()
    _pending.clear()
    _goal_pending.clear()
    _adapting.clear()  # an adapt under way finishes in its thread, and nothing writes it


def character_changed(obj) -> None:
    """The panel's character of ``obj`` changed: with Live on and a stored run, adapt again
    :data:`DEBOUNCE` s after the last change (:func:`update_pending`)."""
    if obj.assimilate.live and obj.name in _runs:
        _pending[obj.name] = time.monotonic()
        if not bpy.app.timers.is_registered(update_pending):
            bpy.app.timers.register(update_pending, first_interval=DEBOUNCE)


def update_pending() -> float | None:
    """The timer: writes the Action of every adapt that has finished, and starts adapt for every
    armature whose last change is :data:`DEBOUNCE` s old (one at a time per armature); returns when
    to run again (None: nothing is pending or adapting, the timer stops)."""
    for name, (future, run, preset, clock) in list(_adapting.items()):
        if future.done():
            del _adapting[name]
            obj = bpy.data.objects.get(name)
            if obj is not None and _runs.get(name) is run:  # not a Generate's since, which it would undo
                write_adapted(obj, future, preset, clock)
    now = time.monotonic()
    for name, changed in list(_pending.items()):
        if now - changed >= DEBOUNCE and name not in _adapting:
            del _pending[name]
            obj = bpy.data.objects.get(name)
            if obj is not None and name in _runs:
                start_adapt(obj)
    if _adapting:
        return POLL
    if not _pending:
        return None
    return max(0.01, DEBOUNCE - (now - max(_pending.values())))


def start_adapt(obj) -> None:
    """Adapt ``obj``'s stored run to the panel's character as it is now, in a thread beside the
    interface (the engine touches no Blender data); :func:`update_pending` writes the result."""
    live = _runs[obj.name]
    try:
        preset = properties.character(obj.assimilate)
    except ValueError as error:  # a broken character
        live.problem = one_line(error)
        return
    global _executor
    _executor = _executor or ThreadPoolExecutor(max_workers=1, thread_name_prefix="assimilate-live")
    _adapting[obj.name] = (_executor.submit(engine_run.readapt, live.result, preset.name, preset), live, preset,
                           time.perf_counter())


def write_adapted(obj, future, preset, clock: float):
    """Write the character's Action of a finished adapt (assigned to the rig; it replaces the earlier
    one of its name unless Keep Earlier Results). Returns the Action, or None when it cannot (the
    reason is kept for the panel: :attr:`LiveRun.problem`)."""
    live = _runs[obj.name]
    settings = obj.assimilate
    try:
        result = future.result()
        source, rig_obj = bpy.data.actions.get(live.source_name), bpy.data.objects.get(live.rig_name)
        if source is None or rig_obj is None:
            raise ValueError(f"'{live.source_name if source is None else live.rig_name}' is gone: generate again")
        rig = replace(live.rig, obj=rig_obj)
        action = pipeline.write_character(rig, result, pipeline.result_stem(rig, source), preset.name,
                                          every_frame=settings.key_every_frame)
    except ValueError as error:  # a character adapt refuses, a rig or source removed since
        live.problem = one_line(error)
        return None
    if not settings.keep_earlier:
        results.replace_earlier([action], keep=(source,))
    pipeline.assign(rig_obj, action)
    report = replace(result.report, retarget=live.report.retarget,  # as the rig took it (baked or not)
                     actions={**(live.report.actions or {}), f"adapt {preset.name}": action.name})
    live.result, live.report, live.character, live.problem = result, report, preset.name, None
    settings.last_report = json.dumps(properties.last_run_document(report, "adapt", preset.name,
                                                                   time.perf_counter() - clock))
    return action


@bpy.app.handlers.persistent
def goal_moved(_scene, depsgraph) -> None:
    """The depsgraph handler: a moved Goal Empty of an armature with Live on and a stored run
    schedules a Generate toward it (:func:`generate_pending`)."""
    moved = {update.id.original.name for update in depsgraph.updates
             if isinstance(update.id, bpy.types.Object) and update.is_updated_transform}
    if not moved:
        return
    for name in list(_runs):
        obj = bpy.data.objects.get(name)
        goal = obj.assimilate.goal_object if obj is not None and obj.assimilate.live else None
        if goal is not None and goal.name in moved:
            _goal_pending[name] = time.monotonic()
            if not bpy.app.timers.is_registered(generate_pending):
                bpy.app.timers.register(generate_pending, first_interval=GOAL_DEBOUNCE)


def _transforming() -> bool:
    """True while a transform (a grab of the Empty) is under way in a window."""
    return any(op.bl_idname.startswith("TRANSFORM_OT") for window in bpy.context.window_manager.windows
               for op in window.modal_operators)


def generate_pending() -> float | None:
    """The timer: press Generate for every armature whose Goal Empty was let go
    :data:`GOAL_DEBOUNCE` s ago; returns when to look again (None: nothing is pending)."""
    now = time.monotonic()
    if _transforming():
        return GOAL_DEBOUNCE
    for name, moved in list(_goal_pending.items()):
        if now - moved >= GOAL_DEBOUNCE:
            del _goal_pending[name]
            obj = bpy.data.objects.get(name)
            if obj is not None:
                generate_toward_goal(obj)
    if not _goal_pending:
        return None
    return max(0.01, GOAL_DEBOUNCE - (now - max(_goal_pending.values())))


def generate_toward_goal(obj) -> None:
    """Press Generate on ``obj`` as its button does (in steps, with progress, in a window; through
    in background mode); a reason it cannot run is kept for the panel."""
    windows = bpy.context.window_manager.windows
    override = {"active_object": obj, "object": obj}
    if len(windows):
        override["window"] = windows[0]
    with bpy.context.temp_override(**override):
        try:
            bpy.ops.assimilate.generate("INVOKE_DEFAULT")
        except RuntimeError as error:  # greyed out, or an ERROR report (background mode raises it)
            _runs[obj.name].problem = f"the Goal Empty moved, but Generate cannot run: {one_line(error)}"


def register() -> None:
    properties.CHARACTER_LISTENERS.append(character_changed)
    bpy.app.handlers.load_post.append(forget_all)
    bpy.app.handlers.depsgraph_update_post.append(goal_moved)


def unregister() -> None:
    global _executor
    for timer in (update_pending, generate_pending):
        if bpy.app.timers.is_registered(timer):
            bpy.app.timers.unregister(timer)
    if _executor is not None:
        _executor.shutdown(wait=True)  # an adapt under way ends before the extension goes
        _executor = None
    if goal_moved in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(goal_moved)
    if forget_all in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(forget_all)
    if character_changed in properties.CHARACTER_LISTENERS:
        properties.CHARACTER_LISTENERS.remove(character_changed)
    forget_all()
