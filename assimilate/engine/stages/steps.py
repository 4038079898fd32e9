"""Steps: a gap's feet set down one at a time, so that one of them always bears the body.

The search moves the root and every joint towards the gap's end at once, so feet that must go
from one foothold to another glide there together, neither of them planted, and only the
residual force holds the body up. The costs g hardly see that: the residual's power is its force
(mostly up) times the root's velocity (mostly along the floor).

:class:`GapEnds` reads the footholds at the gap's two ends (each foot's ankle, world rotation and
toes) and how the body moves into s0 and on from s1; the capture's own touchdown after s0
(:func:`touchdowns`) and take-off before s1 (:class:`Takeoff`) may move a foothold to where the
capture stands the foot. A :class:`Stepping`, built once from those (:meth:`Stepping.of`), steps
the feet: a foot whose ankle moves more than :data:`STEP_MIN` between its footholds takes a
step, or as many as keep the feet within :data:`STEP_SPREAD` of a leg of each other
(:data:`STEP_COUNTS`, through footholds on the floor between the ends: :meth:`Stepping.footholds`;
or one more each, a narrower stance, :meth:`Stepping.orders`); the others stay planted, easing
from s0's foothold to s1's. Steps take turns: both feet are down for :data:`DOUBLE_SUPPORT` of
the gap's time at its start, between two steps and at its end (less where there are more than
two steps), and a step moves its foot along a minimum-jerk profile (at rest at lift-off and
touch-down), lifting it by :data:`STEP_LIFT` of the step's length (within
:data:`STEP_LIFT_RANGE`) at mid-swing. The root goes from s0's to s1's as the feet go on
average, and no higher than every leg reaches (:data:`REACH`); the root, every joint and the feet
may go on as they came into s0, slowing down (:func:`carried`: inertialization, as a chain is
eased out of s0), a foot that lands flattening only until it is flat on the floor, a foot still
in the air at s0 with its leg's own motion until the leg IK has taken it over (:class:`Variant`);
the other joints keep the search's path, resampled to the chain's new length (:func:`stretched`:
two steps need more time than a glide). The leg IK (:func:`~.legs.solve_legs`) puts each foot
where the schedule says, from the hip where the root and pelvis put it. Which chain is kept is
the complement's choice (:func:`~.repairs.stepped`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from scipy.ndimage import minimum_filter1d, uniform_filter1d

from ..body import Body
from ..contact import ContactModel
from ..kinematics import forward_kinematics
from ..motion import Motion
from ..rotations import matrix_to_quat, quat_conjugate, quat_multiply, quat_normalize, quat_to_rotvec, rotvec_to_quat
from .legs import foot_soles, ik_flexion, solve_legs
from .states import join, slerp

STEP_MIN = 0.03              # m: a foot whose ankle moves less between the gap's ends stays planted
STEP_LIFT = 0.2              # of a step's length: how high its ankle rises at mid-swing ...
STEP_LIFT_RANGE = (0.02, 0.06)   # m: ... within these
DOUBLE_SUPPORT = 0.15        # of the gap's time: both feet down at its start, between steps and at its end
REACH = 0.995                # of a leg's length: the farthest its hip may be from its ankle
ROLL_REFINEMENTS = 2         # of how far a landing foot may roll on before a sole point goes below its lowest
STEP_SPREAD = 0.8            # of a leg's length: how far apart the feet may be when both are down (or as
                             # far as at the gap's ends) ...
STEP_COUNTS = (1, 2, 3)      # ... with each foot taking this many steps, the fewest that keep them so
STEP_STRETCHES = (3.0, 4.0, 5.0)  # chain lengths tried, in transitions, times the search's (shorter is too
                                   # quick to step)


def minimum_jerk(x: np.ndarray) -> np.ndarray:
    """``x`` in [0, 1] (clipped) to the share of the way covered: 10 x^3 - 15 x^4 + 6 x^5, at rest
    at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)


def carried(mismatch: np.ndarray, horizons: np.ndarray, share: np.ndarray) -> np.ndarray:
    """``(N, T, D)`` offsets that carry a point on as it came into s0: ``mismatch (N, 1, D)`` (m or
    rad per state: how it moved into s0, less how the chain moves it on) added at the first
    state, its pace falling linearly to nothing over ``horizons (N,)`` states (0: not at all), and
    given back as the point's ``share (N, T)`` of its way from s0 to s1 goes to 1: so it slows
    down, never goes back while the chain goes on, and arrives where the chain does."""
    count = share.shape[-1]
    i = np.arange(count)
    pace = np.clip(1.0 - i[None, :] / np.maximum(horizons, 1)[:, None], 0.0, 1.0) * (horizons > 0)[:, None]
    return np.cumsum(pace, axis=-1)[..., None] * (1.0 - share)[..., None] * mismatch


