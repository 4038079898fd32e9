"""The command line's options that several commands share, and their checks: every value a user
gives is checked here, before anything is read or written, and refused with a one-line
:class:`UsageError` (exit code 2). Defaults come from :mod:`engine.options`."""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from .engine.mapping import parse_map_arguments
from .engine.messages import quote
from .engine.options import CUTOFF, GOAL_OFFSET, PAPER_PRESETS, SEARCH_BUDGET, STATE_RATE, AnalysisOptions
from .engine.parts import HEIGHT_M, MASS_KG, PART_NAMES, STRENGTH, bounded, load_preset, preset_file

REPO = Path(__file__).resolve().parents[1]
BUNDLED_CLIP = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"  # in the repository only
GOAL_OFFSET_TEXT = ",".join(f"{v:g}" for v in GOAL_OFFSET)


class UsageError(Exception):
    """A problem with the user's input: reported in one line, exit code 2."""


def require_bpy() -> None:
    try:
        import bpy  # noqa: F401
    except ImportError:
        raise UsageError("this command needs Blender's Python module 'bpy': run it with the Python of a "
                         "test env (python3 tools/testenv.py python blender-5.2) or pip install bpy") from None


def add_clip_options(parser: argparse.ArgumentParser, many: bool = False) -> None:
    """How clips are read (rate, filter, units, bone map, frames) and the character(s)."""
    if many:
        parser.add_argument("--preset", dest="preset_list", action="append", default=None, metavar="NAME|FILE",
                            help="a character: preset name from presets/ or a JSON file (repeatable; default: "
                                 + ", ".join(PAPER_PRESETS) + ")")
        parser.set_defaults(preset="standard")
    else:
        parser.add_argument("--preset", default="standard",
                            help="preset name from presets/ or a JSON file (default: standard)")
    parser.add_argument("--rate", type=float, default=STATE_RATE, help=f"working state rate in Hz (default: {STATE_RATE:g})")
    parser.add_argument("--cutoff", type=float, default=CUTOFF,
                        help=f"low-pass filter cut-off in Hz, 0 = off (default: {CUTOFF:g})")
    parser.add_argument("--units", default="auto", help="units of the file: auto, m, cm, mm, in, ft, dm or cmu "
                        "(CMU units, 0.056444 m; default: auto, from the figure's height)")
    parser.add_argument("--scheme", default=None, help="bone naming scheme (default: detected)")
    parser.add_argument("--map", action="append", default=[], metavar="PART=BONE",
                        help="map a bone onto a part, overriding the detected scheme (repeatable)")
    parser.add_argument("--height", type=float, default=None, help="scale the figure to this height in m")
    parser.add_argument("--mass", type=float, default=None, help="total body mass in kg (default: the preset's)")
    parser.add_argument("--frames", default=None, metavar="A-B",
                        help="use only frames A to B of each clip read (1-based, inclusive; default: all)")


def add_goal_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--goal-offset", default=GOAL_OFFSET_TEXT, help="G = I moved by X,Y,Z metres (sideways to "
                        f"the right, forward, up) relative to where I faces (default: {GOAL_OFFSET_TEXT})")


def add_run_options(parser: argparse.ArgumentParser, goal: bool = True) -> None:
    """What a run makes beyond the clip: the goal (unless the command has it already), the
    characters' strengths, the search, the rig."""
    if goal:
        add_goal_option(parser)
    parser.add_argument("--cm", action="append", default=[], metavar="PART=VALUE",
                        help="muscle strength of a part for an extra 'custom' character (repeatable)")
    parser.add_argument("--cb", action="append", default=[], metavar="PART=VALUE",
                        help="segment strength of a part for the 'custom' character (repeatable)")
    parser.add_argument("--search-budget", type=int, default=SEARCH_BUDGET,
                        help=f"nodes the complement search may expand (default: {SEARCH_BUDGET})")
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--target", default=None, metavar="FILE.blend:OBJECT",
                        help="the character rig: an armature in a .blend (default: the capture's own skeleton)")
    target.add_argument("--target-bvh", default=None, metavar="CLIP.bvh",
                        help="the character rig: the skeleton of another capture, in its rest pose")
    target.add_argument("--target-body", default=None, metavar="PRESET",
                        help="the character rig: one made of a preset's analytic body (its part lengths)")
    parser.add_argument("--target-map", action="append", default=[], metavar="PART=BONE",
                        help="map a bone of the character rig onto a part, over its automatic map (repeatable)")


