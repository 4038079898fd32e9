"""Stage 1, identify: the reusable part M_R = (S*, ..., S**) of a source motion.

S* minimises h(I, S_i) and S** minimises h(S_j, G) over 1 < i < j < f (the paper's indices;
0-based here: 0 < i < j < f-1). Every candidate transition is evaluated at once, each in its
window: (I, I, S_i, S_i+1) for the start, I being at rest, and (S_j-1, S_j, G, G) for the goal,
G at rest. h needs no inverse dynamics (:mod:`estimate`): the source's per-state world quantities
once, then a few products per candidate; the motion library ranks clips by the same code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import StageError
from ..estimate import identify_estimates, sequence_planes, window_end, world_states
from ..motion import Motion
from .transitions import Evaluator


@dataclass(frozen=True)
class Identification:
    """Where the reusable part is, and the estimated costs that chose it.

    Attributes:
        s_star, s_star_star: indices of S* and S** in the source's states.
        h_start: ``(f,)`` h(I, S_i) for every candidate i (NaN elsewhere).
        h_goal: ``(f,)`` h(S_j, G) for every candidate j (NaN elsewhere).
    """

    s_star: int
    s_star_star: int
    h_start: np.ndarray
    h_goal: np.ndarray


def identify(evaluator: Evaluator, source: Motion, start: Motion, goal: Motion) -> Identification:
    """Find S* and S** in ``source`` (placed in the world already) for start ``start`` and goal ``goal``."""
    f = source.state_count
    if f < 4:
        raise StageError(f"the source has {f} states; at least 4 are needed (1 < i < j < f)")
    body = evaluator.body
    planes = sequence_planes(body, world_states(body, source))
    ends = (window_end(body, world_states(body, state)) for state in (start, goal))
    h_start_inner, h_goal_inner = identify_estimates(planes, body, source.dt, *ends)  # states 1..f-2
    h_start = np.full(f, np.nan)
    h_goal = np.full(f, np.nan)
    h_start[1:f - 1], h_goal[1:f - 1] = h_start_inner, h_goal_inner
    s_star = int(np.nanargmin(h_start[:-2]))  # leave room for a later S**
    later = np.where(np.arange(f) > s_star, h_goal, np.nan)
    s_star_star = int(np.nanargmin(later))
    return Identification(s_star, s_star_star, h_start, h_goal)
