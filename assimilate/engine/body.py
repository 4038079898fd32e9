"""The body model: a tree of rigid segments with mass, centre of mass, inertia, C_m and C_b.

The model is fixed data (like Pinocchio's ``Model``); per-frame data lives in
:class:`motion.Motion` and :class:`dynamics.Dynamics`. Frames and units:

- world: Blender's, Z up, metres; the standard body faces -Y with its left side towards +X.
- segment frame: rigidly attached to the segment, origin at its joint (the joint that connects
  it to its parent). For a body built from an armature it is the bone's frame (Y along the bone).
- ``joint_offset[b]``: b's joint in its parent's frame at rest (root: in world).
- ``rest_rotation[b]``: b's frame relative to its parent's frame at rest (root: to world).

Mass model (documented in docs/MODEL.md): each of the 16 parts gets ``preset.mass * mass_share``.
Link segments take a fixed share of a part: each neck bone group 20 % of ``head``, each clavicle
5 % of ``thoracic``, each toe 20 % of its foot. The rest of a part is split over the part's own
segments in proportion to their length; segments shorter than 1 cm carry no mass. Other unmapped
bones on the way between mapped ones are massless links; unmapped leaves (fingers, eyes, end
bones) are not segments: the part they hang from reaches to their tips instead. Total mass is
exactly the preset's.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .anthropometry import kind_of, segment_inertia
from .mapping import BoneMap
from .parts import PART_NAMES, Preset
from .skeleton import Skeleton, SkeletonAnimation, tree_depths, world_matrices

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2, Blender's Z-up world
MIN_SEGMENT_LENGTH = 0.01  # m; shorter segments carry no mass
LINK_SHARES = {"neck": ("head", 0.20), "clavicle_l": ("thoracic", 0.05), "clavicle_r": ("thoracic", 0.05),
               "toe_l": ("foot_l", 0.20), "toe_r": ("foot_r", 0.20)}
SIDES = ("l", "r")


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid-segment tree (B segments, parents first, segment 0 is the root = pelvis).

    Attributes:
        segment_names: ``(B,)`` names (bone names for an armature body).
        segment_class: ``(B,)`` a part, a link class (``neck``, ``clavicle_l`` ...) or ``link``.
        host_part: ``(B,)`` the part whose mass budget, C_m and C_b the segment uses.
        parents: ``(B,)`` int, -1 for the root.
        joint_offset: ``(B, 3)`` m. rest_rotation: ``(B, 3, 3)``.
        mass: ``(B,)`` kg. com: ``(B, 3)`` m, segment frame. inertia: ``(B, 3, 3)`` kg m^2 about
            the COM, segment frame.
        length: ``(B,)`` m, joint to distal point at rest.
        axis: ``(B, 3)`` unit long axis (joint towards distal point), segment frame.
        C_m, C_b: ``(B,)`` muscle and segment strength ratios (standard character = 1).
        sole_segment: ``(2, 3)`` int, for the left and right foot the segments carrying the heel,
            ball and toe-tip contact points; sole_point: ``(2, 3, 3)`` m, those points in their
            segment's frame.
        preset: the character preset the masses and strengths came from.
    """

    segment_names: tuple
    segment_class: tuple
    host_part: tuple
    parents: np.ndarray
    joint_offset: np.ndarray
    rest_rotation: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    length: np.ndarray
    C_m: np.ndarray
    C_b: np.ndarray
    axis: np.ndarray
    sole_segment: np.ndarray
    sole_point: np.ndarray
    preset: Preset = field(repr=False)

    @property
    def segment_count(self) -> int:
        return len(self.segment_names)

    @property
    def total_mass(self) -> float:
        return float(self.mass.sum())

    @cached_property
    def depth(self) -> np.ndarray:
        """``(B,)`` number of joints between each segment and the root."""
        return tree_depths(self.parents)

    @cached_property
    def subtree(self) -> np.ndarray:
        """``(B, B)`` with ``[b, d] = 1`` when d is b or one of its descendants."""
        s = np.eye(self.segment_count)
        for d in range(self.segment_count - 1, 0, -1):
            s[self.parents[d]] += s[d]
        return np.minimum(s, 1.0)

    def part_mass(self) -> dict:
        """``{part: kg}`` summed over the segments each part hosts."""
        return {p: float(self.mass[[h == p for h in self.host_part]].sum()) for p in PART_NAMES}

    def segments_of(self, part: str) -> np.ndarray:
        """Indices of the segments whose host part is ``part``."""
        return np.flatnonzero([h == part for h in self.host_part])

    def with_preset(self, preset: Preset) -> "Body":
        """The same geometry with another preset's masses, C_m and C_b."""
        return assemble_body(self.segment_names, self.segment_class, self.parents, self.rest_heads(),
                             self.rest_distals(), self.rest_world_rotations(), preset,
                             self.rest_sole_points())

    # Rest geometry in world (m), recovered from the model.
    def rest_world_rotations(self) -> np.ndarray:
        rot = np.empty_like(self.rest_rotation)
        for b, p in enumerate(self.parents):
            rot[b] = self.rest_rotation[b] if p < 0 else rot[p] @ self.rest_rotation[b]
        return rot

    def rest_heads(self) -> np.ndarray:
        rot = self.rest_world_rotations()
        heads = np.empty_like(self.joint_offset)
        for b, p in enumerate(self.parents):
            heads[b] = self.joint_offset[b] if p < 0 else heads[p] + rot[p] @ self.joint_offset[b]
        return heads

    def rest_distals(self) -> np.ndarray:
        rot, heads = self.rest_world_rotations(), self.rest_heads()
        return heads + np.einsum("bij,bj->bi", rot, self.axis * self.length[:, None])

    def rest_sole_points(self) -> np.ndarray:
        rot, heads = self.rest_world_rotations(), self.rest_heads()
        seg = self.sole_segment
        return heads[seg] + np.einsum("sxij,sxj->sxi", rot[seg], self.sole_point)