def carried_into(mismatch: np.ndarray, horizons: np.ndarray, share: np.ndarray) -> np.ndarray:
    """``(N, T, D)`` offsets that bring a point into s1 as it goes on from there: :func:`carried`
    backwards in time, ``mismatch (N, 1, D)`` how the chain moves it into s1 less how it goes on
    from s1, given back as its ``share (N, T)`` of the way from s0 to s1 goes to 0."""
    return carried(mismatch, horizons, 1.0 - share[:, ::-1])[:, ::-1]


def lowest_nearby(values: np.ndarray, window: int, mode: str) -> np.ndarray:
    """``values (..., T)`` smoothed as the steps go: the lowest within ``window`` states either
    side, averaged over as long (so never above what each state needs); beyond the ends as
    ``mode`` says (scipy.ndimage's: ``"constant"`` for 0, ``"nearest"``)."""
    size = 2 * window + 1
    return uniform_filter1d(minimum_filter1d(values, size, axis=-1, mode=mode), size, axis=-1, mode=mode)


def stretched(s0: Motion, inserted: Motion, s1: Motion, count: int) -> Motion:
    """The chain s0, ``inserted (k)``, s1 resampled to ``count`` inserted states along its own
    states (evenly in time: root linear, rotations slerped between neighbours)."""
    chain = join(s0, inserted, s1)
    k = inserted.state_count
    at = np.arange(1, count + 1) * (k + 1) / (count + 1)  # in the chain's own state index
    i = np.minimum(np.floor(at).astype(int), k)
    frac = at - i
    root = chain.root_position[i] + frac[:, None] * (chain.root_position[i + 1] - chain.root_position[i])
    rotation = slerp(chain.rotation[i], chain.rotation[i + 1],
                     np.broadcast_to(frac[:, None], (count, chain.rotation.shape[1])))
    return Motion(s0.dt, root, rotation)


def widest(ankle: np.ndarray, order) -> float:
    """m: how far apart (along the floor) two feet going from ``ankle[0]`` to ``ankle[1]`` (``(2,
    2, 3)``: s0 and s1, per leg) are when both are down between the turns of ``order``."""
    start, change = ankle[0, :, :2], ankle[1, :, :2] - ankle[0, :, :2]
    share, spreads = np.zeros(2), []
    for leg in order:
        share[leg] += 1.0 / order.count(leg)
        where = start + share[:, None] * change
        spreads.append(np.linalg.norm(where[0] - where[1]))
    return max(spreads)


def _turns(ankle: np.ndarray, moves: np.ndarray, length: np.ndarray) -> tuple:
    """:attr:`Stepping.turns`, from the footholds ``ankle (2, L, 3)``, the legs that move ``(L,)``
    and their lengths ``(L,)``: per leg that may step first, its orders, the fewest steps that
    fit first, then one more step each (:meth:`Stepping.orders`)."""
    stepping = [int(leg) for leg in np.flatnonzero(moves)]
    if len(stepping) < 2:
        return ((tuple(stepping),),)
    ends = np.linalg.norm(ankle[:, 0, :2] - ankle[:, 1, :2], axis=-1)  # (2,) at s0 and s1
    allowed = max(STEP_SPREAD * float(length.mean()), *ends) + 1e-9
    turns = []
    for pair in (stepping, stepping[::-1]):
        fitting = [tuple(pair * steps) for steps in STEP_COUNTS if widest(ankle, pair * steps) <= allowed]
        turns.append(tuple(fitting[:2]) if fitting else (tuple(pair * STEP_COUNTS[-1]),))
    return tuple(turns)


class Variant(NamedTuple):
    """How a :class:`Stepping` steps a chain: the legs take turns in ``order`` (indices into its
    legs, a leg as often as it steps); the root, every joint and the feet go on as they came into
    s0, slowing down over ``horizon`` states (0: not at all); the leg IK takes a foot in the air
    at s0 over from its leg's own motion over ``taking`` states (0: at once)."""

    order: list
    horizon: int = 0
    taking: int = 0


class Carry(NamedTuple):
    """How the body moves over one state at a gap's end: into s0 (from the state before it) or on
    from s1 (to the state after it; all 0 where s1 is held still, as G is).

    Attributes:
        root: ``(3,)`` m, the root's step. ankle: ``(L, 3)`` m, each leg's ankle's. foot: ``(L, 3)`` rad,
            how each foot turns (about its own axes). turn: ``(B, 3)`` rad, how each segment's rotation
            turns (about its own axes).
    """

    root: np.ndarray
    ankle: np.ndarray
    foot: np.ndarray
    turn: np.ndarray


