"""Find the body in an armature by its structure and rest geometry; names only break ties.

A humanoid is a tree in which two mirror-image legs and the spine meet at the pelvis, and two
mirror-image arms and the neck meet at the top of the spine. That is all this module assumes: not
the units, not which axis is up, not the facing, not the bone order or the names. Everything is
measured on the rest pose in world space (the object matrix applied), in ratios of lengths.

The steps (each is documented where it is done, and in docs/MODEL.md):

1. Every bone's *main path*: the longest chain of joints from its head down to a tip, not through
   twist bones (a child lying along its parent, inside it). Limbs are followed along it, so
   fingers, toes, twist, roll, helper and end bones hanging off a limb are left out.
2. *Mirror pairs*: two children of one bone whose main paths have the same shape and lie apart
   (the distances between points along them agree: a mirror image whatever the rest pose does
   with each side; over the first 60 % of the shorter one, so that a prop in one hand does not
   matter).
3. The *legs and arms*: the longest mirror pair is the legs, and a pair about as long that hangs
   from the other branch of their common ancestor (the spine) the arms; the pelvis is where the
   two branches meet. Pairs much shorter (breasts, eyes, skirts, hair) and copies of the limbs
   hanging from higher up (IK chains under a root) are passed over; four legs reaching the floor
   are refused.
4. Each chain is cut into parts by its joints: a leg at the hip (from where it runs straight),
   the knee (half way to the ankle) and the ankle (where it turns forward to the toes); an arm at
   the wrist (where the fingers branch off), then the shoulder and elbow that make a straight
   upper arm and forearm, the upper arm closest to 1.27 forearms long; the spine 40 % of the way
   up to the neck; the neck and the head 40 % of the way up to the crown (a bone called "head"
   wins).
5. Left and right from the names where they say so, else from the geometry: facing the way the
   toes point, left is the side of up x forward.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .skeleton import Skeleton, tree_depths

# Ratios a humanoid's rest pose satisfies (de Leva 1996 / Winter 2009 segment lengths, in height H).
UPPERARM_OVER_FOREARM = 1.27  # 0.186 H / 0.146 H
KNEE_AT = 0.5  # of the hip-to-ankle chain: thigh 0.245 H, shank 0.246 H
BALL_AT = 0.7  # of the ankle-to-toe-tip distance
LUMBAR_SHARE = 0.4  # of the spine from its first joint to the neck: L1-L5 ~ 18 cm of S1-C7 ~ 46 cm
NECK_SHARE = 0.4  # of the neck-base-to-crown distance below the head's joint (neck 0.05 H of 0.13 H)
STRAIGHT_DEG = 18.0  # the bones of a thigh, shank, upper arm or forearm bend less than this at rest (knees ~10 deg)
MIRROR_TOLERANCE = 0.03  # mean mismatch of the distances along two mirrored chains, in their length
MIRROR_SPAN = 0.6  # the share of the shorter chain compared
LIMB_SHARE = 0.15  # chains shorter than this share of the longest in the armature are not limbs
ARMS_OVER_LEGS = (0.5, 2.0)  # an arm chain (clavicle to fingertip) is about as long as a leg
FLOOR_CLEARANCE = 0.25  # arms ending closer than this share of the leg length to the floor are legs
NAME_HINT = 0.2  # what a bone named like the part it would start weighs against the proportions
_SAMPLES = 8


class NotHumanoid(ValueError):
    """No humanoid body in the skeleton; the message says what is missing and why (one line)."""


# ------------------------------------------------------------------------------------------------
# Names: sides and hints


_TOKEN = re.compile(r"[A-Z]+[0-9]*(?![a-z])|[A-Z]?[a-z]+[0-9]*|[0-9]+")
_SIDE_WORDS = {"l": "l", "left": "l", "r": "r", "right": "r"}
_END_WORDS = {"end", "top", "tip", "nub", "site"}


def name_tokens(name: str) -> list:
    """Lower-case words of a bone name: split at punctuation and camel case, a letter keeps its
    digits ("LHipJoint" -> l, hip, joint; "spine_L1" -> spine, l1; "hand.L.001" -> hand, l, 001)."""
    return [t.lower() for t in _TOKEN.findall(name)]


def name_side(name: str) -> str | None:
    """``"l"``, ``"r"`` or None: the side a bone's name says (L/R, Left/Right, _l/_r, .L/.R, l/r prefixes)."""
    sides = {_SIDE_WORDS[t] for t in name_tokens(name) if t in _SIDE_WORDS}
    return sides.pop() if len(sides) == 1 else None


