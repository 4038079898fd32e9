"""The motion library: per-clip features, their on-disk cache, and ranking clips as sources.

The paper's future work: "pick the source motion automatically from a database, fast". Given a
start state I and a goal G, every clip S of a library is scored by the identification cost

    score(S) = h(I, S*) + h(S**, G),   S* = argmin_i h(I, S_i),   S** = argmin_{j > i*} h(S_j, G)

exactly as :func:`stages.identify.identify` chooses S* and S** (same windows (I, I, S_i, S_i+1)
and (S_j-1, S_j, G, G), same index ranges), on the source levelled and placed at I as
:func:`stages.experiment.level_and_place` does. h needs no contact and no propagation, so a
window's h follows from per-segment world quantities of its four states (joint origins, COM
positions, world rotations) and the body's masses and inertias (:mod:`estimate`, the code stage 1
uses too): those are computed once per clip (:func:`features_from_analysis`) and cached; ranking
then runs no inverse dynamics at all.

Placement without recomputing kinematics: h is unchanged when all four states of a window are
turned about the vertical and moved together (gravity is vertical). So instead of placing each
clip at I, I and G are moved into each clip's own (levelled) frame: two states per clip instead of
all of its states. The levelling (each state's root height corrected by the capture floor's rise
under it) is a per-state vertical shift, applied once when the features are made.

``run`` then bends the chosen source toward G (:func:`stages.experiment.bend_toward`, at most a
few degrees per second of the clip). The score is that of the clip before the bend: bending turns
each state by its own angle, which no single move of I and G undoes, and would need every clip's
states placed anew for each request. The distance from G to the clip's path, and with it whether
``run`` would refuse the clip, is that of the bent path (:func:`stages.experiment.nearest_bend`,
which needs the root's path only), as ``run`` decides it.

Cache files (:func:`files.save_arrays_atomic`: one read, and a CRC-32 of the whole entry) hold
:data:`FORMAT_VERSION`, a key (the SHA-256 of the clip file's bytes plus the analysis settings:
rate, cut-off, units, bone map, frames, preset and its mass), the clip's states and world
rotations, joint origins and COMs, and its whole :class:`body.Body`: the array fields packed in
one integer and one float array (fixed order, shapes from the segment count), the names, classes
and host parts in the JSON header, the preset as its exact ``Preset.to_json`` document (read back,
and validated, by ``parts.preset_from_json``). Loading gives back a Body equal field by field to
the analysis's. The clip's bytes are hashed on every read (a file edited in place, its size and
time kept, is caught; 100 clips of 1.9 MB hash in 0.13 s); a file whose version, key,
checksum, arrays, shapes or preset do not match is rebuilt, never trusted.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .body import Body
from .estimate import WindowEnd, WorldStates, identify_estimates, sequence_planes, window_end, world_states
from .files import load_arrays, read_header, save_arrays_atomic
from .motion import Motion, nearest_state
from .parts import preset_from_json
from .placement import GOAL_REACH, goal_from_offset, nearest_bend
from .rotations import quat_multiply

FORMAT_VERSION = 4  # 4: a checksum, no file stamp; 3: an arrays file, not an .npz; 2: the whole Body
CACHE_DIR = ".assimilate-cache"
CACHE_SUFFIX = ".features"
_OLD_SUFFIX = ".npz"  # versions 1 and 2: replaced by the new file when a clip is cached again


# ------------------------------------------------------------------------------------------------
# Features of one clip


# The Body in a cache file: names in the header, the preset as its exact document, and the array
# fields packed in two arrays (int, float), in this order.
_BODY_NAMES = ("segment_names", "segment_class", "host_part")  # (B,) strings
_BODY_INTEGERS = ("parents", "sole_segment")
_BODY_REALS = ("joint_offset", "rest_rotation", "mass", "com", "inertia", "length", "C_m", "C_b", "axis",
               "sole_point")
_BODY_ARRAYS = _BODY_INTEGERS + _BODY_REALS  # with _BODY_NAMES and the preset: every field of Body (tested)


def _body_shapes(B: int) -> dict:
    """The shape of every array field of a :class:`body.Body` of ``B`` segments."""
    return {"parents": (B,), "sole_segment": (2, 3), "joint_offset": (B, 3), "rest_rotation": (B, 3, 3),
            "mass": (B,), "com": (B, 3), "inertia": (B, 3, 3), "length": (B,), "C_m": (B,), "C_b": (B,),
            "axis": (B, 3), "sole_point": (2, 3, 3)}


def _pack(body, names) -> np.ndarray:
    return np.concatenate([np.ravel(getattr(body, name)) for name in names])


def _unpack(flat: np.ndarray, names, shapes: dict) -> dict | None:
    """``{name: array of shapes[name]}`` (views of ``flat``), or None if ``flat`` is not their size."""
    sizes = [int(np.prod(shapes[name])) for name in names]
    if flat.ndim != 1 or flat.size != sum(sizes):
        return None
    return {name: part.reshape(shapes[name]) for name, part in zip(names, np.split(flat, np.cumsum(sizes)[:-1]))}


_STATE_ARRAYS = ("source_frames", "root_position", "rotation")
_PLANES = ("q", "p", "c")  # saved in their computed layout: loading computes nothing


@dataclass(frozen=True, eq=False)
class ClipFeatures:
    """What ranking needs of one clip (T states, B segments; world frame, SI).

    Attributes:
        name: the clip's name in the library (file name or action name).
        key: the cache key (content hash + settings) these features were made with.
        skeleton: the armature's bone names (clips are ranked against a reference of the same skeleton).
        dt: seconds between states. source_frames: ``(T,)`` scene frame of every state.
        frame_range: ``(first, last)`` scene frame of the clip (its states end up to a step before).
        root_position, rotation: the states (``Motion``): ``(T, 3)`` and ``(T, B, 4)`` local rotations.
        quaternion, position, com_position: ``(T, B, 4|3)`` world rotations, joint origins and
            COM positions of the *levelled* states (z minus the capture floor under the root).
        floor, slope: the capture floor plane (``ContactModel.floor`` and ``.slope``).
    """

    name: str
    key: str
    skeleton: tuple
    dt: float
    body: Body
    source_frames: np.ndarray
    root_position: np.ndarray
    rotation: np.ndarray
    quaternion: np.ndarray
    position: np.ndarray
    com_position: np.ndarray
    floor: float
    slope: np.ndarray
    frame_range: tuple
    meta: dict = field(default_factory=dict)

    @property
    def state_count(self) -> int:
        return len(self.root_position)

    @property
    def motion(self) -> Motion:
        return Motion(self.dt, self.root_position, self.rotation)

    def floor_height(self, xy: np.ndarray) -> np.ndarray:
        return self.floor + np.asarray(xy) @ self.slope

    def state(self, index: int) -> Motion:
        """State ``index`` as a one-state Motion (root position and local rotations)."""
        return Motion(self.dt, self.root_position[index:index + 1].copy(), self.rotation[index:index + 1].copy())

    @cached_property
    def planes(self) -> dict:
        """:func:`estimate.sequence_planes` of the levelled states (cached with the features)."""
        return sequence_planes(self.body, WorldStates(self.quaternion, self.position, self.com_position))

    def estimates(self, start: WindowEnd, goal: WindowEnd, k_start=None, k_goal=None,
                  forces_only: bool = False) -> tuple:
        """:func:`estimate.identify_estimates` on this clip, I and G in its levelled frame."""
        return identify_estimates(self.planes, self.body, self.dt, start, goal, k_start, k_goal, forces_only)

    def state_index(self, frame: float | None) -> int:
        """The state nearest a scene frame (None: the first); a frame outside the clip is refused."""
        return nearest_state(self.source_frames, self.frame_range, frame, f"frame of {self.name}")


def features_from_analysis(analysis, name: str, key: str, skeleton) -> ClipFeatures:
    """Features of an analysed clip (:class:`clip.ClipAnalysis`)."""
    body, kin, contact = analysis.body, analysis.dynamics.kinematics, analysis.dynamics.contact_model
    rise = contact.floor_height(kin.position[:, 0, :2])  # (T,) the levelling of level_and_place
    position, com = kin.position.copy(), kin.com_position.copy()
    position[..., 2] -= rise[:, None]
    com[..., 2] -= rise[:, None]
    return ClipFeatures(name, key, tuple(skeleton), float(analysis.motion.dt), body,
                        np.asarray(analysis.info.source_frames, float), analysis.motion.root_position,
                        analysis.motion.rotation, kin.quaternion, position, com, float(contact.floor),
                        np.asarray(contact.slope, float), tuple(float(f) for f in analysis.info.frame_range),
                        {"source_rate": float(analysis.info.source_rate), "scheme": analysis.binding.scheme})


# ------------------------------------------------------------------------------------------------
# Cache


def file_digest(path) -> str:
    """SHA-256 of a file's bytes."""
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()


