#!/usr/bin/env python3
"""Blender benchmark: the Generate button on the paper's experiment, from the call to the Actions written.

    "$(python3 tools/testenv.py python blender-5.2)" tools/bench_blender.py [--repeats 5]

The bundled CMU walk (131_01) is imported with the extension's Import BVH operator; the panel
gets the standard character and "Also Adapt To: strong-muscles, weak-segments" (the paper's three
characters), goal 3 m ahead. Each run times ``bpy.ops.assimilate.generate()`` (the engine's
stages plus every Action, marker and the cost curve written), after one warm-up run, and the
Actions of a run are removed before the next: once on the capture's own armature
(``generate_s``), once with Blender's human metarig as the Character Rig (``retarget_generate_s``:
the capture carried onto the rig's body, the stages on it, the Actions on the rig). Then, with
Live on after a Generate, ``live_adapt_s``: from a change of the panel's C_m slider to the
character's updated Action (the debounce, adapt from the stored M_T, the Action written), the
timer driven as Blender drives it (called again after the interval it returns). Prints one line
per run, the medians against their targets (2 s for Generate, 0.5 s for a live change) and a JSON
line of the medians; exits 1 when a median is over its target and --strict is given.

Then the standard character's Action on the capture's armature, keyed every frame (``before``:
"Key Every Frame") and at the states (``after``: the default): ``keys_per_result`` (its pose keys)
and ``max_velocity_step`` (the largest change of a bone head's velocity from one frame to the next,
m/s, as the Action plays), printed and in the JSON line.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
TARGETS = {"generate_s": 2.0, "retarget_generate_s": 2.0, "live_adapt_s": 0.5}  # s
WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--strict", action="store_true", help="exit 1 when the median is over the target")
    args = parser.parse_args()
    try:
        import bpy
    except ImportError:
        print("bench_blender: bpy is not importable (run with a blender-* env's python)", file=sys.stderr)
        return 2
    import contextlib
    import io

    from assimilate.blender import addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    with contextlib.redirect_stdout(io.StringIO()):
        assert bpy.ops.assimilate.import_bvh(filepath=str(WALK)) == {"FINISHED"}
        obj = bpy.context.active_object
        assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}
    settings = obj.assimilate
    settings.also_adapt = "strong-muscles, weak-segments"
    settings.goal_offset = (0.0, 3.0, 0.0)
    medians = {"generate_s": time_generate(obj, args.repeats, "generate")}
    medians["live_adapt_s"] = time_live_change(obj, args.repeats)
    keys = key_figures(obj)
    import addon_utils

    with contextlib.redirect_stdout(io.StringIO()):
        addon_utils.enable("rigify", default_set=True)  # Blender's human metarig comes with Rigify
        bpy.ops.object.armature_human_metarig_add()
    settings.target = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    medians["retarget_generate_s"] = time_generate(obj, args.repeats, "generate onto the metarig")
    what = {"generate_s": "assimilate.generate on 131_01, standard + strong-muscles + weak-segments, button to "
                          "Actions written",
            "retarget_generate_s": "the same onto Blender's human metarig",
            "live_adapt_s": "Live: a C_m change to the panel character's updated Action"}
    for key, median in medians.items():
        verdict = "ok" if median <= TARGETS[key] else "OVER TARGET"
        print(f"blender {bpy.app.version_string}: {key} ({what[key]}): median {median:.3f} s of {args.repeats} "
              f"(target {TARGETS[key]:g} s: {verdict})")
    for name, unit in (("keys_per_result", ""), ("max_velocity_step", " m/s")):
        print(f"blender {bpy.app.version_string}: {name} (131_01, the standard character's Action): "
              f"before (Key Every Frame) {keys[name + '_before']:g}{unit}, after (keys at the states) "
              f"{keys[name + '_after']:g}{unit}")
    print(json.dumps({key: round(median, 4) for key, median in {**medians, **keys}.items()}))
    addon.unregister()
    return 1 if args.strict and any(median > TARGETS[key] for key, median in medians.items()) else 0


def key_figures(obj) -> dict:
    """``keys_per_result`` and ``max_velocity_step`` (m/s) ``_before`` (Key Every Frame) and ``_after``
    (keys at the states) of the Action Generate writes for the panel's character on ``obj``."""
    import contextlib
    import io

    import bpy

    from assimilate.blender import key_quality

    settings = obj.assimilate
    figures = {}
    for label, every_frame in (("before", True), ("after", False)):
        settings.key_every_frame = every_frame
        keep = {a.as_pointer() for a in bpy.data.actions}
        with contextlib.redirect_stdout(io.StringIO()):
            assert bpy.ops.assimilate.generate() == {"FINISHED"}
        action = obj.animation_data.action
        figures[f"keys_per_result_{label}"] = key_quality.pose_key_count(obj, action)
        figures[f"max_velocity_step_{label}"] = key_quality.max_velocity_step(obj, action, *action.frame_range)
        obj.animation_data.action = settings.source_action
        for written in [a for a in bpy.data.actions if a.as_pointer() not in keep]:
            bpy.data.actions.remove(written)
    settings.key_every_frame = False
    return figures


