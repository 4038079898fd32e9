"""A motion library in Blender: a folder of .bvh files, or the actions of the open .blend.

Features of each clip (:mod:`engine.library`) are cached in ``<folder>/.assimilate-cache/``; a clip
whose cached features are missing, corrupt, of another format version or made from other bytes or
settings is analysed again (Blender's BVH importer, then the engine) and its cache rewritten.
Clips that cannot be read are reported (name and a one-line reason) and the rest go on. A folder
is read and ranked one clip at a time (:func:`rank_folder`): the memory does not grow with the
library. Every clip's bytes are hashed on every read.
"""
from __future__ import annotations

import contextlib
import io
from dataclasses import asdict, dataclass, field
from pathlib import Path

import bpy

from ..engine import library as engine_library
from ..engine.messages import one_line
from ..engine.outputs import same_file
from ..engine.parts import Preset, standard_preset
from ..engine.options import AnalysisOptions
from .clips import analyse_action, import_clip


@dataclass
class Library:
    """Clips read from a library: features (sorted by name; a folder's are streamed, see
    :func:`folder_features`), clips skipped and why, cache use."""

    features: list = field(default_factory=list)
    skipped: list = field(default_factory=list)  # (name, reason)
    hits: int = 0
    misses: int = 0


def analysis_settings(preset: Preset, options: AnalysisOptions) -> dict:
    """What the features depend on besides the clip's bytes (part of the cache key)."""
    return {"options": asdict(options), "mass": preset.mass, "preset": preset.to_json()}


def library_files(folder) -> list:
    """The .bvh files of a library folder, sorted by name; bad folders are refused with a message."""
    folder = Path(folder)
    if not folder.exists():
        raise ValueError(f"library folder does not exist: {folder}")
    if not folder.is_dir():
        raise ValueError(f"the library is not a folder: {folder}")
    files = sorted((p for p in folder.iterdir() if p.suffix.lower() == ".bvh" and p.is_file()), key=lambda p: p.name)
    if not files:
        raise ValueError(f"the library folder has no .bvh files: {folder}")
    return files


def scans(folder, path) -> bool:
    """Whether reading the library ``folder`` reads the files in folder ``path`` (its own files
    only: a subfolder is not read)."""
    return same_file(folder, path)


def _remove(obj) -> None:
    data = obj.data
    action = obj.animation_data.action if obj.animation_data else None
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        bpy.data.armatures.remove(data)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def bvh_features(path, preset: Preset, options: AnalysisOptions, key: str) -> engine_library.ClipFeatures:
    """Import and analyse one BVH file (its objects are removed again)."""
    obj = import_clip(path, options)
    try:
        analysis = analyse_action(obj, obj.animation_data.action, preset, options)
        return engine_library.features_from_analysis(analysis, Path(path).name, key, [b.name for b in obj.data.bones])
    finally:
        _remove(obj)


def _cache_file(path: Path, settings: dict) -> Path:
    """Where a library file's features are cached (its folder's cache, these settings)."""
    return engine_library.cache_path(path.parent / engine_library.CACHE_DIR, path.name, settings)


def _digest(path: Path):
    """The SHA-256 of a file's bytes, or the OSError that reading it raised."""
    try:
        return engine_library.file_digest(path)
    except OSError as error:
        return error


def _read_clip(path: Path, preset: Preset, options: AnalysisOptions, tally: Library):
    """One .bvh file's features, from the cache where it is valid (the file's bytes hashed, the
    entry's checksum checked), else analysed and cached; None if the file cannot be read (the
    reason goes to ``tally.skipped``; hits and misses are counted). The clip's own map file is
    part of its settings (and so of its cache key)."""
    try:
        options = options.for_clip(path)
    except ValueError as error:
        tally.skipped.append((path.name, one_line(error)))
        return None
    settings = analysis_settings(preset, options)
    where = _cache_file(path, settings)
    digest = _digest(path)
    if isinstance(digest, OSError):
        tally.skipped.append((path.name, f"cannot be read ({digest.strerror or digest})"))
        return None
    key = engine_library.cache_key(digest, settings)
    features = engine_library.load_features(where, key)
    if features is not None:
        tally.hits += 1
        return features
    tally.misses += 1
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            features = bvh_features(path, preset, options, key)
    except (ValueError, RuntimeError, OSError) as error:
        tally.skipped.append((path.name, one_line(error)))
        return None
    try:
        engine_library.save_features(where, features)
    except (OSError, ValueError):
        pass  # a read-only library (or features JSON cannot hold) still ranks, only slower next time
    return features


def folder_features(folder, preset: Preset | None = None, options: AnalysisOptions = AnalysisOptions(),
                    tally: Library | None = None, read: dict | None = None, progress=None):
    """The features of every .bvh file in ``folder``, in name order, one at a time (a generator: a
    library of any size is ranked holding one clip's features). Cache use and the files skipped
    are counted in ``tally``; ``read`` maps file names to features already read (not read again);
    ``progress(done, total, name, analysed)`` is called after each file (``analysed``: it was not
    in the cache). A bad folder raises ``ValueError`` at the first clip asked for."""
    preset = preset or standard_preset()
    tally = tally if tally is not None else Library()
    files = library_files(folder)
    for done, path in enumerate(files, start=1):
        misses = tally.misses
        features = read[path.name] if read and path.name in read else _read_clip(path, preset, options, tally)
        if progress is not None:
            progress(done, len(files), path.name, tally.misses > misses)
        if features is not None:
            yield features


