"""Modal reactors (LF: modal_models/ModalTimers, ModalStateReset, ModalStateResetAuto,
ModalActions, ModalAfter, ModalCycleBreaker, ModalStartupShutdown, ModalNestedReactions,
MixedReactions, Count3Modes).

One initial mode; a transition set at (t, m) takes effect after that tag, so the new mode's
reactions run at (t, m + 1) at the earliest. A reset entry restarts the mode's timers,
reinitialises its reset state and drops its pending events; a history entry resumes
suspended events with the delay they had left.

LF's modal tests compare against a ``TraceTesting`` table of (time delta, present, value)
columns; here the same table is written as one row per tag: the outputs present there and
their values.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, SEC, Mode, Output, Reactor


def ms(n: int, micro: int = 0) -> tuple[int, int]:
    return (n * MSEC, micro)


class Traced(Reactor):
    """Main of every modal test: a stepper drives ``modal.next``; present outputs are traced."""

    def __init__(self, modal: type[Reactor], log: list[Any], first: int, period: int) -> None:
        super().__init__("main")
        self.log = log
        self.stepper = self.timer("stepper", first, period)
        self.modal = modal("modal", self)
        # Every output the modal reactor declared, in declaration order.
        self.watched: list[Output] = [p for p in self.modal._triggers if isinstance(p, Output)]
        self.reaction(self.step, triggers=[self.stepper], effects=[self.modal.next])
        self.reaction(self.trace, triggers=self.watched)

    def step(self) -> None:
        self.modal.next.set(True)

    def trace(self) -> None:
        present = {p.name: p.value for p in self.watched if p.is_present}
        self.log.append((self.tag, present))


class ModalTimers(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.mode_switch = self.output("mode_switch")
        self.timer1 = self.output("timer1")
        self.timer2 = self.output("timer2")
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        with one:
            t1 = self.timer("T1", 0, 750 * MSEC)
            self.reaction(lambda: self.timer1.set(1), triggers=[t1], effects=[self.timer1])
            self.reaction(
                lambda: self.switch(two, history=False),
                triggers=[self.next],
                effects=[two, self.mode_switch],
            )
        with two:
            t2 = self.timer("T2", 0, 750 * MSEC)
            self.reaction(lambda: self.timer2.set(1), triggers=[t2], effects=[self.timer2])
            self.reaction(
                lambda: self.switch(one, history=True),
                triggers=[self.next],
                effects=[one, self.mode_switch],
            )

    def switch(self, mode: Mode, history: bool) -> None:
        self.mode_switch.set(1)
        self.set_mode(mode, history=history)


def test_modal_timers(run, recorder):
    log: list[Any] = []
    run(Traced(ModalTimers, log, SEC, SEC), timeout=4 * SEC, observer=recorder)
    assert log == [
        (ms(0), {"timer1": 1}),
        (ms(750), {"timer1": 1}),
        (ms(1000), {"mode_switch": 1}),
        (ms(1000, 1), {"timer2": 1}),  # reset: T2 restarts with offset 0, one microstep on
        (ms(1750), {"timer2": 1}),
        (ms(2000), {"mode_switch": 1}),
        (ms(2500), {"timer1": 1}),  # history: T1 had 500 ms left when One was left at 1 s
        (ms(3000), {"mode_switch": 1}),
        (ms(3000, 1), {"timer2": 1}),
        (ms(3750), {"timer2": 1}),
        (ms(4000), {"mode_switch": 1}),
    ]
    assert recorder.modes == [
        (ms(1000), "main.modal.One", "main.modal.Two", False),
        (ms(2000), "main.modal.Two", "main.modal.One", True),
        (ms(3000), "main.modal.One", "main.modal.Two", False),
        (ms(4000), "main.modal.Two", "main.modal.One", True),
    ]


class ModalStateReset(Reactor):
    """LF ModalStateReset (``auto=False``: reset reactions) or ModalStateResetAuto."""

    auto = False

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.mode_switch = self.output("mode_switch")
        self.count0 = self.output("count0")
        self.count1 = self.output("count1")
        self.count2 = self.output("count2")
        self.counter0 = 0
        self.reaction(self.on_next, triggers=[self.next], effects=[self.count0])
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        with one:
            self.counter1 = 0
            t1 = self.timer("T1", 0, 250 * MSEC)
            self.reaction(self.reset_one, triggers=[self.reset])
            self.reaction(self.tick1, triggers=[t1], effects=[self.count1])
            self.reaction(
                lambda: self.switch(two, False),
                triggers=[self.next],
                effects=[two, self.mode_switch],
            )
        with two:
            if self.auto:
                self.reset_state("counter2", -2)
            else:
                self.counter2 = -2
                self.reaction(self.reset_two, triggers=[self.reset])
            t2 = self.timer("T2", 0, 250 * MSEC)
            self.reaction(self.tick2, triggers=[t2], effects=[self.count2])
            self.reaction(
                lambda: self.switch(one, True),
                triggers=[self.next],
                effects=[one, self.mode_switch],
            )

    def on_next(self) -> None:
        self.count0.set(self.counter0)
        self.counter0 += 1

    def reset_one(self) -> None:
        self.counter1 = 0

    def reset_two(self) -> None:
        self.counter2 = -2

    def tick1(self) -> None:
        self.count1.set(self.counter1)
        self.counter1 += 1

    def tick2(self) -> None:
        self.count2.set(self.counter2)
        self.counter2 += 1

    def switch(self, mode: Mode, history: bool) -> None:
        self.mode_switch.set(1)
        self.set_mode(mode, history=history)


class ModalStateResetAuto(ModalStateReset):
    auto = True


STATE_RESET_TRACE = [
    (ms(0), {"count1": 0}),
    (ms(250), {"count1": 1}),
    (ms(500), {"count1": 2}),
    (ms(750), {"count1": 3}),
    (ms(1000), {"mode_switch": 1, "count0": 0, "count1": 4}),
    (ms(1000, 1), {"count2": -2}),
    (ms(1250), {"count2": -1}),
    (ms(1500), {"count2": 0}),
    (ms(1750), {"count2": 1}),
    (ms(2000), {"mode_switch": 1, "count0": 1, "count2": 2}),
    (ms(2250), {"count1": 5}),  # history: counter1 kept, T1 resumes with 250 ms left
    (ms(2500), {"count1": 6}),
    (ms(2750), {"count1": 7}),
    (ms(3000), {"mode_switch": 1, "count0": 2, "count1": 8}),
    (ms(3000, 1), {"count2": -2}),  # reset: counter2 reinitialised
    (ms(3250), {"count2": -1}),
    (ms(3500), {"count2": 0}),
    (ms(3750), {"count2": 1}),
    (ms(4000), {"mode_switch": 1, "count0": 3, "count2": 2}),
]


def test_modal_state_reset_by_reset_reaction(run):
    log: list[Any] = []
    run(Traced(ModalStateReset, log, SEC, SEC), timeout=4 * SEC)
    assert log == STATE_RESET_TRACE


def test_modal_state_reset_automatic(run):
    log: list[Any] = []
    run(Traced(ModalStateResetAuto, log, SEC, SEC), timeout=4 * SEC)
    assert log == STATE_RESET_TRACE


class ModalActions(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.mode_switch = self.output("mode_switch")
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        for n, mode, other, history in ((1, one, two, False), (2, two, one, True)):
            sched = self.output(f"action{n}_sched")
            executed = self.output(f"action{n}_exec")
            with mode:
                t = self.timer(f"T{n}", 0, 750 * MSEC)
                delay = self.logical_action(f"delay{n}", min_delay=500 * MSEC)
                self.reaction(
                    lambda d=delay, s=sched: (d.schedule(0), s.set(1)),
                    triggers=[t],
                    effects=[delay, sched],
                )
                self.reaction(lambda e=executed: e.set(1), triggers=[delay], effects=[executed])
                self.reaction(
                    lambda o=other, h=history: self.switch(o, h),
                    triggers=[self.next],
                    effects=[other, self.mode_switch],
                )

    def switch(self, mode: Mode, history: bool) -> None:
        self.mode_switch.set(1)
        self.set_mode(mode, history=history)


def test_modal_actions_suspend_and_resume(run):
    log: list[Any] = []
    run(Traced(ModalActions, log, SEC, SEC), timeout=4 * SEC)
    assert log == [
        (ms(0), {"action1_sched": 1}),
        (ms(500), {"action1_exec": 1}),
        (ms(750), {"action1_sched": 1}),
        (ms(1000), {"mode_switch": 1}),  # delay1 (due 1.25 s) suspended with 250 ms left
        (ms(1000, 1), {"action2_sched": 1}),
        (ms(1500), {"action2_exec": 1}),
        (ms(1750), {"action2_sched": 1}),
        (ms(2000), {"mode_switch": 1}),  # delay2 (due 2.25 s) suspended with 250 ms left
        (ms(2250), {"action1_exec": 1}),  # history: delay1 resumes
        (ms(2500), {"action1_sched": 1}),
        (ms(3000), {"mode_switch": 1, "action1_exec": 1}),
        (ms(3000, 1), {"action2_sched": 1}),  # reset: the suspended delay2 is dropped
        (ms(3500), {"action2_exec": 1}),
        (ms(3750), {"action2_sched": 1}),
        (ms(4000), {"mode_switch": 1}),
    ]


class Producer(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.product = self.output("product")
        self.t = self.timer("t", 0, 750 * MSEC)
        self.reaction(lambda: self.product.set(1), triggers=[self.t], effects=[self.product])


class Consumer(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.product = self.input("product")
        self.report = self.output("report")
        self.reaction(lambda: self.report.set(1), triggers=[self.product], effects=[self.report])


class ModalAfter(Reactor):
    """Delayed connections inside modes: in flight events are suspended with their mode."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.mode_switch = self.output("mode_switch")
        one = self.mode("One", initial=True)
        two = self.mode("Two")
        for n, mode, other, history in ((1, one, two, False), (2, two, one, True)):
            produced = self.output(f"produced{n}")
            consumed = self.output(f"consumed{n}")
            with mode:
                producer = Producer(f"producer{n}", self)
                consumer = Consumer(f"consumer{n}", self)
                self.connect(producer.product, produced)
                self.connect(producer.product, consumer.product, after=500 * MSEC)
                self.connect(consumer.report, consumed)
                self.reaction(
                    lambda o=other, h=history: self.switch(o, h),
                    triggers=[self.next],
                    effects=[other, self.mode_switch],
                )

    def switch(self, mode: Mode, history: bool) -> None:
        self.mode_switch.set(1)
        self.set_mode(mode, history=history)


