"""Physical actions, keepalive, and real-time against fast mode.

A physical action is tagged from physical time: (physical now + min_delay + extra, 0), never
before the current tag. On a :class:`SimulatedClock` physical time is exact (it jumps to each
tag's logical time and advances by declared durations), so tags can be asserted; on the real
clock only order and structure are.
"""

from __future__ import annotations

import threading
from typing import Any

from replaykit.reactor import (
    MSEC,
    Boundary,
    PhysicalAction,
    Reactor,
    RealClock,
    SimulatedClock,
    Tag,
)


class Sensor(Reactor):
    """A timer reaction spends 5 ms, then schedules a physical action (min_delay 2 ms)."""

    def __init__(self, log: list[Any], spacing: int = 0, policy: Any = "defer") -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 0, 100 * MSEC)
        self.pa = self.physical_action("pa", min_delay=2 * MSEC, min_spacing=spacing, policy=policy)
        self.reaction(self.sample, triggers=[self.t], effects=[self.pa])
        self.reaction(self.react, triggers=[self.pa])

    def sample(self) -> None:
        self.elapse(5 * MSEC)
        self.pa.schedule(0, f"reading@{self.tag.time // MSEC}")

    def react(self) -> None:
        self.log.append((self.tag, self.pa.value))


def test_physical_action_tagged_from_the_simulated_clock(run):
    log: list[Any] = []
    run(Sensor(log), timeout=200 * MSEC, fast=False)
    assert log == [
        ((7 * MSEC, 0), "reading@0"),
        ((107 * MSEC, 0), "reading@100"),
    ]


class Burst(Reactor):
    """Three physical schedules at one physical instant, the last with an extra delay."""

    def __init__(self, log: list[Any], spacing: int, policy: Any) -> None:
        super().__init__("main")
        self.log = log
        self.pa = self.physical_action("pa", min_spacing=spacing, policy=policy)
        self.reaction(self.burst, triggers=[self.startup], effects=[self.pa])
        self.reaction(lambda: self.log.append((self.tag, self.pa.value)), triggers=[self.pa])

    def burst(self) -> None:
        self.elapse(1 * MSEC)
        self.pa.schedule(0, "a")
        self.pa.schedule(0, "b")
        self.pa.schedule(3 * MSEC, "c")


def test_physical_actions_at_one_instant_pile_up_in_microsteps(run):
    log: list[Any] = []
    run(Burst(log, 0, "defer"), fast=False)
    assert log == [((1 * MSEC, 0), "a"), ((1 * MSEC, 1), "b"), ((4 * MSEC, 0), "c")]


def test_physical_action_min_spacing_defer(run):
    log: list[Any] = []
    run(Burst(log, 10 * MSEC, "defer"), fast=False)
    assert log == [((1 * MSEC, 0), "a"), ((11 * MSEC, 0), "b"), ((21 * MSEC, 0), "c")]


def test_physical_action_min_spacing_drop(run):
    log: list[Any] = []
    run(Burst(log, 10 * MSEC, "drop"), fast=False)
    assert log == [((1 * MSEC, 0), "a")]


def test_physical_action_min_spacing_replace(run):
    log: list[Any] = []
    run(Burst(log, 10 * MSEC, "replace"), fast=False)
    assert log == [((1 * MSEC, 0), "c")]


class Behind(Reactor):
    """In fast mode the simulated clock lags logical time; the action is not tagged in the
    past but at the next microstep of the current tag."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 50 * MSEC)
        self.pa = self.physical_action("pa")
        self.reaction(self.go, triggers=[self.t], effects=[self.pa])
        self.reaction(lambda: self.log.append((self.tag, self.pa.value)), triggers=[self.pa])

    def go(self) -> None:
        self.log.append(("physical", self.physical_time()))
        self.pa.schedule(0, "late")


def test_physical_action_never_before_the_current_tag(run):
    log: list[Any] = []
    run(Behind(log), fast=True)
    assert log == [("physical", 0), ((50 * MSEC, 1), "late")]


class Journal(Boundary):
    """A boundary that keeps the tags it saw assigned, as a recording journal would."""

    def __init__(self) -> None:
        super().__init__(seed=0)
        self.assigned: list[tuple[str, Tag, Any]] = []

    def physical_action(self, action: PhysicalAction, tag: Tag, value: Any) -> Any:
        self.assigned.append((action.fqn, tag, value))
        return value


def test_assigned_tags_reach_the_boundary(run):
    from replaykit.reactor import Environment

    log: list[Any] = []
    journal = Journal()
    env = Environment(Sensor(log), timeout=200 * MSEC, clock=SimulatedClock(), boundary=journal)
    env.run()
    assert journal.assigned == [
        ("main.pa", (7 * MSEC, 0), "reading@0"),
        ("main.pa", (107 * MSEC, 0), "reading@100"),
    ]
    assert [tag for tag, _ in log] == [tag for _, tag, _ in journal.assigned]


class Listener(Reactor):
    """Real clock: a thread started at startup schedules three physical actions, waiting
    for each to be handled, then asks the environment to stop."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.acks = {v: threading.Event() for v in (1, 2, 3)}
        self.pa = self.physical_action("pa")
        self.thread: threading.Thread | None = None
        self.reaction(self.start, triggers=[self.startup])
        self.reaction(self.react, triggers=[self.pa])
        self.reaction(lambda: self.log.append((self.tag, "shutdown")), triggers=[self.shutdown])

    def start(self) -> None:
        self.thread = threading.Thread(target=self.feed, args=(self.env,), daemon=True)
        self.thread.start()

    def feed(self, env: Any) -> None:
        for v in (1, 2, 3):
            self.pa.schedule(0, v)
            if not self.acks[v].wait(5):
                break
        env.request_stop()

    def react(self) -> None:
        self.log.append((self.tag, self.pa.value))
        self.acks[self.pa.value].set()


def test_keepalive_real_clock_thread_and_request_stop(run):
    log: list[Any] = []
    main = Listener(log)
    env = run(main, keepalive=True, fast=False, clock=RealClock())
    assert main.thread is not None
    main.thread.join(5)
    values = [v for _, v in log]
    tags = [t for t, _ in log]
    assert values == [1, 2, 3, "shutdown"]
    assert [t.microstep for t in tags[:3]] == [0, 0, 0]
    assert tags[0] < tags[1] < tags[2]
    # The stop came after the third action was handled: one microstep after its tag.
    assert tags[3] == tags[2].delay(0)
    assert env.tag == tags[3]


class Periodic(Reactor):
    """A small pipeline whose logical results must not depend on real time."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.count = 0
        self.t = self.timer("t", 0, 10 * MSEC)
        self.a = self.logical_action("a", min_delay=5 * MSEC)
        self.reaction(self.tick, triggers=[self.t], effects=[self.a])
        self.reaction(lambda: self.log.append((self.tag, self.a.value)), triggers=[self.a])
        self.reaction(lambda: self.log.append((self.tag, "end")), triggers=[self.shutdown])

    def tick(self) -> None:
        self.count += 1
        self.a.schedule(0, self.count)


def test_real_time_mode_matches_fast_mode(run):
    fast: list[Any] = []
    real: list[Any] = []
    run(Periodic(fast), timeout=50 * MSEC)
    env = run(Periodic(real), timeout=50 * MSEC, fast=False, clock=RealClock())
    assert real == fast
    assert fast[-1] == ((50 * MSEC, 0), "end")
    assert env.tag == (50 * MSEC, 0)
