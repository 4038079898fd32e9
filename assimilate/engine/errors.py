"""The error the method raises when it cannot do what was asked (placement and the stages alike)."""


class StageError(ValueError):
    """A stage cannot do what was asked; the message is one line meant for the user."""
