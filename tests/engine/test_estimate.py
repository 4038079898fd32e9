"""The estimate h of identify's windows from world quantities equals the engine's h of the same windows."""
import numpy as np

from assimilate.engine.contact import ContactModel
from assimilate.engine.estimate import identify_estimates, sequence_planes, window_end, world_states
from assimilate.engine.motion import Motion
from assimilate.engine.stages.states import join, take
from assimilate.engine.stages.transitions import Evaluator

from synthetic import body, smooth_random


def test_identify_estimates_equal_the_engines_h_of_every_window():
    b = body()
    source = smooth_random(b, states=30, seed=3, amplitude=0.6)
    start, goal = take(smooth_random(b, states=3, seed=4), 1), take(smooth_random(b, states=3, seed=5), 2)
    candidates = np.arange(1, source.state_count - 1)
    windows = [join(start, start, take(source, [k, k + 1])) for k in candidates] \
        + [join(take(source, [k - 1, k]), goal, goal) for k in candidates]
    batch = Motion(source.dt, np.stack([w.root_position for w in windows]), np.stack([w.rotation for w in windows]))
    expected = Evaluator(b, ContactModel()).costs(batch).h[:, 1]  # full inverse dynamics, contacts and all
    planes = sequence_planes(b, world_states(b, source))
    ends = window_end(b, world_states(b, start)), window_end(b, world_states(b, goal))
    h_start, h_goal = identify_estimates(planes, b, source.dt, *ends)
    got = np.concatenate((h_start, h_goal))
    assert expected.min() > 0.0
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * expected.max())
    # The force part alone is a lower bound (h = h_N + h_F, both >= 0), as ranking's pruning needs.
    bound_start, bound_goal = identify_estimates(planes, b, source.dt, *ends, forces_only=True)
    assert np.all(bound_start <= h_start) and np.all(bound_goal <= h_goal)
    assert np.any(bound_start < 0.99 * h_start)  # the torque part is not nothing
