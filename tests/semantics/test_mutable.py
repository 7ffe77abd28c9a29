"""Mutable inputs and shared values (LF: Mutable, ArrayScale, ArrayParallel, ArrayFree,
ArrayFreeMultiple, DelayArray, StructScale, StructParallel).

In LF's Python target a port's value is passed by reference: every reader sees the object
the writer set. A ``mutable input`` instead gives each reaction invocation its own deep copy,
which it may change or reassign; nobody else sees that. The suite's ``run`` enforces the
read-only rule for every other input with :class:`SharingCheck`.
"""

from __future__ import annotations

from typing import Any

import pytest

from replaykit.reactor import ReactionError, Reactor, SharedValueMutated
from tests.semantics.lf import check

Log = list[Any]


class Source(Reactor):
    """ArrayPrint's Source: ``out.set([0,1,2])`` at startup."""

    def __init__(self, name: str, parent: Reactor, value: Any = None) -> None:
        super().__init__(name, parent)
        self.value = [0, 1, 2] if value is None else value
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.value), triggers=[self.startup], effects=[self.out])


class Print(Reactor):
    """ArrayPrint's Print(scale)."""

    def __init__(self, name: str, parent: Reactor, log: Log, scale: int = 1) -> None:
        super().__init__(name, parent)
        self.log, self.scale = log, scale
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])

    def receive(self) -> None:
        self.log.append((self.name, self.inp.value))
        check(
            self.inp.value == [x * self.scale for x in [0, 1, 2]],
            "Value received by Print does not match expectation!",
        )


class Scale(Reactor):
    """ArrayScale's Scale(scale): changes its mutable input in place and sends it on."""

    def __init__(self, name: str, parent: Reactor, scale: int = 2, mutable: bool = True) -> None:
        super().__init__(name, parent)
        self.scale = scale
        self.inp = self.input("inp", mutable=mutable)
        self.out = self.output("out")
        self.reaction(self.scale_up, triggers=[self.inp], effects=[self.out])

    def scale_up(self) -> None:
        for i in range(len(self.inp.value)):
            self.inp.value[i] *= self.scale
        self.out.set(self.inp.value)


class Free(Reactor):
    """ArrayFree's Free: changes its mutable input in place and sends nothing."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp", mutable=True)
        self.reaction(self.scale_up, triggers=[self.inp])

    def scale_up(self) -> None:
        for i in range(len(self.inp.value)):
            self.inp.value[i] *= 2


def test_mutable(run):
    """Mutable: ``inp[i].value = ...`` on a mutable multiport leaves the sender's zeros."""
    log: Log = []

    class S(Reactor):
        def __init__(self, name: str, parent: Reactor, width: int) -> None:
            super().__init__(name, parent)
            self.out = self.output("out", width)
            self.reaction(
                lambda: [p.set(0) for p in self.out], triggers=[self.startup], effects=[self.out]
            )

    class R(Reactor):
        def __init__(self, name: str, parent: Reactor, width: int) -> None:
            super().__init__(name, parent)
            self.width = width
            self.inp = self.input("inp", 2, mutable=True)
            self.out = self.output("out", width)
            self.reaction(self.react, triggers=[self.inp], effects=[self.out])

        def react(self) -> None:
            for i in range(self.width):
                self.inp[i].value = (i + 1) * 2
                self.out[i].set(self.inp[i].value)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = S("s", self, 2)
            self.r = R("r", self, 2)
            self.connect(self.s.out, self.r.inp)
            self.reaction(self.from_r, triggers=[self.r.out])
            self.reaction(self.from_s, triggers=[self.s.out])

        def from_r(self) -> None:
            log.append(("R", self.r.out[0].value, self.r.out[1].value))
            check(self.r.out[0].value == 2 and self.r.out[1].value == 4, "Expected 2 and 4.")

        def from_s(self) -> None:
            log.append(("S", self.s.out[0].value, self.s.out[1].value))
            check(self.s.out[0].value == 0 and self.s.out[1].value == 0, "Expected zeros.")

    run(Main())
    assert log == [("R", 2, 4), ("S", 0, 0)]


def test_array_scale(run):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.c = Scale("c", self)
            self.p = Print("p", self, log, scale=2)
            self.connect(self.s.out, self.c.inp)
            self.connect(self.c.out, self.p.inp)

    main = Main()
    run(main)
    assert log == [("p", [0, 2, 4])]
    assert main.s.value == [0, 1, 2]


class ArrayParallel(Reactor):
    """Two Scales change the same array: each in its own copy."""

    def __init__(self, log: Log, mutable: bool = True) -> None:
        super().__init__("main")
        self.s = Source("s", self)
        self.c1 = Scale("c1", self, mutable=mutable)
        self.c2 = Scale("c2", self, scale=3, mutable=mutable)
        self.p1 = Print("p1", self, log, scale=2)
        self.p2 = Print("p2", self, log, scale=3)
        self.connect(self.s.out, self.c1.inp)
        self.connect(self.s.out, self.c2.inp)
        self.connect(self.c1.out, self.p1.inp)
        self.connect(self.c2.out, self.p2.inp)


def test_array_parallel(run):
    log: Log = []
    run(ArrayParallel(log))
    assert sorted(log) == [("p1", [0, 2, 4]), ("p2", [0, 3, 6])]