def _is_twist_name(name: str) -> bool:
    return any(t.startswith(("twist", "roll")) for t in name_tokens(name))


def _is_upperarm_name(name: str) -> bool:
    tokens = set(name_tokens(name))
    return bool(tokens & {"upperarm", "uparm", "shldr", "humerus"}) or (
        "arm" in tokens and not tokens & {"fore", "lower"})


def _is_forearm_name(name: str) -> bool:
    tokens = set(name_tokens(name))
    return bool(tokens & {"forearm", "lowerarm", "elbow"}) or ("arm" in tokens and bool(tokens & {"fore", "lower"}))


def _is_head_name(name: str) -> bool:
    tokens = set(name_tokens(name))
    return "head" in tokens and not tokens & _END_WORDS


# ------------------------------------------------------------------------------------------------
# The rest skeleton as a tree with geometry


@dataclass(frozen=True, eq=False)
class _Tree:
    """A skeleton's bones at rest in world space, with their main paths (no units assumed)."""

    names: tuple
    parents: np.ndarray
    heads: np.ndarray  # (K, 3)
    tails: np.ndarray  # (K, 3)

    @classmethod
    def of(cls, skeleton: Skeleton) -> _Tree:
        obj = skeleton.object_matrix
        return cls(tuple(skeleton.names), np.asarray(skeleton.parents), skeleton.rest_world()[:, :3, 3],
                   skeleton.tail @ obj[:3, :3].T + obj[:3, 3])

    @cached_property
    def children(self) -> list:
        kids = [[] for _ in self.names]
        for k, p in enumerate(self.parents):
            if p >= 0:
                kids[p].append(k)
        return kids

    @cached_property
    def depth(self) -> np.ndarray:
        return tree_depths(self.parents)

    @cached_property
    def gap(self) -> np.ndarray:
        """``(K,)`` distance from each bone's parent's joint to its own (0 for roots)."""
        parent_heads = self.heads[np.maximum(self.parents, 0)]
        return np.where(self.parents >= 0, np.linalg.norm(self.heads - parent_heads, axis=1), 0.0)

    @cached_property
    def ends(self) -> np.ndarray:
        """``(K, 3)`` where each bone's segment ends: its farthest child's joint, or its own tail for
        a leaf (the tail of a bone with children may be made up: BVH puts it at their mean)."""
        ends = self.tails.copy()
        far = np.zeros(len(self.names))
        for k, p in enumerate(self.parents):
            if p >= 0 and self.gap[k] >= far[p]:
                far[p], ends[p] = self.gap[k], self.heads[k]
        return ends

    @cached_property
    def twist(self) -> np.ndarray:
        """``(K,)`` bool: the bone and all that hangs from it lie along its parent's segment and
        inside it (a twist, roll or helper bone beside the limb; the limb's continuation starts at
        the segment's end)."""
        p = np.maximum(self.parents, 0)
        axis = self.ends[p] - self.heads[p]
        length = np.linalg.norm(axis, axis=1)
        own = self.tails - self.heads
        own_length = np.linalg.norm(own, axis=1)
        ok = (self.parents >= 0) & (length > 1e-9) & (own_length > 1e-9)
        safe = np.where(ok, length, 1.0)
        unit = axis / safe[:, None]
        along = np.einsum("ki,ki->k", own, unit) / np.where(ok, own_length, 1.0)
        start = np.einsum("ki,ki->k", self.heads - self.heads[p], unit) / safe
        twist = ok & (along >= 0.95) & (start >= -0.05) & (start <= 0.9)
        for k in np.flatnonzero(twist):  # few: a candidate and its subtree must stay inside the parent
            subtree = [k] + self.descendants(k)
            rel = np.vstack([self.heads[subtree], self.tails[subtree]]) - self.heads[self.parents[k]]
            t = rel @ unit[k] / length[k]
            aside = np.linalg.norm(rel - np.outer(t * length[k], unit[k]), axis=1) / length[k]
            twist[k] = t.max() <= 1.05 and t.min() >= -0.05 and aside.max() <= 0.1
        return twist

    @cached_property
    def _main(self) -> tuple:
        """``(reach, next)``: the length of each bone's main path (joint to joint, then the last
        bone's own length) and the child it goes through (-1: it ends at the bone's tail). A bone
        with children goes on into one of them whatever its own tail (a BVH joint whose children
        start at its head gets a made-up tail)."""
        reach = np.linalg.norm(self.tails - self.heads, axis=1)
        nxt = np.full(len(self.names), -1)
        for k in range(len(self.names) - 1, -1, -1):  # children (later) before parents
            p = self.parents[k]
            if p >= 0 and not self.twist[k] and (nxt[p] < 0 or self.gap[k] + reach[k] > reach[p]):
                reach[p], nxt[p] = self.gap[k] + reach[k], k
        return reach, nxt

    @property
    def reach(self) -> np.ndarray:
        return self._main[0]

    def path(self, k: int) -> list:
        """The main path from bone ``k``: ``[k, its next, ...]``."""
        out, nxt = [k], self._main[1]
        while nxt[out[-1]] >= 0:
            out.append(int(nxt[out[-1]]))
        return out

    def points(self, path) -> np.ndarray:
        """``(len(path) + 1, 3)`` the joints along ``path`` and the last bone's tail."""
        return np.vstack([self.heads[path], self.tails[path[-1]]])

    def descendants(self, k: int) -> list:
        out, stack = [], list(self.children[k])
        while stack:
            d = stack.pop()
            out.append(d)
            stack.extend(self.children[d])
        return out

    def is_ancestor(self, a: int, b: int) -> bool:
        """``a`` is ``b`` or above it."""
        while b >= 0:
            if b == a:
                return True
            b = self.parents[b]
        return False

    def common_ancestor(self, a: int, b: int) -> int:
        """The lowest bone above (or equal to) both, -1 when they are in different trees."""
        while a != b and a >= 0 and b >= 0:
            if self.depth[a] >= self.depth[b]:
                a = self.parents[a]
            else:
                b = self.parents[b]
        return a if a == b else -1

    def between(self, top: int, k: int) -> list:
        """The bones from below ``top`` down to ``k`` (inclusive), top first."""
        out = []
        while k != top:
            out.append(k)
            k = self.parents[k]
        return out[::-1]


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _resample(points: np.ndarray, span: float) -> np.ndarray:
    """``(_SAMPLES, 3)`` points along a polyline from its start to arc length ``span``."""
    arc = _arc(points)
    s = np.linspace(0.0, span, _SAMPLES)
    return np.stack([np.interp(s, arc, points[:, i]) for i in range(3)], axis=1)


