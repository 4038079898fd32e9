"""Segment centre of mass and inertia from mass and length: de Leva (1996).

P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9),
1996, Table 4 (male). For each part: the centre of mass as a fraction of the segment length from
the proximal joint, and the radii of gyration about the centre of mass (sagittal, transverse,
longitudinal) as fractions of the length. Why de Leva: it is the standard table of modern
biomechanics, defined on joint centres (which is what a mocap skeleton gives), and needs only
mass and length, the two numbers the paper's character has.

Each segment is modelled as axially symmetric about its long axis (proximal joint to distal
point): the transverse radius is the mean of de Leva's sagittal and transverse radii.
"""
from __future__ import annotations

import numpy as np

# part kind: (COM fraction from the segment's joint, r_sagittal, r_transverse, r_longitudinal).
# de Leva measures the trunk and head from the top down; our trunk segments start at their lower
# joint (the tree grows up from the pelvis), so those fractions are 1 - de Leva's.
DE_LEVA_MALE = {
    "head": (1 - 0.5002, 0.303, 0.315, 0.261),      # head + neck (vertex to cervicale)
    "thoracic": (1 - 0.5066, 0.505, 0.320, 0.465),  # upper trunk
    "lumbar": (1 - 0.4502, 0.482, 0.383, 0.468),    # middle trunk
    "pelvis": (1 - 0.6115, 0.615, 0.551, 0.587),    # lower trunk
    "upperarm": (0.5772, 0.285, 0.269, 0.158),
    "forearm": (0.4574, 0.276, 0.265, 0.121),
    # de Leva's hand runs from the wrist to the middle finger's knuckle (MET3), about 0.53 of the
    # wrist-to-fingertip length our hands reach: the fraction and radii are rescaled to that length.
    "hand": (0.7900 * 0.53, 0.628 * 0.53, 0.513 * 0.53, 0.401 * 0.53),
    "thigh": (0.4095, 0.329, 0.329, 0.149),
    "calf": (0.4459, 0.255, 0.249, 0.103),
    "foot": (0.4415, 0.257, 0.245, 0.124),
    # links: slender rods with the centre of mass at mid length
    "neck": (0.5, 0.30, 0.30, 0.10),
    "clavicle": (0.5, 0.30, 0.30, 0.10),
    "toe": (0.5, 0.30, 0.30, 0.10),
    "link": (0.5, 0.30, 0.30, 0.10),
}


def kind_of(cls: str) -> str:
    """``"upperarm_l"`` -> ``"upperarm"``, ``"toe_r"`` -> ``"toe"``; others map to themselves."""
    return cls[:-2] if cls.endswith(("_l", "_r")) else cls


def segment_inertia(mass: np.ndarray, length: np.ndarray, axis: np.ndarray, kinds) -> tuple:
    """Centre of mass fraction ``(B,)`` and inertia about the COM ``(B, 3, 3)`` in segment frame.

    Args:
        mass: ``(B,)`` kg. length: ``(B,)`` m. axis: ``(B, 3)`` unit long axis in segment frame.
        kinds: B part kinds (keys of :data:`DE_LEVA_MALE`).
    """
    table = np.array([DE_LEVA_MALE[k] for k in kinds]).reshape(-1, 4)
    fraction, r_sag, r_trans, r_long = table.T
    r_t = 0.5 * (r_sag + r_trans)
    outer = axis[:, :, None] * axis[:, None, :]
    scale = (mass * length ** 2)[:, None, None]
    inertia = scale * ((r_t ** 2)[:, None, None] * (np.eye(3) - outer) + (r_long ** 2)[:, None, None] * outer)
    return fraction, inertia
