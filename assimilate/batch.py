"""The ``rank`` and ``batch`` commands: the motion library from the command line, and the stages at scale.

``rank``  scores every clip of a library folder as the source for I and G (:mod:`engine.library`).
``batch`` runs the stages for every clip (or the top ranked ones) and every character: one task per
clip, each in a fresh Python process with ``bpy`` (bpy is neither fork- nor thread-safe, and a crash
of one clip must not take the batch down), run by a local pool of worker threads that each wait on
one process, or by the workers of a Dask distributed cluster (``--scheduler tcp://HOST:PORT``; the
workers need this package importable and ``bpy``, and ``--out`` on a file system they share).

Outputs in ``--out``: ``<clip>.blend`` (+ ``<clip>.bvh``/``<clip>-<character>.bvh`` with ``--bvh``)
and ``<clip>.json`` (that clip's run report without timings), each written through a temporary name;
``summary.tsv`` and ``report.json`` when the batch ends (clips sorted by name; timings only in
report.json's ``timing`` section, so everything else is the same from run to run). A clip that
fails is reported, its outputs from an earlier batch are removed, and the batch goes on. Exit code:
0 all clips done, 1 some failed, 2 bad input (nothing written).
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

from .arguments import (UsageError, add_clip_options, add_goal_option, add_run_options, analysis_options,
                        characters, goal_offset, output_path, preset_files, require_bpy, target_of)
from .arguments import preset as character_of
from .engine.messages import one_line, quote
from .engine.options import PAPER_PRESETS
from .engine.outputs import OutputPlan, json_text, temporaries_of, write_atomic
from .engine.report import Report
from .engine.report_text import SUMMARY_COLUMNS, summary_row
from .runfiles import FileRun, Outputs, bvh_paths, output_plan

STOPPED = 130  # the exit code of a batch stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report it)

REPORT_VERSION = 1
SCHEDULER_TIMEOUT = 10.0  # s to reach a Dask scheduler
TASK_ENV = "ASSIMILATE_TASK"


# ------------------------------------------------------------------------------------------------
# Command-line wiring (called from cli.build_parser)


def add_commands(commands) -> None:
    rank = commands.add_parser("rank", help="rank the clips of a library folder as sources for I and G")
    _add_reference_options(rank)
    rank.add_argument("--top", type=int, default=10, help="how many candidates to print (default: 10; 0 = all)")
    rank.add_argument("--json", default=None, help="also write the ranking to this .json file")
    rank.add_argument("--workers", type=int, default=1,
                      help="processes that analyse the clips not cached yet (default: 1, this one)")
    add_clip_options(rank)
    rank.set_defaults(handler=command_rank)
    batch = commands.add_parser("batch", help="the stages for every clip of a library folder, one .blend per clip")
    _add_reference_options(batch, required=False)
    batch.add_argument("--rank-top", type=int, default=None, metavar="N",
                       help="only the N best ranked clips for --start (default: every clip, I = its own first frame)")
    batch.add_argument("--start-frame", type=float, default=None,
                       help="without --start: I is this frame of each clip (default: its first)")
    batch.add_argument("--out", required=True, help="output folder")
    batch.add_argument("--bvh", action="store_true", help="also write each character's final motion as BVH")
    batch.add_argument("--workers", type=int, default=1,
                       help="local worker processes (default: 1; 0 = in this process); with --rank-top they also "
                            "analyse the library's clips not cached yet")
    batch.add_argument("--scheduler", default=None, help="run the tasks on a Dask cluster: tcp://HOST:PORT")
    add_run_options(batch, goal=False)
    add_clip_options(batch, many=True)
    batch.set_defaults(handler=command_batch)


def _add_reference_options(parser, required: bool = True) -> None:
    parser.add_argument("--library", required=True, help="a folder of .bvh files")
    parser.add_argument("--start", required=required, default=None, metavar="CLIP.bvh[:FRAME]",
                        help="I: a frame of this clip (a file, or a clip of the library; default frame: its first)")
    add_goal_option(parser)


def parse_start(text: str, library_dir) -> tuple:
    """``(path, frame or None)`` of ``CLIP[:FRAME]``; a bare name is looked up in the library."""
    path, frame = text, None
    head, sep, tail = text.rpartition(":")
    if sep and head:
        try:
            frame = float(tail)
            path = head
        except ValueError:
            pass
    candidate = Path(path)
    if not candidate.is_file() and (Path(library_dir) / path).is_file():
        candidate = Path(library_dir) / path
    if not candidate.is_file():
        raise UsageError(f"--start clip not found: {path}")
    return candidate, frame


# ------------------------------------------------------------------------------------------------
# rank


class ReadingProgress:
    """What reading a library does, on ``stream``: on a terminal one line kept up to date (the
    clips read so far); otherwise a line per clip analysed (each takes about a second; those read
    from the cache are too many and too quick to list)."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def __call__(self, done: int, total: int, name: str, analysed: bool) -> None:
        if self.tty:
            self.stream.write(f"\r\x1b[Kreading    {done}/{total} clips: {name}" + ("\n" if done == total else ""))
        elif analysed:
            self.stream.write(f"analysed   {name} ({done}/{total})\n")
        self.stream.flush()


