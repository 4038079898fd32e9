"""The built extension installed into a real Blender: install, enable, run, disable, enable again.

The zip is built once per test session with Blender's own builder (``blender_ext.py build
--split-platforms`` from the bpy wheel, on a staging copy of the working tree), and the linux
package is installed with ``bpy.ops.extensions.package_install_files`` into a temporary user
repository. This runs in a child process with ``BLENDER_USER_RESOURCES`` pointed at a temporary
folder (the user's own Blender config is never touched) and with the test env's own scipy hidden,
so the extension must import scipy from the wheels it ships.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
REPO_MODULE = "assimilate_test"  # the name asked for; Blender derives the module from the folder


def _child(zip_path: str, out_path: str) -> None:
    """Runs in the child: everything a user does with the installed extension, as JSON."""
    import importlib.machinery
    import sysconfig

    venv_site = {os.path.realpath(p) for p in (sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"])}

    class HideEnvScipy:  # the test env has scipy too: only the extension's wheels may provide it
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name != "scipy":
                return None
            return importlib.machinery.PathFinder.find_spec(
                name, [p for p in sys.path if os.path.realpath(p or ".") not in venv_site])

    sys.meta_path.insert(0, HideEnvScipy)
    import bpy

    result = {"version": list(bpy.app.version)}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    repo_dir = os.path.join(os.environ["BLENDER_USER_RESOURCES"], "test-repo")
    bpy.ops.preferences.extension_repo_add(name=REPO_MODULE, type="LOCAL", use_custom_directory=True,
                                           custom_directory=repo_dir)
    repo = next(r for r in bpy.context.preferences.extensions.repos
                if r.use_custom_directory and os.path.realpath(r.custom_directory) == os.path.realpath(repo_dir))
    result["repo_module"] = repo.module
    result["install"] = sorted(bpy.ops.extensions.package_install_files(
        repo=repo.module, filepath=zip_path, enable_on_install=True))
    package = f"bl_ext.{repo.module}.assimilate"
    result["enabled"] = package in bpy.context.preferences.addons
    ext_dir = os.path.join(repo.directory, "assimilate")

    def listing():
        out = set()
        for root, dirs, files in os.walk(ext_dir):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            out |= {os.path.relpath(os.path.join(root, f), ext_dir) for f in files}
        return out

    before = listing()
    import scipy

    result["scipy_file"] = scipy.__file__
    result["scipy_from_env"] = os.path.realpath(os.path.dirname(os.path.dirname(scipy.__file__))) in venv_site
    result["module_file"] = sys.modules[package].__file__
    result["has_property"] = hasattr(bpy.types.Object, "assimilate")
    result["import"] = sorted(bpy.ops.assimilate.import_bvh(filepath=str(WALK)))
    obj = bpy.context.active_object
    result["save"] = sorted(bpy.ops.assimilate.preset_save(name="install-test"))
    user_dir = bpy.utils.extension_path_user(package, path="presets")
    result["user_preset"] = os.path.isfile(os.path.join(user_dir, "install-test.json"))
    result["user_dir_outside"] = not os.path.realpath(user_dir).startswith(os.path.realpath(ext_dir) + os.sep)
    result["generate"] = sorted(bpy.ops.assimilate.generate())
    result["actions"] = sorted(a.name for a in bpy.data.actions)
    bpy.ops.preferences.addon_disable(module=package)
    result["disabled"] = {
        "enabled": package in bpy.context.preferences.addons,
        "property": hasattr(bpy.types.Object, "assimilate"),
        "classes": sorted(n for n in dir(bpy.types) if n.startswith(("ASSIMILATE_", "VIEW3D_PT_assimilate"))),
        "import_menu": any(getattr(f, "__module__", "").startswith(package)
                           for f in getattr(bpy.types.TOPBAR_MT_file_import, "_dyn_ui_initialize", lambda: [])()),
    }
    bpy.ops.preferences.addon_enable(module=package)
    result["reenabled"] = package in bpy.context.preferences.addons and hasattr(bpy.types.Object, "assimilate")
    bpy.context.view_layer.objects.active = obj
    result["settings_kept"] = obj.assimilate.source_action is not None and len(obj.assimilate.parts) == 16
    result["identify_again"] = sorted(bpy.ops.assimilate.identify())
    # ``blender --command assimilate run``: the function Blender calls with the arguments after it
    cli = next(m for n, m in sys.modules.items() if n.startswith(package) and n.endswith(".blender.cli_command"))
    work = os.path.join(os.path.dirname(os.environ["BLENDER_USER_RESOURCES"]), "work")  # the user's folder
    os.makedirs(work)
    result["run_without_source"] = _command(cli, work, "run")
    result["run_in_extension_folder"] = _command(cli, ext_dir, "run", "--source", str(WALK))
    result["run"] = _command(cli, work, "run", "--source", str(WALK), "--preset", "standard")  # last: a new file
    result["run_wrote"] = sorted(os.listdir(os.path.join(work, "out")))
    result["extension_files_unchanged"] = sorted(listing() ^ before)
    with open(out_path, "w") as f:
        json.dump(result, f)


def _command(cli, folder: str, *argv: str) -> list:
    """``[exit code, stderr]`` of the extension's command line run in ``folder``."""
    import contextlib
    import io

    stderr, cwd = io.StringIO(), os.getcwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            code = cli.command(list(argv))
    finally:
        os.chdir(cwd)
    return [code, stderr.getvalue()]


