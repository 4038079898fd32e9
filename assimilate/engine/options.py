"""One home for every default a front end offers, and how a clip is read.

The command line's options, the panel's properties, the batch's tasks and the engine's own
signatures all read their defaults here, so that each is spelled once.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from .body import UNITS
from .mapping import present_override, read_map_file

STATE_RATE = 30.0  # states per second: the paper's 82-state walk is about that
CUTOFF = 6.0  # Hz: Winter's usual low-pass cut-off for gait
SEARCH_BUDGET = 400  # nodes the complement search may expand per gap
GOAL_OFFSET = (0.0, 3.0, 0.0)  # m: right, forward, up from I's facing (the paper's experiment: 3 m ahead)
PAPER_PRESETS = ("standard", "strong-muscles", "weak-segments")  # the paper's three characters


@dataclass(frozen=True)
class AnalysisOptions:
    """How to read a clip: state rate (Hz), filter cut-off (Hz, None = off), units, bone map, and
    which frames of a BVH file (``(first, last)``, 1-based; None = all).

    ``bone_override`` is the ``--map``; with ``map_where_present`` (a folder of clips) each clip
    takes only the entries whose bones it has. ``map_file`` is the clip's own map file's classes
    (``CLIP.map.json`` beside it, see :meth:`for_clip`), applied over the ``--map``.
    """

    rate: float = STATE_RATE
    cutoff: float | None = CUTOFF
    units: str = "auto"  # auto or a key of body.UNITS
    scheme: str | None = None
    bone_override: dict | None = None
    height: float | None = None
    map_where_present: bool = False
    map_file: dict | None = None
    frames: tuple | None = None

    def for_clip(self, path) -> "AnalysisOptions":
        """These options for the clip file ``path``: with its map file's classes when it has one (a
        bad map file is a ``MappingError``, one line)."""
        map_file = map_file_of(path)
        if not map_file.is_file():
            return self
        return replace(self, map_file=read_map_file(map_file).classes())

    def unit_scale(self) -> float | None:
        """Metres per armature unit of :attr:`units` (None: detect them, ``auto``)."""
        if self.units == "auto":
            return None
        if self.units not in UNITS:
            raise ValueError(f"unknown units '{self.units}' (use auto, {', '.join(UNITS)})")
        return UNITS[self.units]

    def override_for(self, names) -> dict | None:
        """The bone map override for an armature with bones ``names``: the ``--map`` (only the bones
        it has, in a folder), then the clip's map file."""
        given = present_override(self.bone_override, names) if self.map_where_present else self.bone_override
        return {**(given or {}), **(self.map_file or {})} or None


def map_file_of(path) -> Path:
    """Where a clip's own map file is: ``CLIP.map.json`` beside ``CLIP.bvh``."""
    path = Path(path)
    return path.with_name(path.stem + ".map.json")
