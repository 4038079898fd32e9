"""A run's report (:class:`report.Report`) as text for people: the command line's lines, the
panel's last-run box and the batch's summary table all come from here."""
from __future__ import annotations

from dataclasses import dataclass

from .parts import AXIAL_PARTS, LIMB_PARTS
from .report import Adaptation, CaptureQuality, Quality, Report


def adaptation_lines(summary: Adaptation) -> list:
    """What adapt chose, as short lines: the objective, then each part's amplitude (1 = as M_T moves
    it; "left/right" where the sides differ) by trunk, arms and legs, and the root's bob and surge."""
    a = summary.amplitude

    def limb(part: str) -> str:
        left, right = f"{a[part + '_l']:.2f}", f"{a[part + '_r']:.2f}"
        return f"{part} {left}" if left == right else f"{part} {left}/{right}"

    arms = LIMB_PARTS[:3]  # upperarm, forearm, hand; then thigh, calf, foot
    return [f"objective {summary.objective_before:.3f} -> {summary.objective_after:.3f}",
            "trunk " + ", ".join(f"{p} {a[p]:.2f}" for p in AXIAL_PARTS),
            "arms " + ", ".join(limb(p) for p in arms),
            "legs " + ", ".join(limb(p) for p in LIMB_PARTS if p not in arms),
            f"root bob {summary.bob:.2f}, surge {summary.surge:.2f}"]


def quality_line(q: Quality) -> str:
    """One character's quality figures in a line."""
    sole = q.planted_sole_height_cm
    standing = (f", standing feet {sole.median:+.1f} cm ({sole.min:+.1f} to {sole.max:+.1f})"
                if sole.median is not None else "")
    return (f"goal {q.goal_root_error_cm:.2f} cm / {q.goal_joint_error_deg:.2f} deg, junction jump "
            f"{q.junction_jump_ratio:.2f} x source p95, skate {q.foot_skate_cm_per_frame:.2f} cm/state, penetration "
            f"{q.penetration_cm:.1f} cm{standing}, residual peak {q.residual_force_peak_N:.0f} N, rms "
            f"{q.residual_force_rms_N:.0f} N")


def command_lines(report: Report) -> list:
    """``[(label, text)]``: what the ``run`` command prints about a run, a line each."""
    ident, lengths, seconds, placement = report.identify, report.lengths, report.seconds, report.placement
    lines = []
    if report.retarget is not None:
        r = report.retarget
        stride = f"{r.stride_ratio:.2f}" if r.stride_ratio is not None else "n/a"
        lines.append(("retarget", f"onto {r.target} ({r.found_by}{', baked onto its controls' if r.baked_onto_controls else ''}): "
                                  f"legs {r.leg_length_ratio:.2f} x the capture's, stride {stride} x"))
    lines.append(("placement", f"the source bent {placement.bend_deg:.1f} deg toward G: its path passes "
                               f"{placement.goal_distance_m.bent:.2f} m from G ({placement.goal_distance_m.straight:.2f} m unbent)"))
    lines.append(("identify", f"S* = frame {ident.s_star:.0f}, S** = frame {ident.s_star_star:.0f}: "
                              f"M_R {lengths.M_R} states of the source's {lengths.M_S}"))
    if report.search is not None:
        search = report.search
        lines.append(("complement", f"M_C0 {lengths.M_C0} states, M_C1 {lengths.M_C1} states (expanded "
                                    f"{search.expanded[0]} + {search.expanded[1]} nodes; gap cost "
                                    + ", ".join(f"{b:.3g} -> {a:.3g}" for b, a in
                                                zip(search.gap_cost_before, search.gap_cost_after)) + ")"))
    if report.costs is not None:
        lines.append(("compose", f"M_T {lengths.M_T} states; h/g {report.costs.h_over_g:.3f}"))
    if seconds is not None and seconds.adapt is not None:
        lines.append(("seconds", f"identify {seconds.identify:.3f}, complement {seconds.complement:.3f}, compose "
                                 f"{seconds.compose:.4f} (the paper: about 10 s for these three); adapt "
                                 + ", ".join(f"{k} {v:.3f}" for k, v in seconds.adapt.items())
                                 + " (the paper: about 30 s each)"))
    lines += [("quality", f"{name:15s} {quality_line(q)}") for name, q in report.quality.items()]
    lines += [("adapt", f"{name:15s} " + "; ".join(adaptation_lines(a))) for name, a in report.adaptation.items()]
    lines += [("note", note) for note in report.notes]
    return lines


@dataclass(frozen=True)
class PanelLine:
    """A line of the panel's last-run box: plain words, an icon, and the paper's symbols for what it
    names (drawn after the words in small print); ``worse`` marks a figure worse than the capture's."""

    text: str
    icon: str = "NONE"
    symbols: str = ""
    worse: bool = False


def _figure(what: str, value: float, capture: float | None, unit: str, digits: int) -> PanelLine:
    """A result's figure beside the capture's own, marked where it is worse (as rounded for reading)."""
    shown, own = round(value, digits), None if capture is None else round(capture, digits)
    worse = own is not None and shown > own
    text = f"    {what} {shown:.{digits}f} {unit}" + ("" if own is None else f" (capture {own:.{digits}f})")
    return PanelLine(text, "ERROR" if worse else "NONE", worse=worse)


