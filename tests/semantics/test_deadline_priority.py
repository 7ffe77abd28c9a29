"""Deadline priority (LF: DeadlinePriority, DeadlineInherited, DeadlineWithAfterDelay,
PeriodicTask, DeadlineWithBanks, DeadlineUpdateDecrease).

reactor-c runs the reactions ready at a tag by ``(inferred deadline << 16) | level``: the
earliest inferred deadline first, then the lower level. A reaction's inferred deadline is the
smallest deadline of itself and of everything downstream of it (LF's
``assignInferredDeadlines``), so precedence still holds. In every program here the reactor
whose reaction must go first is declared (and named) so that a level-then-name order would
run it last. Physical time is a :class:`SimulatedClock`; where LF reads physical time, each
reaction models its cost with ``elapse``.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor
from tests.semantics.lf import check

FOREVER_NS = 2**63 - 1


class Counter:
    """LF's ``global_cnt`` (a file-level preamble variable)."""

    def __init__(self) -> None:
        self.value = 0


class NoDeadline(Reactor):
    def __init__(self, name: str, parent: Reactor, cnt: Counter) -> None:
        super().__init__(name, parent)
        self.cnt = cnt
        t = self.timer("t", 0, 100 * MSEC)
        self.reaction(self.count, triggers=[t])

    def count(self) -> None:
        self.cnt.value += 1


class WithDeadline(Reactor):
    def __init__(self, name: str, parent: Reactor, cnt: Counter, first_plain: bool) -> None:
        super().__init__(name, parent)
        self.cnt = cnt
        self.runs = 0
        t = self.timer("t", 0, 100 * MSEC)
        if first_plain:  # DeadlineInherited: an empty reaction before, which inherits
            self.reaction(lambda: None, triggers=[t])
        self.reaction(self.first, triggers=[t], deadline=100 * SEC, handler=lambda: None)

    def first(self) -> None:
        check(
            self.cnt.value == 0, f"Deadline reaction was not executed first. cnt={self.cnt.value}"
        )
        self.cnt.value -= 1
        self.runs += 1


class DeadlinePriority(Reactor):
    def __init__(self, cnt: Counter, inherited: bool = False) -> None:
        super().__init__("main")
        self.a = NoDeadline("a", self, cnt)
        self.b = WithDeadline("b", self, cnt, first_plain=inherited)


def test_deadline_priority(run):
    cnt = Counter()
    main = DeadlinePriority(cnt)
    env = run(main, timeout=1 * SEC)
    assert main.b.runs == 11
    assert cnt.value == 0
    # b's reaction outranks a's although both are at level 0 and "a" < "b".
    assert [(r.fqn, r.level, r.inferred_deadline) for r in env.reactions] == [
        ("main.b.first", 0, 100 * SEC),
        ("main.a.count", 0, FOREVER_NS),
    ]


def test_deadline_inherited(run):
    cnt = Counter()
    main = DeadlinePriority(cnt, inherited=True)
    env = run(main, timeout=1 * SEC)
    assert main.b.runs == 11
    # The empty reaction before the deadline one inherits its deadline (same-reactor order
    # is a dependency), so both run before a's, at levels 0 and 1.
    assert [(r.fqn, r.level, r.inferred_deadline) for r in env.reactions] == [
        ("main.b.reaction_0", 0, 100 * SEC),
        ("main.b.first", 1, 100 * SEC),
        ("main.a.count", 0, FOREVER_NS),
    ]


class Source(Reactor):
    def __init__(self, name: str, parent: Reactor, cnt: Counter) -> None:
        super().__init__(name, parent)
        self.cnt = cnt
        self.out = self.output("out")
        t = self.timer("t", 0, 100 * MSEC)
        self.reaction(self.send, triggers=[t], effects=[self.out])

    def send(self) -> None:
        self.out.set(1)
        self.cnt.value += 1


class SinkWithDeadline(Reactor):
    def __init__(self, name: str, parent: Reactor, cnt: Counter) -> None:
        super().__init__(name, parent)
        self.cnt = cnt
        self.runs = 0
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp], deadline=100 * SEC, handler=lambda: None)

    def receive(self) -> None:
        self.cnt.value -= 1
        check(
            self.cnt.value == 0, f"Deadline reaction was not executed first. cnt={self.cnt.value}"
        )
        self.runs += 1


