"""Hierarchy and connections between its levels (LF: Hierarchy, Hierarchy2, Determinism,
SendingInside, SendingInside2, Gain).

Connections run from a container's input into a child, between siblings, and from a child's
output out of its container; every element has a fully qualified name.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import SEC, Reactor


class Source(Reactor):
    def __init__(self, name: str, parent: Reactor, period: int = 0) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        self.t = self.timer("t", 0, period)
        self.reaction(self.emit, triggers=[self.t], effects=[self.out])

    def emit(self) -> None:
        self.out.set(1)


class Gain(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(self.scale, triggers=[self.inp], effects=[self.out])

    def scale(self) -> None:
        self.out.set(self.inp.value * 2)


class Print(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.show, triggers=[self.inp])

    def show(self) -> None:
        self.log.append((self.fqn, self.tag, self.inp.value))


class GainContainer(Reactor):
    """Input -> child -> two outputs: connections into and out of a level."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.out2 = self.output("out2")
        self.gain = Gain("gain", self)
        self.connect(self.inp, self.gain.inp)
        self.connect(self.gain.out, self.out)
        self.connect(self.gain.out, self.out2)


class Hierarchy(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.source = Source("source", self)
        self.container = GainContainer("container", self)
        self.print = Print("print", self, log)
        self.print2 = Print("print2", self, log)
        self.connect(self.source.out, self.container.inp)
        self.connect(self.container.out, self.print.inp)
        self.connect(self.container.out, self.print2.inp)


def test_hierarchy_through_container_ports(run):
    log: list[Any] = []
    run(Hierarchy(log))
    assert log == [("main.print", (0, 0), 2), ("main.print2", (0, 0), 2)]


def test_fully_qualified_names_and_levels(run):
    main = Hierarchy([])
    env = run(main)
    assert main.container.gain.inp.fqn == "main.container.gain.inp"
    assert main.container.out2.fqn == "main.container.out2"
    assert repr(main.container.gain) == "<Gain main.container.gain>"
    # Reactions in execution order, with the level each got from its upstream chain.
    assert [(r.fqn, r.level) for r in env.reactions] == [
        ("main.source.emit", 0),
        ("main.container.gain.scale", 1),
        ("main.print.show", 2),
        ("main.print2.show", 2),
    ]


class Count(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.i = 0
        self.out = self.output("out")
        self.t = self.timer("t", 0, SEC)
        self.reaction(self.tick, triggers=[self.t], effects=[self.out])

    def tick(self) -> None:
        self.i += 1
        self.out.set(self.i)


class Add(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.in1 = self.input("in1")
        self.in2 = self.input("in2")
        self.out = self.output("out")
        self.reaction(self.add, triggers=[self.in1, self.in2], effects=[self.out])

    def add(self) -> None:
        total = 0
        for port in (self.in1, self.in2):
            if port.is_present:
                total += port.value
        self.out.set(total)


class AddCount(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.count = Count("count", self)
        self.add = Add("add", self)
        self.connect(self.inp, self.add.in1)
        self.connect(self.count.out, self.add.in2)
        self.connect(self.add.out, self.out)


class Hierarchy2(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.source = Source("source", self, period=SEC)
        self.add_count = AddCount("add_count", self)
        self.print = Print("print", self, log)
        self.connect(self.source.out, self.add_count.inp)
        self.connect(self.add_count.out, self.print.inp)


def test_hierarchy2_sibling_and_inner_inputs_meet(run):
    log: list[Any] = []
    run(Hierarchy2(log), timeout=5 * SEC)
    assert log == [("main.print", (n * SEC, 0), n + 2) for n in range(6)]


class Pass(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.y = self.output("y")
        self.reaction(self.forward, triggers=[self.x], effects=[self.y])

    def forward(self) -> None:
        self.y.set(self.x.value)


class Destination(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.y = self.input("y")
        self.reaction(self.sum, triggers=[self.x, self.y])

    def sum(self) -> None:
        self.log.append(
            (self.tag, self.x.is_present, self.y.is_present, self.x.value + self.y.value)
        )


class Determinism(Reactor):
    """LF Determinism: a direct path and a two-hop path meet; the reaction runs once."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.s = Source("s", self)
        self.d = Destination("d", self, log)
        self.p1 = Pass("p1", self)
        self.p2 = Pass("p2", self)
        self.connect(self.s.out, self.d.y)
        self.connect(self.s.out, self.p1.x)
        self.connect(self.p1.y, self.p2.x)
        self.connect(self.p2.y, self.d.x)


def test_determinism_diamond(run):
    log: list[Any] = []
    env = run(Determinism(log))
    assert log == [((0, 0), True, True, 2)]
    assert {r.fqn: r.level for r in env.reactions}["main.d.sum"] == 3


class Printer(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.x = self.input("x")
        self.reaction(self.show, triggers=[self.x])

    def show(self) -> None:
        self.log.append((self.tag, self.x.value))


class SendingInside(Reactor):
    """LF SendingInside: a container's reaction writes its child's input directly."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.count = 0
        self.t = self.timer("t", 0, SEC)
        self.p = Printer("p", self, log)
        self.reaction(self.send, triggers=[self.t], effects=[self.p.x])

    def send(self) -> None:
        self.count += 1
        self.p.x.set(self.count)


def test_sending_inside(run):
    log: list[Any] = []
    run(SendingInside(log), timeout=10 * SEC)
    assert log == [((n * SEC, 0), n + 1) for n in range(11)]


class Deep(Reactor):
    """Three levels down and back up: main.a.b.c, input to input, output to output."""

    def __init__(self, name: str, parent: Reactor, depth: int) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        if depth:
            self.child = Deep("abc"[3 - depth], self, depth - 1)
            self.connect(self.inp, self.child.inp)
            self.connect(self.child.out, self.out)
        else:
            self.reaction(self.bounce, triggers=[self.inp], effects=[self.out])

    def bounce(self) -> None:
        self.out.set(f"{self.fqn}:{self.inp.value}")


class DeepMain(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.deep = Deep("deep", self, 3)
        self.reaction(self.send, triggers=[self.startup], effects=[self.deep.inp])
        self.reaction(self.receive, triggers=[self.deep.out])

    def send(self) -> None:
        self.deep.inp.set("ping")

    def receive(self) -> None:
        self.log.append((self.tag, self.deep.out.value))


def test_connections_through_many_levels(run):
    log: list[Any] = []
    run(DeepMain(log))
    assert log == [((0, 0), "main.deep.a.b.c:ping")]
