"""A wrongly wired program fails at construction or assembly, naming the culprit; a reaction
touching what it did not declare fails when it does so."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from replaykit.errors import (
    CycleError,
    PhaseError,
    ReplayKitError,
    UndeclaredEffectError,
    ValidationError,
)
from replaykit.reactor import MSEC, Environment, Reactor, SimulatedClock


class Pass(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(self.forward, triggers=[self.inp], effects=[self.out])

    def forward(self) -> None:
        self.out.set(self.inp.value)


class Main(Reactor):
    """A top-level reactor whose body is given as a function of itself."""

    def __init__(self, build: Callable[[Main], None]) -> None:
        super().__init__("main")
        build(self)


def assemble(build: Callable[[Main], None]) -> Environment:
    return Environment(Main(build), clock=SimulatedClock(), fast=True)


def run(build: Callable[[Main], None]) -> Environment:
    env = assemble(build)
    env.run()
    return env


# ------------------------------------------------------------------ zero-delay cycles


def two_in_a_ring(m: Main, after: int | None = None) -> None:
    m.a = Pass("a", m)
    m.b = Pass("b", m)
    m.connect(m.a.out, m.b.inp)
    m.connect(m.b.out, m.a.inp, after=after)


def test_zero_delay_cycle_named_at_assembly():
    with pytest.raises(CycleError) as info:
        assemble(two_in_a_ring)
    assert str(info.value) == (
        "zero-delay cycle: main.b.forward -> main.b.out -> main.a.inp -> main.a.forward"
        " -> main.a.out -> main.b.inp -> main.b.forward"
    )
    assert info.value.cycle[0] == info.value.cycle[-1] == "main.b.forward"
    assert isinstance(info.value, ValidationError)
    assert isinstance(info.value, ReplayKitError)


@pytest.mark.parametrize("after", [0, 5 * MSEC])
def test_a_delay_breaks_the_cycle(after):
    env = assemble(lambda m: two_in_a_ring(m, after))
    assert {r.fqn: r.level for r in env.reactions} == {"main.a.forward": 0, "main.b.forward": 1}


def test_cycle_through_a_container_is_named_with_its_inner_reaction():
    def build(m: Main) -> None:
        m.w = Reactor("w", m)
        m.w.inp = m.w.input("inp")
        m.w.out = m.w.output("out")
        m.w.p = Pass("p", m.w)
        m.w.connect(m.w.inp, m.w.p.inp)
        m.w.connect(m.w.p.out, m.w.out)
        m.q = Pass("q", m)
        m.connect(m.w.out, m.q.inp)
        m.connect(m.q.out, m.w.inp)

    with pytest.raises(CycleError) as info:
        assemble(build)
    assert str(info.value) == (
        "zero-delay cycle: main.w.p.forward -> main.w.p.out -> main.q.inp -> main.q.forward"
        " -> main.q.out -> main.w.p.inp -> main.w.p.forward"
    )


def test_reaction_feeding_itself_is_a_cycle():
    def build(m: Main) -> None:
        m.p = Pass("p", m)
        m.connect(m.p.out, m.p.inp)

    with pytest.raises(CycleError) as info:
        assemble(build)
    assert str(info.value) == (
        "zero-delay cycle: main.p.forward -> main.p.out -> main.p.inp -> main.p.forward"
    )


class Ordered(Reactor):
    """Its first reaction reads ``inp``; its second writes ``out`` (declaration order)."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(lambda: None, triggers=[self.inp], name="read")
        self.reaction(
            lambda: self.out.set(1), triggers=[self.startup], effects=[self.out], name="write"
        )


def test_declaration_order_can_close_a_cycle():
    """LF's causality loop: out depends on the reaction after the one reading inp."""

    def build(m: Main) -> None:
        m.o = Ordered("o", m)
        m.p = Pass("p", m)
        m.connect(m.o.out, m.p.inp)
        m.connect(m.p.out, m.o.inp)

    with pytest.raises(CycleError) as info:
        assemble(build)
    assert str(info.value) == (
        "zero-delay cycle: main.o.write -> main.o.out -> main.p.inp -> main.p.forward"
        " -> main.p.out -> main.o.inp -> main.o.read -> main.o.write"
    )


# ------------------------------------------------------------------ undeclared effects


def test_writing_an_undeclared_port():
    def build(m: Main) -> None:
        m.out = m.output("out")
        m.reaction(lambda: m.out.set(1), triggers=[m.startup], name="sneaky")

    with pytest.raises(UndeclaredEffectError) as info:
        run(build)
    assert str(info.value) == "reaction main.sneaky writes main.out, which is not a declared effect"
    assert (info.value.reaction, info.value.target) == ("main.sneaky", "main.out")


