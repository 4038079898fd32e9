"""The paper's body parts and character presets (mass, length, muscle strength C_m, segment strength C_b).

A *part* is one of the 18 mass-carrying regions of the paper's standard character (Fig. 4 of
the paper, METHOD.md). Limb parts come in pairs with ``_l`` / ``_r`` suffixes. These names are used
everywhere: presets, the command line, reports and the Blender panel.

A *preset* fixes the character: total mass (kg), height (m) or ``None`` to keep the clip's
own height, and per part a mass share (fraction of total mass), a length (m, used to build the
analytic standard body) and the strength ratios C_m and C_b (1.0 = the standard character).
Presets are JSON (``presets/NAME.json``); they are parsed and validated, never executed.
"""
from __future__ import annotations

import itertools
import json
import math
import re
import statistics
from dataclasses import dataclass, field, replace
from pathlib import Path

from .messages import one_line, quote

AXIAL_PARTS = ("head", "thoracic", "lumbar", "pelvis")
LIMB_PARTS = ("upperarm", "forearm", "hand", "thigh", "calf", "foot")
PART_NAMES = AXIAL_PARTS + tuple(f"{limb}_{side}" for limb in LIMB_PARTS for side in ("l", "r"))

# The paper's standard character (Fig. 4): whole body 60 kg, 1.85 m. Limb rows are per side.
STANDARD_MASS_KG = 60.0
STANDARD_HEIGHT_M = 1.85
_STANDARD_TABLE = {  # part: (mass kg, length m)
    "head": (7.80, 0.18), "thoracic": (14.40, 0.27), "lumbar": (7.44, 0.13), "pelvis": (6.60, 0.24),
    "upperarm": (1.80, 0.29), "forearm": (0.60, 0.29), "hand": (0.48, 0.11),
    "thigh": (6.00, 0.43), "calf": (2.40, 0.52), "foot": (0.60, 0.14),
}

# The shipped presets lie beside the package, <root>/presets next to <root>/assimilate, in the
# repository and in the extension's zip alike (the manifest's build ships the folder).
PRESET_DIR = Path(__file__).resolve().parents[2] / "presets"

# What a preset may hold: a person's mass and height, strengths within a factor of 100 of the
# standard's (beyond these the dynamics overflow: a mass of 1e308 kg gives NaN forces).
MASS_KG = (1.0, 1000.0)
HEIGHT_M = (0.3, 3.0)
STRENGTH = (0.01, 100.0)  # C_m and C_b
MASS_SHARE = (1e-4, 1.0)
LENGTH_M = (1e-3, 3.0)
MAX_PRESET_BYTES = 1 << 20
MAX_PRESET_DEPTH = 8  # nested objects and lists (a preset has 3 levels)
MAX_NAME = 63  # characters of a preset's name (Blender's name length)
MAX_DESCRIPTION = 1000
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


class PresetError(ValueError):
    """A preset that cannot be used; the message is one line meant for the user."""


@dataclass(frozen=True)
class PartParameters:
    """One part of a character: mass share (fraction of the total), length (m), C_m, C_b."""

    mass_share: float
    length: float
    C_m: float = 1.0
    C_b: float = 1.0


@dataclass(frozen=True)
class Preset:
    """A character: name, total mass (kg), height (m, None = the clip's own) and per-part values."""

    name: str
    mass: float
    height: float | None
    parts: dict = field(default_factory=dict)  # part name -> PartParameters
    description: str = ""

    def part_mass(self, part: str) -> float:
        """Mass of one part in kg."""
        return self.mass * self.parts[part].mass_share

    def with_strengths(self, C_m: dict | None = None, C_b: dict | None = None) -> "Preset":
        """A copy with some parts' C_m / C_b replaced (``{part: value}``), validated."""
        parts = dict(self.parts)
        for key, values in (("C_m", C_m or {}), ("C_b", C_b or {})):
            for part, value in values.items():
                _check_part(part)
                parts[part] = replace(parts[part], **{key: bounded(value, STRENGTH, f"{key} of {part}")})
        return replace(self, parts=parts)

    def to_json(self, *, exact: bool = False) -> dict:
        """The preset document :func:`preset_from_json` reads. Mass shares are rounded to 6 decimals
        for people to read; ``exact`` keeps them as they are, so that reading the document gives
        back an equal preset (the motion library's cache stores a body's preset this way)."""
        return {
            "name": self.name, "description": self.description, "mass_kg": self.mass,
            "height_m": self.height,
            "parts": {p: {"mass_share": v.mass_share if exact else round(v.mass_share, 6), "length_m": v.length,
                          "C_m": v.C_m, "C_b": v.C_b}
                      for p, v in self.parts.items()},
        }