def _straight(points: np.ndarray) -> bool:
    """No joint along the polyline bends by more than :data:`STRAIGHT_DEG` (zero-length bones skipped)."""
    bones = np.diff(points, axis=0)
    lengths = np.linalg.norm(bones, axis=1)
    real = lengths > 1e-9 * max(lengths.max(initial=0.0), 1e-300)
    bones = bones[real] / lengths[real][:, None]
    return bool(np.all(np.einsum("ki,ki->k", bones[1:], bones[:-1]) >= np.cos(np.radians(STRAIGHT_DEG))))


def _first_at_joint(tree: _Tree, path: list, i: int) -> int:
    """Move ``i`` back over bones that start where the one before starts (zero-length joints)."""
    while i > 0 and tree.gap[path[i]] <= 1e-6 * max(tree.reach[path[0]], 1e-12):
        i -= 1
    return i


# ------------------------------------------------------------------------------------------------
# Mirror pairs, legs and arms


@dataclass(frozen=True)
class _Pair:
    parent: int
    chains: tuple  # the two children
    reach: float  # the shorter chain's


def _mirrored(tree: _Tree, a: int, b: int) -> bool:
    """The main paths of ``a`` and ``b`` have the same shape (the distances between points along
    them agree over the first 60 % of the shorter one) and lie apart: a mirror image, whatever the
    rest pose does with each (a turned foot, a raised arm)."""
    span = MIRROR_SPAN * min(tree.reach[a], tree.reach[b])
    if span <= 0.0:
        return False
    pa, pb = _resample(tree.points(tree.path(a)), span), _resample(tree.points(tree.path(b)), span)
    if np.linalg.norm(pa.mean(axis=0) - pb.mean(axis=0)) < 0.05 * span:  # one chain twice (a copy)
        return False
    da = np.linalg.norm(pa[:, None] - pa[None], axis=-1)
    db = np.linalg.norm(pb[:, None] - pb[None], axis=-1)
    return float(np.abs(da - db).mean()) <= MIRROR_TOLERANCE * span