def test_changing_a_shared_input_in_place_is_refused(run):
    """Without ``mutable`` the Scales change the one list the source sent: the check names
    the first that does. Unchecked, both scale the same list before either Print reads it,
    and p1 sees [0, 6, 12], as the issue found."""
    with pytest.raises(SharedValueMutated) as info:
        run(ArrayParallel([], mutable=False))
    assert str(info.value) == (
        "reaction main.c1.scale_up changed in place the value of main.s.out, "
        "set by main.s.reaction_0 at (0 s, 0); declare the input mutable"
    )
    log: Log = []
    with pytest.raises(ReactionError, match="does not match expectation"):
        run(ArrayParallel(log, mutable=False), check_sharing=False)
    assert log == [("p1", [0, 6, 12])]


def test_changing_a_value_after_setting_it_is_refused(run):
    class Writer(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(self.write, triggers=[self.startup], effects=[self.out])

        def write(self) -> None:
            buffer = [1]
            self.out.set(buffer)
            buffer.append(2)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.w = Writer("w", self)
            self.p = Print("p", self, [])
            self.connect(self.w.out, self.p.inp)

    with pytest.raises(SharedValueMutated, match=r"main\.w\.write changed in place the value "):
        run(Main())


@pytest.mark.parametrize("program", ["ArrayFree", "ArrayFreeMultiple"])
def test_array_free(run, program):
    """ArrayFree(Multiple): one mutable reader changes its copy, the other still scales 0..2."""
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.c = Free("c", self)
            self.c2 = Scale("c2", self)
            self.p = Print("p", self, log, scale=2)
            self.connect(self.s.out, self.c.inp)
            self.connect(self.s.out, self.c2.inp)
            self.connect(self.c2.out, self.p.inp)

    run(Main())
    assert log == [("p", [0, 2, 4])]


def test_delay_array(run):
    """DelayArray: a mutable input's value scheduled on a logical action, 100 ms later."""
    log: Log = []

    class DelayPointer(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp", mutable=True)
            self.out = self.output("out")
            a = self.logical_action("a")
            self.reaction(
                lambda: a.schedule(100_000_000, self.inp.value), triggers=[self.inp], effects=[a]
            )
            self.reaction(lambda: self.out.set(a.value), triggers=[a], effects=[self.out])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self)
            self.d = DelayPointer("d", self)
            self.p = Print("p", self, log)
            self.connect(self.s.out, self.d.inp)
            self.connect(self.d.out, self.p.inp)

    env = run(Main())
    assert log == [("p", [0, 1, 2])]
    assert env.tag == (100_000_000, 1)


class Hello:
    """LF's include/hello.py."""

    def __init__(self, name: str = "", value: int = 0) -> None:
        self.name = name
        self.value = value


class StructScale(Reactor):
    """StructScale's Print: scales a mutable struct input's field and sends it on."""

    def __init__(self, name: str, parent: Reactor, scale: int = 2) -> None:
        super().__init__(name, parent)
        self.scale = scale
        self.inp = self.input("inp", mutable=True)
        self.out = self.output("out")
        self.reaction(self.scale_up, triggers=[self.inp], effects=[self.out])

    def scale_up(self) -> None:
        self.inp.value.value *= self.scale
        self.out.set(self.inp.value)


class CheckStruct(Reactor):
    def __init__(self, name: str, parent: Reactor, log: Log, expected: int) -> None:
        super().__init__(name, parent)
        self.log, self.expected = log, expected
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])

    def receive(self) -> None:
        self.log.append((self.name, self.inp.value.name, self.inp.value.value))
        check(self.inp.value.value == self.expected, f"Expected value to be {self.expected}.")


@pytest.mark.parametrize("parallel", [False, True], ids=["StructScale", "StructParallel"])
def test_struct_scale(run, parallel):
    log: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self, Hello("Earth", 42))
            self.c1 = StructScale("c1", self)
            self.p1 = CheckStruct("p1", self, log, 84)
            self.connect(self.s.out, self.c1.inp)
            self.connect(self.c1.out, self.p1.inp)
            if parallel:
                self.c2 = StructScale("c2", self, scale=3)
                self.p2 = CheckStruct("p2", self, log, 126)
                self.connect(self.s.out, self.c2.inp)
                self.connect(self.c2.out, self.p2.inp)

    main = Main()
    run(main)
    expected = [("p1", "Earth", 84)] + ([("p2", "Earth", 126)] if parallel else [])
    assert sorted(log) == expected
    assert main.s.value.value == 42  # the sender's struct is untouched


def test_a_mutable_copy_is_per_invocation(run):
    """Two reactions of one reactor read one mutable input: each gets a fresh copy; a later
    tag's copy is again of the value delivered, not of what a reaction made of it."""
    log: Log = []

    class Reader(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp", mutable=True)
            t = self.timer("t", 10, 0)
            self.reaction(self.first, triggers=[self.inp])
            self.reaction(self.second, triggers=[self.inp, t])

        def first(self) -> None:
            self.inp.value.append("first")
            log.append(("first", list(self.inp.value)))

        def second(self) -> None:
            self.inp.value.append("second")
            log.append(("second", self.tag.time, list(self.inp.value)))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = Source("s", self, ["sent"])
            self.r = Reader("r", self)
            self.connect(self.s.out, self.r.inp)

    main = Main()
    run(main)
    assert log == [
        ("first", ["sent", "first"]),
        ("second", 0, ["sent", "second"]),
        ("second", 10, ["sent", "second"]),
    ]
    assert main.s.value == ["sent"]
    assert main.r.inp.value == ["sent"]  # outside reactions: the value delivered
