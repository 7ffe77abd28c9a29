"""LF's basic Python test programs, re-expressed (part 5: presence, unconnected ports,
imports, threads): TestForPreviousOutput, ToReactionNested, TriggerDownstreamOnlyIfPresent,
TriggerDownstreamOnlyIfPresent2, TriggerIssue, TriggerIssue2, UnconnectedInput,
UnconnectedOutput, Wcet, ArrayAsType, ArraySet, StructAsType, StructPrint, Import,
ImportRenamed, SimpleImport, ImportComposition, ImportInstanceInMode, target/AfterNoTypes,
concurrent/AsyncCallback, concurrent/AsyncCallbackNoTimer, Hello, Pipeline.

The import programs are re-expressed with the imported reactors as classes: what they test
of LF's import mechanism belongs to a front-end, what they run is here.
"""

from __future__ import annotations

import random
import threading
import time
from typing import Any

import pytest

from replaykit.reactor import MSEC, SEC, Boundary, Environment, Reactor, RealClock, SimulatedClock
from tests.semantics.lf import check
from tests.semantics.test_lf_basic import Count

Log = list[Any]


class Received(Reactor):
    def __init__(self, name: str, parent: Reactor, log: Log) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.reaction(lambda: log.append((self.tag, self.inp.value)), triggers=[self.inp])


class SetsAtStartup(Reactor):
    def __init__(self, name: str, parent: Reactor, value: Any) -> None:
        super().__init__(name, parent)
        self.value = value
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.value), triggers=[self.startup], effects=[self.out])


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_for_previous_output(seed):
    """TestForPreviousOutput: a later reaction sees an output an earlier one set (its random
    choice drawn through the boundary, seeded, so both branches are taken)."""
    log: Log = []
    branches: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(self.maybe, triggers=[self.startup], effects=[self.out])
            self.reaction(self.double, triggers=[self.startup], effects=[self.out])

        def maybe(self) -> None:
            if self.random("choice") < 0.5:
                self.out.set(21)

        def double(self) -> None:
            branches.append(self.out.is_present)
            self.out.set(2 * self.out.value if self.out.is_present else 42)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.d = Received("d", self, log)
            self.connect(self.s.out, self.d.inp)

    Environment(Main(), fast=True, clock=SimulatedClock(), boundary=Boundary(seed=seed)).run()
    assert log == [((0, 0), 42)]
    assert branches == [random.Random(seed).random() < 0.5]


def test_for_previous_output_seeds_take_both_branches():
    assert {random.Random(seed).random() < 0.5 for seed in (1, 2, 3, 4)} == {True, False}


