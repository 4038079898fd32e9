"""Which armature bone is which body part: naming-scheme tables, the skeleton's structure, overrides.

The tables are data (``data/bone_maps.json``): for each naming scheme, bone name -> class, where a
class is one of the 16 parts (:data:`parts.PART_NAMES`) or a *link* class that carries a
documented share of a part's mass: ``neck`` (of ``head``), ``clavicle_l`` / ``clavicle_r``
(of ``thoracic``), ``toe_l`` / ``toe_r`` (of ``foot_l`` / ``foot_r``). Names match
case-insensitively once the scheme's prefixes (e.g. ``mixamorig12:``, ``DEF-``) are removed.

:func:`map_bones` takes the rest skeleton: a table that names every part is used when its bones
form a humanoid tree (:func:`structure.tree_problem`); otherwise the body is found by its
structure (:func:`structure.find_body`). Overrides (``--map``, a map file) replace what either
found, class by class. The result, a :class:`BoneMap`, says how each class was found, and is
saved and read as a *map file* (:func:`write_map_file`, :func:`read_map_file`): JSON data, never
executed, the format the run report's ``mapping`` holds too.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .files import write_atomic
from .parts import PART_NAMES
from .skeleton import Skeleton
from .structure import NotHumanoid, find_body, tree_problem

LINK_CLASSES = ("neck", "clavicle_l", "clavicle_r", "toe_l", "toe_r")
CLASSES = PART_NAMES + LINK_CLASSES
STRUCTURE = "structure"  # the scheme name that skips the tables
OVERRIDE = "override"
MAP_FORMAT = "assimilate-bone-map"
MAP_VERSION = 1
MAX_MAP_BYTES = 1 << 20  # a map of every bone of a big rig is a few kB
_TABLE_PATH = Path(__file__).with_name("data") / "bone_maps.json"


class MappingError(ValueError):
    """The bones cannot be mapped onto the body; the message is one line meant for the user."""


@dataclass(frozen=True)
class BoneMap:
    """The result of mapping.

    Attributes:
        scheme: the naming scheme whose table was used, ``"structure"`` or ``"override"``.
        bone_class: ``{bone: class}`` for every mapped bone (armature order where it is known).
        found_by: ``{class: how}`` for every class mapped: ``"table:<scheme>"``, ``"structure"``
            or ``"override"``.
    """

    scheme: str
    bone_class: dict
    found_by: dict

    def bones_of(self, cls: str) -> list:
        return [bone for bone, c in self.bone_class.items() if c == cls]

    def classes(self) -> dict:
        """``{class: [bones]}`` in :data:`CLASSES` order (what an override takes)."""
        return {cls: self.bones_of(cls) for cls in CLASSES if cls in self.found_by}

    def one_sided(self) -> list:
        """The parts (``clavicle``, ``toe``, ...) mapped on one side of the body and not the other: a
        body is mirror-symmetric, so the two sides were likely cut differently (a helper or prop
        bone taken for a limb's end, a bone missing on one side)."""
        sided = {cls[:-2] for cls in self.found_by if cls.endswith(("_l", "_r"))}
        return sorted(part for part in sided if (f"{part}_l" in self.found_by) != (f"{part}_r" in self.found_by))

    def describe(self) -> str:
        """How the bones were found, in a few words: ``table cmu_motionbuilder``, ``structure``,
        ``structure; override for hand_l, hand_r``."""
        ways = {}
        for cls, how in self.found_by.items():
            ways.setdefault(how, []).append(cls)
        main = max(ways, key=lambda how: len(ways[how]))
        words = [main.replace(":", " ")] + [f"{how.replace(':', ' ')} for {', '.join(ways[how])}"
                                            for how in ways if how != main]
        return "; ".join(words)

    def to_json(self) -> dict:
        """The map-file document (see :func:`bone_map_from_json`)."""
        return {"format": MAP_FORMAT, "version": MAP_VERSION, "scheme": self.scheme,
                "classes": {cls: {"bones": bones, "found_by": self.found_by[cls]}
                            for cls, bones in self.classes().items()}}


def bone_map_from_json(data, origin: str = "bone map") -> BoneMap:
    """A :class:`BoneMap` from a map-file document, checked field by field.

    The document: ``{"format": "assimilate-bone-map", "version": 1, "scheme": NAME (optional),
    "classes": {CLASS: {"bones": [BONE, ...], "found_by": HOW (optional)}}}``. A class without
    ``found_by`` (a map written by hand) counts as an override; an empty bone list unmaps it.

    Raises:
        MappingError: anything else, in one line naming ``origin`` and the problem.
    """
    if not isinstance(data, dict):
        raise MappingError(f"{origin}: a bone map must be a JSON object")
    unknown = set(data) - {"format", "version", "scheme", "classes"}
    if unknown:
        raise MappingError(f"{origin}: unknown key(s) {', '.join(sorted(unknown))}")
    if data.get("format") != MAP_FORMAT or data.get("version") != MAP_VERSION:
        raise MappingError(f"{origin}: not a bone map (expected \"format\": \"{MAP_FORMAT}\", "
                           f"\"version\": {MAP_VERSION})")
    scheme = data.get("scheme", OVERRIDE)
    classes = data.get("classes")
    if not isinstance(scheme, str) or not scheme:
        raise MappingError(f"{origin}: 'scheme' must be a non-empty string")
    if not isinstance(classes, dict):
        raise MappingError(f"{origin}: 'classes' must be an object keyed by class")
    bone_class, found_by = {}, {}
    for cls, entry in classes.items():
        if cls not in CLASSES:
            raise MappingError(f"{origin}: unknown class '{cls}' (classes: {', '.join(CLASSES)})")
        if not isinstance(entry, dict) or set(entry) - {"bones", "found_by"}:
            raise MappingError(f"{origin}: class {cls} must be an object with 'bones' (and 'found_by')")
        bones, how = entry.get("bones"), entry.get("found_by", OVERRIDE)
        if not isinstance(bones, list) or not all(isinstance(b, str) and b for b in bones):
            raise MappingError(f"{origin}: class {cls}: 'bones' must be a list of bone names")
        if not isinstance(how, str) or not re.fullmatch(r"table:\w+|structure|override", how):
            raise MappingError(f"{origin}: class {cls}: 'found_by' must be table:SCHEME, structure or override")
        for bone in bones:
            if bone in bone_class:
                raise MappingError(f"{origin}: bone {bone} is given for both {bone_class[bone]} and {cls}")
            bone_class[bone] = cls
        found_by[cls] = how
    return BoneMap(scheme, bone_class, found_by)


def read_map_file(path) -> BoneMap:
    """A map file (JSON, never executed) as a :class:`BoneMap`; a bad file is one :class:`MappingError` line."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_MAP_BYTES:
            raise MappingError(f"{path.name}: {path.stat().st_size} bytes is too big for a bone map "
                               f"(at most {MAX_MAP_BYTES})")
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise MappingError(f"{path.name}: not a readable JSON bone map ({error})") from None
    return bone_map_from_json(data, origin=path.name)


def write_map_file(path, bone_map: BoneMap) -> None:
    """Write ``bone_map`` as a map file (through a temporary file: never half written)."""
    text = json.dumps(bone_map.to_json(), indent=1) + "\n"
    write_atomic(path, lambda file: file.write(text.encode("utf-8")))


@lru_cache(maxsize=1)
def schemes() -> dict:
    """The naming-scheme tables: ``{scheme: {"description", "prefixes", "priority", "bones"}}``."""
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


def _parts(bone_class: dict) -> set:
    return set(bone_class.values()) & set(PART_NAMES)


def _checked_override(override, names) -> dict:
    """``{class: [bones]}`` from an override, every class known and every bone in the armature."""
    checked = {}
    for cls, bones in (override or {}).items():
        if cls not in CLASSES:
            raise MappingError(f"unknown part '{cls}' in the bone map override (parts: {', '.join(CLASSES)})")
        bones = [bones] if isinstance(bones, str) else list(bones)
        missing = [b for b in bones if b not in names]
        if missing:
            raise MappingError(f"bone(s) {', '.join(missing)} given for {cls} are not in the armature")
        checked[cls] = bones
    return checked


def _table_matches(names, candidates) -> list:
    """``[(scheme, {bone: class})]``, best first: most parts, then priority, then most bones."""
    tables = schemes()
    matches = [(s, _match_scheme(names, tables[s])) for s in candidates]
    return sorted(matches, key=lambda m: (len(_parts(m[1])), tables[m[0]].get("priority", 0), len(m[1])), reverse=True)


def map_bones(skeleton: Skeleton, scheme: str | None = None, override: dict | None = None) -> BoneMap:
    """Map an armature's bones onto body classes.

    The tables come first (the fast path): the best match (most parts, then the higher
    ``priority``, then the most bones) that names every part and whose bones form a humanoid
    tree. Without one, the body is found by its structure. ``override`` then replaces classes
    one by one.

    Args:
        skeleton: the armature at rest (names, hierarchy and rest geometry).
        scheme: a scheme name from the tables (only its names are used), ``"structure"`` (the
            tables are skipped), or None (automatic).
        override: ``{class: bone name or [bone names]}``; each class named replaces what was found
            for it (an empty list unmaps it).

    Raises:
        MappingError: unknown scheme, class or bone, a scheme whose bones are not a humanoid
            tree, or parts left without a bone (all listed, and why the structure did not find them).
    """
    names = list(skeleton.names)
    tables = schemes()
    if scheme not in (None, STRUCTURE) and scheme not in tables:
        raise MappingError(f"unknown bone naming scheme '{scheme}' (known: {', '.join(tables)}, {STRUCTURE})")
    override = _checked_override(override, names)
    matches = _table_matches(names, [] if scheme == STRUCTURE else [scheme] if scheme else list(tables))
    base, how, reasons = _found(skeleton, matches, scheme, completing=bool(override))
    bone_class, found_by = dict(base), {cls: how for cls in base.values()}
    for cls, bones in override.items():
        bone_class = {b: c for b, c in bone_class.items() if c != cls and b not in bones}
        bone_class.update({b: cls for b in bones})
        found_by[cls] = OVERRIDE
    found_by = {cls: found_by[cls] for cls in CLASSES if cls in bone_class.values()}
    absent = [p for p in PART_NAMES if p not in found_by]
    if absent:
        if any(cls in override for cls in absent):
            reasons.append("unmapped by the override")
        elif not reasons:
            reasons.append(f"the {scheme} table names no bone of this armature for them")
        closest = matches[0][0] if matches and matches[0][1] else "none"
        raise MappingError(f"no bone found for part(s) {', '.join(absent)}: {'; '.join(reasons)}; closest naming "
                           f"scheme {closest}; map them explicitly, e.g. --map hand_l=BoneName")
    used = [h.split(":", 1)[1] for h in found_by.values() if h.startswith("table:")]
    return BoneMap(used[0] if used else STRUCTURE if STRUCTURE in found_by.values() else OVERRIDE,
                   {b: bone_class[b] for b in names if b in bone_class}, found_by)


def _found(skeleton: Skeleton, matches: list, scheme: str | None, completing: bool) -> tuple:
    """``({bone: class}, how, [reasons])`` before overrides: the first table match that names every
    part and forms a humanoid tree; else (unless a scheme is forced) the structure; else, for an
    override to complete, the best match the names give. ``reasons`` say why each way failed."""
    reasons = []
    for name, matched in matches:
        if len(_parts(matched)) == len(PART_NAMES):
            problem = tree_problem(skeleton, matched)
            if problem is None:
                return matched, f"table:{name}", reasons
            reasons.append(f"the {name} bones do not form a humanoid body: {problem}")
    if reasons and scheme not in (None, STRUCTURE):
        raise MappingError(reasons[0])
    if scheme in (None, STRUCTURE):
        try:
            return {bone: cls for cls, bones in find_body(skeleton).items() for bone in bones}, STRUCTURE, reasons
        except NotHumanoid as error:
            reasons.append(str(error))
    if matches and matches[0][1] and (completing or len(_parts(matches[0][1])) < len(PART_NAMES)):
        return matches[0][1], f"table:{matches[0][0]}", reasons
    return {}, OVERRIDE, reasons


def parse_map_arguments(items) -> dict:
    """``["hand_l=LeftWrist", "hand_l=lhand"]`` -> ``{"hand_l": ["LeftWrist", "lhand"]}``."""
    override = {}
    for item in items or []:
        cls, sep, bone = item.partition("=")
        if not sep or not cls or not bone:
            raise MappingError(f"--map takes PART=BONE, got '{item}'")
        override.setdefault(cls.strip(), []).append(bone.strip())
    return override


def present_override(override: dict | None, names) -> dict:
    """The bones of an override (``--map``) that the armature has, by class; a class none of whose
    bones it has is left out (the tables and the structure find it): one ``--map`` for a folder of
    clips of several rigs."""
    present = set(names)
    kept = {cls: [b for b in ([bones] if isinstance(bones, str) else bones) if b in present]
            for cls, bones in (override or {}).items()}
    return {cls: bones for cls, bones in kept.items() if bones}