def settings_digest(settings: dict) -> str:
    """A short stable hash of the analysis settings (JSON with sorted keys)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def cache_key(content_digest: str, settings: dict) -> str:
    return f"v{FORMAT_VERSION}:{content_digest}:{settings_digest(settings)}"


def cache_path(cache_dir, name: str, settings: dict) -> Path:
    """Where a clip's features live: ``CACHE_DIR/<name>.<settings hash>.features``."""
    return Path(cache_dir) / f"{name}.{settings_digest(settings)}{CACHE_SUFFIX}"


def save_features(path, features: ClipFeatures) -> None:
    """Write the features atomically (temporary file in the same folder, renamed), and remove the
    file an older version kept for the same clip and settings (``.npz``): it would never be read."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = features.body
    arrays = {"body_integers": _pack(body, _BODY_INTEGERS), "body_reals": _pack(body, _BODY_REALS)}
    arrays.update({name: np.asarray(getattr(features, name)) for name in _STATE_ARRAYS})
    arrays.update({f"planes_{name}": features.planes[name] for name in _PLANES})
    header = {"version": FORMAT_VERSION, "key": features.key, "name": features.name, "dt": features.dt,
              "skeleton": list(features.skeleton), **{name: list(getattr(body, name)) for name in _BODY_NAMES},
              "preset": body.preset.to_json(exact=True), "floor": features.floor,
              "slope": [float(s) for s in features.slope], "frame_range": list(features.frame_range),
              "meta": features.meta}
    save_arrays_atomic(path, header, arrays)
    path.with_suffix(_OLD_SUFFIX).unlink(missing_ok=True)


def load_features(path, key: str) -> ClipFeatures | None:
    """The cached features at ``path`` if they are complete, of this version, their checksum holds
    and they were made with ``key``; None otherwise (missing, damaged, older version, other content
    or settings)."""
    try:
        header, data = load_arrays(path)
    except (OSError, ValueError):
        return None
    try:
        if not isinstance(header, dict) or header.get("version") != FORMAT_VERSION or header.get("key") != key:
            return None
        arrays = {name: data[name] for name in _STATE_ARRAYS}
        planes = {name: data[f"planes_{name}"] for name in _PLANES}
        body_arrays = {name: data[f"body_{name}"] for name in ("integers", "reals")}
        body = _body_from_cache(header, body_arrays)
        if body is None:
            return None
        first, last = (float(f) for f in header["frame_range"])
        features = ClipFeatures(header["name"], header["key"], tuple(header["skeleton"]), float(header["dt"]), body,
                                floor=float(header["floor"]), slope=np.asarray(header["slope"], float),
                                frame_range=(first, last), meta=dict(header.get("meta", {})),
                                quaternion=np.moveaxis(planes["q"], 0, -1), position=np.moveaxis(planes["p"], 0, -1),
                                com_position=np.moveaxis(planes["c"], 0, -1), **arrays)
    except (KeyError, TypeError, ValueError, AttributeError):  # PresetError is a ValueError
        return None
    T, B = features.state_count, body.segment_count
    plane_shapes = {"q": (4, T, B), "p": (3, T, B), "c": (3, T, B)}
    if any(planes[name].shape != shape for name, shape in plane_shapes.items()):
        return None
    planes["mass"] = body.mass
    features.__dict__["planes"] = planes  # the cached_property, as loaded
    shapes = {"source_frames": (T,), "root_position": (T, 3), "rotation": (T, B, 4), "quaternion": (T, B, 4),
              "position": (T, B, 3), "com_position": (T, B, 3)}
    if any(getattr(features, name).shape != shape for name, shape in shapes.items()) or T < 4 \
            or not all(np.isfinite(getattr(features, name)).all() for name in shapes):
        return None
    return features


def cache_is_current(path, key: str) -> bool:
    """Whether the cache file at ``path`` was made with ``key``, from its header alone (cheap;
    :func:`load_features` still checks the checksum and the arrays)."""
    try:
        header = read_header(path)
    except (OSError, ValueError):
        return False
    return isinstance(header, dict) and header.get("version") == FORMAT_VERSION and header.get("key") == key


def _body_from_cache(header: dict, packed: dict) -> Body | None:
    """The :class:`body.Body` a cache file holds, or None if any field is missing or of the wrong
    type or size (the preset is read, and validated, by ``parts.preset_from_json``)."""
    names = {name: tuple(header[name]) for name in _BODY_NAMES}
    B = len(names["segment_names"])
    if B == 0 or any(len(v) != B or not all(isinstance(n, str) for n in v) for v in names.values()):
        return None
    integers, reals = packed["integers"], packed["reals"]
    if not (np.issubdtype(integers.dtype, np.integer) and np.issubdtype(reals.dtype, np.floating)) \
            or not np.isfinite(reals).all():
        return None
    shapes = _body_shapes(B)
    arrays, real_arrays = _unpack(integers, _BODY_INTEGERS, shapes), _unpack(reals, _BODY_REALS, shapes)
    if arrays is None or real_arrays is None:
        return None
    arrays.update(real_arrays)
    parents, soles = arrays["parents"], arrays["sole_segment"]
    if parents[0] != -1 or not (parents[1:] >= 0).all() or not (parents[1:] < np.arange(1, B)).all() \
            or not ((soles >= 0) & (soles < B)).all():
        return None
    return Body(**names, **arrays, preset=preset_from_json(header["preset"], origin="the cached body's preset"))


# ------------------------------------------------------------------------------------------------
# h of many windows from world quantities


def _argmin_bounded(evaluate, candidates: np.ndarray, bound: np.ndarray, first: int = 16) -> tuple:
    """``(candidate, value)`` minimising ``evaluate(candidates) (n,)``, the lowest candidate on a tie
    (as ``np.nanargmin``), evaluating candidates in order of a lower bound and stopping once the
    best value found is below every bound left."""
    order = np.argsort(bound, kind="stable")
    best, best_value, at, size = -1, np.inf, 0, first
    while at < len(order):
        chosen = candidates[order[at:at + size]]
        values = evaluate(chosen)
        for candidate, value in zip(chosen, values):
            if value < best_value or (value == best_value and candidate < best):
                best, best_value = int(candidate), float(value)
        at += size
        size *= 2
        if at < len(order) and bound[order[at]] > best_value:
            break
    return best, best_value


def choose(features: ClipFeatures, i_state: WorldStates, g_state: WorldStates) -> tuple:
    """``(S*, h(I, S*), S**, h(S**, G))`` as ``identify`` chooses them, evaluating h in full only
    where its force part h_F (a lower bound: h = h_N + h_F, both >= 0) leaves a chance."""
    T = features.state_count
    ends = window_end(features.body, i_state), window_end(features.body, g_state)
    bound_start, bound_goal = features.estimates(*ends, forces_only=True)  # states 1..T-2
    none = np.arange(0)
    i, h_i = _argmin_bounded(lambda k: features.estimates(*ends, k, none)[0], np.arange(1, T - 2),
                             bound_start[:T - 3])
    j, h_j = _argmin_bounded(lambda k: features.estimates(*ends, none, k)[1], np.arange(i + 1, T - 1),
                             bound_goal[i:])
    return i, h_i, j, h_j


# ------------------------------------------------------------------------------------------------
# Ranking


@dataclass(frozen=True)
class Candidate:
    """One clip's rank and why: S*, S** (states and scene frames), the two terms, the distance from
    G to the placed clip's path bent toward G (as run bends it), and the reusable length."""

    name: str
    score: float
    h_start: float
    h_goal: float
    s_star: int
    s_star_star: int
    s_star_frame: float
    s_star_star_frame: float
    reusable_states: int
    states: int
    goal_distance: float
    reachable: bool
    rank: int = 0

    def explain(self) -> str:
        reach = "" if self.reachable else f"; run would refuse it (G is more than {GOAL_REACH:g} m from its path)"
        return (f"h(I, S*) {self.h_start:.3g} at frame {self.s_star_frame:g} + h(S**, G) {self.h_goal:.3g} at frame "
                f"{self.s_star_star_frame:g}; reuses {self.reusable_states} of {self.states} states; "
                f"G {self.goal_distance:.2f} m from its path{reach}")

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in ("rank", "name", "score", "h_start", "h_goal", "s_star", "s_star_star",
                                             "s_star_frame", "s_star_star_frame", "reusable_states", "states",
                                             "goal_distance", "reachable")}
        out["why"] = self.explain()
        return out


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _heading(body: Body, position: np.ndarray) -> float:
    left = position[body.segment_class.index("thigh_l")] - position[body.segment_class.index("thigh_r")]
    forward = np.cross(left, [0.0, 0.0, 1.0])
    return float(np.arctan2(forward[1], forward[0]))


