"""Shared helpers for the Blender-layer tests: finding the real mocap clips."""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

# Where the clips live: the repo's own copies first, then the shared folder next to the repo.
MOCAP_ROOTS = (REPO / "data" / "mocap", REPO.parent / "shared" / "mocap")


def find_clip(sub: str, name: str) -> Path | None:
    """Path of mocap clip ``<sub>/<name>`` (e.g. ``"cmu", "12_01_walk.bvh"``), or None."""
    for root in MOCAP_ROOTS:
        path = root / sub / name
        if path.is_file():
            return path
    return None


def require_clip(sub: str, name: str) -> Path:
    """Path of a mocap clip, skipping the test (with the places looked in) when it is absent."""
    path = find_clip(sub, name)
    if path is None:
        looked = ", ".join(str(root / sub / name) for root in MOCAP_ROOTS)
        print(f"mocap clip {sub}/{name} not found (looked in {looked})")
        pytest.skip(f"mocap clip {sub}/{name} not found (looked in {looked})")
    return path


@pytest.fixture
def mocap_clip():
    """``mocap_clip(sub, name) -> Path`` (see ``require_clip``): a test skips when it is absent."""
    return require_clip


@pytest.fixture(scope="session")
def rigify_blend(tmp_path_factory):
    """A .blend holding Blender's human metarig ("metarig") and the rig Rigify generates from it
    ("rig"), made once per session (generating takes about 5-13 s)."""
    import addon_utils
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("rigify", default_set=True)
    try:
        bpy.ops.object.armature_human_metarig_add()
        bpy.ops.pose.rigify_generate()
        path = tmp_path_factory.mktemp("rigify") / "rigify.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    finally:
        addon_utils.disable("rigify", default_set=True)
        bpy.ops.wm.read_factory_settings(use_empty=True)
    return path


def append_rigify_rigs(path) -> tuple:
    """(metarig, generated rig) appended from ``rigify_blend`` into the current scene."""
    import bpy

    with bpy.data.libraries.load(str(path), link=False) as (data_from, data_to):
        data_to.objects = ["metarig", "rig"]
    for obj in data_to.objects:
        bpy.context.scene.collection.objects.link(obj)
    return tuple(data_to.objects)


@contextlib.contextmanager
def extension_in_empty_file(tmp_path_factory):
    """An empty file with the extension registered and the user's presets in a folder of the test's
    own (never the real user's config); yields that folder. Unregisters again afterwards."""
    import bpy

    from assimilate.blender import addon, user_presets

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    user = tmp_path_factory.mktemp("user-presets")
    original = user_presets.user_dir
    user_presets.user_dir = lambda create=False: user
    try:
        yield user
    finally:
        user_presets.user_dir = original
        addon.unregister()
