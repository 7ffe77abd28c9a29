"""Renaming reactors never changes what a program does (Hypothesis).

Execution order is (inferred deadline, level, declaration order): no name takes part. So on
a :class:`SimulatedClock`, where a reaction's modelled cost (``elapse``) makes whatever runs
after it late, a program whose reactors get other names writes the same values at the same
tags in the same order, misses the same deadlines and has the same digest chain, once its
names are mapped back. Two programs: the shape of the issue's counterexample (costed calls
beside deadline-bound reactions, renamed by a permutation of a name pool), and the generated
programs of test_determinism with every reactor renamed.
"""

from __future__ import annotations

import hashlib
import json
import keyword
from dataclasses import replace
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replaykit.reactor import (
    MSEC,
    SEC,
    Environment,
    Observer,
    Port,
    Reaction,
    Reactor,
    SimulatedClock,
    Tag,
)

from .test_determinism import TIMEOUT, ReactorSpec, build, programs

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


class Run(Observer):
    """Writes, misses and handler starts of a run, with reactor names mapped by ``names``."""

    def __init__(self, names: dict[str, str]) -> None:
        self.names = names
        self.writes: list[tuple[Tag, str, str, Any]] = []
        self.misses: list[tuple[Tag, str, int, str]] = []
        self.starts: list[tuple[Tag, str, bool]] = []

    def _map(self, fqn: str) -> str:
        owner, _, leaf = fqn.rpartition(".")
        return f"{self.names[owner]}.{leaf}"

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.writes.append((tag, self._map(reaction.fqn), self._map(port.fqn), value))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.misses.append((tag, self._map(reaction.fqn), lag, where))

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        self.starts.append((tag, self._map(reaction.fqn), handler))

    def digests(self) -> list[str]:
        """A SHA-256 chain over each tag's records, in the order they were written."""
        chain, out = "", []
        tags: dict[Tag, list[Any]] = {}
        for tag, reaction, port, value in self.writes:
            tags.setdefault(tag, []).append([reaction, port, value])
        for tag, records in sorted(tags.items()):
            blob = json.dumps([chain, list(tag), records], sort_keys=True).encode()
            chain = hashlib.sha256(blob).hexdigest()
            out.append(chain)
        return out


def execute(main: Reactor, names: dict[str, str], timeout: int) -> Run:
    observed = Run(names)
    env = Environment(main, timeout=timeout, fast=False, clock=SimulatedClock(), observer=observed)
    env.run()
    return observed


def same(a: Run, b: Run) -> None:
    assert a.writes == b.writes
    assert a.misses == b.misses
    assert a.starts == b.starts
    assert a.digests() == b.digests()


# ------------------------------------------------- the shape, names permuted

POOL = ("llm", "planner", "zzz_llm", "aaa", "monitor", "brake")


class Call(Reactor):
    """A costed reaction (an LLM call) sending its answer on."""

    def __init__(self, name: str, parent: Reactor, cost: int, period: int) -> None:
        super().__init__(name, parent)
        self.out = self.output("out")
        t = self.timer("t", 0, period)
        self.reaction(self.infer, triggers=[t], effects=[self.out])
        self.cost = cost
        self.n = 0

    def infer(self) -> None:
        self.elapse(self.cost)
        self.n += 1
        self.out.set(self.n)


class Bound(Reactor):
    """A deadline-bound reaction that reads a costed one's answer when it comes."""

    def __init__(self, name: str, parent: Reactor, deadline: int, period: int) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        t = self.timer("t", 0, period)
        self.reaction(
            self.act,
            triggers=[t, self.inp],
            effects=[self.out],
            deadline=deadline,
            handler=lambda: self.out.set(("late", self.tag.time)),
        )

    def act(self) -> None:
        self.elapse(2 * MSEC)
        self.out.set(("on time", self.inp.value))