def rank_library(args, out=sys.stdout, err=sys.stderr, stop: Stop | None = None, launcher=None) -> tuple:
    """Rank the library (read through its cache, one clip at a time) for the reference:
    ``(candidates, tally, skipped, reference, start)``; ``stop``: a batch's, whose signals stop the
    worker processes that analyse the clips not cached yet (started by ``launcher``, :func:`task_command`)."""
    from .blender import library as blender_library
    from .blender.bvh import new_empty_scene

    offset = goal_offset(args.goal_offset)
    require_bpy()
    options, preset = analysis_options(args), character_of(args)
    files = blender_library.library_files(args.library)
    reference_path, frame = parse_start(args.start, args.library)
    new_empty_scene()
    workers, analysed, processes = max(getattr(args, "workers", 1), 1), 0, 0
    if workers > 1:
        stale = blender_library.stale_files(args.library, preset, options)
        if len(stale) > 1:
            processes = min(workers, len(stale))
            print(f"analysing  {len(stale)} clips not cached yet, in {processes} processes", file=err, flush=True)
            cache_in_parallel(stale, preset, options, processes, stop, launcher)
            analysed = len(set(stale) - set(blender_library.stale_files(args.library, preset, options)))
    candidates, tally, other, reference, start = blender_library.rank_folder(args.library, reference_path, frame,
                                                                             offset, preset, options,
                                                                             ReadingProgress(err))
    tally.hits, tally.misses = tally.hits - analysed, tally.misses + analysed  # read from the cache the workers made
    skipped = tally.skipped + other
    by = f", {analysed} of them by {processes} processes" if processes else ""
    print(f"library    {args.library}: {len(files)} clips ({tally.hits} from the cache, {tally.misses} analysed{by}), "
          f"{len(skipped)} skipped", file=out)
    for name, reason in skipped:
        print(f"skipped    {name}: {reason}", file=err)
    if not candidates:
        raise UsageError(f"no clip of the library could be ranked ({len(skipped)} skipped)")
    return candidates, tally, skipped, reference, start


def library_plan(args, presets) -> OutputPlan:
    """An output plan whose inputs are the library's clips, the --start clip and the ``presets``."""
    from .blender.library import library_files

    plan = output_plan()
    plan.read(*library_files(args.library), *preset_files(presets))
    if args.start is not None:
        plan.read(parse_start(args.start, args.library)[0])
    return plan


