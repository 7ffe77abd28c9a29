"""LF's test utilities, re-expressed: ``modal_models/util/TraceTesting.lf`` and the checks.

LF's test programs fail by printing an error and calling ``exit(1)`` inside a reaction; here
the same conditions raise :class:`AssertionError` with LF's message (:func:`check`), which the
executor reports as a :class:`~replaykit.reactor.ReactionError` naming reaction and tag.

:class:`TraceTesting` is LF's trace checker: at every tag where one of its ``events``
channels is present it compares the time since its previous invocation, and each channel's
presence and (if present) value, with the next entries of a flat ``trace`` list written
exactly as in the LF source. LF does not check at the end that the trace was used up;
:attr:`TraceTesting.trace_idx` lets a test do so.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import Reactor


def check(condition: bool, message: str) -> None:
    """LF's ``if not condition: sys.stderr.write(message); exit(1)``."""
    if not condition:
        raise AssertionError(message)


class TraceTesting(Reactor):
    """LF ``TraceTesting(events_size, trace, training=False)``."""

    def __init__(self, name: str, parent: Reactor, events_size: int, trace: list[Any]) -> None:
        super().__init__(name, parent)
        self.events_size = events_size
        self.trace = trace
        self.events = self.input("events", events_size)
        self.last_reaction_time = 0
        self.trace_idx = 0
        self.reaction(self.start, triggers=[self.startup])
        self.reaction(self.compare, triggers=[self.events])

    def start(self) -> None:
        self.last_reaction_time = self.logical_time()

    def compare(self) -> None:
        delay = self.logical_time() - self.last_reaction_time
        check(self.trace_idx < len(self.trace), "Current execution exceeds given trace.")
        expected = self.trace[self.trace_idx]
        self.trace_idx += 1
        check(delay == expected, f"Unexpected reaction timing. ({delay}, expected: {expected})")
        for i in range(self.events_size):
            present, value = self.events[i].is_present, self.events[i].value
            trace_present, trace_value = self.trace[self.trace_idx : self.trace_idx + 2]
            self.trace_idx += 2
            check(
                trace_present == present,
                f"Unexpected event presence. (event: {i}, presence: {present})",
            )
            check(
                not present or trace_value == value,
                f"Unexpected event value. (event: {i}, value: {value}, expected: {trace_value})",
            )
        self.last_reaction_time = self.logical_time()

    def done(self) -> bool:
        """Whether the whole trace was matched."""
        return self.trace_idx == len(self.trace)
