"""Multiports and banks (LF: every program of ``test/Python/src/multiport`` and BankIndex).

A multiport ``input[W] p`` is W channels ``p[0..W-1]``; a bank ``new[W] R()`` is W members
with ``bank_index`` 0..W-1. A connection lists channels on each side, concatenated in order,
a bank's port bank-major (``b[0].p[0..]``, ``b[1].p[0..]``) unless ``interleaved``; channel
i feeds channel i, and ``(left)+ ->`` repeats the left side to fill the right. Each LF
program's own checks are kept (:func:`check`); what the reactions received is compared with
the literal values LF's checks imply.
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import pytest

from replaykit.errors import ValidationError
from replaykit.reactor import (
    MSEC,
    SEC,
    Channels,
    Input,
    Multiport,
    Output,
    Reactor,
    WidthWarning,
    interleaved,
)
from tests.semantics.lf import check

Log = list[Any]


def ms(n: int) -> int:
    return n * MSEC


# ------------------------------------------------------------------ building blocks


class Counting(Reactor):
    """Source of MultiportFromHierarchy, MultiportToHierarchy, MultiportToMultiport,
    MultiportToReaction, BankToBankMultiport: every 200 ms, each channel gets the next count."""

    def __init__(self, name: str, parent: Reactor, width: int = 4, same: bool = False) -> None:
        super().__init__(name, parent)
        self.same = same  # MultiportOut: one count for every channel
        self.s = 0
        self.out = self.output("out", width)
        t = self.timer("t", 0, ms(200))
        self.reaction(self.send, triggers=[t], effects=[self.out])

    def send(self) -> None:
        for port in self.out:
            port.set(self.s)
            if not self.same:
                self.s += 1
        if self.same:
            self.s += 1


class Summing(Reactor):
    """Destination of the Counting programs: the sum of what is present, checked against
    ``s`` (6 at first for 4 channels 0..3), which grows by ``step``."""

    def __init__(
        self, name: str, parent: Reactor, log: Log, width: int = 4, s: int = 6, step: int = 16
    ) -> None:
        super().__init__(name, parent)
        self.log = log
        self.s, self.s0, self.step = s, s, step
        self.inp = self.input("inp", width)
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        sm = sum(port.value for port in self.inp if port.is_present)
        self.log.append((self.tag.time, sm))
        check(sm == self.s, f"Expected {self.s}.")
        self.s += self.step

    def stop(self) -> None:
        check(self.s > self.s0, "Destination received no input!")


def sums(first: int, step: int, ticks: int = 11, period: int = ms(200)) -> Log:
    return [(n * period, first + n * step) for n in range(ticks)]


class Computation(Reactor):
    """MultiportIn's Computation (and lib/PassThrough)."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.inp.value), triggers=[self.inp], effects=[self.out])


class Single(Reactor):
    """A one-port source: sets ``value`` (or its bank index times ``scale``) at startup."""

    def __init__(
        self, name: str, parent: Reactor, value: int | None = None, scale: int = 1
    ) -> None:
        super().__init__(name, parent)
        self.value = self.bank_index * scale if value is None else value
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.value), triggers=[self.startup], effects=[self.out])


class Indexed(Reactor):
    """A multiport source that sets channel i to i at startup (MultiportToBank's Source)."""

    def __init__(self, name: str, parent: Reactor, width: int = 3) -> None:
        super().__init__(name, parent)
        self.out = self.output("out", width)
        self.reaction(self.send, triggers=[self.startup], effects=[self.out])

    def send(self) -> None:
        for idx, port in enumerate(self.out):
            port.set(idx)


class ByChannel(Reactor):
    """A multiport sink: logs (time, channel, value) of what is present; ``expect(i)`` is
    the value LF's check wants on channel i."""

    def __init__(self, name: str, parent: Reactor, log: Log, width: int, expect: Any) -> None:
        super().__init__(name, parent)
        self.log = log
        self.expect = expect
        self.received = False
        self.inp = self.input("inp", width)
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        for idx, port in enumerate(self.inp):
            if port.is_present:
                self.log.append((self.tag.time, idx, port.value))
                check(port.value == self.expect(idx), f"expected {self.expect(idx)}")
                self.received = True

    def stop(self) -> None:
        check(self.received, "Sink received no data")


