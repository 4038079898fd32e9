"""A run from files, as the command line's ``run`` and each clip of a batch describe it: the clips,
the character rig, the characters and the files to write. Plain data (no Blender): the batch
sends it to its clip processes as JSON, and :mod:`blender.headless` carries it out."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from .engine.options import GOAL_OFFSET, SEARCH_BUDGET, AnalysisOptions
from .engine.outputs import OutputPlan
from .engine.parts import preset_from_json

# Blender installs an extension as the package ``bl_ext.<repository>.<id>``: its folder (this one's
# parent) is Blender's to manage, and nothing a command writes goes there.
EXTENSION_FOLDER = Path(__file__).resolve().parents[1] if (__package__ or "").startswith("bl_ext.") else None


def output_plan() -> OutputPlan:
    """An :class:`engine.outputs.OutputPlan` that refuses outputs in the installed extension's folder."""
    return OutputPlan(protected=EXTENSION_FOLDER)


@dataclass(frozen=True)
class Target:
    """The character rig: an armature ``object_name`` of the .blend ``blend``, the rest skeleton of
    the capture ``bvh``, or a rig made of the analytic body of the preset ``body`` (its lengths);
    ``override`` maps some of its parts by hand."""

    blend: Path | None = None
    object_name: str | None = None
    bvh: Path | None = None
    override: dict | None = None
    body: str | None = None

    def files(self) -> list:
        return [p for p in (self.blend, self.bvh) if p is not None]

    def describe(self) -> str:
        if self.blend is not None:
            return f"{self.blend.name}:{self.object_name}"
        return self.bvh.name if self.bvh is not None else f"the {self.body} body"


@dataclass(frozen=True)
class Outputs:
    """The files a run writes: the .blend, the report, and per character a BVH (may be none)."""

    blend: Path
    report: Path
    bvh: dict = field(default_factory=dict)  # character -> path

    def planned(self, plan: OutputPlan) -> None:
        plan.write(self.blend, "--out")
        plan.write(self.report, "the report")
        for name, path in self.bvh.items():
            plan.write(path, f"the BVH of {name}")


def bvh_paths(bvh: Path, characters) -> dict:
    """``{character: .bvh path}``: ``bvh`` for one character, ``STEM-NAME.bvh`` for several."""
    names = list(characters)
    if len(names) == 1:
        return {names[0]: bvh}
    return {name: bvh.with_name(f"{bvh.stem}-{name}.bvh") for name in names}


@dataclass(frozen=True)
class FileRun:
    """A run from files: I is ``start_frame`` of ``start_clip`` (None: the source; frame None: its
    first) or the rest pose (``start_rest``); G is I moved by ``goal_offset``, with the pose of
    ``goal_frame`` of ``goal_clip`` if given."""

    source: Path
    outputs: Outputs
    characters: dict  # name -> Preset
    options: AnalysisOptions = AnalysisOptions()
    start_clip: Path | None = None
    start_frame: float | None = None
    start_rest: bool = False
    goal_offset: tuple = GOAL_OFFSET
    goal_clip: Path | None = None
    goal_frame: float | None = None
    budget: int = SEARCH_BUDGET
    target: Target | None = None
    preset_files: tuple = ()  # the presets' files: inputs too
    timings: bool = True  # the report holds the seconds each stage took (a batch's does not: it repeats)

    def plan(self) -> OutputPlan:
        """The run's outputs checked against its inputs (:class:`engine.outputs.OutputPlan`), before
        anything is read."""
        plan = output_plan()
        plan.read(self.source, self.start_clip, self.goal_clip, *(self.target.files() if self.target else ()),
                  *self.preset_files)
        self.outputs.planned(plan)
        plan.check()
        return plan

    def to_json(self) -> dict:
        """The run as JSON (paths as strings, presets as their documents), for a batch's clip process."""
        data = asdict(self)
        data["characters"] = {name: preset.to_json(exact=True) for name, preset in self.characters.items()}
        return _strings(data)

    @classmethod
    def from_json(cls, data: dict) -> "FileRun":
        outputs, target, options = data["outputs"], data.get("target"), data["options"]
        return cls(source=Path(data["source"]),
                   outputs=Outputs(Path(outputs["blend"]), Path(outputs["report"]),
                                   {name: Path(p) for name, p in outputs["bvh"].items()}),
                   characters={name: preset_from_json(doc) for name, doc in data["characters"].items()},
                   options=AnalysisOptions(**{**options, "frames": _tuple(options["frames"])}),
                   start_clip=_path(data["start_clip"]), start_frame=data["start_frame"],
                   start_rest=data["start_rest"], goal_offset=tuple(data["goal_offset"]),
                   goal_clip=_path(data["goal_clip"]), goal_frame=data["goal_frame"], budget=data["budget"],
                   target=None if target is None else Target(_path(target["blend"]), target["object_name"],
                                                             _path(target["bvh"]), target["override"],
                                                             target["body"]),
                   preset_files=tuple(Path(p) for p in data["preset_files"]), timings=data["timings"])


def _path(value):
    return None if value is None else Path(value)


def _tuple(value):
    return None if value is None else tuple(value)


def _strings(value):
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {key: _strings(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strings(item) for item in value]
    return value
