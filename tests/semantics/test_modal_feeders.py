"""Mode-exclusive feeders, modal multiports and modal banks (LF: modal_models/ConvertCaseTest,
MultipleOutputFeeder_2Connections, MultipleOutputFeeder_ReactionConnections, ModalMultiport,
ModalMultiportBank, BanksCount3ModesSimple, BanksCount3ModesComplex, BanksModalStateReset).

A port may be fed from mutually exclusive modes of one reactor: by two connections, or by a
connection and a reaction. Only the active mode's feeder carries values (lfc turns each such
connection into a forwarding reaction in its mode, and so does assembly). Each program is
checked by LF's own ``TraceTesting`` reactor against the trace table of its LF source, copied
verbatim: rows of (time since the previous row, then present and value per event channel).
"""

from __future__ import annotations

from typing import Any

import pytest

from replaykit.errors import ValidationError
from replaykit.reactor import MSEC, SEC, Reactor
from tests.semantics.lf import TraceTesting, check
from tests.semantics.test_modes import ModalStateReset, ModalStateResetAuto


def run_traced(run: Any, main: Reactor, timeout: int) -> Any:
    env = run(main, timeout=timeout, fast=False)
    test = main.test  # type: ignore[attr-defined]
    assert test.done(), f"trace used {test.trace_idx} of {len(test.trace)} entries"
    return env


# -------------------------------------------------------------------- ConvertCaseTest


