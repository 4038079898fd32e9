#!/usr/bin/env python3
"""Blender benchmark: the Generate button on the paper's experiment, from the call to the Actions written.

    "$(python3 tools/testenv.py python blender-5.2)" tools/bench_blender.py [--repeats 5]

The bundled CMU walk (131_01) is imported with the extension's Import BVH operator; the panel
gets the standard character and "Also Adapt To: strong-muscles, weak-segments" (the paper's three
characters), goal 3 m ahead. Each run times ``bpy.ops.assimilate.generate()`` (the engine's
stages plus every Action, marker and the cost curve written), after one warm-up run, and the
Actions of a run are removed before the next. Prints one line per run and the median against
the 2 s target; exits 1 when the median is over the target and --strict is given.
"""
from __future__ import annotations

import argparse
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
    source = settings.source_action
    times = []
    for run in range(args.repeats + 1):
        keep = {a.as_pointer() for a in bpy.data.actions}
        with contextlib.redirect_stdout(io.StringIO()):
            clock = time.perf_counter()
            result = bpy.ops.assimilate.generate()
            seconds = time.perf_counter() - clock
        assert result == {"FINISHED"}, result
        written = [a for a in bpy.data.actions if a.as_pointer() not in keep]
        if run:
            times.append(seconds)
            print(f"generate run {run}: {seconds:.3f} s ({len(written)} actions written)")
        else:
            print(f"generate warm-up: {seconds:.3f} s")
        obj.animation_data.action = source
        for action in written:
            bpy.data.actions.remove(action)
    median = statistics.median(times)
    verdict = "ok" if median <= TARGET_S else "OVER TARGET"
    print(f"blender {bpy.app.version_string}: assimilate.generate on 131_01 (standard + strong-muscles + "
          f"weak-segments), button to Actions written: median {median:.3f} s of {len(times)} (target {TARGET_S:g} s: "
          f"{verdict})")
    addon.unregister()
    return 1 if args.strict and median > TARGET_S else 0


if __name__ == "__main__":
    sys.exit(main())
