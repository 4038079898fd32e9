"""Live adjustment, the paper's fifth stage (modify): with ``Live`` on, a change of the panel's
character (a C_m or C_b slider, a mass share, a preset loaded) adapts the last Generate's M_T to
it again, and only that (:func:`engine.run.readapt`), and writes the character's Action.

The last Generate of each armature is kept in memory (:data:`_runs`, by the armature's name: the
motion M_T and everything adapt needs); a file load forgets them (a ``load_post`` handler), and
the panel says "Generate first" when there is none. Changes are debounced: a slider drag is many
changes, and adapt runs once, :data:`DEBOUNCE` s after the last, from a ``bpy.app.timers`` timer,
so the interface never waits on a change.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace

import bpy

from ..engine import run as engine_run
from ..engine.messages import one_line
from ..engine.report import Report
from . import pipeline, properties, results
from .targets import CharacterRig

DEBOUNCE = 0.05  # s after the last change before adapt runs again: a slider drag sends a change per frame
                 # drawn (17 ms at 60 Hz), so 50 ms without one means the hand has stopped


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


def character_changed(obj) -> None:
    """The panel's character of ``obj`` changed: with Live on and a stored run, adapt again
    :data:`DEBOUNCE` s after the last change (:func:`update_pending`)."""
    if obj.assimilate.live and obj.name in _runs:
        _pending[obj.name] = time.monotonic()
        if not bpy.app.timers.is_registered(update_pending):
            bpy.app.timers.register(update_pending, first_interval=DEBOUNCE)


def update_pending() -> float | None:
    """The timer: update every armature whose last change is :data:`DEBOUNCE` s old; returns when
    to run again (None: nothing is pending, the timer stops)."""
    now = time.monotonic()
    for name, changed in list(_pending.items()):
        if now - changed >= DEBOUNCE:
            del _pending[name]
            obj = bpy.data.objects.get(name)
            if obj is not None and name in _runs:
                update(obj)
    if not _pending:
        return None
    return max(0.01, DEBOUNCE - (now - max(_pending.values())))


def update(obj):
    """Adapt ``obj``'s stored run to the panel's character now and write its Action (assigned to the
    rig; it replaces the earlier one of its name unless Keep Earlier Results). Returns the Action,
    or None when it cannot (the reason is kept for the panel: :attr:`LiveRun.problem`)."""
    live = _runs[obj.name]
    settings = obj.assimilate
    clock = time.perf_counter()
    try:
        source, rig_obj = bpy.data.actions.get(live.source_name), bpy.data.objects.get(live.rig_name)
        if source is None or rig_obj is None:
            raise ValueError(f"'{live.source_name if source is None else live.rig_name}' is gone: generate again")
        rig = replace(live.rig, obj=rig_obj)
        preset = properties.character(settings)
        result = engine_run.readapt(live.result, preset.name, preset)
        action = pipeline.write_character(rig, result, pipeline.result_stem(rig, source), preset.name)
    except ValueError as error:  # a broken character, a rig or source removed since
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


def register() -> None:
    properties.CHARACTER_LISTENERS.append(character_changed)
    bpy.app.handlers.load_post.append(forget_all)


def unregister() -> None:
    if bpy.app.timers.is_registered(update_pending):
        bpy.app.timers.unregister(update_pending)
    if forget_all in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(forget_all)
    if character_changed in properties.CHARACTER_LISTENERS:
        properties.CHARACTER_LISTENERS.remove(character_changed)
    forget_all()
