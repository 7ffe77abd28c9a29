"""LF's basic Python test programs, re-expressed (part 2: delays, time, inheritance):
DelayArrayWithAfter, DelayString, DelayStruct, DelayStructWithAfter,
DelayStructWithAfterOverlapped, DoubleInvocation, DoubleTrigger, GenDelayTest, GetMicroStep,
GetTime, HelloWorld, IdentifierLength, InheritanceAction, LastTimeDefer,
ManualDelayedReaction.
"""

from __future__ import annotations

from typing import Any

import pytest

from replaykit.reactor import MSEC, SEC, Reactor
from tests.semantics.lf import check

Log = list[Any]


class Hello:
    """LF's include/hello.py."""

    def __init__(self, name: str = "", value: int = 0) -> None:
        self.name = name
        self.value = value


class Receive(Reactor):
    """A sink logging (logical time, value) with an optional check of each value."""

    def __init__(self, name: str, parent: Reactor, log: Log, expect: Any = None) -> None:
        super().__init__(name, parent)
        self.log, self.expect = log, expect
        self.n = 0
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(lambda: check(self.n > 0, "received no data"), triggers=[self.shutdown])

    def receive(self) -> None:
        self.n += 1
        self.log.append((self.logical_time(), self.inp.value))
        if self.expect is not None:
            expected = self.expect(self.n)
            check(self.inp.value == expected, f"Expected {expected}")


