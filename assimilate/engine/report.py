"""The run report: what the stages found and how good the result is, as frozen dataclasses.

One report is built per run (:func:`engine.run.run_clip`); the command line, the batch and the
panel read its attributes and turn it into text with :mod:`report_text`. ``to_json`` gives the
document the README documents (``report.json``, the panel's stored last run), ``from_json`` reads
it back: the keys are spelled here and nowhere else.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields


class Record:
    """JSON for a dataclass of numbers, strings, lists, dicts and other records: ``to_json`` leaves
    out None fields; ``from_json`` reads nested records by :attr:`NESTED` (field -> record class, or
    ``(dict, class)`` for a dict of records)."""

    NESTED: dict = {}
    TUPLES: tuple = ()  # list fields read back as tuples

    def to_json(self) -> dict:
        return {f.name: _json(getattr(self, f.name)) for f in fields(self) if getattr(self, f.name) is not None}

    @classmethod
    def from_json(cls, data: dict):
        known = {f.name for f in fields(cls)}
        values = {}
        for name, value in data.items():
            if name not in known:
                continue
            kind = cls.NESTED.get(name)
            if isinstance(kind, tuple):
                value = {key: kind[1].from_json(item) for key, item in value.items()}
            elif kind is not None and value is not None:
                value = kind.from_json(value)
            values[name] = tuple(value) if isinstance(value, list) and name in cls.TUPLES else value
        return cls(**values)


def _json(value):
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, dict):
        return {key: _json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(item) for item in value]
    return value


@dataclass(frozen=True)
class GoalDistance(Record):
    """m: how near G the source's path passes, before and after it is bent toward G."""

    straight: float
    bent: float


@dataclass(frozen=True)
class Placement(Record):
    bend_deg: float
    goal_distance_m: GoalDistance
    NESTED = {"goal_distance_m": GoalDistance}


@dataclass(frozen=True)
class Identified(Record):
    """S* and S** as source frames (``s_star``, ``s_star_star``) and states, and their h."""

    s_star: float
    s_star_star: float
    s_star_state: int
    s_star_star_state: int
    h_start: float
    h_goal: float


@dataclass(frozen=True)
class Lengths(Record):
    """States of each piece (the later ones None where the run stopped early)."""

    M_S: int
    M_R: int
    M_C0: int | None = None
    M_C1: int | None = None
    M_T: int | None = None


@dataclass(frozen=True)
class Search(Record):
    """Per gap (M_C0, M_C1): nodes expanded and the gap's cost before and after the complement."""

    expanded: tuple
    gap_cost_before: tuple
    gap_cost_after: tuple
    budget: int
    TUPLES = ("expanded", "gap_cost_before", "gap_cost_after")


@dataclass(frozen=True)
class Costs(Record):
    """W^2: M_T's transition costs g and estimates h summed, their ratio, the natural threshold."""

    g: float
    h: float
    h_over_g: float
    natural_threshold: float


@dataclass(frozen=True)
class Seconds(Record):
    identify: float
    complement: float | None = None
    compose: float | None = None
    adapt: dict | None = None  # character -> s


@dataclass(frozen=True)
class SoleHeight(Record):
    """cm over the states where a foot stands (:func:`stages.quality.planted_sole_height`)."""

    median: float | None
    min: float | None
    max: float | None


@dataclass(frozen=True)
class Quality(Record):
    """One character's result as an animator would check it (:mod:`stages.quality`)."""

    goal_root_error_cm: float
    goal_joint_error_deg: float
    junction_jump_ratio: float
    junction_jump_ratios: dict  # state of M_T (as a string) -> ratio
    foot_skate_cm_per_frame: float
    penetration_cm: float
    planted_sole_height_cm: SoleHeight
    residual_force_peak_N: float
    residual_force_rms_N: float
    NESTED = {"planted_sole_height_cm": SoleHeight}


@dataclass(frozen=True)
class CaptureQuality(Record):
    """The capture's own foot skate, penetration and residual force over the states a run reuses
    (M_R), on the body the stages ran on: what each result's :class:`Quality` is compared with."""

    foot_skate_cm_per_frame: float
    penetration_cm: float
    residual_force_peak_N: float
    residual_force_rms_N: float


@dataclass(frozen=True)
class Adaptation(Record):
    """What adapt chose for a character: the objective before and after, each part's amplitude
    (1 = as M_T moves it) and the root's bob and surge, between the ramps."""

    objective_before: float
    objective_after: float
    amplitude: dict
    bob: float
    surge: float


@dataclass(frozen=True)
class Retargeting(Record):
    """The character rig: its name, bone map (class -> bones), how it was found, its legs' length
    over the capture's, its mean stride over the capture's over the reused states M_R (None without
    two footholds a foot), and whether its keys were baked onto controls (a generated Rigify rig:
    the Blender layer knows)."""

    target: str
    map: dict
    found_by: str
    leg_length_ratio: float
    stride_ratio: float | None
    baked_onto_controls: bool = False


@dataclass(frozen=True)
class Source(Record):
    action: str
    frames: int
    rate_hz: float
    states: int
    state_rate_hz: float
    units: str
    clip: str | None = None


@dataclass(frozen=True)
class Report(Record):
    """A run's report (the fields of later stages None where it stopped early)."""

    placement: Placement
    identify: Identified
    lengths: Lengths
    seconds: Seconds | None = None  # None in a batch's clip reports (the same from run to run)
    notes: tuple = ()
    search: Search | None = None
    costs: Costs | None = None
    quality: dict = field(default_factory=dict)  # character -> Quality
    range_of_motion: dict = field(default_factory=dict)  # character -> {part: degrees}
    adaptation: dict = field(default_factory=dict)  # character -> Adaptation (not the standard one)
    source: Source | None = None
    mapping: dict | None = None  # the capture's bone map, as a map file holds it
    characters: dict | None = None  # character -> preset document
    actions: dict | None = None  # label -> Action name (Blender)
    retarget: Retargeting | None = None
    capture: CaptureQuality | None = None  # the capture's own figures over M_R
    markers: dict | None = None  # timeline marker -> scene frame (Blender)
    NESTED = {"placement": Placement, "identify": Identified, "lengths": Lengths, "seconds": Seconds,
              "search": Search, "costs": Costs, "quality": (dict, Quality), "adaptation": (dict, Adaptation),
              "source": Source, "retarget": Retargeting, "capture": CaptureQuality}
    TUPLES = ("notes",)
