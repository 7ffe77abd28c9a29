"""LF's basic Python test programs, re-expressed (part 4: preambles, inheritance, loops,
physical time): Preamble, PreambleFileLevel, PreambleInherited, ReadOutputOfContainedReactor,
RepeatedInheritance, RequestStop, SelfLoop, SendsPointerTest, SetArray, SetToken,
SimpleDeadline, SlowingClockPhysical, Stride, StructAsState, StructAsTypeDirect,
SubclassesAndStartup, TagString.

A preamble is Python code (module level or class level); a method from a reactor preamble
is a method. SubclassesAndStartup's parameter ``name`` is called ``label`` here: ``name`` is
a reactor's instance name (an LF front-end renames such a parameter).
"""

from __future__ import annotations

import ctypes
import platform
from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor
from tests.semantics.lf import check
from tests.semantics.test_lf_basic import Count

Log = list[Any]
FOO = 2  # PreambleFileLevel's file-level preamble


class Received(Reactor):
    def __init__(self, name: str, parent: Reactor, log: Log) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(lambda: log.append((self.tag, self.inp.value)), triggers=[self.inp])


class SetsAtStartup(Reactor):
    def __init__(self, name: str, parent: Reactor, make: Any) -> None:
        super().__init__(name, parent)
        self.make = make
        self.out = self.output("out")
        self.reaction(
            lambda: self.out.set(self.make()), triggers=[self.startup], effects=[self.out]
        )


def test_preamble(run):
    printed: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            t = self.timer("t")
            self.reaction(self.show, triggers=[t])

        def add_42(self, i: int) -> int:
            return i + 42

        def show(self) -> None:
            printed.append((int("42"), self.add_42(42), platform.system() != ""))

    run(Main(), timeout=2 * SEC)
    assert printed == [(42, 84, True)]


