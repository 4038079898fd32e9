"""A second process for the per-chunk phase of long clips, and arrays both processes can write.

numpy runs one thread per Python process here (the chunk code is thousands of small operations,
so threads only wait for each other on the interpreter lock); a second *process* does use the
second core. :func:`dynamics.inverse_dynamics` hands the later half of a long clip's chunks to
one worker process while it computes the first half itself, both writing into the same results:
files in shared memory (``/dev/shm`` where there is one) mapped by both (:func:`shared_empty`).

The number of processes is :func:`count`: ``ASSIMILATE_WORKERS`` in the environment, else 2 on a
machine with 2 or more cores, else 1; :func:`set_count` changes it (the Blender add-on and the
batch's worker processes set 1: inside Blender's UI no process is started, and a batch already
uses every core for its clips). The worker process is started on first use (forkserver where the
platform has it, else spawn: never a fork of a process that runs threads) and kept for later
clips.
"""
from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import os
import sys
import tempfile
import threading
from concurrent.futures import ProcessPoolExecutor

import numpy as np

LOCK = threading.Lock()  # held by the one call that uses the worker and the shared buffers
_count: int | None = None
_pool: ProcessPoolExecutor | None = None


def count() -> int:
    """Processes a long clip's inverse dynamics may use (1 or 2)."""
    if _count is None:
        value = os.environ.get("ASSIMILATE_WORKERS")
        return max(1, min(2, int(value))) if value else (2 if (os.cpu_count() or 1) >= 2 else 1)
    return _count


def set_count(n: int | None) -> None:
    """Use ``n`` processes from now on (1: never start one); ``None``: back to the default."""
    global _count
    _count = None if n is None else max(1, min(2, int(n)))


def submit(function, *args):
    """Run ``function(*args)`` in the worker process (started on first use); a Future."""
    global _pool
    if _pool is None or getattr(_pool, "_broken", False):
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        _pool = ProcessPoolExecutor(max_workers=1, mp_context=context)
    with _main_hidden():  # the worker is started by this submit
        return _pool.submit(function, *args)


@contextlib.contextmanager
def _main_hidden():
    """Start processes without running the caller's script again in them.

    A new process (spawn, forkserver) imports the parent's ``__main__`` by path, so a batch script
    without an ``if __name__ == "__main__"`` guard would run again, and fail, in the worker. The
    worker only needs the engine: while it starts, ``__main__`` shows neither file nor spec.
    """
    main = sys.modules.get("__main__")
    saved = {key: main.__dict__[key] for key in ("__file__", "__spec__") if main is not None and key in main.__dict__}
    try:
        for key in saved:
            if key == "__spec__":
                main.__spec__ = None
            else:
                del main.__dict__[key]
        yield
    finally:
        for key, value in saved.items():
            main.__dict__[key] = value


_buffers: dict = {}  # (name, shape) -> (array, path): kept, so that their pages are touched once


def shared_buffer(name: str, shape: tuple) -> tuple:
    """``(array, path)``: a float64 array both processes can map (:func:`open_shared`), reused by
    every call with the same name and shape (its contents are the last call's).

    Backed by a file in shared memory, removed when this process exits.
    """
    key = (name, tuple(shape))
    if key not in _buffers:
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
        handle, path = tempfile.mkstemp(prefix="assimilate-", suffix=".f64", dir=folder)
        os.close(handle)
        _buffers[key] = np.memmap(path, dtype=np.float64, mode="w+", shape=shape).view(np.ndarray), path
        if len(_buffers) == 1:
            atexit.register(release)
    return _buffers[key]


_opened: dict = {}  # in the worker: path -> array, mapped once (a fresh mapping faults on every page)


def open_shared(path: str, shape: tuple) -> np.ndarray:
    """The array of :func:`shared_buffer`, in the worker process."""
    if path not in _opened or _opened[path].shape != tuple(shape):
        _opened[path] = np.memmap(path, dtype=np.float64, mode="r+", shape=shape).view(np.ndarray)
    return _opened[path]


def release() -> None:
    """Forget the shared buffers and remove their files (arrays already handed out stay valid)."""
    for _, path in _buffers.values():
        try:
            os.remove(path)
        except OSError:
            pass
    _buffers.clear()
