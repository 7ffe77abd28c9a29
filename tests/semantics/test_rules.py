"""What LF rejects at compile time, rejected at assembly with a message naming the culprit:
reading a port a reaction did not declare, and names that would hide the reactor API."""

from __future__ import annotations

import pytest

from replaykit.errors import ValidationError
from replaykit.reactor import Environment, Reactor, SimulatedClock


def assemble(main: Reactor) -> Environment:
    return Environment(main, clock=SimulatedClock())


class Undeclared(Reactor):
    def __init__(self, name: str, parent: Reactor, how: str) -> None:
        super().__init__(name, parent)
        self.how = how
        self.a = self.input("a")
        self.b = self.input("b")
        self.wide = self.input("wide", 2)
        self.out = self.output("out")
        if how:
            self.reaction(getattr(self, how), triggers=[self.a], effects=[self.out], name="body")

    def value(self) -> None:
        self.out.set(self.b.value)

    def presence(self) -> None:
        self.out.set(self.b.is_present)

    def channel(self) -> None:
        self.out.set(self.wide[1].value)

    def iteration(self) -> None:
        self.out.set([p.value for p in self.wide])

    def comprehension(self) -> None:
        self.out.set([self.b.value for _ in range(2)])


@pytest.mark.parametrize(
    ("how", "port"),
    [
        ("value", "main.u.b"),
        ("presence", "main.u.b"),
        ("channel", "main.u.wide"),
        ("iteration", "main.u.wide"),
        ("comprehension", "main.u.b"),
    ],
)
def test_reading_an_undeclared_port_is_refused(how, port):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.u = Undeclared("u", self, how)

    with pytest.raises(ValidationError) as info:
        assemble(Main())
    assert str(info.value) == (
        f"reaction main.u.body reads {port}, which it does not declare: "
        f"add it to the reaction's triggers or sources"
    )


def test_a_lambda_reading_a_child_port_it_did_not_declare_is_refused():
    class Child(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.other = self.output("other")
            self.reaction(
                lambda: (self.out.set(1), self.other.set(2)),
                triggers=[self.startup],
                effects=[self.out, self.other],
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            child = Child("c", self)
            self.reaction(lambda: print(child.other.value), triggers=[child.out])

    with pytest.raises(ValidationError, match=r"main\.reaction_0 reads main\.c\.other, "):
        assemble(Main())


def test_declared_reads_and_metadata_pass():
    class Fine(Undeclared):
        def body(self) -> None:
            # Triggers, sources and effects may be read; a multiport's width is no read.
            self.out.set((self.a.value, self.b.value, self.out.is_present, self.wide.width))

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.f = Fine("f", self, "")
            self.f._reactions.clear()
            self.f.reaction(
                self.f.body, triggers=[self.f.a], sources=[self.f.b], effects=[self.f.out]
            )

    assemble(Main())


def test_a_deadline_handler_is_checked_too():
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = self.input("a")
            self.b = self.input("b")
            self.reaction(lambda: None, triggers=[self.a], deadline=1, handler=lambda: self.b.value)

    with pytest.raises(ValidationError, match=r"reads main\.b, which it does not declare"):
        assemble(Main())


@pytest.mark.parametrize(
    "attribute",
    ["name", "fqn", "parent", "bank_index", "startup", "shutdown", "reset", "tag", "env"],
)
def test_identity_and_builtins_cannot_be_assigned(attribute):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            setattr(self, attribute, "x")

    with pytest.raises(ValidationError) as info:
        Main()
    assert str(info.value).startswith(f"main: cannot assign {attribute!r}, ")
    assert str(info.value).endswith("; give the attribute another name")


def test_a_subclass_member_hiding_the_api_is_refused():
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.reaction(self.body, triggers=[self.startup])

        def body(self) -> None:
            pass

        def shutdown(self) -> None:  # type: ignore[override]
            pass

    with pytest.raises(ValidationError) as info:
        assemble(Main())
    assert str(info.value) == (
        "test_a_subclass_member_hiding_the_api_is_refused.<locals>.Main.shutdown hides "
        "Reactor.shutdown (reactor main); give it another name"
    )