def command_rank(args) -> int:
    goal_offset(args.goal_offset)  # checked before anything is read
    if args.top < 0:
        raise UsageError(f"--top must be 0 or more, got {args.top}")
    if args.workers < 1:
        raise UsageError(f"--workers must be 1 or more, got {args.workers}")
    plan = library_plan(args, [args.preset])
    json_path = plan.write(output_path(args.json, ".json", "--json"), "--json") if args.json else None
    plan.check()
    clock = time.perf_counter()
    candidates, tally, skipped, reference, _ = rank_library(args, launcher=getattr(args, "task_launcher", None))
    seconds = time.perf_counter() - clock
    shown = candidates if args.top == 0 else candidates[:args.top]
    print(f"reference  I = {reference.name} frame {args.start.rpartition(':')[2] if ':' in args.start else 'first'}; "
          f"G = I + ({args.goal_offset}) m; score = h(I, S*) + h(S**, G) in W^2")
    print(f"{'rank':>4}  {'clip':30s} {'score':>10}  why")
    for c in shown:
        print(f"{c.rank:>4}  {c.name:30s} {c.score:10.4g}  {c.explain()}")
    print(f"seconds    {seconds:.3f} (reading {tally.hits + tally.misses} clips, {tally.misses} analysed, and ranking)")
    if json_path is not None:
        document = {"version": REPORT_VERSION, "reference": reference.name, "start": args.start,
                    "goal_offset": args.goal_offset, "candidates": [c.to_json() for c in candidates],
                    "skipped": [{"clip": n, "reason": r} for n, r in skipped]}
        text = json_text(document)
        with plan.writing() as writing:
            writing.text(json_path, text)
        print(f"wrote      {json_path}")
    return 0


# ------------------------------------------------------------------------------------------------
# batch: tasks


def clip_run(clip: Path, out_dir: Path, common: FileRun, bvh: bool) -> FileRun:
    """One clip's run of a batch: ``common``'s settings on ``clip``, its files in ``out_dir`` named
    after it (with its characters' BVH files if ``bvh``), its report without timings (so that it
    is the same from run to run)."""
    stem = clip.stem
    outputs = Outputs(out_dir / f"{stem}.blend", out_dir / f"{stem}.json",
                      bvh_paths(out_dir / f"{stem}.bvh", common.characters) if bvh else {})
    return replace(common, source=clip, outputs=outputs, timings=False)


def _files(run: FileRun) -> list:
    """The paths a clip's run writes."""
    return [run.outputs.blend, run.outputs.report, *run.outputs.bvh.values()]


def run_task_here(task: dict) -> dict:
    """One clip through the stages in this process (needs bpy): writes its outputs, returns its figures."""
    from .blender.headless import run_files

    clock = time.perf_counter()
    run = FileRun.from_json(task["run"])
    result = run_files(run, run.plan())
    return {"clip": run.source.name, "status": "ok", "report": result.report.to_json(),
            "seconds": {"stages": result.result.report.seconds.to_json(), "task": time.perf_counter() - clock}}


def task_command(launcher=None) -> list:
    """How to start a fresh interpreter with bpy that runs one task: ``launcher()`` (inside a Blender
    binary: Blender itself, :mod:`blender.cli_command`), else this Python, as a module."""
    if launcher is not None:
        return launcher()
    return [sys.executable, "-m", "assimilate.batch"]


class Stopped(KeyboardInterrupt):
    """Raised in the main thread by :class:`Stop` when a signal stops the batch."""


class Stop:
    """SIGINT and SIGTERM during a batch (:meth:`installed`): no new clip starts, the processes of
    the clips running are terminated (:meth:`run` starts them), and :class:`Stopped` is raised in
    the main thread, once; the batch then reports what finished."""

    def __init__(self):
        self.signal: str | None = None  # the name of the signal that stopped the batch
        self._running: set = set()

    @contextlib.contextmanager
    def installed(self):
        previous = {number: signal.signal(number, self._handle) for number in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)

    def _handle(self, number, frame) -> None:
        if self.signal is not None:  # stopping already: let the report be written
            return
        self.signal = signal.Signals(number).name
        for process in list(self._running):
            process.terminate()
        raise Stopped(self.signal)

    def run(self, command: list, env: dict, timeout: float):
        """``command`` in a new process: ``(return code, stderr)``, or None when the batch stopped
        before or while it ran (the process is terminated). ``TimeoutExpired`` after ``timeout`` s."""
        if self.signal is not None:
            return None
        process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self._running.add(process)
        try:
            if self.signal is not None:  # the signal came while it started
                process.terminate()
            _, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()
            raise
        finally:
            self._running.discard(process)
        return None if self.signal is not None else (process.returncode, stderr)