def _mirror_pairs(tree: _Tree) -> list:
    longest = float(tree.reach.max()) if len(tree.names) else 0.0
    pairs = []
    for p, kids in enumerate(tree.children):
        limbs = [c for c in kids if not tree.twist[c] and tree.reach[c] >= LIMB_SHARE * longest]
        for i, a in enumerate(limbs):
            for b in limbs[i + 1:]:
                if _mirrored(tree, a, b):
                    pairs.append(_Pair(p, (a, b), float(min(tree.reach[a], tree.reach[b]))))
    return pairs


@dataclass(frozen=True)
class _Frame:
    """The body found: the pelvis bone, the leg and arm pairs and the first bone above the arms."""

    pelvis: int
    legs: _Pair
    arms: _Pair
    neck: int


def _head_child(tree: _Tree, arms: _Pair) -> int:
    """The longest branch at the arms' bone that is not an arm: the neck (-1 if none)."""
    others = [c for c in tree.children[arms.parent] if c not in arms.chains and not tree.twist[c]]
    return max(others, key=lambda c: tree.reach[c]) if others else -1


def _down(tree: _Tree, pelvis: int, legs: _Pair) -> tuple:
    """``(unit vector, length)`` from the pelvis's joint to the middle of the legs' tips: the
    body's down, whichever way the rest pose lies, and the leg's length."""
    tips = np.array([tree.points(tree.path(c))[-1] for c in legs.chains])
    down = tips.mean(axis=0) - tree.heads[pelvis]
    length = float(np.linalg.norm(down))
    return down / length, length


def _arms_reach_floor(tree: _Tree, pelvis: int, legs: _Pair, arms: _Pair) -> bool:
    """The arms end as near the floor as the feet: four legs."""
    down, leg_length = _down(tree, pelvis, legs)
    floor = float(tree.heads[pelvis] @ down) + leg_length
    lowest = max(float(np.max(tree.points(tree.path(c)) @ down)) for c in arms.chains)
    return floor - lowest < FLOOR_CLEARANCE * leg_length


