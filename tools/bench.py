#!/usr/bin/env python3
"""Engine benchmark: inverse dynamics + transition costs on the standard 21-segment body.

    make bench                      # or: "$(python3 tools/testenv.py python engine)" tools/bench.py
    tools/bench.py --quick          # fewer repeats, no 100k-frame timing (a smoke run)
    tools/bench.py --only stages    # one section (repeatable)

Prints readable lines, then ends with exactly one JSON line of figures:

    id_us_per_frame     {"100": us, "1000": us, "10000": us, "100000": us}: median microseconds per
                        frame of the whole per-clip pipeline, inverse_dynamics(body, motion) with its
                        contact model fitted to the clip, plus transition_costs(...), as the engine
                        runs it (clips of dynamics.PARALLEL_STATES frames or more with a second process,
                        see engine/workers.py).
    id_us_per_frame_one_process  the same for those clips with ASSIMILATE_WORKERS=1, timed in
                        alternation with the above.
    transitions_per_s   candidate transitions per second (median) when the search evaluates a
                        batch of N short motions (N, T, B, 4) in one call with a fixed ContactModel();
                        one candidate = one short motion. transition_costs_per_s counts every
                        (T-1) transition of each short motion instead.
    peak_mb_100k        peak memory (MB) of the 100k-frame pipeline: ru_maxrss of a child process
                        that runs it minus that of a child that only imports the engine and builds
                        the motion (ru_maxrss is per process: the worker process that computes part of
                        the chunks is not added; the shared buffers it writes are in the caller's figure).
    stages_s            the paper's experiment on the bundled walk (CMU 131_01, I = its first state,
                        G = 3 m ahead; inputs in tools/bench_data/experiment_131_01.npz, made by
                        tools/make_bench_data.py): median seconds of identify + complement + compose
                        as generate() reports them.
    adapt_s_per_character  median seconds of adapt, over the non-standard characters
                        (strong-muscles, weak-segments) and the repeats.
    stages_s_by_source_states  {"100": s, "1000": s, "10000": s}: identify + complement + compose
                        (median) with the walk tiled to that many source states (identify scales).

Sections are functions ``section_<name>(body, args) -> dict`` listed in SECTIONS; each prints its
own lines and returns the figures it adds to the JSON line. Only numpy/scipy and the engine are
used (no bpy). The environment is left as it is (OPENBLAS_CORETYPE etc. are only reported).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from assimilate.engine.body import standard_body  # noqa: E402
from assimilate.engine.contact import ContactModel  # noqa: E402
from assimilate.engine.costs import transition_costs  # noqa: E402
from assimilate.engine import workers  # noqa: E402
from assimilate.engine.dynamics import PARALLEL_STATES, inverse_dynamics  # noqa: E402
from assimilate.engine.motion import Motion  # noqa: E402
from assimilate.engine.parts import standard_preset  # noqa: E402
from assimilate.engine.rotations import rotvec_to_quat  # noqa: E402

TARGET_US_PER_FRAME_10K = 10.0  # on a 2-core machine; Pinocchio from Python: ~6.5 us/frame on such a body
PINOCCHIO_US_PER_FRAME = 6.5
TARGET_PEAK_MB_100K = 2048.0
FRAME_COUNTS = (100, 1000, 10000, 100000)
BENCH_DATA = os.path.join(REPO, "tools", "bench_data", "experiment_131_01.npz")
PAPER_STAGES_S = 10.0          # the paper: identify + complement + compose, 82-state walk
PAPER_ADAPT_S = 30.0           # the paper: adapt, per character
TARGET_STAGES_S = 0.5          # on a 2-core machine
TARGET_ADAPT_S = 0.5
CHARACTERS = ("standard", "strong-muscles", "weak-segments")
SOURCE_STATES = (100, 1000, 10000)


# ------------------------------------------------------------------------------------------------
# Motions


def smooth_random(body, states: int, dt: float = 1 / 30, seed: int = 0, amplitude: float = 0.4,
                  batch: tuple = (), chunk: int = 20000) -> Motion:
    """Smooth random joint motion (sums of 3 sinusoids per rotation-vector component) and a swaying root.

    Same recipe as tests/engine/synthetic.py, generated ``chunk`` states at a time so that building
    a 100k-state motion costs little more memory than the motion itself.
    """
    rng = np.random.default_rng(seed)
    shape = batch + (body.segment_count, 3, 3)
    freq = rng.uniform(0.3, 1.5, shape)
    phase = rng.uniform(0, 2 * np.pi, shape)
    amp = rng.uniform(0, amplitude / 3, shape)
    root_phase = rng.uniform(0, 6, batch + (1, 3))
    rotation = np.empty(batch + (states, body.segment_count, 4))
    root = np.empty(batch + (states, 3))
    lead = len(batch)
    for start in range(0, states, chunk):
        t = np.arange(start, min(start + chunk, states)) * dt
        where = (slice(None),) * lead + (slice(start, start + len(t)),)  # the time axis follows the batch axes
        angle = 2 * np.pi * freq[..., None, :, :, :] * t[:, None, None, None] + phase[..., None, :, :, :]
        rotvec = np.sum(amp[..., None, :, :, :] * np.sin(angle), axis=-1)
        rotation[where] = rotvec_to_quat(rotvec)
        sway = 0.1 * np.sin(2 * np.pi * 0.5 * t[:, None] + root_phase)
        root[where] = body.joint_offset[0] + sway
        del angle, rotvec
    return Motion(dt, root, rotation)


def pipeline(body, motion, contact_model=None):
    """What a clip (or a batch of candidates) goes through: dynamics, then costs."""
    dyn = inverse_dynamics(body, motion, contact_model)
    return dyn, transition_costs(dyn)


def timed(fn, repeats: int, warmup: int = 1) -> np.ndarray:
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return times


# ------------------------------------------------------------------------------------------------
# Sections


def section_environment(body, args) -> dict:
    print(f"python {platform.python_version()}  numpy {np.__version__}  "
          f"scipy {__import__('scipy').__version__}  cpus {os.cpu_count()}  {platform.machine()}")
    for name in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        if name in os.environ:
            print(f"  {name}={os.environ[name]}")
    try:
        from threadpoolctl import threadpool_info
        for pool in threadpool_info():
            print(f"  threadpool: {pool.get('internal_api')} {pool.get('version')} "
                  f"threads={pool.get('num_threads')} arch={pool.get('architecture')}")
    except ImportError:
        blas = np.__config__.CONFIG.get("Build Dependencies", {}).get("blas", {}) \
            if hasattr(np.__config__, "CONFIG") else {}
        print(f"  blas: {blas.get('name', '?')} {blas.get('version', '')} (threadpoolctl not installed)")
    print(f"body: {body.segment_count} segments, {body.total_mass:.1f} kg")
    return {"numpy": np.__version__, "segments": body.segment_count}


def section_inverse_dynamics(body, args) -> dict:
    print("\ninverse_dynamics(body, motion) + transition_costs(dyn), contact model fitted to the clip:")
    print(f"  (clips of {PARALLEL_STATES} frames or more share their chunks with a second process: "
          f"{workers.count()} processes here; the same code in one process is timed alongside)")
    figures, one_process = {}, {}
    for frames in args.frames:
        motion = smooth_random(body, frames, seed=1)
        repeats = args.repeats if frames <= 10000 else args.repeats_long
        shared = frames >= PARALLEL_STATES and workers.count() > 1
        default = workers.count()

        def run(processes):
            workers.set_count(processes)
            try:
                return timed(lambda: pipeline(body, motion), 1, warmup=0)[0]
            finally:
                workers.set_count(default)

        run(default), shared and run(1)  # warm-up (and the worker process started)
        times, alone = [], []
        for _ in range(repeats):  # alternating, so that both see the same moments of a noisy machine
            times.append(run(default))
            if shared:
                alone.append(run(1))
        times = np.array(times) / frames * 1e6
        figures[str(frames)] = round(float(np.median(times)), 3)
        line = (f"  {frames:>7} frames: median {np.median(times):8.2f} us/frame  "
                f"(min {times.min():.2f}, max {times.max():.2f}; {repeats} runs, "
                f"{np.median(times) * frames * 1e-6:.3f} s/clip)")
        if shared:
            alone = np.array(alone) / frames * 1e6
            one_process[str(frames)] = round(float(np.median(alone)), 3)
            line += f"; one process {np.median(alone):.2f}"
        print(line)
    if "10000" in figures:
        at_10k = figures["10000"]
        ratio = at_10k / TARGET_US_PER_FRAME_10K
        print(f"  target <= {TARGET_US_PER_FRAME_10K:g} us/frame at 10k frames on 2 cores: {at_10k:.3f} "
              f"-> ratio {ratio:.2f} ({'met' if ratio <= 1 else 'NOT met'}); "
              f"vs Pinocchio from Python ~{PINOCCHIO_US_PER_FRAME:g} us/frame: {at_10k / PINOCCHIO_US_PER_FRAME:.2f}x")
    return {"id_us_per_frame": figures, "id_us_per_frame_one_process": one_process}


def section_transitions(body, args) -> dict:
    n, states = args.batch, args.batch_states
    print(f"\ncandidate transitions: batch of N={n} motions x T={states} states, one call, fixed ContactModel():")
    motion = smooth_random(body, states, seed=2, batch=(n,))
    model = ContactModel()

    def run():
        _, costs = pipeline(body, motion, model)
        return costs.g, costs.h

    times = timed(run, args.repeats)
    per_s = n / times
    print(f"  median {np.median(times) * 1e3:.1f} ms/batch (min {times.min() * 1e3:.1f}, max {times.max() * 1e3:.1f}) "
          f"-> {np.median(per_s):,.0f} candidates/s, {np.median(per_s) * (states - 1):,.0f} transition costs/s")
    return {"transitions_per_s": round(float(np.median(per_s))),
            "transition_costs_per_s": round(float(np.median(per_s) * (states - 1))),
            "transition_batch": [n, states]}


def section_peak_memory(body, args) -> dict:
    frames = 100000
    print(f"\npeak memory of the {frames}-frame pipeline (ru_maxrss of child processes):")
    base = _child_maxrss_mb(frames, run=False)
    full = _child_maxrss_mb(frames, run=True)
    peak = full - base
    print(f"  baseline (import + motion): {base:.0f} MB; with dynamics + costs: {full:.0f} MB "
          f"-> pipeline peak {peak:.0f} MB")
    print(f"  target < {TARGET_PEAK_MB_100K:.0f} MB: ratio {peak / TARGET_PEAK_MB_100K:.2f} "
          f"({'met' if peak < TARGET_PEAK_MB_100K else 'NOT met'})")
    return {"peak_mb_100k": round(peak, 1), "peak_mb_100k_baseline": round(base, 1),
            "peak_mb_100k_total": round(full, 1)}


def _child_maxrss_mb(frames: int, run: bool) -> float:
    """ru_maxrss (MB) of a fresh child running :func:`child`.

    Read from RUSAGE_CHILDREN in a small launcher process, not in this one: Linux carries the
    high-water RSS of the process that forks over exec, so a child of this (by now large) process
    would report at least our own size.
    """
    command = [sys.executable, os.path.abspath(__file__), "--child-frames", str(frames)] + ([] if run else ["--no-run"])
    launcher = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
                "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", launcher] + command, check=True, capture_output=True, text=True)
    kb = int(out.stdout.split()[-1])  # kilobytes on Linux (bytes on macOS)
    return kb / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def child(frames: int, run: bool) -> None:
    """Peak-memory child: build the motion and (unless told not to) run the pipeline, keeping its results."""
    body = standard_body(standard_preset())
    motion = smooth_random(body, frames, seed=1)
    if run:
        dyn, costs = pipeline(body, motion)
        assert np.isfinite(costs.g).all()


def experiment_inputs() -> dict:
    """The paper's experiment from :data:`BENCH_DATA`: bodies per character, source, contact, I, G."""
    from assimilate.engine.body import assemble_body
    from assimilate.engine.contact import ContactModel as Contact
    from assimilate.engine.parts import load_preset
    from assimilate.engine.placement import goal_from_offset
    from assimilate.engine.stages.states import take

    data = np.load(BENCH_DATA)
    body = assemble_body(data["names"].tolist(), data["classes"].tolist(), data["parents"], data["heads"],
                         data["distals"], data["rest_world"], load_preset(str(data["preset"])), data["soles"])
    contact = Contact(**{name[len("contact_"):]: (data[name] if data[name].ndim else float(data[name]))
                         for name in data.files if name.startswith("contact_")})
    source = Motion(float(data["dt"]), data["root_position"], data["rotation"])
    start = take(source, 0)
    goal = goal_from_offset(body, start, data["goal_offset"])
    characters = {name: body if name == "standard" else body.with_preset(load_preset(name)) for name in CHARACTERS}
    return dict(body=body, source=source, contact=contact, start=start, goal=goal, characters=characters,
                source_frames=data["source_frames"], goal_offset=data["goal_offset"])


