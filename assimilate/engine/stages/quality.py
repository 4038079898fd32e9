"""Quality of a generated motion, as an animator would check it (all documented in docs/MODEL.md).

- goal error: root distance (cm) and largest segment rotation difference (degrees) at the end;
- junction jump: the change of joint angular velocity at every state where pieces meet, over the
  source's own 95th percentile of that change (1 = as abrupt as the capture gets): the largest,
  and each junction's (keyed by its state in M_T), so that one can see which junction pops;
- foot skate: horizontal slide of planted sole points, cm per state at the working rate;
- penetration: deepest sole point below its planted height above the floor (cm);
- residual: peak and RMS of the root force no ground contact explains (N);
- range of motion: per part, the range of each joint axis (rotation vector about the mean pose)
  summed over the part's segments and axes, in degrees.
"""
from __future__ import annotations

import numpy as np

from ..body import Body
from ..dynamics import Dynamics
from ..motion import Motion
from ..parts import PART_NAMES
from ..rotations import quat_conjugate, quat_mean, quat_multiply, quat_to_rotvec
from .transitions import velocity_jumps


def range_of_motion(body: Body, motion: Motion) -> dict:
    """``{part: degrees}``: per joint axis range about the mean pose, summed over the part."""
    mean = quat_mean(motion.rotation)
    deviation = np.degrees(quat_to_rotvec(quat_multiply(quat_conjugate(mean), motion.rotation)))
    spread = np.ptp(deviation, axis=0).sum(axis=-1)  # (B,)
    return {p: float(spread[body.segments_of(p)].sum()) for p in PART_NAMES}


def quality(body: Body, dyn: Dynamics, motion: Motion, goal: Motion, junctions, source_jump_p95: float) -> dict:
    """The quality figures of ``motion`` (its dynamics ``dyn`` held still at both ends)."""
    inner = slice(1, -1)  # dyn covers the motion with its ends repeated
    root_error = np.linalg.norm(motion.root_position[-1] - goal.root_position[0])
    relative = quat_multiply(quat_conjugate(goal.rotation[0]), motion.rotation[-1])
    joint_error = np.degrees(np.linalg.norm(quat_to_rotvec(relative), axis=-1).max())
    jumps = velocity_jumps(dyn)[inner]
    scale = max(source_jump_p95, 1e-12)
    at_junctions = {int(j): float(jumps[j]) / scale for j in junctions}
    soles = dyn.soles[inner]
    planted = dyn.planted[inner]
    both = planted[1:] & planted[:-1]
    slide = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1)
    model = dyn.contact_model
    depth = model.depth(soles)
    residual = np.linalg.norm(dyn.residual_force[inner], axis=-1)
    return {
        "goal_root_error_cm": float(100 * root_error),
        "goal_joint_error_deg": float(joint_error),
        "junction_jump_ratio": max(at_junctions.values()),
        "junction_jump_ratios": {str(j): ratio for j, ratio in at_junctions.items()},  # state of M_T -> ratio
        "foot_skate_cm_per_frame": float(100 * slide[both].mean()) if both.any() else 0.0,
        "penetration_cm": float(100 * max(depth.max(), 0.0)),
        "residual_force_peak_N": float(residual.max()),
        "residual_force_rms_N": float(np.sqrt(np.mean(residual ** 2))),
    }