def _spawn(task: dict, stop: Stop | None = None, launcher=None) -> tuple:
    """Run ``task`` in a fresh process (:func:`task_main`): ``(its result, None)``, or ``(None, why)``
    when the process left no result (its last line of stderr, None when ``stop`` stopped it) or
    timed out."""
    repo = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [repo, os.environ.get("PYTHONPATH")])))
    env.setdefault("ASSIMILATE_WORKERS", "1")  # the processes share the cores among them, not within one
    with tempfile.TemporaryDirectory(prefix="assimilate-task-") as scratch:
        result_path = Path(scratch) / "result.json"
        env[TASK_ENV] = json.dumps({**task, "result": str(result_path)})
        try:
            done = (stop or Stop()).run(task_command(launcher), env, task.get("timeout", 3600))
        except subprocess.TimeoutExpired:
            return None, "the task timed out"
        if result_path.exists():
            return json.loads(result_path.read_text()), None
        if done is None:
            return None, None
        code, stderr = done
        lines = (stderr or "").strip().splitlines()
        return None, lines[-1] if lines else f"the task process exited with code {code}"


def run_task(task: dict, stop: Stop | None = None, launcher=None) -> dict:
    """One clip in a fresh process (the unit of work locally and on a Dask worker); never raises:
    a failure comes back as ``{"status": "failed", "error": ...}``, a clip ``stop`` ended as
    ``{"status": "stopped"}``. A clip that does not finish leaves no temporary file; one that
    fails, none of its outputs either (nothing of it may look complete)."""
    clock = time.perf_counter()
    result, why = _spawn(task, stop, launcher)
    run = FileRun.from_json(task["run"])
    if result is None:
        stopped = why is None
        result = {"clip": Path(task["clip"]).name, "status": "stopped" if stopped else "failed",
                  "error": f"stopped by {stop.signal}" if stopped else why}
    if result["status"] != "ok":
        for path in _files(run):
            for leftover in temporaries_of(path) + ([path] if result["status"] == "failed" and path.exists() else []):
                leftover.unlink(missing_ok=True)
    result.setdefault("seconds", {})["wall"] = time.perf_counter() - clock
    return result


def cache_task_here(task: dict) -> dict:
    """Analyse and cache some files of a library in this process (needs bpy)."""
    from .blender import library as blender_library
    from .blender.bvh import new_empty_scene
    from .engine.options import AnalysisOptions
    from .engine.parts import preset_from_json

    new_empty_scene()
    blender_library.cache_files(task["files"], preset_from_json(task["preset"]), AnalysisOptions(**task["options"]))
    return {"status": "ok"}  # what was cached is read from the cache afterwards, not from here


def cache_in_parallel(paths, preset, options, workers: int, stop: Stop | None = None, launcher=None) -> None:
    """Analyse and cache library files in ``workers`` fresh processes at once (a library's first
    read is mostly Blender's BVH importer, about a second a clip, one core each). A file a process
    could not analyse or cache is left as it was (the reading that follows analyses it again, and
    reports why it fails)."""
    tasks = [{"kind": "cache", "files": [str(p) for p in paths[n::workers]], "preset": preset.to_json(exact=True),
              "options": asdict(options)} for n in range(workers) if paths[n::workers]]
    with concurrent.futures.ThreadPoolExecutor(max_workers=len(tasks)) as pool:  # each thread waits on one process
        list(pool.map(lambda task: _spawn(task, stop, launcher), tasks))


def task_main() -> int:
    """Entry point of a task process: the task in $ASSIMILATE_TASK, the result written to its file."""
    task = json.loads(os.environ[TASK_ENV])
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            result = cache_task_here(task) if task.get("kind") == "cache" else run_task_here(task)
    except Exception as error:  # reported, never hidden: the batch goes on
        result = {"clip": Path(task.get("clip", "")).name, "status": "failed", "error": one_line(error)}
    write_atomic(Path(task["result"]), lambda file: file.write(json_text(result, None).encode()))
    return 0


