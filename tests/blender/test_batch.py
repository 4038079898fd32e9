"""Batch: every clip of a folder through the stages, locally (1 and 2 workers) and on a real Dask cluster.

Heavy (each clip is a fresh bpy process): runs in the blender-5.2 env only, which has dask pinned.
"""
import json
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import threading
import time

import pytest

bpy = pytest.importorskip("bpy")

from conftest import REPO  # noqa: E402
from pathlib import Path  # noqa: E402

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
def one_worker(library):
    out = library / "results"  # a subfolder of the library: the library's reading does not see it
    mask = os.umask(0o022)
    try:
        result = run("batch", "--library", library, "--preset", "standard", "--out", out, "--workers", "1",
                     "--goal-offset", "0,2,0", "--bvh")
    finally:
        os.umask(mask)
    return out, result


def test_batch_reports_the_failed_clip_goes_on_and_exits_1(one_worker):
    out, result = one_worker
    assert result.returncode == 1, result.stderr
    assert "failed     c_broken.bvh:" in result.stderr and "2 of 3 clips done, 1 failed" in result.stdout
    assert "[" in result.stderr and "3/3 clips" in result.stderr  # the progress bar
    names = sorted(p.name for p in out.iterdir())
    assert names == ["12_01_walk.blend", "12_01_walk.bvh", "12_01_walk.json", "b_walk.blend", "b_walk.bvh",
                     "b_walk.json", "report.json", "summary.tsv"]  # nothing of the failed clip, no .part files
    for name in names:  # the user's umask, not mkstemp's 0600
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o644, name
    rows = [line.split("\t") for line in (out / "summary.tsv").read_text().splitlines()]
    assert [r[0] for r in rows[1:]] == ["12_01_walk.bvh", "b_walk.bvh", "c_broken.bvh"]
    assert [r[1] for r in rows[1:]] == ["ok", "ok", "failed"]
    report = json.loads((out / "report.json").read_text())
    assert report["failed"] == 1 and "seconds" not in json.dumps(report["results"])  # timings only in "timing"
    assert report["timing"]["clips_per_min"] > 0


def test_batch_puts_every_clip_onto_the_character_rig(tmp_path):
    library = tmp_path / "lib"
    library.mkdir()
    shutil.copy(CMU / "131_01_start_walk_stop_metres.bvh", library / "walk.bvh")
    out = tmp_path / "child"
    result = run("batch", "--library", library, "--preset", "child", "--target-body", "child", "--out", out,
                 "--workers", "1", "--goal-offset", "0,2,0")
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["settings"]["target"] == "the child body"
    [row] = report["results"]
    retarget = row["report"]["retarget"]
    assert retarget["target"] == "the child body" and retarget["leg_length_ratio"] < 0.85
    assert abs(retarget["stride_ratio"] / retarget["leg_length_ratio"] - 1.0) < 0.1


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


def test_an_out_folder_that_is_the_library_is_refused_and_the_clips_kept(library):
    before = {p.name: p.read_bytes() for p in library.glob("*.bvh")}
    result = run("batch", "--library", library, "--out", library / ".", "--preset", "standard", "--bvh")
    assert result.returncode == 2 and "--out is the library folder itself" in result.stderr, result.stderr
    assert {p.name: p.read_bytes() for p in library.glob("*.bvh")} == before
    (library / "report.bvh").write_bytes(before["12_01_walk.bvh"])  # its report would be the batch's report.json
    try:
        clash = run("batch", "--library", library, "--out", library / "elsewhere", "--preset", "standard")
        assert clash.returncode == 2 and "would be one file" in clash.stderr, clash.stderr
        assert not (library / "elsewhere").exists()
    finally:
        (library / "report.bvh").unlink()


