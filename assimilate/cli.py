"""The headless command line: ``python -m assimilate COMMAND ...`` (needs Blender's ``bpy`` module).

Commands:
    dynamics CLIP.bvh --out OUT.npz   the body and per-state inverse dynamics of a clip
    run                               the paper's experiment on the bundled walk (the main job)
    presets                           the character presets shipped in presets/

Bad input (a file that is not BVH, a skeleton that does not map, an unknown preset, ...) gets a
one-line message on stderr and exit code 2; nothing is written.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .arguments import (BUNDLED_CLIP, UsageError, add_clip_options, add_run_options, analysis_options, characters,
                        goal_offset, output_path, preset, preset_files, require_bpy, target_of)
from .engine.messages import one_line, quote
from .engine.options import PAPER_PRESETS
from .engine.parts import list_presets, load_preset
from .engine.report_text import command_lines
from .runfiles import FileRun, Outputs, bvh_paths, output_plan

STOPPED = 130  # the exit code of a command stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report it)


def _analyse(path, args):
    require_bpy()
    from .blender.bvh import new_empty_scene
    from .blender.clips import analyse_bvh

    options, chosen = analysis_options(args), preset(args)
    new_empty_scene()
    _, analysis = analyse_bvh(path, chosen, options)
    return analysis


def print_summary(name: str, analysis, out=sys.stdout) -> None:
    s = analysis.summary()
    info = analysis.info
    print(f"clip       {name}: {s['states']} states at {s['rate_hz']:g} per second from {info.source_rate:.4g} Hz"
          + (f" (dropped {info.dropped_leading_frames} leading T-pose frame)" if info.dropped_leading_frames else ""),
          file=out)
    print(f"body       {s['body_mass_kg']:.1f} kg, {s['segments']} segments, {s['bones_mapped']} bones mapped "
          f"by {s['mapping']} (units {s['units']})", file=out)
    print(f"ground     mean vertical reaction {s['mean_vertical_grf_over_weight']:.3f} x body weight; "
          f"a foot on the ground in {100 * s['contact_share']:.0f}% of states", file=out)
    print(f"residual   force peak {s['residual_force_peak_N']:.0f} N, rms {s['residual_force_rms_N']:.0f} N; "
          f"torque peak {s['residual_torque_peak_Nm']:.0f} N m, rms {s['residual_torque_rms_Nm']:.0f} N m "
          "(what no ground contact explains)", file=out)
    print(f"h / g      {s['h_over_g']:.3f} over the clip (median per transition {s['h_over_g_median']:.3f}); "
          f"h > g in {100 * s['share_h_above_g']:.1f}% of transitions (the paper found about 0.5)", file=out)


def command_dynamics(args) -> int:
    plan = output_plan()
    plan.read(args.clip, *preset_files([args.preset]))
    out = plan.write(output_path(args.out, ".npz", "--out"), "--out")
    plan.check()
    analysis = _analyse(args.clip, args)
    arrays = analysis.arrays()
    for name, values in arrays.items():  # what we write holds numbers only (as JSON would)
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            raise UsageError(f"the dynamics of {Path(args.clip).name} have NaN or infinite values in {name}: "
                             "nothing written")
    with plan.writing() as writing, open(writing.temporary(out), "wb") as file:
        np.savez_compressed(file, **arrays)
    print_summary(Path(args.clip).name, analysis)
    print(f"wrote      {out}")
    return 0


def command_run(args) -> int:
    # Everything the user gave is checked before anything is imported or written.
    run = file_run(args)
    plan = run.plan()
    require_bpy()
    from .blender.headless import run_files

    result = run_files(run, plan)
    print_summary(run.source.name, result.result.capture)
    for label, text in command_lines(result.report):
        print(f"{label:10s} {text}")
    print(f"wrote      {run.outputs.blend} and {run.outputs.report}")
    return 0


def file_run(args) -> FileRun:
    """The ``run`` command's arguments as a :class:`runfiles.FileRun` (UsageError on bad input)."""
    if args.source is None:
        raise UsageError("run needs --source CLIP.bvh (the bundled walk is in the repository only)")
    if args.start not in (None, "rest"):
        raise UsageError(f"--start takes 'rest', got {quote(args.start)}")
    if (args.goal_clip is None) != (args.goal_frame is None):
        raise UsageError("--goal-clip and --goal-frame go together")
    chosen = characters(args)
    out = output_path(args.out, ".blend", "--out")
    outputs = Outputs(out, output_path(args.report or str(out.with_suffix(".json")), ".json", "--report"),
                      bvh_paths(output_path(args.bvh, ".bvh", "--bvh"), chosen) if args.bvh else {})
    return FileRun(Path(args.source), outputs, chosen, analysis_options(args),
                   start_clip=Path(args.start_clip) if args.start_clip else None, start_frame=args.start_frame,
                   start_rest=args.start == "rest", goal_offset=tuple(float(v) for v in goal_offset(args.goal_offset)),
                   goal_clip=Path(args.goal_clip) if args.goal_clip else None, goal_frame=args.goal_frame,
                   budget=args.search_budget, target=target_of(args),
                   preset_files=tuple(preset_files(args.preset_list or PAPER_PRESETS)))


def command_presets(args) -> int:
    for name in list_presets():
        print(f"{name:16s} {load_preset(name).description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m assimilate", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    dynamics = commands.add_parser("dynamics", help="inverse dynamics of a clip, written to a .npz file")
    dynamics.add_argument("clip", help="a .bvh file")
    dynamics.add_argument("--out", required=True, help="the .npz file to write")
    add_clip_options(dynamics)
    dynamics.set_defaults(handler=command_dynamics)
    run = commands.add_parser("run", help="the four stages on a source clip (default: the paper's experiment)")
    bundled = BUNDLED_CLIP if BUNDLED_CLIP.is_file() else None
    run.add_argument("--source", default=None if bundled is None else str(bundled),
                     help="source clip" + (" (default: the bundled CMU 131_01)" if bundled else ""))
    run.add_argument("--start-frame", type=float, default=None, help="start state I: this frame of the source "
                     "(default: its first), or of --start-clip")
    run.add_argument("--start", default=None, help="'rest': start from the rest pose")
    run.add_argument("--start-clip", default=None, help="take I from a frame of this clip (same skeleton)")
    run.add_argument("--goal-clip", default=None, help="take G's pose from a frame of this clip (with --goal-frame)")
    run.add_argument("--goal-frame", type=float, default=None, help="the frame of --goal-clip")
    run.add_argument("--out", default=str(Path("out") / "assimilate.blend"),
                     help="the .blend to write (default: out/assimilate.blend in the current folder)")
    run.add_argument("--bvh", default=None, help="also write the final motion(s) with Blender's BVH exporter")
    run.add_argument("--report", default=None, help="the JSON report (default: next to --out)")
    add_run_options(run)
    add_clip_options(run, many=True)
    run.set_defaults(handler=command_run)
    presets = commands.add_parser("presets", help="list the character presets")
    presets.set_defaults(handler=command_presets)
    from .batch import add_commands  # rank, batch: the motion library and batches of clips

    add_commands(commands)
    return parser


def main(argv=None, task_launcher=None) -> int:
    """The command line; ``task_launcher() -> command`` starts a batch's clip processes (inside a
    Blender binary, Blender itself; default: this Python)."""
    args = build_parser().parse_args(argv)
    args.task_launcher = task_launcher
    try:
        return args.handler(args)
    except (UsageError, ValueError, OSError) as error:
        print(f"assimilate: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: whatever was being written has been removed
        print("assimilate: stopped (nothing written)", file=sys.stderr)
        return STOPPED