def _find_frame(tree: _Tree) -> _Frame:
    pairs = _mirror_pairs(tree)
    if not pairs:
        raise NotHumanoid("no two leg chains below a common pelvis: no two chains in the armature are mirror images")
    frames, four_legs = [], False
    for legs in pairs:
        for arms in pairs:
            if arms is legs or tree.is_ancestor(arms.parent, legs.parent):
                continue  # the legs must not hang from the arms' bone or below it
            if any(tree.is_ancestor(c, arms.parent) for c in legs.chains) or \
                    any(tree.is_ancestor(c, legs.parent) for c in arms.chains):
                continue
            pelvis = tree.common_ancestor(legs.parent, arms.parent)
            ratio = arms.reach / legs.reach
            neck = _head_child(tree, arms)
            if pelvis < 0 or not ARMS_OVER_LEGS[0] <= ratio <= ARMS_OVER_LEGS[1] or neck < 0:
                continue
            if _arms_reach_floor(tree, pelvis, legs, arms):
                four_legs = True
                continue
            frames.append(_Frame(pelvis, legs, arms, neck))
    if not frames:
        if four_legs:
            raise NotHumanoid("the two chains from the upper body reach the floor as the legs do: four legs, "
                              "not a humanoid")
        raise NotHumanoid("no two arm chains branching from a spine above two legs, with a neck between them")
    # The legs are the longest limbs (0.6 H from hip to toe tip, the arms 0.55 H from the sternum to
    # the fingertips); of legs as long (within 5 %), the body's hang lowest in the tree: copies of the
    # limbs for IK or controls hang from a root above it.
    longest = max(f.legs.reach for f in frames)
    return max((f for f in frames if f.legs.reach >= 0.95 * longest),
               key=lambda f: (tree.depth[f.pelvis], f.arms.reach))


# ------------------------------------------------------------------------------------------------
# Cutting the chains into parts


def _leg(tree: _Tree, start: int, down: np.ndarray) -> dict:
    """A leg's bones by class: ``pelvis`` (links from the pelvis to the hip), ``thigh``, ``calf``,
    ``foot``, ``toe`` (``toe`` may be empty)."""
    path = tree.path(start)
    points = tree.points(path)
    tip = points[-1]
    ankle = len(path) - 1
    for i in range(len(path)):  # the ankle: from here on the chain runs more forward than down
        v = tip - points[i]
        along = float(v @ down)
        if along < np.linalg.norm(v - along * down):
            ankle = i
            break
    if ankle < 2:
        raise NotHumanoid("a leg chain has no knee above its ankle")
    hip = next(i for i in range(ankle - 1) if _straight(points[i:ankle + 1]))  # links to the hip bend off
    arc = _arc(points)
    knee = min(range(hip + 1, ankle), key=lambda i: abs((arc[i] - arc[hip]) / (arc[ankle] - arc[hip]) - KNEE_AT)
               + _is_twist_name(tree.names[path[i]]))
    ball = len(path)
    if ankle + 1 < len(path):
        reach = tip - points[ankle]
        ball = min(range(ankle + 1, len(path)),
                   key=lambda i: abs((points[i] - points[ankle]) @ reach / (reach @ reach) - BALL_AT))
    hip, knee, ankle = (_first_at_joint(tree, path, i) for i in (hip, knee, ankle))
    return {"pelvis": path[:hip], "thigh": path[hip:knee], "calf": path[knee:ankle], "foot": path[ankle:ball],
            "toe": path[ball:ball + 1]}


def _wrist(tree: _Tree, path: list) -> tuple:
    """``(first, last)`` indices on ``path`` of the hand's bones: the hand ends at the first bone
    that branches into fingers (a second branch at least a quarter as long as the one followed),
    and starts at its joint; without fingers the hand is the last bone."""
    reach = tree.reach
    for i in range(2, len(path) - 1):
        k, main = path[i], path[i + 1]
        if any(c != main and not tree.twist[c] and tree.gap[c] + reach[c] >= 0.25 * (tree.gap[main] + reach[main])
               for c in tree.children[k]):
            return _first_at_joint(tree, path, i), i
    last = _first_at_joint(tree, path, len(path) - 1)
    return last, last