def standard_preset() -> Preset:
    """The paper's standard character, exactly as in its Fig. 4 (C_m = C_b = 1 everywhere)."""
    parts = {}
    for part in PART_NAMES:
        mass, length = _STANDARD_TABLE[part.rsplit("_", 1)[0] if part.endswith(("_l", "_r")) else part]
        parts[part] = PartParameters(mass / STANDARD_MASS_KG, length)
    return Preset("standard", STANDARD_MASS_KG, STANDARD_HEIGHT_M, parts,
                  "The paper's standard character (Fig. 4): 60 kg, 1.85 m, C_m = C_b = 1.")


def preset_from_json(data: dict, *, origin: str = "preset") -> Preset:
    """Validate a preset document and build a :class:`Preset`.

    Every field is optional except ``name``; missing parts and fields take the standard
    character's values. Unknown parts or keys, non-numbers, and numbers outside a person's bounds
    (:data:`MASS_KG`, :data:`HEIGHT_M`, :data:`STRENGTH`, :data:`MASS_SHARE`, :data:`LENGTH_M`)
    are refused with a :class:`PresetError` naming the problem (quoting at most
    :data:`messages.QUOTE_LIMIT` characters of what was found).
    """
    if not isinstance(data, dict):
        raise PresetError(f"{origin}: a preset must be a JSON object")
    unknown = set(data) - {"name", "description", "mass_kg", "height_m", "parts"}
    if unknown:
        raise PresetError(f"{origin}: unknown key(s) {quote(', '.join(sorted(map(str, unknown))))}")
    base = standard_preset()
    name = data.get("name", Path(origin).stem)
    if not isinstance(name, str) or not name or len(name) > MAX_NAME:
        raise PresetError(f"{origin}: 'name' must be a non-empty string of at most {MAX_NAME} characters, "
                          f"got {quote(name)}")
    mass = bounded(data.get("mass_kg", base.mass), MASS_KG, f"{origin}: mass_kg")
    height = data.get("height_m", base.height)
    height = None if height is None else bounded(height, HEIGHT_M, f"{origin}: height_m")
    parts_data = data.get("parts", {})
    if not isinstance(parts_data, dict):
        raise PresetError(f"{origin}: 'parts' must be an object keyed by part name")
    parts = dict(base.parts)
    for part, values in parts_data.items():
        _check_part(part, origin)
        if not isinstance(values, dict):
            raise PresetError(f"{origin}: part {part} must be an object")
        bad = set(values) - {"mass_share", "length_m", "C_m", "C_b"}
        if bad:
            raise PresetError(f"{origin}: part {part} has unknown key(s) {quote(', '.join(sorted(map(str, bad))))}")
        current = parts[part]
        parts[part] = PartParameters(
            bounded(values.get("mass_share", current.mass_share), MASS_SHARE, f"{origin}: {part}.mass_share"),
            bounded(values.get("length_m", current.length), LENGTH_M, f"{origin}: {part}.length_m"),
            bounded(values.get("C_m", current.C_m), STRENGTH, f"{origin}: {part}.C_m"),
            bounded(values.get("C_b", current.C_b), STRENGTH, f"{origin}: {part}.C_b"),
        )
    total = sum(p.mass_share for p in parts.values())
    if abs(total - 1.0) > 1e-3:
        raise PresetError(f"{origin}: mass shares add up to {total:.4f}, not 1")
    description = data.get("description", "")
    if not isinstance(description, str) or len(description) > MAX_DESCRIPTION:
        raise PresetError(f"{origin}: 'description' must be a string of at most {MAX_DESCRIPTION} characters")
    return Preset(name, mass, height, parts, description)