class Member(Reactor):
    """A bank member with one input: logs (time, bank_index, value); LF's check wants its
    bank index (times ``scale``) after ``delay``."""

    def __init__(
        self, name: str, parent: Reactor, log: Log, delay: int = 0, expect: Any = None
    ) -> None:
        super().__init__(name, parent)
        self.log = log
        self.delay = delay
        self.expect = expect if expect is not None else (lambda i: i)
        self.received = False
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        self.log.append((self.tag.time, self.bank_index, self.inp.value))
        check(self.inp.value == self.expect(self.bank_index), "unexpected value")
        check(self.logical_time() == self.delay, f"Expected to receive input after {self.delay}")
        self.received = True

    def stop(self) -> None:
        check(self.received, f"Destination {self.bank_index} received no input!")


# -------------------------------------------------------------------------- banks


def test_bank_index(run):
    """BankIndex: ``new[4] A(value = {= self.table[bank_index] =})``."""
    log: Log = []

    class A(Reactor):
        def __init__(self, name: str, parent: Reactor, value: int) -> None:
            super().__init__(name, parent)
            self.value = value
            self.reaction(self.check, triggers=[self.startup])

        def check(self) -> None:
            log.append((self.bank_index, self.value))
            check(self.value == 4 - self.bank_index, "Expected value to be 4 - bank_index.")

    class Main(Reactor):
        def __init__(self, table: list[int]) -> None:
            super().__init__("main")
            self.table = table
            self.a = self.bank("a", 4, A, each=lambda i: {"value": self.table[i]})

    main = Main([4, 3, 2, 1])
    run(main)
    assert log == [(0, 4), (1, 3), (2, 2), (3, 1)]
    assert [m.fqn for m in main.a] == ["main.a[0]", "main.a[1]", "main.a[2]", "main.a[3]"]
    assert len(main.a) == main.a.width == 4


def test_bank_index_initializer(run):
    """BankIndexInitializer: per-member parameters from a table, into a multiport."""
    log: Log = []
    table = [4, 3, 2, 1]

    class Main(Reactor):
        def __init__(self, width: int = 4) -> None:
            super().__init__("main")
            self.source = self.bank("source", width, Single, each=lambda i: {"value": table[i]})
            self.sink = ByChannel("sink", self, log, width, lambda idx: 4 - idx)
            self.connect(self.source.out, self.sink.inp)

    run(Main())
    assert log == [(0, 0, 4), (0, 1, 3), (0, 2, 2), (0, 3, 1)]


def test_bank_to_multiport(run):
    """BankToMultiport: member i's output to channel i."""
    log: Log = []

    class Main(Reactor):
        def __init__(self, width: int = 5) -> None:
            super().__init__("main")
            self.source = self.bank("source", width, Single)
            self.sink = ByChannel("sink", self, log, width, lambda idx: idx)
            self.connect(self.source.out, self.sink.inp)

    run(Main())
    assert log == [(0, i, i) for i in range(5)]