def assemble_body(names, classes, parents, heads, distals, rest_world, preset: Preset, soles) -> Body:
    """Build a :class:`Body` from rest geometry in world and a preset.

    Args:
        names, classes: ``(B,)`` segment names and classes (part, link class or ``"link"``).
        parents: ``(B,)`` int, parents first, segment 0 the root.
        heads, distals: ``(B, 3)`` m, each segment's joint and distal point at rest, world.
        rest_world: ``(B, 3, 3)`` segment frames at rest, world.
        preset: masses and strengths.
        soles: ``(2, 3, 3)`` m, heel, ball and toe-tip points of the left and right foot, world.
    """
    names, classes = tuple(names), tuple(classes)
    parents = np.asarray(parents, dtype=int)
    count = len(names)
    hosts = _host_parts(classes, parents)
    lengths = np.linalg.norm(distals - heads, axis=1)
    axes_world = np.where(lengths[:, None] > 1e-9, (distals - heads) / np.maximum(lengths, 1e-9)[:, None],
                          rest_world[:, :, 1])
    mass = _distribute_mass(classes, hosts, lengths, preset)
    kinds = [kind_of(c) for c in classes]
    axis_local = np.einsum("bji,bj->bi", rest_world, axes_world)
    fraction, inertia = segment_inertia(mass, lengths, axis_local, kinds)
    com = axis_local * (fraction * lengths)[:, None]
    joint_offset = np.empty((count, 3))
    rest_rotation = np.empty((count, 3, 3))
    for b in range(count):
        p = parents[b]
        if p < 0:
            joint_offset[b], rest_rotation[b] = heads[b], rest_world[b]
        else:
            joint_offset[b] = rest_world[p].T @ (heads[b] - heads[p])
            rest_rotation[b] = rest_world[p].T @ rest_world[b]
    sole_segment, sole_point = _attach_soles(classes, heads, rest_world, soles)
    return Body(names, classes, hosts, parents, joint_offset, rest_rotation, mass, com, inertia, lengths,
                np.array([preset.parts[h].C_m for h in hosts]), np.array([preset.parts[h].C_b for h in hosts]),
                axis_local, sole_segment, sole_point, preset)


def _host_parts(classes, parents) -> tuple:
    hosts = []
    for b, cls in enumerate(classes):
        if cls in PART_NAMES:
            hosts.append(cls)
        elif cls in LINK_SHARES:
            hosts.append(LINK_SHARES[cls][0])
        else:
            hosts.append(hosts[parents[b]] if parents[b] >= 0 else "pelvis")
    return tuple(hosts)


def _distribute_mass(classes, hosts, lengths, preset: Preset) -> np.ndarray:
    mass = np.zeros(len(classes))
    has_mass = lengths >= MIN_SEGMENT_LENGTH
    for part in PART_NAMES:
        budget = preset.part_mass(part)
        for link, (host, share) in LINK_SHARES.items():
            members = [b for b, c in enumerate(classes) if c == link and hosts[b] == part and has_mass[b]]
            if host == part and members:
                mass[members] = budget * share * lengths[members] / lengths[members].sum()
        own = [b for b, c in enumerate(classes) if c == part]
        weights = np.where(has_mass[own], lengths[own], 0.0)
        if weights.sum() <= 0.0:  # every bone of the part is a point: put the mass on the first one
            weights = np.eye(len(own))[0]
        mass[own] = (budget - mass[[b for b, h in enumerate(hosts) if h == part and classes[b] != part]].sum()) \
            * weights / weights.sum()
    return mass


