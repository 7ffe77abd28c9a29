"""Physical connections (LF: PhysicalConnection, PhysicalConnectionCycle).

``source ~> destination`` delivers at a tag read from the physical clock: when the source was
set at a tag, the tag's end reads physical time once (through the boundary, with reason
``physical_connection`` and no reaction running) and the value arrives at (reading + after, 0),
never before the next microstep; an event onto a tag the link already occupies moves to the
next microstep. As LF's delay reactor with a physical action, it is no zero-delay dependency,
so it may close a loop.
"""

from __future__ import annotations

from typing import Any

import pytest

from replaykit.errors import CycleError
from replaykit.reactor import (
    MSEC,
    USEC,
    Boundary,
    Environment,
    Reactor,
    RealClock,
    SimulatedClock,
)
from tests.semantics.lf import check


class Source(Reactor):
    def __init__(self, name: str, parent: Reactor, cost: int = 0) -> None:
        super().__init__(name, parent)
        self.cost = cost
        self.out = self.output("out")
        self.reaction(self.send, triggers=[self.startup], effects=[self.out])

    def send(self) -> None:
        self.elapse(self.cost)  # a real reaction takes some time
        self.out.set(42)


class Destination(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])

    def receive(self) -> None:
        self.log.append((self.tag, self.inp.value))
        check(self.logical_time() > 0, "Logical time should have been greater than zero.")


class PhysicalConnection(Reactor):
    def __init__(self, log: list[Any], cost: int = 0, after: int | None = None) -> None:
        super().__init__("main")
        self.source = Source("source", self, cost)
        self.destination = Destination("destination", self, log)
        self.connect(self.source.out, self.destination.inp, physical=True, after=after)


def test_physical_connection_on_the_simulated_clock(run):
    log: list[Any] = []
    run(PhysicalConnection(log, cost=10 * USEC), fast=False)
    assert log == [((10 * USEC, 0), 42)]


def test_physical_connection_on_the_real_clock(run):
    log: list[Any] = []
    run(PhysicalConnection(log), fast=False, clock=RealClock())
    [(tag, value)] = log
    assert value == 42 and tag.time > 0 and tag.microstep == 0


def test_physical_connection_after_adds_to_the_reading(run):
    log: list[Any] = []
    run(PhysicalConnection(log, cost=3 * MSEC, after=5 * MSEC), fast=False)
    assert log == [((8 * MSEC, 0), 42)]


def test_a_reading_never_lands_before_the_next_microstep(run):
    """A reaction that takes no time: the reading is the tag's own time, so (0, 1)."""
    log: list[Any] = []
    with pytest.raises(Exception, match="Logical time should have been greater than zero"):
        run(PhysicalConnection(log, cost=0), fast=False)
    assert log == [((0, 1), 42)]


class Foo(Reactor):
    """LF's Foo (``reaction(inp) -> out``), counting to 3; ``start`` also sends 1 at startup."""

    def __init__(self, name: str, parent: Reactor, log: list[Any], start: bool) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.out = self.output("out")
        if start:
            self.reaction(lambda: self.out.set(1), triggers=[self.startup], effects=[self.out])
        self.reaction(self.react, triggers=[self.inp], effects=[self.out])

    def react(self) -> None:
        self.log.append((self.name, self.tag, self.inp.value))
        self.elapse(1 * MSEC)
        if self.inp.value < 3:
            self.out.set(self.inp.value + 1)


class PhysicalConnectionCycle(Reactor):
    def __init__(self, log: list[Any], physical: bool = True) -> None:
        super().__init__("main")
        self.a = Foo("a", self, log, start=True)
        self.b = Foo("b", self, log, start=False)
        self.connect(self.a.out, self.b.inp, physical=physical)
        self.connect(self.b.out, self.a.inp)


def test_physical_connection_cycle(run):
    log: list[Any] = []
    run(PhysicalConnectionCycle(log), fast=False)
    # b answers a at once (zero delay); a's answers cross ~> at the physical time they leave.
    assert log == [
        ("b", (0, 1), 1),
        ("a", (0, 1), 2),
        ("b", (2 * MSEC, 0), 3),
    ]
    with pytest.raises(CycleError):
        run(PhysicalConnectionCycle([], physical=False))


class Reads(Boundary):
    """The direct boundary, noting every clock reading: reason, tag, running reaction."""

    def __init__(self) -> None:
        super().__init__()
        self.reads: list[tuple[str, Any, Any]] = []

    def read_clock(self, reason: str) -> int:
        r = self.env.current_reaction
        self.reads.append((reason, self.env.tag, r.fqn if r is not None else ""))
        return super().read_clock(reason)


class Writer(Reactor):
    """Writes twice at each of two microsteps of one time."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.again = self.logical_action("again")
        self.reaction(
            self.send, triggers=[self.startup, self.again], effects=[self.out, self.again]
        )

    def send(self) -> None:
        self.out.set("first")
        self.out.set(f"last at {self.tag.microstep}")
        if self.tag.microstep == 0:
            self.again.schedule(0)


class Burst(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.w = Writer("w", self)
        self.r = Destination("r", self, log)
        self.connect(self.w.out, self.r.inp, physical=True, after=5 * MSEC)


def test_one_reading_per_tag_last_write_wins_and_microsteps_bump():
    log: list[Any] = []
    boundary = Reads()
    Environment(Burst(log), fast=False, clock=SimulatedClock(), boundary=boundary).run()
    # Both tags read physical time 0: the second delivery bumps to the next microstep.
    assert log == [((5 * MSEC, 0), "last at 0"), ((5 * MSEC, 1), "last at 1")]
    assert boundary.reads == [
        ("physical_connection", (0, 0), ""),
        ("physical_connection", (0, 1), ""),
    ]
