"""Long work in steps: a generator that yields a :class:`Step` before each step and returns its
result, so that one code path serves a caller that runs it through (:func:`drive`: scripts, the
command line, batch jobs) and one that advances it a step at a time between events and may stop
between two steps (the panel's Generate, which shows progress and cancels on Esc).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Step:
    """The step about to run: a stage (``analyse``, ``identify``, ...), the character it is for
    (adapt only), and the fraction of the whole work done before it (0 to 1)."""

    stage: str
    character: str | None = None
    fraction: float = 0.0

    @property
    def label(self) -> str:
        return self.stage if self.character is None else f"{self.stage} {self.character}"


def drive(steps, progress=None):
    """Run the generator ``steps`` through and return what it returns; ``progress(fraction, label)``
    (optional) is called before each step."""
    while True:
        try:
            step = next(steps)
        except StopIteration as done:
            return done.value
        if progress is not None:
            progress(step.fraction, step.label)