def time_generate(obj, repeats: int, label: str) -> float:
    """The median seconds of ``repeats`` presses of Generate on ``obj`` (after a warm-up), each run's
    Actions removed before the next."""
    import contextlib
    import io

    import bpy

    settings = obj.assimilate
    source = settings.source_action
    rig = settings.target or obj
    times = []
    for run in range(repeats + 1):
        keep = {a.as_pointer() for a in bpy.data.actions}
        with contextlib.redirect_stdout(io.StringIO()):
            clock = time.perf_counter()
            result = bpy.ops.assimilate.generate()
            seconds = time.perf_counter() - clock
        assert result == {"FINISHED"}, result
        written = [a for a in bpy.data.actions if a.as_pointer() not in keep]
        if run:
            times.append(seconds)
            print(f"{label} run {run}: {seconds:.3f} s ({len(written)} actions written)")
        else:
            print(f"{label} warm-up: {seconds:.3f} s")
        if rig is obj:
            obj.animation_data.action = source
        for action in written:
            bpy.data.actions.remove(action)
    return statistics.median(times)


def time_live_change(obj, repeats: int) -> float:
    """The median seconds from a change of the panel's C_m to the updated Action with Live on, over
    ``repeats`` changes after one Generate (kept) and a warm-up change."""
    import contextlib
    import io

    import bpy

    from assimilate.blender import live

    settings = obj.assimilate
    with contextlib.redirect_stdout(io.StringIO()):
        assert bpy.ops.assimilate.generate() == {"FINISHED"}
    settings.live = True
    times = []
    for run in range(repeats + 1):
        before = obj.animation_data.action.as_pointer()
        clock = time.perf_counter()
        settings.parts["thigh_l"].C_m = 0.5 + 0.1 * run
        wait = live.update_pending()  # as the timer does: it runs again after the interval it returns
        while wait is not None:
            time.sleep(wait)
            wait = live.update_pending()
        seconds = time.perf_counter() - clock
        assert obj.animation_data.action.as_pointer() != before, "the Action was not updated"
        if run:
            times.append(seconds)
            print(f"live change {run}: {seconds:.3f} s")
        else:
            print(f"live change warm-up: {seconds:.3f} s")
    if bpy.app.timers.is_registered(live.update_pending):
        bpy.app.timers.unregister(live.update_pending)
    settings.live = False
    with contextlib.redirect_stdout(io.StringIO()):
        assert bpy.ops.assimilate.preset_load(name="standard") == {"FINISHED"}  # as the other benches have it
    return statistics.median(times)


if __name__ == "__main__":
    sys.exit(main())
