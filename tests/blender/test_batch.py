"""Batch: every clip of a folder through the stages, locally (1 and 2 workers) and on a real Dask cluster.

Heavy (each clip is a fresh bpy process): runs in the blender-5.2 env only, which has dask pinned.
"""
import json
import os
import shutil
import socket
import subprocess
import sys
import time

import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402

if bpy.app.version < (5, 2, 0):
    print("batch tests run in the blender-5.2 env only (each clip is a fresh bpy process; dask is pinned there)")
    pytest.skip("batch tests run in the blender-5.2 env only", allow_module_level=True)

CMU = REPO / "data" / "mocap" / "cmu"
FIGURE_KEYS = ("identify", "lengths", "costs", "search", "quality", "range_of_motion")


def run(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "assimilate", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lib")
    shutil.copy(CMU / "12_01_walk.bvh", folder / "12_01_walk.bvh")
    shutil.copy(CMU / "131_01_start_walk_stop_metres.bvh", folder / "b_walk.bvh")
    (folder / "c_broken.bvh").write_text("HIERARCHY\nROOT Hips\n")
    return folder


def figures(out):
    report = json.loads((out / "report.json").read_text())
    return [(r["clip"], r["status"], {k: r.get("report", {}).get(k) for k in FIGURE_KEYS}) for r in report["results"]]


def action_keys(blend):
    """Every F-Curve's keyframe values of the adapted actions in a written .blend (in a fresh process)."""
    code = ("import bpy, json, sys\nbpy.ops.wm.open_mainfile(filepath=sys.argv[1])\n"
            "from assimilate.blender.armature_data import action_fcurves\nout = {}\n"
            "for a in sorted(bpy.data.actions, key=lambda a: a.name):\n"
            "    vals = []\n"
            "    for fc in sorted(action_fcurves(a, None), key=lambda f: (f.data_path, f.array_index)):\n"
            "        co = [0.0] * (2 * len(fc.keyframe_points)); fc.keyframe_points.foreach_get('co', co); vals += co\n"
            "    out[a.name] = vals\nprint('KEYS' + json.dumps(out))\n")
    result = subprocess.run([sys.executable, "-c", code, str(blend)], capture_output=True, text=True, timeout=300,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))
    line = next(l for l in result.stdout.splitlines() if l.startswith("KEYS"))
    return json.loads(line[4:])


@pytest.fixture(scope="module")
def one_worker(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("out1")
    result = run("batch", "--library", library, "--preset", "standard", "--out", out, "--workers", "1",
                 "--goal-offset", "0,2,0", "--bvh")
    return out, result


def test_batch_reports_the_failed_clip_goes_on_and_exits_1(one_worker):
    out, result = one_worker
    assert result.returncode == 1, result.stderr
    assert "failed     c_broken.bvh:" in result.stderr and "2 of 3 clips done, 1 failed" in result.stdout
    assert "[" in result.stderr and "3/3 clips" in result.stderr  # the progress bar
    names = sorted(p.name for p in out.iterdir())
    assert names == ["12_01_walk.blend", "12_01_walk.bvh", "12_01_walk.json", "b_walk.blend", "b_walk.bvh",
                     "b_walk.json", "report.json", "summary.tsv"]  # nothing of the failed clip, no .part files
    rows = [line.split("\t") for line in (out / "summary.tsv").read_text().splitlines()]
    assert [r[0] for r in rows[1:]] == ["12_01_walk.bvh", "b_walk.bvh", "c_broken.bvh"]
    assert [r[1] for r in rows[1:]] == ["ok", "ok", "failed"]
    report = json.loads((out / "report.json").read_text())
    assert report["failed"] == 1 and "seconds" not in json.dumps(report["results"])  # timings only in "timing"
    assert report["timing"]["clips_per_min"] > 0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_workers_and_a_dask_cluster_give_the_same_outputs(library, one_worker, tmp_path):
    pytest.importorskip("distributed")
    out1, _ = one_worker
    out2 = tmp_path / "out2"
    two = run("batch", "--library", library, "--preset", "standard", "--out", out2, "--workers", "2",
              "--goal-offset", "0,2,0")
    assert two.returncode == 1, two.stderr
    assert figures(out2) == figures(out1)
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                                 "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
               for _ in range(2)]
    try:
        _wait_for_workers(f"tcp://127.0.0.1:{port}", 2)
        out3 = tmp_path / "out3"
        dask = run("batch", "--library", library, "--preset", "standard", "--out", out3,
                   "--scheduler", f"tcp://127.0.0.1:{port}", "--goal-offset", "0,2,0")
        assert dask.returncode == 1, dask.stderr
        assert figures(out3) == figures(out1)
        for name in ("12_01_walk.blend", "b_walk.blend"):
            assert action_keys(out3 / name) == action_keys(out1 / name)
        assert action_keys(out2 / "b_walk.blend") == action_keys(out1 / "b_walk.blend")
    finally:
        for process in workers + [scheduler]:
            process.terminate()
        for process in workers + [scheduler]:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=5)


def _wait_for_workers(address, count, timeout=60):
    from distributed import Client

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with Client(address, timeout=5) as client:
                client.wait_for_workers(count, timeout=max(1, deadline - time.monotonic()))
                return
        except OSError:
            time.sleep(0.5)
    raise AssertionError("the Dask workers did not connect")


def test_a_scheduler_that_cannot_be_reached_fails_fast_with_nothing_written(library, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    clock = time.monotonic()
    result = run("batch", "--library", library, "--out", out, "--scheduler", f"tcp://127.0.0.1:{free_port()}")
    assert result.returncode == 2 and "cannot reach the Dask scheduler" in result.stderr
    assert time.monotonic() - clock < 30
    assert not out.exists() or not any(out.iterdir())


def test_an_empty_library_is_refused(tmp_path):
    (tmp_path / "lib").mkdir()
    result = run("batch", "--library", tmp_path / "lib", "--out", tmp_path / "out")
    assert result.returncode == 2 and "has no .bvh files" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["batch", "rank"])
def test_a_goal_offset_off_the_floor_is_refused_before_anything_is_read(tmp_path, command):
    (tmp_path / "lib").mkdir()
    extra = ["--out", tmp_path / "out"] if command == "batch" else ["--start", "walk.bvh"]
    result = run(command, "--library", tmp_path / "lib", "--goal-offset", "0,0,3", *extra)
    assert result.returncode == 2 and "3 m above the floor" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "out").exists()
