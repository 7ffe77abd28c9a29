"""Timing jitter: physical actions assigned later, clock readings taken later.

A physical action is tagged from the physical time at which it is scheduled (REFERENCE.md
section 6). :class:`JitterBoundary` adds the k-th jitter value to the k-th such reading, so a
fuzz case can move a sensor reading or a button press later by a chosen amount. The action
is journaled at the tag it was *assigned*, so a replay serves it back at the same tag with
no jitter model at all: a jittered run is an ordinary journal.

It also moves physical time on before the k-th clock reading by the case's k-th *overhead*:
the time a real runtime spends between calls (scheduling, printing, the program's own
Python; 0.1-1.9 ms in the authors' logged runs), which the simulated clock does not charge.
The readings stay monotonic, so they are what the ``real`` clock model allows (not the
``simulated`` one's: a run with overheads is saved as a real-clock trace), and the later
deadline checks see the lag they add.

The driving coach has no physical actions (its human acts through the ``driver`` call, which
the driver strategies fuzz), so physical jitter applies to generic programs only.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..journal.boundary import JournalBoundary, Sink, Source


class JitterBoundary(JournalBoundary):
    """A journal boundary that delays the k-th physical action by ``jitter_ns[k]`` and lets
    ``clock_ns[k]`` of physical time pass before the k-th clock reading."""

    def __init__(
        self,
        source: Source,
        jitter_ns: Sequence[int],
        sink: Sink | None = None,
        clock_ns: Sequence[int] = (),
    ):
        super().__init__(source, sink=sink)
        self.jitter_ns = tuple(max(0, int(j)) for j in jitter_ns)
        self.clock_ns = tuple(max(0, int(c)) for c in clock_ns)
        self.physical_reads = 0
        self.readings = 0

    def read_clock(self, reason: str) -> int:
        if reason != "physical_action":
            k = self.readings
            self.readings += 1
            if k < len(self.clock_ns) and self.clock_ns[k]:
                self.env.clock.advance(self.clock_ns[k])
            return super().read_clock(reason)
        now = super().read_clock(reason)
        k = self.physical_reads
        self.physical_reads += 1
        return now + (self.jitter_ns[k] if k < len(self.jitter_ns) else 0)
