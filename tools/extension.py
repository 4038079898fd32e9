#!/usr/bin/env python3
"""Validate and build the Assimilate extension with Blender's own builder.

    python3 tools/extension.py wheels      # fetch the wheels named in blender_manifest.toml into wheels/
    python3 tools/extension.py validate    # blender_ext.py validate on the repo root
    python3 tools/extension.py build       # wheels + blender_ext.py build --split-platforms -> dist/
    python3 tools/extension.py locate      # print where blender_ext.py / tags.py are

Options: --env blender-X.Y picks whose blender_ext.py to use (default: the
newest blender env that can be made); --output-dir DIR for build.

Blender's builder is ``blender_ext.py``, a stdlib-only script shipped in the bpy
wheel at ``<site-packages>/bpy/<X.Y>/scripts/addons_core/bl_pkg/cli/blender_ext.py``.
We run it with the env's interpreter (it needs tomllib, Python >= 3.11).  Like
``blender --command extension``, we pass Blender's tag list
(``bpy/<X.Y>/scripts/modules/_bpy_internal/extensions/tags.py``) as --valid-tags.

The wheels are never committed.  blender_manifest.toml lists exact file names;
each one is downloaded once with ``pip download --only-binary=:all: --no-deps
--platform ... --python-version ... --abi ...`` into a cache outside the repo
($ASSIMILATE_WHEEL_CACHE, default ~/.cache/assimilate/wheels) and hard-linked
(or copied) into ./wheels/.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = os.path.join(REPO, "blender_manifest.toml")
BLENDER_ENVS = ["blender-5.2", "blender-5.0", "blender-4.2"]  # newest first
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import testenv  # noqa: E402


def wheel_cache_dir() -> str:
    return os.environ.get("ASSIMILATE_WHEEL_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "assimilate", "wheels")


def manifest_wheels(manifest: str = MANIFEST) -> list[str]:
    """The `wheels = [...]` entries of the manifest (relative paths like ./wheels/x.whl)."""
    try:
        import tomllib
        with open(manifest, "rb") as f:
            return list(tomllib.load(f).get("wheels", []))
    except ImportError:  # Python < 3.11: the list is simple enough for a regex
        text = open(manifest, encoding="utf-8").read()
        m = re.search(r"^wheels\s*=\s*\[(.*?)\]", text, re.S | re.M)
        return re.findall(r'"([^"]+)"', m.group(1)) if m else []


def parse_wheel_name(filename: str) -> dict[str, str]:
    """scipy-1.17.1-cp311-cp311-win_amd64.whl -> name, version, python, abi, platforms."""
    parts = os.path.basename(filename)[:-len(".whl")].split("-")
    if len(parts) not in (5, 6):
        raise ValueError(f"not a wheel file name: {filename}")
    name, version, py, abi, plat = parts[0], parts[1], parts[-3], parts[-2], parts[-1]
    m = re.fullmatch(r"cp(\d)(\d+)", py)
    if not m:
        raise ValueError(f"only cpXY wheels are supported here: {filename}")
    return {"name": name, "version": version, "python": f"{m.group(1)}.{m.group(2)}",
            "abi": abi, "platforms": plat.split(".")}


def _pip_python() -> str:
    """An interpreter with pip: this one, else the engine env's (pip download --platform is interpreter-agnostic)."""
    import importlib.util
    if importlib.util.find_spec("pip") is not None:
        return sys.executable
    return testenv.ensure("engine")


def _download_one(filename: str, cache: str) -> str:
    target = os.path.join(cache, filename)
    if os.path.isfile(target) and zipfile.is_zipfile(target):
        return target
    w = parse_wheel_name(filename)
    with tempfile.TemporaryDirectory(dir=cache, prefix=".dl-") as tmp:
        cmd = [_pip_python(), "-m", "pip", "download", "--disable-pip-version-check", "-q",
               "--only-binary=:all:", "--no-deps", "--implementation", "cp",
               "--python-version", w["python"], "--abi", w["abi"], "-d", tmp]
        for p in w["platforms"]:
            cmd += ["--platform", p]
        cmd.append(f"{w['name']}=={w['version']}")
        p = subprocess.run(cmd, capture_output=True, text=True)
        got = os.path.join(tmp, filename)
        if p.returncode != 0 or not os.path.isfile(got):
            have = ", ".join(os.listdir(tmp)) or "nothing"
            raise RuntimeError(f"could not download {filename} (got: {have})\n{p.stdout}{p.stderr}")
        os.replace(got, target)
    return target


