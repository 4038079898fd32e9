"""The extension validates and builds with Blender's own builder (blender_ext.py from the bpy wheel).

Runs in every blender-* test env, each with its own Blender version's builder.
The scipy wheels named in blender_manifest.toml are downloaded once into a cache
outside the repo (~/.cache/assimilate/wheels, or $ASSIMILATE_WHEEL_CACHE) and
linked into a staging copy of the repo, so the working tree is never touched.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

bpy = pytest.importorskip("bpy", reason="bpy is not importable: the extension build test needs a bpy environment")

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PLATFORMS = ["linux_x64", "macos_arm64", "macos_x64", "windows_x64"]
# Top-level entries that must never ship in the extension package.
NOT_SHIPPED = ("tests/", "data/", "tools/", "docs/", ".ci/", ".venv/", ".git/", "dist/", "build/",
               "Makefile", ".gitignore")


def _load_tool():
    spec = importlib.util.spec_from_file_location("assimilate_tools_extension", os.path.join(REPO, "tools", "extension.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ext_tool = _load_tool()
# Once imported, `bpy` is bpy/<X.Y>/scripts/modules/bpy; the wheel's top level is the distribution's bpy/.
BLENDER_EXT, TAGS = ext_tool.blender_ext_in(str(importlib.metadata.distribution("bpy").locate_file("bpy")))


def blender_ext(sub: str, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, BLENDER_EXT, sub]
    if TAGS:
        cmd += ["--valid-tags", TAGS]
    p = subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=600)
    print(f"$ {' '.join(cmd + list(args))}\n{p.stdout}{p.stderr}")
    return p


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    """A copy of the repo's working tree (minus envs/outputs) with the manifest's wheels."""
    root = tmp_path_factory.mktemp("ext") / "assimilate"
    ignore = shutil.ignore_patterns(".git", ".venv", "dist", "build", "wheels", "__pycache__", ".pytest_cache", "*.zip")
    shutil.copytree(REPO, root, ignore=ignore, symlinks=True)
    ext_tool.fetch_wheels(str(root / "wheels"), manifest=str(root / "blender_manifest.toml"), verbose=False)
    yield root
    shutil.rmtree(root.parent, ignore_errors=True)  # ~260 MB of wheels and packages


def test_blender_ext_found():
    assert os.path.isfile(BLENDER_EXT), BLENDER_EXT
    assert f"{os.sep}bpy{os.sep}" in BLENDER_EXT


def test_manifest_validates(stage):
    p = blender_ext("validate", str(stage))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Success" in p.stdout


def test_shipped_scipy_is_the_tested_scipy():
    """The scipy in the manifest's wheels is the version every test env pins."""
    shipped = {ext_tool.parse_wheel_name(w)["version"] for w in ext_tool.manifest_wheels()
               if os.path.basename(w).startswith("scipy-")}
    assert len(shipped) == 1, shipped
    pins = set()
    for f in os.listdir(os.path.join(REPO, "tools", "requirements")):
        text = open(os.path.join(REPO, "tools", "requirements", f), encoding="utf-8").read()
        pins |= set(re.findall(r"^scipy==(\S+)", text, re.M))
    assert pins == shipped
    # cp311 (Blender 4.2-5.1) and cp313 (Blender 5.2+) for each of the four platforms
    def blender_platform(plat: str) -> str:
        os_ = {"manylinux": "linux", "macosx": "macos", "win": "windows"}[plat.split("_")[0]]
        return f"{os_}-{'arm64' if plat.endswith('arm64') else 'x64'}"

    tags = {(w["python"], blender_platform(w["platforms"][-1]))
            for w in map(ext_tool.parse_wheel_name, ext_tool.manifest_wheels())}
    assert tags == {(py, plat.replace("_", "-")) for py in ("3.11", "3.13") for plat in PLATFORMS}


def test_build_split_platforms_excludes_dev_files(stage, tmp_path):
    out = tmp_path / "dist"
    out.mkdir()  # blender_ext.py does not create its --output-dir
    p = blender_ext("build", "--source-dir", str(stage), "--output-dir", str(out), "--split-platforms")
    assert p.returncode == 0, p.stdout + p.stderr
    zips = sorted(f.name for f in out.glob("*.zip"))
    assert zips == sorted(f"assimilate-0.1.0-{plat}.zip" for plat in PLATFORMS)
    for z in zips:
        path = out / z
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
        assert "blender_manifest.toml" in names and "__init__.py" in names
        bad = [n for n in names if n.startswith(NOT_SHIPPED) or "__pycache__" in n or n.endswith(".pyc")]
        assert not bad, f"{z} ships development files: {bad[:10]}"
        wheels = [n for n in names if n.startswith("wheels/")]
        assert len(wheels) == 2, (z, wheels)  # one scipy per Python (cp311, cp313)
        assert any("-cp311-" in w for w in wheels) and any("-cp313-" in w for w in wheels)
        v = blender_ext("validate", str(path))
        assert v.returncode == 0, v.stdout + v.stderr
        path.unlink()
