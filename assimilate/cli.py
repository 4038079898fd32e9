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
import contextlib
import io
import sys
from pathlib import Path

import numpy as np

from .engine.mapping import parse_map_arguments
from .engine.messages import one_line, quote
from .engine.outputs import OutputPlan, json_text
from .engine.parts import HEIGHT_M, MASS_KG, list_presets, load_preset, preset_file

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIP = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
STOPPED = 130  # the exit code of a command stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report it)


class UsageError(Exception):
    """A problem with the user's input: reported in one line, exit code 2."""


def _require_bpy():
    try:
        import bpy  # noqa: F401
    except ImportError:
        raise UsageError("this command needs Blender's Python module 'bpy': run it with the Python of a "
                         "test env (python3 tools/testenv.py python blender-5.2) or pip install bpy") from None


def _add_clip_options(parser: argparse.ArgumentParser, many: bool = False) -> None:
    if many:
        parser.add_argument("--preset", dest="preset_list", action="append", default=None, metavar="NAME|FILE",
                            help="a character: preset name from presets/ or a JSON file (repeatable; default: "
                                 "standard, strong-muscles and weak-segments)")
        parser.set_defaults(preset="standard")
    else:
        parser.add_argument("--preset", default="standard",
                            help="preset name from presets/ or a JSON file (default: standard)")
    parser.add_argument("--rate", type=float, default=30.0, help="working state rate in Hz (default: 30)")
    parser.add_argument("--cutoff", type=float, default=6.0, help="low-pass filter cut-off in Hz, 0 = off (default: 6)")
    parser.add_argument("--units", default="auto", help="units of the file: auto, m, cm, mm, in, ft, dm or cmu "
                        "(CMU units, 0.056444 m; default: auto, from the figure's height)")
    parser.add_argument("--scheme", default=None, help="bone naming scheme (default: detected)")
    parser.add_argument("--map", action="append", default=[], metavar="PART=BONE",
                        help="map a bone onto a part, overriding the detected scheme (repeatable)")
    parser.add_argument("--height", type=float, default=None, help="scale the figure to this height in m")
    parser.add_argument("--mass", type=float, default=None, help="total body mass in kg (default: the preset's)")
    parser.add_argument("--frames", default=None, metavar="A-B",
                        help="use only frames A to B of each clip read (1-based, inclusive; default: all)")


def _options(args):
    from .blender.clips import AnalysisOptions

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
                           frames=_parse_frames(args.frames), map_where_present=args.command in ("rank", "batch"))


def _parse_frames(text: str | None) -> tuple | None:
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


def _preset(args):
    from dataclasses import replace

    preset = load_preset(args.preset)
    return replace(preset, mass=args.mass) if args.mass is not None else preset


def preset_files(names) -> list:
    """The files of the presets ``names`` (names or paths): inputs a command must never overwrite."""
    return [preset_file(name) for name in names]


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
          f"by {s['mapping']} (units {s['units']})", file=out)
    print(f"ground     mean vertical reaction {s['mean_vertical_grf_over_weight']:.3f} x body weight; "
          f"a foot on the ground in {100 * s['contact_share']:.0f}% of states", file=out)
    print(f"residual   force peak {s['residual_force_peak_N']:.0f} N, rms {s['residual_force_rms_N']:.0f} N; "
          f"torque peak {s['residual_torque_peak_Nm']:.0f} N m, rms {s['residual_torque_rms_Nm']:.0f} N m "
          "(what no ground contact explains)", file=out)
    print(f"h / g      {s['h_over_g']:.3f} over the clip (median per transition {s['h_over_g_median']:.3f}); "
          f"h > g in {100 * s['share_h_above_g']:.1f}% of transitions (the paper found about 0.5)", file=out)


def command_dynamics(args) -> int:
    plan = OutputPlan()
    plan.read(args.clip, *preset_files([args.preset]))
    out = plan.write(_output_path(args.out, ".npz", "--out"), "--out")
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


PAPER_PRESETS = ("standard", "strong-muscles", "weak-segments")


def _parse_goal_offset(text: str) -> np.ndarray:
    """``--goal-offset X,Y,Z`` as ``(3,)`` m, refused (UsageError) unless it is three finite numbers
    that keep G on the floor (the engine's check, before anything is read)."""
    from .engine.stages.experiment import check_goal_offset  # here: the stages import scipy (about 1 s)

    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise UsageError(f"--goal-offset takes three numbers X,Y,Z in metres, got '{text}'") from None
    if values.shape != (3,) or not np.isfinite(values).all():
        raise UsageError(f"--goal-offset takes three finite numbers X,Y,Z in metres, got '{text}'")
    try:
        check_goal_offset(values)
    except ValueError as error:
        raise UsageError(str(error)) from None
    return values


def _parse_strengths(items, what: str) -> dict:
    from .engine.parts import PART_NAMES, STRENGTH, bounded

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


