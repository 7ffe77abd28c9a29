"""The exception hierarchy of replaykit.

Every error replaykit raises on purpose derives from :class:`ReplayKitError`. Each
subclass renders its own one-line message from its fields, so the command line can turn
any of them into one line and an exit code without knowing the details.
"""

from __future__ import annotations


class ReplayKitError(Exception):
    """Root of every error replaykit raises on purpose."""

    #: Exit code the command line uses for this class of error.
    exit_code: int = 2


class ValidationError(ReplayKitError):
    """A program is wired wrongly; raised at construction or assembly, naming the culprit."""


class CycleError(ValidationError):
    """A cycle of zero-delay dependencies between reactions."""

    def __init__(self, cycle: list[str]) -> None:
        self.cycle = cycle
        super().__init__("zero-delay cycle: " + " -> ".join(cycle))


class UndeclaredEffectError(ReplayKitError):
    """A reaction wrote a port, scheduled an action or set a mode it did not declare."""

    def __init__(self, reaction: str, target: str, what: str = "effect") -> None:
        self.reaction = reaction
        self.target = target
        super().__init__(f"reaction {reaction} writes {target}, which is not a declared {what}")


class PhaseError(ReplayKitError):
    """An operation was attempted in the wrong phase (e.g. connecting after start)."""