# ------------------------------------------------------------------------------------------------
# batch: running and reporting


class Progress:
    """A small progress bar on stderr (a line per clip when stderr is not a terminal)."""

    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.stream, self.width = total, stream, width
        self.done, self.failed, self.start = 0, 0, time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def update(self, result: dict) -> None:
        self.done += 1
        self.failed += result["status"] != "ok"
        filled = int(self.width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (self.width - filled)
        note = f"{result['clip']} {'ok' if result['status'] == 'ok' else 'FAILED: ' + result.get('error', '')}"
        line = (f"[{bar}] {self.done}/{self.total} clips, {self.failed} failed, "
                f"{time.perf_counter() - self.start:.0f} s  {note}")
        self.stream.write(("\r\x1b[K" + line) if self.tty else line + "\n")
        if self.tty and self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def execute(tasks: list, workers: int = 1, scheduler: str | None = None, progress=None,
            stop: Stop | None = None, launcher=None) -> list:
    """Run the tasks (locally, each in a process ``launcher`` starts (:func:`task_command`), or on a
    Dask cluster); results in the tasks' order. When ``stop`` stops the batch, a task that did not
    finish has None (or a ``"stopped"`` result): clips running on a cluster's workers are let
    finish there, only the ones not started are cancelled."""
    results = [None] * len(tasks)

    def record(n: int, result: dict) -> None:
        results[n] = result
        if progress and result["status"] != "stopped":
            progress(result)

    if scheduler is not None:
        _run_on_cluster(tasks, scheduler, record)
    elif workers == 0:
        try:
            for n, task in enumerate(tasks):
                try:
                    result = run_task_here(task)
                except Exception as error:
                    result = {"clip": Path(task["clip"]).name, "status": "failed", "error": one_line(error)}
                record(n, result)
        except Stopped:
            pass
    else:
        _run_locally(tasks, workers, record, stop or Stop(), launcher)
    return results


def _run_locally(tasks: list, workers: int, record, stop: Stop, launcher) -> None:
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers)  # each thread waits on one process
    futures = {}
    try:
        for n, task in enumerate(tasks):
            futures[pool.submit(run_task, task, stop, launcher)] = n
        for future in concurrent.futures.as_completed(futures):
            record(futures.pop(future), future.result())
    except Stopped:
        pool.shutdown(wait=True, cancel_futures=True)  # the running clips end with their processes
        for future, n in futures.items():
            if not future.cancelled():
                record(n, future.result())
    finally:
        pool.shutdown(wait=True)


def _run_on_cluster(tasks: list, scheduler: str, record) -> None:
    from distributed import as_completed

    client = connect(scheduler)
    futures = {}
    try:
        for n, task in enumerate(tasks):
            futures[client.submit(run_task, task, key=f"assimilate-{n}-{Path(task['clip']).name}", pure=False)] = n
        for future in as_completed(list(futures)):
            n = futures[future]
            try:
                result = future.result()
            except Exception as error:  # a lost worker
                result = {"clip": Path(tasks[n]["clip"]).name, "status": "failed", "error": one_line(error)}
            record(n, result)
    except Stopped:
        client.cancel([future for future in futures if not future.done()])
    finally:
        client.close()


def connect(address: str):
    """A Dask client for ``tcp://HOST:PORT``, or a one-line error within :data:`SCHEDULER_TIMEOUT`
    whatever the peer does (:func:`check_scheduler` first)."""
    check_scheduler(address, SCHEDULER_TIMEOUT)
    try:
        from distributed import Client
    except ImportError:
        raise UsageError("--scheduler needs the 'distributed' package (pip install distributed)") from None
    import logging

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as error:
        raise UsageError(f"cannot reach the Dask scheduler at {address} within {SCHEDULER_TIMEOUT:g} s "
                         f"({type(error).__name__})") from None