def into_clip_frame(features: ClipFeatures, start: Motion, goal: Motion, worlds: tuple | None = None) -> tuple:
    """I and G (one state each, on this clip's body) as :class:`WorldStates` in the clip's levelled
    frame: the inverse of the placement ``level_and_place`` applies to the clip. ``worlds``: their
    world states on this body, if already known."""
    body = features.body
    i_world, g_world = worlds if worlds is not None else (world_states(body, start), world_states(body, goal))
    yaw = _heading(body, i_world.position[0]) - _heading(body, features.position[0])
    back = _yaw_quat(-yaw)
    c, s = np.cos(-yaw), np.sin(-yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([*start.root_position[0, :2], features.floor_height(start.root_position[0, :2])])
    target = np.array([*features.root_position[0, :2], 0.0])

    def move(states: WorldStates) -> WorldStates:
        return WorldStates(quat_multiply(back, states.quaternion), (states.position - origin) @ turn.T + target,
                           (states.com - origin) @ turn.T + target)

    return move(i_world), move(g_world)


def _goal_distance(features: ClipFeatures, g_state: WorldStates) -> float:
    """m: how near G (in the clip's frame) the clip's path comes once ``run`` has bent it toward G."""
    return nearest_bend(features.root_position[:, :2], g_state.position[0, 0, :2])[1]


def identify_costs(features: ClipFeatures, start: Motion, goal: Motion) -> tuple:
    """``(h_start (T,), h_goal (T,), goal distance m)`` of one clip, NaN outside the candidates
    ``0 < i < T-1`` (as ``identify``)."""
    return _identify_many([features], [start], [goal])[0]


def _identify_many(library, starts, goals) -> list:
    """:func:`identify_costs` of many clips: ``[(h_start, h_goal, goal distance)]``."""
    out = []
    for features, start, goal in zip(library, starts, goals):
        i_state, g_state = into_clip_frame(features, start, goal)
        T = features.state_count
        h_start, h_goal = np.full(T, np.nan), np.full(T, np.nan)
        h_start[1:T - 1], h_goal[1:T - 1] = features.estimates(window_end(features.body, i_state),
                                                               window_end(features.body, g_state))
        out.append((h_start, h_goal, _goal_distance(features, g_state)))
    return out


def rank(library, start: Motion, goal_offset=(0.0, 3.0, 0.0), goal_pose: Motion | None = None) -> list:
    """Rank ``library`` (ClipFeatures of one skeleton) as sources for I = ``start`` and G = I moved by
    ``goal_offset`` (or ``goal_pose`` there), best first.

    ``start`` (and ``goal_pose``) are states of a reference clip: root position and local rotations,
    played on each clip's own body (as ``run --start-clip`` does). Clips whose path passes within
    :data:`GOAL_REACH` of G come first (``run`` refuses the others), each group by score.
    ``library`` may be any iterable (a generator reading clips one at a time): each clip's features
    are let go once it is scored. Clips of fewer than four states are left out.
    """
    known = {}  # clips of one capture subject share a body: I and G's kinematics once per body
    candidates = []
    for features in library:
        if features.state_count < 4:
            continue
        body = features.body
        digest = hashlib.sha1(b"".join(np.ascontiguousarray(getattr(body, name)).tobytes()
                                       for name in ("joint_offset", "rest_rotation", "com"))).digest()
        if digest not in known:
            goal = goal_from_offset(body, start, goal_offset, goal_pose)
            known[digest] = goal, (world_states(body, start), world_states(body, goal))
        goal, worlds = known[digest]
        i_state, g_state = into_clip_frame(features, start, goal, worlds)
        i, h_i, j, h_j = choose(features, i_state, g_state)
        distance = _goal_distance(features, g_state)
        frames = features.source_frames
        candidates.append(Candidate(features.name, h_i + h_j, h_i, h_j, i, j, float(frames[i]), float(frames[j]),
                                    j - i + 1, features.state_count, distance, distance <= GOAL_REACH))
    candidates.sort(key=lambda c: (not c.reachable, c.score, c.name))
    return [Candidate(**{**c.__dict__, "rank": n + 1}) for n, c in enumerate(candidates)]
