"""Execution order: declaration order within a reactor, levels across reactors.

A reactor's reactions run in the order they were declared and never concurrently; across
reactors a reaction runs after everything upstream of it (its level is the longest chain of
port dependencies plus same-reactor order), and among the reactions ready at a tag the
earliest inferred deadline goes first (see test_deadline_priority). Ties run in the order
the program declares things (reactors in instantiation order), never by name.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import Reactor


class Three(Reactor):
    """Three startup reactions, declared in the order c, a, b: that is the order they run."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        for label in "cab":
            self.reaction(
                lambda label=label: self.log.append(f"{name}.{label}"), triggers=[self.startup]
            )


def test_declaration_order_within_a_reactor(run):
    log: list[Any] = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.three = Three("three", self, log)

    env = run(Main())
    assert log == ["three.c", "three.a", "three.b"]
    assert [r.fqn for r in env.reactions] == [
        "main.three.reaction_0",
        "main.three.reaction_1",
        "main.three.reaction_2",
    ]
    assert [r.level for r in env.reactions] == [0, 1, 2]


class Stage(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(self.forward, triggers=[self.inp], effects=[self.out])

    def forward(self) -> None:
        self.log.append(self.name)
        self.out.set(self.inp.value + 1)


class Tail(Reactor):
    """Its first reaction is independent of its input, its second reads it."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.early, triggers=[self.startup])
        self.reaction(self.late, triggers=[self.inp])

    def early(self) -> None:
        self.log.append("tail.early")

    def late(self) -> None:
        self.log.append(f"tail.late={self.inp.value}")


class Pipeline(Reactor):
    """main -> s1 -> s2 -> tail; siblings instantiated in the given (shuffled) order."""

    def __init__(self, log: list[Any], order: str) -> None:
        super().__init__("main")
        self.log = log
        made = {}
        for key in order:
            if key == "t":
                made[key] = Tail("tail", self, log)
            else:
                made[key] = Stage(f"s{key}", self, log)
        self.s1, self.s2, self.tail = made["1"], made["2"], made["t"]
        self.connect(self.s1.out, self.s2.inp)
        self.connect(self.s2.out, self.tail.inp)
        self.reaction(self.start, triggers=[self.startup], effects=[self.s1.inp])

    def start(self) -> None:
        self.log.append("main")
        self.s1.inp.set(0)


def test_levels_follow_the_longest_upstream_chain(run):
    log: list[Any] = []
    env = run(Pipeline(log, "12t"))
    assert log == ["main", "tail.early", "s1", "s2", "tail.late=2"]
    assert [(r.fqn, r.level) for r in env.reactions] == [
        ("main.start", 0),
        ("main.tail.early", 0),
        ("main.s1.forward", 1),
        ("main.s2.forward", 2),
        ("main.tail.late", 3),
    ]


def test_dependencies_order_whatever_the_instantiation_order(run):
    """A chain runs upstream first however its reactors were instantiated. What ties (main's
    start and tail.early, both at level 0) goes in declaration order: main, the container,
    comes before everything it contains."""
    for order in ("12t", "t21", "2t1"):
        log: list[Any] = []
        run(Pipeline(log, order))
        assert log == ["main", "tail.early", "s1", "s2", "tail.late=2"]


class Shared(Reactor):
    """Two reactors at one level run in instantiation order, each reaction once per tag."""

    def __init__(self, log: list[Any], first: str, second: str) -> None:
        super().__init__("main")
        self.one = Three(first, self, log)
        self.two = Three(second, self, log)


def test_same_level_ties_follow_instantiation_not_names(run):
    log: list[Any] = []
    run(Shared(log, "zeta", "alpha"))
    # zeta and alpha are at levels 0, 1, 2 alike; at each level zeta, made first, goes first.
    assert log == ["zeta.c", "alpha.c", "zeta.a", "alpha.a", "zeta.b", "alpha.b"]
    log.clear()
    run(Shared(log, "alpha", "zeta"))
    assert log == ["alpha.c", "zeta.c", "alpha.a", "zeta.a", "alpha.b", "zeta.b"]
