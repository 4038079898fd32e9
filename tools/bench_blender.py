#!/usr/bin/env python3
"""Blender benchmark: the Generate button on the paper's experiment, from the call to the Actions written.

    "$(python3 tools/testenv.py python blender-5.2)" tools/bench_blender.py [--repeats 5]

The bundled CMU walk (131_01) is imported with the extension's Import BVH operator; the panel
gets the standard character and "Also Adapt To: strong-muscles, weak-segments" (the paper's three
characters), goal 3 m ahead. Each run times ``bpy.ops.assimilate.generate()`` (the engine's
stages plus every Action, marker and the cost curve written), after one warm-up run, and the
Actions of a run are removed before the next: once on the capture's own armature
(``generate_s``), once with Blender's human metarig as the Character Rig (``retarget_generate_s``:
the capture carried onto the rig's body, the stages on it, the Actions on the rig). Prints one
line per run, the medians against the 2 s target and a JSON line of the medians; exits 1 when a
median is over the target and --strict is given.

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
TARGET_S = 2.0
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
    keys = key_figures(obj)
    import addon_utils

    with contextlib.redirect_stdout(io.StringIO()):
        addon_utils.enable("rigify", default_set=True)  # Blender's human metarig comes with Rigify
        bpy.ops.object.armature_human_metarig_add()
    settings.target = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    medians["retarget_generate_s"] = time_generate(obj, args.repeats, "generate onto the metarig")
    for key, median in medians.items():
        verdict = "ok" if median <= TARGET_S else "OVER TARGET"
        print(f"blender {bpy.app.version_string}: {key} (assimilate.generate on 131_01, standard + strong-muscles + "
              f"weak-segments, button to Actions written): median {median:.3f} s of {args.repeats} "
              f"(target {TARGET_S:g} s: {verdict})")
    for name, unit in (("keys_per_result", ""), ("max_velocity_step", " m/s")):
        print(f"blender {bpy.app.version_string}: {name} (131_01, the standard character's Action): "
              f"before (Key Every Frame) {keys[name + '_before']:g}{unit}, after (keys at the states) "
              f"{keys[name + '_after']:g}{unit}")
    print(json.dumps({key: round(median, 4) for key, median in {**medians, **keys}.items()}))
    addon.unregister()
    return 1 if args.strict and max(medians.values()) > TARGET_S else 0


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


if __name__ == "__main__":
    sys.exit(main())
