"""Ports: presence, persistent values, last write wins, fan-out (LF: PersistentInputs,
Microsteps, DoublePort, Gain with multiple destinations).

``is_present`` holds only at the tag a port was set; ``value`` keeps the last value (None
before the first) when absent.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor


class Source(Reactor):
    """LF PersistentInputs' Source: 1, 2, 3 ... at 100 ms, then every 200 ms."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.count = 1
        self.out = self.output("out")
        self.t = self.timer("t", 100 * MSEC, 200 * MSEC)
        self.reaction(self.emit, triggers=[self.t], effects=[self.out])

    def emit(self) -> None:
        self.out.set(self.count)
        self.count += 1


class Sink(Reactor):
    """Reads its input every 100 ms without being triggered by it."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.t = self.timer("t", 0, 100 * MSEC)
        self.reaction(self.sample, triggers=[self.t], sources=[self.inp])

    def sample(self) -> None:
        self.log.append((self.tag, self.inp.is_present, self.inp.value))


class PersistentInputs(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.source = Source("source", self)
        self.sink = Sink("sink", self, log)
        self.connect(self.source.out, self.sink.inp)


def test_persistent_inputs(run):
    log: list[Any] = []
    run(PersistentInputs(log), timeout=400 * MSEC)
    assert log == [
        ((0, 0), False, None),
        ((100 * MSEC, 0), True, 1),
        ((200 * MSEC, 0), False, 1),
        ((300 * MSEC, 0), True, 2),
        ((400 * MSEC, 0), False, 2),
    ]


class Destination(Reactor):
    """LF Microsteps' Destination: exactly one of two inputs is present each time."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.y = self.input("y")
        self.reaction(self.react, triggers=[self.x, self.y])

    def react(self) -> None:
        self.log.append((self.tag, self.x.is_present, self.y.is_present))


class Microsteps(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.start = self.timer("start")
        self.repeat = self.logical_action("repeat")
        self.d = Destination("d", self, log)
        self.reaction(self.first, triggers=[self.start], effects=[self.d.x, self.repeat])
        self.reaction(self.second, triggers=[self.repeat], effects=[self.d.y])

    def first(self) -> None:
        self.d.x.set(1)
        self.repeat.schedule(0)

    def second(self) -> None:
        self.d.y.set(1)


def test_microsteps_separate_presence(run):
    log: list[Any] = []
    run(Microsteps(log))
    assert log == [((0, 0), True, False), ((0, 1), False, True)]


class CountMicrostep(Reactor):
    """LF DoublePort's CountMicrostep: sends through a zero-delay action."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.count = 1
        self.out = self.output("out")
        self.act = self.logical_action("act")
        self.t = self.timer("t", 0, SEC)
        self.reaction(self.tick, triggers=[self.t], effects=[self.act])
        self.reaction(self.send, triggers=[self.act], effects=[self.out])

    def tick(self) -> None:
        self.act.schedule(0, self.count)
        self.count += 1

    def send(self) -> None:
        self.out.set(self.act.value)


class Count(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.count = 1
        self.out = self.output("out")
        self.t = self.timer("t", 0, SEC)
        self.reaction(self.tick, triggers=[self.t], effects=[self.out])

    def tick(self) -> None:
        self.out.set(self.count)
        self.count += 1


class Print(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.inp2 = self.input("inp2")
        self.reaction(self.show, triggers=[self.inp, self.inp2])

    def show(self) -> None:
        present = [p.name for p in (self.inp, self.inp2) if p.is_present]
        self.log.append((self.tag, present, self.inp.value, self.inp2.value))


class DoublePort(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.c = Count("c", self)
        self.cm = CountMicrostep("cm", self)
        self.p = Print("p", self, log)
        self.connect(self.c.out, self.p.inp)
        self.connect(self.cm.out, self.p.inp2)


def test_double_port_never_simultaneous(run):
    log: list[Any] = []
    run(DoublePort(log), timeout=900 * MSEC)
    assert log == [((0, 0), ["inp"], 1, None), ((0, 1), ["inp2"], 1, 1)]


class TwoWriters(Reactor):
    """Two reactions of one reactor write one output at one tag: the last write wins."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.t = self.timer("t", 0, SEC)
        self.reaction(self.first, triggers=[self.t], effects=[self.out])
        self.reaction(self.second, triggers=[self.t], effects=[self.out])

    def first(self) -> None:
        self.out.set("first")
        self.out.set("overwritten")

    def second(self) -> None:
        if self.tag.time == 0:
            self.out.set("second")


class Reader(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.read, triggers=[self.inp])

    def read(self) -> None:
        self.log.append((self.fqn, self.tag, self.inp.value))


class FanOut(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.w = TwoWriters("w", self)
        self.readers = [Reader(f"r{i}", self, log) for i in range(3)]
        self.connect(self.w.out, [r.inp for r in self.readers], broadcast=True)


def test_last_write_wins_and_fans_out(run, recorder):
    log: list[Any] = []
    run(FanOut(log), timeout=1 * SEC, observer=recorder)
    assert log == [
        ("main.r0", (0, 0), "second"),
        ("main.r1", (0, 0), "second"),
        ("main.r2", (0, 0), "second"),
        ("main.r0", (1 * SEC, 0), "overwritten"),
        ("main.r1", (1 * SEC, 0), "overwritten"),
        ("main.r2", (1 * SEC, 0), "overwritten"),
    ]
    # Every write is reported, in the order it happened.
    assert recorder.writes == [
        ((0, 0), "main.w.out", "first"),
        ((0, 0), "main.w.out", "overwritten"),
        ((0, 0), "main.w.out", "second"),
        ((1 * SEC, 0), "main.w.out", "first"),
        ((1 * SEC, 0), "main.w.out", "overwritten"),
    ]


class Once(Reactor):
    """Writes its output once, at startup."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.reaction(self.write, triggers=[self.startup], effects=[self.out])

    def write(self) -> None:
        self.out.set(7)


class Looking(Reactor):
    """Logs its input's presence and value at startup and one microstep later."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.a = self.logical_action("a")
        self.reaction(lambda: self.a.schedule(0), triggers=[self.startup], effects=[self.a])
        self.reaction(self.look, triggers=[self.startup, self.a], sources=[self.inp])

    def look(self) -> None:
        self.log.append((self.tag, self.inp.is_present, self.inp.value))


class Watcher(Reactor):
    """Presence of a child's output and of the input it fans out to, at two tags."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.w = Once("w", self)
        self.r = Looking("r", self, log)
        self.connect(self.w.out, self.r.inp)
        self.a = self.logical_action("a")
        self.reaction(self.first, triggers=[self.startup], sources=[self.w.out], effects=[self.a])
        self.reaction(self.look, triggers=[self.startup, self.a], sources=[self.w.out])

    def first(self) -> None:
        self.a.schedule(0)

    def look(self) -> None:
        self.log.append((self.tag, self.w.out.is_present, self.w.out.value))


def test_presence_is_per_tag_and_value_persists(run):
    log: list[Any] = []
    run(Watcher(log))
    assert log == [
        ((0, 0), True, 7),
        ((0, 0), True, 7),
        ((0, 1), False, 7),
        ((0, 1), False, 7),
    ]
