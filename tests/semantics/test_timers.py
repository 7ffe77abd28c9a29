"""Timers and startup (LF: Composition, TimeLimit, DoubleReaction, StartupOutFromInside).

A timer (offset, period) is first present at start + offset, then every period; at offset 0
it is simultaneous with startup. Period 0 fires once.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, USEC, Reactor


class Clock(Reactor):
    """LF's Clock: counts its timer's firings on ``y``."""

    def __init__(self, name: str, parent: Reactor, offset: int = 0, period: int = SEC) -> None:
        super().__init__(name, parent)
        self.count = 0
        self.y = self.output("y")
        self.t = self.timer("t", offset, period)
        self.reaction(self.tick, triggers=[self.t], effects=[self.y])

    def tick(self) -> None:
        self.count += 1
        self.y.set(self.count)


class Recorder(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.reaction(self.receive, triggers=[self.x])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        self.log.append((self.tag, self.x.value))

    def stop(self) -> None:
        self.log.append((self.tag, "shutdown"))


class Composition(Reactor):
    """LF Composition: timer(1 s, 2 s) with a 10 s timeout."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.s = Clock("s", self, offset=1 * SEC, period=2 * SEC)
        self.d = Recorder("d", self, log)
        self.connect(self.s.y, self.d.x)


def test_timer_offset_and_period(run):
    log: list[Any] = []
    run(Composition(log), timeout=10 * SEC)
    assert log == [
        ((1 * SEC, 0), 1),
        ((3 * SEC, 0), 2),
        ((5 * SEC, 0), 3),
        ((7 * SEC, 0), 4),
        ((9 * SEC, 0), 5),
        ((10 * SEC, 0), "shutdown"),
    ]


class TimeLimit(Reactor):
    """LF TimeLimit: a one-shot timer at 10 s requests stop; shutdown at (10 s, 1)."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.stopper = self.timer("stop", 10 * SEC)
        self.c = Clock("c", self)
        self.d = Recorder("d", self, log)
        self.connect(self.c.y, self.d.x)
        self.reaction(self.stop, triggers=[self.stopper])

    def stop(self) -> None:
        self.request_stop()


def test_time_limit(run):
    log: list[Any] = []
    run(TimeLimit(log))
    assert log == [*(((n * SEC, 0), n + 1) for n in range(11)), ((10 * SEC, 1), "shutdown")]


class WithStartup(Reactor):
    """A timer with offset 0 is present at the start tag together with startup."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 0, 250 * MSEC)
        self.once = self.timer("once", 300 * MSEC)
        self.reaction(self.both, triggers=[self.startup, self.t, self.once])

    def both(self) -> None:
        self.log.append(
            (self.tag, self.startup.is_present, self.t.is_present, self.once.is_present)
        )


def test_offset_zero_is_simultaneous_with_startup_and_period_zero_fires_once(run):
    log: list[Any] = []
    run(WithStartup(log), timeout=600 * MSEC)
    assert log == [
        ((0, 0), True, True, False),
        ((250 * MSEC, 0), False, True, False),
        ((300 * MSEC, 0), False, False, True),
        ((500 * MSEC, 0), False, True, False),
    ]


class Destination(Reactor):
    """LF DoubleReaction: one reaction with two triggers runs once per tag."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.w = self.input("w")
        self.reaction(self.sum, triggers=[self.x, self.w])

    def sum(self) -> None:
        total = (self.x.value if self.x.is_present else 0) + (
            self.w.value if self.w.is_present else 0
        )
        self.log.append((self.tag, total))


class DoubleReaction(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.c1 = Clock("c1", self)
        self.c2 = Clock("c2", self)
        self.d = Destination("d", self, log)
        self.connect(self.c1.y, self.d.x)
        self.connect(self.c2.y, self.d.w)


def test_two_timers_one_reaction_once_per_tag(run):
    log: list[Any] = []
    run(DoubleReaction(log), timeout=10 * SEC)
    assert log == [((n * SEC, 0), 2 * (n + 1)) for n in range(11)]


class Bar(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.reaction(self.start, triggers=[self.startup], effects=[self.out])

    def start(self) -> None:
        self.out.set(42)


class StartupOutFromInside(Reactor):
    """LF StartupOutFromInside: the container's startup reaction reads its child's output."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.bar = Bar("bar", self)
        self.reaction(self.start, triggers=[self.startup], sources=[self.bar.out])

    def start(self) -> None:
        self.log.append((self.tag, self.bar.out.value, self.bar.out.is_present))


def test_startup_output_from_inside(run):
    log: list[Any] = []
    run(StartupOutFromInside(log))
    # The child's startup reaction writes bar.out, so it runs first (a lower level).
    assert log == [((0, 0), 42, True)]


class Fine(Reactor):
    """Timer arithmetic at nanosecond resolution: 1.5 us offset, 2.5 ms period."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 1500, 2500 * USEC)
        self.reaction(self.tick, triggers=[self.t])

    def tick(self) -> None:
        self.log.append(self.tag.time)


def test_timer_nanosecond_resolution(run):
    log: list[Any] = []
    run(Fine(log), timeout=6 * MSEC)
    assert log == [1_500, 2_501_500, 5_001_500]
