"""Where a command writes: its outputs checked against its inputs before anything runs, then
written all or nothing.

A command names what it reads (:meth:`OutputPlan.read`) and what it will write
(:meth:`OutputPlan.write`) and calls :meth:`OutputPlan.check` before it reads anything: an output
that is one of the inputs (the same file by its path, through a link, or by case on a file system
that ignores case), two outputs that are one file, an output that names a folder, lies under a
file or in a folder that cannot be written is refused in one line (:class:`OutputError`). The
files are then written inside :meth:`OutputPlan.writing`: each to a temporary file beside it
(created with the user's umask, as the file itself would be: not ``mkstemp``'s 0600), and all
renamed to their names once every one is written. On any failure the temporaries, and the
folders the plan made, are removed, and the files from before are left as they were. No folder
is made before that.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import secrets
from pathlib import Path

_TOKEN = 8  # hex digits of a temporary's name


class OutputError(ValueError):
    """An output that cannot be written as asked; the message is one line meant for the user."""


def _temporary_name(path: Path) -> Path:
    """``STEM.<token>.part.SUFFIX`` beside ``path`` (the suffix kept: Blender and numpy write by it)."""
    return path.with_name(f"{path.stem}.{secrets.token_hex(_TOKEN // 2)}.part{path.suffix}")


def temporaries_of(path) -> list:
    """The temporary files of output ``path`` that a stopped writer left behind (Blender's own
    ``<file>@`` next to them included)."""
    path = Path(path)
    pattern = re.compile(re.escape(path.stem) + rf"\.[0-9a-f]{{{_TOKEN}}}\.part" + re.escape(path.suffix) + "@?")
    if not path.parent.is_dir():
        return []
    return sorted(p for p in path.parent.iterdir() if pattern.fullmatch(p.name))


class Writing:
    """The temporaries of one set of outputs: :meth:`commit` renames them all, :meth:`discard`
    removes those not renamed."""

    def __init__(self):
        self._pending = []  # (temporary, target)

    def temporary(self, target) -> Path:
        """A path beside ``target`` that no file has, to write ``target`` to (its writer creates it,
        as any new file, with mode 0666 less the umask; Blender would keep a file already there as
        a ``.blend1`` backup)."""
        target = Path(target)
        candidate = _temporary_name(target)
        while candidate.exists():
            candidate = _temporary_name(target)
        self._pending.append((candidate, target))
        return candidate

    def text(self, target, text: str) -> None:
        with open(self.temporary(target), "x", encoding="utf-8") as file:
            file.write(text)

    def json(self, target, document) -> None:
        self.text(target, json_text(document))

    def commit(self) -> None:
        while self._pending:
            temporary, target = self._pending[0]
            os.replace(temporary, target)
            self._pending.pop(0)

    def discard(self) -> None:
        for temporary, _ in self._pending:
            for leftover in (temporary, temporary.with_name(temporary.name + "@")):
                with contextlib.suppress(OSError):
                    leftover.unlink()
        self._pending.clear()


def write_atomic(path, write) -> None:
    """``write(file)`` (a binary file) to a temporary beside ``path``, renamed to ``path`` at the
    end: a reader sees the old file or the whole new one, never half of one."""
    writing = Writing()
    try:
        with open(writing.temporary(path), "xb") as file:
            write(file)
        writing.commit()
    finally:
        writing.discard()


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` are one file: by device and inode where both exist (links and
    case-insensitive names included), else by their resolved paths."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def is_within(path, folder) -> bool:
    """Whether ``path`` (resolved, as it would be written) lies in ``folder`` or below it."""
    resolved, root = (os.path.normcase(os.path.realpath(p)) for p in (path, folder))
    return resolved == root or resolved.startswith(root.rstrip(os.sep) + os.sep)


def _existing_ancestor(path: Path) -> Path:
    for parent in path.absolute().parents:
        if parent.exists():
            return parent
    return Path(path.absolute().anchor)


class OutputPlan:
    """The files one command reads and the ones it writes (see the module)."""

    def __init__(self, protected: Path | None = None):
        self.inputs: list = []
        self.outputs: list = []  # (path, what it is for messages: "--out", "the report", ...)
        self.protected = protected  # a folder nothing goes into (an installed extension's own)

    def read(self, *paths) -> None:
        """Add inputs (None is skipped)."""
        self.inputs += [Path(p) for p in paths if p is not None]

    def write(self, path, what: str) -> Path:
        path = Path(path)
        self.outputs.append((path, what))
        return path

    def check(self) -> None:
        """Refuse (OutputError) the outputs that cannot be written as planned."""
        for path, what in self.outputs:
            if path.is_dir():
                raise OutputError(f"{what} names a folder, not a file: {path}")
            if self.protected is not None and is_within(path, self.protected):
                raise OutputError(f"{what} would go into the extension's own folder {self.protected}: give a "
                                  f"path elsewhere, or run from another folder: {path}")
            clash = next((source for source in self.inputs if same_file(path, source)), None)
            if clash is not None:
                raise OutputError(f"{what} would overwrite an input, {clash}: {path}")
            folder = _existing_ancestor(path)
            if not folder.is_dir():
                raise OutputError(f"{what} lies under a file, {folder}: {path}")
            if not os.access(folder, os.W_OK | os.X_OK):
                raise OutputError(f"{what} cannot be written: the folder {folder} is not writable")
        seen = {}
        for path, what in self.outputs:
            key = os.path.normcase(os.path.realpath(path)).casefold()  # one file where case is ignored
            if key in seen:
                raise OutputError(f"{seen[key]} and {what} would be one file: {path}")
            seen[key] = what

    @contextlib.contextmanager
    def writing(self):
        """A :class:`Writing` for the outputs: their missing folders are made, and on success every
        temporary is renamed; on failure the temporaries and the folders made are removed."""
        made, writing = [], Writing()
        try:
            for folder in sorted({path.parent.absolute() for path, _ in self.outputs}):
                for parent in reversed([p for p in (folder, *folder.parents) if not p.exists()]):
                    parent.mkdir()
                    made.append(parent)
            yield writing
            writing.commit()
        except BaseException:
            writing.discard()
            for folder in reversed(made):
                with contextlib.suppress(OSError):
                    folder.rmdir()
            raise


def json_text(document, indent: int | None = 1) -> str:
    """``document`` as JSON text, refused (OutputError) if any number in it is NaN or infinite:
    what we write is always valid JSON."""
    try:
        return json.dumps(document, indent=indent, allow_nan=False, default=float)
    except ValueError:
        where, value = _first_non_finite(document)
        raise OutputError(f"{where or 'the document'} is {value}, not a finite number: nothing written") from None


def _first_non_finite(document, where: str = "") -> tuple:
    """``(key path, value)`` of the first NaN or infinite number in a JSON-like document."""
    if isinstance(document, dict):
        items = document.items()
    elif isinstance(document, (list, tuple)):
        items = enumerate(document)
    else:
        number = float(document) if isinstance(document, (int, float)) or hasattr(document, "__float__") else 0.0
        return (where, number) if not math.isfinite(number) else (None, None)
    for key, value in items:
        found = _first_non_finite(value, f"{where}.{key}" if where else str(key))
        if found[0] is not None:
            return found
    return None, None
