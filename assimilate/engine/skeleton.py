"""An armature as plain arrays: bones at rest (the model) and sampled pose channels (the data).

This is the boundary between Blender and the engine. The Blender layer fills these two
dataclasses from an armature Object and an Action; everything after that is numpy.

Frames follow Blender's: a bone's rest frame is ``Bone.matrix_local`` (armature space, Y along
the bone), and a pose bone's world matrix is

    M[k] = M[parent] @ inv(rest[parent]) @ rest[k] @ basis[k]        (root: object @ rest @ basis)

where ``basis = Translation(location) @ Rotation(rotation)`` holds the pose channels (scale
channels are ignored: a body does not stretch).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rotations import quat_to_matrix


@dataclass(frozen=True)
class Skeleton:
    """The bones of an armature at rest.

    Attributes:
        names: ``(K,)`` bone names.
        parents: ``(K,)`` int, index of each bone's parent, -1 for a root; parents come first.
        rest_matrix: ``(K, 4, 4)`` bone frames at rest in armature space (``Bone.matrix_local``),
            armature units.
        tail: ``(K, 3)`` bone tails at rest, armature space, armature units.
        object_matrix: ``(4, 4)`` the armature Object's ``matrix_world``.
    """

    names: tuple
    parents: np.ndarray
    rest_matrix: np.ndarray
    tail: np.ndarray
    object_matrix: np.ndarray

    def __post_init__(self):
        k = len(self.names)
        if self.parents.shape != (k,) or self.rest_matrix.shape != (k, 4, 4) or self.tail.shape != (k, 3):
            raise ValueError("skeleton arrays do not agree on the number of bones")
        if np.any(self.parents >= np.arange(k)):
            raise ValueError("skeleton bones must be ordered parents first")

    @property
    def head(self) -> np.ndarray:
        """``(K, 3)`` bone heads at rest, armature space."""
        return self.rest_matrix[:, :3, 3]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, k: int) -> list:
        return [int(c) for c in np.flatnonzero(self.parents == k)]

    def rest_world(self) -> np.ndarray:
        """``(K, 4, 4)`` bone frames at rest in world space (object matrix applied)."""
        return self.object_matrix @ self.rest_matrix


def tree_depths(parents) -> np.ndarray:
    """``(K,)`` depth of every node of a tree given parents first (-1 for a root)."""
    depth = np.zeros(len(parents), dtype=int)
    for k, p in enumerate(parents):
        depth[k] = depth[p] + 1 if p >= 0 else 0
    return depth


@dataclass(frozen=True)
class SkeletonAnimation:
    """Pose channels of every bone, sampled at a constant rate.

    Attributes:
        frame_rate: samples per second (Hz).
        start_frame: the scene frame number of sample 0.
        frame_step: scene frames between samples (1.0 when every scene frame is sampled).
        location: ``(F, K, 3)`` pose-basis translation, bone rest frame, armature units.
        rotation: ``(F, K, 4)`` pose-basis rotation, unit quaternions (w, x, y, z).
    """

    frame_rate: float
    start_frame: float
    frame_step: float
    location: np.ndarray
    rotation: np.ndarray

    @property
    def frame_count(self) -> int:
        return self.location.shape[0]

    def scene_frames(self) -> np.ndarray:
        """``(F,)`` the scene frame number of every sample."""
        return self.start_frame + self.frame_step * np.arange(self.frame_count)


def world_matrices(skeleton: Skeleton, animation: SkeletonAnimation) -> np.ndarray:
    """Pose bone world matrices ``(F, K, 4, 4)`` (armature units), as Blender evaluates them.

    Vectorised over frames; the loop runs over bones (parents first).
    """
    f, k = animation.location.shape[:2]
    basis = np.zeros((f, k, 4, 4))
    basis[..., :3, :3] = quat_to_matrix(animation.rotation)
    basis[..., :3, 3] = animation.location
    basis[..., 3, 3] = 1.0
    rest = skeleton.rest_matrix
    relative = np.empty_like(rest)
    for b in range(k):
        p = skeleton.parents[b]
        relative[b] = (skeleton.object_matrix if p < 0 else np.linalg.inv(rest[p])) @ rest[b]
    world = np.empty((f, k, 4, 4))
    for b in range(k):
        p = skeleton.parents[b]
        local = relative[b] @ basis[:, b]
        world[:, b] = local if p < 0 else world[:, p] @ local
    return world
