"""Logical actions (LF: ActionDelay, DelayedAction, Schedule, ScheduleLogicalAction,
ScheduleValue, SlowingClock, ActionIsPresent, DelayedActionDuplicate, LastTimeDrop,
LastTimeReplace).

A logical action lands at now + min_delay + extra (a total of 0: the next microstep); an
occupied tag bumps the microstep; min_spacing is enforced with defer, drop or replace.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, NSEC, SEC, Reactor, Tag


class GeneratedDelay(Reactor):
    """LF ActionDelay: an action with a 100 ms minimum delay standing in for ``after``."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.y_in = self.input("y_in")
        self.y_out = self.output("y_out")
        self.y_state = 0
        self.act = self.logical_action("act", min_delay=100 * MSEC)
        self.reaction(self.store, triggers=[self.y_in], effects=[self.act])
        self.reaction(self.release, triggers=[self.act], effects=[self.y_out])

    def store(self) -> None:
        self.y_state = self.y_in.value
        self.act.schedule(0)

    def release(self) -> None:
        self.y_out.set(self.y_state)


class ActionDelay(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.g = GeneratedDelay("g", self)
        self.reaction(self.source, triggers=[self.startup], effects=[self.g.y_in])
        self.reaction(self.sink, triggers=[self.g.y_out])

    def source(self) -> None:
        self.g.y_in.set(1)

    def sink(self) -> None:
        self.log.append((self.tag, self.g.y_out.value))


def test_action_delay(run):
    log: list[Any] = []
    run(ActionDelay(log))
    assert log == [((100 * MSEC, 0), 1)]


class DelayedAction(Reactor):
    """LF DelayedAction: timer(0, 1 s) schedules ``a`` 100 ms later."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 0, SEC)
        self.a = self.logical_action("a")
        self.reaction(self.schedule, triggers=[self.t], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def schedule(self) -> None:
        self.a.schedule(100 * MSEC)

    def react(self) -> None:
        self.log.append(self.tag)


def test_delayed_action(run):
    log: list[Any] = []
    run(DelayedAction(log), timeout=5 * SEC)
    # The action scheduled at 5 s would land at 5.1 s, past the timeout.
    assert log == [(n * SEC + 100 * MSEC, 0) for n in range(5)]


class Schedule(Reactor):
    """LF Schedule: a timer reaction schedules an action 200 ms later."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t")
        self.a = self.logical_action("a")
        self.reaction(self.send, triggers=[self.t], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def send(self) -> None:
        self.log.append(("scheduled", self.a.schedule(200 * MSEC)))

    def react(self) -> None:
        self.log.append(("fired", self.tag))


def test_schedule_returns_the_tag(run):
    log: list[Any] = []
    run(Schedule(log))
    assert log == [("scheduled", (200 * MSEC, 0)), ("fired", (200 * MSEC, 0))]


class Foo(Reactor):
    """LF ScheduleLogicalAction's ``foo``: doubles its input, and sends -42 500 ms later."""

    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.x = self.input("x")
        self.y = self.output("y")
        self.a = self.logical_action("a")
        self.reaction(self.double, triggers=[self.x], effects=[self.y, self.a])
        self.reaction(self.late, triggers=[self.a], effects=[self.y])

    def double(self) -> None:
        self.y.set(2 * self.x.value)
        self.a.schedule(500 * MSEC)

    def late(self) -> None:
        self.y.set(-42)


class ScheduleLogicalAction(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.f = Foo("f", self)
        self.t = self.timer("t", 0, SEC)
        self.reaction(self.send, triggers=[self.t], effects=[self.f.x])
        self.reaction(self.print, triggers=[self.f.y])

    def send(self) -> None:
        self.f.x.set(42)

    def print(self) -> None:
        self.log.append((self.tag, self.f.y.value))


def test_schedule_logical_action(run):
    log: list[Any] = []
    run(ScheduleLogicalAction(log), timeout=3 * SEC)
    expected = []
    for n in range(3):
        expected += [((n * SEC, 0), 84), ((n * SEC + 500 * MSEC, 0), -42)]
    expected.append(((3 * SEC, 0), 84))
    assert log == expected


class ScheduleValue(Reactor):
    """LF ScheduleValue, and a zero delay action landing on the next microstep."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.a = self.logical_action("a")
        self.reaction(self.start, triggers=[self.startup], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def start(self) -> None:
        self.a.schedule(0, "Hello")

    def react(self) -> None:
        self.log.append((self.tag, self.a.value))


def test_schedule_value_at_next_microstep(run):
    log: list[Any] = []
    run(ScheduleValue(log))
    assert log == [((0, 1), "Hello")]


class SlowingClock(Reactor):
    """LF SlowingClock: min_delay 100 ms plus a growing extra delay."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.interval = 100 * MSEC
        self.a = self.logical_action("a", min_delay=100 * MSEC)
        self.reaction(self.start, triggers=[self.startup], effects=[self.a])
        self.reaction(self.tick, triggers=[self.a], effects=[self.a])

    def start(self) -> None:
        self.a.schedule(0)

    def tick(self) -> None:
        self.log.append(self.tag)
        self.a.schedule(self.interval)
        self.interval += 100 * MSEC


def test_slowing_clock(run):
    log: list[Any] = []
    run(SlowingClock(log), timeout=1 * SEC)
    assert log == [(100 * MSEC, 0), (300 * MSEC, 0), (600 * MSEC, 0), (1000 * MSEC, 0)]


class ActionIsPresent(Reactor):
    """LF ActionIsPresent: one reaction triggered by startup and by the action it schedules."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.a = self.logical_action("a")
        self.reaction(self.react, triggers=[self.startup, self.a], effects=[self.a])

    def react(self) -> None:
        self.log.append((self.tag, self.startup.is_present, self.a.is_present))
        if not self.a.is_present:
            self.a.schedule(1 * NSEC)


def test_action_is_present(run):
    log: list[Any] = []
    run(ActionIsPresent(log))
    assert log == [((0, 0), True, False), ((1, 0), False, True)]


class Duplicates(Reactor):
    """LF DelayedActionDuplicate (defer part): two events onto one tag pile up in microsteps."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.count = 0
        self.t = self.timer("t", 0, SEC)
        self.a = self.logical_action("a")
        self.reaction(self.schedule, triggers=[self.t], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def schedule(self) -> None:
        for _ in range(3):
            self.a.schedule(100 * MSEC, self.count)
            self.count += 1

    def react(self) -> None:
        self.log.append((self.tag, self.a.value))


def test_occupied_tag_bumps_microstep(run):
    log: list[Any] = []
    run(Duplicates(log), timeout=1 * SEC)
    assert log == [
        ((100 * MSEC, 0), 0),
        ((100 * MSEC, 1), 1),
        ((100 * MSEC, 2), 2),
    ]


class MinDelayPlusExtra(Reactor):
    """min_delay and extra add up; a zero total at a later microstep is still the next one."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.slow = self.logical_action("slow", min_delay=30 * MSEC)
        self.now = self.logical_action("now")
        self.reaction(self.start, triggers=[self.startup], effects=[self.slow, self.now])
        self.reaction(self.on_now, triggers=[self.now], effects=[self.now])
        self.reaction(self.on_slow, triggers=[self.slow])

    def start(self) -> None:
        self.log.append(self.slow.schedule(12 * MSEC, "slow"))
        self.log.append(self.now.schedule(0, 0))

    def on_now(self) -> None:
        self.log.append((self.tag, self.now.value))
        if self.now.value < 2:
            self.now.schedule(0, self.now.value + 1)

    def on_slow(self) -> None:
        self.log.append((self.tag, self.slow.value))


def test_min_delay_plus_extra_and_microsteps(run):
    log: list[Any] = []
    run(MinDelayPlusExtra(log))
    assert log == [
        Tag(42 * MSEC, 0),
        Tag(0, 1),
        ((0, 1), 0),
        ((0, 2), 1),
        ((0, 3), 2),
        ((42 * MSEC, 0), "slow"),
    ]


class Spaced(Reactor):
    """LF LastTimeDrop / LastTimeReplace: timer(0, 100 ms), a(1 ms, 300 ms, policy)."""

    def __init__(self, log: list[Any], policy: Any) -> None:
        super().__init__("main")
        self.log = log
        self.c = 0
        self.t = self.timer("t", 0, 100 * MSEC)
        self.a = self.logical_action("a", min_delay=1 * MSEC, min_spacing=300 * MSEC, policy=policy)
        self.reaction(self.schedule, triggers=[self.t], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def schedule(self) -> None:
        self.log.append(("schedule", self.tag.time // MSEC, self.a.schedule(0, self.c)))
        self.c += 1

    def react(self) -> None:
        self.log.append(("fire", self.tag, self.a.value))


def fired(log: list[Any]) -> list[Any]:
    return [(tag, value) for kind, tag, value in log if kind == "fire"]


def test_min_spacing_drop(run):
    log: list[Any] = []
    run(Spaced(log, "drop"), timeout=1 * SEC)
    assert fired(log) == [
        ((1 * MSEC, 0), 0),
        ((301 * MSEC, 0), 3),
        ((601 * MSEC, 0), 6),
        ((901 * MSEC, 0), 9),
    ]
    # schedule() returns None when the event is dropped.
    returned = [(t, tag) for kind, t, tag in log if kind == "schedule"]
    assert returned[:4] == [(0, (1 * MSEC, 0)), (100, None), (200, None), (300, (301 * MSEC, 0))]


def test_min_spacing_replace(run):
    log: list[Any] = []
    run(Spaced(log, "replace"), timeout=1 * SEC)
    # At 100 ms the previous event (1 ms) is already handled, so replace defers it to
    # 301 ms; at 200 and 300 ms the event at 301 ms is still queued and its value replaced.
    # The last one, deferred to 1.201 s, lies past the timeout.
    assert fired(log) == [
        ((1 * MSEC, 0), 0),
        ((301 * MSEC, 0), 3),
        ((601 * MSEC, 0), 6),
        ((901 * MSEC, 0), 9),
    ]


def test_min_spacing_defer(run):
    log: list[Any] = []
    run(Spaced(log, "defer"), timeout=1 * SEC)
    # Every event is kept, each 300 ms after the previous one.
    assert fired(log) == [
        ((1 * MSEC, 0), 0),
        ((301 * MSEC, 0), 1),
        ((601 * MSEC, 0), 2),
        ((901 * MSEC, 0), 3),
    ]