def test_preamble_file_level(run):
    printed: Log = []

    class FileLevelPreamble(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.reaction(lambda: printed.append(FOO), triggers=[self.startup])

    class B(FileLevelPreamble):
        pass

    class C(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.b = B("b", self)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c = C("c", self)

    run(Main())
    assert printed == [2]


def test_preamble_inherited(run):
    printed: Log = []

    class Base(Reactor):
        def initiation(self) -> None:
            printed.append("Hello World")

    class Extended(Base):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.reaction(self.initiation, triggers=[self.startup])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.e = Extended("e", self)

    run(Main())
    assert printed == ["Hello World"]


def test_read_output_of_contained_reactor(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = 0
            c = self.c = SetsAtStartup("c", self, lambda: 42)
            self.reaction(self.seen, triggers=[self.startup], sources=[c.out])
            self.reaction(self.seen, triggers=[c.out])
            self.reaction(self.seen, triggers=[self.startup, c.out])
            self.reaction(
                lambda: check(self.count == 3, "One of the reactions failed to trigger."),
                triggers=[self.shutdown],
            )

        def seen(self) -> None:
            check(self.c.out.value == 42, "Expected 42!")
            self.count += 1

    main = Main()
    run(main)
    assert main.count == 3


def test_repeated_inheritance(run):
    """A diamond (A extends B, C; both extend D): D's input appears once."""

    class TestCount(Reactor):
        def __init__(self, name: str, parent: Reactor, start: int, stride: int, num_inputs: int):
            super().__init__(name, parent)
            self.count, self.stride, self.num_inputs, self.received = start, stride, num_inputs, 0
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])
            self.reaction(
                lambda: check(self.received == self.num_inputs, "wrong number of inputs"),
                triggers=[self.shutdown],
            )

        def receive(self) -> None:
            check(self.inp.value == self.count, f"Expected {self.count}.")
            self.count += self.stride
            self.received += 1

    class D(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            if not hasattr(self, "d"):
                self.d = self.input("d")

    class C(D):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.c = self.input("c")

    class B(D):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.b = self.input("b")

    class A(B, C):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.a = self.input("a")
            self.out = self.output("out")
            self.reaction(
                lambda: self.out.set(self.a.value + self.b.value + self.c.value + self.d.value),
                triggers=[self.a, self.b, self.c, self.d],
                effects=[self.out],
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c = Count("c", self)
            self.a = A("a", self)
            self.t = TestCount("t", self, start=4, stride=4, num_inputs=6)
            self.connect(self.c.out, [self.a.a, self.a.b, self.a.c, self.a.d], broadcast=True)
            self.connect(self.a.out, self.t.inp)

    main = Main()
    run(main, timeout=5 * SEC)
    assert main.t.received == 6


def test_request_stop_at_shutdown_has_no_effect(run):
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.reaction(self.stop, triggers=[self.shutdown])

        def stop(self) -> None:
            seen.append(self.tag)
            self.request_stop()

    env = run(Main())
    assert seen == [(0, 1)] and env.tag == (0, 1)


def test_self_loop(run):
    seen: Log = []

    class Self(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.expected = 43
            self.x = self.input("x")
            self.y = self.output("y")
            self.a = self.logical_action("a")
            self.reaction(lambda: self.y.set(self.a.value + 1), triggers=[self.a], effects=[self.y])
            self.reaction(self.react, triggers=[self.x], effects=[self.a])
            self.reaction(lambda: self.a.schedule(0, 42), triggers=[self.startup], effects=[self.a])
            self.reaction(
                lambda: check(self.expected > 43, "Received no data."), triggers=[self.shutdown]
            )

        def react(self) -> None:
            seen.append((self.tag, self.x.value))
            check(self.x.value == self.expected, f"Expected {self.expected}.")
            self.expected += 1
            self.a.schedule(100 * MSEC, self.x.value)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.u = Self("u", self)
            self.connect(self.u.y, self.u.x)

    run(Main(), timeout=1 * SEC)
    assert seen == [((0, 1), 43)] + [((k * 100 * MSEC, 0), 43 + k) for k in range(1, 11)]


def test_sends_pointer(run):
    seen: Log = []

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor, expected: int = 42) -> None:
            super().__init__(name, parent)
            self.expected = expected
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])

        def receive(self) -> None:
            seen.append(self.inp.value._obj.value)
            check(self.inp.value._obj.value == self.expected, "Expected 42")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SetsAtStartup("s", self, lambda: ctypes.byref(ctypes.c_int(42)))
            self.p = Print("p", self)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    assert seen == [42]


def test_set_array(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SetsAtStartup("s", self, lambda: [0, 1, 2])
            self.p = Received("p", self, log)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    assert log == [((0, 0), [0, 1, 2])]


def test_set_token(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.a = self.logical_action("a")
            self.reaction(
                lambda: self.a.schedule(200 * MSEC, 42), triggers=[self.startup], effects=[self.a]
            )
            self.reaction(lambda: self.out.set(self.a.value), triggers=[self.a], effects=[self.out])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.p = Received("p", self, log)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    assert log == [((200 * MSEC, 0), 42)]


def test_simple_deadline(run):
    log: Log = []

    class Deadline(Reactor):
        def __init__(self, name: str, parent: Reactor, threshold: int = 100 * MSEC) -> None:
            super().__init__(name, parent)
            self.x = self.input("x")
            self.violation = self.output("deadlineViolation")
            self.reaction(
                lambda: check(False, "Deadline violation was not detected!"),
                triggers=[self.x],
                effects=[self.violation],
                deadline=threshold,
                handler=lambda: self.violation.set(True),
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            start = self.timer("start")
            self.d = Deadline("d", self, threshold=10 * MSEC)
            self.p = Received("p", self, log)
            self.connect(self.d.violation, self.p.inp)
            self.reaction(self.send, triggers=[start], effects=[self.d.x])

        def send(self) -> None:
            self.elapse(20 * MSEC)  # LF: time.sleep(0.02)
            self.d.x.set(42)

    run(Main(), fast=False)
    assert log == [((0, 0), True)]


def test_slowing_clock_physical(run):
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = self.physical_action("a", 100 * MSEC, 100 * MSEC)
            self.interval = 100 * MSEC
            self.expected_time = 100 * MSEC
            self.reaction(lambda: self.a.schedule(0), triggers=[self.startup], effects=[self.a])
            self.reaction(self.again, triggers=[self.a], effects=[self.a])
            self.reaction(
                lambda: check(self.expected_time >= 500 * MSEC, "next expected time too early"),
                triggers=[self.shutdown],
            )

        def again(self) -> None:
            elapsed = self.logical_time()
            seen.append(elapsed)
            check(elapsed >= self.expected_time, f"Expected at least {self.expected_time}")
            self.interval += 100 * MSEC
            self.expected_time = 100 * MSEC + self.interval
            self.a.schedule(self.interval)

    run(Main(), timeout=1500 * MSEC, fast=False)
    # Physical time is the tag's own on the simulated clock (the reactions take no time).
    assert seen == [100 * MSEC, 400 * MSEC, 800 * MSEC, 1300 * MSEC]


def test_stride(run):
    seen: Log = []

    class Stepper(Reactor):
        def __init__(self, name: str, parent: Reactor, stride: int = 1) -> None:
            super().__init__(name, parent)
            self.count, self.stride = 1, stride
            self.y = self.output("y")
            t = self.timer("t", 0, 100 * MSEC)
            self.reaction(self.send, triggers=[t], effects=[self.y])

        def send(self) -> None:
            self.y.set(self.count)
            self.count += self.stride

    class Display(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.expected = 1
            self.x = self.input("x")
            self.reaction(self.show, triggers=[self.x])

        def show(self) -> None:
            seen.append(self.x.value)
            check(self.x.value == self.expected, f"Expected {self.expected}.")
            self.expected += 2

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c = Stepper("c", self, stride=2)
            self.d = Display("d", self)
            self.connect(self.c.y, self.d.x)

    run(Main(), timeout=2 * SEC)
    assert seen == list(range(1, 42, 2))


class Hello:
    def __init__(self, name: str = "", value: int = 0) -> None:
        self.name, self.value = name, value


def test_struct_as_state(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Hello("Earth", 42)
            self.reaction(
                lambda: check(self.s.value == 42, "Expected 42."), triggers=[self.startup]
            )

    run(Main())


def test_struct_as_type_direct(run):
    log: Log = []

    def make() -> Hello:
        value = Hello()
        value.name, value.value = "Earth", 42
        return value

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SetsAtStartup("s", self, make)
            self.p = Received("p", self, log)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    [(tag, value)] = log
    assert (tag, value.name, value.value) == ((0, 0), "Earth", 42)


def test_subclasses_and_startup(run):
    printed: Log = []

    class Super(Reactor):
        def __init__(self, name: str, parent: Reactor, label: str) -> None:
            super().__init__(name, parent)
            self.label, self.count = label, 0
            self.reaction(self.started, triggers=[self.startup])
            self.reaction(
                lambda: check(self.count > 0, "No startup reaction was invoked!"),
                triggers=[self.shutdown],
            )

        def started(self) -> None:
            printed.append(f"{self.label}(Super) started")
            self.count += 1

    class Sub(Super):
        def __init__(self, name: str, parent: Reactor, label: str) -> None:
            super().__init__(name, parent, label)
            self.reaction(self.sub_started, triggers=[self.startup])

        def sub_started(self) -> None:
            printed.append(f"{self.label} started")
            check(self.count > 0, "Base class startup reaction was not invoked!")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Sub("a", self, "SubA")
            self.b = Sub("b", self, "SubB")

    run(Main())
    assert printed == ["SubA(Super) started", "SubB(Super) started", "SubA started", "SubB started"]


def test_tag_string(run):
    """TagString: LF's ``str(lf.tag())`` is ``Tag(time=..., microstep=...)``, which is the
    repr of replaykit's Tag (whose str is the shorter ``(1 ms, 2)``)."""
    seen: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = 1
            self.l = self.logical_action("l")
            self.reaction(lambda: self.l.schedule(0), triggers=[self.startup], effects=[self.l])
            self.reaction(self.show, triggers=[self.l], effects=[self.l])

        def show(self) -> None:
            text = repr(self.tag)
            check("Tag" in text and "time=" in text and "microstep=" in text, text)
            seen.append(text)
            self.s += 1
            if self.s < 10:
                self.l.schedule(0)

    run(Main(), fast=False)
    assert seen == [f"Tag(time=0, microstep={m})" for m in range(1, 10)]
