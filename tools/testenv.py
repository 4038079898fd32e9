#!/usr/bin/env python3
"""Pinned test environments for Assimilate (stdlib only; run with any python3).

Environments live in <repo>/.venv/<name> (gitignored).  Their pins are in
tools/requirements/<name>.txt.  A stamp file holding a hash of the requirement
list (with its -r includes) and the interpreter version makes a second
``ensure`` instant.

    python3 tools/testenv.py list
    python3 tools/testenv.py ensure [NAME ...]          # default: all
    python3 tools/testenv.py python NAME [FALLBACK ...] # print interpreter path
    python3 tools/testenv.py test [--env NAME ...] [--require-all] [PYTEST ARGS ...]

``test`` ensures the environments, then runs pytest in each, two at a time
(``--jobs``): tests/engine in ``engine`` (no bpy installed), the whole tests/ in
the oldest and the newest Blender and tests/blender without its ``ends`` tests
in the versions between (see ENVS; test paths given among the pytest args
replace these defaults).  Extra arguments are passed to pytest (put ``--``
before them if they could be mistaken for ours).  A missing interpreter skips
that env with a printed reason; pytest exit 5 ("no tests collected") is
reported but is not a failure.

Interpreters are found, per Python version X.Y, from: $PYTHONXY (e.g.
PYTHON311=/usr/bin/python3.11), ``pythonX.Y`` on PATH if it really runs (pyenv
shims may not), ~/.pyenv/versions/X.Y*/bin/pythonX.Y ($PYENV_ROOT honoured),
then ``pyenv prefix``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import glob
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REQ_DIR = os.path.join(REPO, "tools", "requirements")
VENV_ROOT = os.path.join(REPO, ".venv")
SCHEMA = "assimilate-testenv-1"  # bump to force every env to be re-synced

# name -> (python version, pytest paths).  Order is the order `test` runs them.  The oldest and
# the newest Blender (legacy and slotted actions, numpy 1 and 2, Python 3.11 and 3.13) run every
# test; the versions between run the Blender tests without the `ends` ones (MIDDLE, see
# tests/conftest.py): Blender's API changes between versions, the engine does not.
ENVS: dict[str, tuple[str, list[str]]] = {
    "engine": ("3.11", ["tests/engine"]),
    "blender-4.2": ("3.11", ["tests"]),
    "blender-4.5": ("3.11", ["tests/blender"]),
    "blender-5.0": ("3.11", ["tests/blender"]),
    "blender-5.1": ("3.13", ["tests/blender"]),
    "blender-5.2": ("3.13", ["tests"]),
}
MIDDLE = {"blender-4.5", "blender-5.0", "blender-5.1"}
# Modules whose import is checked (and versions printed) after installing.
CHECK_IMPORTS = ["numpy", "scipy", "pytest"]


class Skip(Exception):
    """The environment cannot be created on this machine (reason in the message)."""


def log(*a: object) -> None:
    print(*a, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------
# Interpreters

_PROBE = "import sys, ensurepip, venv; print('%d.%d' % sys.version_info[:2]); print(sys.executable)"


def _probe(cmd: str, want: str) -> tuple[str | None, str]:
    """Return (real executable, '') if `cmd` is a working Python `want` with venv+ensurepip."""
    try:
        p = subprocess.run([cmd, "-c", _PROBE], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as ex:
        return None, f"{cmd}: {ex.__class__.__name__}"
    if p.returncode != 0:
        err = (p.stderr.strip().splitlines() or ["failed"])[-1]
        return None, f"{cmd}: {err}"
    lines = p.stdout.split()
    if len(lines) < 2 or lines[0] != want:
        return None, f"{cmd}: is Python {lines[0] if lines else '?'}"
    return lines[1], ""


def _version_key(path: str) -> list[int]:
    name = os.path.basename(os.path.dirname(os.path.dirname(path)))
    out = []
    for part in name.replace("-", ".").split("."):
        out.append(int(part) if part.isdigit() else -1)
    return out


def find_python(ver: str) -> tuple[str | None, list[str]]:
    """Find a Python `ver` ("3.11"); return (executable or None, notes on what was tried)."""
    tried: list[str] = []
    candidates: list[str] = []
    envvar = "PYTHON" + ver.replace(".", "")
    if os.environ.get(envvar):
        candidates.append(os.environ[envvar])
    exe = shutil.which(f"python{ver}")
    if exe:
        candidates.append(exe)
    pyenv_root = os.environ.get("PYENV_ROOT") or os.path.expanduser("~/.pyenv")
    found = glob.glob(os.path.join(pyenv_root, "versions", f"{ver}*", "bin", f"python{ver}"))
    candidates += sorted(found, key=_version_key, reverse=True)
    pyenv = shutil.which("pyenv") or (os.path.join(pyenv_root, "bin", "pyenv") if os.path.exists(os.path.join(pyenv_root, "bin", "pyenv")) else None)
    if pyenv:
        try:
            vs = subprocess.run([pyenv, "versions", "--bare"], capture_output=True, text=True, timeout=30).stdout.split()
            for v in sorted((v for v in vs if v == ver or v.startswith(ver + ".")), reverse=True):
                pre = subprocess.run([pyenv, "prefix", v], capture_output=True, text=True, timeout=30)
                if pre.returncode == 0 and pre.stdout.strip():
                    candidates.append(os.path.join(pre.stdout.strip(), "bin", f"python{ver}"))
        except (OSError, subprocess.SubprocessError):
            pass
    seen = set()
    for c in candidates:
        if c in seen:
            continue
        seen.add(c)
        real, why = _probe(c, ver)
        if real:
            return real, tried
        tried.append(why)
    if not candidates:
        tried.append(f"no python{ver} on PATH, none under {pyenv_root}/versions, ${envvar} unset")
    return None, tried


# ----------------------------------------------------------------------------
# Requirements and stamps

def req_file(name: str) -> str:
    return os.path.join(REQ_DIR, f"{name}.txt")


def _req_lines(path: str, seen: set[str] | None = None) -> list[str]:
    """Requirement lines of `path`, with `-r` includes expanded (for hashing/listing)."""
    seen = seen if seen is not None else set()
    path = os.path.abspath(path)
    if path in seen:
        return []
    seen.add(path)
    out: list[str] = []
    with open(path, encoding="utf-8") as f:
        for raw in f:
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            if line.startswith(("-r ", "--requirement ")):
                inc = line.split(None, 1)[1].strip()
                out += _req_lines(os.path.join(os.path.dirname(path), inc), seen)
            else:
                out.append(line)
    return out


def pinned(name: str) -> dict[str, str]:
    """{normalized package name: version} pinned for env `name`."""
    pins = {}
    for line in _req_lines(req_file(name)):
        if "==" in line:
            pkg, ver = line.split("==", 1)
            pins[_norm(pkg)] = ver.strip()
    return pins


def _norm(pkg: str) -> str:
    return pkg.strip().lower().replace("_", "-").replace(".", "-")


def venv_dir(name: str) -> str:
    return os.path.join(VENV_ROOT, name)


def venv_python(name: str) -> str:
    d = venv_dir(name)
    if os.name == "nt":
        return os.path.join(d, "Scripts", "python.exe")
    return os.path.join(d, "bin", "python")


def _stamp_path(name: str) -> str:
    return os.path.join(venv_dir(name), ".assimilate-testenv-stamp")


def _stamp_value(name: str, base_python_version: str) -> str:
    h = hashlib.sha256()
    h.update(SCHEMA.encode())
    h.update(base_python_version.encode())
    h.update("\n".join(sorted(_req_lines(req_file(name)))).encode())
    return h.hexdigest()


def _venv_version(name: str) -> str | None:
    """Full 'X.Y.Z' of an existing venv's interpreter (from pyvenv.cfg), or None."""
    cfg = os.path.join(venv_dir(name), "pyvenv.cfg")
    if not os.path.exists(cfg) or not os.path.exists(venv_python(name)):
        return None
    with open(cfg, encoding="utf-8") as f:
        for line in f:
            k, _, v = line.partition("=")
            if k.strip() in ("version", "version_info"):
                return ".".join(v.strip().split(".")[:3])
    return None