def test_scheduling_an_undeclared_action():
    def build(m: Main) -> None:
        m.a = m.logical_action("a")
        m.reaction(lambda: m.a.schedule(0), triggers=[m.startup], name="sneaky")

    with pytest.raises(UndeclaredEffectError, match=r"^reaction main.sneaky writes main.a, "):
        run(build)


def test_setting_an_undeclared_mode():
    def build(m: Main) -> None:
        one = m.mode("One", initial=True)
        two = m.mode("Two")
        with one:
            m.reaction(lambda: m.set_mode(two), triggers=[m.startup], name="sneaky")

    with pytest.raises(UndeclaredEffectError) as info:
        run(build)
    assert str(info.value) == (
        "reaction main.sneaky writes main.Two, which is not a declared mode transition"
    )


def test_writing_a_port_before_assembly():
    m = Main(lambda m: setattr(m, "out", m.output("out")))
    with pytest.raises(PhaseError, match=r"main\.out written before the program was assembled"):
        m.out.set(1)


# ------------------------------------------------------------------ wiring


def test_input_fed_by_two_connections():
    def build(m: Main) -> None:
        m.a1 = Pass("a1", m)
        m.a2 = Pass("a2", m)
        m.b = Pass("b", m)
        m.connect(m.a1.out, m.b.inp)
        m.connect(m.a2.out, m.b.inp)

    with pytest.raises(ValidationError) as info:
        Main(build)
    assert (
        str(info.value) == "input main.b.inp is fed by two connections: main.a1.out and main.a2.out"
    )


def test_port_fed_by_a_connection_and_written_by_a_reaction():
    def build(m: Main) -> None:
        m.a = Pass("a", m)
        m.b = Pass("b", m)
        m.connect(m.a.out, m.b.inp)
        m.reaction(lambda: m.b.inp.set(1), triggers=[m.startup], effects=[m.b.inp], name="poke")

    with pytest.raises(ValidationError) as info:
        assemble(build)
    assert str(info.value) == "port main.b.inp is written by main.poke and also fed by main.a.out"


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda m: (m.input("x"), m.output("x")),
            "duplicate name main.x",
        ),
        (
            lambda m: (Pass("p", m), m.timer("p")),
            "duplicate name main.p",
        ),
        (
            lambda m: (Pass("p", m), Pass("p", m)),
            "duplicate name main.p",
        ),
        (
            lambda m: m.logical_action("startup"),
            "main.startup: 'startup' is a reserved name",
        ),
        (
            lambda m: Pass("not valid", m),
            "reactor name 'not valid' is not an identifier",
        ),
        (
            lambda m: m.reaction(lambda: None, triggers=[]),
            "a reaction of main has no triggers",
        ),
        (
            lambda m: m.reaction(lambda: None, triggers=[m.startup], deadline=5),
            "a reaction of main: a deadline needs a handler",
        ),
        (
            lambda m: m.connect(Pass("a", m).out, Pass("b", m).inp, after=-1),
            "main.a.out -> main.b.inp: negative delay",
        ),
    ],
)
def test_declaration_errors(build, message):
    with pytest.raises(ValidationError) as info:
        Main(build)
    assert str(info.value) == message


def two_modes(initial: tuple[bool, bool]) -> Callable[[Main], None]:
    def build(m: Main) -> None:
        m.c = Reactor("c", m)
        for name, flag in zip(("One", "Two"), initial):
            m.c.mode(name, initial=flag)

    return build


@pytest.mark.parametrize(("initial", "has"), [((False, False), "none"), ((True, True), "One, Two")])
def test_modal_reactor_needs_exactly_one_initial_mode(initial, has):
    with pytest.raises(ValidationError) as info:
        assemble(two_modes(initial))
    assert str(info.value) == f"modal reactor main.c needs exactly one initial mode (has: {has})"


