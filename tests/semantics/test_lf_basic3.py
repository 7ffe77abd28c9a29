"""LF's basic Python test programs, re-expressed (part 3: methods, parameters, hierarchy):
MethodMacros, Methods, MethodsRecursive, MethodsSameName, Minimal, MovingAverage,
MultipleContained, MultipleOutputs, NamedReaction, NativeListsAndTimes,
NestedTriggeredReactions, ParameterHierarchy, ParameterOverride, ParameterizedState,
ParentParamsAccessToChildInit, PeriodicDesugared, PingPong.

LF methods are Python methods; LF parameters are constructor arguments (``B(x=1) extends A``
is a subclass with its own default); state initialised from a parameter is an attribute.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Reactor
from tests.semantics.lf import check

Log = list[Any]


class Fib(Reactor):
    """MethodMacros' Fib: a method that may set the output it is given."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.foo = 2
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(
            lambda: self.fib(self.out, self.inp.value), triggers=[self.inp], effects=[self.out]
        )

    def fib(self, out: Any, n: int) -> int:
        result = 1
        if n > 1:
            result = self.add(self.fib(None, n - 1), self.fib(None, n - 2))
        if out is not None:
            out.set(result)
        return result

    def add(self, x: int, y: int) -> int:
        return x + y


def test_method_macros(run):
    answers = [1, 1, 2, 3, 5, 8, 13, 21, 34, 55, 89]

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.count = 0
            t = self.timer("t", 0, MSEC)
            self.fib = Fib("fib", self)
            self.reaction(
                lambda: self.fib.inp.set(self.count), triggers=[t], effects=[self.fib.inp]
            )
            self.reaction(self.check, triggers=[self.fib.out])

        def check(self) -> None:
            check(self.fib.out.value == answers[self.count], f"Expected {answers[self.count]}")
            self.count += 1

    main = Main()
    run(main, timeout=10 * MSEC)
    assert main.count == 11


def test_methods(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.foo = 2
            self.reaction(self.start, triggers=[self.startup])

        def get_foo(self) -> int:
            return self.foo

        def add(self, x: int) -> None:
            self.foo += x

        def start(self) -> None:
            check(self.get_foo() == 2, "Expected 2!")
            self.add(40)
            check(self.get_foo() == 42, "Expected 42!")

    main = Main()
    run(main)
    assert main.foo == 42


def test_methods_recursive(run):
    printed: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.reaction(
                lambda: printed.extend(self.fib(n) for n in range(1, 10)), triggers=[self.startup]
            )

        def fib(self, n: int) -> int:
            return 1 if n <= 1 else self.add(self.fib(n - 1), self.fib(n - 2))

        def add(self, x: int, y: int) -> int:
            return x + y

    run(Main())
    assert printed == [1, 2, 3, 5, 8, 13, 21, 34, 55]


def test_methods_same_name(run):
    class Adder(Reactor):
        def __init__(self, name: str, parent: Reactor | None = None) -> None:
            super().__init__(name, parent)
            self.foo = 2
            self.reaction(self.start, triggers=[self.startup])

        def add(self, x: int) -> None:
            self.foo += x

        def start(self) -> None:
            self.add(40)
            check(self.foo == 42, "Expected 42!")

    class Main(Adder):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Adder("a", self)

    main = Main()
    run(main)
    assert (main.foo, main.a.foo) == (42, 42)


def test_minimal(run):
    printed: Log = []

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.reaction(lambda: printed.append("Hello World."), triggers=[self.startup])

    env = run(Main())
    assert printed == ["Hello World."]
    assert env.tag == (0, 1)  # starvation: one microstep after the last tag


class DoubleTester(Reactor):
    """lib/Test.lf's TestDouble(expected)."""

    def __init__(self, name: str, parent: Reactor, expected: list[float]) -> None:
        super().__init__(name, parent)
        self.expected, self.count = expected, 0
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])

    def receive(self) -> None:
        check(self.inp.value == self.expected[self.count], f"Expected {self.expected[self.count]}")
        self.count += 1