def is_current(name: str) -> bool:
    """True when the env exists and its stamp matches the current pins (no subprocess: instant)."""
    ver = _venv_version(name)
    if ver is None or not os.path.exists(_stamp_path(name)):
        return False
    with open(_stamp_path(name), encoding="utf-8") as f:
        data = json.load(f)
    return data.get("hash") == _stamp_value(name, ver)


class _Lock:
    """Exclusive lock on .venv/<name>.lock so concurrent `ensure`s don't collide."""

    def __init__(self, name: str):
        os.makedirs(VENV_ROOT, exist_ok=True)
        self.path = os.path.join(VENV_ROOT, f"{name}.lock")
        self.f = None

    def __enter__(self):
        self.f = open(self.path, "a+")
        try:
            import fcntl
            fcntl.flock(self.f, fcntl.LOCK_EX)
        except ImportError:  # Windows: no locking, best effort
            pass
        return self

    def __exit__(self, *exc):
        self.f.close()


def _run(cmd: list[str], out) -> None:
    print("+ " + " ".join(cmd), file=out, flush=True)
    p = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, text=True,
                       env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1", "PYTHONDONTWRITEBYTECODE": "1"})
    if p.returncode != 0:
        raise RuntimeError(f"command failed (exit {p.returncode}): {' '.join(cmd)}")