def test_bank_reactions_in_container(run):
    """BankReactionsInContainer: a container's reactions read and write a bank's multiports
    (``s[i].inp``, ``s[i].out``, ``len(s)``)."""
    log: Log = []

    class R(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out", 2)
            self.inp = self.input("inp", 2)
            self.received = False
            self.reaction(self.send, triggers=[self.startup], effects=[self.out])
            self.reaction(self.receive, triggers=[self.inp])
            self.reaction(self.stop, triggers=[self.shutdown])

        def send(self) -> None:
            for i, p in enumerate(self.out):
                p.set(self.bank_index * 2 + i)

        def receive(self) -> None:
            for i, p in enumerate(self.inp):
                if p.is_present:
                    log.append(("inner", self.bank_index, i, p.value))
                    self.received = True
                    check(p.value == self.bank_index * 2 + i, "unexpected value")

        def stop(self) -> None:
            check(self.received, "Received no input.")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = self.bank("s", 2, R)
            self.received = False
            self.reaction(self.send, triggers=[self.startup], effects=[self.s.inp])
            self.reaction(self.receive, triggers=[self.s.out])
            self.reaction(self.stop, triggers=[self.shutdown])

        def send(self) -> None:
            count = 0
            for i in range(len(self.s)):
                for p in self.s[i].inp:
                    p.set(count)
                    count += 1

        def receive(self) -> None:
            for i in range(len(self.s)):
                for j, p in enumerate(self.s[i].out):
                    if p.is_present:
                        log.append(("outer", i, j, p.value))
                        self.received = True
                        check(p.value == i * 2 + j, "unexpected value")

        def stop(self) -> None:
            check(self.received, "Received no input.")

    run(Main(), timeout=1 * SEC)
    assert sorted(log) == sorted(
        [("inner", b, c, b * 2 + c) for b in (0, 1) for c in (0, 1)]
        + [("outer", b, c, b * 2 + c) for b in (0, 1) for c in (0, 1)]
    )


class Accumulating(Reactor):
    """BankToBank's Source and Destination in one: ``s`` grows by bank_index per tick."""

    def __init__(self, name: str, parent: Reactor, log: Log | None = None) -> None:
        super().__init__(name, parent)
        self.log = log
        self.s = 0
        if log is None:
            self.out = self.output("out")
            t = self.timer("t", 0, ms(200))
            self.reaction(self.send, triggers=[t], effects=[self.out])
        else:
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])
            self.reaction(self.stop, triggers=[self.shutdown])

    def send(self) -> None:
        self.out.set(self.s)
        self.s += self.bank_index

    def receive(self) -> None:
        assert self.log is not None
        self.log.append((self.tag.time, self.bank_index, self.inp.value))
        check(self.inp.value == self.s, f"Expected {self.s}")
        self.s += self.bank_index

    def stop(self) -> None:
        check(self.s != 0 or self.bank_index == 0, "received no input!")


def test_bank_to_bank(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self, width: int = 4) -> None:
            super().__init__("main")
            self.a = self.bank("a", width, Accumulating)
            self.b = self.bank("b", width, Accumulating, log)
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert sorted(log) == sorted((n * ms(200), i, n * i) for n in range(11) for i in range(4))


@pytest.mark.parametrize("after", [None, ms(200)])
def test_bank_to_bank_multiport(run, after):
    """BankToBankMultiport and BankToBankMultiportAfter: 4 members x 4 channels, bank-major."""
    log: Log = []

    class Main(Reactor):
        def __init__(self, bank_width: int = 4) -> None:
            super().__init__("main")
            self.a = self.bank("a", bank_width, Counting, 4)
            self.b = self.bank("b", bank_width, Summing, log)
            self.connect(self.a.out, self.b.inp, after=after)

    run(Main(), timeout=2 * SEC)
    first = 0 if after is None else 1
    assert sorted(log) == sorted(
        (n * ms(200), total) for n in range(first, 11) for total in [6 + (n - first) * 16] * 4
    )
    assert len(log) == 4 * (11 - first)


class Broadcast(Reactor):
    def __init__(self, log: Log, sources: list[int], width: int, after: int | None) -> None:
        super().__init__("main")
        self.sources = [Single(f"a{i + 1}", self, value=v) for i, v in enumerate(sources)]
        delay = after or 0
        n = len(sources)
        self.b = self.bank(
            "b", width, Member, log, delay, lambda i: sources[i % n] if n > 1 else 42
        )
        self.connect([s.out for s in self.sources], self.b.inp, after=after, broadcast=True)


def test_broadcast(run):
    """Broadcast: ``(a.out)+ -> b.inp``."""
    log: Log = []
    run(Broadcast(log, [42], 4, None), timeout=2 * SEC)
    assert log == [(0, i, 42) for i in range(4)]


def test_broadcast_after(run):
    """BroadcastAfter."""
    log: Log = []
    run(Broadcast(log, [42], 4, 1 * SEC), timeout=2 * SEC)
    assert log == [(1 * SEC, i, 42) for i in range(4)]