def analysis_options(args) -> AnalysisOptions:
    if not (np.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f"--rate must be a positive number, got {args.rate}")
    for name, bounds in (("height", HEIGHT_M), ("mass", MASS_KG)):
        value = getattr(args, name)
        if value is not None and not bounds[0] <= value <= bounds[1]:
            raise UsageError(f"--{name} must be a number from {bounds[0]:g} to {bounds[1]:g}, got {value}")
    if not np.isfinite(args.cutoff) or args.cutoff < 0:
        raise UsageError(f"--cutoff must be 0 or a positive number, got {args.cutoff}")
    return AnalysisOptions(rate=args.rate, cutoff=args.cutoff or None, units=args.units, scheme=args.scheme,
                           bone_override=parse_map_arguments(args.map) or None, height=args.height,
                           frames=parse_frames(args.frames), map_where_present=args.command in ("rank", "batch"))


def parse_frames(text: str | None) -> tuple | None:
    """``--frames A-B`` as ``(A, B)``: whole numbers, 1 <= A < B (checked against each clip as it is read)."""
    if text is None:
        return None
    first, sep, last = text.partition("-")
    try:
        frames = int(first), int(last)
    except ValueError:
        frames = None
    if not sep or frames is None or not 1 <= frames[0] < frames[1]:
        raise UsageError(f"--frames takes A-B, two frame numbers 1 <= A < B, got {quote(text)}")
    return frames


def preset(args):
    """The one character of a command that reads clips (``--preset``, ``--mass``)."""
    chosen = load_preset(args.preset)
    return replace(chosen, mass=args.mass) if args.mass is not None else chosen


def preset_files(names) -> list:
    """The files of the presets ``names`` (names or paths): inputs a command must never overwrite."""
    return [preset_file(name) for name in names]


def goal_offset(text: str) -> np.ndarray:
    """``--goal-offset X,Y,Z`` as ``(3,)`` m, refused unless it is three finite numbers that keep G on
    the floor (the engine's check, before anything is read)."""
    from .engine.placement import check_goal_offset

    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise UsageError(f"--goal-offset takes three numbers X,Y,Z in metres, got {quote(text)}") from None
    if values.shape != (3,) or not np.isfinite(values).all():
        raise UsageError(f"--goal-offset takes three finite numbers X,Y,Z in metres, got {quote(text)}")
    try:
        check_goal_offset(values)
    except ValueError as error:
        raise UsageError(str(error)) from None
    return values


def _strengths(items, what: str) -> dict:
    values = {}
    for item in items or []:
        part, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"{what} takes PART=VALUE, got {quote(item)}")
        if part not in PART_NAMES:
            raise UsageError(f"unknown part {quote(part)} in {what} (parts: {', '.join(PART_NAMES)})")
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"{what} {part} must be a number, got {quote(value)}") from None
        values[part] = bounded(number, STRENGTH, f"{what} {part}")
    return values


def characters(args) -> dict:
    """Presets by name (default: the paper's three), plus a 'custom' character when --cm/--cb are given."""
    presets = {}
    for name in args.preset_list or list(PAPER_PRESETS):
        chosen = load_preset(name)
        if args.mass is not None:
            chosen = replace(chosen, mass=args.mass)
        presets[chosen.name] = chosen
    cm, cb = _strengths(args.cm, "--cm"), _strengths(args.cb, "--cb")
    if cm or cb:
        base = presets.get("standard") or load_preset("standard")
        presets["custom"] = base.with_strengths(cm, cb)
    return presets


def output_path(path: str, suffix: str, what: str) -> Path:
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise UsageError(f"{what} must name a {suffix} file, got {path}")
    return path


def target_of(args):
    """The run's character rig, as ``blender.headless.Target`` (None: the capture's own skeleton)."""
    from .blender.headless import Target

    if args.target is None and args.target_bvh is None and args.target_body is None:
        if args.target_map:
            raise UsageError("--target-map needs --target, --target-bvh or --target-body")
        return None
    override = parse_map_arguments(args.target_map) or None
    if args.target_bvh is not None:
        return Target(bvh=Path(args.target_bvh), override=override)
    if args.target_body is not None:
        load_preset(args.target_body)  # a name or file that is not a preset is refused now
        return Target(body=args.target_body, override=override)
    path, sep, name = args.target.rpartition(":")
    if not sep or not path.lower().endswith(".blend") or not name:
        raise UsageError(f"--target takes FILE.blend:OBJECT (an armature in a .blend file), got {quote(args.target)}")
    return Target(blend=Path(path), object_name=name, override=override)
