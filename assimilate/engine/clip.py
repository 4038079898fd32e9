"""A captured clip through the whole analysis: body, states, dynamics, costs, summary.

This is what the ``dynamics`` command and the stages start from. Pure numpy: the Blender layer
hands over a :class:`skeleton.Skeleton` and :class:`skeleton.SkeletonAnimation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import ArmatureBinding, Body, body_from_skeleton, detect_unit_scale
from .costs import TransitionCosts, transition_costs
from .dynamics import Dynamics, inverse_dynamics
from .mapping import map_bones
from .motion import Motion, MotionInfo, motion_from_animation
from .options import CUTOFF, STATE_RATE
from .parts import Preset
from .skeleton import Skeleton, SkeletonAnimation

G = 9.81


@dataclass(frozen=True)
class ClipAnalysis:
    """Everything known about one clip on one character."""

    body: Body
    binding: ArmatureBinding
    motion: Motion
    info: MotionInfo
    dynamics: Dynamics
    costs: TransitionCosts

    def summary(self) -> dict:
        """Headline figures: mass, mapping, ground reaction, residual, h/g."""
        dyn, costs, body = self.dynamics, self.costs, self.body
        weight = body.total_mass * G
        vertical = dyn.contact_force[..., 2].sum(axis=-1)
        residual = np.linalg.norm(dyn.residual_force, axis=-1)
        g, h = costs.g, costs.h
        moving = g > 1e-9 * max(float(g.max()), 1e-30)
        return {
            "body_mass_kg": body.total_mass,
            "segments": body.segment_count,
            "bones_mapped": sum(c != "link" for c in body.segment_class),
            "scheme": self.binding.scheme,
            "mapping": self.binding.bone_map.describe(),
            "units": self.binding.unit_name,
            "states": self.motion.state_count,
            "rate_hz": self.motion.rate,
            "dropped_leading_frames": self.info.dropped_leading_frames,
            "mean_vertical_grf_over_weight": float(vertical.mean() / weight),
            "contact_share": float(dyn.planted.any(axis=(-1, -2)).mean()),
            "residual_force_peak_N": float(residual.max()),
            "residual_force_rms_N": float(np.sqrt(np.mean(residual ** 2))),
            "residual_torque_peak_Nm": float(np.linalg.norm(dyn.residual_torque, axis=-1).max()),
            "residual_torque_rms_Nm": float(np.sqrt(np.mean(np.sum(dyn.residual_torque ** 2, axis=-1)))),
            "h_over_g": float(h.sum() / g.sum()) if g.sum() > 0 else float("nan"),
            "h_over_g_median": float(np.median(h[moving] / g[moving])) if moving.any() else float("nan"),
            "share_h_above_g": float(np.mean(h[moving] > g[moving])) if moving.any() else float("nan"),
        }

    def figure_height(self) -> float:
        """The figure's standing height (m): 95th percentile of its head top above the floor.

        Rest poses of captured skeletons are often not upright, so the clip is measured instead.
        """
        body, kin = self.body, self.dynamics.kinematics
        head = body.segment_class.index("head")
        top = kin.position[:, head] + np.einsum("tij,j->ti", kin.rotation[:, head], body.axis[head] * body.length[head])
        floor = self.dynamics.contact_model.floor_height(top[:, :2])
        return float(np.percentile(top[:, 2] - floor, 95))

    def arrays(self) -> dict:
        """The body and per-state results as named arrays (all SI, world frame unless said)."""
        body, dyn = self.body, self.dynamics
        kin = dyn.kinematics
        return {
            "segment_names": np.array(body.segment_names), "segment_part": np.array(body.host_part),
            "parents": body.parents, "joint_offset": body.joint_offset, "rest_rotation": body.rest_rotation,
            "mass": body.mass, "com": body.com, "inertia": body.inertia, "C_m": body.C_m, "C_b": body.C_b,
            "dt": np.float64(self.motion.dt), "source_frames": self.info.source_frames,
            "root_position": kin.position[:, 0], "root_velocity": kin.root_velocity,
            "root_acceleration": kin.root_acceleration, "rotation": kin.rotation, "position": kin.position,
            "com_position": kin.com_position, "com_acceleration": kin.com_acceleration,
            "angular_velocity": kin.angular_velocity, "angular_acceleration": kin.angular_acceleration,
            "contact_force": dyn.contact_force, "contact_point": dyn.contact_point, "planted": dyn.planted,
            "joint_force": dyn.joint_force, "joint_torque": dyn.joint_torque,
            "g_tau": self.costs.g_tau, "g_phi": self.costs.g_phi, "h_N": self.costs.h_N, "h_F": self.costs.h_F,
            **self.map_arrays(),
        }

    def map_arrays(self) -> dict:
        """The bone map, a row per mapped bone: ``map_bone``, ``map_class``, ``map_found_by``."""
        bone_map = self.binding.bone_map
        rows = [(bone, cls, bone_map.found_by[cls]) for cls, bones in bone_map.classes().items() for bone in bones]
        return {key: np.array([row[i] for row in rows]) for i, key in enumerate(("map_bone", "map_class",
                                                                                 "map_found_by"))}


def analyse_clip(skeleton: Skeleton, animation: SkeletonAnimation, preset: Preset, *, rate: float = STATE_RATE,
                 cutoff: float | None = CUTOFF, bone_override: dict | None = None, scheme: str | None = None,
                 unit_scale: float | None = None, height: float | None = None) -> ClipAnalysis:
    """Map the armature (once), tell its units, build the body, make the states and run the dynamics.

    Args:
        bone_override, scheme: as :func:`mapping.map_bones`.
        unit_scale: metres per armature unit; None detects it from the figure's standing height
            (:func:`body.detect_unit_scale`, the clip's most upright frame if its rest pose is not).
        height: scale the captured figure to this standing height (m); None keeps its own.
    """
    if rate <= 0 or not np.isfinite(rate):
        raise ValueError(f"the state rate must be a positive number, got {rate}")
    bone_map = map_bones(skeleton, scheme=scheme, override=bone_override)
    unit_name = "given"
    if unit_scale is None:
        unit_scale, unit_name = detect_unit_scale(skeleton, bone_map, animation)
    analysis = _analyse(skeleton, animation, bone_map, preset, rate, cutoff, unit_scale, unit_name)
    if height is None:
        return analysis
    scale = height / analysis.figure_height()
    return _analyse(skeleton, animation, bone_map, preset, rate, cutoff, unit_scale * scale, "given")


def _analyse(skeleton, animation, bone_map, preset, rate, cutoff, unit_scale, unit_name) -> ClipAnalysis:
    body, binding = body_from_skeleton(skeleton, bone_map, preset, unit_scale, unit_name)
    motion, info = motion_from_animation(body, binding, skeleton, animation, rate=rate, cutoff=cutoff)
    dyn = inverse_dynamics(body, motion)
    return ClipAnalysis(body, binding, motion, info, dyn, transition_costs(dyn))


def standing_height(body: Body) -> float:
    """Rest-pose height (m) from the lowest sole point to the top of the head (for upright rest
    poses such as the analytic standard body; a clip is measured with ``figure_height``)."""
    top = max(body.rest_distals()[:, 2].max(), body.rest_heads()[:, 2].max())
    return float(top - min(body.rest_sole_points()[..., 2].min(), body.rest_heads()[:, 2].min()))