def test_moving_average(run):
    class MASource(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.out = self.output("out")
            clock = self.timer("clock", 0, 200 * MSEC)
            self.reaction(self.send, triggers=[clock], effects=[self.out])

        def send(self) -> None:
            self.out.set(self.count)
            self.count += 1

    class MovingAverageImpl(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.delay_line = [0.0, 0.0, 0.0]
            self.index = 0
            self.inp = self.input("inp")
            self.out = self.output("out")
            self.reaction(self.average, triggers=[self.inp], effects=[self.out])

        def average(self) -> None:
            self.out.set((self.inp.value + sum(self.delay_line)) / 4.0)
            self.delay_line[self.index] = self.inp.value
            self.index = (self.index + 1) % 3

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.s = MASource("s", self)
            self.m = MovingAverageImpl("m", self)
            self.p = DoubleTester("p", self, [0.0, 0.25, 0.75, 1.5, 2.5, 3.5])
            self.connect(self.s.out, self.m.inp)
            self.connect(self.m.out, self.p.inp)

    main = Main()
    run(main, timeout=1 * SEC)
    assert main.p.count == 6


def test_multiple_contained(run):
    class Contained(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.trigger = self.output("trigger")
            self.in1 = self.input("in1")
            self.in2 = self.input("in2")
            self.reaction(
                lambda: self.trigger.set(42), triggers=[self.startup], effects=[self.trigger]
            )
            self.reaction(lambda: self.got(self.in1.value), triggers=[self.in1])
            self.reaction(lambda: self.got(self.in2.value), triggers=[self.in2])
            self.reaction(
                lambda: check(self.count == 2, "Should have received two inputs."),
                triggers=[self.shutdown],
            )

        def got(self, value: int) -> None:
            check(value == 42, "Expected 42.")
            self.count += 1

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            c = self.c = Contained("c", self)
            self.reaction(
                lambda: (c.in1.set(c.trigger.value), c.in2.set(c.trigger.value)),
                triggers=[c.trigger],
                effects=[c.in1, c.in2],
            )

    main = Main()
    run(main)
    assert main.c.count == 2


def test_multiple_outputs(run):
    seen: Log = []

    class C(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.x = self.output("x")
            self.z = self.output("z")
            t = self.timer("t", 0, 100 * MSEC)
            self.reaction(
                lambda: (self.x.set(42), self.z.set(44)), triggers=[t], effects=[self.x, self.z]
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.c = C("c", self)
            self.reaction(lambda: seen.append(self.c.z.value), triggers=[self.c.z])

    run(Main(), timeout=1 * SEC)
    assert seen == [44] * 11


def test_named_reaction(run):
    seen: Log = []

    class User(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.out = self.output("out")
            self.reaction(
                lambda: self.out.set("Hello, world!"), triggers=[self.startup], effects=[self.out]
            )

    class UI(User):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.current_value = self.input("current_value")
            self.reaction(
                lambda: seen.append(self.current_value.value),
                triggers=[self.current_value],
                name="u3",
            )

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.u = UI("u", self)
            self.connect(self.u.out, self.u.current_value)

    env = run(Main())
    assert seen == ["Hello, world!"]
    assert "main.u.u3" in [r.fqn for r in env.reactions]


def test_native_lists_and_times(run):
    class Main(Reactor):
        def __init__(
            self, x: int = 0, y: int = 0, z: int = MSEC, p: Any = (1, 2, 3, 4), q: Any = None
        ) -> None:
            super().__init__("main")
            q = [1 * MSEC, 2 * MSEC, 3 * MSEC] if q is None else q
            self.s, self.t, self.v, self.w = y, z, None, None
            tick = self.timer("tick", 0)
            self.timer("tock", 1 * SEC)
            self.timer("toe", z)
            self.baz, self.period = list(p), z
            self.bar = [1 * MSEC, 2 * MSEC, 3 * MSEC]
            self.notype = [1, 2, 3, 4]
            self.reaction(lambda: None, triggers=[tick])

    env = run(Main())
    assert env.tag == (SEC, 1)  # the last timer (tock) fires at 1 s; starvation after it


def test_nested_triggered_reactions(run):
    class Contained(Reactor):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.triggered = False
            self.inp = self.input("inp")
            self.reaction(lambda: setattr(self, "triggered", True), triggers=[self.inp])
            self.reaction(
                lambda: check(self.triggered, f"The {self.name} reaction was not triggered!"),
                triggers=[self.shutdown],
            )

    class Container(Contained):
        def __init__(self, name: str, parent: Reactor) -> None:
            super().__init__(name, parent)
            self.contained = Contained("contained", self)
            self.connect(self.inp, self.contained.inp)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            c = self.container = Container("container", self)
            self.reaction(lambda: c.inp.set(True), triggers=[self.startup], effects=[c.inp])

    main = Main()
    run(main)
    assert main.container.triggered and main.container.contained.triggered


def test_parameter_hierarchy(run):
    seen: Log = []

    class Deep(Reactor):
        def __init__(self, name: str, parent: Reactor, p0: int = 0) -> None:
            super().__init__(name, parent)
            self.p0 = p0
            self.reaction(self.start, triggers=[self.startup])

        def start(self) -> None:
            seen.append(self.p0)
            check(self.p0 == 42, f"Parameter value is {self.p0}. Should have been 42.")

    class Intermediate(Reactor):
        def __init__(self, name: str, parent: Reactor, p1: int = 10) -> None:
            super().__init__(name, parent)
            self.a0 = Deep("a0", self, p0=p1)

    class Another(Reactor):
        def __init__(self, name: str, parent: Reactor, p2: int = 20) -> None:
            super().__init__(name, parent)
            self.a1 = Intermediate("a1", self, p1=p2)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a2 = Another("a2", self, p2=42)

    run(Main())
    assert seen == [42]


def test_parameter_override(run):
    class A(Reactor):
        def __init__(self, name: str, parent: Reactor, x: int = 0) -> None:
            super().__init__(name, parent)
            self.x = x
            self.reaction(lambda: check(self.x == 1, f"x is {self.x}."), triggers=[self.startup])

    class B(A):
        def __init__(self, name: str, parent: Reactor, x: int = 1) -> None:
            super().__init__(name, parent, x)

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.b = B("b", self)

    run(Main())


def test_parameterized_state(run):
    class Foo(Reactor):
        def __init__(self, name: str, parent: Reactor, bar: int = 42) -> None:
            super().__init__(name, parent)
            self.baz = bar
            self.reaction(lambda: check(self.baz == 42, "Baz"), triggers=[self.startup])

    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.a = Foo("a", self)

    run(Main())


def test_parent_params_access_to_child_init(run):
    """A member's parameter expression reads the parent's ``bank_index`` and its own."""
    seen: Log = []
    table = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]

    class Child(Reactor):
        def __init__(self, name: str, parent: Reactor, parent_index: int, value: int) -> None:
            super().__init__(name, parent)
            self.parent_index, self.value = parent_index, value
            self.reaction(
                lambda: seen.append((self.bank_index, self.parent_index, self.value)),
                triggers=[self.startup],
            )

    class Parent(Reactor):
        def __init__(self, name: str, parent: Reactor, n_parents: int, n_children: int) -> None:
            super().__init__(name, parent)
            self.n_children = n_children
            self.c = self.bank(
                "c",
                n_children,
                Child,
                parent_index=self.bank_index,
                each=lambda i: {"value": table[(self.bank_index * self.n_children + i) % 10]},
            )

    class Main(Reactor):
        def __init__(self, n_parents: int = 2, per_parent_n_children: int = 3) -> None:
            super().__init__("main")
            self.p = self.bank("p", n_parents, Parent, n_parents, per_parent_n_children)

    run(Main())
    assert sorted(seen) == sorted(
        (c, p, table[(p * 3 + c) % 10]) for p in range(2) for c in range(3)
    )


def test_periodic_desugared(run):
    seen: Log = []

    class Main(Reactor):
        def __init__(self, offset: int = 0, period: int = 500 * MSEC) -> None:
            super().__init__("main")
            self.offset = offset
            self.init = self.logical_action("init", offset)
            self.recur = self.logical_action("recur", period)
            self.reaction(self.start, triggers=[self.startup], effects=[self.init, self.recur])
            self.reaction(self.hello, triggers=[self.init, self.recur], effects=[self.recur])

        def start(self) -> None:
            seen.append(self.tag)
            if self.offset == 0:
                self.recur.schedule(0)
            else:
                self.init.schedule(0)

        def hello(self) -> None:
            seen.append(self.tag)
            self.recur.schedule(0)

    run(Main(), timeout=1 * SEC)
    assert seen == [(0, 0), (500 * MSEC, 0), (1 * SEC, 0)]


class Ping(Reactor):
    def __init__(self, name: str, parent: Reactor, count: int = 10) -> None:
        super().__init__(name, parent)
        self.pings_left = count
        self.receive = self.input("receive")
        self.send = self.output("send")
        self.serve = self.logical_action("serve")
        self.reaction(self.ping, triggers=[self.startup, self.serve], effects=[self.send])
        self.reaction(self.pong, triggers=[self.receive], effects=[self.serve])

    def ping(self) -> None:
        self.send.set(self.pings_left)
        self.pings_left -= 1

    def pong(self) -> None:
        if self.pings_left > 0:
            self.serve.schedule(0)
        else:
            self.request_stop()


class Pong(Reactor):
    def __init__(self, name: str, parent: Reactor, expected: int = 10) -> None:
        super().__init__(name, parent)
        self.expected, self.count = expected, 0
        self.receive = self.input("receive")
        self.send = self.output("send")
        self.reaction(self.answer, triggers=[self.receive], effects=[self.send])
        self.reaction(
            lambda: check(self.count == self.expected, f"Pong received {self.count}"),
            triggers=[self.shutdown],
        )

    def answer(self) -> None:
        self.count += 1
        self.send.set(self.receive.value)


def test_ping_pong(run):
    class Main(Reactor):
        def __init__(self) -> None:
            super().__init__("main")
            self.ping = Ping("ping", self)
            self.pong = Pong("pong", self)
            self.connect(self.ping.send, self.pong.receive)
            self.connect(self.pong.send, self.ping.receive)

    main = Main()
    env = run(main)
    assert main.pong.count == 10
    assert env.tag == (0, 10)  # ten pings a microstep apart; stop one microstep after the last