class Converter(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.raw = self.input("raw")
        self.converted = self.output("converted")
        upper = self.mode("Upper", initial=True)
        lower = self.mode("Lower")
        with upper:
            self.reaction(
                lambda: self.convert(str.upper, lower),
                triggers=[self.raw],
                effects=[self.converted, lower],
            )
        with lower:
            self.reaction(
                lambda: self.convert(str.lower, upper),
                triggers=[self.raw],
                effects=[self.converted, upper],
            )

    def convert(self, case: Any, other: Any) -> None:
        character = case(self.raw.value)
        self.converted.set(character)
        if character == " ":
            self.set_mode(other)


class Processor(Reactor):
    """ResetProcessor (``history=False``) and HistoryProcessor."""

    def __init__(self, name: str, parent: Reactor, history: bool) -> None:
        super().__init__(name, parent)
        self.discard = self.input("discard")
        self.character = self.input("character")
        self.converted = self.output("converted")
        converting = self.mode("Converting", initial=True)
        discarding = self.mode("Discarding")
        with converting:
            self.converter = Converter("converter", self)
            self.connect(self.character, self.converter.raw)
            self.connect(self.converter.converted, self.converted)
            self.reaction(
                lambda: self.set_mode(discarding), triggers=[self.discard], effects=[discarding]
            )
        with discarding:
            self.reaction(
                lambda: self.converted.set("_"),
                triggers=[self.character],
                effects=[self.converted],
            )
            self.reaction(
                lambda: self.set_mode(converting, history=history),
                triggers=[self.character],
                effects=[converting],
            )


class InputFeeder(Reactor):
    def __init__(self, name: str, parent: Reactor, message: str) -> None:
        super().__init__(name, parent)
        self.message = message
        self.idx = 0
        self.character = self.output("character")
        t = self.timer("t", 0, 250 * MSEC)
        self.reaction(self.feed, triggers=[t], effects=[self.character])

    def feed(self) -> None:
        if self.idx < len(self.message):
            self.character.set(self.message[self.idx])
            self.idx += 1


class ConvertCaseTest(Reactor):
    def __init__(self, printed: list[Any]) -> None:
        super().__init__("main")
        stepper = self.timer("stepper", 500 * MSEC, 1 * SEC)
        self.feeder = InputFeeder("feeder", self, "Hello World!")
        self.reset_processor = Processor("reset_processor", self, history=False)
        self.history_processor = Processor("history_processor", self, history=True)
        self.connect(self.feeder.character, self.reset_processor.character)
        self.connect(self.feeder.character, self.history_processor.character)
        # fmt: off
        self.test = TraceTesting("test", self, 2, [
            0, True, 'H', True, 'H',
            250000000, True, 'E', True, 'E',
            250000000, True, 'L', True, 'L',
            250000000, True, '_', True, '_',
            250000000, True, 'O', True, 'O',
            250000000, True, ' ', True, ' ',
            250000000, True, 'w', True, 'w',
            250000000, True, '_', True, '_',
            250000000, True, 'R', True, 'r',
            250000000, True, 'L', True, 'l',
            250000000, True, 'D', True, 'd',
            250000000, True, '_', True, '_'
        ])
        # fmt: on
        rp, hp = self.reset_processor, self.history_processor
        self.connect([rp.converted, hp.converted], self.test.events)
        self.reaction(
            lambda: (rp.discard.set(True), hp.discard.set(True)),
            triggers=[stepper],
            effects=[rp.discard, hp.discard],
        )
        self.reaction(
            lambda: printed.append(("Reset", rp.converted.value)), triggers=[rp.converted]
        )
        self.reaction(
            lambda: printed.append(("History", hp.converted.value)), triggers=[hp.converted]
        )


def test_convert_case(run):
    printed: list[Any] = []
    env = run_traced(run, ConvertCaseTest(printed), 4 * SEC)
    assert "".join(v for k, v in printed if k == "Reset") == "HEL_O w_RLD_"
    assert "".join(v for k, v in printed if k == "History") == "HEL_O w_rld_"
    # The connection in Converting became a forwarding reaction in that mode.
    forward = [r for r in env.reactions if r.name.startswith("connection_")]
    assert sorted((r.fqn, r.mode.fqn if r.mode else None) for r in forward) == [
        ("main.history_processor.connection_1", "main.history_processor.Converting"),
        ("main.reset_processor.connection_1", "main.reset_processor.Converting"),
    ]


# ----------------------------------------------------------- MultipleOutputFeeder_*


class Counter(Reactor):
    def __init__(self, name: str, parent: Reactor, period: int) -> None:
        super().__init__(name, parent)
        self.value = self.output("value")
        t = self.timer("t", 0, period)
        self.reset_state("curval", 0)
        self.reaction(self.count, triggers=[t], effects=[self.value])

    def count(self) -> None:
        self.value.set(self.curval)
        self.curval += 1


class Modal(Reactor):
    """Both MultipleOutputFeeder programs: in Two, a connection or a reaction feeds count."""

    def __init__(self, name: str, parent: Reactor, by_reaction: bool) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.count = self.output("count")
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        with one:
            counter1 = Counter("counter1", self, 250 * MSEC)
            self.connect(counter1.value, self.count)
            self.reaction(lambda: self.set_mode(two), triggers=[self.next], effects=[two])
        with two:
            counter2 = Counter("counter2", self, 100 * MSEC)
            if by_reaction:
                self.reaction(
                    lambda: self.count.set(counter2.value.value * 10),
                    triggers=[counter2.value],
                    effects=[self.count],
                )
            else:
                self.connect(counter2.value, self.count)
            self.reaction(
                lambda: self.set_mode(one, history=True), triggers=[self.next], effects=[one]
            )


class Feeders(Reactor):
    def __init__(self, by_reaction: bool, printed: list[Any]) -> None:
        super().__init__("main")
        stepper = self.timer("stepper", 500 * MSEC, 500 * MSEC)
        self.modal = Modal("modal", self, by_reaction)
        k = 10 if by_reaction else 1
        # fmt: off
        self.test = TraceTesting("test", self, 1, [
            0,1,0,
            250000000,1,1,
            250000000,1,2,
            0,1,0,
            100000000,1,1 * k,
            100000000,1,2 * k,
            100000000,1,3 * k,
            100000000,1,4 * k,
            100000000,1,5 * k,
            250000000,1,3,
            250000000,1,4,
            0,1,0,
            100000000,1,1 * k,
            100000000,1,2 * k,
            100000000,1,3 * k,
            100000000,1,4 * k,
            100000000,1,5 * k
        ])
        # fmt: on
        self.connect(self.modal.count, self.test.events)
        self.reaction(
            lambda: self.modal.next.set(True), triggers=[stepper], effects=[self.modal.next]
        )
        self.reaction(lambda: printed.append(self.modal.count.value), triggers=[self.modal.count])


@pytest.mark.parametrize("by_reaction", [False, True], ids=["2Connections", "Reaction"])
def test_multiple_output_feeders(run, by_reaction):
    printed: list[Any] = []
    run_traced(run, Feeders(by_reaction, printed), 2 * SEC)
    assert len(printed) == 17


# ------------------------------------------------------ ModalMultiport(Bank)


class Destination(Reactor):
    def __init__(self, name: str, parent: Reactor, n_inputs: int = 2) -> None:
        super().__init__(name, parent)
        self.n_inputs = n_inputs
        self.req = self.input("req", n_inputs)
        self.rsp = self.output("rsp", n_inputs)
        self.reaction(self.respond, triggers=[self.req], effects=[self.rsp])

    def respond(self) -> None:
        for n in range(self.n_inputs):
            if self.req[n].is_present:
                self.rsp[n].set(self.req[n].value)


class Source(Reactor):
    def __init__(self, name: str, parent: Reactor, n_ports: int, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.n_ports, self.log = n_ports, log
        self.req = self.output("req", n_ports)
        self.rsp = self.input("rsp", n_ports)
        t = self.timer("t", 0, 1 * MSEC)
        self.reaction(self.send, triggers=[t], effects=[self.req])
        self.reaction(self.receive, triggers=[self.rsp])

    def send(self) -> None:
        for n in range(self.n_ports):
            self.req[n].set(n)

    def receive(self) -> None:
        for n in range(self.n_ports):
            self.log.append((self.tag, n, self.rsp[n].value))
            check(self.rsp[n].value == n, f"Expected {n}")


class Selector(Reactor):
    def __init__(self, name: str, parent: Reactor, n_ports: int, n_dest: int | None) -> None:
        super().__init__(name, parent)
        self.in_req = self.input("in_req", n_ports)
        self.out_rsp = self.output("out_rsp", n_ports)
        dst_1 = self.mode("DST_1", initial=True)
        dst_2 = self.mode("DST_2")
        for mode in (dst_1, dst_2):
            with mode:
                dst: Any = (
                    Destination(f"dst{mode.name[-1]}", self)
                    if n_dest is None
                    else self.bank(f"dst{mode.name[-1]}", n_dest, Destination)
                )
                self.connect(self.in_req, dst.req)
                self.connect(dst.rsp, self.out_rsp)
                if mode is dst_1:
                    self.reaction(
                        lambda: self.set_mode(dst_2), triggers=[self.startup], effects=[dst_2]
                    )


@pytest.mark.parametrize("bank", [False, True], ids=["ModalMultiport", "ModalMultiportBank"])
def test_modal_multiport(run, bank):
    log: list[Any] = []
    n_ports = 4 if bank else 2

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.src = Source("src", self, n_ports, log)
            self.sel = Selector("sel", self, n_ports, 2 if bank else None)
            self.connect(self.src.req, self.sel.in_req)
            self.connect(self.sel.out_rsp, self.src.rsp)

    run(Main(), timeout=1 * MSEC)
    # At 0 DST_1 answers; from (0, 1) DST_2 is active and answers at 1 ms.
    assert log == [((t, 0), n, n) for t in (0, 1 * MSEC) for n in range(n_ports)]


# ----------------------------------------------------------------- modal banks


class CounterCycle(Reactor):
    """LF Count3Modes' CounterCycle."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.count = self.output("count")
        modes = [self.mode(n, initial=n == "One") for n in ("One", "Two", "Three")]
        for i, mode in enumerate(modes):
            target = modes[(i + 1) % 3]
            with mode:
                self.reaction(
                    lambda n=i + 1, t=target: (self.count.set(n), self.set_mode(t)),
                    triggers=[self.next],
                    effects=[self.count, target],
                )


def test_banks_count3_modes_simple(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            stepper = self.timer("stepper", 0, 250 * MSEC)
            self.counters = self.bank("counters", 3, CounterCycle)
            # fmt: off
            self.test = TraceTesting("test", self, 3, [
                0,1,1,1,1,1,1,
                250000000,1,2,1,2,1,2,
                250000000,1,3,1,3,1,3,
                250000000,1,1,1,1,1,1,
                250000000,1,2,1,2,1,2,
                250000000,1,3,1,3,1,3,
                250000000,1,1,1,1,1,1,
                250000000,1,2,1,2,1,2,
                250000000,1,3,1,3,1,3
            ])
            # fmt: on
            self.connect(self.counters.count, self.test.events)
            self.reaction(self.step, triggers=[stepper], effects=[self.counters.next])

        def step(self) -> None:
            for counter in self.counters:
                counter.next.set(True)

    run_traced(run, Main(), 2 * SEC)


class MetaCounter(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.always = self.output("always", 2)
        self.mode1 = self.output("mode1", 2)
        self.mode2 = self.output("mode2", 2)
        self.neverp = self.output("neverp", 2)
        outer = self.bank("outer_counters", 2, CounterCycle)
        self.connect(self.next, outer.next, broadcast=True)
        self.connect(outer.count, self.always)
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        three = self.mode("Three")
        with one:
            c1 = self.bank("mode1_counters", 2, CounterCycle)
            self.connect(self.next, c1.next, broadcast=True)
            self.connect(c1.count, self.mode1)
            t1 = self.timer("t1", 500 * MSEC, 250 * MSEC)
            self.reaction(lambda: self.set_mode(two), triggers=[t1], effects=[two])
        with two:
            c2 = self.bank("mode2_counters", 2, CounterCycle)
            self.connect(self.next, c2.next, broadcast=True)
            self.connect(c2.count, self.mode2)
            t2 = self.timer("t2", 500 * MSEC, 250 * MSEC)
            self.reaction(lambda: self.set_mode(one, history=True), triggers=[t2], effects=[one])
        with three:
            c3 = self.bank("mode3_counters", 2, CounterCycle)
            self.connect(self.next, c3.next, broadcast=True)
            self.connect(c3.count, self.neverp)


def test_banks_count3_modes_complex(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            stepper = self.timer("stepper", 0, 250 * MSEC)
            self.counters = self.bank("counters", 2, MetaCounter)
            # fmt: off
            self.test = TraceTesting("test", self, 16, [
                0,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,
                250000000,1,2,1,2,1,2,1,2,1,2,1,2,1,2,1,2,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,
                250000000,1,3,1,3,1,3,1,3,1,3,1,3,1,3,1,3,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,
                250000000,1,1,1,1,1,1,1,1,0,3,0,3,0,3,0,3,1,1,1,1,1,1,1,1,0,0,0,0,0,0,0,0,
                250000000,1,2,1,2,1,2,1,2,0,3,0,3,0,3,0,3,1,2,1,2,1,2,1,2,0,0,0,0,0,0,0,0,
                250000000,1,3,1,3,1,3,1,3,1,1,1,1,1,1,1,1,0,2,0,2,0,2,0,2,0,0,0,0,0,0,0,0,
                250000000,1,1,1,1,1,1,1,1,0,1,0,1,0,1,0,1,1,1,1,1,1,1,1,1,0,0,0,0,0,0,0,0,
                250000000,1,2,1,2,1,2,1,2,0,1,0,1,0,1,0,1,1,2,1,2,1,2,1,2,0,0,0,0,0,0,0,0,
                250000000,1,3,1,3,1,3,1,3,1,2,1,2,1,2,1,2,0,2,0,2,0,2,0,2,0,0,0,0,0,0,0,0,
                250000000,1,1,1,1,1,1,1,1,0,2,0,2,0,2,0,2,1,1,1,1,1,1,1,1,0,0,0,0,0,0,0,0,
                250000000,1,2,1,2,1,2,1,2,0,2,0,2,0,2,0,2,1,2,1,2,1,2,1,2,0,0,0,0,0,0,0,0,
                250000000,1,3,1,3,1,3,1,3,1,3,1,3,1,3,1,3,0,2,0,2,0,2,0,2,0,0,0,0,0,0,0,0,
                250000000,1,1,1,1,1,1,1,1,0,3,0,3,0,3,0,3,1,1,1,1,1,1,1,1,0,0,0,0,0,0,0,0
            ])
            # fmt: on
            c = self.counters
            self.connect([c.always, c.mode1, c.mode2, c.neverp], self.test.events)
            self.reaction(self.step, triggers=[stepper], effects=[c.next])

        def step(self) -> None:
            for i in range(len(self.counters)):
                self.counters[i].next.set(True)

    run_traced(run, Main(), 3 * SEC)


def test_banks_modal_state_reset(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            stepper = self.timer("stepper", 1 * SEC, 1 * SEC)
            self.reset1 = self.bank("reset1", 2, ModalStateReset)
            self.reset2 = self.bank("reset2", 2, ModalStateResetAuto)
            # fmt: off
            self.test = TraceTesting("test", self, 16, [
                    0,0,0,0,0,0,0,0,0,1,0,1,0,0,0,0,0,   0,0,0,0,0,0,0,0,1,0,1,0,0,0,0,0,
                250000000,0,0,0,0,0,0,0,0,1,1,1,1,0,0,0,0,   0,0,0,0,0,0,0,0,1,1,1,1,0,0,0,0,
                250000000,0,0,0,0,0,0,0,0,1,2,1,2,0,0,0,0,   0,0,0,0,0,0,0,0,1,2,1,2,0,0,0,0,
                250000000,0,0,0,0,0,0,0,0,1,3,1,3,0,0,0,0,   0,0,0,0,0,0,0,0,1,3,1,3,0,0,0,0,
                250000000,1,1,1,1,1,0,1,0,1,4,1,4,0,0,0,0,   1,1,1,1,1,0,1,0,1,4,1,4,0,0,0,0,
                    0,0,1,0,1,0,0,0,0,0,4,0,4,1,-2,1,-2, 0,1,0,1,0,0,0,0,0,4,0,4,1,-2,1,-2,
                250000000,0,1,0,1,0,0,0,0,0,4,0,4,1,-1,1,-1, 0,1,0,1,0,0,0,0,0,4,0,4,1,-1,1,-1,
                250000000,0,1,0,1,0,0,0,0,0,4,0,4,1,0,1,0,   0,1,0,1,0,0,0,0,0,4,0,4,1,0,1,0,
                250000000,0,1,0,1,0,0,0,0,0,4,0,4,1,1,1,1,   0,1,0,1,0,0,0,0,0,4,0,4,1,1,1,1,
                250000000,1,1,1,1,1,1,1,1,0,4,0,4,1,2,1,2,   1,1,1,1,1,1,1,1,0,4,0,4,1,2,1,2,
                250000000,0,1,0,1,0,1,0,1,1,5,1,5,0,2,0,2,   0,1,0,1,0,1,0,1,1,5,1,5,0,2,0,2,
                250000000,0,1,0,1,0,1,0,1,1,6,1,6,0,2,0,2,   0,1,0,1,0,1,0,1,1,6,1,6,0,2,0,2,
                250000000,0,1,0,1,0,1,0,1,1,7,1,7,0,2,0,2,   0,1,0,1,0,1,0,1,1,7,1,7,0,2,0,2,
                250000000,1,1,1,1,1,2,1,2,1,8,1,8,0,2,0,2,   1,1,1,1,1,2,1,2,1,8,1,8,0,2,0,2,
                    0,0,1,0,1,0,2,0,2,0,8,0,8,1,-2,1,-2, 0,1,0,1,0,2,0,2,0,8,0,8,1,-2,1,-2,
                250000000,0,1,0,1,0,2,0,2,0,8,0,8,1,-1,1,-1, 0,1,0,1,0,2,0,2,0,8,0,8,1,-1,1,-1,
                250000000,0,1,0,1,0,2,0,2,0,8,0,8,1,0,1,0,   0,1,0,1,0,2,0,2,0,8,0,8,1,0,1,0,
                250000000,0,1,0,1,0,2,0,2,0,8,0,8,1,1,1,1,   0,1,0,1,0,2,0,2,0,8,0,8,1,1,1,1,
                250000000,1,1,1,1,1,3,1,3,0,8,0,8,1,2,1,2,   1,1,1,1,1,3,1,3,0,8,0,8,1,2,1,2
            ])
            # fmt: on
            r1, r2 = self.reset1, self.reset2
            outputs = ("mode_switch", "count0", "count1", "count2")
            self.connect([b.port(o) for b in (r1, r2) for o in outputs], self.test.events)
            # Two reactions, as in LF ("separately because of #1278").
            for bank in (r1, r2):
                self.reaction(
                    lambda b=bank: [m.next.set(True) for m in b],
                    triggers=[stepper],
                    effects=[bank.next],
                )

    run_traced(run, Main(), 4 * SEC)


# ------------------------------------------------------------------- the rules


class Twice(Reactor):
    def __init__(self, name: str, parent: Reactor, how: str) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        a = self.mode("A", initial=True)
        b = self.mode("B")
        with a:
            self.connect(self.inp, self.out)
        if how == "same mode":
            with a:
                self.connect(self.inp, self.out)
        elif how == "outside modes":
            self.connect(self.inp, self.out)
        elif how == "reaction in the same mode":
            with a:
                self.reaction(lambda: None, triggers=[self.inp], effects=[self.out])
        elif how == "delayed":
            with b:
                self.connect(self.inp, self.out, after=5 * MSEC)


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("same mode", "output main.x.out is fed by two connections: main.x.inp and main.x.inp"),
        ("outside modes", "output main.x.out is fed by two connections: main.x.inp and main.x.inp"),
        (
            "reaction in the same mode",
            "port main.x.out is written by main.x.reaction_0 and also fed by main.x.inp",
        ),
        (
            "delayed",
            "<connection main.x.inp -> main.x.out after 5000000 ns in mode B> shares its "
            "destination with a feeder in another mode: only a connection without delay can "
            "(as in LF)",
        ),
    ],
)
def test_feeders_must_exclude_each_other(run, how, message):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.x = Twice("x", self, how)

    with pytest.raises(ValidationError) as info:
        run(Main())
    assert str(info.value) == message