class FootPath(NamedTuple):
    """A foot's way over some states as the capture has it: ``ankle (k, 3)`` m (world), ``foot (k, 4)``
    its world rotation, ``toes (k, n, 4)`` its toes' rotations (relative)."""

    ankle: np.ndarray
    foot: np.ndarray
    toes: np.ndarray


@dataclass(frozen=True)
class GapEnds:
    """What the feet and the body do at a gap's two ends, read once from the states there.

    Attributes:
        body: the character. legs: its legs (:func:`~.legs.legs_of`). floor: the floor the feet stand
            on (a rolling foot stops where it is flat on it). s0, s1: the gap's ends (single states).
        ankle: ``(2, L, 3)`` m, each leg's ankle at s0 and s1 (world). foot: ``(2, L, 4)`` its foot's
            world rotation. toes: per leg ``(2, n, 4)``, its toes' rotations (relative).
        length: ``(L,)`` m, each leg's thigh and shank. reach: ``(2, L)`` how far each leg's hip is from
            its ankle at s0 and s1, over its length.
        overextension: ``(L,)`` rad, how far past straight each knee is at s0 or s1, whichever is
            further (0 where neither is): a stepping chain's knees stay past straight no further.
        came: how the body moved into s0 (:class:`Carry`). onward: how it goes on from s1.
        rising: ``(L,)`` bool, the legs whose foot is in the air at s1 (none of its sole points planted
            in the capture): it reaches s1 as it goes on from there.
    """

    body: Body
    legs: tuple
    floor: ContactModel
    s0: Motion
    s1: Motion
    ankle: np.ndarray
    foot: np.ndarray
    toes: tuple
    length: np.ndarray
    reach: np.ndarray
    overextension: np.ndarray
    came: Carry
    onward: Carry
    rising: np.ndarray

    @classmethod
    def of(cls, body: Body, legs, before: Motion, s0: Motion, s1: Motion, floor: ContactModel = ContactModel(),
           after: Motion | None = None, rising=None) -> "GapEnds":
        """From the gap's ends s0 and s1, the state ``before`` s0 (single states), the ``floor``, the
        state ``after`` s1 (default: s1 held still) and the legs whose foot is in the air at s1
        (``rising``, ``(L,)`` bool; default none)."""
        states = join(before, s0, s1, s1 if after is None else after)
        quat, _, position = forward_kinematics(body, states)
        feet = [leg.foot for leg in legs]
        came_ankle, came_foot = position[0, feet], quat[0, feet]
        onward_root, onward_ankle = states.root_position[3] - states.root_position[2], position[3, feet]
        onward_foot, onward_rotation = quat[3, feet], states.rotation[3]
        quat, position, rotation = quat[1:3], position[1:3], states.rotation[1:3]  # s0 and s1
        ankle, foot = position[:, feet], quat[:, feet]
        hip, knee = position[:, [leg.thigh for leg in legs]], position[:, [leg.calf for leg in legs]]
        length = (np.linalg.norm(knee - hip, axis=-1) + np.linalg.norm(ankle - knee, axis=-1))[0]
        flexion = ik_flexion(body, legs, quat, position)  # (2,) per leg: at s0 and s1
        came = Carry(s0.root_position[0] - before.root_position[0], ankle[0] - came_ankle,
                     quat_to_rotvec(quat_multiply(quat_conjugate(came_foot), foot[0])),
                     quat_to_rotvec(quat_multiply(quat_conjugate(before.rotation[0]), s0.rotation[0])))
        onward = Carry(onward_root, onward_ankle - ankle[1], quat_to_rotvec(quat_multiply(quat_conjugate(foot[1]),
                                                                                         onward_foot)),
                       quat_to_rotvec(quat_multiply(quat_conjugate(rotation[1]), onward_rotation)))
        return cls(body, tuple(legs), floor, s0, s1, ankle, foot, tuple(rotation[:, leg.toes] for leg in legs), length,
                   np.linalg.norm(ankle - hip, axis=-1) / length,
                   np.array([max(-float(flexion[leg.side].min()), 0.0) for leg in legs]), came, onward,
                   np.zeros(len(legs), bool) if rising is None else np.asarray(rising, bool))


