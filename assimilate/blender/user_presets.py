"""Character presets for the panel: the shipped ones (``presets/`` in the extension, read only) and
the user's own, saved to ``bpy.utils.extension_path_user(<extension>, path="presets")`` (never
into the extension's folder). Presets are JSON, parsed and validated by the engine, never run.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import bpy

from ..engine.messages import quote
from ..engine.outputs import json_text, write_atomic
from ..engine.parts import PRESET_DIR, Preset, PresetError, list_presets, load_preset

_SUFFIX = ".assimilate.blender"  # this module's package within the extension's
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,62}$")
_DEVICE = re.compile(r"(con|prn|aux|nul|com[1-9]|lpt[1-9])(\..*)?", re.IGNORECASE)  # Windows opens a device


def extension_package() -> str:
    """The extension's top-level package (``bl_ext.<repo>.assimilate`` when installed), from this
    module's own package."""
    package = __package__ or ""
    return package[:-len(_SUFFIX)] if package.endswith(_SUFFIX) else package


def user_dir(create: bool = False) -> Path:
    """Where the user's presets live (outside the extension's folder)."""
    package = extension_package()
    if package.startswith("bl_ext."):
        return Path(bpy.utils.extension_path_user(package, path="presets", create=create))
    # Loaded as a plain module (development, tests): Blender's user config folder.
    path = Path(bpy.utils.user_resource("CONFIG", path=os.path.join("assimilate", "presets"), create=create))
    return path


def shipped() -> list:
    return list_presets(PRESET_DIR)


def user() -> list:
    folder = user_dir()
    return sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []


def available() -> list:
    """``[(name, 'shipped' | 'user')]``: the shipped presets, then the user's."""
    names = [(n, "shipped") for n in shipped()]
    return names + [(n, "user") for n in user() if n not in dict(names)]


def path_of(name: str) -> Path:
    """The file of preset ``name`` (the user's first when it is not a shipped name)."""
    name = check_name(name)
    candidate = user_dir() / f"{name}.json"
    if name not in shipped() and candidate.is_file():
        return candidate
    shipped_path = PRESET_DIR / f"{name}.json"
    if shipped_path.is_file():
        return shipped_path
    known = ", ".join(n for n, _ in available()) or "none"
    raise PresetError(f"unknown preset {quote(name)} (known: {known})")


def load(name: str) -> Preset:
    """A preset by name (the user's first when it is not a shipped name); PresetError when refused."""
    return load_preset(path_of(name))


def check_name(name: str) -> str:
    """``name`` (stripped) if it names a preset: never a path (a separator, ``..``, a drive) nor a
    Windows device name (``con``, ``nul``, ``com1``, ...), whatever its case; PresetError if not."""
    name = name.strip()
    if not _NAME.match(name) or ".." in name or name.endswith((".json", ".")) or _DEVICE.fullmatch(name):
        raise PresetError(f"{quote(name)} is not a preset name (letters, digits, space, '-', '_', '.'; at most "
                          "63 characters; not a path, nor a device name such as 'con' or 'nul')")
    return name


def save(name: str, preset: Preset) -> Path:
    """Write ``preset`` as the user's preset ``name`` (validated, through a temporary file)."""
    from dataclasses import replace

    from ..engine.parts import preset_from_json

    name = check_name(name)
    if name in shipped():
        raise PresetError(f"'{name}' is a shipped preset; save yours under another name")
    data = replace(preset, name=name).to_json()
    preset_from_json(json.loads(json_text(data)), origin=f"{name}.json")  # what is written must load back
    folder = user_dir(create=True)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    text = json_text(data, indent=2) + "\n"
    write_atomic(path, lambda file: file.write(text.encode("utf-8")))
    return path


def delete(name: str) -> Path:
    name = check_name(name)
    if name in shipped():
        raise PresetError(f"'{name}' is a shipped preset and cannot be deleted")
    path = user_dir() / f"{name}.json"
    if not path.is_file():
        raise PresetError(f"no preset of yours is named '{name}'")
    path.unlink()
    return path
