"""Which armature bone is which body part: naming-scheme tables, automatic detection, overrides.

The tables are data (``data/bone_maps.json``): for each naming scheme, bone name -> class, where a
class is one of the 16 parts (:data:`parts.PART_NAMES`) or a *link* class that carries a
documented share of a part's mass: ``neck`` (of ``head``), ``clavicle_l`` / ``clavicle_r``
(of ``thoracic``), ``toe_l`` / ``toe_r`` (of ``foot_l`` / ``foot_r``). Names match
case-insensitively once the scheme's prefixes (e.g. ``mixamorig12:``, ``DEF-``) are removed.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .parts import PART_NAMES

LINK_CLASSES = ("neck", "clavicle_l", "clavicle_r", "toe_l", "toe_r")
CLASSES = PART_NAMES + LINK_CLASSES
_TABLE_PATH = Path(__file__).with_name("data") / "bone_maps.json"


class MappingError(ValueError):
    """The bones cannot be mapped onto the body; the message is one line meant for the user."""


@dataclass(frozen=True)
class BoneMap:
    """The result of mapping: the scheme used and, for each mapped bone, its class."""

    scheme: str
    bone_class: dict  # bone name -> part or link class

    def bones_of(self, cls: str) -> list:
        return [bone for bone, c in self.bone_class.items() if c == cls]


@lru_cache(maxsize=1)
def schemes() -> dict:
    """The naming-scheme tables: ``{scheme: {"description", "prefixes", "bones"}}``."""
    data = json.loads(_TABLE_PATH.read_text(encoding="utf-8"))["schemes"]
    for name, scheme in data.items():
        bad = set(scheme["bones"].values()) - set(CLASSES)
        if bad:
            raise RuntimeError(f"bone map {name} names unknown classes {sorted(bad)}")
    return data


def _match_scheme(names, scheme: dict) -> dict:
    """Bones of ``names`` the scheme knows. With several prefixes (Rigify's ``DEF-``, ``ORG-``) or
    prefixed and bare names in one armature (a generated Rigify rig holds the DEF- and ORG- copies
    of every bone and controls with bare names), only one group is used: the one covering the most
    parts, the first listed prefix on a tie; bare names come last."""
    table = {key.lower(): cls for key, cls in scheme["bones"].items()}
    prefixes = [re.compile("^(?:" + p + ")", re.IGNORECASE) for p in scheme.get("prefixes", [])]
    groups = {}  # index of the prefix that matched (len(prefixes): none) -> {bone: class}
    for name in names:
        group, key = len(prefixes), name
        for i, prefix in enumerate(prefixes):
            if prefix.match(name):
                group, key = i, prefix.sub("", name, count=1)
                break
        key = key.split(":")[-1] if not prefixes and ":" in key else key  # a namespace, e.g. "Take1:Hips"
        cls = table.get(key.lower())
        if cls is not None:
            groups.setdefault(group, {})[name] = cls
    if not groups:
        return {}
    best = max(sorted(groups), key=lambda g: len(set(groups[g].values()) & set(PART_NAMES)))
    return groups[best]


def map_bones(names, scheme: str | None = None, override: dict | None = None) -> BoneMap:
    """Map bone names onto body classes.

    Args:
        names: the armature's bone names.
        scheme: a scheme name from the tables, or None to pick the one covering most parts.
        override: ``{class: bone name or [bone names]}``; each class named replaces what the
            scheme found for it (an empty list unmaps it).

    Raises:
        MappingError: unknown scheme, class or bone, or parts left without a bone (all listed).
    """
    names = list(names)
    tables = schemes()
    if scheme is not None and scheme not in tables:
        raise MappingError(f"unknown bone naming scheme '{scheme}' (known: {', '.join(tables)})")
    candidates = [scheme] if scheme else list(tables)

    def coverage(item):
        matched = item[1]
        return (len(set(matched.values()) & set(PART_NAMES)), len(matched))

    best_name, best = max(((s, _match_scheme(names, tables[s])) for s in candidates), key=coverage)
    bone_class = dict(best)
    for cls, bones in (override or {}).items():
        if cls not in CLASSES:
            raise MappingError(f"unknown part '{cls}' in the bone map override (parts: {', '.join(CLASSES)})")
        bones = [bones] if isinstance(bones, str) else list(bones)
        missing = [b for b in bones if b not in names]
        if missing:
            raise MappingError(f"bone(s) {', '.join(missing)} given for {cls} are not in the armature")
        bone_class = {b: c for b, c in bone_class.items() if c != cls and b not in bones}
        bone_class.update({b: cls for b in bones})
    absent = [p for p in PART_NAMES if p not in bone_class.values()]
    if absent:
        raise MappingError(
            f"no bone found for part(s) {', '.join(absent)} (closest naming scheme: {best_name}); "
            "map them explicitly, e.g. --map hand_l=BoneName")
    ordered = {b: bone_class[b] for b in names if b in bone_class}
    return BoneMap(best_name if best else "override", ordered)


def parse_map_arguments(items) -> dict:
    """``["hand_l=LeftWrist", "hand_l=lhand"]`` -> ``{"hand_l": ["LeftWrist", "lhand"]}``."""
    override = {}
    for item in items or []:
        cls, sep, bone = item.partition("=")
        if not sep or not cls or not bone:
            raise MappingError(f"--map takes PART=BONE, got '{item}'")
        override.setdefault(cls.strip(), []).append(bone.strip())
    return override