def _attach_soles(classes, heads, rest_world, soles) -> tuple:
    segment = np.zeros((2, 3), dtype=int)
    local = np.zeros((2, 3, 3))
    for s, side in enumerate(SIDES):
        foot = classes.index(f"foot_{side}")
        toe = classes.index(f"toe_{side}") if f"toe_{side}" in classes else foot
        for i, seg in enumerate((foot, foot, toe)):
            segment[s, i] = seg
            local[s, i] = rest_world[seg].T @ (soles[s, i] - heads[seg])
    return segment, local


# ----------------------------------------------------------------------------------------------
# Bodies from armatures


@dataclass(frozen=True)
class ArmatureBinding:
    """Which armature bone drives each segment, and the scale from armature units to metres.

    Attributes:
        bone_index: ``(B,)`` index into the skeleton's bones for every segment.
        unit_scale: metres per armature unit (the object's scale included).
        bone_map: which bone is which part, and how each was found.
        unit_name: a key of :data:`UNITS` (detected) or ``"given"``.
    """

    bone_index: np.ndarray
    unit_scale: float
    bone_map: BoneMap
    unit_name: str

    @property
    def scheme(self) -> str:
        return self.bone_map.scheme


# Metres per unit. CMU units: the CMU database's ASF/AMC scale, 1 unit = 0.056444 m.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048, "dm": 0.1, "cmu": 0.056444}
# The prior on a skeleton's measured height (m, feet to the top of the head bones: short of the
# stature, the bundled CMU skeletons measure 1.37-1.45 m). Nearly every capture is of an adult; a
# child or a giant is possible. No two units put one height in the adult band: neighbouring scales
# differ by 1.77 at least (cmu to dm), more than the band's 2.0 / 1.15 = 1.74.
ADULT_HEIGHT_M = (1.15, 2.0)
HUMAN_HEIGHT_M = (0.5, 2.6)
UPRIGHT_DEG = 25.0  # a rest pose whose head is this close above the pelvis, and the feet below it, stands
_UNIT_FRAMES = 60  # frames of a clip searched for the most upright one


def unit_from_height(height: float) -> tuple:
    """``(metres per unit, unit name)`` for a figure ``height`` units tall: the unit that makes it
    an adult, else the only one that makes it human. Two human heights or none are refused (one
    line that gives the candidates)."""
    metres = {name: height * scale for name, scale in UNITS.items()}
    adult = [n for n, m in metres.items() if ADULT_HEIGHT_M[0] <= m <= ADULT_HEIGHT_M[1]]
    human = [n for n, m in metres.items() if HUMAN_HEIGHT_M[0] <= m <= HUMAN_HEIGHT_M[1]]
    chosen = adult if len(adult) == 1 else human if len(human) == 1 else None
    if chosen:
        return UNITS[chosen[0]], chosen[0]
    if not human:
        raise ValueError(f"cannot tell the skeleton's units: it stands {height:.3g} units tall, no human height "
                         f"({HUMAN_HEIGHT_M[0]}-{HUMAN_HEIGHT_M[1]} m) in {', '.join(UNITS)}; give --units")
    candidates = " or ".join(f"{metres[n]:.2f} m in {n}" for n in human)
    raise ValueError(f"cannot tell the skeleton's units: it stands {height:.3g} units tall, {candidates}; give "
                     f"--units {' or --units '.join(human)}")


