#!/usr/bin/env python3
"""Motion-library and batch figures (needs bpy: run with a blender-* env's Python; tools/bench.py's
``library`` section does). Prints readable lines, then one JSON line:

    rank_s_100_clips        median seconds to rank a library of 100 clips (about 50,000 states) after
                            caching, as ``rank`` does: every clip's cached features read (each clip's
                            bytes hashed, each entry's checksum checked) and ranked, one clip at a
                            time; target <= 1 s.
    rank_cache_read_s       median seconds of reading the cached features alone.
    rank_peak_mib           peak memory traced through one rank (tracemalloc).
    first_read_s            {"1": .., "2": ..}: seconds of the first read (every clip analysed and cached)
                            in this process, and in 2 worker processes (``rank --workers 2``).
    rank_states             states in that library.
    batch_clips_per_min     {"1": .., "2": ..}: batch throughput with 1 and 2 local workers (4 short clips,
                            the standard character).

The 100 clips are the bundled CMU walk 131_01 (249 states) played forwards then backwards (about 500
states), each made distinct by a per-clip root offset and a small turn of one joint channel.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
WALK = REPO / "data" / "mocap" / "cmu" / "131_01_start_walk_stop_metres.bvh"
SHORT = REPO / "data" / "mocap" / "cmu" / "12_01_walk.bvh"
TARGET_S = 1.0


def make_library(folder: Path, count: int) -> None:
    text = WALK.read_text().splitlines()
    at = next(n for n, line in enumerate(text) if line.strip() == "MOTION")
    header, frame_time = text[:at + 1], text[at + 2]
    rows = [np.array(line.split(), float) for line in text[at + 3:] if line.strip()]
    motion = np.array(rows + rows[::-1][1:])
    for n in range(count):
        m = motion.copy()
        m[:, 0] += 0.05 * n  # root X (the clip's channels start with the root position)
        m[:, 8] += 0.2 * (n % 17)  # a small turn of one joint channel
        body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in m)
        (folder / f"walk_{n:03d}.bvh").write_text("\n".join(header + [f"Frames: {len(m)}", frame_time, body]) + "\n")


def bench_rank(count: int, repeats: int) -> dict:
    import tracemalloc

    from assimilate.batch import cache_in_parallel
    from assimilate.blender import library as blender_library
    from assimilate.blender.bvh import new_empty_scene
    from assimilate.engine.options import AnalysisOptions
    from assimilate.engine.parts import standard_preset

    folder = Path(tempfile.mkdtemp(prefix="assimilate-bench-lib-"))
    preset, options = standard_preset(), AnalysisOptions()
    try:
        make_library(folder, count)
        new_empty_scene()
        reference = sorted(folder.glob("*.bvh"))[0]
        clock = time.perf_counter()
        tally = blender_library.Library()
        states = sum(f.state_count for f in blender_library.folder_features(folder, preset, options, tally))
        build_s = time.perf_counter() - clock
        print(f"library of {count} clips ({tally.misses} read), {states} states: first read (analyse + cache) "
              f"{build_s:.1f} s, {len(tally.skipped)} skipped")
        shutil.rmtree(folder / ".assimilate-cache")
        clock = time.perf_counter()
        cache_in_parallel(blender_library.stale_files(folder, preset, options), preset, options, 2)
        parallel_s = time.perf_counter() - clock
        assert not blender_library.stale_files(folder, preset, options)
        print(f"  first read with 2 worker processes (rank --workers 2): {parallel_s:.1f} s "
              f"({build_s / parallel_s:.2f} x faster)")
        times, load_times = [], []
        for _ in range(repeats):
            clock = time.perf_counter()
            for _ in blender_library.folder_features(folder, preset, options):
                pass
            load_times.append(time.perf_counter() - clock)
            clock = time.perf_counter()
            candidates, tally, *_ = blender_library.rank_folder(folder, reference, None, (0.0, 3.0, 0.0), preset, options)
            times.append(time.perf_counter() - clock)
            assert tally.hits == count and len(candidates) == count, (tally.hits, tally.skipped)
        tracemalloc.start()
        blender_library.rank_folder(folder, reference, None, (0.0, 3.0, 0.0), preset, options)
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
        median, read = float(np.median(times)), float(np.median(load_times))
        print(f"  rank after caching: median {median:.3f} s ({repeats} runs; reading the cache alone {read:.3f} s); "
              f"target <= {TARGET_S:g} s: {'met' if median <= TARGET_S else 'NOT met'}")
        print(f"  peak memory of a rank: {peak:.0f} MiB (traced; clips are read and ranked one at a time)")
        return {"rank_s_100_clips": round(median, 3), "rank_states": states, "rank_cache_read_s": round(read, 3),
                "rank_peak_mib": round(peak, 1), "first_read_s": {"1": round(build_s, 1), "2": round(parallel_s, 1)}}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def bench_batch(clips: int) -> dict:
    folder = Path(tempfile.mkdtemp(prefix="assimilate-bench-batch-"))
    figures = {}
    try:
        for n in range(clips):
            shutil.copy(SHORT, folder / f"short_{n}.bvh")
        for workers in (1, 2):
            out = folder / f"out{workers}"
            clock = time.perf_counter()
            result = subprocess.run([sys.executable, "-m", "assimilate", "batch", "--library", str(folder), "--preset",
                                     "standard", "--out", str(out), "--workers", str(workers), "--goal-offset", "0,2,0"],
                                    capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(REPO)))
            wall = time.perf_counter() - clock
            assert result.returncode == 0, result.stderr
            figures[str(workers)] = round(60.0 * clips / wall, 2)
            print(f"  batch of {clips} clips, {workers} worker(s): {wall:.1f} s -> {figures[str(workers)]} clips/min")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"batch_clips_per_min": figures}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--clips", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batch-clips", type=int, default=4)
    args = parser.parse_args()
    figures = bench_rank(args.clips, args.repeats)
    if args.batch_clips:
        figures.update(bench_batch(args.batch_clips))
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