def _arm(tree: _Tree, start: int) -> dict:
    """An arm's bones by class: ``clavicle`` (may be empty), ``upperarm``, ``forearm``, ``hand``."""
    path = tree.path(start)
    first, last = _wrist(tree, path)
    if first < 2:
        raise NotHumanoid("an arm chain has no elbow above its hand")
    points = tree.points(path)

    def cost(split):
        shoulder, elbow = split
        upper = np.linalg.norm(points[elbow] - points[shoulder])
        fore = np.linalg.norm(points[first] - points[elbow])
        if upper <= 0.0 or fore <= 0.0:
            return np.inf
        names = tree.names[path[shoulder]], tree.names[path[elbow]]
        hints = NAME_HINT * (_is_upperarm_name(names[0]) + _is_forearm_name(names[1]))
        return np.log(upper / fore / UPPERARM_OVER_FOREARM) ** 2 + any(map(_is_twist_name, names)) - hints

    splits = [(s, e) for s in range(min(2, first - 2) + 1) for e in range(s + 1, first)
              if _straight(points[s:e + 1]) and _straight(points[e:first + 1])]
    if not splits:
        raise NotHumanoid("an arm chain has no straight upper arm and forearm above its hand")
    shoulder, elbow = min(splits, key=cost)
    return {"clavicle": path[:shoulder], "upperarm": path[shoulder:elbow], "forearm": path[elbow:first],
            "hand": path[first:last + 1]}


def _spine(tree: _Tree, frame: _Frame) -> dict:
    """The bones from the pelvis up to the arms' bone: ``lumbar`` and ``thoracic``."""
    spine = tree.between(frame.pelvis, frame.arms.parent)
    if len(spine) < 2:
        raise NotHumanoid(f"{len(spine)} spine bone(s) between the pelvis and the arms: the lumbar and thoracic "
                          "parts need one each")
    arc = _arc(np.vstack([tree.heads[spine], tree.heads[frame.neck]]))
    split = min(range(1, len(spine)), key=lambda j: abs(arc[j] / arc[-1] - LUMBAR_SHARE))
    return {"lumbar": spine[:split], "thoracic": spine[split:]}


def _neck_and_head(tree: _Tree, start: int) -> dict:
    """The chain above the arms: ``neck`` (may be empty) and ``head``. The head's joint is a bone
    called "head", else the joint nearest 40 % of the way from the neck's base to the crown."""
    path = tree.path(start)
    named = [i for i, k in enumerate(path) if _is_head_name(tree.names[k])]
    if named:
        head = named[0]
    else:
        base = tree.heads[start]
        crown = max(np.linalg.norm(np.vstack([tree.heads[[start] + tree.descendants(start)],
                                              tree.tails[[start] + tree.descendants(start)]]) - base, axis=1))
        share = np.linalg.norm(tree.heads[path] - base, axis=1) / max(crown, 1e-12)
        head = _first_at_joint(tree, path, int(np.argmin(np.abs(share - NECK_SHARE))))
    return {"neck": path[:head], "head": [path[head]]}


# ------------------------------------------------------------------------------------------------
# Sides


def _sides(tree: _Tree, pair: _Pair, chains: dict, left: np.ndarray) -> tuple:
    """``(left chain, right chain)`` of a pair: what the names say, else the geometry."""
    def said(c):
        votes = [name_side(tree.names[k]) for bones in chains[c].values() for k in bones]
        ls, rs = votes.count("l"), votes.count("r")
        return "l" if ls > rs else "r" if rs > ls else None

    a, b = pair.chains
    sa, sb = said(a), said(b)
    if sa is not None and sa != sb:
        return (a, b) if sa == "l" else (b, a)
    if sb is not None and sa is None:
        return (b, a) if sb == "l" else (a, b)
    side = tree.points(tree.path(a)).mean(axis=0) - tree.points(tree.path(b)).mean(axis=0)
    return (a, b) if side @ left > 0 else (b, a)


