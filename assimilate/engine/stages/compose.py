"""Stage 3, compose: M_T = (I, M_C0, S* ... S**, M_C1, G), and its resampling for output."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import Motion, resample
from .states import join, take


@dataclass(frozen=True)
class Composition:
    """The target motion and where its pieces are (state indices into ``motion``).

    Attributes:
        motion: M_T at the working rate.
        c0: ``(start, stop)`` of M_C0's inserted states; reused: of S*..S**; c1: of M_C1's.
        source_index: ``(T,)`` the source state each state of M_T reuses, -1 for I, G and inserted ones.
    """

    motion: Motion
    c0: tuple
    reused: tuple
    c1: tuple
    source_index: np.ndarray

    @property
    def junctions(self) -> list:
        """States where pieces meet: I, the state after it, S*, S**, the state after S**, and G."""
        last = self.motion.state_count - 1
        return sorted({0, self.c0[0], self.reused[0], self.reused[1] - 1, min(self.c1[0], last), last})


def compose(start: Motion, c0: Motion, source: Motion, s_star: int, s_star_star: int, c1: Motion,
            goal: Motion) -> Composition:
    """Join the pieces; the root path is continuous because every piece lives in the same world."""
    reused = take(source, np.arange(s_star, s_star_star + 1))
    pieces = [start] + ([c0] if c0.state_count else []) + [reused] + ([c1] if c1.state_count else []) + [goal]
    motion = join(*pieces)
    k0, r, k1 = c0.state_count, reused.state_count, c1.state_count
    index = np.concatenate(([-1], np.full(k0, -1), np.arange(s_star, s_star_star + 1), np.full(k1, -1), [-1]))
    return Composition(motion, (1, 1 + k0), (1 + k0, 1 + k0 + r), (1 + k0 + r, 1 + k0 + r + k1), index)


def resample_for_output(motion: Motion, fps: float) -> Motion:
    """States at the scene's frame rate (positions linear, rotations normalised linear)."""
    return resample(motion.root_position, motion.rotation, motion.rate, fps)[0]