def body_chain_height(skeleton: Skeleton, bone_map: BoneMap, animation: SkeletonAnimation | None = None) -> float:
    """The figure's standing height in armature units (object scale applied): from the lowest
    point of the feet to the top of the head and what hangs from it (not the root, a prop or an IK
    target), in the rest pose when it stands upright, else in the clip's most upright frame."""
    index = {n: i for i, n in enumerate(skeleton.names)}
    feet = [index[b] for b, c in bone_map.bone_class.items() if c.startswith(("foot_", "toe_"))]
    heads = [index[b] for b in bone_map.bones_of("head")]
    crown = sorted(set(heads).union(*(_descendants(skeleton, k) for k in heads)))
    depth = tree_depths(skeleton.parents)
    pelvis = min((index[b] for b in bone_map.bones_of("pelvis")), key=lambda k: depth[k])
    lengths = np.linalg.norm(skeleton.tail - skeleton.rest_matrix[:, :3, 3], axis=1)
    tip = np.zeros((len(lengths), 4))
    tip[:, 1], tip[:, 3] = lengths, 1.0  # a bone's tail in its own frame (Y along the bone)

    def ends(world, bones):  # (..., 2n, 3) heads and tails of ``bones`` in world
        frames = world[..., bones, :3, :]
        return np.concatenate([frames[..., 3], np.einsum("...kij,kj->...ki", frames, tip[bones])], axis=-2)

    rest = skeleton.rest_world()
    top, bottom = ends(rest, crown), ends(rest, feet)
    up, down = top.mean(axis=0) - rest[pelvis, :3, 3], bottom.mean(axis=0) - rest[pelvis, :3, 3]
    cos = np.cos(np.radians(UPRIGHT_DEG))
    if up[2] >= cos * np.linalg.norm(up) and -down[2] >= cos * np.linalg.norm(down):
        return float(top[:, 2].max() - bottom[:, 2].min())
    if animation is None:
        raise ValueError("cannot tell the skeleton's units: its rest pose does not stand upright; give --units")
    frames = np.unique(np.linspace(0, animation.frame_count - 1, _UNIT_FRAMES).round().astype(int))
    world = world_matrices(skeleton, replace(animation, location=animation.location[frames],
                                             rotation=animation.rotation[frames]))
    return float((ends(world, crown)[..., 2].max(axis=-1) - ends(world, feet)[..., 2].min(axis=-1)).max())


def detect_unit_scale(skeleton: Skeleton, bone_map: BoneMap, animation: SkeletonAnimation | None = None) -> tuple:
    """``(metres per unit, unit name)`` from the figure's standing height (:func:`body_chain_height`,
    :func:`unit_from_height`)."""
    return unit_from_height(body_chain_height(skeleton, bone_map, animation))


def body_from_skeleton(skeleton: Skeleton, bone_map: BoneMap, preset: Preset, unit_scale: float | None = None,
                       unit_name: str = "given") -> tuple:
    """The body of an armature, and its binding: ``(Body, ArmatureBinding)``.

    ``unit_scale`` (metres per unit) is detected from the rest pose when None.

    Segments are the mapped bones plus every bone between the pelvis bone and a mapped bone
    (massless links). Bones above the pelvis bone are folded into its world placement.
    """
    if unit_scale is None:
        unit_scale, unit_name = detect_unit_scale(skeleton, bone_map)
    names = skeleton.names
    index = {n: i for i, n in enumerate(names)}
    mapped = {index[b]: c for b, c in bone_map.bone_class.items()}
    pelvis = [k for k, c in mapped.items() if c == "pelvis"]
    depth = tree_depths(skeleton.parents)
    root = min(pelvis, key=lambda k: depth[k])
    kept = {root}
    for k in mapped:
        chain, j = [], k
        while j >= 0 and j != root:
            chain.append(j)
            j = skeleton.parents[j]
        if j != root:
            raise ValueError(f"bone {names[k]} ({mapped[k]}) is not below the pelvis bone {names[root]}")
        kept.update(chain)
    bones = sorted(kept)  # skeleton order is parents first
    position = {k: i for i, k in enumerate(bones)}
    parents = np.array([-1 if k == root else position[_kept_ancestor(skeleton.parents, k, kept)] for k in bones])
    world = skeleton.rest_world()
    rot = world[:, :3, :3]
    scale_xyz = np.linalg.norm(rot, axis=1, keepdims=True)  # column norms: object scale
    rot = rot / scale_xyz
    heads = world[:, :3, 3] * unit_scale
    obj = skeleton.object_matrix
    tails = ((obj[:3, :3] @ skeleton.tail.T).T + obj[:3, 3]) * unit_scale
    classes = [mapped.get(k, "link") for k in bones]
    distals = np.empty((len(bones), 3))
    for i, k in enumerate(bones):
        kids = [c for c in skeleton.children(k) if c in kept]
        if kids:
            distals[i] = heads[kids].mean(axis=0)
        else:  # a leaf segment reaches to the farthest tip of what hangs from it (fingers, eyes)
            tips = [tails[d] for d in _descendants(skeleton, k)] + [tails[k]]
            distals[i] = max(tips, key=lambda t: np.linalg.norm(t - heads[k]))
    soles = np.zeros((2, 3, 3))
    for s, side in enumerate(SIDES):
        foot = classes.index(f"foot_{side}")
        toe = classes.index(f"toe_{side}") if f"toe_{side}" in classes else None
        heel = heads[bones[foot]]
        tip = distals[toe] if toe is not None else distals[foot]
        ball = heads[bones[toe]] if toe is not None else 0.5 * (heel + tip)
        soles[s] = (heel, ball, tip)
    body = assemble_body([names[k] for k in bones], classes, parents, heads[bones], distals, rot[bones],
                         preset, soles)
    return body, ArmatureBinding(np.array(bones), float(unit_scale), bone_map, unit_name)