def _left_axis(tree: _Tree, legs: dict, down: np.ndarray) -> np.ndarray:
    """Up x forward, where forward is the way the feet point (ankle to toe tip, level)."""
    forward = np.zeros(3)
    for chain in legs.values():
        foot = chain["foot"] + chain["toe"]
        forward += tree.tails[foot[-1]] - tree.heads[foot[0]]
    forward -= (forward @ down) * down
    if np.linalg.norm(forward) < 1e-9:
        raise NotHumanoid("cannot tell left from right: the bones' names do not say and the feet do not point "
                          "forward")
    return np.cross(-down, forward)


# ------------------------------------------------------------------------------------------------


def find_body(skeleton: Skeleton) -> dict:
    """The bones of each body class, found by structure: ``{class: [bone names]}`` (every part of
    :data:`parts.PART_NAMES` and the link classes that exist: neck, clavicles, toes).

    Raises:
        NotHumanoid: no humanoid body (the message says which part and why).
    """
    tree = _Tree.of(skeleton)
    frame = _find_frame(tree)
    down, _ = _down(tree, frame.pelvis, frame.legs)
    legs = {c: _leg(tree, c, down) for c in frame.legs.chains}
    arms = {c: _arm(tree, c) for c in frame.arms.chains}
    left = _left_axis(tree, legs, down)
    classes = {"pelvis": [frame.pelvis] + tree.between(frame.pelvis, frame.legs.parent)}
    classes.update(_spine(tree, frame))
    classes.update(_neck_and_head(tree, frame.neck))
    for pair, chains in ((frame.legs, legs), (frame.arms, arms)):
        for side, chain in zip("lr", _sides(tree, pair, chains, left)):
            for part, bones in chains[chain].items():
                if part == "pelvis":
                    classes["pelvis"] += bones
                elif bones:
                    classes[f"{part}_{side}"] = bones
    return {cls: [tree.names[k] for k in sorted(bones)] for cls, bones in classes.items() if bones}


def tree_problem(skeleton: Skeleton, bone_class: dict) -> str | None:
    """Why bones mapped to classes (``{bone: class}``) do not form a humanoid tree, or None: the
    pelvis is above everything, each leg runs thigh, calf, foot, toe below the pelvis and not below
    the spine, the spine runs lumbar, thoracic, neck, head, and each arm hangs from the spine and
    runs upper arm, forearm, hand. A chain may pass through other bones (controls through helpers)."""
    tree = _Tree.of(skeleton)
    index = {n: i for i, n in enumerate(tree.names)}
    by = {}
    for bone, cls in bone_class.items():
        by.setdefault(cls, []).append(index[bone])
    if not by.get("pelvis"):
        return "no pelvis bone"
    root = min(by["pelvis"], key=lambda k: tree.depth[k])
    for cls, bones in by.items():
        for k in bones:
            if not tree.is_ancestor(root, k):
                return f"{tree.names[k]} ({cls}) is not below the pelvis ({tree.names[root]})"
    chains = [("lumbar", ("pelvis",)), ("thoracic", ("lumbar",)), ("neck", ("thoracic",)),
              ("head", ("neck",) if by.get("neck") else ("thoracic",))]
    for s in "lr":
        chains += [(f"thigh_{s}", ("pelvis",)), (f"calf_{s}", (f"thigh_{s}",)), (f"foot_{s}", (f"calf_{s}",)),
                   (f"toe_{s}", (f"foot_{s}",)), (f"clavicle_{s}", ("thoracic", "lumbar")),
                   (f"upperarm_{s}", ("thoracic", "lumbar")), (f"forearm_{s}", (f"upperarm_{s}",)),
                   (f"hand_{s}", (f"forearm_{s}",))]
    for cls, above in chains:
        uppers = [a for c in above for a in by.get(c, [])]
        for k in by.get(cls, []):
            if not any(a != k and tree.is_ancestor(a, k) for a in uppers):
                return f"{tree.names[k]} ({cls}) is not below the {' or '.join(above)}"
            if cls.startswith("thigh") and any(tree.is_ancestor(a, k) for c in ("lumbar", "thoracic")
                                               for a in by.get(c, [])):
                return f"{tree.names[k]} ({cls}) hangs from the spine, not from the pelvis"
    return None