def fetch_wheels(dest_dir: str, manifest: str = MANIFEST, cache: str | None = None, verbose: bool = True) -> list[str]:
    """Make dest_dir contain exactly the manifest's wheels (real files, from the cache)."""
    cache = cache or wheel_cache_dir()
    os.makedirs(cache, exist_ok=True)
    os.makedirs(dest_dir, exist_ok=True)
    names = [os.path.basename(w) for w in manifest_wheels(manifest)]
    missing = [n for n in names if not os.path.isfile(os.path.join(cache, n))]
    if missing and verbose:
        print(f"downloading {len(missing)} wheel(s) into {cache}", flush=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        cached = list(pool.map(lambda n: _download_one(n, cache), names))
    for stale in set(os.listdir(dest_dir)) - set(names):  # anything else in wheels/ would be packed
        path = os.path.join(dest_dir, stale)
        if os.path.isfile(path) and stale.endswith(".whl"):
            os.remove(path)
    out = []
    for src in cached:
        dst = os.path.join(dest_dir, os.path.basename(src))
        if not (os.path.isfile(dst) and os.path.getsize(dst) == os.path.getsize(src)):
            if os.path.lexists(dst):
                os.remove(dst)
            try:
                os.link(src, dst)
            except OSError:
                shutil.copy2(src, dst)
        out.append(dst)
    if verbose:
        print(f"{len(out)} wheel(s) in {os.path.relpath(dest_dir, REPO) if dest_dir.startswith(REPO) else dest_dir}")
    return out


def find_blender_ext(python: str) -> tuple[str, str | None]:
    """(blender_ext.py, tags.py or None) inside the bpy installed for `python`."""
    code = ("import importlib.util, os; s = importlib.util.find_spec('bpy'); "
            "print(os.path.dirname(s.origin) if s and s.origin else '')")
    bpy_dir = subprocess.run([python, "-c", code], capture_output=True, text=True).stdout.strip()
    if not bpy_dir:
        raise RuntimeError(f"bpy is not installed for {python}")
    return blender_ext_in(bpy_dir)


def blender_ext_in(bpy_dir: str) -> tuple[str, str | None]:
    import glob
    exts = sorted(glob.glob(os.path.join(bpy_dir, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
    if not exts:
        raise RuntimeError(f"no blender_ext.py under {bpy_dir}/*/scripts/addons_core/bl_pkg/cli/")
    ext = exts[-1]
    scripts = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(ext))))
    tags = os.path.join(scripts, "modules", "_bpy_internal", "extensions", "tags.py")
    return ext, (tags if os.path.isfile(tags) else None)


def _pick_env(name: str | None) -> str:
    for n in ([name] if name else BLENDER_ENVS):
        try:
            return testenv.ensure(n)
        except testenv.Skip as ex:
            print(f"[{n}] skipped: {ex}", file=sys.stderr)
    raise SystemExit("no blender test environment available (need Python 3.11 or 3.13)")


def blender_ext_cmd(python: str, sub: str, *args: str) -> list[str]:
    ext, tags = find_blender_ext(python)
    cmd = [python, ext, sub]
    if tags and sub in ("validate", "build"):
        cmd += ["--valid-tags", tags]
    return cmd + list(args)


def _run(cmd: list[str]) -> int:
    print("+ " + " ".join(cmd), flush=True)
    return subprocess.run(cmd, cwd=REPO).returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Validate/build the Assimilate extension (Blender's blender_ext.py).")
    ap.add_argument("cmd", choices=["wheels", "validate", "build", "locate"])
    ap.add_argument("--env", choices=BLENDER_ENVS, help="whose blender_ext.py to use (default: newest available)")
    ap.add_argument("--output-dir", default=os.path.join(REPO, "dist"))
    a = ap.parse_args(argv)

    if a.cmd == "wheels":
        fetch_wheels(os.path.join(REPO, "wheels"))
        return 0
    py = _pick_env(a.env)
    if a.cmd == "locate":
        ext, tags = find_blender_ext(py)
        print(f"python:       {py}\nblender_ext:  {ext}\ntags:         {tags}\nwheel cache:  {wheel_cache_dir()}")
        return 0
    if a.cmd == "validate":
        return _run(blender_ext_cmd(py, "validate", REPO))

    fetch_wheels(os.path.join(REPO, "wheels"))
    os.makedirs(a.output_dir, exist_ok=True)
    for old in os.listdir(a.output_dir):
        if old.endswith(".zip"):
            os.remove(os.path.join(a.output_dir, old))
    rc = _run(blender_ext_cmd(py, "build", "--source-dir", REPO, "--output-dir", a.output_dir, "--split-platforms"))
    if rc:
        return rc
    zips = sorted(f for f in os.listdir(a.output_dir) if f.endswith(".zip"))
    # Re-validate every package with each blender env that already exists (cheap; catches
    # manifests that a newer builder writes but the oldest supported Blender can't read).
    for n in BLENDER_ENVS:
        if not testenv.is_current(n):
            continue
        for z in zips:
            rc |= subprocess.run(blender_ext_cmd(testenv.venv_python(n), "validate", os.path.join(a.output_dir, z)),
                                 capture_output=True).returncode
        print(f"validated {len(zips)} package(s) with {n}'s blender_ext.py: {'ok' if rc == 0 else 'FAILED'}")
    for z in zips:
        print(f"  {os.path.relpath(os.path.join(a.output_dir, z), REPO)}  {os.path.getsize(os.path.join(a.output_dir, z)) / 1e6:.1f} MB")
    return rc


if __name__ == "__main__":
    sys.exit(main())