def test_modal_after_delays_suspend_and_resume(run):
    log: list[Any] = []
    run(Traced(ModalAfter, log, SEC, SEC), timeout=4 * SEC)
    assert log == [
        (ms(0), {"produced1": 1}),
        (ms(500), {"consumed1": 1}),
        (ms(750), {"produced1": 1}),
        (ms(1000), {"mode_switch": 1}),
        (ms(1000, 1), {"produced2": 1}),
        (ms(1500), {"consumed2": 1}),
        (ms(1750), {"produced2": 1}),
        (ms(2000), {"mode_switch": 1}),
        (ms(2250), {"consumed1": 1}),
        (ms(2500), {"produced1": 1}),
        (ms(3000), {"mode_switch": 1, "consumed1": 1}),
        (ms(3000, 1), {"produced2": 1}),
        (ms(3500), {"consumed2": 1}),
        (ms(3750), {"produced2": 1}),
        (ms(4000), {"mode_switch": 1}),
    ]


class CycleBreaker(Reactor):
    """out -> in2 would be a cycle, but its two ends live in mutually exclusive modes."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.in1 = self.input("in1")
        self.in2 = self.input("in2")
        self.out = self.output("out")
        two = self.mode("Two")
        one = self.mode("One", initial=True)
        with two:
            wait = self.timer("wait", 150 * MSEC, 1 * SEC)
            self.reaction(lambda: None, triggers=[self.in2])
            self.reaction(lambda: self.set_mode(one), triggers=[wait], effects=[one])
        with one:
            self.reaction(
                lambda: self.out.set(self.in1.value), triggers=[self.in1], effects=[self.out]
            )
            self.reaction(self.maybe_leave, triggers=[self.in1], effects=[two])
        self.two = two

    def maybe_leave(self) -> None:
        if self.in1.value % 5 == 4:
            self.set_mode(self.two)


class Counter(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.curval = 0
        self.value = self.output("value")
        self.t = self.timer("t", 0, 100 * MSEC)
        self.reaction(self.tick, triggers=[self.t], effects=[self.value])

    def tick(self) -> None:
        self.value.set(self.curval)
        self.curval += 1


class ModalCycleBreaker(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.counter = Counter("counter", self)
        self.modal = CycleBreaker("modal", self)
        self.connect(self.counter.value, self.modal.in1)
        self.connect(self.modal.out, self.modal.in2)
        self.reaction(self.show, triggers=[self.modal.out])

    def show(self) -> None:
        self.log.append((self.tag, self.modal.out.value))


def test_modal_cycle_breaker(run):
    log: list[Any] = []
    run(ModalCycleBreaker(log), timeout=1 * SEC)
    # 4 sends the reactor to Two at 400 ms; the reset timer brings it back at 550 ms, so the
    # value sent at 500 ms is not forwarded; 9 leaves again at 900 ms.
    assert log == [(ms(100 * n), n) for n in (0, 1, 2, 3, 4, 6, 7, 8, 9)]


class StartupShutdown(Reactor):
    """LF ModalStartupShutdown: startup on first entry, reset on every reset entry, shutdown
    in every mode that was ever entered (active or not)."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.mode_switch = self.output("mode_switch")
        # The outputs LF's test declares: which mode reacts to which special trigger.
        outs = {
            name: self.output(name)
            for name in [
                "startup1",
                "startup2",
                "shutdown2",
                "shutdown3",
                "startup4",
                "reset4",
                "shutdown4",
                "startup5",
                "reset5",
                "shutdown5",
            ]
        }
        names = ("One", "Two", "Three", "Four", "Five")
        modes = [self.mode(name, initial=name == "One") for name in names]
        # Each mode's successor on ``next`` (Five is never entered).
        successor = {"One": 2, "Two": 3, "Three": 4, "Four": 4}
        for n, mode in enumerate(modes, start=1):
            with mode:
                for kind, trigger in (
                    ("startup", self.startup),
                    ("reset", self.reset),
                    ("shutdown", self.shutdown),
                ):
                    port = outs.get(f"{kind}{n}")
                    if port is not None:
                        self.reaction(lambda p=port: p.set(1), triggers=[trigger], effects=[port])
                if mode.name in successor:
                    k = successor[mode.name]
                    target = modes[k - 1]
                    self.reaction(
                        lambda t=target, k=k: self.switch(t, k),
                        triggers=[self.next],
                        effects=[target, self.mode_switch],
                    )

    def switch(self, mode: Mode, number: int) -> None:
        self.mode_switch.set(number)
        self.set_mode(mode)


