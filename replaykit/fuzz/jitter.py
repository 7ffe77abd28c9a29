"""Physical-action timing jitter, for programs that have physical actions.

A physical action is tagged from the physical time at which it is scheduled (REFERENCE.md
section 6). :class:`JitterBoundary` adds the k-th jitter value to the k-th such reading, so a
fuzz case can move a sensor reading or a button press later by a chosen amount. The action
is journaled at the tag it was *assigned*, so a replay serves it back at the same tag with
no jitter model at all: a jittered run is an ordinary journal.

The driving coach has no physical actions (its human acts through the ``driver`` call, which
the driver strategies fuzz), so this applies to generic programs only.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..journal.boundary import JournalBoundary, Sink, Source


class JitterBoundary(JournalBoundary):
    """A journal boundary that delays the k-th physical action by ``jitter_ns[k]``."""

    def __init__(self, source: Source, jitter_ns: Sequence[int], sink: Sink | None = None):
        super().__init__(source, sink=sink)
        self.jitter_ns = tuple(max(0, int(j)) for j in jitter_ns)
        self.physical_reads = 0

    def read_clock(self, reason: str) -> int:
        now = super().read_clock(reason)
        if reason != "physical_action":
            return now
        k = self.physical_reads
        self.physical_reads += 1
        return now + (self.jitter_ns[k] if k < len(self.jitter_ns) else 0)