def test_broadcast_multiple_after(run):
    """BroadcastMultipleAfter: ``(a1.out, a2.out, a3.out)+ -> b.inp after 1 sec``, b[9]."""
    log: Log = []
    run(Broadcast(log, [1, 2, 3], 9, 1 * SEC), timeout=2 * SEC)
    assert log == [(1 * SEC, i, i % 3 + 1) for i in range(9)]


# --------------------------------------------------------- multiport to multiport


def test_multiport_in(run):
    """MultiportIn / MultiportInParameterized: four ports into one multiport."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Counting("a", self, width=1)
            self.t = [Computation(f"t{i}", self) for i in range(1, 5)]
            self.b = Summing("b", self, log, s=0, step=4)
            for t in self.t:
                self.connect(self.a.out, t.inp)
            self.connect([t.out for t in self.t], self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(0, 4)


def test_multiport_out(run):
    """MultiportOut: ``a.out -> t1.inp, t2.inp, t3.inp, t4.inp`` and back into one."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Counting("a", self, same=True)
            self.t = [Computation(f"t{i}", self) for i in range(1, 5)]
            self.b = Summing("b", self, log, s=0, step=4)
            self.connect(self.a.out, [t.inp for t in self.t])
            self.connect([t.out for t in self.t], self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(0, 4)


class Container(Reactor):
    """MultiportFromHierarchy's Container around InsideContainer around Source."""

    def __init__(self, name: str, parent: Reactor, depth: int) -> None:
        super().__init__(name, parent)
        self.out = self.output("out", 4)
        self.src: Reactor = (
            Container("src", self, depth - 1) if depth > 1 else Counting("src", self)
        )
        self.connect(self.src.out, self.out)


def test_multiport_from_hierarchy(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Container("a", self, depth=2)
            self.b = Summing("b", self, log)
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(6, 16)


def test_multiport_to_hierarchy(run):
    log: Log = []

    class Into(Reactor):
        def __init__(self, name: str, parent: Reactor, width: int = 4) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp", width)
            self.dst = Summing("dst", self, log)
            self.connect(self.inp, self.dst.inp)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Counting("a", self)
            self.b = Into("b", self)
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(6, 16)


@pytest.mark.parametrize("width", [4, 2])
def test_multiport_to_multiport(run, width):
    """MultiportToMultiport and MultiportToMultiportParameter(width)."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Counting("a", self, width=width)
            self.b = Summing(
                "b", self, log, width=width, s=width * (width - 1) // 2, step=width * width
            )
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(width * (width - 1) // 2, width * width)


def test_multiport_from_reaction(run):
    """MultiportFromReaction: a container writes a child's multiport channels."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = 0
            self.b = Summing("b", self, log)
            t = self.timer("t", 0, ms(200))
            self.reaction(self.send, triggers=[t], effects=[self.b.inp])

        def send(self) -> None:
            for port in self.b.inp:
                check(not port.is_present, "present before set")
                port.set(self.s)
                self.s += 1
                check(port.is_present, "absent after set")

    run(Main(), timeout=2 * SEC)
    assert log == sums(6, 16)


def test_multiport_to_reaction(run):
    """MultiportToReaction: a container's reaction triggered by a child's multiport."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = 6
            self.b = Counting("b", self)
            self.reaction(self.receive, triggers=[self.b.out])
            self.reaction(lambda: check(self.s > 6, "no input"), triggers=[self.shutdown])

        def receive(self) -> None:
            sm = sum(port.value for port in self.b.out if port.is_present)
            log.append((self.tag.time, sm))
            check(sm == self.s, f"Expected {self.s}.")
            self.s += 16

    run(Main(), timeout=2 * SEC)
    assert log == sums(6, 16)


@pytest.mark.parametrize("after", [None, 1 * SEC])
def test_multiport_to_multiport2(run, after):
    """MultiportToMultiport2 and MultiportToMultiport2After: ``a1.out, a2.out -> b.inp``,
    widths 3 + 2 = 5."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a1 = Indexed("a1", self, 3)
            self.a2 = Indexed("a2", self, 2)
            self.b = ByChannel("b", self, log, 5, lambda idx: idx % 3)
            self.connect([self.a1.out, self.a2.out], self.b.inp, after=after)

    run(Main())
    t = after or 0
    assert log == [(t, 0, 0), (t, 1, 1), (t, 2, 2), (t, 3, 0), (t, 4, 1)]


def test_multiport_to_multiport_array(run):
    """MultiportToMultiportArray: lists on two channels."""
    log: Log = []

    class Source(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.s = 0
            self.out = self.output("out", 2)
            t = self.timer("t", 0, ms(200))
            self.reaction(self.send, triggers=[t], effects=[self.out])

        def send(self) -> None:
            for port in self.out:
                port.set([self.s, self.s + 1, self.s + 2])
                self.s += 3

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.s = 15
            self.inp = self.input("inp", 2)
            self.reaction(self.receive, triggers=[self.inp])

        def receive(self) -> None:
            sm = sum(sum(port.value) for port in self.inp if port.is_present)
            log.append((self.tag.time, sm))
            check(sm == self.s, f"Expected {self.s}.")
            self.s += 36

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Source("a", self)
            self.b = Destination("b", self)
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == sums(15, 36)


def test_multiport_to_port(run):
    """MultiportToPort: ``a.out -> b1.inp, b2.inp``."""
    log: Log = []

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor, expected: int) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])
            self.expected = expected

        def receive(self) -> None:
            log.append((self.name, self.inp.value))
            check(self.inp.value == self.expected, f"Expected {self.expected}.")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Indexed("a", self, 2)
            self.b1 = Destination("b1", self, 0)
            self.b2 = Destination("b2", self, 1)
            self.connect(self.a.out, [self.b1.inp, self.b2.inp])

    run(Main(), timeout=2 * SEC)
    assert log == [("b1", 0), ("b2", 1)]