def stale_files(folder, preset: Preset | None = None, options: AnalysisOptions = AnalysisOptions()) -> list:
    """The .bvh files of ``folder`` whose cached features are missing or not made from the file's
    bytes as they are now with these settings (its map file's included): the ones a read would
    analyse. From each cache file's header alone (a damaged one that passes is still caught, and
    analysed, on reading)."""
    stale = []
    for path in library_files(folder):
        digest = _digest(path)
        try:
            settings = analysis_settings(preset or standard_preset(), options.for_clip(path))
        except ValueError:
            settings = None
        if settings is None or isinstance(digest, OSError) or not engine_library.cache_is_current(
                _cache_file(path, settings), engine_library.cache_key(digest, settings)):
            stale.append(path)
    return stale


def cache_files(paths, preset: Preset | None = None, options: AnalysisOptions = AnalysisOptions()) -> None:
    """Analyse and cache the features of ``paths`` (library files) where their cache is not valid
    (the features are not kept; a file that cannot be read is left for the reading to report)."""
    preset, tally = preset or standard_preset(), Library()
    for path in paths:
        _read_clip(Path(path), preset, options, tally)


def rank_folder(folder, reference_path, frame, offset, preset: Preset | None = None,
                options: AnalysisOptions = AnalysisOptions(), progress=None) -> tuple:
    """Rank the library ``folder`` for I = ``frame`` (None: the first) of the clip ``reference_path``
    (one of the library's, or another file) and G = I moved by ``offset``, reading one clip at a
    time: ``(candidates, tally, other, reference, start)``; ``tally`` the cache use and the clips
    that could not be read, ``other`` the clips of another body structure (name, reason).
    ``progress``: as :func:`folder_features`'s."""
    preset = preset or standard_preset()
    folder, reference_path, tally = Path(folder), Path(reference_path), Library()
    read = {}
    if reference_path.resolve().parent == folder.resolve() and reference_path.suffix.lower() == ".bvh":
        reference = _read_clip(reference_path, preset, options, tally)  # counted once, as the library's
        if reference is None:
            raise ValueError(f"--start clip cannot be read: {dict(tally.skipped)[reference_path.name]}")
        read[reference_path.name] = reference
    else:
        own = options.for_clip(reference_path)
        key = engine_library.cache_key(engine_library.file_digest(reference_path), analysis_settings(preset, own))
        reference = bvh_features(reference_path, preset, own, key)
    start = reference.state(reference.state_index(frame))
    other = []
    clips = with_structure(folder_features(folder, preset, options, tally, read, progress), reference, other)
    return engine_library.rank(clips, start, tuple(offset)), tally, other, reference, start


def action_features(obj, actions, preset: Preset | None = None, options: AnalysisOptions = AnalysisOptions()
                    ) -> Library:
    """Features of actions played on the armature ``obj`` (the open .blend's library; not cached on
    disk: an action has no file, so the key is its name and keyframe data, kept in memory)."""
    preset = preset or standard_preset()
    out = Library()
    bones = [b.name for b in obj.data.bones]
    settings = analysis_settings(preset, options)
    for action in sorted(actions, key=lambda a: a.name):
        key = engine_library.cache_key(_action_digest(action), settings)
        cached = _MEMORY.get((action.name, key))
        if cached is not None:
            out.hits += 1
            out.features.append(cached)
            continue
        out.misses += 1
        try:
            analysis = analyse_action(obj, action, preset, options)
        except (ValueError, RuntimeError) as error:
            out.skipped.append((action.name, one_line(error)))
            continue
        features = engine_library.features_from_analysis(analysis, action.name, key, bones)
        _MEMORY[(action.name, key)] = features
        out.features.append(features)
    return out


_MEMORY: dict = {}


def _action_digest(action) -> str:
    import hashlib

    from .armature_data import action_fcurves

    digest = hashlib.sha256()
    for fc in sorted(action_fcurves(action, None), key=lambda f: (f.data_path, f.array_index)):
        digest.update(f"{fc.data_path}[{fc.array_index}]".encode())
        values = [0.0] * (2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", values)
        digest.update(repr(values).encode())
    return digest.hexdigest()


def structure(features) -> tuple:
    """What makes two clips' states comparable: the mapped segments (their part classes) and tree."""
    return tuple(features.body.segment_class), tuple(int(p) for p in features.body.parents)


def with_structure(features, reference, other: list):
    """The clips of ``features`` (any iterable, consumed lazily) with the reference's segment
    structure; the others go to ``other`` as ``(name, reason)``.

    I and G are a reference clip's states (root position, per-segment rotations from rest), so only
    clips whose bones map onto the same segments in the same tree can be compared with them (the
    bone names may differ: a CMU and a Mixamo rig of the same layout compare).
    """
    want = structure(reference)
    for clip in features:
        if structure(clip) == want:
            yield clip
        else:
            other.append((clip.name, f"its bones map onto another body ({clip.body.segment_count} segments) "
                                     f"than the reference's ({reference.body.segment_count}): only clips of the "
                                     "reference's body structure are ranked"))
