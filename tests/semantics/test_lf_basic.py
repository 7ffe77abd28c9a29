"""LF's basic Python test programs, re-expressed (part 1: actions, after, composition,
counting): ActionIsPresentReset, ActionWithNoReaction, AfterCycles, AfterOverlapped,
ArrayAsParameter, CharLiteralInitializer, CompareTags, CompositionAfter, CompositionGain,
CompositionInheritance, CountSelf, CountTest, DanglingOutput.

Each keeps its LF checks (:func:`check`, LF's ``exit(1)``) and compares what it received with
the values those checks imply. ``lib/Count.lf`` is :class:`Count`.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor, Tag
from tests.semantics.lf import check

Log = list[Any]


class Count(Reactor):
    """lib/Count.lf: ``timer t(offset, period)`` sends 1, 2, 3, ..."""

    def __init__(self, name: str, parent: Reactor, offset: int = 0, period: int = SEC) -> None:
        super().__init__(name, parent)
        self.count = 1
        self.out = self.output("out")
        t = self.timer("t", offset, period)
        self.reaction(self.send, triggers=[t], effects=[self.out])

    def send(self) -> None:
        self.out.set(self.count)
        self.count += 1


def test_action_is_present_reset(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = self.logical_action("a")
            self.b = self.logical_action("b")
            self.reaction(lambda: self.a.schedule(MSEC), triggers=[self.startup], effects=[self.a])
            self.reaction(self.react, triggers=[self.a, self.b], effects=[self.a, self.b])

        def react(self) -> None:
            if self.a.is_present:
                self.b.schedule(2 * MSEC)
            if self.b.is_present:
                self.a.schedule(MSEC)
            log.append((self.logical_time() // MSEC, self.a.is_present, self.b.is_present))
            check(not (self.a.is_present and self.b.is_present), "Both triggers present")

    run(Main(), timeout=7 * MSEC)
    assert log == [
        (1, True, False),
        (3, False, True),
        (4, True, False),
        (6, False, True),
        (7, True, False),
    ]


def test_action_with_no_reaction(run):
    log: Log = []

    class Foo(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x = self.input("x")
            self.y = self.output("y")
            a = self.logical_action("a")
            self.reaction(
                lambda: (self.y.set(2 * self.x.value), a.schedule(500 * MSEC)),
                triggers=[self.x],
                effects=[self.y, a],
            )

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x = self.input("x")
            self.reaction(lambda: log.append((self.tag, self.x.value)), triggers=[self.x])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.f = Foo("f", self)
            self.p = Print("p", self)
            t = self.timer("t", 0, SEC)
            self.connect(self.f.y, self.p.x, after=10 * MSEC)
            self.reaction(lambda: self.f.x.set(42), triggers=[t], effects=[self.f.x])

    run(Main(), timeout=3 * SEC)
    assert log == [((n * SEC + 10 * MSEC, 0), 84) for n in range(3)]


class Work(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.inp.value), triggers=[self.inp], effects=[self.out])


class Once(Reactor):
    """A source that sets ``value`` at startup."""

    def __init__(self, name: str, parent: Reactor, value: Any = 1) -> None:
        super().__init__(name, parent)
        self.value = value
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.value), triggers=[self.startup], effects=[self.out])


def test_after_cycles(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = 0
            self.s = Once("s", self)
            self.w0 = Work("w0", self)
            self.w1 = Work("w1", self)
            self.connect(self.s.out, self.w0.inp, after=10 * MSEC)
            self.connect(self.s.out, self.w1.inp, after=20 * MSEC)
            self.reaction(lambda: self.got(self.w0.out, 10 * MSEC), triggers=[self.w0.out])
            self.reaction(lambda: self.got(self.w1.out, 20 * MSEC), triggers=[self.w1.out])
            self.reaction(
                lambda: check(self.count == 2, "Top-level reactions should have been triggered"),
                triggers=[self.shutdown],
            )

        def got(self, port: Any, when: int) -> None:
            self.count += 1
            check(self.logical_time() == when, f"Time should have been {when}.")
            check(port.value == 1, "Value should have been 1.")

    main = Main()
    run(main)
    assert main.count == 2


def test_after_overlapped(run):
    log: Log = []

    class Test(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.c = self.input("c")
            self.i = 0
            self.reaction(self.receive, triggers=[self.c])

        def receive(self) -> None:
            self.i += 1
            check(self.c.value == self.i, f"Expected {self.i} but got {self.c.value}")
            expected = 2 * SEC + SEC * (self.c.value - 1)
            check(self.logical_time() == expected, f"Expected logical time {expected}")
            log.append((self.logical_time(), self.c.value))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = Count("count", self)
            self.test = Test("test", self)
            self.connect(self.count.out, self.test.c, after=2 * SEC)

    run(Main(), timeout=5 * SEC)
    assert log == [(2 * SEC, 1), (3 * SEC, 2), (4 * SEC, 3), (5 * SEC, 4)]


def test_array_as_parameter(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor, sequence: list[int]) -> None:
            super().__init__(name, parent)
            self.sequence, self.count = sequence, 0
            self.out = self.output("out")
            self.next_ = self.logical_action("next")
            self.reaction(
                self.send, triggers=[self.startup, self.next_], effects=[self.out, self.next_]
            )

        def send(self) -> None:
            self.out.set(self.sequence[self.count])
            self.count += 1
            if self.count < len(self.sequence):
                self.next_.schedule(0)

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count, self.received = 1, 0
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])
            self.reaction(
                lambda: check(self.received > 0, "Final reactor received no data."),
                triggers=[self.shutdown],
            )

        def receive(self) -> None:
            self.received += 1
            log.append((self.tag, self.inp.value))
            check(self.inp.value == self.count, f"Expected {self.count}.")
            self.count += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self, [1, 2, 3, 4])
            self.p = Print("p", self)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    assert log == [((0, m), m + 1) for m in range(4)]


def test_char_literal_initializer(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c = "x"
            self.reaction(lambda: check(self.c == "x", "Expected 'x'"), triggers=[self.startup])

    run(Main())


def test_compare_tags(run):
    """CompareTags: tags compare as LF's do (our Tag is a named tuple)."""
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            t = self.timer("t", 0, MSEC)
            self.l = self.logical_action("l")
            self.reaction(self.first, triggers=[t], effects=[self.l])
            self.reaction(self.second, triggers=[self.l])

        def first(self) -> None:
            tag1, tag2 = self.tag, self.tag
            check(tag1 == tag2 and not tag1 != tag2, "Tags should be equal")  # noqa: SIM202
            self.l.schedule(0, tag1)

        def second(self) -> None:
            tag3, tag1 = self.tag, self.l.value
            check(tag1 < tag3 and not tag1 >= tag3, "tag1 should be lesser than tag3")
            check(tag3 > tag1 and not tag3 <= tag1, "tag3 should be greater than tag1")
            seen.append((tag1, tag3))

    run(Main(), timeout=10 * MSEC, fast=False)
    assert seen == [(Tag(n * MSEC, 0), Tag(n * MSEC, 1)) for n in range(10)]


