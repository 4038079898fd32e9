#!/usr/bin/env python3
"""Write tools/bench_data/experiment_131_01.npz: the inputs of the paper's experiment, for tools/bench.py.

    "$(python3 tools/testenv.py python blender-5.2)" tools/make_bench_data.py

Needs Blender's Python (bpy imports the bundled clip exactly as ``python -m assimilate run`` does);
the bench itself then runs without bpy. Saved: the standard body's rest geometry (rebuilt with
``assimilate.engine.body.assemble_body``), the source motion at the working rate with its source
frames, the clip's fitted contact model, and the goal offset of the experiment (I = the first state,
G = I moved 3 m forward). The script checks that the rebuilt body and the rebuilt inputs give the
same transition costs as the originals (to 1e-5) before writing.
"""
from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

CLIP = os.path.join(REPO, "data", "mocap", "cmu", "131_01_start_walk_stop_metres.bvh")
OUT = os.path.join(REPO, "tools", "bench_data", "experiment_131_01.npz")
GOAL_OFFSET = (0.0, 3.0, 0.0)  # the paper's experiment: standing 3 m ahead


def main() -> None:
    from assimilate.blender.clips import analyse_bvh
    from assimilate.engine.body import assemble_body
    from assimilate.engine.parts import load_preset
    from assimilate.engine.stages.transitions import Evaluator

    preset = load_preset("standard")
    _, analysis = analyse_bvh(CLIP, preset)
    body, motion, contact = analysis.body, analysis.motion, analysis.dynamics.contact_model
    geometry = dict(names=np.array(body.segment_names), classes=np.array(body.segment_class),
                    parents=np.asarray(body.parents), heads=body.rest_heads(), distals=body.rest_distals(),
                    rest_world=body.rest_world_rotations(), soles=body.rest_sole_points())
    rebuilt = assemble_body(geometry["names"].tolist(), geometry["classes"].tolist(), geometry["parents"],
                            geometry["heads"], geometry["distals"], geometry["rest_world"], body.preset,
                            geometry["soles"])
    g = Evaluator(body, contact).costs(motion).g
    g_rebuilt = Evaluator(rebuilt, contact).costs(motion).g
    np.testing.assert_allclose(g_rebuilt, g, rtol=1e-5)  # the rest geometry round-trips to ~1e-6
    fields = {f"contact_{f.name}": np.asarray(getattr(contact, f.name)) for f in dataclasses.fields(contact)}
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    np.savez_compressed(OUT, **geometry, preset=np.array(body.preset.name), dt=np.array(motion.dt),
                        root_position=motion.root_position, rotation=motion.rotation,
                        source_frames=np.asarray(analysis.info.source_frames, float),
                        goal_offset=np.array(GOAL_OFFSET), **fields)
    print(f"wrote {OUT}: {motion.state_count} states, {body.segment_count} segments, "
          f"{os.path.getsize(OUT) / 1024:.0f} KB")


if __name__ == "__main__":
    main()