def quality_panel_lines(name: str, q: Quality, capture: CaptureQuality | None) -> list:
    """One character's result: the goal reached, then foot skate, penetration, junction jumps and
    residual force, each beside the capture's own figure and marked where it is worse."""
    jump = round(q.junction_jump_ratio, 2)
    lines = [PanelLine(f"{name}: reaches the goal within {q.goal_root_error_cm:.1f} cm and "
                       f"{q.goal_joint_error_deg:.1f} degrees", "USER"),
             _figure("foot skate", q.foot_skate_cm_per_frame, capture and capture.foot_skate_cm_per_frame,
                     "cm a state", 2),
             _figure("feet below the floor", q.penetration_cm, capture and capture.penetration_cm, "cm", 1),
             PanelLine(f"    largest jump where pieces join {jump:.2f} x the capture's own", "ERROR" if jump > 1 else "NONE",
                       "junction jump / source p95", worse=jump > 1),
             _figure("unexplained force", q.residual_force_rms_N, capture and capture.residual_force_rms_N,
                     "N rms", 0)]
    return lines


def panel_lines(report: Report) -> list:
    """The panel's last-run box as :class:`PanelLine`: plain words with whole frame numbers (the
    capture's frames it reuses; where the timeline markers are), the pieces, each character's
    quality beside the capture's own, what adapt chose for it, and the notes."""
    ident, lengths = report.identify, report.lengths
    lines = [PanelLine(f"Reused frames {round(ident.s_star)}-{round(ident.s_star_star)} of the capture "
                       f"({lengths.M_R} of its {lengths.M_S} states)", "ACTION", "S*, S**, M_R")]
    markers = report.markers or {}
    if {"S*", "S**", "G"} <= set(markers):
        lines.append(PanelLine(f"In the result: they play at frames {markers['S*']}-{markers['S**']}, the goal at "
                               f"frame {markers['G']}", "MARKER_HLT", "markers S*, S**, G"))
    if lengths.M_T is not None:
        lines.append(PanelLine(f"Way in {lengths.M_C0} states, way out {lengths.M_C1}, whole motion {lengths.M_T}",
                               "NONE", "M_C0, M_C1, M_T"))
    if report.retarget is not None:
        r = report.retarget
        lines.append(PanelLine(f"On {r.target}: legs {r.leg_length_ratio:.2f} x the capture's"
                               + (f", stride {r.stride_ratio:.2f} x" if r.stride_ratio is not None else ""),
                               "ARMATURE_DATA"))
    for name, q in report.quality.items():
        lines += quality_panel_lines(name, q, report.capture)
    for name, summary in report.adaptation.items():
        first, *rest = adaptation_lines(summary)
        lines.append(PanelLine(f"What adapt chose for {name}: {first}", "MOD_ARMATURE", "adapt"))
        lines += [PanelLine(f"    {line}") for line in rest]
    lines += [PanelLine(note, "ERROR") for note in report.notes]
    return lines


SUMMARY_COLUMNS = ("clip", "status", "S*", "S**", "M_R", "M_C0", "M_C1", "M_T", "h_over_g", "characters",
                   "goal_error_cm_max", "error")


def summary_row(clip: str, status: str, report: Report | None, error: str = "") -> list:
    """The batch's summary row of one clip (:data:`SUMMARY_COLUMNS`; blank where it has no report)."""
    def fmt(x):
        return "" if x is None else (f"{x:.6g}" if isinstance(x, float) else str(x))

    if report is None:
        return [clip, status] + [""] * (len(SUMMARY_COLUMNS) - 3) + [error]
    ident, lengths = report.identify, report.lengths
    goal = max((q.goal_root_error_cm for q in report.quality.values()), default=None)
    return [clip, status, fmt(ident.s_star), fmt(ident.s_star_star), fmt(lengths.M_R), fmt(lengths.M_C0),
            fmt(lengths.M_C1), fmt(lengths.M_T), fmt(report.costs.h_over_g if report.costs else None),
            ",".join(report.quality), fmt(goal), error]


def operator_summary(report: Report, stage: str, character: str, seconds: float) -> str:
    """The one line a stage button reports: S* and S**, the pieces' lengths, h/g, the panel
    character's goal error, and how many Actions it wrote in how long."""
    ident, lengths = report.identify, report.lengths
    parts = [f"{stage.capitalize()}: S* {ident.s_star:.0f}, S** {ident.s_star_star:.0f}",
             ", ".join(f"{k} {getattr(lengths, k)}" for k in ("M_R", "M_C0", "M_C1", "M_T")
                       if getattr(lengths, k) is not None)]
    if report.costs is not None:
        parts.append(f"h/g {report.costs.h_over_g:.3f}")
    if character in report.quality:
        q = report.quality[character]
        parts.append(f"goal error {q.goal_root_error_cm:.2f} cm / {q.goal_joint_error_deg:.2f} deg")
    parts.append(f"{len(set((report.actions or {}).values()))} action(s) in {seconds:.2f} s")
    return "; ".join(parts)