def test_delay_array_with_after(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.iteration = 1
            self.out = self.output("out")
            t = self.timer("t", 0, SEC)
            self.reaction(self.send, triggers=[t], effects=[self.out])

        def send(self) -> None:
            self.out.set([x * self.iteration for x in [1, 2, 3]])
            self.iteration += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.p = Receive("p", self, log, lambda n: [x * n for x in [1, 2, 3]])
            self.connect(self.s.out, self.p.inp, after=1500 * MSEC)

    run(Main(), timeout=5 * SEC)
    assert log == [(1500 * MSEC + n * SEC, [x * (n + 1) for x in (1, 2, 3)]) for n in range(4)]


class DelayWithAction(Reactor):
    """DelayString2 / DelayPointer: a logical action carries the input 100 ms on."""

    def __init__(self, name: str, parent: Reactor, delay: int = 100 * MSEC) -> None:
        super().__init__(name, parent)
        self.delay = delay
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.a = self.logical_action("a")
        self.reaction(lambda: self.out.set(self.a.value), triggers=[self.a], effects=[self.out])
        self.reaction(
            lambda: self.a.schedule(self.delay, self.inp.value),
            triggers=[self.inp],
            effects=[self.a],
        )


def test_delay_string(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.d = DelayWithAction("d", self)
            self.t = Receive("t", self, log, lambda n: "Hello")
            self.connect(self.d.out, self.t.inp)
            self.reaction(
                lambda: self.d.inp.set("Hello"), triggers=[self.startup], effects=[self.d.inp]
            )

    run(Main())
    assert log == [(100 * MSEC, "Hello")]


@pytest.mark.parametrize("program", ["DelayStruct", "DelayStructWithAfter"])
def test_delay_struct(run, program):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(
                lambda: self.out.set(Hello("Earth", 42)),
                triggers=[self.startup],
                effects=[self.out],
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.p = Receive("p", self, log)
            if program == "DelayStruct":
                self.d = DelayWithAction("d", self)
                self.connect(self.s.out, self.d.inp)
                self.connect(self.d.out, self.p.inp)
            else:
                self.connect(self.s.out, self.p.inp, after=100 * MSEC)

    run(Main())
    [(when, value)] = log
    assert (when, value.name, value.value) == (100 * MSEC, "Earth", 42)


def test_delay_struct_with_after_overlapped(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.s = 0
            self.out = self.output("out")
            t = self.timer("t", 0, SEC)
            self.reaction(self.send, triggers=[t], effects=[self.out])

        def send(self) -> None:
            self.s += 1
            self.out.set(Hello("Earth", 42 * self.s))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.p = Receive("p", self, log)
            self.connect(self.s.out, self.p.inp, after=1500 * MSEC)

    run(Main(), timeout=5 * SEC)
    assert [(t, v.value) for t, v in log] == [
        (1500 * MSEC + n * SEC, 42 * (n + 1)) for n in range(4)
    ]


def test_double_invocation(run):
    log: Log = []

    class Ball(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.p = 200
            self.position = self.output("position")
            self.velocity = self.output("velocity")
            trigger = self.timer("trigger", 0, SEC)
            self.reaction(self.move, triggers=[trigger], effects=[self.position, self.velocity])

        def move(self) -> None:
            self.position.set(self.p)
            self.velocity.set(-1)
            self.p -= 1

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.previous = -1
            self.velocity = self.input("velocity")
            self.position = self.input("position")
            self.reaction(lambda: None, triggers=[self.startup])
            self.reaction(self.show, triggers=[self.position, self.velocity])

        def show(self) -> None:
            log.append((self.name, self.logical_time(), self.position.value))
            check(self.position.value != self.previous, "Multiple firings at the same time!")
            self.previous = self.position.value

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.b1 = Ball("b1", self)
            self.p = Print("p", self)
            self.plot = Print("plot", self)
            for printer in (self.p, self.plot):
                self.connect(self.b1.position, printer.position)
                self.connect(self.b1.velocity, printer.velocity)

    run(Main(), timeout=5 * SEC)
    # Two triggers present at each tag: each Print reacts once per tag.
    assert log == [(n, t * SEC, 200 - t) for t in range(6) for n in ("p", "plot")]


def test_double_trigger(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = 0
            t1, t2 = self.timer("t1"), self.timer("t2")
            self.reaction(self.once, triggers=[t1, t2])
            self.reaction(
                lambda: check(self.s == 1, "Reaction was never triggered."),
                triggers=[self.shutdown],
            )

        def once(self) -> None:
            self.s += 1
            check(self.s <= 1, "Reaction got triggered twice.")

    main = Main()
    run(main, timeout=1 * SEC)
    assert main.s == 1


def test_gen_delay(run):
    """GenDelayTest: lib/GenDelay's Source -> Sink after 10 ms."""
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(lambda: self.out.set(42), triggers=[self.startup], effects=[self.out])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source = Source("source", self)
            self.sink = Receive("sink", self, log)
            self.connect(self.source.out, self.sink.inp, after=10 * MSEC)

    run(Main())
    assert log == [(10 * MSEC, 42)]


def test_get_micro_step(run):
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = 1
            self.l = self.logical_action("l")
            self.reaction(lambda: self.l.schedule(0), triggers=[self.startup], effects=[self.l])
            self.reaction(self.step, triggers=[self.l], effects=[self.l])

        def step(self) -> None:
            microstep = self.tag.microstep
            check(microstep == self.s, f"expected microstep {self.s}, got {microstep}")
            seen.append(microstep)
            self.s += 1
            if self.s < 10:
                self.l.schedule(0)

    run(Main(), fast=False)
    assert seen == list(range(1, 10))


def test_get_time(run):
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            t = self.timer("t", 0, SEC)
            self.reaction(self.show, triggers=[t])

        def show(self) -> None:
            logical, physical = self.logical_time(), self.physical_time()
            check(physical >= logical, "physical time behind logical time")
            seen.append((logical, physical - logical))

    run(Main(), timeout=2 * SEC, fast=False)
    assert seen == [(0, 0), (SEC, 0), (2 * SEC, 0)]  # lag 0: the reactions take no time


def test_hello_world(run):
    class HelloWorld2(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.success = False
            self.reaction(lambda: setattr(self, "success", True), triggers=[self.startup])
            self.reaction(
                lambda: check(self.success, "startup reaction not executed."),
                triggers=[self.shutdown],
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = HelloWorld2("a", self)

    main = Main()
    run(main)
    assert main.a.success


def test_identifier_length(run):
    log: Log = []
    long_source = "a_really_long_name_for_a_source_instance"
    long_test = "another_really_long_name_for_a_test_instance"

    class ALongSource(Reactor):
        def __init__(self, name: str, parent: Reactor, period: int = 2 * SEC) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.y = self.output("y")
            t = self.timer("t", SEC, period)
            self.reaction(self.send, triggers=[t], effects=[self.y])

        def send(self) -> None:
            self.count += 1
            self.y.set(self.count)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            source = ALongSource(long_source, self)
            sink = Receive(long_test, self, log, lambda n: n)
            self.connect(source.y, sink.inp)

    env = run(Main(), timeout=10 * SEC)
    assert log == [((1 + 2 * n) * SEC, n + 1) for n in range(5)]
    assert f"main.{long_source}.send" in [r.fqn for r in env.reactions]


def test_inheritance_action(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.foo = self.logical_action("foo")
            self.y = self.output("y")
            self.reaction(lambda: self.y.set(self.foo.value), triggers=[self.foo], effects=[self.y])

    class SourceExtended(Source):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.reaction(
                lambda: self.foo.schedule(0, 42), triggers=[self.startup], effects=[self.foo]
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SourceExtended("s", self)
            self.d = Receive("d", self, log, lambda n: 42)
            self.connect(self.s.y, self.d.inp)

    run(Main())
    assert log == [(0, 42)]


def test_last_time_defer(run):
    log: Log = []
    never = -(2**63)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c, self.c2, self.last = 0, 0, never
            t = self.timer("t", 0, 100 * MSEC)
            self.a = self.logical_action("a", 1 * MSEC, 300 * MSEC)
            self.reaction(self.tick, triggers=[t], effects=[self.a])
            self.reaction(self.act, triggers=[self.a])

        def tick(self) -> None:
            self.a.schedule(0, self.c)
            self.c += 1

        def act(self) -> None:
            now = self.tag
            check(now.time >= self.last + 300 * MSEC, "Minimum spacing of 300ms was violated.")
            check(self.a.value == self.c2, f"Expected value {self.c2}")
            log.append((now, self.a.value))
            self.c2 += 1
            self.last = now.time

    run(Main(), timeout=1 * SEC)
    assert log == [((t * MSEC, 0), n) for n, t in enumerate((1, 301, 601, 901))]


def test_manual_delayed_reaction(run):
    log: Log = []

    class GeneratedDelay(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.y_state = 0
            self.y_in = self.input("y_in")
            self.y_out = self.output("y_out")
            self.act = self.physical_action("act", 0)
            self.reaction(self.hold, triggers=[self.y_in], effects=[self.act])
            self.reaction(
                lambda: self.y_out.set(self.y_state), triggers=[self.act], effects=[self.y_out]
            )

        def hold(self) -> None:
            self.y_state = self.y_in.value
            self.act.schedule(100 * MSEC)

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            t = self.timer("t")
            self.reaction(lambda: self.out.set(1), triggers=[t], effects=[self.out])

    class Sink(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.s_in = self.input("s_in")
            self.reaction(
                self.receive, triggers=[self.s_in], deadline=200 * MSEC, handler=lambda: None
            )

        def receive(self) -> None:
            log.append((self.tag, self.s_in.value, self.lag()))
            check(self.logical_time() >= 100 * MSEC, "Expected at least 100 ms")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source = Source("source", self)
            self.sink = Sink("sink", self)
            self.g = GeneratedDelay("g", self)
            self.connect(self.source.out, self.g.y_in)
            self.connect(self.g.y_out, self.sink.s_in)

    run(Main(), fast=False)
    assert log == [((100 * MSEC, 0), 1, 0)]