def touchdowns(body: Body, legs, follow_on: Motion, flat: np.ndarray) -> tuple:
    """Per leg, the capture's own landing after s0, or None where its foot never comes down flat:
    its :class:`FootPath` over ``follow_on (k)`` (the source's states after s0) up to the first
    state where ``flat (k, L)`` says it is (heel and ball planted), the foothold it stands on
    before it steps."""
    quat, _, position = forward_kinematics(body, follow_on)
    paths = []
    for index, leg in enumerate(legs):
        down = np.flatnonzero(flat[:, index])
        k = int(down[0]) + 1 if down.size else 0
        paths.append(FootPath(position[:k, leg.foot], quat[:k, leg.foot], follow_on.rotation[:k, leg.toes])
                     if down.size else None)
    return tuple(paths)


class Takeoff(NamedTuple):
    """The capture's own take-off before s1 of each foot in the air at s1 (:meth:`of`).

    Attributes:
        lifts: ``(L,)`` bool, the legs it lifts. foothold: per leg, None or where the foot last stood
            (a :class:`FootPath` of one state). path: per leg, None or its way up from there to s1.
    """

    lifts: np.ndarray
    foothold: tuple
    path: tuple

    @classmethod
    def of(cls, body: Body, legs, lead_up: Motion, planted: np.ndarray) -> "Takeoff | None":
        """From ``lead_up (k)``, the source's states before s1, and ``planted (k + 1, L, 3)``, which sole
        points are on the floor there and at s1: each foot in the air at s1 leaves from where it
        last stood (the last state with a sole point planted); None where no foot is in the air at
        s1, or one never stands in ``lead_up``."""
        lifts = ~planted[-1].any(axis=-1)  # (L,)
        if not lifts.any():
            return None
        quat, _, position = forward_kinematics(body, lead_up)
        footholds, paths = [None] * len(legs), [None] * len(legs)
        for index, leg in enumerate(legs):
            if not lifts[index]:
                continue
            down = np.flatnonzero(planted[:-1, index].any(axis=-1))
            if not down.size:
                return None
            last = int(down[-1])
            footholds[index] = FootPath(position[last, leg.foot], quat[last, leg.foot],
                                        lead_up.rotation[last:last + 1, leg.toes])
            after = slice(last + 1, None)
            paths[index] = FootPath(position[after, leg.foot], quat[after, leg.foot], lead_up.rotation[after, leg.toes])
        return cls(lifts, tuple(footholds), tuple(paths))


