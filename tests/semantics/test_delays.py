"""Connections with ``after`` delays (LF: After, AfterZero, DelayedReaction, DelayInt).

``after d`` with d > 0 delivers at (t + d, 0); ``after 0`` at (t, m + 1). A delayed
connection carries the value the port holds when its tag ends, so of two writes the last wins.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor


class Double(Reactor):
    """LF's ``foo``: y = 2 * x."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.y = self.output("y")
        self.reaction(self.double, triggers=[self.x], effects=[self.y])

    def double(self) -> None:
        self.y.set(2 * self.x.value)


class Sink(Reactor):
    """Records ``(tag, value)`` for every input it receives."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.reaction(self.receive, triggers=[self.x])

    def receive(self) -> None:
        self.log.append((self.tag, self.x.value))


class AfterProgram(Reactor):
    """LF After / AfterZero: timer(0, 1 s) -> foo -> print, the last hop delayed."""

    def __init__(self, log: list[Any], delay: int) -> None:
        super().__init__("main")
        self.f = Double("f", self)
        self.p = Sink("p", self, log)
        self.t = self.timer("t", 0, SEC)
        self.connect(self.f.y, self.p.x, after=delay)
        self.reaction(self.send, triggers=[self.t], effects=[self.f.x])

    def send(self) -> None:
        self.f.x.set(42)


def test_after_adds_logical_delay(run):
    log: list[Any] = []
    run(AfterProgram(log, 10 * MSEC), timeout=3 * SEC)
    # The value sent at 3 s would arrive at 3.01 s, after the timeout: never delivered.
    assert log == [
        ((10 * MSEC, 0), 84),
        ((1 * SEC + 10 * MSEC, 0), 84),
        ((2 * SEC + 10 * MSEC, 0), 84),
    ]


def test_after_zero_is_next_microstep(run):
    log: list[Any] = []
    run(AfterProgram(log, 0), timeout=3 * SEC)
    # (3 s, 1) lies after the stop tag (3 s, 0), so the last send is not delivered.
    assert log == [((0, 1), 84), ((1 * SEC, 1), 84), ((2 * SEC, 1), 84)]


def test_after_is_logical_not_physical_in_real_time(run):
    """LF After runs with ``fast: false``: tags are the same as in fast mode."""
    fast: list[Any] = []
    real: list[Any] = []
    run(AfterProgram(fast, 10 * MSEC), timeout=3 * SEC)
    run(AfterProgram(real, 10 * MSEC), timeout=3 * SEC, fast=False)
    assert real == fast


class Chain(Reactor):
    """Two ``after 0`` hops in a row: microstep 2; then a positive delay resets it to 0."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.a = Double("a", self)
        self.b = Double("b", self)
        self.c = Double("c", self)
        self.p = Sink("p", self, log)
        self.q = Sink("q", self, log)
        self.connect(self.a.y, self.b.x, after=0)
        self.connect(self.b.y, self.p.x, after=0)
        self.connect(self.b.y, self.c.x, after=0)
        self.connect(self.c.y, self.q.x, after=5 * MSEC)
        self.reaction(self.start, triggers=[self.startup], effects=[self.a.x])

    def start(self) -> None:
        self.a.x.set(1)


def test_after_zero_chain_accumulates_microsteps(run):
    log: list[Any] = []
    run(Chain(log))
    # a (0,0) -> b (0,1) -> p and c (0,2) -> q after 5 ms: (5 ms, 0).
    assert log == [((0, 2), 4), ((5 * MSEC, 0), 8)]


def test_delayed_connection_carries_last_write(run):
    log: list[Any] = []

    class Writer(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(self.first, triggers=[self.startup], effects=[self.out])
            self.reaction(self.second, triggers=[self.startup], effects=[self.out])

        def first(self) -> None:
            self.out.set("first")

        def second(self) -> None:
            self.out.set("second")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.w = Writer("w", self)
            self.late = Sink("late", self, log)
            self.now = Sink("now", self, log)
            self.connect(self.w.out, self.late.x, after=100 * MSEC)
            self.connect(self.w.out, self.now.x)

    run(Main())
    # The zero-delay reader runs once, after both writes (level order), and sees the last;
    # the delayed connection delivers the value the port held when (0, 0) ended.
    assert log == [((0, 0), "second"), ((100 * MSEC, 0), "second")]


class Source(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.t = self.timer("t")
        self.reaction(self.emit, triggers=[self.t], effects=[self.out])

    def emit(self) -> None:
        self.out.set(1)


class DelayedReaction(Reactor):
    """LF DelayedReaction: source.out -> sink.inp after 100 msec."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.source = Source("source", self)
        self.sink = Sink("sink", self, log)
        self.connect(self.source.out, self.sink.x, after=100 * MSEC)


def test_delayed_reaction(run, recorder):
    log: list[Any] = []
    run(DelayedReaction(log), observer=recorder)
    assert log == [((100 * MSEC, 0), 1)]
    # Starvation: the run ends one microstep after the last tag.
    assert recorder.final == (100 * MSEC, 1)


class Wrapper(Reactor):
    """A delay across levels: a child's output leaves its container after 50 ms."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.source = Source("source", self)
        self.connect(self.source.out, self.out, after=50 * MSEC)


class AcrossLevels(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.w = Wrapper("w", self)
        self.d = Double("d", self)
        self.sink = Sink("sink", self, log)
        self.connect(self.w.out, self.d.x, after=0)
        self.connect(self.d.y, self.sink.x, after=25 * MSEC)


def test_delays_compose_across_hierarchy_levels(run):
    log: list[Any] = []
    run(AcrossLevels(log))
    # (0,0) -> 50 ms (child to container output) -> (50 ms, 1) -> 75 ms.
    assert log == [((75 * MSEC, 0), 2)]