class Source(Reactor):
    """CompositionAfter's Source: ``timer t(1 sec, period)`` counts 1, 2, ..."""

    def __init__(self, name: str, parent: Reactor, period: int = 2 * SEC) -> None:
        super().__init__(name, parent)
        self.count = 0
        self.y = self.output("y")
        self.t = self.timer("t", SEC, period)
        self.reaction(self.send, triggers=[self.t], effects=[self.y])

    def send(self) -> None:
        self.count += 1
        self.y.set(self.count)


class Receiver(Reactor):
    def __init__(self, name: str, parent: Reactor, log: Log) -> None:
        super().__init__(name, parent)
        self.log = log
        self.count = 0
        self.x = self.input("x")
        self.reaction(self.receive, triggers=[self.x])
        self.reaction(lambda: check(self.count > 0, "No data received."), triggers=[self.shutdown])

    def receive(self) -> None:
        self.count += 1
        self.log.append((self.logical_time(), self.x.value))
        check(self.x.value == self.count, f"Expected {self.count}")


def test_composition_after(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self, delay: int = 5 * SEC) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.d = Receiver("d", self, log)
            self.connect(self.s.y, self.d.x, after=delay)

    run(Main(), timeout=10 * SEC)
    assert log == [(6 * SEC, 1), (8 * SEC, 2), (10 * SEC, 3)]