def ensure(name: str, out=None) -> str:
    """Create or update env `name`; return its python.  Raises Skip if no interpreter."""
    if name not in ENVS:
        raise SystemExit(f"unknown env {name!r}; known: {', '.join(ENVS)}")
    out = out or sys.stderr
    if is_current(name):
        return venv_python(name)
    with _Lock(name):
        if is_current(name):  # someone else just did it
            return venv_python(name)
        ver, _ = ENVS[name]
        base, tried = find_python(ver)
        if base is None:
            raise Skip(f"no usable Python {ver} interpreter (set PYTHON{ver.replace('.', '')}=/path/to/python{ver}); tried: "
                       + "; ".join(tried))
        t0 = time.monotonic()
        d = venv_dir(name)
        full = subprocess.run([base, "-c", "import platform; print(platform.python_version())"],
                              capture_output=True, text=True, check=True).stdout.strip()
        if _venv_version(name) != full:
            if os.path.exists(d):
                print(f"[{name}] interpreter changed or env broken: recreating {d}", file=out, flush=True)
                shutil.rmtree(d)
            print(f"[{name}] creating venv with {base} (Python {full})", file=out, flush=True)
            _run([base, "-m", "venv", d], out)
        else:
            print(f"[{name}] pins changed: syncing {d}", file=out, flush=True)
        py = venv_python(name)
        _run([py, "-m", "pip", "install", "--only-binary=:all:", "-r", req_file(name)], out)
        _remove_unpinned(name, py, out)
        check = CHECK_IMPORTS + (["bpy"] if name.startswith("blender-") else [])
        code = ("import importlib.metadata as m\n"
                f"for mod in {check!r}:\n"
                "    __import__(mod)\n"
                "    print('  ', mod, m.version(mod))\n")
        _run([py, "-c", code], out)
        _run([py, "-m", "pip", "check"], out)
        with open(_stamp_path(name), "w", encoding="utf-8") as f:
            json.dump({"hash": _stamp_value(name, full), "python": full, "base": base,
                       "requirements": sorted(_req_lines(req_file(name)))}, f, indent=1)
        print(f"[{name}] ready in {time.monotonic() - t0:.1f}s: {py}", file=out, flush=True)
    return py


def _remove_unpinned(name: str, py: str, out) -> None:
    """Uninstall packages left over from older pins (keeps the env exactly the pinned set)."""
    p = subprocess.run([py, "-m", "pip", "list", "--format=json"], capture_output=True, text=True, check=True)
    keep = set(pinned(name)) | {"pip", "setuptools", "wheel"}
    extra = [pkg["name"] for pkg in json.loads(p.stdout) if _norm(pkg["name"]) not in keep]
    if extra:
        _run([py, "-m", "pip", "uninstall", "-y", *extra], out)


# ----------------------------------------------------------------------------
# Commands

def cmd_list(_args) -> int:
    for name, (ver, paths) in ENVS.items():
        state = "ready" if is_current(name) else ("stale" if os.path.exists(venv_dir(name)) else "absent")
        base, tried = find_python(ver)
        print(f"{name:12s} python {ver}  {state:6s}  base={base or 'MISSING (' + '; '.join(tried) + ')'}  tests={' '.join(paths)}")
    return 0


