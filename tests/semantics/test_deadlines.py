"""Deadlines (LF: Deadline, DeadlineHandledAbove, DeadlineZero, DeadlineAnytime).

A deadline is checked lazily, when its reaction is about to run: if physical time exceeds the
tag's time plus the deadline, the handler runs instead of the body. ``check_deadline()`` in a
body runs the handler at once when violated, returns True, and the body carries on. Time is
modelled on a :class:`SimulatedClock` with declared durations (``elapse``), so every decision
below is exact.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, USEC, Reactor, SimulatedClock


class Source(Reactor):
    """LF Deadline's Source: every odd count takes 1.5 s before sending."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.count = 0
        self.y = self.output("y")
        self.t = self.timer("t", 0, 3 * SEC)
        self.reaction(self.send, triggers=[self.t], effects=[self.y])

    def send(self) -> None:
        if self.count % 2:
            self.elapse(1500 * MSEC)
        self.y.set(self.count)
        self.count += 1


class Destination(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any], deadline: int) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.reaction(self.body, triggers=[self.x], deadline=deadline, handler=self.late)

    def body(self) -> None:
        self.log.append((self.tag, "body", self.x.value))

    def late(self) -> None:
        self.log.append((self.tag, "handler", self.x.value))


class Deadline(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.s = Source("s", self)
        self.d = Destination("d", self, log, deadline=1 * SEC)
        self.connect(self.s.y, self.d.x)


def test_deadline_violated_by_a_slow_upstream_reaction(run, recorder):
    log: list[Any] = []
    run(Deadline(log), timeout=6 * SEC, fast=False, observer=recorder)
    assert log == [
        ((0, 0), "body", 0),
        ((3 * SEC, 0), "handler", 1),
        ((6 * SEC, 0), "body", 2),
    ]
    # The lag at the start of the late reaction is exactly the 1.5 s the source declared.
    assert recorder.misses == [((3 * SEC, 0), "main.d.body", 1500 * MSEC, "start")]
    assert ((3 * SEC, 0), "main.d.body", True) in recorder.starts


class WithDeadline(Reactor):
    """LF DeadlineHandledAbove's ``Deadline``: the handler produces an output."""

    def __init__(self, name: str, parent: Reactor, threshold: int) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.violation = self.output("deadline_violation")
        self.reaction(
            self.body,
            triggers=[self.x],
            effects=[self.violation],
            deadline=threshold,
            handler=self.late,
        )

    def body(self) -> None:
        self.violation.set(False)

    def late(self) -> None:
        self.violation.set(True)


class DeadlineHandledAbove(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.d = WithDeadline("d", self, 10 * MSEC)
        self.reaction(self.start, triggers=[self.startup], effects=[self.d.x])
        self.reaction(self.seen, triggers=[self.d.violation])
        self.reaction(self.stop, triggers=[self.shutdown])

    def start(self) -> None:
        self.elapse(200 * MSEC)
        self.d.x.set(42)

    def seen(self) -> None:
        self.log.append((self.tag, self.d.violation.value))

    def stop(self) -> None:
        self.log.append((self.tag, "shutdown"))


def test_deadline_handled_above(run):
    log: list[Any] = []
    run(DeadlineHandledAbove(log), fast=False)
    assert log == [((0, 0), True), ((0, 1), "shutdown")]


class Generator(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.pulse = self.output("pulse")
        self.t = self.timer("t", 0, 100 * MSEC)
        self.reaction(self.emit, triggers=[self.t], effects=[self.pulse])

    def emit(self) -> None:
        # Any real reaction takes some time; model one microsecond.
        self.elapse(1 * USEC)
        self.pulse.set(0)


class DeadlineZero(Reactor):
    def __init__(self, log: list[Any], deadline: int = 0) -> None:
        super().__init__("main")
        self.g = Generator("g", self)
        self.d = Destination("d", self, log, deadline=deadline)
        self.connect(self.g.pulse, self.d.x)


def test_zero_deadline_is_always_missed(run):
    log: list[Any] = []
    run(DeadlineZero(log), timeout=1 * SEC, fast=False)
    assert log == [((n * 100 * MSEC, 0), "handler", 0) for n in range(11)]


def test_deadline_not_missed_when_lag_equals_it(run):
    """The check is strict: lag == deadline is on time."""
    log: list[Any] = []
    run(DeadlineZero(log, deadline=1 * USEC), timeout=200 * MSEC, fast=False)
    assert log == [((n * 100 * MSEC, 0), "body", 0) for n in range(3)]


class Anytime(Reactor):
    """LF DeadlineAnytime: spin until check_deadline() reports the violation."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.i = -1
        self.spins = 0
        self.a = self.logical_action("a")
        self.reaction(
            self.spin,
            triggers=[self.startup],
            effects=[self.a],
            deadline=10 * MSEC,
            handler=self.late,
        )
        self.reaction(self.react, triggers=[self.a])
        self.reaction(self.stop, triggers=[self.shutdown])

    def spin(self) -> None:
        self.i = 0
        while not self.check_deadline():
            self.spins += 1
            self.elapse(1 * MSEC)
        self.log.append(("spun", self.spins, self.lag()))

    def late(self) -> None:
        self.log.append(("handler", self.tag))
        self.a.schedule(0)

    def react(self) -> None:
        self.i = 42
        # A reaction without a deadline can never miss one.
        self.log.append(("react", self.tag, self.check_deadline()))

    def stop(self) -> None:
        self.log.append(("shutdown", self.tag, self.i))


def test_check_deadline_anytime(run):
    log: list[Any] = []
    run(Anytime(log), fast=False)
    # Lags 0..10 ms are on time; after the 11th millisecond the check fires the handler.
    assert log == [
        ("handler", (0, 0)),
        ("spun", 11, 11 * MSEC),
        ("react", (0, 1), False),
        ("shutdown", (0, 2), 42),
    ]


class Overwrite(Reactor):
    """check_deadline() mid-body: the handler writes, then the body continues and overwrites."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.out = self.output("out")
        self.t = self.timer("t", 0, 100 * MSEC)
        self.reaction(
            self.body,
            triggers=[self.t],
            effects=[self.out],
            deadline=20 * MSEC,
            handler=self.late,
        )

    def body(self) -> None:
        self.out.set("early")
        self.elapse(30 * MSEC if self.tag.time == 0 else 10 * MSEC)
        self.log.append((self.tag, "check", self.check_deadline()))
        self.out.set("final")

    def late(self) -> None:
        self.out.set("handler")


class OverwriteMain(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.o = Overwrite("o", self, log)
        self.reaction(self.receive, triggers=[self.o.out])

    def receive(self) -> None:
        self.log.append((self.tag, "received", self.o.out.value))


def test_check_deadline_mid_reaction_then_body_overwrites(run, recorder):
    log: list[Any] = []
    run(OverwriteMain(log), timeout=100 * MSEC, fast=False, observer=recorder)
    assert log == [
        ((0, 0), "check", True),
        ((0, 0), "received", "final"),
        ((100 * MSEC, 0), "check", False),
        ((100 * MSEC, 0), "received", "final"),
    ]
    assert [w for w in recorder.writes if w[0] == (0, 0)] == [
        ((0, 0), "main.o.out", "early"),
        ((0, 0), "main.o.out", "handler"),
        ((0, 0), "main.o.out", "final"),
    ]
    assert recorder.misses == [((0, 0), "main.o.body", 30 * MSEC, "check")]


class Lazy(Reactor):
    """Deadlines are checked when a reaction starts, not when its tag starts."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t")
        for name in ("first", "slow", "third"):
            self.reaction(
                getattr(self, name),
                triggers=[self.t],
                deadline=5 * MSEC,
                handler=lambda name=name: self.log.append((name, "handler", self.lag())),
            )

    def first(self) -> None:
        self.log.append(("first", "body", self.lag()))

    def slow(self) -> None:
        self.log.append(("slow", "body", self.lag()))
        self.elapse(6 * MSEC)

    def third(self) -> None:
        self.log.append(("third", "body", self.lag()))


def test_deadline_checked_lazily_at_reaction_start(run):
    log: list[Any] = []
    run(Lazy(log), fast=False, clock=SimulatedClock())
    assert log == [
        ("first", "body", 0),
        ("slow", "body", 0),
        ("third", "handler", 6 * MSEC),
    ]
