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
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .engine.mapping import parse_map_arguments
from .engine.parts import list_presets, load_preset

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIP = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"


class UsageError(Exception):
    """A problem with the user's input: reported in one line, exit code 2."""


def _require_bpy():
    try:
        import bpy  # noqa: F401
    except ImportError:
        raise UsageError("this command needs Blender's Python module 'bpy': run it with the Python of a "
                         "test env (python3 tools/testenv.py python blender-5.2) or pip install bpy") from None


def _add_clip_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="standard", help="preset name from presets/ or a JSON file (default: standard)")
    parser.add_argument("--rate", type=float, default=30.0, help="working state rate in Hz (default: 30)")
    parser.add_argument("--cutoff", type=float, default=6.0, help="low-pass filter cut-off in Hz, 0 = off (default: 6)")
    parser.add_argument("--units", default="auto", help="units of the file: auto, m, cm or cmu (default: auto)")
    parser.add_argument("--scheme", default=None, help="bone naming scheme (default: detected)")
    parser.add_argument("--map", action="append", default=[], metavar="PART=BONE",
                        help="map a bone onto a part, overriding the detected scheme (repeatable)")
    parser.add_argument("--height", type=float, default=None, help="scale the figure to this height in m")
    parser.add_argument("--mass", type=float, default=None, help="total body mass in kg (default: the preset's)")


def _options(args):
    from .blender.clips import AnalysisOptions

    for name in ("rate", "height", "mass"):
        value = getattr(args, name)
        if value is not None and not (np.isfinite(value) and value > 0):
            raise UsageError(f"--{name} must be a positive number, got {value}")
    if not np.isfinite(args.cutoff) or args.cutoff < 0:
        raise UsageError(f"--cutoff must be 0 or a positive number, got {args.cutoff}")
    return AnalysisOptions(rate=args.rate, cutoff=args.cutoff or None, units=args.units, scheme=args.scheme,
                           bone_override=parse_map_arguments(args.map) or None, height=args.height)


def _preset(args):
    from dataclasses import replace

    preset = load_preset(args.preset)
    return replace(preset, mass=args.mass) if args.mass is not None else preset


def _analyse(path, args):
    _require_bpy()
    from .blender.bvh import new_empty_scene
    from .blender.clips import analyse_bvh

    options, preset = _options(args), _preset(args)
    new_empty_scene()
    _, analysis = analyse_bvh(path, preset, options)
    return analysis


def print_summary(name: str, analysis, out=sys.stdout) -> None:
    s = analysis.summary()
    info = analysis.info
    print(f"clip       {name}: {s['states']} states at {s['rate_hz']:g} per second from {info.source_rate:.4g} Hz"
          + (f" (dropped {info.dropped_leading_frames} leading T-pose frame)" if info.dropped_leading_frames else ""),
          file=out)
    print(f"body       {s['body_mass_kg']:.1f} kg, {s['segments']} segments, {s['bones_mapped']} bones mapped "
          f"(scheme {s['scheme']}, units {s['units']})", file=out)
    print(f"ground     mean vertical reaction {s['mean_vertical_grf_over_weight']:.3f} x body weight; "
          f"a foot on the ground in {100 * s['contact_share']:.0f}% of states", file=out)
    print(f"residual   force peak {s['residual_force_peak_N']:.0f} N, rms {s['residual_force_rms_N']:.0f} N; "
          f"torque peak {s['residual_torque_peak_Nm']:.0f} N m, rms {s['residual_torque_rms_Nm']:.0f} N m "
          "(what no ground contact explains)", file=out)
    print(f"h / g      {s['h_over_g']:.3f} over the clip (median per transition {s['h_over_g_median']:.3f}); "
          f"h > g in {100 * s['share_h_above_g']:.1f}% of transitions (the paper found about 0.5)", file=out)


def _write_npz(path: Path, arrays: dict) -> None:
    """Write atomically: a temporary file in the same folder, renamed at the end."""
    path = Path(path)
    if not path.parent.is_dir():
        raise UsageError(f"output folder does not exist: {path.parent}")
    handle, temporary = tempfile.mkstemp(suffix=".npz", dir=path.parent)
    os.close(handle)
    try:
        np.savez_compressed(temporary, **arrays)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def command_dynamics(args) -> int:
    if not args.out.endswith(".npz"):
        raise UsageError(f"--out must name a .npz file, got {args.out}")
    analysis = _analyse(args.clip, args)
    _write_npz(Path(args.out), analysis.arrays())
    print_summary(Path(args.clip).name, analysis)
    print(f"wrote      {args.out}")
    return 0


def command_run(args) -> int:
    source = Path(args.source)
    analysis = _analyse(source, args)
    print_summary(source.name, analysis)
    print("stages     not implemented yet (identify, complement, compose, adapt: see the stages issue)")
    return 0


def command_presets(args) -> int:
    for name in list_presets():
        preset = load_preset(name)
        print(f"{name:16s} {preset.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m assimilate", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    dynamics = commands.add_parser("dynamics", help="inverse dynamics of a clip, written to a .npz file")
    dynamics.add_argument("clip", help="a .bvh file")
    dynamics.add_argument("--out", required=True, help="the .npz file to write")
    _add_clip_options(dynamics)
    dynamics.set_defaults(handler=command_dynamics)
    run = commands.add_parser("run", help="the paper's experiment on a source clip (default: the bundled walk)")
    run.add_argument("--source", default=str(DEFAULT_CLIP), help="source clip (default: the bundled CMU 131_01)")
    _add_clip_options(run)
    run.set_defaults(handler=command_run)
    presets = commands.add_parser("presets", help="list the character presets")
    presets.set_defaults(handler=command_presets)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (UsageError, ValueError, OSError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        print(f"assimilate: error: {message}", file=sys.stderr)
        return 2
