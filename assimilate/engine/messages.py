"""One-line messages for people: the line an error shows, and how much of their input it quotes."""
from __future__ import annotations

QUOTE_LIMIT = 60  # characters of a user's value one message quotes (a message quotes at most three)


def quote(value, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)``, cut to ``limit`` characters (``...`` marks the cut): a 2-million-element list
    given as a number is named, not printed."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line(error: BaseException) -> str:
    """The first line of an error's message (its type's name when it has none)."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