def _kept_ancestor(parents, k, kept) -> int:
    j = parents[k]
    while j not in kept:
        j = parents[j]
    return j


def _descendants(skeleton: Skeleton, k: int) -> list:
    out, stack = [], skeleton.children(k)
    while stack:
        d = stack.pop()
        out.append(d)
        stack.extend(skeleton.children(d))
    return out


# ----------------------------------------------------------------------------------------------
# The paper's standard character as an analytic 21-segment body


def standard_body(preset: Preset) -> Body:
    """The paper's character: 21 segments, 20 joints (16 parts + neck, clavicles and toes).

    Built from the preset's part lengths, standing upright in world at rest, facing -Y, left
    towards +X, soles on the ground (z = 0). Heights (m, for the standard preset): ankle 0.08,
    knee 0.60, hip 1.03, lumbar joint 1.27, thoracic joint 1.40, neck 1.67, head top 1.85.
    """
    L = {p: v.length for p, v in preset.parts.items()}
    ankle_z = 0.08 * L["calf_l"] / 0.52
    knee_z = ankle_z + L["calf_l"]
    hip_z = knee_z + L["thigh_l"]
    lumbar_z = hip_z + L["pelvis"]
    thoracic_z = lumbar_z + L["lumbar"]
    neck_z = thoracic_z + L["thoracic"]
    neck_len = L["head"] / 3.0
    hip_x, shoulder_x = 0.09, 0.19
    shoulder_z = neck_z - 0.15
    names, parents, heads, distals = [], [], [], []

    def add(name, parent, head, distal):
        names.append(name)
        parents.append(names.index(parent) if parent else -1)
        heads.append(head)
        distals.append(distal)

    add("pelvis", None, (0, 0, hip_z), (0, 0, lumbar_z))
    add("lumbar", "pelvis", (0, 0, lumbar_z), (0, 0, thoracic_z))
    add("thoracic", "lumbar", (0, 0, thoracic_z), (0, 0, neck_z))
    add("neck", "thoracic", (0, 0, neck_z), (0, 0, neck_z + neck_len))
    add("head", "neck", (0, 0, neck_z + neck_len), (0, 0, neck_z + L["head"]))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        x = sign * shoulder_x
        elbow_z = shoulder_z - L[f"upperarm_{side}"]
        wrist_z = elbow_z - L[f"forearm_{side}"]
        add(f"clavicle_{side}", "thoracic", (sign * 0.02, 0, neck_z - 0.05), (x, 0, shoulder_z))
        add(f"upperarm_{side}", f"clavicle_{side}", (x, 0, shoulder_z), (x, 0, elbow_z))
        add(f"forearm_{side}", f"upperarm_{side}", (x, 0, elbow_z), (x, 0, wrist_z))
        add(f"hand_{side}", f"forearm_{side}", (x, 0, wrist_z), (x, 0, wrist_z - L[f"hand_{side}"]))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        x = sign * hip_x
        foot = L[f"foot_{side}"]
        ball = (x, -np.sqrt(max(foot ** 2 - (ankle_z - 0.02) ** 2, 1e-6)), 0.02)
        add(f"thigh_{side}", "pelvis", (x, 0, hip_z), (x, 0, knee_z))
        add(f"calf_{side}", f"thigh_{side}", (x, 0, knee_z), (x, 0, ankle_z))
        add(f"foot_{side}", f"calf_{side}", (x, 0, ankle_z), ball)
        add(f"toe_{side}", f"foot_{side}", ball, (x, ball[1] - 0.06, 0.01))
    heads, distals = np.array(heads, dtype=float), np.array(distals, dtype=float)
    soles = np.array([[(x, 0.04, 0.0), distals[names.index(f"foot_{s}")] * (1, 1, 0),
                       distals[names.index(f"toe_{s}")] * (1, 1, 0)] for s, x in (("l", hip_x), ("r", -hip_x))])
    rest = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()
    return assemble_body(names, names, parents, heads, distals, rest, preset, soles)
