"""The motion library through Blender: rank a folder of .bvh files, its cache, bad input."""
import json
import os
import shutil
import stat
import subprocess
import sys

import pytest

pytest.importorskip("bpy")

pytestmark = pytest.mark.ends  # the library's ranking through the command line: see tests/conftest.py

from assimilate.engine.files import load_arrays  # noqa: E402
from conftest import REPO  # noqa: E402

CMU = REPO / "data" / "mocap" / "cmu"
WALK = "131_01_start_walk_stop_metres.bvh"


def run(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "assimilate", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture
def library(tmp_path):
    folder = tmp_path / "lib"
    folder.mkdir()
    for name in (WALK, "12_01_walk.bvh", "01_01_jumps_trimmed.bvh"):
        shutil.copy(CMU / name, folder / name)
    return folder


def test_the_clip_holding_i_and_g_ranks_first_and_the_cache_is_used_then_refreshed(library, tmp_path):
    # I and G from 12_01 itself (its first frame, G on its own path): it must rank first among its body's clips
    out = tmp_path / "rank.json"
    first = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--goal-offset", "0,2,0", "--json", out)
    assert first.returncode == 0, first.stderr
    assert "3 clips (0 from the cache, 3 analysed)" in first.stdout
    assert "analysed   01_01_jumps_trimmed.bvh (1/3)" in first.stderr  # a line per clip analysed in the stream
    assert f"analysed   {WALK} (3/3)" in first.stderr
    ranking = json.loads(out.read_text())
    assert ranking["candidates"][0]["name"] == "12_01_walk.bvh" and ranking["candidates"][0]["rank"] == 1
    assert all("h(I, S*)" in c["why"] and "reuses" in c["why"] for c in ranking["candidates"])
    assert any(s["clip"] == WALK and "another body" in s["reason"] for s in ranking["skipped"])
    cache = sorted((library / ".assimilate-cache").glob("*.features"))
    assert len(cache) == 3
    second = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--goal-offset", "0,2,0", "--json", out)
    assert "3 clips (3 from the cache, 0 analysed)" in second.stdout and "analysed   " not in second.stderr
    assert json.loads(out.read_text())["candidates"] == ranking["candidates"]  # the cache gives the same answer
    # a changed file is analysed again (its cache entry rewritten), an unchanged one is a hit
    text = (library / "01_01_jumps_trimmed.bvh").read_text()
    (library / "01_01_jumps_trimmed.bvh").write_text(text.replace("Frame Time:", "Frame Time: ", 1))
    # a corrupt cache file and one of an older format are rebuilt, never trusted
    walk_cache = next(p for p in cache if p.name.startswith(WALK))
    walk_cache.write_bytes(walk_cache.read_bytes()[:1000])
    third = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--goal-offset", "0,2,0", "--json", out)
    assert third.returncode == 0, third.stderr
    assert "3 clips (1 from the cache, 2 analysed)" in third.stdout
    assert json.loads(out.read_text())["candidates"] == ranking["candidates"]
    assert load_arrays(walk_cache)[0]["name"] == WALK
    # a clip edited in place with its size and time kept, and a cache file damaged but well formed
    jumps = library / "01_01_jumps_trimmed.bvh"
    stamp = jumps.stat()
    text = jumps.read_text()
    row = text.index("\n", text.index("Frame Time:")) + 1
    jumps.write_text(text[:row] + text[row:].replace("0", "1", 1))
    os.utime(jumps, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    assert jumps.stat().st_size == stamp.st_size and jumps.stat().st_mtime_ns == stamp.st_mtime_ns
    twelve = next(p for p in cache if p.name.startswith("12_01"))
    data = bytearray(twelve.read_bytes())
    data[-100] ^= 0x01
    twelve.write_bytes(bytes(data))
    mask = os.umask(0o022)
    try:
        fourth = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--goal-offset", "0,2,0", "--json",
                     out)
    finally:
        os.umask(mask)
    assert "3 clips (1 from the cache, 2 analysed)" in fourth.stdout, fourth.stdout
    assert json.loads(out.read_text())["candidates"][0] == ranking["candidates"][0]
    for written in (out, twelve, next(p for p in cache if p.name.startswith("01_01"))):
        assert stat.S_IMODE(written.stat().st_mode) == 0o644, written  # the umask, not mkstemp's 0600


def test_worker_processes_analyse_a_new_library_and_rank_it_as_one_process_does(library, tmp_path):
    out, alone = tmp_path / "workers.json", tmp_path / "alone.json"
    (library / "garbage.bvh").write_text("not a bvh\n")
    result = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--workers", "2", "--json", out)
    assert result.returncode == 0, result.stderr
    # garbage fails in a worker and again here; it and the other body are skipped
    assert "4 clips (0 from the cache, 4 analysed, 3 of them by 2 processes), 2 skipped" in result.stdout
    assert "skipped    garbage.bvh: not a BVH file" in result.stderr
    assert len(list((library / ".assimilate-cache").glob("*.features"))) == 3
    shutil.rmtree(library / ".assimilate-cache")
    assert run("rank", "--library", library, "--start", "12_01_walk.bvh", "--json", alone).returncode == 0
    assert json.loads(out.read_text())["candidates"] == json.loads(alone.read_text())["candidates"]
    again = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--workers", "2")
    assert "4 clips (3 from the cache, 1 analysed)" in again.stdout  # garbage is tried each time


def test_unreadable_files_are_reported_and_the_rest_ranked(library):
    (library / "garbage.bvh").write_text("not a bvh\n")
    (library / "empty.bvh").write_text("")
    result = run("rank", "--library", library, "--start", "12_01_walk.bvh")
    assert result.returncode == 0, result.stderr
    assert "skipped    garbage.bvh: not a BVH file" in result.stderr and "skipped    empty.bvh" in result.stderr
    assert " 1  12_01_walk.bvh" in result.stdout or "   1  12_01_walk.bvh" in result.stdout


def test_bad_library_folders_and_start_get_one_line_and_exit_2(tmp_path, library):
    missing = run("rank", "--library", tmp_path / "nowhere", "--start", "a.bvh")
    assert missing.returncode == 2 and "library folder does not exist" in missing.stderr
    (tmp_path / "empty").mkdir()
    empty = run("rank", "--library", tmp_path / "empty", "--start", "a.bvh")
    assert empty.returncode == 2 and "has no .bvh files" in empty.stderr
    nostart = run("rank", "--library", library, "--start", "nothere.bvh")
    assert nostart.returncode == 2 and "--start clip not found" in nostart.stderr
    outside = run("rank", "--library", library, "--start", "12_01_walk.bvh:99999")
    assert outside.returncode == 2 and "outside" in outside.stderr
    no_workers = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--workers", "0")
    assert no_workers.returncode == 2 and "--workers must be 1 or more" in no_workers.stderr
    folder = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--json", tmp_path)
    assert folder.returncode == 2 and "--json must name a .json file" in folder.stderr
    (tmp_path / "taken.json").mkdir()
    taken = run("rank", "--library", library, "--start", "12_01_walk.bvh", "--json", tmp_path / "taken.json")
    assert taken.returncode == 2 and "--json names a folder, not a file" in taken.stderr
    for r in (missing, empty, nostart, outside, folder, taken):
        assert len(r.stderr.strip().splitlines()) == 1