def _processes_mentioning(text: str) -> list:
    """The processes whose environment holds ``text`` (a batch's task processes hold its --out)."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and text.encode() in (entry / "environ").read_bytes():
                found.append(int(entry.name))
        except OSError:
            pass
    return found


@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_batch_and_reports_what_finished(tmp_path, signal_number):
    folder = tmp_path / "lib"
    folder.mkdir()
    text = (CMU / "12_01_walk.bvh").read_text()
    for name in ("a_first.bvh", "b_second.bvh", "c_third.bvh"):
        (folder / name).write_text(text)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    batch = subprocess.Popen([sys.executable, "-m", "assimilate", "batch", "--library", folder, "--out", out,
                              "--preset", "standard", "--workers", "1", "--goal-offset", "0,2,0", "--bvh"],
                             cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not (out / "a_first.json").exists() and batch.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(1.0)  # the second clip's process is running
        assert _processes_mentioning(str(out)), "no clip was running"
        clock = time.monotonic()
        batch.send_signal(signal_number)
        stdout, stderr = batch.communicate(timeout=60)
    finally:
        if batch.poll() is None:
            batch.kill()
            batch.communicate()
    assert batch.returncode == 130, stderr
    assert time.monotonic() - clock < 20 and not _processes_mentioning(str(out))  # its clip processes are gone
    assert f"stopped by {signal.Signals(signal_number).name}: 1 of 3 clips done" in stdout, stdout
    assert "Traceback" not in stderr
    assert sorted(p.name for p in out.iterdir()) == ["a_first.blend", "a_first.bvh", "a_first.json", "report.json",
                                                     "summary.tsv"]  # nothing of the stopped clip, no temporary
    rows = [line.split("\t")[:2] for line in (out / "summary.tsv").read_text().splitlines()[1:]]
    assert rows == [["a_first.bvh", "ok"]]
    report = json.loads((out / "report.json").read_text())
    assert report["stopped_by"] == signal.Signals(signal_number).name and report["clips"] == 1
    assert report["not_finished"] == ["b_second.bvh", "c_third.bvh"]


class _Peer:
    """A local TCP server that accepts connections and ``answer(connection)``s each, in a thread."""

    def __init__(self, answer):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.server.getsockname()[1]}"
        self.connections = []
        threading.Thread(target=self._serve, args=(answer,), daemon=True).start()

    def _serve(self, answer):
        while True:
            try:
                connection, _ = self.server.accept()
            except OSError:
                return
            self.connections.append(connection)
            answer(connection)

    def close(self):
        self.server.close()
        for connection in self.connections:
            connection.close()


def test_a_scheduler_that_answers_garbage_is_refused_at_once(library, tmp_path):
    peer = _Peer(lambda c: c.sendall(b"SSH-2.0-OpenSSH_9.6\r\n" + bytes(range(256)) * 8))
    try:
        clock = time.monotonic()
        result = run("batch", "--library", library, "--out", tmp_path / "out", "--scheduler", peer.address)
    finally:
        peer.close()
    assert result.returncode == 2 and "is not a Dask scheduler" in result.stderr, result.stderr
    assert time.monotonic() - clock < 9 and "Traceback" not in result.stderr and "EiB" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_a_scheduler_that_never_answers_is_given_up_after_10_s(library, tmp_path):
    peer = _Peer(lambda c: None)  # accepts, then says nothing
    try:
        clock = time.monotonic()
        result = run("batch", "--library", library, "--out", tmp_path / "out", "--scheduler", peer.address,
                     timeout=120)
        seconds = time.monotonic() - clock
    finally:
        peer.close()
    assert result.returncode == 2 and "did not answer within 10 s" in result.stderr, result.stderr
    assert 9.5 < seconds < 25 and len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_an_http_server_is_not_taken_for_a_scheduler():
    import http.server

    from assimilate import batch
    from assimilate.arguments import UsageError

    server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with pytest.raises(UsageError, match="did not answer within 1 s: it is not a Dask scheduler"):
            batch.check_scheduler(f"tcp://127.0.0.1:{server.server_address[1]}", 1.0)  # it waits for a request
    finally:
        server.shutdown()
        server.server_close()