def cmd_ensure(args) -> int:
    rc = 0
    for name in args.names or list(ENVS):
        try:
            py = ensure(name)
            print(f"[{name}] ok: {py}")
        except Skip as ex:
            print(f"[{name}] SKIPPED: {ex}")
        except RuntimeError as ex:
            print(f"[{name}] FAILED: {ex}")
            rc = 1
    return rc


def cmd_python(args) -> int:
    reasons = []
    for name in args.names:
        try:
            print(ensure(name))
            return 0
        except Skip as ex:
            reasons.append(f"{name}: {ex}")
            log(f"[{name}] SKIPPED: {ex}")
    log("no environment available: " + " | ".join(reasons))
    return 1


def _junit_counts(path: str) -> dict[str, int] | None:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
    c = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for s in suites:
        for k in c:
            c[k] += int(s.get(k, 0))
    return c


def _run_env(n: str, python: str, explicit: list[str], pytest_args: list[str],
             buffered: bool) -> tuple[tuple[str, str], dict[str, int]]:
    """Run pytest in env `n`; return (status, counts).  Buffered output is printed when it ends."""
    ver, paths = ENVS[n]
    if explicit:  # the caller named test paths: run those instead of the env's default ones
        paths = []
    paths = [p for p in paths if os.path.exists(os.path.join(REPO, p))]
    bar = "=" * 78
    header = (f"\n{bar}\n== [{n}] Python {ver} | pytest {' '.join(paths) or '(no test dir)'}"
              f"{' | no bpy' if not n.startswith('blender-') else ''}\n== {python}\n{bar}")
    if not paths and not explicit:
        print(f"{header}\n[{n}] no test directory yet: {', '.join(ENVS[n][1])}", flush=True)
        return ("NO TESTS", f"none of {', '.join(ENVS[n][1])} exist"), {}
    with tempfile.TemporaryDirectory(prefix="assimilate-pytest-") as tmp:
        junit = os.path.join(tmp, "junit.xml")
        cmd = [python, "-m", "pytest", "-p", "no:cacheprovider", "-rfEs",
               f"--junitxml={junit}", *paths, *pytest_args]
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "ASSIMILATE_TESTENV": n,
               "ASSIMILATE_MATRIX_PART": "middle" if n in MIDDLE and not explicit else "whole"}
        if buffered:  # two envs share the cores: no BLAS thread pools fighting over them
            env.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
        t1 = time.monotonic()
        if buffered:
            with open(os.path.join(tmp, "out.log"), "w+", encoding="utf-8", errors="replace") as out:
                rc = subprocess.run(cmd, cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT).returncode
                out.seek(0)
                with _PRINT_LOCK:
                    print(header, flush=True)
                    shutil.copyfileobj(out, sys.stdout)
                    sys.stdout.flush()
        else:
            print(header, flush=True)
            rc = subprocess.run(cmd, cwd=REPO, env=env).returncode
        dt = time.monotonic() - t1
        c = _junit_counts(junit)
    counts: dict[str, int] = {}
    text = ""
    if c:
        failed = c["failures"] + c["errors"]
        counts = {"passed": c["tests"] - failed - c["skipped"], "failed": failed, "skipped": c["skipped"]}
        text = f"{counts['passed']} passed, {failed} failed, {c['skipped']} skipped"
    if rc == 0:
        return ("PASSED", f"{text} in {dt:.1f}s"), counts
    if rc == 5:
        return ("NO TESTS", f"pytest exit 5: no tests collected (not counted as a failure), {dt:.1f}s"), counts
    return ("FAILED", f"pytest exit {rc}: {text} in {dt:.1f}s"), counts


_PRINT_LOCK = threading.Lock()