PROPORTION_TOLERANCE = 0.02  # part lengths' ratios to the standard's this close count as the same proportions


def proportions_note(preset: Preset, rig: str) -> str | None:
    """A line for people when ``preset``'s part lengths are not in the standard character's
    proportions (their ratios to the standard's lengths more than 2 % apart, e.g. a child's
    shorter legs); None otherwise. A character has the bones of the rig it goes on (``rig``, in
    words; :meth:`Body.with_preset`): only its masses and strengths apply (a rig made of the
    preset's own analytic body has its proportions)."""
    standard = standard_preset()
    ratio = {part: preset.parts[part].length / standard.parts[part].length for part in PART_NAMES}
    typical = statistics.median(ratio.values())
    odd = {part.rsplit("_", 1)[0] if part.endswith(("_l", "_r")) else part: r / typical
           for part, r in ratio.items() if abs(r / typical - 1.0) > PROPORTION_TOLERANCE}
    if not odd:
        return None
    what = ", ".join(f"{part} {r:.2f}" for part, r in sorted(odd.items()))
    return (f"{preset.name}: its proportions ({what} x the standard's length, for its size) are not applied: the "
            f"character has the bones of {rig}; its masses and strengths apply")


def preset_file(name_or_path: str | Path, preset_dir: Path = PRESET_DIR) -> Path:
    """The file of a preset given by name (``presets/NAME.json``) or by path to a JSON file."""
    text = str(name_or_path)
    path = Path(text)
    if text.endswith(".json") or path.is_file():
        return path
    path = preset_dir / f"{text}.json"
    if not path.is_file():
        known = ", ".join(list_presets(preset_dir)) or "none"
        raise PresetError(f"unknown preset {quote(text)} (known: {known})")
    return path


def load_preset(name_or_path: str | Path, preset_dir: Path = PRESET_DIR) -> Preset:
    """A preset by name (``presets/NAME.json``) or by path to a JSON file, refused (PresetError)
    when it is larger than :data:`MAX_PRESET_BYTES`, nested deeper than :data:`MAX_PRESET_DEPTH`,
    not JSON, or not a valid preset (:func:`preset_from_json`)."""
    path = preset_file(name_or_path, preset_dir)
    try:
        if path.stat().st_size > MAX_PRESET_BYTES:
            raise PresetError(f"{path.name}: larger than {MAX_PRESET_BYTES >> 20} MB, more than a preset holds")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PresetError(f"preset file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise PresetError(f"{path.name}: not a valid JSON preset ({error})") from None
    if _depth(text) > MAX_PRESET_DEPTH:
        raise PresetError(f"{path.name}: nested more than {MAX_PRESET_DEPTH} levels deep (a preset has 3)")
    try:
        data = json.loads(text)
    except ValueError as error:  # JSONDecodeError, or an integer of more digits than Python converts
        raise PresetError(f"{path.name}: not a valid JSON preset ({one_line(error)[:120]})") from None
    return preset_from_json(data, origin=path.name)


def _depth(text: str) -> int:
    """How deep JSON ``text``'s objects and lists nest (brackets inside strings do not count)."""
    steps = (1 if c in "[{" else -1 for c in re.findall(r"[\[\]{}]", _STRING.sub('""', text)))
    return max(itertools.accumulate(steps, initial=0))


def list_presets(preset_dir: Path = PRESET_DIR) -> list:
    """Names of the presets shipped in ``presets/``."""
    return sorted(p.stem for p in preset_dir.glob("*.json")) if preset_dir.is_dir() else []


def _check_part(part, origin: str = "") -> None:
    if part not in PART_NAMES:
        prefix = f"{origin}: " if origin else ""
        raise PresetError(f"{prefix}unknown part {quote(part)} (parts: {', '.join(PART_NAMES)})")


def bounded(value, bounds: tuple, what: str) -> float:
    """``value`` as a float, refused (PresetError) unless it is a number within ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PresetError(f"{what} must be a number, got {quote(value)}")
    low, high = bounds
    try:
        number = float(value)
    except OverflowError:  # an integer too large for a float
        number = math.inf
    if not low <= number <= high:  # NaN fails too
        raise PresetError(f"{what} must be a number from {low:g} to {high:g}, got {quote(value)}")
    return number