class Coach(Reactor):
    def __init__(self, names: tuple[str, ...], costs: tuple[int, ...]) -> None:
        super().__init__("main")
        self.calls = [Call(names[i], self, costs[i], 100 * MSEC) for i in range(3)]
        self.bounds = [Bound(names[3 + i], self, (5 + 10 * i) * MSEC, 100 * MSEC) for i in (0, 1)]
        self.spare = Call(names[5], self, costs[3], 150 * MSEC)
        self.connect(self.calls[0].out, self.bounds[0].inp, after=0)
        self.connect(self.calls[1].out, self.bounds[1].inp)


@SETTINGS
@given(
    names=st.permutations(POOL),
    costs=st.tuples(*[st.sampled_from([0, 3 * MSEC, 20 * MSEC, 50 * MSEC])] * 4),
)
def test_permuted_names_change_nothing(names: tuple[str, ...], costs: tuple[int, ...]) -> None:
    reference = execute(Coach(POOL, costs), {"main": "main"} | _by_position(POOL), 1 * SEC)
    renamed = execute(Coach(names, costs), {"main": "main"} | _by_position(names), 1 * SEC)
    same(reference, renamed)


def _by_position(names: tuple[str, ...]) -> dict[str, str]:
    return {f"main.{n}": f"main.#{i}" for i, n in enumerate(names)}


def test_the_program_has_decisions_to_compare() -> None:
    """Not vacuous: a 50 ms call with a zero-delay answer makes its reader late at microstep
    1 (an inherent miss), while at the timer tags both deadline-bound reactions run first."""
    observed = execute(
        Coach(POOL, (50 * MSEC, 0, 0, 0)), {"main": "main"} | _by_position(POOL), 1 * SEC
    )
    assert observed.misses == [
        (Tag(n * 100 * MSEC, 1), "main.#3.act", 54 * MSEC, "start") for n in range(10)
    ]


# ------------------------------------------------- generated programs, renamed

NAME = st.text("abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=6).map(lambda s: "n" + s)


@st.composite
def renamings(draw: st.DrawFn, spec: ReactorSpec) -> ReactorSpec:
    """``spec`` with every reactor below the top renamed (siblings keep distinct names)."""

    def rename(s: ReactorSpec) -> ReactorSpec:
        fresh = draw(
            st.lists(
                NAME.filter(lambda n: not keyword.iskeyword(n)),
                min_size=len(s.children),
                max_size=len(s.children),
                unique=True,
            )
        )
        new = dict(zip((c.name for c in s.children), fresh, strict=True))

        def ref(r: tuple[str, str]) -> tuple[str, str]:
            return (new.get(r[0], r[0]) if r[0] else "", r[1])

        return replace(
            s,
            children=tuple(replace(rename(c), name=new[c.name]) for c in s.children),
            connections=tuple(
                replace(c, source=ref(c.source), destination=ref(c.destination))
                for c in s.connections
            ),
            reactions=tuple(
                replace(
                    r,
                    triggers=tuple(ref(t) for t in r.triggers),
                    sources=tuple(ref(x) for x in r.sources),
                    writes=tuple(ref(w) for w in r.writes),
                )
                for r in s.reactions
            ),
        )

    return rename(spec)


def _paths(a: ReactorSpec, b: ReactorSpec, pa: str, pb: str, out: dict[str, str]) -> None:
    """Map each reactor path of ``b`` to the one of ``a`` in the same place."""
    out[pb] = pa
    for ca, cb in zip(a.children, b.children, strict=True):
        _paths(ca, cb, f"{pa}.{ca.name}", f"{pb}.{cb.name}", out)


@SETTINGS
@given(st.data())
def test_renamed_generated_programs_do_the_same(data: st.DataObject) -> None:
    spec = data.draw(programs(), label="program")
    renamed = data.draw(renamings(spec), label="renamed")
    identity: dict[str, str] = {}
    _paths(spec, spec, "main", "main", identity)
    back: dict[str, str] = {}
    _paths(spec, renamed, "main", "main", back)
    same(execute(build(spec), identity, TIMEOUT), execute(build(renamed), back, TIMEOUT))
