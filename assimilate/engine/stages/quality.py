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
from ..contact import ContactModel
from ..dynamics import Dynamics
from ..motion import Motion
from ..parts import PART_NAMES
from ..report import CaptureQuality, Quality, SoleHeight
from ..rotations import quat_conjugate, quat_mean, quat_multiply, quat_to_rotvec
from .transitions import velocity_jumps

STANDING_SPEED = 0.3  # m/s: a planted sole point slower than this stands (as contact.calibrate's slow samples)


def range_of_motion(body: Body, motion: Motion) -> dict:
    """``{part: degrees}``: per joint axis range about the mean pose, summed over the part."""
    mean = quat_mean(motion.rotation)
    deviation = np.degrees(quat_to_rotvec(quat_multiply(quat_conjugate(mean), motion.rotation)))
    spread = np.ptp(deviation, axis=0).sum(axis=-1)  # (B,)
    return {p: float(spread[body.segments_of(p)].sum()) for p in PART_NAMES}


def quality(body: Body, dyn: Dynamics, motion: Motion, goal: Motion, junctions, source_jump_p95: float) -> Quality:
    """The quality figures of ``motion`` (its dynamics ``dyn`` held still at both ends)."""
    inner = slice(1, -1)  # dyn covers the motion with its ends repeated
    root_error = np.linalg.norm(motion.root_position[-1] - goal.root_position[0])
    relative = quat_multiply(quat_conjugate(goal.rotation[0]), motion.rotation[-1])
    joint_error = np.degrees(np.linalg.norm(quat_to_rotvec(relative), axis=-1).max())
    jumps = velocity_jumps(dyn)[inner]
    scale = max(source_jump_p95, 1e-12)
    at_junctions = {int(j): float(jumps[j]) / scale for j in junctions}
    contact = contact_figures(dyn, inner)
    return Quality(
        goal_root_error_cm=float(100 * root_error),
        goal_joint_error_deg=float(joint_error),
        junction_jump_ratio=max(at_junctions.values()),
        junction_jump_ratios={str(j): ratio for j, ratio in at_junctions.items()},  # state of M_T -> ratio
        planted_sole_height_cm=planted_sole_height(dyn.contact_model, dyn.soles[inner], dyn.planted[inner], motion.dt),
        **contact.to_json(),
    )


def contact_figures(dyn: Dynamics, states: slice) -> CaptureQuality:
    """Foot skate, penetration and residual force of the states ``states`` of ``dyn``: a result's, or
    (:func:`engine.run.run_clip`) the capture's own over the states it reuses, M_R, which the
    report sets beside each result's."""
    soles, planted = dyn.soles[states], dyn.planted[states]
    residual = np.linalg.norm(dyn.residual_force[states], axis=-1)
    return CaptureQuality(foot_skate_cm_per_frame=foot_skate(soles, planted),
                          penetration_cm=float(100 * max(dyn.contact_model.depth(soles).max(), 0.0)),
                          residual_force_peak_N=float(residual.max()),
                          residual_force_rms_N=float(np.sqrt(np.mean(residual ** 2))))


def foot_skate(soles: np.ndarray, planted: np.ndarray) -> float:
    """cm per state: the mean horizontal slide of sole points ``soles (T, 2, 3, 3)`` planted in two
    states running (``planted (T, 2, 3)``); 0 when none is."""
    both = planted[1:] & planted[:-1]
    slide = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1)
    return float(100 * slide[both].mean()) if both.any() else 0.0


def planted_sole_height(contact: ContactModel, soles: np.ndarray, planted: np.ndarray, dt: float) -> SoleHeight:
    """The median, least and greatest height (cm) over the states where a foot stands (a planted sole
    point of it slower than :data:`STANDING_SPEED`, up and down too: not a foot coming down or lifting
    off, which the contacts' hysteresis still counts): how high the foot's lowest sole point stands
    above the floor, less that point's planted height (``contact.clearance``: on a character rig its
    height when the foot stands as at rest, :func:`contact.rest_clearance`; on a capture's own
    skeleton as the capture plants it); < 0 below the floor, 0 standing as planted. None values
    when no foot ever stands."""
    height = soles[..., 2] - contact.floor_height(soles[..., :2]) - contact.clearance  # (T, 2, 3)
    speed = np.linalg.norm(np.gradient(soles, dt, axis=0), axis=-1) if len(soles) > 1 else np.zeros(planted.shape)
    standing = (planted & (speed < STANDING_SPEED)).any(axis=-1)  # (T, 2)
    lowest = height.min(axis=-1)[standing]
    if not lowest.size:
        return SoleHeight(None, None, None)
    return SoleHeight(float(100 * np.median(lowest)), float(100 * lowest.min()), float(100 * lowest.max()))