def _blender_ext(*args: str) -> subprocess.CompletedProcess:
    import importlib.metadata

    from test_extension_build import ext_tool

    ext, tags = ext_tool.blender_ext_in(str(importlib.metadata.distribution("bpy").locate_file("bpy")))
    cmd = [sys.executable, ext, args[0], *(["--valid-tags", tags] if tags else []), *args[1:]]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{' '.join(cmd)}\n{p.stdout}{p.stderr}"
    return p


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory):
    """The linux package, built once per session from a staging copy of the working tree."""
    import shutil

    from test_extension_build import ext_tool

    root = tmp_path_factory.mktemp("addon-build")
    stage = root / "assimilate"
    shutil.copytree(REPO, stage, ignore=shutil.ignore_patterns(".git", ".venv", "dist", "build", "wheels", "out",
                                                               "__pycache__", ".pytest_cache", "*.zip"))
    ext_tool.fetch_wheels(str(stage / "wheels"), manifest=str(stage / "blender_manifest.toml"), verbose=False)
    (root / "dist").mkdir()
    _blender_ext("build", "--source-dir", str(stage), "--output-dir", str(root / "dist"), "--split-platforms")
    zip_path = root / "dist" / "assimilate-0.1.0-linux_x64.zip"
    _blender_ext("validate", str(zip_path))
    yield zip_path
    shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="session")
def installed(extension_zip, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("install")
    out = tmp / "result.json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "user"))
    p = subprocess.run([sys.executable, __file__, str(extension_zip), str(out)], env=env, capture_output=True,
                       text=True, timeout=600, cwd=str(tmp))
    print(p.stdout[-4000:], p.stderr[-4000:])
    assert p.returncode == 0 and out.is_file(), p.stderr[-4000:]
    print(out.read_text())
    return json.loads(out.read_text())


def test_the_linux_zip_installs_enabled_and_uses_its_scipy_wheel(installed):
    assert installed["install"] == ["FINISHED"] and installed["enabled"]
    assert installed["module_file"].endswith(os.path.join("assimilate", "__init__.py"))
    assert f"bl_ext{os.sep}{installed['repo_module']}" in installed["module_file"] or \
        os.path.join("test-repo", "assimilate") in installed["module_file"]
    assert not installed["scipy_from_env"], installed["scipy_file"]
    assert installed["has_property"]


def test_the_installed_extension_runs_generate_and_keeps_presets_outside_its_folder(installed):
    assert installed["import"] == ["FINISHED"] and installed["generate"] == ["FINISHED"]
    assert any(" | adapt | " in a or " | compose | " in a for a in installed["actions"])
    assert installed["user_preset"] and installed["user_dir_outside"]
    assert installed["extension_files_unchanged"] == []


def test_the_installed_command_line_needs_a_source_and_writes_in_the_current_folder_only(installed):
    code, message = installed["run_without_source"]
    assert code == 2 and message.count("\n") == 1 and "--source" in message, message
    code, message = installed["run_in_extension_folder"]
    assert code == 2 and message.count("\n") == 1 and "extension's own folder" in message, message
    assert installed["run"][0] == 0, installed["run"][1]
    assert installed["run_wrote"] == ["assimilate.blend", "assimilate.json"]  # out/ in the current folder
    assert installed["extension_files_unchanged"] == []


def test_disable_leaves_nothing_and_enable_again_works(installed):
    assert installed["disabled"] == {"enabled": False, "property": False, "classes": [], "import_menu": False}
    assert installed["reenabled"] and installed["settings_kept"]
    assert installed["identify_again"] == ["FINISHED"]


if __name__ == "__main__":
    _child(sys.argv[1], sys.argv[2])