# ----------------------------------------------------------- multiport and banks


@pytest.mark.parametrize("after", [None, 1 * SEC])
def test_multiport_to_bank(run, after):
    """MultiportToBank and MultiportToBankAfter (where LF infers the width of the bank of
    delays)."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Indexed("a", self, 3)
            self.b = self.bank("b", 3, Member, log, after or 0)
            self.connect(self.a.out, self.b.inp, after=after)

    run(Main(), timeout=2 * SEC)
    assert log == [(after or 0, i, i) for i in range(3)]


def test_multiport_to_bank_hierarchy(run):
    """MultiportToBankHierarchy."""
    log: Log = []

    class Container(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp", 3)
            self.c = self.bank("c", 3, Member, log)
            self.connect(self.inp, self.c.inp)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Indexed("a", self, 3)
            self.b = Container("b", self)
            self.connect(self.a.out, self.b.inp)

    run(Main(), timeout=2 * SEC)
    assert log == [(0, i, i) for i in range(3)]


@pytest.mark.parametrize("program", ["MultiportFromBank", "Hierarchy", "HierarchyAfter"])
def test_multiport_from_bank(run, program):
    """MultiportFromBank, MultiportFromBankHierarchy and MultiportFromBankHierarchyAfter."""
    log: Log = []
    after = 1 * SEC if program == "HierarchyAfter" else None

    class Destination(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp", 3)
            self.reaction(self.receive, triggers=[self.inp])

        def receive(self) -> None:
            for idx, port in enumerate(self.inp):
                log.append((self.tag.time, idx, port.value))
                check(idx == port.value, f"Expected {idx}")

    class Container(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out", 3)
            self.s = self.bank("s", 3, Single)
            self.connect(self.s.out, self.out)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            if program == "MultiportFromBank":
                self.a: Any = self.bank("a", 3, Single, scale=1)
            else:
                self.a = Container("a", self)
            self.b = Destination("b", self)
            self.connect(self.a.out, self.b.inp, after=after)

    run(Main(), timeout=2 * SEC)
    assert log == [(after or 0, i, i) for i in range(3)]


def test_nested_banks(run):
    """NestedBanks: ``(a.x)+ -> c.z, d.u, e.t`` with a[2] of x[4] made by b[2] of y[2]."""
    log: Log = []

    class B(Reactor):
        def __init__(self, name: str, parent: Reactor, a_bank_index: int) -> None:
            super().__init__(name, parent)
            self.a_bank_index = a_bank_index
            self.y = self.output("y", 2)
            self.reaction(self.send, triggers=[self.startup], effects=[self.y])

        def send(self) -> None:
            base = self.a_bank_index * 4 + self.bank_index * 2
            self.y[0].set(base)
            self.y[1].set(base + 1)

    class A(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x = self.output("x", 4)
            self.b = self.bank("b", 2, B, a_bank_index=self.bank_index)
            self.connect(self.b.y, self.x)

    class Leaf(Reactor):
        def __init__(self, name: str, parent: Reactor, c_bank_index: int, odd: int) -> None:
            super().__init__(name, parent)
            self.c_bank_index, self.odd = c_bank_index, odd
            self.w = self.input("w")
            self.reaction(self.receive, triggers=[self.w])

        def receive(self) -> None:
            expected = self.c_bank_index * 2 + self.odd
            log.append((f"c[{self.c_bank_index}].{self.name}", self.w.value))
            check(self.w.value == expected, f"Expected {expected} but received {self.w.value}.")

    class C(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.z = self.input("z", 2)
            self.f = Leaf("f", self, self.bank_index, 0)
            self.g = Leaf("g", self, self.bank_index, 1)
            self.connect(self.z, [self.f.w, self.g.w])

    class D(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.u = self.input("u", 2)
            self.reaction(self.receive, triggers=[self.u])

        def receive(self) -> None:
            for i, p in enumerate(self.u):
                log.append((f"d.u[{i}]", p.value))
                check(p.value == 6 + i, f"Expected {6 + i} but received {p.value}.")

    class E(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.t = self.input("t", 8)
            self.reaction(
                lambda: log.extend((f"e.t[{i}]", p.value) for i, p in enumerate(self.t)),
                triggers=[self.t],
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = self.bank("a", 2, A)
            self.c = self.bank("c", 3, C)
            self.d = D("d", self)
            self.e = E("e", self)
            self.connect(self.a.x, [self.c.z, self.d.u, self.e.t], broadcast=True)

    run(Main())
    assert sorted(log) == sorted(
        [(f"c[{i}].f", 2 * i) for i in range(3)]
        + [(f"c[{i}].g", 2 * i + 1) for i in range(3)]
        + [("d.u[0]", 6), ("d.u[1]", 7)]
        + [(f"e.t[{i}]", i) for i in range(8)]
    )


def test_nested_interleaved_banks(run):
    """NestedInterleavedBanks: ``interleaved(a.p) -> q`` inside a bank, then ``b.q -> c.i``."""
    log: Log = []

    class A(Reactor):
        def __init__(self, name: str, parent: Reactor, outer_bank_index: int) -> None:
            super().__init__(name, parent)
            self.outer_bank_index = outer_bank_index
            self.p = self.output("p", 2)
            self.reaction(self.send, triggers=[self.startup], effects=[self.p])

        def send(self) -> None:
            for i, port in enumerate(self.p):
                port.set(self.outer_bank_index * 4 + self.bank_index * 2 + i + 1)

    class B(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.q = self.output("q", 4)
            self.a = self.bank("a", 2, A, outer_bank_index=self.bank_index)
            self.connect(interleaved(self.a.p), self.q)

    class C(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.i = self.input("i", 8)
            self.reaction(self.receive, triggers=[self.i])

        def receive(self) -> None:
            expected = [1, 3, 2, 4, 5, 7, 6, 8]
            for j, port in enumerate(self.i):
                log.append(port.value)
                check(port.value == expected[j], f"Expected {expected[j]}.")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.b = self.bank("b", 2, B)
            self.c = C("c", self)
            self.connect(self.b.q, self.c.i)

    run(Main())
    assert log == [1, 3, 2, 4, 5, 7, 6, 8]


def test_pipeline_after(run):
    """PipelineAfter: ``source.out, compute.out -> compute.inp, sink.inp after 500 msec``."""
    log: Log = []

    class Compute(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.out = self.output("out")
            self.reaction(
                lambda: self.out.set(self.inp.value + 2), triggers=[self.inp], effects=[self.out]
            )

    class Sink(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.reaction(self.receive, triggers=[self.inp])

        def receive(self) -> None:
            log.append((self.tag.time, self.inp.value))
            check(self.inp.value == 42, "expected 42!")
            check(self.logical_time() == 1 * SEC, "Expected input after one second.")

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.source = Single("source", self, value=40)
            self.compute = Compute("compute", self)
            self.sink = Sink("sink", self)
            self.connect(
                [self.source.out, self.compute.out],
                [self.compute.inp, self.sink.inp],
                after=ms(500),
            )

    run(Main())
    assert log == [(1 * SEC, 42)]


def test_reaction_to_contained_bank_multiport(run):
    """ReactionToContainedBankMultiport: ``test[j].inp[i].set(...)`` into lib/TestCountMultiport."""

    class TestCountMultiport(Reactor):
        def __init__(
            self, name: str, parent: Reactor, num_inputs: int, width: int, start: int = 1
        ) -> None:
            super().__init__(name, parent)
            self.count, self.num_inputs, self.inputs_received = start, num_inputs, 0
            self.inp = self.input("inp", width)
            self.reaction(self.receive, triggers=[self.inp])
            self.reaction(self.stop, triggers=[self.shutdown])

        def receive(self) -> None:
            for i in range(self.inp.width):
                check(self.inp[i].is_present, f"No input on channel {i}.")
                check(self.inp[i].value == self.count, f"Expected {self.count}.")
                self.count += 1
            self.inputs_received += 1

        def stop(self) -> None:
            check(self.inputs_received == self.num_inputs, "wrong number of inputs")

    class Main(Reactor):
        def __init__(self, width: int = 2) -> None:
            super().__init__("main")
            self.width, self.count = width, 1
            t = self.timer("t", 0, ms(100))
            self.test = self.bank("test", width, TestCountMultiport, 11, width)
            self.reaction(self.send, triggers=[t], effects=[self.test.inp])

        def send(self) -> None:
            for i in range(self.width):
                for j in range(self.width):
                    self.test[j].inp[i].set(self.count)
                self.count += 1

    main = Main()
    run(main, timeout=1 * SEC)
    assert [m.inputs_received for m in main.test] == [11, 11]
    assert [m.count for m in main.test] == [23, 23]


def test_reactions_to_nested(run):
    """ReactionsToNested: two reactions write two channels of a child's multiport."""
    log: Log = []

    class T(Reactor):
        def __init__(self, name: str, parent: Reactor, expected: int) -> None:
            super().__init__(name, parent)
            self.expected = expected
            self.z = self.input("z")
            self.reaction(self.receive, triggers=[self.z])

        def receive(self) -> None:
            log.append((self.name, self.z.value))
            check(self.z.value == self.expected, f"Expected {self.expected}")

    class D(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.y = self.input("y", 2)
            self.t1 = T("t1", self, 42)
            self.t2 = T("t2", self, 43)
            self.connect(self.y, [self.t1.z, self.t2.z])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.d = D("d", self)
            self.reaction(lambda: self.d.y[0].set(42), triggers=[self.startup], effects=[self.d.y])
            self.reaction(lambda: self.d.y[1].set(43), triggers=[self.startup], effects=[self.d.y])

    run(Main(), timeout=1 * SEC)
    assert sorted(log) == [("t1", 42), ("t2", 43)]


# ------------------------------------------------------------- mutable multiports


class MutableSource(Reactor):
    def __init__(self, name: str, parent: Reactor, values: list[Any]) -> None:
        super().__init__(name, parent)
        self.values = values
        self.out = self.output("out", 2)
        self.reaction(self.send, triggers=[self.startup], effects=[self.out])

    def send(self) -> None:
        for port, v in zip(self.out, self.values, strict=True):
            port.set(v)


class Scale(Reactor):
    def __init__(self, name: str, parent: Reactor, scale: int, assign: bool) -> None:
        super().__init__(name, parent)
        self.scale, self.assign = scale, assign
        self.inp = self.input("inp", 2, mutable=True)
        self.out = self.output("out", 2)
        self.reaction(self.scale_up, triggers=[self.inp], effects=[self.out])

    def scale_up(self) -> None:
        for idx, port in enumerate(self.inp):
            if self.assign:  # MultiportMutableInputArray
                if port.is_present:
                    port.value = [value * self.scale for value in port.value]
            else:  # MultiportMutableInput
                port.value *= self.scale
            self.out[idx].set(port.value)


def test_multiport_mutable_input(run):
    """MultiportMutableInput."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = MutableSource("s", self, [21, 42])
            self.c = Scale("c", self, 2, assign=False)
            self.p = ByChannel("p", self, log, 2, lambda idx: 42 * 2**idx)
            self.connect(self.s.out, self.c.inp)
            self.connect(self.c.out, self.p.inp)

    run(Main())
    assert log == [(0, 0, 42), (0, 1, 84)]


def test_multiport_mutable_input_array(run):
    """MultiportMutableInputArray."""
    log: Log = []
    sent = [[0, 1, 2], [3, 4, 5]]

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = MutableSource("s", self, sent)
            self.c = Scale("c", self, 2, assign=True)
            self.p = ByChannel(
                "p", self, log, 2, lambda idx: [2 * i for i in range(3 * idx, 3 * idx + 3)]
            )
            self.connect(self.s.out, self.c.inp)
            self.connect(self.c.out, self.p.inp)

    run(Main())
    assert log == [(0, 0, [0, 2, 4]), (0, 1, [6, 8, 10])]
    assert sent == [[0, 1, 2], [3, 4, 5]]  # the sender's lists are untouched


# ---------------------------------------------------------------- the API itself


def test_multiport_api():
    class R(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.inp = self.input("inp", 3)
            self.out = self.output("out", 2)
            self.one = self.input("one")

    r = R()
    assert isinstance(r.inp, Multiport) and len(r.inp) == r.inp.width == 3
    assert [p.fqn for p in r.inp] == ["main.inp[0]", "main.inp[1]", "main.inp[2]"]
    assert all(isinstance(p, Input) for p in r.inp)
    assert all(isinstance(p, Output) for p in r.out)
    assert isinstance(r.one, Input)
    assert repr(r.inp) == "<input main.inp[3]>"
    with pytest.raises(TypeError, match=r"main.inp\[0\] = ...: write a channel"):
        r.inp[0] = 1  # type: ignore[index]
    with pytest.raises(ValidationError, match=r"duplicate name main\.inp"):
        r.input("inp")


def test_bank_ports_are_bank_major_and_interleaved_channel_major():
    class Leaf(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.p = self.output("p", 3)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.b = self.bank("b", 2, Leaf)

    main = Main()
    group = main.b.p
    assert isinstance(group, Channels)
    assert [p.fqn for p in group] == [f"main.b[{m}].p[{c}]" for m in range(2) for c in range(3)]
    assert [p.fqn for p in interleaved(group)] == [
        f"main.b[{m}].p[{c}]" for c in range(3) for m in range(2)
    ]
    with pytest.raises(
        AttributeError, match=re.escape("bank main.b: 'q' is not a port of main.b[0]")
    ):
        _ = main.b.q


def test_width_mismatch_warns_and_connects_what_fits(run):
    """LF: a warning, and channel i feeds channel i as far as both sides go."""
    log: Log = []

    class Main(Reactor):
        def __init__(self, sink_width: int, broadcast: bool) -> None:
            super().__init__("main")
            self.a = Indexed("a", self, 3)
            self.b = ByChannel("b", self, log, sink_width, lambda idx: idx % 3)
            self.connect(self.a.out, self.b.inp, broadcast=broadcast)

    for width, broadcast, message in (
        (2, False, "left width 3 does not match right width 2"),
        (5, False, "left width 3 does not match right width 5"),
        (5, True, "left width 3 does not divide right width 5"),
    ):
        log.clear()
        with pytest.warns(WidthWarning, match=f"connection in main: {message}"):
            main = Main(width, broadcast)
        run(main)
        fed = width if broadcast else min(width, 3)
        assert log == [(0, i, i % 3) for i in range(fed)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run(Main(6, True))  # 3 divides 6: no warning
