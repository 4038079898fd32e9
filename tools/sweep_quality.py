"""Quality over many runs: every clip of a folder x several goals x several characters, through
the engine's stages as `run` does them (needs bpy: run with a blender-* env's Python).

    .venv/blender-5.2/bin/python tools/sweep_quality.py [FOLDER ...] [--goal X,Y,Z ...] [--preset NAME ...]
        [--start first|rest]

Defaults: the clips of ../shared/mocap (cmu and accad) and data/mocap/cmu, goals 1, 2 and 4 m
ahead, 2 m ahead and 1 m to the right, 1.5 m ahead and 1.5 m to the left, and all shipped
presets, I each clip's first frame (or, with ``--start rest``, the rest pose). A line per run (a
goal the source cannot get near is refused, as `run` refuses it):
the largest junction jump of M_T and of any character (over the source's 95th percentile), the
deepest sole point of the complements below its planted height (cm), the largest foot skate
(cm per state) and penetration (cm) of any character, the standard character's RMS residual
force over the whole motion (and its peak: a junction where the root changes pace at once) and
over the complements' states (N: what no contact explains, so what holds a body up that nothing
bears), the complements' lengths and how far their root goes
below the lower of their ends (cm: a lunge), how far the largest residual force peak of any
character rises over M_T's (N), and the most any character bends a knee that M_T has planted and straight (within
``legs.STRAIGHT_KNEE``; degrees). The last line is JSON:
the worst of each over all runs, and ``junction_over_m_t``, the largest ratio of a character's junction jump to
what adapt allows there (the limit, or M_T's own where M_T's is larger; <= 1 means no pop).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from assimilate.blender.bvh import new_empty_scene  # noqa: E402
from assimilate.blender.clips import clip_of, import_clip  # noqa: E402
from assimilate.engine.errors import StageError  # noqa: E402
from assimilate.engine.kinematics import forward_kinematics  # noqa: E402
from assimilate.engine.parts import list_presets, load_preset  # noqa: E402
from assimilate.engine.run import RunRequest, StateChoice, run_clip  # noqa: E402
from assimilate.engine.stages.legs import STRAIGHT_KNEE, ik_flexion, legs_of, sole_depth  # noqa: E402
from assimilate.engine.stages.transitions import Evaluator, hold_ends  # noqa: E402

FOLDERS = (REPO.parent / "shared" / "mocap" / "cmu", REPO.parent / "shared" / "mocap" / "accad", REPO / "data" / "mocap" / "cmu")
GOALS = ("0,1,0", "0,2,0", "0,4,0", "1,2,0", "-1.5,1.5,0")


def sweep_clip(path: Path, goals, presets: list, out=sys.stdout, rest: bool = False) -> list:
    """The runs of one clip: a dict of figures per goal the source can reach (from its first frame,
    or with ``rest`` from the rest pose)."""
    new_empty_scene()
    obj = import_clip(path)
    clip = clip_of(obj, obj.animation_data.action)
    presets = {"standard": load_preset("standard")} | {name: load_preset(name) for name in presets if name != "standard"}
    runs = []
    for text in goals:
        offset = tuple(float(v) for v in text.split(","))
        try:
            result = run_clip(RunRequest(clip, StateChoice(rest=rest), goal_offset=offset, characters=presets))
        except StageError as error:
            print(f"{path.name:36s} {text:>11s}  refused: {error}", file=out)
            continue
        body, generation, characters = result.analysis.body, result.generation, result.bodies
        quality = {name: q.to_json() for name, q in generation.report.quality.items()}
        composition = generation.composition
        motion = composition.motion
        s_star, after = composition.reused
        depth = sole_depth(body, generation.contact, motion).max(axis=1)  # (T,) m
        inserted = np.r_[1:s_star, after:motion.state_count - 1]
        dyn = Evaluator(body, generation.contact).dynamics(hold_ends(motion))
        residual = np.linalg.norm(dyn.residual_force[1:-1], axis=-1)  # (T,) N
        z = motion.root_position[:, 2]
        gaps = [(a, b) for a, b in ((0, s_star), (after - 1, motion.state_count - 1)) if b > a + 1]  # their ends
        allowed = {j: max(1.0, r) for j, r in quality["standard"]["junction_jump_ratios"].items()}
        quat, frames, position = forward_kinematics(body, motion)
        legs = legs_of(body, frames, position)
        knee = ik_flexion(body, legs, quat, position)  # M_T's, per leg (T,) rad
        straight = {leg.side: dyn.planted[1:-1, leg.side].any(axis=-1) & (knee[leg.side] < STRAIGHT_KNEE) for leg in legs}
        bent_more = 0.0  # deg: the most a character bends a knee that M_T has planted and straight
        for name, adapted in generation.adapted.items():
            quat, _, position = forward_kinematics(characters[name], adapted)
            for side, flexion in ik_flexion(characters[name], legs, quat, position).items():
                if straight[side].any():
                    bent_more = max(bent_more, float(np.degrees((flexion - knee[side])[straight[side]].max())))
        run = {"clip": path.name, "goal": text,
               "m_t_junction": quality["standard"]["junction_jump_ratio"],
               "junction": max(q["junction_jump_ratio"] for q in quality.values()),
               "junction_over_m_t": max(r / allowed[j] for q in quality.values()
                                        for j, r in q["junction_jump_ratios"].items()),
               "complement_depth_cm": float(100 * depth[inserted].max()) if inserted.size else 0.0,
               "skate_cm": max(q["foot_skate_cm_per_frame"] for q in quality.values()),
               "penetration_cm": max(q["penetration_cm"] for q in quality.values()),
               "residual_rms_N": quality["standard"]["residual_force_rms_N"],
               "residual_peak_N": quality["standard"]["residual_force_peak_N"],
               "characters_residual_peak_rise_N": max((q["residual_force_peak_N"] - quality["standard"]["residual_force_peak_N"]
                                                       for name, q in quality.items() if name != "standard"), default=0.0),
               "straight_knee_bent_deg": bent_more,
               "complement_residual_rms_N": float(np.sqrt(np.mean(residual[inserted] ** 2))) if inserted.size else 0.0,
               "complement_states": [gap.states.state_count for gap in generation.complements],
               "complement_dip_cm": float(100 * max((min(z[a], z[b]) - z[a + 1:b].min() for a, b in gaps), default=0.0))}
        runs.append(run)
        print(f"{path.name:36s} {text:>11s}  junction M_T {run['m_t_junction']:.2f}, characters {run['junction']:.2f} "
              f"({run['junction_over_m_t']:.2f} of allowed); complement depth {run['complement_depth_cm']:.1f} cm; "
              f"skate {run['skate_cm']:.2f} cm/state; penetration {run['penetration_cm']:.1f} cm; residual RMS "
              f"{run['residual_rms_N']:.0f} N (peak {run['residual_peak_N']:.0f} N), complements' "
              f"{run['complement_residual_rms_N']:.0f} N "
              f"({'+'.join(map(str, run['complement_states']))} states), the root {run['complement_dip_cm']:.1f} cm "
              f"below their ends; characters' residual peak {run['characters_residual_peak_rise_N']:+.0f} N on M_T's, straight "
              f"knees bent {run['straight_knee_bent_deg']:.1f} deg", file=out)
    return runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="*", type=Path, default=[f for f in FOLDERS if f.is_dir()])
    parser.add_argument("--goal", action="append", default=None, help="X,Y,Z (m, as run's --goal-offset)")
    parser.add_argument("--preset", action="append", default=None, help="a shipped preset (default: all)")
    parser.add_argument("--start", choices=("first", "rest"), default="first", help="I: each clip's first frame, or the rest pose")
    args = parser.parse_args(argv)
    presets = args.preset or list_presets()
    runs, seen = [], set()
    for folder in args.folders:
        for path in sorted(folder.glob("*.bvh")):
            if path.name not in seen:  # the bundled clips are also in ../shared/mocap
                seen.add(path.name)
                runs += sweep_clip(path, args.goal or GOALS, presets, rest=args.start == "rest")
    worst = {key: max((r[key] for r in runs), default=0.0)
             for key in ("m_t_junction", "junction", "junction_over_m_t", "complement_depth_cm", "skate_cm",
                         "penetration_cm", "residual_rms_N", "residual_peak_N", "complement_residual_rms_N",
                         "complement_dip_cm", "characters_residual_peak_rise_N", "straight_knee_bent_deg")}
    print(json.dumps({"runs": len(runs), "presets": len(presets), "worst": worst}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
