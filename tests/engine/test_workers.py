"""A long clip's chunks shared with a second process give the same numbers as one process."""
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from assimilate.engine import workers
from assimilate.engine.costs import transition_costs
from assimilate.engine.dynamics import PARALLEL_STATES, inverse_dynamics

from synthetic import body, smooth_random

REPO = Path(__file__).resolve().parents[2]


def test_two_processes_give_the_numbers_of_one_to_the_bit():
    b = body()
    motion = smooth_random(b, states=PARALLEL_STATES + 900, seed=4, amplitude=0.3)
    results = {}
    try:
        for n in (1, 2):
            workers.set_count(n)
            dyn = inverse_dynamics(b, motion)
            results[n] = dyn, transition_costs(dyn)
    finally:
        workers.set_count(None)
    assert workers._pool is not None  # the second process did run
    (one, costs_one), (two, costs_two) = results[1], results[2]
    for name in ("joint_force", "joint_torque", "segment_force", "segment_torque", "contact_force", "contact_point",
                 "soles", "planted"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
    for name in ("position", "joint_step", "position_step", "angular_velocity"):
        np.testing.assert_array_equal(getattr(two.kinematics, name), getattr(one.kinematics, name), err_msg=name)
    np.testing.assert_array_equal(costs_two.g, costs_one.g)


def test_a_script_without_a_main_guard_runs_with_two_processes(tmp_path):
    script = tmp_path / "no_guard.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(REPO)!r}, {str(REPO / 'tests' / 'engine')!r}]
        from assimilate.engine import workers
        from assimilate.engine.dynamics import PARALLEL_STATES, inverse_dynamics
        from synthetic import body, smooth_random
        b = body()
        dyn = inverse_dynamics(b, smooth_random(b, states=PARALLEL_STATES + 10, seed=1))
        print("ran", workers._pool is not None, dyn.joint_force.shape)
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                          env={"ASSIMILATE_WORKERS": "2", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[:2] == ["ran", "True"]
