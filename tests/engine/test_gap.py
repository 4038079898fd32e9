"""The rules a changed chain is held to in its gap, and which candidate of a repair is kept."""
import numpy as np

from assimilate.engine.contact import ContactModel
from assimilate.engine.kinematics import forward_kinematics
from assimilate.engine.motion import Motion
from assimilate.engine.stages import gap as G
from assimilate.engine.stages.legs import legs_of
from assimilate.engine.stages.states import batch
from assimilate.engine.stages.transitions import Evaluator

from synthetic import body, still, with_rotation

TAU, LIMIT = 100.0, 2.0


def _gap(**context) -> G.Gap:
    b = body()
    s = still(b, 1)
    return G.Gap(Evaluator(b, ContactModel()), s, s, s, s, TAU, LIMIT, **context)


def _chain(states: int = 2, **figures) -> G.Chain:
    b = body()
    s = still(b, states)
    return G.Chain(s, G.Figures(**figures))


def test_the_junction_rules_hold_a_chain_to_the_limit_or_to_the_base_whichever_is_looser():
    rules = G.Admissibility(_gap(), _chain(jumps=np.array([1.0, 3.0, 0.5, 1.5])))  # leaves at 3, arrives at 1.5
    jumps = np.array([[3.0, 0.0, 0.0, 2.0],    # as abruptly as the base leaves; arrives at the limit
                      [0.0, 3.5, 0.0, 2.5],    # more abruptly on both sides
                      [2.9, 0.0, 2.1, 0.0]])   # smoother leaving; its last inserted state past the limit
    assert rules.leaves(jumps).tolist() == [True, False, True]
    assert rules.leaves_smoother(jumps).tolist() == [False, False, True]  # strictly smoother than 3
    assert rules.arrives(jumps).tolist() == [True, False, True]           # s1 alone
    assert rules.arrives(jumps, states=2).tolist() == [True, False, False]  # s1 and the state before it


def test_the_cost_rules_allow_one_natural_transition_more_or_a_share_more_whichever_is_looser():
    cheap = G.Admissibility(_gap(), _chain(jumps=np.zeros(3), g=np.array([50.0, 50.0])))  # 100 in all: tau more
    g = np.array([[100.0, 100.0],   # 200: one threshold more; its last transition at the threshold
                  [100.0, 100.1],   # its last transition costlier than the threshold
                  [120.0, 81.0],    # 201 in all
                  [50.0, 49.0]])    # 99: cheaper than the base
    assert cheap.costs_within(g).tolist() == [True, False, False, True]
    assert cheap.costs_no_more(g).tolist() == [False, False, False, True]
    dear = G.Admissibility(_gap(), _chain(jumps=np.zeros(3), g=np.array([500.0, 1500.0])))  # 2000: a tenth more
    g = np.array([[600.0, 1500.0],   # 2100: one threshold more
                  [550.0, 1550.0],   # its last transition costlier than the base's
                  [750.0, 1450.0],   # 2200: a tenth more
                  [700.0, 1600.0]])  # 2300
    assert dear.costs_within(g).tolist() == [True, False, False, False]
    assert dear.costs_within(g, effort=1.1).tolist() == [True, True, True, False]


def test_the_support_depth_and_crouch_rules_measure_against_the_base_and_the_gap():
    b = body()
    stand = still(b, 1)
    for leg in ("calf_l", "calf_r"):  # knees a little bent, so that the legs know which way they bend
        stand = with_rotation(stand, b.segment_class.index(leg), [0.2, 0.0, 0.0])
    _, frames, position = forward_kinematics(b, stand)
    gap = _gap(footing=G.Footing(tuple(legs_of(b, frames, position)), root_jump=0.0, lowest_root=0.5))
    base = _chain(jumps=np.zeros(4), residual=np.float64(400.0), lowest_root=np.float64(0.8),
                  depth=np.array([[0.0, -0.01], [0.004, -0.02], [0.0, 0.01], [0.0, 0.0]]))
    rules = G.Admissibility(gap, base)
    assert rules.supported(np.array([200.0, 200.1])).tolist() == [True, False]
    depth = np.zeros((3, 4, 2))
    depth[1, 2, 0] = 0.0091  # the left foot: the base goes 4 mm down, plus 5 mm scatter
    depth[2, 1, 1] = 0.015   # the right foot: the base goes 1 cm down, plus 5 mm
    assert rules.no_deeper(depth).tolist() == [True, False, True]
    leg = float(gap.ends.length.mean())
    assert leg > 0.5  # a leg's length, measured at the gap's ends
    lowest = min(0.5, gap.s0.root_position[0, 2]) - G.STEP_CROUCH * leg  # the source's lowest, less a share of a leg
    assert rules.no_lower(np.array([lowest, lowest - 1e-6])).tolist() == [True, False]


def _candidates(keys, states: int = 2) -> G.Chain:
    b = body()
    s = still(b, states)
    batch = Motion(s.dt, np.repeat(s.root_position[None], len(keys), axis=0),
                   np.repeat(s.rotation[None], len(keys), axis=0))
    batch.root_position[:, :, 0] = np.arange(len(keys))[:, None]  # which candidate, by its root's x
    return G.Chain(batch, G.Figures(jumps=np.zeros((len(keys), states + 2)), path_cost=np.array(keys, float)))


def test_the_first_admissible_candidate_is_kept_where_no_rank_orders_them():
    made = []

    def tier(keys):
        made.append(keys)
        yield _candidates(keys)

    def admits(figures):
        return figures.path_cost > 1.0

    best = G.best_admissible((tier(keys) for keys in ([0.0, 1.0], [0.5, 3.0, 2.0], [9.0])), admits)
    assert best.figures.path_cost == 3.0 and best.states.root_position[0, 0] == 1.0
    assert made == [[0.0, 1.0], [0.5, 3.0, 2.0]]  # the tiers after the one that has it are never made
    assert G.best_admissible([tier([0.0])], admits) is None


def test_a_ranked_choice_keeps_the_lowest_of_the_first_tier_that_beats_the_chain_as_it_is():
    def rank(figures, n):
        return (figures.path_cost[n],)

    def admits(figures):
        return figures.path_cost != 4.0

    tiers = [[_candidates([7.0, 6.0]), _candidates([4.0, 5.0, 5.0])], [_candidates([1.0])]]
    best = G.best_admissible(tiers, admits, rank, (8.0,))
    assert best.figures.path_cost == 5.0 and best.states.root_position[0, 0] == 1.0  # the earlier of equals
    assert G.best_admissible(tiers, admits, rank, (5.0,)).figures.path_cost == 1.0  # none in the first beats 5
    assert G.best_admissible(tiers, admits, rank, (1.0,)) is None


def test_a_chain_that_inserts_no_state_is_measured_and_crouches_no_lower_than_anything():
    b = body()
    empty = still(b, 0)  # a repair may propose going straight from s0 to s1
    figures = _gap().support(batch([empty, empty]))
    assert figures.lowest_root.tolist() == [np.inf, np.inf]
    assert figures.jumps.shape == (2, 2)  # the junctions at s0 and s1