@dataclass(frozen=True)
class Stepping:
    """How a gap's feet step between their footholds: built once (:meth:`of`) from the gap's ends,
    the feet in the air at s0, and the capture's touchdown and take-off where they are used.

    Attributes:
        ends: the gap's ends (:class:`GapEnds`).
        ankle, foot, toes: the footholds at s0 and s1, as :class:`GapEnds` has them: the ends', or
            where the capture's touchdown stands a foot after s0, or where its take-off leaves from
            before s1.
        came: how the body moved into s0 (:class:`Carry`): the ends', but for a foot that comes down
            as the capture does, which stands (neither it nor its leg's joints carried on).
        landing: ``(L,)`` bool, the legs whose foot is in the air at s0 (none of its sole points
            planted): the leg IK takes it over from its own motion gradually.
        rising: ``(L,)`` bool, the legs whose foot is in the air at s1 and reaches it as it goes on
            from there (those the capture's take-off does not lift).
        touchdown: per leg, None or the capture's landing after s0 (:class:`FootPath`), its last
            state the foothold the foot stands on before it steps.
        takeoff: per leg, None or the capture's take-off before s1 (:class:`FootPath`), from the
            foothold the foot stood on last.
    """

    ends: GapEnds
    ankle: np.ndarray
    foot: np.ndarray
    toes: tuple
    came: Carry
    landing: np.ndarray
    rising: np.ndarray
    touchdown: tuple
    takeoff: tuple

    @classmethod
    def of(cls, ends: GapEnds, landing=None, touchdown: tuple | None = None,
           takeoff: Takeoff | None = None) -> "Stepping | None":
        """The stepping of a gap with ``ends``, the legs whose foot is in the air at s0 ``landing``
        (``(L,)`` bool; default none); with ``touchdown`` (:func:`touchdowns`), each of those feet
        comes down as the capture brings it down, the leg IK putting it there at once; with
        ``takeoff``, each foot in the air at s1 leaves the floor as the capture lifts it, reaching s1
        moving. None where the touchdown cannot be used: no foot is in the air at s0, or one of them
        never comes down flat."""
        legs = ends.legs
        landing = np.zeros(len(legs), bool) if landing is None else np.asarray(landing, bool)
        ankle, foot, toes = ends.ankle.copy(), ends.foot.copy(), list(ends.toes)
        came, rising = ends.came, ends.rising
        down, up = [None] * len(legs), [None] * len(legs)
        if touchdown is not None:
            if not landing.any():
                return None
            came = Carry(came.root, came.ankle.copy(), came.foot.copy(), came.turn.copy())
            for index, leg in enumerate(legs):
                if not landing[index]:
                    continue
                path = touchdown[index]
                if path is None:
                    return None
                down[index] = path
                ankle[0, index], foot[0, index] = path.ankle[-1], path.foot[-1]
                toes[index] = np.concatenate((path.toes[-1:], toes[index][1:]))
                # it comes down and stands: neither the foot nor its leg's joints carried on (their
                # pace at s0 is the capture's landing's, which the path already has)
                came.ankle[index], came.foot[index] = 0.0, 0.0
                came.turn[[leg.thigh, leg.calf, leg.foot, *leg.toes]] = 0.0
            landing = np.zeros(len(legs), bool)
        if takeoff is not None:
            for index in np.flatnonzero(takeoff.lifts):
                hold = takeoff.foothold[index]
                ankle[1, index], foot[1, index] = hold.ankle, hold.foot
                toes[index] = np.concatenate((toes[index][:1], hold.toes))
                up[index] = takeoff.path[index]
            rising = rising & ~takeoff.lifts
        return cls(ends, ankle, foot, tuple(toes), came, landing, rising, tuple(down), tuple(up))

    @cached_property
    def moves(self) -> np.ndarray:
        """``(L,)`` bool, the legs whose ankle moves more than :data:`STEP_MIN` along the floor
        between the footholds."""
        return np.linalg.norm(self.ankle[1, :, :2] - self.ankle[0, :, :2], axis=-1) > STEP_MIN

    @cached_property
    def turns(self) -> tuple:
        """Per leg that may step first, the orders it may take turns in (:meth:`orders`)."""
        return _turns(self.ankle, self.moves, self.ends.length)

    def captured_states(self) -> int:
        """States the feet of :attr:`touchdown` take to come down, or those of :attr:`takeoff`
        to go up, whichever is more (0: none do): the double supports at the chain's ends must
        last as long."""
        paths = [path for path in self.touchdown + self.takeoff if path is not None]
        return max((len(path.ankle) for path in paths), default=0)

    def orders(self, more: int = 0) -> list:
        """The orders the stepping legs may take turns in (indices into :attr:`GapEnds.legs`, a leg as
        often as it steps): each one first, its feet taking the fewest steps of
        :data:`STEP_COUNTS` that keep them within :data:`STEP_SPREAD` of a leg's length of each
        other whenever both are down (or as far apart as at the gap's ends), so that no wide
        stance makes the body lunge; with ``more`` = 1, one more step each where that still
        fits in :data:`STEP_COUNTS` (none where it does not): a narrower stance, where the fewest
        steps make the root come down further than the complement lets it."""
        return [list(levels[more]) for levels in self.turns if len(levels) > more]

    def steps_of(self, order) -> int:
        """How many steps each stepping foot takes in ``order``."""
        return max(1, len(order) // max(int(self.moves.sum()), 1))

    def most_steps(self, more: int = 0) -> int:
        """The most steps a stepping foot takes in any of the :meth:`orders` (``more``)."""
        return max((self.steps_of(order) for order in self.orders(more)), default=0)

    @staticmethod
    def _double_share(order) -> float:
        """Of the gap's time, each double support's when the legs step in ``order``:
        :data:`DOUBLE_SUPPORT` for up to two steps, shorter where there are more (as many as the
        steps, plus one)."""
        return DOUBLE_SUPPORT * min(1.0, 2.0 / max(len(order), 1))

    def schedule(self, count: int, order) -> tuple:
        """``(share (L, T), lift (L, T) m)`` at ``count`` inserted states when the legs of
        ``order`` step in turn: how far each leg's foot has gone from s0's foothold to s1's (an
        even part of the way at each of its steps), and how high it is lifted."""
        time = np.arange(1, count + 1) / (count + 1)
        d = self._double_share(order)
        swing = (1.0 - (len(order) + 1) * d) / max(len(order), 1)
        share = np.broadcast_to(minimum_jerk(time), (len(self.ends.legs), count)).copy()
        share[sorted(set(order))] = 0.0
        lift = np.zeros((len(self.ends.legs), count))
        for turn, index in enumerate(order):
            steps = order.count(index)
            phase = np.clip((time - d - turn * (swing + d)) / swing, 0.0, 1.0)
            share[index] += minimum_jerk(phase) / steps
            length = np.linalg.norm(self.ankle[1, index, :2] - self.ankle[0, index, :2]) / steps
            lift[index] += np.clip(STEP_LIFT * length, *STEP_LIFT_RANGE) * 16.0 * (phase * (1.0 - phase)) ** 2
        return share, lift

    def double_support(self, count: int, order) -> int:
        """States of a double support in a chain of ``count`` inserted states whose legs step in
        ``order`` (at least 1)."""
        return max(1, int(round(self._double_share(order) * (count + 1))))

    def variants(self, count: int, more: int = 0) -> list:
        """The :class:`Variant` s to try on a chain of ``count`` inserted states: each order the
        stepping legs may take turns in (:meth:`orders` with ``more``), the root and feet going on as they came
        into s0 not at all, or slowing down over the first double support; where a foot is in the
        air at s0 (:attr:`landing`) and goes on, the leg IK taking it over at once or over as long."""
        variants = []
        for order in self.orders(more):
            double = self.double_support(count, order)
            variants += [Variant(order), Variant(order, double)] + ([Variant(order, double, double)]
                                                                   if self.landing.any() else [])
        return variants

    def footholds(self, index: int, steps: int) -> tuple:
        """``(ankle (n + 1, 3) m, foot (n + 1, 4))``: where leg ``index``'s foot stands from s0 to s1
        as it takes n = ``steps`` steps (1 for a leg that does not step): even parts of the way along the
        floor, each between the two ends at the lower end's height and tilt, turned an even part
        of the way about the vertical, so that a foot in the air at s0 comes down on the floor."""
        n = steps if self.moves[index] else 1
        ankle, foot = self.ankle[:, index].copy(), self.foot[:, index].copy()
        share = np.arange(n + 1) / n
        ankles = ankle[0] + share[:, None] * (ankle[1] - ankle[0])
        low = int(np.argmin(ankle[:, 2]))
        ankles[1:-1, 2] = ankle[low, 2]
        heading = quat_normalize(foot * [1.0, 0.0, 0.0, 1.0])  # (2, 4) each end's turn about the vertical
        tilt = quat_multiply(quat_conjugate(heading[low]), foot[low])  # q = heading (x) tilt
        feet = quat_multiply(slerp(np.broadcast_to(heading[0], (n + 1, 4)), np.broadcast_to(heading[1], (n + 1, 4)),
                                   share), np.broadcast_to(tilt, (n + 1, 4)))
        feet[0], feet[-1] = foot[0], foot[1]
        return ankles, feet

    def targets(self, share: np.ndarray, lift: np.ndarray, steps: np.ndarray) -> dict:
        """``{side: (ankle (N, T, 3), foot (N, T, 4), toes (N, T, n, 4))}``: each foot at
        ``share`` of the way from s0's foothold to s1's, through its :meth:`footholds` when each
        stepping foot takes ``steps (N,)`` steps, lifted by ``lift`` (both ``(N, L, T)``,
        :meth:`schedule`)."""
        out = {}
        for index, leg in enumerate(self.ends.legs):
            s = share[:, index, :]
            footholds = {n: self.footholds(index, n) for n in set(steps.tolist())}
            holds = [footholds[n] for n in steps.tolist()]
            n = np.array([len(ankles) - 1 for ankles, _ in holds])[:, None]  # (N, 1)
            step = np.minimum(np.floor(s * n).astype(int), n - 1)  # (N, T): the step it is in (or has done)
            part = s * n - step  # of that step
            ends = np.stack((step, step + 1), axis=1)  # (N, 2, T): the footholds it goes between
            ankles = np.stack([ankles[k] for (ankles, _), k in zip(holds, ends)])  # (N, 2, T, 3)
            feet = np.stack([feet[k] for (_, feet), k in zip(holds, ends)])  # (N, 2, T, 4)
            ankle = ankles[:, 0] + part[..., None] * (ankles[:, 1] - ankles[:, 0])
            ankle[..., 2] += lift[:, index, :]
            foot = slerp(feet[:, 0], feet[:, 1], part)
            toes0, toes1 = self.toes[index]
            toes = slerp(np.broadcast_to(toes0, s.shape + toes0.shape), np.broadcast_to(toes1, s.shape + toes1.shape),
                         np.broadcast_to(s[..., None], s.shape + toes0.shape[:1]))
            out[leg.side] = (ankle, foot, toes)
        return out

    def _rolled(self, index: int, ankle: np.ndarray, foot: np.ndarray, toes: np.ndarray, foot_roll: np.ndarray,
                toes_roll: np.ndarray, window: int) -> np.ndarray:
        """``(N, T)`` in [0, 1]: how much of its roll (``foot_roll (N, T, 3)``, ``toes_roll (N, T,
        n, 3)`` rad, :func:`carried`) the foot of leg ``index`` may go on with where :meth:`targets`
        put it (``ankle``, ``foot``, ``toes``): none of its sole points lower than its planted
        height on the floor, or than at both s0 and s1 where it is lower there (a foot landing
        flattens until it is flat, and stops there), smoothed over ``window`` states either side
        as the root's drop is."""
        body, floor, leg = self.ends.body, self.ends.floor, self.ends.legs[index]
        ends = foot_soles(body, leg, self.ankle[:, index], self.foot[:, index], self.toes[index])[..., 2].min(0)
        placed = foot_soles(body, leg, ankle, foot, toes)  # (N, T, 3, 3)
        still = placed[..., 2]
        planted = floor.floor_height(placed[..., :2]) + floor.clearance[leg.side]
        lowest = np.minimum(ends, planted)

        def heights(share: np.ndarray) -> np.ndarray:  # (N, T, 3) m, the sole points with ``share (N, T)`` of the roll
            part = share[..., None]
            return foot_soles(body, leg, ankle, quat_multiply(foot, rotvec_to_quat(part * foot_roll)),
                              quat_multiply(toes, rotvec_to_quat(part[..., None] * toes_roll)))[..., 2]

        # the share of the roll that takes the lowest point down to its lowest: linear in the roll
        # at first, then refined where that goes deeper still (a roll turns the toes on an arc, so
        # the linear share of a large one digs them into the floor)
        room = np.ones(still.shape[:-1])
        for _ in range(ROLL_REFINEMENTS + 1):
            rolling = heights(room)
            sinks = (rolling < lowest - 1e-9) & (rolling < still)  # the roll takes the point below its lowest
            ratio = np.where(sinks, np.clip((still - lowest) / np.where(sinks, still - rolling, 1.0), 0.0, 1.0), 1.0)
            room = room * ratio.min(axis=-1)
        return lowest_nearby(room, window, "nearest")

    def __call__(self, states: Motion, variants) -> Motion:
        """A batch ``(N, T)``, one per :class:`Variant` of ``variants``: ``states (T)`` (inserted
        between the ends' s0 and s1) stepping, the legs of its ``order`` in turn, each foot where
        :meth:`targets` puts it; the root going from s0's to s1's as the feet go on average, and no
        higher than every leg reaches (:data:`REACH` of its length, or as far as it reaches at the
        gap's ends, coming down and up again smoothly); the root, every joint and the feet going on
        as they came into s0 (:attr:`came`), slowing down over its ``horizon`` (:func:`carried`),
        and the root reaching s1 as it goes on from there (:attr:`GapEnds.onward`) over as long
        (:func:`carried_into`), every joint too where s1 moves on, and a foot in the air at s1
        (:attr:`rising`); the other joints as the states have them. A foot in the air at s0 goes on
        with its leg's own motion, the IK taking it over in ``taking`` states (minimum jerk), so
        that a knee straightening for the landing does not stop dead."""
        body, legs, s0, s1 = self.ends.body, list(self.ends.legs), self.ends.s0, self.ends.s1
        count = states.state_count
        share, lift = (np.stack(x) for x in zip(*(self.schedule(count, v.order) for v in variants)))  # (N, L, T)
        targets = self.targets(share, lift, np.array([self.steps_of(v.order) for v in variants]))
        mean = share.mean(axis=1)  # (N, T): how far the feet have gone on average
        root = s0.root_position + mean[..., None] * (s1.root_position - s0.root_position)  # (N, T, 3)
        # inertialization: a chain that leaves a walk need not stop its root, its joints, or a foot
        # rolling onto its toes, dead at s0; a foot coming down stops at its foothold's height, and
        # a foot flattening where it is flat (:meth:`_rolled`)
        horizons = np.array([v.horizon for v in variants])
        root = root + carried(self.came.root - (root[:, :1] - s0.root_position), horizons, mean)
        # and reaching s1 as it goes on from there (a walk's S* is not reached at rest)
        arriving = s1.root_position - root[:, -1:]
        root = root + carried_into(arriving - self.ends.onward.root, horizons, mean)
        # every segment too (the chain is slower than the search's: without it, each joint of the
        # glide would slow down at once at s0), as far as the feet have gone on average
        turning = quat_to_rotvec(quat_multiply(quat_conjugate(s0.rotation[0]), states.rotation[0]))  # (B, 3)
        turned = carried((self.came.turn - turning).reshape(1, 1, -1), horizons, mean)
        turned = turned.reshape(mean.shape + turning.shape)  # (N, T, B, 3)
        rotation = quat_multiply(states.rotation, rotvec_to_quat(turned))  # (N, T, B, 4)
        if np.abs(self.ends.onward.turn).max() > 1e-9:  # and reaching a moving s1 as they go on from there
            arriving = quat_to_rotvec(quat_multiply(quat_conjugate(rotation[:, -1]), s1.rotation[0]))  # (N, B, 3)
            onward = carried_into((arriving - self.ends.onward.turn).reshape(len(variants), 1, -1), horizons, mean)
            rotation = quat_multiply(rotation, rotvec_to_quat(onward.reshape(turned.shape)))
        window = min(self.double_support(count, v.order) for v in variants)
        for index, leg in enumerate(legs):
            ankle, foot, toes = targets[leg.side]
            ankle = ankle + carried(self.came.ankle[index] - (ankle[:, :1] - self.ankle[0, index]), horizons,
                                    share[:, index])
            going = quat_to_rotvec(quat_multiply(quat_conjugate(self.foot[0, index]), foot[:, :1]))
            foot_roll = carried(self.came.foot[index] - going, horizons, share[:, index])  # (N, T, 3)
            if self.rising[index]:  # in the air at s1, it reaches s1 as it goes on (rolling no lower, below)
                ankle = ankle + carried_into(self.ankle[1, index] - ankle[:, -1:] - self.ends.onward.ankle[index],
                                             horizons, share[:, index])
                arriving = quat_to_rotvec(quat_multiply(quat_conjugate(foot[:, -1:]), self.foot[1, index]))
                foot_roll = foot_roll + carried_into(arriving - self.ends.onward.foot[index], horizons, share[:, index])
            ankle[..., 2] = np.maximum(ankle[..., 2], self.ankle[:, index, 2].min())
            toes_roll = np.zeros(toes.shape[:-1] + (3,))  # (N, T, n, 3)
            if leg.toes.size:
                going = quat_to_rotvec(quat_multiply(quat_conjugate(s0.rotation[0, leg.toes]), toes[:, :1]))
                toes_roll = carried((self.came.turn[leg.toes] - going).reshape(len(going), 1, -1), horizons,
                                    share[:, index]).reshape(toes_roll.shape)
            rolled = self._rolled(index, ankle, foot, toes, foot_roll, toes_roll, window)[..., None]
            foot = quat_multiply(foot, rotvec_to_quat(rolled * foot_roll))
            toes = quat_multiply(toes, rotvec_to_quat(rolled[..., None] * toes_roll))
            if self.touchdown[index] is not None:  # coming down as the capture does
                path = self.touchdown[index]
                k = len(path.ankle)
                ankle[:, :k], foot[:, :k], toes[:, :k] = path
            if self.takeoff[index] is not None:  # going up as the capture does
                path = self.takeoff[index]
                m = len(path.ankle)
                ankle[:, count - m:], foot[:, count - m:], toes[:, count - m:] = path
            targets[leg.side] = (ankle, foot, toes)
        quat, _, position = forward_kinematics(body, Motion(states.dt, root, rotation))  # (N, T, B, ...)
        lowest = np.zeros(root.shape[:2])
        for index, leg in enumerate(legs):
            hip, ankle = position[..., leg.thigh, :], targets[leg.side][0]
            length = max(REACH, *self.ends.reach[:, index]) * self.ends.length[index]
            across = np.minimum(np.linalg.norm(hip[..., :2] - ankle[..., :2], axis=-1), length)
            lowest = np.minimum(lowest, ankle[..., 2] + np.sqrt(length ** 2 - across ** 2) - hip[..., 2])
        # as smooth as the steps: the deepest drop within a double support's time either side,
        # averaged over as long (never less than each state needs), and eased in after s0 and out
        # before s1 over as long, so that the root leaves and reaches their heights smoothly (a leg
        # straight at s0 then reaches a little short until the root has come down)
        drop = lowest_nearby(lowest, window, "constant")
        i = np.arange(count)
        drop *= minimum_jerk((i + 1) / (window + 1)) * minimum_jerk((count - i) / (window + 1))
        root[..., 2] += drop
        position[..., 2] += drop[..., None]
        taking = np.array([v.taking for v in variants])[:, None]
        taken = minimum_jerk((i + 1) / (taking + 1))  # (N, T)
        weight = {leg.side: taken if self.landing[index] else np.ones(count) for index, leg in enumerate(legs)}
        # a knee the chain takes past straight stays so no further than at the gap's ends: the IK
        # keeps a knee far past straight while the leg need be no shorter, so the leg stays too
        # long and pushes its foot into the floor
        bent = ik_flexion(body, legs, quat, position)
        overextension = self.ends.overextension
        flexion = {leg.side: np.maximum(bent[leg.side], -overextension[index]) for index, leg in enumerate(legs)}
        rotation = solve_legs(body, legs, matrix_to_quat(body.rest_rotation), rotation, quat, position, targets,
                              weight, flexion)
        return Motion(states.dt, root, rotation)