def check_scheduler(address: str, timeout: float) -> None:
    """Refuse (UsageError) an address that does not answer as a Dask scheduler within ``timeout`` s.

    A Dask scheduler sends its handshake as soon as it accepts a connection: one message framed as
    ``distributed``'s TCP comm frames it (its length, the number of frames and their lengths, then
    a msgpack map), some tens of bytes. A peer that is silent (a stalled process, an HTTP server
    waiting for a request), sends something else, or closes is refused here, where ``distributed``
    itself would wait for ever or allocate what a garbage length asks for.
    """
    host, sep, port = address.removeprefix("tcp://").rpartition(":")
    if not address.startswith("tcp://") or not sep or not host or not port.isdigit():
        raise UsageError(f"--scheduler takes tcp://HOST:PORT, got {quote(address)}")
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as peer:
            length = int.from_bytes(_receive(peer, 8, deadline), "little")
            message = _receive(peer, length, deadline) if 16 <= length <= 1 << 16 else b""
    except TimeoutError:
        raise UsageError(f"the scheduler at {address} did not answer within {timeout:g} s: it is not a Dask "
                         "scheduler, or a stalled one") from None
    except (OSError, ValueError) as error:  # refused, unreachable, closed, a bad host name
        raise UsageError(f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
                         f"({type(error).__name__})") from None
    if not _is_dask_handshake(message):
        raise UsageError(f"{address} is not a Dask scheduler (its first bytes are not a Dask handshake)")


def _is_dask_handshake(message: bytes) -> bool:
    """Whether ``message`` (after its 8-byte length) is a few frames whose first is a msgpack map."""
    frames = int.from_bytes(message[:8], "little")
    if not 1 <= frames <= 16 or len(message) < 8 + 8 * frames:
        return False
    sizes = [int.from_bytes(message[8 * k:8 * k + 8], "little") for k in range(1, frames + 1)]
    first = message[8 + 8 * frames:9 + 8 * frames]
    return 8 + 8 * frames + sum(sizes) == len(message) and bool(first) and (
        first[0] >> 4 == 0x8 or first[0] in (0xDE, 0xDF))  # fixmap, map 16, map 32


def _receive(peer: socket.socket, count: int, deadline: float) -> bytes:
    """``count`` bytes from ``peer`` by ``deadline`` (``TimeoutError``; ``ConnectionError`` if it closes)."""
    data = b""
    while len(data) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        peer.settimeout(left)
        block = peer.recv(count - len(data))
        if not block:
            raise ConnectionError("the peer closed the connection")
        data += block
    return data