def tiled(source: Motion, states: int) -> Motion:
    """The walk repeated (each copy moved on by the walk's own ground travel) or cut to ``states`` states."""
    copies = -(-states // source.state_count)
    travel = source.root_position[-1] - source.root_position[0]
    travel[2] = 0.0
    root = np.concatenate([source.root_position + c * travel for c in range(copies)])[:states]
    rotation = np.concatenate([source.rotation] * copies)[:states]
    return Motion(source.dt, root, rotation)


def _reach(body, source: Motion, start: Motion) -> float:
    """How far (m) ahead of I, along the way I faces, the source's root gets."""
    from assimilate.engine.placement import heading, offset_in_world

    forward = offset_in_world(float(heading(body, start)[0]), (0.0, 1.0, 0.0))
    return float(np.max((source.root_position - start.root_position[0]) @ forward))


def section_stages(body, args) -> dict:
    """The four stages on the paper's experiment (bundled inputs, no bpy)."""
    from assimilate.engine.placement import goal_from_offset
    from assimilate.engine.stages.experiment import generate

    if not os.path.exists(BENCH_DATA):
        print(f"\nstages: {BENCH_DATA} is missing (make it with tools/make_bench_data.py in a Blender env)")
        return {}
    inputs = experiment_inputs()
    source, standard = inputs["source"], inputs["body"]
    print(f"\nstages on the paper's experiment (CMU 131_01, {source.state_count} source states, G = I + 3 m; "
          f"{args.stage_repeats} runs after one warm-up):")
    first, adapt_times, lengths = [], [], None
    for run in range(args.stage_repeats + 1):
        generation = generate(standard, source, inputs["contact"], inputs["start"], inputs["goal"],
                              inputs["characters"], source_frames=inputs["source_frames"])
        seconds, lengths = generation.report.seconds, generation.report.lengths
        if run == 0:
            continue  # warm-up
        first.append(seconds.identify + seconds.complement + seconds.compose)
        adapt_times += [t for name, t in seconds.adapt.items() if name != "standard"]
    stages_s, adapt_s = float(np.median(first)), float(np.median(adapt_times))
    print(f"  M_R {lengths.M_R}, M_C0 {lengths.M_C0}, M_C1 {lengths.M_C1}, M_T {lengths.M_T} states")
    print(f"  identify + complement + compose: median {stages_s:.3f} s (min {min(first):.3f}, max {max(first):.3f}); "
          f"paper ~{PAPER_STAGES_S:g} s on an 82-state walk; target <= {TARGET_STAGES_S:g} s "
          f"({'met' if stages_s <= TARGET_STAGES_S else 'NOT met'})")
    print(f"  adapt per character: median {adapt_s:.3f} s (min {min(adapt_times):.3f}, max {max(adapt_times):.3f}); "
          f"paper ~{PAPER_ADAPT_S:g} s; target <= {TARGET_ADAPT_S:g} s "
          f"({'met' if adapt_s <= TARGET_ADAPT_S else 'NOT met'})")

    print("  identify + complement + compose by source length (the walk tiled or cut; standard character "
          "only; G = 3 m ahead, or as far as a short source goes):")
    print(f"    {'states':>7} {'G (m)':>6} {'identify':>9} {'complement':>11} {'total':>7}")
    by_states = {}
    for states in args.source_states:
        longer = tiled(source, states)
        ahead = min(float(inputs["goal_offset"][1]), _reach(standard, longer, inputs["start"]))
        goal = goal_from_offset(standard, inputs["start"], (0.0, ahead, 0.0))
        repeats = args.stage_repeats if states <= 1000 else max(1, args.repeats_long)
        rows = []
        for _ in range(repeats):
            seconds = generate(standard, longer, inputs["contact"], inputs["start"], goal,
                               {"standard": standard}).report.seconds
            rows.append((seconds.identify, seconds.complement + seconds.compose))
        identify_s, rest_s = np.median(rows, axis=0)
        total = float(np.median([a + b for a, b in rows]))
        by_states[str(states)] = round(total, 4)
        print(f"    {states:>7} {ahead:>6.2f} {identify_s:>9.3f} {rest_s:>11.3f} {total:>7.3f}")
    return {"stages_s": round(stages_s, 4), "adapt_s_per_character": round(adapt_s, 4),
            "stages_s_by_source_states": by_states}


def section_library(body, args) -> dict:
    """Motion library and batch (tools/bench_library.py, run with a blender env's Python: it needs bpy)."""
    print("\nmotion library (100 clips, ~50k states, ranked after caching) and batch throughput:")
    found = subprocess.run([sys.executable, os.path.join(REPO, "tools", "testenv.py"), "python", "blender-5.2",
                            "blender-5.0", "blender-4.2"], capture_output=True, text=True)
    if found.returncode != 0 or not found.stdout.strip():
        print("  skipped: no blender-* test env (python3 tools/testenv.py ensure)")
        return {}
    done = subprocess.run([found.stdout.strip().splitlines()[-1], os.path.join(REPO, "tools", "bench_library.py")],
                          capture_output=True, text=True)
    lines = done.stdout.strip().splitlines()
    for line in lines[:-1]:
        print(line)
    if done.returncode != 0 or not lines:
        print(f"  failed: {(done.stderr.strip().splitlines() or ['?'])[-1]}")
        return {}
    return json.loads(lines[-1])


SECTIONS = (section_environment, section_inverse_dynamics, section_transitions, section_peak_memory, section_stages, section_library)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, frames up to 10k, no peak memory")
    parser.add_argument("--repeats", type=int, default=7, help="timed runs at <= 10k frames (after one warm-up)")
    parser.add_argument("--repeats-long", type=int, default=3, help="timed runs at 100k frames")
    parser.add_argument("--batch", type=int, default=4096, help="candidate motions per batch")
    parser.add_argument("--batch-states", type=int, default=4, help="states per candidate motion")
    parser.add_argument("--stage-repeats", type=int, default=5, help="timed runs of the paper's experiment")
    parser.add_argument("--only", action="append", default=[], metavar="SECTION",
                        help="run only this section (repeatable): " + ", ".join(
                            f.__name__[len("section_"):] for f in SECTIONS))
    parser.add_argument("--child-frames", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--no-run", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_frames:
        child(args.child_frames, not args.no_run)
        return
    args.frames = FRAME_COUNTS
    sections = SECTIONS
    args.source_states = SOURCE_STATES
    if args.quick:
        args.repeats, args.frames, args.stage_repeats, args.repeats_long = 3, FRAME_COUNTS[:-1], 2, 1
        sections = tuple(s for s in SECTIONS if s not in (section_peak_memory, section_library))
    if args.only:
        sections = tuple(s for s in sections if s.__name__[len("section_"):] in args.only)
    body = standard_body(standard_preset())
    figures = {}
    for section in sections:
        figures.update(section(body, args))
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