class DeadlineWithAfterDelay(Reactor):
    def __init__(self, cnt: Counter) -> None:
        super().__init__("main")
        self.a = Source("a", self, cnt)
        self.b = SinkWithDeadline("b", self, cnt)
        self.connect(self.a.out, self.b.inp, after=100 * MSEC)


def test_deadline_with_after_delay(run):
    cnt = Counter()
    main = DeadlineWithAfterDelay(cnt)
    run(main, timeout=1 * SEC)
    # From 100 ms on, the delayed value and a's timer meet at every tag: b goes first.
    assert main.b.runs == 10
    assert cnt.value == 1


class Periodic(Reactor):
    def __init__(self, name: str, parent: Reactor, period: int, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        trigger = self.timer("trigger", 0, period)
        self.t = self.output("t")
        self.reaction(self.started, triggers=[trigger], effects=[self.t])

    def started(self) -> None:
        start = self.physical_time()
        self.t.set(start)
        self.log.append((self.tag.time, self.name, "started", start))
        self.elapse(1 * MSEC)


class Probe(Reactor):
    def __init__(self, name: str, parent: Reactor, dl: int, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.i = self.input("i")
        self.t = self.output("t")
        self.reaction(
            self.started, triggers=[self.i], effects=[self.t], deadline=dl, handler=self.late
        )

    def started(self) -> None:
        start = self.physical_time()
        self.t.set(start)
        self.log.append((self.tag.time, self.name, "started", start))
        self.elapse(1 * MSEC)

    def late(self) -> None:
        start = self.physical_time()
        self.t.set(start)
        self.log.append((self.tag.time, self.name, "VIOLATED DEADLINE", start))


class PeriodicTask(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.task1 = Periodic("task1", self, 50 * MSEC, log)
        self.detector1 = Probe("detector1", self, 50 * MSEC, log)
        self.connect(self.task1.t, self.detector1.i)
        self.task2 = Periodic("task2", self, 50 * MSEC, log)
        self.detector2 = Probe("detector2", self, 25 * MSEC, log)
        self.connect(self.task2.t, self.detector2.i)
        self.reaction(self.edf, triggers=[self.task1.t, self.detector2.t])

    def edf(self) -> None:
        t1, d2 = self.task1.t, self.detector2.t
        check(
            not (t1.is_present and d2.is_present and t1.value < d2.value),
            "EDF policy violated. detector2 should execute before task1 when both are triggered.",
        )


def test_periodic_task_gedf(run):
    log: list[Any] = []
    run(PeriodicTask(log), timeout=200 * MSEC, fast=False)
    # Each reaction costs 1 ms; task2 -> detector2 (25 ms) go before task1 -> detector1.
    per_tick = [("task2", 0), ("detector2", 1), ("task1", 2), ("detector1", 3)]
    assert log == [
        (n * 50 * MSEC, name, "started", n * 50 * MSEC + k * MSEC)
        for n in range(5)
        for name, k in per_tick
    ]


class Bank(Reactor):
    """DeadlineWithBanks' Bank: checks its turn against the shared count."""

    def __init__(self, name: str, parent: Reactor, cnt: Counter, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.cnt = cnt
        self.log = log
        t = self.timer("t", 0, 100 * MSEC)
        self.out = self.output("out")
        self.reaction(self.turn, triggers=[t], effects=[self.out])

    def turn(self) -> None:
        expected = {0: 3, 1: 1, 2: 0, 3: 2}[self.bank_index]
        check(self.cnt.value == expected, f"global_cnt={self.cnt.value} expected={expected}")
        self.log.append((self.tag.time, self.bank_index))
        self.cnt.value += 1
        if self.bank_index == 0:
            self.cnt.value = 0


class Sink(Reactor):
    def __init__(self, name: str, parent: Reactor, dead: int) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.reaction(lambda: None, triggers=[self.inp], deadline=dead, handler=lambda: None)


class DeadlineWithBanks(Reactor):
    def __init__(self, cnt: Counter, log: list[Any]) -> None:
        super().__init__("main")
        self.rp = self.bank("rp", 4, Bank, cnt, log)
        sinks = [Sink(f"s{i}", self, d * MSEC) for i, d in enumerate((14, 12, 11, 13), start=1)]
        self.connect(self.rp.out, [s.inp for s in sinks])


def test_deadline_with_banks(run):
    cnt, log = Counter(), []
    env = run(DeadlineWithBanks(cnt, log), timeout=300 * MSEC)
    # Each member inherits the deadline of the sink it feeds: 14, 12, 11, 13 ms.
    assert log == [(n * 100 * MSEC, i) for n in range(4) for i in (2, 1, 3, 0)]
    members = [r for r in env.reactions if r.reactor.parent is env.main and "rp" in r.fqn]
    assert [(r.fqn, r.inferred_deadline) for r in members] == [
        ("main.rp[2].turn", 11 * MSEC),
        ("main.rp[1].turn", 12 * MSEC),
        ("main.rp[3].turn", 13 * MSEC),
        ("main.rp[0].turn", 14 * MSEC),
    ]


class DecreaseDeadline(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.deadline_decreased = False
        t = self.timer("t", 0, 50 * MSEC)
        self.reaction(self.body, triggers=[t], deadline=100 * MSEC, handler=self.late)

    def body(self) -> None:
        check(not self.deadline_decreased, "Deadline not updated correctly.")
        self.update_deadline(50 * MSEC)
        self.elapse(60 * MSEC)  # LF: time.sleep(0.06)
        check(
            self.check_deadline(),
            "Deadline update failed. Deadline handler was not invoked on lag of 50 msec.",
        )
        self.deadline_decreased = True

    def late(self) -> None:
        self.log.append((self.tag.time, self.physical_time()))
        self.elapse(60 * MSEC)


class DeadlineUpdateDecrease(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.d = DecreaseDeadline("decreaseDeadline", self, log)


def test_deadline_update_decrease(run, recorder):
    log: list[Any] = []
    main = DeadlineUpdateDecrease(log)
    run(main, timeout=50 * MSEC, fast=False, observer=recorder)
    # At 0 the check after 60 ms runs the handler (which takes 60 ms more); at 50 ms the lag
    # of 70 ms exceeds the decreased deadline before the body starts.
    assert log == [(0, 60 * MSEC), (50 * MSEC, 120 * MSEC)]
    assert recorder.misses == [
        ((0, 0), "main.decreaseDeadline.body", 60 * MSEC, "check"),
        ((50 * MSEC, 0), "main.decreaseDeadline.body", 70 * MSEC, "start"),
    ]
    assert main.d.deadline_decreased


class Llm(Reactor):
    """The issue's case: a 50 ms reaction beside a 10 ms-deadline one, names chosen."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        t = self.timer("t", 0, 100 * MSEC)
        self.reaction(lambda: self.elapse(50 * MSEC), triggers=[t])


class Planner(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        t = self.timer("t", 0, 100 * MSEC)
        self.reaction(
            lambda: log.append("on time"),
            triggers=[t],
            deadline=10 * MSEC,
            handler=lambda: log.append("missed"),
        )


class Beside(Reactor):
    def __init__(self, llm: str, planner: str, llm_first: bool, log: list[Any]) -> None:
        super().__init__("main")
        if llm_first:
            self.x = Llm(llm, self)
        self.p = Planner(planner, self, log)
        if not llm_first:
            self.x = Llm(llm, self)


def test_costed_neighbour_never_makes_a_deadline_miss_depend_on_names(run):
    for llm, planner in (("llm", "planner"), ("zzz_llm", "planner"), ("a", "z"), ("z", "a")):
        for llm_first in (True, False):
            log: list[Any] = []
            run(Beside(llm, planner, llm_first, log), timeout=1 * SEC, fast=False)
            assert log == ["on time"] * 11, (llm, planner, llm_first)


def test_update_deadline_needs_a_reaction_with_a_deadline(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.reaction(lambda: self.update_deadline(5 * MSEC), triggers=[self.startup])

    try:
        run(Main())
    except Exception as e:
        assert str(e) == (
            "update_deadline() in main.reaction_0: the reaction has no deadline to update"
        )
    else:
        raise AssertionError("update_deadline on a reaction without a deadline passed")