def _characters(args) -> dict:
    """Presets by name, plus a 'custom' character when --cm/--cb are given."""
    names = args.preset_list or list(PAPER_PRESETS)
    presets = {}
    for name in names:
        preset = load_preset(name)
        if args.mass is not None:
            from dataclasses import replace

            preset = replace(preset, mass=args.mass)
        presets[preset.name] = preset
    cm, cb = _parse_strengths(args.cm, "--cm"), _parse_strengths(args.cb, "--cb")
    if cm or cb:
        base = presets.get("standard") or load_preset("standard")
        presets["custom"] = base.with_strengths(cm, cb)
    return presets


def _output_path(path: str, suffix: str, what: str) -> Path:
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise UsageError(f"{what} must name a {suffix} file, got {path}")
    return path


def bvh_outputs(bvh_path: Path, characters) -> dict:
    """``{character: .bvh path}``: ``bvh_path`` for one character, ``STEM-NAME.bvh`` for several."""
    names = list(characters)
    if len(names) == 1:
        return {names[0]: bvh_path}
    return {name: bvh_path.with_name(f"{bvh_path.stem}-{name}.bvh") for name in names}


def plan_run_outputs(plan: OutputPlan, out: Path, report: Path, bvh_paths: dict) -> None:
    """Add a run's outputs to ``plan``: the .blend, the report and each character's BVH."""
    plan.write(out, "--out")
    plan.write(report, "the report")
    for name, path in bvh_paths.items():
        plan.write(path, f"the BVH of {name}")


def command_run(args) -> int:
    # Everything the user gave is checked before anything is imported or written.
    offset = _parse_goal_offset(args.goal_offset)
    characters = _characters(args)
    if args.start not in (None, "rest"):
        raise UsageError(f"--start takes 'rest', got '{args.start}'")
    if (args.goal_clip is None) != (args.goal_frame is None):
        raise UsageError("--goal-clip and --goal-frame go together")
    options = _options(args)
    plan = OutputPlan()
    plan.read(args.source, args.start_clip, args.goal_clip, *preset_files(args.preset_list or PAPER_PRESETS))
    out = _output_path(args.out, ".blend", "--out")
    report_path = _output_path(args.report or str(out.with_suffix(".json")), ".json", "--report")
    bvh_paths = bvh_outputs(_output_path(args.bvh, ".bvh", "--bvh"), characters) if args.bvh else {}
    plan_run_outputs(plan, out, report_path, bvh_paths)
    plan.check()
    _require_bpy()
    import bpy

    from .blender import pipeline
    from .blender.bvh import new_empty_scene
    from .blender.clips import clip_options, import_clip

    source_path = Path(args.source)
    options = clip_options(source_path, options)
    new_empty_scene()
    obj = import_clip(source_path, options)
    source_action = obj.animation_data.action
    helpers = []  # armatures imported only to lend an action to the start or goal

    def action_of(path):
        other = import_clip(path, options, all_frames=True)
        if [b.name for b in other.data.bones] != [b.name for b in obj.data.bones]:
            raise UsageError(f"{path} has another skeleton than the source (the bone names differ)")
        helpers.append(other)
        return other.animation_data.action

    start = pipeline.StateChoice(rest=True) if args.start == "rest" else pipeline.StateChoice(
        action_of(args.start_clip) if args.start_clip else None, args.start_frame)
    goal_pose = pipeline.StateChoice(action_of(args.goal_clip), args.goal_frame) if args.goal_clip else None
    request = pipeline.StageRequest(start, tuple(offset), goal_pose, characters, args.search_budget, options)
    pipeline.assign(obj, source_action)
    run = pipeline.run_stages(obj, source_action, request)
    print_summary(source_path.name, run.analysis)
    for other in helpers:  # not part of the result
        data, action = other.data, other.animation_data.action
        bpy.data.objects.remove(other)
        bpy.data.armatures.remove(data)
        bpy.data.actions.remove(action)
    written = {label.split(" ", 1)[1]: action for label, action in run.actions.items() if label.startswith("adapt")}
    final = written.get("standard") or next(iter(written.values()))
    pipeline.assign(obj, final)
    run.report["source"]["clip"] = source_path.name
    save_outputs(plan, out, report_path, run.report, bvh_paths, obj, written, bpy.context.scene,
                 pipeline.last_frame(run))
    _print_run(run.report, out, report_path)
    return 0


def save_outputs(plan: OutputPlan, out: Path, report_path: Path, report: dict, bvh_paths: dict, obj, written,
                 scene, last) -> None:
    """Write the .blend, the report and each character's BVH (``bvh_paths``), all or nothing
    (``plan``): the report is refused before anything is written if it holds a non-finite number."""
    import bpy

    from .blender import pipeline
    from .blender.bvh import export_bvh

    text = json_text(report)
    with plan.writing() as writing:
        for name, path in bvh_paths.items():
            pipeline.assign(obj, written[name])
            export_bvh(obj, writing.temporary(path), scene.frame_start, last)
        pipeline.assign(obj, written.get("standard") or next(iter(written.values())))
        writing.text(report_path, text)
        with contextlib.redirect_stdout(io.StringIO()):  # Blender's "Info: Saved copy as ..." line
            bpy.ops.wm.save_as_mainfile(filepath=str(writing.temporary(out)), copy=True)