def test_composition_gain(run):
    log: Log = []

    class Gain(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.gainin = self.input("gainin")
            self.y = self.output("y")
            self.reaction(
                lambda: self.y.set(self.gainin.value * 2), triggers=[self.gainin], effects=[self.y]
            )

    class Wrapper(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x = self.input("x")
            self.y = self.output("y")
            self.gain = Gain("gain", self)
            self.connect(self.x, self.gain.gainin)
            self.connect(self.gain.y, self.y)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            w = self.wrapper = Wrapper("wrapper", self)
            self.reaction(lambda: w.x.set(42), triggers=[self.startup], effects=[w.x])
            self.reaction(self.receive, triggers=[w.y])

        def receive(self) -> None:
            log.append(self.wrapper.y.value)
            check(self.wrapper.y.value == 42 * 2, "Received value should have been 84")

    run(Main())
    assert log == [84]


def test_composition_inheritance(run):
    log: Log = []

    class SourceExtended(Source):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.foo = self.input("foo")
            self.y2 = self.output("y2")
            t2 = self.timer("t2", SEC, 3 * SEC)
            self.reaction(self.send2, triggers=[t2], effects=[self.y2])

        def send(self) -> None:  # LF's Source here sends its count without counting
            self.y.set(self.count)

        def send2(self) -> None:
            self.count += 1
            self.y2.set(self.count)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SourceExtended("s", self)
            self.d = Receiver("d", self, log)
            self.connect(self.s.y2, self.d.x)

    run(Main(), timeout=10 * SEC)
    assert log == [(1 * SEC, 1), (4 * SEC, 2), (7 * SEC, 3), (10 * SEC, 4)]


def test_count_self(run):
    log: Log = []

    class CountSelf2(Reactor):
        def __init__(self, name: str, parent: Reactor, delay: int = 100 * MSEC) -> None:
            super().__init__(name, parent)
            self.delay = delay
            self.out = self.output("out")
            self.a = self.logical_action("a")
            self.reaction(self.start, triggers=[self.startup], effects=[self.a, self.out])
            self.reaction(self.again, triggers=[self.a], effects=[self.a, self.out])

        def start(self) -> None:
            self.out.set(0)
            self.a.schedule(self.delay, 1)

        def again(self) -> None:
            self.out.set(self.a.value)
            self.a.schedule(self.delay, self.a.value + 1)

    class SelfTester(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])

        def receive(self) -> None:
            log.append((self.logical_time(), self.inp.value))
            check(self.inp.value == self.count, f"Expected {self.count}.")
            self.count += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.d = CountSelf2("d", self)
            self.t = SelfTester("t", self)
            self.connect(self.d.out, self.t.inp)

    run(Main(), timeout=1 * SEC)
    assert log == [(n * 100 * MSEC, n) for n in range(11)]


def test_count_test(run):
    class CountTester(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.i = 0
            self.c = self.input("c")
            self.reaction(self.receive, triggers=[self.c])
            self.reaction(
                lambda: check(self.i == 4, f"Test should have reacted 4 times, not {self.i}"),
                triggers=[self.shutdown],
            )

        def receive(self) -> None:
            self.i += 1
            check(self.c.value == self.i, f"Expected {self.i} but got {self.c.value}")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = Count("count", self)
            self.test = CountTester("test", self)
            self.connect(self.count.out, self.test.c)

    main = Main()
    run(main, timeout=3 * SEC)
    assert main.test.i == 4


def test_dangling_output(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            t = self.timer("t")
            self.reaction(lambda: self.out.set(1), triggers=[t], effects=[self.out])

    class Gain(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.out = self.output("out")  # connected to nothing
            self.reaction(self.gain, triggers=[self.inp], effects=[self.out])

        def gain(self) -> None:
            log.append(self.inp.value)
            self.out.set(self.inp.value * 2)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source = Source("source", self)
            self.container = Gain("container", self)
            self.connect(self.source.out, self.container.inp)

    run(Main())
    assert log == [1]