def cmd_test(args, pytest_args: list[str]) -> int:
    names = args.env or list(ENVS)
    for n in names:
        if n not in ENVS:
            raise SystemExit(f"unknown env {n!r}; known: {', '.join(ENVS)}")
    t_all = time.monotonic()

    # 1. ensure the environments (two at a time: the installs are mostly download + unzip)
    print(f"==> preparing environments: {', '.join(names)}", flush=True)
    logs: dict[str, str] = {}
    ready: dict[str, str] = {}
    status: dict[str, tuple[str, str]] = {}

    def prep(n: str):
        if is_current(n):
            return venv_python(n)
        os.makedirs(VENV_ROOT, exist_ok=True)
        logs[n] = os.path.join(VENV_ROOT, f"{n}.install.log")
        with open(logs[n], "w", encoding="utf-8") as f:
            return ensure(n, out=f)

    t0 = time.monotonic()
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        futs = {n: pool.submit(prep, n) for n in names}
        for n in names:
            try:
                ready[n] = futs[n].result()
                what = f"created/updated (log: {os.path.relpath(logs[n], REPO)})" if n in logs else "up to date"
                print(f"    [{n}] {what}", flush=True)
            except Skip as ex:
                status[n] = ("SKIPPED", str(ex))
                print(f"    [{n}] SKIPPED: {ex}", flush=True)
            except Exception as ex:  # noqa: BLE001 - report any install failure
                status[n] = ("FAILED", f"environment setup failed: {ex}")
                print(f"    [{n}] FAILED to set up: {ex}", flush=True)
                if n in logs and os.path.exists(logs[n]):
                    with open(logs[n], encoding="utf-8") as f:
                        tail = f.read().splitlines()[-40:]
                    print("\n".join("      | " + line for line in tail), flush=True)
    print(f"==> environments prepared in {time.monotonic() - t0:.1f}s", flush=True)

    # 2. run pytest in each, `jobs` envs at a time: each pytest is one process on one core
    explicit = [a for a in pytest_args
                if not a.startswith("-") and os.path.exists(os.path.join(REPO, a.split("::")[0]))]
    totals = {"passed": 0, "failed": 0, "skipped": 0}
    # the longest first (the Blender envs that run every test), so that the short ones fill in after
    runnable = sorted((n for n in names if n in ready),
                      key=lambda n: (not n.startswith("blender-"), n in MIDDLE))
    jobs = max(1, min(args.jobs, len(runnable) or 1))
    if jobs > 1:
        print(f"==> running {len(runnable)} environments, {jobs} at a time (each one's output follows when it ends)",
              flush=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        futs = {pool.submit(_run_env, n, ready[n], explicit, pytest_args, jobs > 1): n for n in runnable}
        for fut in concurrent.futures.as_completed(futs):
            n = futs[fut]
            status[n], counts = fut.result()
            for k in totals:
                totals[k] += counts.get(k, 0)

    # 3. summary
    print(f"\n{'=' * 78}\n== summary ({time.monotonic() - t_all:.1f}s)", flush=True)
    for n in names:
        st, why = status.get(n, ("?", ""))
        print(f"   {n:12s} {st:9s} {why}")
    failed_envs = [n for n in names if status.get(n, ("?",))[0] == "FAILED"]
    skipped_envs = [n for n in names if status.get(n, ("?",))[0] == "SKIPPED"]
    if args.require_all and skipped_envs:
        print(f"   --require-all: skipped envs count as failures: {', '.join(skipped_envs)}")
        failed_envs += skipped_envs
    print(f"total: {totals['passed']} passed, {totals['failed']} failed, {totals['skipped']} skipped", flush=True)
    return 1 if failed_envs else 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="show the environments and their interpreters")
    p = sub.add_parser("ensure", help="create/update environments (default: all)")
    p.add_argument("names", nargs="*")
    p = sub.add_parser("python", help="ensure the first available env of NAMES and print its python")
    p.add_argument("names", nargs="+")
    p = sub.add_parser("test", help="ensure envs and run pytest in each; extra args go to pytest")
    p.add_argument("--env", action="append", help="only this env (repeatable)")
    p.add_argument("--require-all", action="store_true", help="a skipped env (missing interpreter) is a failure")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="environments tested at once (default: 2, or 1 on a one-core machine)")
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
        args, more = ap.parse_known_args(argv)
        extra = more + extra
    else:
        args, extra = ap.parse_known_args(argv)
    if args.cmd != "test" and extra:
        ap.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.cmd == "list":
        return cmd_list(args)
    if args.cmd == "ensure":
        return cmd_ensure(args)
    if args.cmd == "python":
        return cmd_python(args)
    return cmd_test(args, extra)


if __name__ == "__main__":
    sys.exit(main())