def test_modal_startup_reset_shutdown(run):
    log: list[Any] = []
    run(Traced(StartupShutdown, log, 500 * MSEC, 500 * MSEC), timeout=3 * SEC)
    assert log == [
        (ms(0), {"startup1": 1}),
        (ms(500), {"mode_switch": 2}),
        (ms(500, 1), {"startup2": 1}),
        (ms(1000), {"mode_switch": 3}),
        (ms(1500), {"mode_switch": 4}),
        (ms(1500, 1), {"startup4": 1, "reset4": 1}),  # first entry by reset: both
        (ms(2000), {"mode_switch": 4}),
        (ms(2000, 1), {"reset4": 1}),
        (ms(2500), {"mode_switch": 4}),
        (ms(2500, 1), {"reset4": 1}),
        # Shutdown reaches Two and Three although inactive; never Five (never entered).
        (ms(3000), {"mode_switch": 4, "shutdown2": 1, "shutdown3": 1, "shutdown4": 1}),
    ]


class Forward(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.out = self.output("out")
        self.reaction(lambda: self.out.set(self.inp.value), triggers=[self.inp], effects=[self.out])


class CounterCycle(Reactor):
    """LF Count3Modes / ModalNestedReactions: modes cycle; a child lives in mode Two."""

    def __init__(self, name: str, parent: Reactor, modes: int) -> None:
        super().__init__(name, parent)
        self.next = self.input("next")
        self.count = self.output("count")
        self.only_in_two = self.output("only_in_two")
        self.never = self.output("never")
        cycle = [self.mode(f"M{i + 1}", initial=i == 0) for i in range(modes)]
        for i, mode in enumerate(cycle):
            target = cycle[(i + 1) % modes]
            with mode:
                self.reaction(
                    lambda n=i + 1, t=target: (self.count.set(n), self.set_mode(t)),
                    triggers=[self.next],
                    effects=[self.count, target],
                )
                if i == 1:
                    self.fwd = Forward("fwd", self)
                    self.connect(self.next, self.fwd.inp)
                    self.connect(self.fwd.out, self.only_in_two)
        with self.mode("Unreachable"):
            self.reaction(lambda: self.never.set(True), triggers=[self.next], effects=[self.never])


class CycleMain(Reactor):
    def __init__(self, log: list[Any], modes: int) -> None:
        super().__init__("main")
        self.log = log
        self.stepper = self.timer("stepper", 0, 250 * MSEC)
        self.counter = CounterCycle("counter", self, modes)
        c = self.counter
        self.reaction(lambda: c.next.set(True), triggers=[self.stepper], effects=[c.next])
        self.reaction(self.check, triggers=[self.stepper], sources=[c.count, c.only_in_two])
        self.reaction(lambda: self.log.append("never"), triggers=[c.never])

    def check(self) -> None:
        c = self.counter
        self.log.append((self.tag, c.count.is_present, c.count.value, c.only_in_two.is_present))


def test_count_three_modes(run):
    log: list[Any] = []
    run(CycleMain(log, 3), timeout=2 * SEC)
    assert log == [(ms(250 * n), True, n % 3 + 1, n % 3 == 1) for n in range(9)]


def test_reactions_nested_in_inactive_mode_are_disabled(run):
    log: list[Any] = []
    run(CycleMain(log, 2), timeout=2 * SEC)
    assert log == [(ms(250 * n), True, n % 2 + 1, n % 2 == 1) for n in range(9)]


class Mixed(Reactor):
    """LF MixedReactions: reactions between and after modes keep declaration order."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.x = 0
        t = self.timer("t", 0, 100 * MSEC)
        a = self.mode("A", initial=True)
        b = self.mode("B")
        self.reaction(lambda: self.digit(1), triggers=[t])
        self.reaction(lambda: self.digit(2), triggers=[t])
        with a:
            self.reaction(lambda: (self.digit(3), self.set_mode(b)), triggers=[t], effects=[b])
        self.reaction(lambda: self.digit(4), triggers=[t])
        with b:
            self.reaction(lambda: self.digit(5), triggers=[t])
        self.reaction(lambda: self.log.append((self.tag, self.x)), triggers=[t])

    def digit(self, d: int) -> None:
        self.x = self.x * 10 + d


def test_mixed_reactions_order(run):
    log: list[Any] = []
    run(Mixed(log), timeout=110 * MSEC)
    assert log == [(ms(0), 1234), (ms(100), 12341245)]


class Switcher(Reactor):
    """The switch takes effect after the tag: the old mode finishes (0, 0), the new one
    reacts at (0, 1) to an event both modes listen to."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.a = self.logical_action("a")
        old = self.mode("Old", initial=True)
        new = self.new = self.mode("New")
        with old:
            self.reaction(self.leave, triggers=[self.startup], effects=[new, self.a])
            self.reaction(lambda: self.note("old sees startup"), triggers=[self.startup])
            self.reaction(lambda: self.note("old sees a"), triggers=[self.a])
        with new:
            self.reaction(lambda: self.note("new sees startup"), triggers=[self.startup])
            self.reaction(lambda: self.note("new sees a"), triggers=[self.a])

    def leave(self) -> None:
        self.set_mode(self.new)
        assert self.current_mode is not None
        self.note(f"in {self.current_mode.name}")
        self.a.schedule(0)

    def note(self, what: str) -> None:
        self.log.append((self.tag, what))


def test_transition_takes_effect_after_the_tag(run):
    log: list[Any] = []
    run(Switcher(log))
    assert log == [
        (ms(0), "in Old"),
        (ms(0), "old sees startup"),
        (ms(0, 1), "new sees startup"),  # first entry of New: its startup, at (0, 1)
        (ms(0, 1), "new sees a"),
    ]