def command_batch(args) -> int:
    from .blender.library import library_files, scans

    offset = goal_offset(args.goal_offset)
    if args.workers < 0:
        raise UsageError(f"--workers must be 0 or more, got {args.workers}")
    if args.rank_top is not None and (args.rank_top < 1 or args.start is None):
        raise UsageError("--rank-top takes N >= 1 and needs --start CLIP[:FRAME]")
    chosen = characters(args)
    require_bpy()
    options = analysis_options(args)
    files = library_files(args.library)
    out_dir = Path(args.out)
    if scans(args.library, out_dir):
        raise UsageError(f"--out is the library folder itself ({out_dir}): its clips would be overwritten and its "
                         "outputs read as clips; give another folder, or a subfolder (a library's subfolders are "
                         "not read)")
    start_clip, start_frame = parse_start(args.start, args.library) if args.start is not None else (None,
                                                                                                   args.start_frame)
    common = FileRun(Path(), Outputs(Path(), Path()), chosen, options,
                     start_clip=start_clip, start_frame=start_frame, goal_offset=tuple(float(v) for v in offset),
                     budget=args.search_budget, target=target_of(args),
                     preset_files=tuple(preset_files(args.preset_list or PAPER_PRESETS)))
    plan, summary_path, report_path = _batch_plan(args, files, common, out_dir)
    if args.scheduler:
        connect(args.scheduler).close()  # unreachable: fail before any output
    launcher = getattr(args, "task_launcher", None)
    stop = Stop()
    with stop.installed():
        ranking = None
        try:
            if args.rank_top is not None:
                candidates, *_ = rank_library(args, stop=stop, launcher=launcher)
                ranking = [c.to_json() for c in candidates[:args.rank_top]]
                files = [Path(args.library) / c["name"] for c in ranking]
        except Stopped:
            print(f"batch      stopped by {stop.signal} while ranking: no clip ran, nothing written", file=sys.stderr)
            return STOPPED
        tasks = [{"clip": str(path), "run": clip_run(path, out_dir, common, args.bvh).to_json()}
                 for path in sorted(files, key=lambda p: p.name)]
        clock = time.perf_counter()
        results = execute(tasks, args.workers, args.scheduler, Progress(len(tasks)).update, stop, launcher)
        wall = time.perf_counter() - clock
        finished = [r for r in results if r is not None and r["status"] != "stopped"]
        settings = {"start": args.start, "start_frame": start_frame, "goal_offset": [float(v) for v in offset],
                    "characters": sorted(chosen), "options": asdict(options), "bvh": bool(args.bvh),
                    "rank_top": args.rank_top, "target": common.target.describe() if common.target else None}
        report = _batch_report(args, settings, tasks, results, finished, stop.signal, wall, ranking)
        text = json_text(report)
        rows = [list(SUMMARY_COLUMNS)] + [summary_row(r["clip"], r["status"], Report.from_json(r["report"])
                                                      if r.get("report") else None, r.get("error", ""))
                                          for r in finished]
        with plan.writing() as writing:
            writing.text(summary_path, "\n".join("\t".join(row) for row in rows) + "\n")
            writing.text(report_path, text)
    failed = [r for r in finished if r["status"] != "ok"]
    for r in failed:
        print(f"failed     {r['clip']}: {r.get('error', '')}", file=sys.stderr)
    stopped = f"stopped by {stop.signal}: " if stop.signal else ""
    print(f"batch      {stopped}{len(finished) - len(failed)} of {len(tasks)} clips done, {len(failed)} failed"
          + (f", {len(tasks) - len(finished)} not finished" if stop.signal else "")
          + f", {wall:.1f} s ({report['timing']['clips_per_min']:.2f} clips/min)")
    print(f"wrote      {summary_path} and {report_path}")
    return STOPPED if stop.signal else 1 if failed else 0


def _batch_plan(args, files, common: FileRun, out_dir: Path) -> tuple:
    """``(plan, summary path, report path)``: every clip's outputs and the batch's own, checked
    against the library's clips, the --start clip, the rig and the presets before anything runs."""
    plan = library_plan(args, args.preset_list or PAPER_PRESETS)
    if common.target is not None:
        plan.read(*common.target.files())
    for path in files:
        clip_run(path, out_dir, common, args.bvh).outputs.planned(plan)
    summary_path = plan.write(out_dir / "summary.tsv", "the summary")
    report_path = plan.write(out_dir / "report.json", "the batch report")
    plan.check()
    return plan, summary_path, report_path


def _batch_report(args, settings: dict, tasks: list, results: list, finished: list, stopped_by, wall: float,
                  ranking) -> dict:
    """The batch's report.json: the settings, the finished clips' results (timings apart), and what
    a signal left unfinished."""
    return {"version": REPORT_VERSION, "library": str(args.library), "clips": len(finished),
            "failed": sum(r["status"] != "ok" for r in finished), "stopped_by": stopped_by,
            "not_finished": [Path(task["clip"]).name for task, r in zip(tasks, results)
                             if r is None or r["status"] == "stopped"],
            "settings": settings, "ranking": ranking,
            "results": [{k: r.get(k) for k in ("clip", "status", "error", "report") if r.get(k) is not None}
                        for r in finished],
            "timing": {"wall_s": wall, "workers": args.workers, "scheduler": args.scheduler,
                       "clips_per_min": 60.0 * len(finished) / max(wall, 1e-9),
                       "per_clip_s": {r["clip"]: r.get("seconds", {}) for r in finished}}}


if __name__ == "__main__":
    sys.exit(task_main())