def _print_run(report: dict, out: Path, report_path: Path) -> None:
    from .engine.stages.adapt import summary_lines

    ident, lengths, seconds = report["identify"], report["lengths"], report["seconds"]
    placement = report["placement"]
    print(f"placement  the source bent {placement['bend_deg']:.1f} deg toward G: its path passes "
          f"{placement['goal_distance_m']['bent']:.2f} m from G ({placement['goal_distance_m']['straight']:.2f} m unbent)")
    print(f"identify   S* = frame {ident['s_star']:.0f}, S** = frame {ident['s_star_star']:.0f}: "
          f"M_R {lengths['M_R']} states of the source's {lengths['M_S']}")
    print(f"complement M_C0 {lengths['M_C0']} states, M_C1 {lengths['M_C1']} states "
          f"(expanded {report['search']['expanded'][0]} + {report['search']['expanded'][1]} nodes; gap cost "
          + ", ".join(f"{b:.3g} -> {a:.3g}" for b, a in zip(report["search"]["gap_cost_before"],
                                                        report["search"]["gap_cost_after"])) + ")")
    print(f"compose    M_T {lengths['M_T']} states; h/g {report['costs']['h_over_g']:.3f}")
    print(f"seconds    identify {seconds['identify']:.3f}, complement {seconds['complement']:.3f}, "
          f"compose {seconds['compose']:.4f} (the paper: about 10 s for these three); adapt "
          + ", ".join(f"{k} {v:.3f}" for k, v in seconds["adapt"].items()) + " (the paper: about 30 s each)")
    for name, q in report["quality"].items():
        print(f"quality    {name:15s} goal {q['goal_root_error_cm']:.2f} cm / {q['goal_joint_error_deg']:.2f} deg, "
              f"junction jump {q['junction_jump_ratio']:.2f} x source p95, skate {q['foot_skate_cm_per_frame']:.2f} "
              f"cm/state, penetration {q['penetration_cm']:.1f} cm, residual peak {q['residual_force_peak_N']:.0f} N, "
              f"rms {q['residual_force_rms_N']:.0f} N")
    for name, summary in report.get("adaptation", {}).items():
        print(f"adapt      {name:15s} " + "; ".join(summary_lines(summary)))
    for note in report.get("notes", []):
        print(f"note       {note}")
    print(f"wrote      {out} and {report_path}")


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
    run = commands.add_parser("run", help="the four stages on a source clip (default: the paper's experiment)")
    run.add_argument("--source", default=str(DEFAULT_CLIP), help="source clip (default: the bundled CMU 131_01)")
    run.add_argument("--start-frame", type=float, default=None, help="start state I: this frame of the source "
                     "(default: its first), or of --start-clip")
    run.add_argument("--start", default=None, help="'rest': start from the rest pose")
    run.add_argument("--start-clip", default=None, help="take I from a frame of this clip (same skeleton)")
    run.add_argument("--goal-offset", default="0,3,0", help="G = I moved by X,Y,Z metres (sideways to the right, "
                     "forward, up) relative to where I faces (default: 0,3,0 = 3 m ahead)")
    run.add_argument("--goal-clip", default=None, help="take G's pose from a frame of this clip (with --goal-frame)")
    run.add_argument("--goal-frame", type=float, default=None, help="the frame of --goal-clip")
    run.add_argument("--cm", action="append", default=[], metavar="PART=VALUE",
                     help="muscle strength of a part for an extra 'custom' character (repeatable)")
    run.add_argument("--cb", action="append", default=[], metavar="PART=VALUE",
                     help="segment strength of a part for the 'custom' character (repeatable)")
    run.add_argument("--out", default=str(REPO / "out" / "assimilate.blend"), help="the .blend to write")
    run.add_argument("--bvh", default=None, help="also write the final motion(s) with Blender's BVH exporter")
    run.add_argument("--report", default=None, help="the JSON report (default: next to --out)")
    run.add_argument("--search-budget", type=int, default=400, help="nodes the complement search may expand")
    _add_clip_options(run, many=True)
    run.set_defaults(handler=command_run)
    presets = commands.add_parser("presets", help="list the character presets")
    presets.set_defaults(handler=command_presets)
    from .batch import add_commands  # rank, batch: the motion library and batches of clips

    add_commands(commands)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (UsageError, ValueError, OSError) as error:
        print(f"assimilate: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: whatever was being written has been removed
        print("assimilate: stopped (nothing written)", file=sys.stderr)
        return STOPPED