def test_modes_do_not_nest_inside_one_reactor():
    def build(m: Main) -> None:
        with m.mode("One", initial=True), m.mode("Two"):
            pass

    with pytest.raises(ValueError, match=r"mode main\.Two: modes do not nest inside one reactor"):
        Main(build)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            # A container's own output cannot be a connection's source...
            lambda m: (setattr(m, "o", m.output("o")), m.connect(m.o, Pass("p", m).inp)),
            "connection in main: source main.o must be an input of main or an output of one "
            "of its children",
        ),
        (
            # ...nor a child's input.
            lambda m: m.connect(Pass("p", m).inp, Pass("q", m).inp),
            "connection in main: source main.p.inp must be an input of main or an output of "
            "one of its children",
        ),
        (
            # A container's own input cannot be a destination.
            lambda m: m.connect(Pass("p", m).out, m.input("i")),
            "connection in main: destination main.i must be an output of main or an input of "
            "one of its children",
        ),
        (
            # Connections cannot skip a level of the hierarchy.
            lambda m: (
                setattr(m, "w", Reactor("w", m)),
                setattr(m.w, "p", Pass("p", m.w)),
                m.connect(m.w.p.out, Pass("q", m).inp),
            ),
            "connection in main: source main.w.p.out must be an input of main or an output of "
            "one of its children",
        ),
    ],
)
def test_illegal_connection_ends(build, message):
    with pytest.raises(ValidationError) as info:
        assemble(build)
    assert str(info.value) == message


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda m: (
                setattr(m, "a", Pass("a", m)),
                setattr(m, "b", Pass("b", m)),
                m.a.reaction(lambda: None, triggers=[m.b.inp], name="peek"),
            ),
            "reaction main.a.peek cannot be triggered by main.b.inp",
        ),
        (
            lambda m: (
                setattr(m, "a", Pass("a", m)),
                m.reaction(lambda: None, triggers=[m.startup], effects=[m.a.out], name="w"),
            ),
            "reaction main.w cannot write main.a.out: an effect must be an output of main or "
            "an input of one of its children",
        ),
        (
            lambda m: (
                setattr(m, "a", Pass("a", m)),
                setattr(m.a, "act", m.a.logical_action("act")),
                m.reaction(lambda: None, triggers=[m.startup], effects=[m.a.act], name="s"),
            ),
            "reaction main.s cannot schedule main.a.act of another reactor",
        ),
        (
            lambda m: (
                setattr(m, "c", Reactor("c", m)),
                setattr(m, "one", m.c.mode("One", initial=True)),
                m.reaction(lambda: None, triggers=[m.startup], effects=[m.one], name="s"),
            ),
            "reaction main.s cannot switch to main.c.One of another reactor",
        ),
        (
            lambda m: (
                setattr(m, "w", Reactor("w", m)),
                setattr(m.w, "p", Pass("p", m.w)),
                m.reaction(lambda: None, triggers=[m.startup], sources=[m.w.p.out], name="r"),
            ),
            "reaction main.r cannot read main.w.p.out",
        ),
    ],
)
def test_illegal_triggers_and_effects(build, message):
    with pytest.raises(ValidationError) as info:
        assemble(build)
    assert str(info.value) == message


# ------------------------------------------------------------------ phases


def test_connecting_after_assembly():
    main = Main(lambda m: (setattr(m, "a", Pass("a", m)), setattr(m, "b", Pass("b", m))))
    Environment(main, clock=SimulatedClock())
    with pytest.raises(PhaseError) as info:
        main.connect(main.a.out, main.b.inp)
    assert str(info.value) == (
        "cannot connect main.a.out -> main.b.inp in main: the program is already assembled"
    )


@pytest.mark.parametrize(
    ("declare", "what"),
    [
        (lambda m: m.input("late"), "declare late in main"),
        (lambda m: Pass("late", m), "add a child in main"),
        (lambda m: m.reaction(lambda: None, triggers=[m.startup]), "declare a reaction in main"),
        (lambda m: m.mode("Late"), "declare mode Late in main"),
    ],
)
def test_declaring_after_assembly(declare, what):
    main = Main(lambda m: None)
    Environment(main, clock=SimulatedClock())
    with pytest.raises(PhaseError) as info:
        declare(main)
    assert str(info.value) == f"cannot {what}: the program is already assembled"


def test_a_program_is_assembled_once_and_an_environment_runs_once():
    main = Main(lambda m: None)
    env = Environment(main, clock=SimulatedClock(), fast=True)
    with pytest.raises(ValidationError, match="main is already assembled into an environment"):
        Environment(main, clock=SimulatedClock())
    env.run()
    with pytest.raises(PhaseError, match="an environment runs once"):
        env.run()


def test_only_a_top_level_reactor_is_assembled():
    main = Main(lambda m: setattr(m, "a", Pass("a", m)))
    with pytest.raises(ValidationError, match=r"^main.a is not a top-level reactor$"):
        Environment(main.a, clock=SimulatedClock())


def test_check_deadline_outside_a_reaction():
    env = assemble(lambda m: None)
    with pytest.raises(PhaseError, match="check_deadline\\(\\) called outside a reaction"):
        env.check_deadline()