def test_to_reaction_nested(run):
    class CountContainer(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.c1 = Count("c1", self)
            self.connect(self.c1.out, self.out)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count, self.received = 1, False
            self.s = CountContainer("s", self)
            self.reaction(self.receive, triggers=[self.s.out])
            self.reaction(
                lambda: check(self.received, "No inputs present."), triggers=[self.shutdown]
            )

        def receive(self) -> None:
            if self.s.out.is_present:
                check(self.count == self.s.out.value, f"Expected {self.count}.")
                self.received = True
            self.count += 1

    main = Main()
    run(main, timeout=5 * SEC)
    assert main.count == 7


def test_trigger_downstream_only_if_present(run):
    seen: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.a, self.b = self.output("a"), self.output("b")
            t = self.timer("t", 0, 200 * MSEC)
            self.reaction(self.send, triggers=[t], effects=[self.a, self.b])

        def send(self) -> None:  # LF's Source never counts: every tag sets a
            (self.a if self.count % 2 == 0 else self.b).set(self.count)

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.a, self.b = self.input("a"), self.input("b")
            for port in (self.a, self.b):
                self.reaction(lambda p=port: self.got(p), triggers=[port])

        def got(self, port: Any) -> None:
            check(port.is_present, f"Reaction to {port.name} triggered with all inputs absent!")
            seen.append((self.bank_index, port.name))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = self.bank("s", 2, Source)
            self.d = self.bank("d", 2, Destination)
            self.connect(self.s.a, self.d.a)
            self.connect(self.s.b, self.d.b)

    run(Main(), timeout=1 * SEC)
    assert seen == [(i, "a") for _ in range(6) for i in (0, 1)]


def test_trigger_downstream_only_if_present2(run):
    seen: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.out = self.output("out", 2)
            t = self.timer("t", 0, 200 * MSEC)
            self.reaction(self.send, triggers=[t], effects=[self.out])

        def send(self) -> None:
            if self.count % 2 == 0:
                self.count += 1
                self.out[0].set(self.count)
            else:
                self.out[1].set(self.count)

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.reaction(self.got, triggers=[self.inp])

        def got(self) -> None:
            check(self.inp.is_present, "Reaction triggered even though all inputs are absent!")
            seen.append((self.logical_time(), self.bank_index, self.inp.value))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.d = self.bank("d", 2, Destination)
            self.connect(self.s.out, self.d.inp)

    run(Main(), timeout=1 * SEC)
    assert seen == [(0, 0, 1)] + [(n * 200 * MSEC, 1, 1) for n in range(1, 6)]


def test_trigger_issue(run):
    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x, self.y = self.output("x"), self.output("y")
            self.reaction(
                lambda: self.y.set(True), triggers=[self.startup], effects=[self.x, self.y]
            )

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.got_y = False
            self.y = self.input("y")
            self.reaction(lambda: setattr(self, "got_y", True), triggers=[self.y])
            self.reaction(lambda: check(self.got_y, "No reaction to Y!"), triggers=[self.shutdown])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.ui = Source("ui", self)
            self.dlc = Destination("dlc", self)
            self.connect(self.ui.y, self.dlc.y)

    main = Main()
    run(main, timeout=1 * SEC)
    assert main.dlc.got_y


def test_trigger_issue2(run):
    class OnlySuccess(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.start = self.input("start")
            self.success, self.failure = self.output("success"), self.output("failure")
            self.reaction(
                lambda: self.success.set(True),
                triggers=[self.start],
                effects=[self.success, self.failure],
            )

    class ForwardFailure(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp, self.out = self.input("inp"), self.output("out")
            self.reaction(lambda: self.out.set(True), triggers=[self.inp], effects=[self.out])

    class Sequence(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.start = self.input("start")
            self.success, self.failure = self.output("success"), self.output("failure")
            s, f = OnlySuccess("s", self), ForwardFailure("f", self)
            self.connect(self.start, s.start)
            self.connect(s.success, self.success)
            self.connect(s.failure, f.inp)
            self.connect(f.out, self.failure)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Sequence("s", self)
            self.reaction(
                lambda: self.s.start.set(True), triggers=[self.startup], effects=[self.s.start]
            )
            self.reaction(lambda: check(False, "Failure"), triggers=[self.s.failure])

    run(Main(), timeout=1 * SEC)


def test_unconnected_input(run):
    seen: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.s = 1
            self.out = self.output("out")
            t = self.timer("t", 0, SEC)
            self.reaction(self.send, triggers=[t], effects=[self.out])

        def send(self) -> None:
            self.out.set(self.s)
            self.s += 1

    class Add(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.in1, self.in2, self.out = self.input("in1"), self.input("in2"), self.output("out")
            self.reaction(self.add, triggers=[self.in1, self.in2], effects=[self.out])

        def add(self) -> None:
            result = 0
            if self.in1.is_present:
                result += self.in1.value
            if self.in2.is_present:
                result += self.in2.value
            self.out.set(result)

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.expected = 1
            self.inp = self.input("inp")
            self.reaction(self.show, triggers=[self.inp])

        def show(self) -> None:
            seen.append(self.inp.value)
            check(self.inp.value == self.expected, f"Expected {self.expected}.")
            self.expected += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source, self.add = Source("source", self), Add("add", self)
            self.printer = Print("print", self)
            self.connect(self.source.out, self.add.in2)
            self.connect(self.add.out, self.printer.inp)

    run(Main(), timeout=5 * SEC)
    assert seen == [1, 2, 3, 4, 5, 6]


def test_unconnected_output(run):
    seen: Log = []

    class B(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp, self.out_problem = self.input("inp"), self.output("out_problem")
            self.reaction(
                lambda: self.out_problem.set(self.bank_index),
                triggers=[self.inp],
                effects=[self.out_problem],
            )

    class A(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.out1, self.out2, self.out3 = (self.output(f"out{i}") for i in (1, 2, 3))
            self.b = self.bank("b", 3, B)
            self.connect(self.inp, self.b.inp, broadcast=True)
            self.connect(self.b.out_problem, [self.out1, self.out2, self.out3])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.m = A("m", self)
            t = self.timer("t", 0, 10 * MSEC)
            self.reaction(lambda: self.m.inp.set(42), triggers=[t], effects=[self.m.inp])
            self.reaction(self.show, triggers=[self.m.out3])

        def show(self) -> None:
            seen.append(self.m.out3.value)
            check(self.m.out3.value == 2, "Expected 2.")

    run(Main(), timeout=10 * MSEC)
    assert seen == [2, 2]


def test_wcet(run):
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out1, self.out2 = self.output("out1"), self.output("out2")
            t = self.timer("t")
            self.reaction(
                lambda: (self.out1.set(5), self.out2.set(10)),
                triggers=[t],
                effects=[self.out1, self.out2],
            )

    class Work(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.in1, self.in2, self.out = self.input("in1"), self.input("in2"), self.output("out")
            self.reaction(self.work, triggers=[self.in1, self.in2], effects=[self.out])

        def work(self) -> None:
            a, b = self.in1.value, self.in2.value
            self.out.set(b * a if a > 10 else b + a)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source, self.work = Source("source", self), Work("work", self)
            self.printer = Received("print", self, log)
            self.connect(self.source.out1, self.work.in1)
            self.connect(self.source.out2, self.work.in2)
            self.connect(self.work.out, self.printer.inp)

    run(Main())
    assert log == [((0, 0), 15)]


class Hello:
    def __init__(self, name: str = "", value: int = 0) -> None:
        self.name, self.value = name, value


@pytest.mark.parametrize(
    ("program", "value"),
    [
        ("ArrayAsType", (0, 2.8, "hello")),
        ("ArraySet", [0, 1, 2]),
        ("StructAsType", "struct"),
        ("StructPrint", "struct"),
    ],
)
def test_values_of_any_type(run, program, value):
    """ArrayAsType, ArraySet, StructAsType, StructPrint: a tuple, a list, an object."""
    log: Log = []
    sent = Hello("Earth", 42) if value == "struct" else value

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = SetsAtStartup("s", self, sent)
            self.p = Received("p", self, log)
            self.connect(self.s.out, self.p.inp)

    run(Main())
    assert log == [((0, 0), sent)]
    if value == "struct":
        assert (log[0][1].name, log[0][1].value) == ("Earth", 42)


class ImportedAgain(Reactor):
    """lib/ImportedAgain.lf."""

    def __init__(self, name: str, parent: Reactor, log: Log) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.reaction(self.receive, triggers=[self.x])
        self.log = log

    def receive(self) -> None:
        self.log.append(self.x.value)
        check(self.x.value == 42, "Expected input to be 42.")


class Imported(Reactor):
    """lib/Imported.lf."""

    def __init__(self, name: str, parent: Reactor, log: Log) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.a = ImportedAgain("a", self, log)
        self.reaction(lambda: self.a.x.set(self.x.value), triggers=[self.x], effects=[self.a.x])


@pytest.mark.parametrize("program", ["Import", "ImportRenamed"])
def test_import(run, program):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            t = self.timer("t")
            self.a = Imported("a", self, log)
            if program == "ImportRenamed":
                self.b = Imported("b", self, log)
                self.c = ImportedAgain("c", self, log)
            self.reaction(lambda: self.a.x.set(42), triggers=[t], effects=[self.a.x])

    run(Main())
    assert log == [42]


def test_simple_import(run):
    class HelloWorld2(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.success = False
            self.reaction(lambda: setattr(self, "success", True), triggers=[self.startup])
            self.reaction(
                lambda: check(self.success, "startup not executed"), triggers=[self.shutdown]
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a, self.b = HelloWorld2("a", self), HelloWorld2("b", self)

    main = Main()
    run(main)
    assert main.a.success and main.b.success


def test_import_composition(run):
    """lib/ImportedComposition: x -> g1 after 10 ms, g1 -> g2 after 30 ms, g2 -> y after 15."""
    seen: Log = []

    class Gain(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x, self.y = self.input("x"), self.output("y")
            self.reaction(lambda: self.y.set(self.x.value * 2), triggers=[self.x], effects=[self.y])

    class ImportedComposition(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x, self.y = self.input("x"), self.output("y")
            g1, g2 = Gain("g1", self), Gain("g2", self)
            self.connect(self.x, g1.x, after=10 * MSEC)
            self.connect(g1.y, g2.x, after=30 * MSEC)
            self.connect(g2.y, self.y, after=15 * MSEC)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.received = False
            a = self.a = ImportedComposition("a", self)
            self.reaction(lambda: a.x.set(42), triggers=[self.startup], effects=[a.x])
            self.reaction(self.receive, triggers=[a.y])
            self.reaction(
                lambda: check(self.received, "Nothing received."), triggers=[self.shutdown]
            )

        def receive(self) -> None:
            seen.append((self.logical_time(), self.a.y.value))
            self.received = True
            check(self.logical_time() == 55 * MSEC, "Received time should have been 55 ms.")
            check(self.a.y.value == 42 * 2 * 2, "Received value should have been 168.")

    run(Main())
    assert seen == [(55 * MSEC, 168)]


def test_import_instance_in_mode(run):
    """lib/InstanceInMode: a reactor whose only child lives in its initial mode."""
    started: Log = []

    class U(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.reaction(lambda: started.append(self.fqn), triggers=[self.startup])

    class B(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.reaction(lambda: started.append(self.fqn), triggers=[self.startup])
            with self.mode("A", initial=True):
                self.u = U("u", self)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.b = B("b", self)

    run(Main())
    assert started == ["main.b", "main.b.u"]


def test_after_no_types(run):
    log: Log = []

    class Foo(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x, self.y = self.input("x"), self.output("y")
            self.reaction(lambda: self.y.set(2 * self.x.value), triggers=[self.x], effects=[self.y])

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.expected_time, self.received = 10 * MSEC, 0
            self.x = self.input("x")
            self.reaction(self.show, triggers=[self.x])
            self.reaction(lambda: check(self.received > 0, "no data"), triggers=[self.shutdown])

        def show(self) -> None:
            self.received += 1
            log.append((self.logical_time(), self.x.value))
            check(self.x.value == 84, "Expected result to be 84.")
            check(self.logical_time() == self.expected_time, "wrong logical time")
            self.expected_time += SEC

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.f, self.p = Foo("f", self), Print("p", self)
            t = self.timer("t", 0, SEC)
            self.connect(self.f.y, self.p.x, after=10 * MSEC)
            self.reaction(lambda: self.f.x.set(42), triggers=[t], effects=[self.f.x])

    run(Main(), timeout=3 * SEC, fast=False)
    assert log == [(n * SEC + 10 * MSEC, 84) for n in range(3)]


class AsyncCallback(Reactor):
    """concurrent/AsyncCallback(NoTimer): a user thread schedules a physical action twice
    after sleeping 0.1 s; its logical tags come from the real clock."""

    def __init__(self, log: Log, with_timer: bool) -> None:
        super().__init__("main")
        self.log, self.threads = log, []
        self.expected_time, self.toggle, self.i = 100 * MSEC, False, 0
        self.a = self.physical_action("a", 100 * MSEC)
        start = self.timer("t", 0, 200 * MSEC) if with_timer else self.startup
        self.reaction(self.spawn, triggers=[start], effects=[self.a])
        self.reaction(self.callback_seen, triggers=[self.a])

    def take_time(self) -> None:
        time.sleep(0.1)
        self.a.schedule(0)
        self.a.schedule(0)

    def spawn(self) -> None:
        x = threading.Thread(target=self.take_time)
        self.threads.append(x)
        x.start()

    def callback_seen(self) -> None:
        elapsed = self.logical_time()
        self.log.append(self.tag)
        self.i += 1
        check(elapsed > self.expected_time, f"Expected logical time > {self.expected_time}.")
        if self.toggle:
            self.toggle = False
            self.expected_time += 200 * MSEC
        else:
            self.toggle = True


@pytest.mark.parametrize("with_timer", [True, False], ids=["AsyncCallback", "NoTimer"])
def test_async_callback(run, with_timer):
    log: Log = []
    main = AsyncCallback(log, with_timer)
    run(main, timeout=2 * SEC, fast=False, keepalive=True, clock=RealClock())
    for thread in main.threads:
        thread.join()
    # Each callback schedules twice, each at its own reading of the real clock plus 100 ms;
    # the checks in the reaction held for every one that arrived before the timeout.
    assert log == sorted(log)
    if with_timer:
        assert len(log) >= 2
    else:
        assert len(log) == 2


class Reschedule(Reactor):
    """Hello.lf's Reschedule(period, message): a timer schedules an action 200 ms later."""

    def __init__(self, name: str, parent: Reactor, log: Log, period: int, message: str) -> None:
        super().__init__(name, parent)
        self.log, self.message = log, message
        self.count, self.previous_time = 0, 0
        t = self.timer("t", SEC, period)
        self.a = self.logical_action("a")
        self.reaction(self.tick, triggers=[t], effects=[self.a])
        self.reaction(self.act, triggers=[self.a])

    def tick(self) -> None:
        self.a.schedule(200 * MSEC)
        self.previous_time = self.logical_time()

    def act(self) -> None:
        self.count += 1
        self.log.append((self.message, self.logical_time()))
        check(self.a.value is None, "Expected a.value to be None")
        check(self.logical_time() - self.previous_time == 200 * MSEC, "Expected 200 ms")


def test_hello(run):
    log: Log = []

    class Inside(Reactor):
        def __init__(self, name: str, parent: Reactor, message: str, period: int = SEC) -> None:
            super().__init__(name, parent)
            self.third_instance = Reschedule("third_instance", self, log, period, message)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.first = Reschedule("first_instance", self, log, 4 * SEC, "first")
            self.second = Reschedule("second_instance", self, log, 2 * SEC, "second")
            self.composite = Inside("composite_instance", self, "composite")

    run(Main(), timeout=10 * SEC)
    ms200 = 200 * MSEC
    assert sorted(log, key=lambda x: (x[1], x[0])) == sorted(
        [("first", t * SEC + ms200) for t in (1, 5, 9)]
        + [("second", t * SEC + ms200) for t in (1, 3, 5, 7, 9)]
        + [("composite", t * SEC + ms200) for t in range(1, 10)],
        key=lambda x: (x[1], x[0]),
    )


def test_pipeline(run):
    """Pipeline: four stages, three of them 200 ms apart; each adds 10000."""
    log: Log = []

    class TakeTime(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp, self.out = self.input("inp"), self.output("out")
            self.reaction(self.work, triggers=[self.inp], effects=[self.out])

        def work(self) -> None:
            offset = 0
            for _ in range(10000):
                offset += 1
            self.out.set(self.inp.value + offset)

    class Print(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count, self.received = 0, 0
            self.inp = self.input("inp")
            self.reaction(self.show, triggers=[self.inp])
            self.reaction(lambda: check(self.received > 0, "no data"), triggers=[self.shutdown])

        def show(self) -> None:
            self.received += 1
            log.append((self.logical_time(), self.inp.value))
            check(self.inp.value == self.count + 40000, f"Expected {self.count + 40000}.")
            self.count += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = 0
            t = self.timer("t", 0, 200 * MSEC)
            self.c = [TakeTime(f"c{i}", self) for i in range(1, 5)]
            self.p = Print("p", self)
            for a, b in zip(self.c, self.c[1:]):
                self.connect(a.out, b.inp, after=200 * MSEC)
            self.connect(self.c[3].out, self.p.inp)
            self.reaction(self.feed, triggers=[t], effects=[self.c[0].inp])

        def feed(self) -> None:
            self.c[0].inp.set(self.count)
            self.count += 1

    run(Main(), timeout=2 * SEC)
    assert log == [((600 + 200 * n) * MSEC, 40000 + n) for n in range(8)]
