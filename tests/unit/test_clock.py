"""The simulated clock: exact, repeatable physical time, and LF's cascading lag.

On a :class:`SimulatedClock` waiting for a tag jumps to its logical time at once, and only
declared durations (``elapse``, or an external call's duration) advance it. So a program's
deadline decisions are a function of the declared durations alone, and a slow reaction
delays the following tags exactly as it would on LF's real-time scheduler.
"""

from __future__ import annotations

import threading
from typing import Any

from replaykit.reactor import MSEC, Environment, Observer, Reaction, Reactor, SimulatedClock, Tag


def test_simulated_clock_moves_only_when_told():
    clock = SimulatedClock(start_at=5)
    clock.start()
    assert clock.now() == 5
    cond = threading.Condition()
    with cond:
        assert clock.wait_until(100, cond, lambda: False) is True
    assert clock.now() == 100
    with cond:
        clock.wait_until(40, cond, lambda: False)  # never backwards
    assert clock.now() == 100
    clock.sleep(7)
    clock.advance(3)
    clock.sleep(-1)
    assert clock.now() == 110
    clock.start()
    assert clock.now() == 5


class Worker(Reactor):
    """Every 100 ms: an external call of a given duration, then a reaction with a deadline.

    Records the lag at the start of each tag and whether the deadline reaction's body or
    handler ran, with the lag it saw.
    """

    def __init__(self, durations: list[int], log: list[Any]) -> None:
        super().__init__("main")
        self.durations = durations
        self.log = log
        self.t = self.timer("t", 0, 100 * MSEC)
        self.reply = self.output("reply")
        self.reaction(self.work, triggers=[self.t], effects=[self.reply])
        self.reaction(
            self.act,
            triggers=[self.t],
            deadline=50 * MSEC,
            handler=self.late,
        )

    def work(self) -> None:
        n = self.tag.time // (100 * MSEC)
        self.log.append(("start", self.tag.time // MSEC, self.lag() // MSEC))
        duration = self.durations[n]
        self.reply.set(self.call("planner", n, lambda: (f"plan{n}", duration)))

    def act(self) -> None:
        self.log.append(("body", self.tag.time // MSEC, self.lag() // MSEC))

    def late(self) -> None:
        self.log.append(("handler", self.tag.time // MSEC, self.lag() // MSEC))


class Misses(Observer):
    def __init__(self) -> None:
        self.misses: list[tuple[Tag, str, int]] = []

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.misses.append((tag, reaction.fqn, lag))


def run_worker(durations: list[int], timeout: int) -> tuple[list[Any], list[Any]]:
    log: list[Any] = []
    misses = Misses()
    env = Environment(
        Worker(durations, log), timeout=timeout, clock=SimulatedClock(), observer=misses
    )
    env.run()
    return log, misses.misses


def test_slow_call_cascades_into_later_deadline_misses():
    # One 250 ms call at t = 0, then 10 ms calls. By hand, as LF's scheduler would run it:
    #   t=0:   starts at 0 (lag 0), call ends at 250     -> deadline check lag 250 > 50: miss
    #   t=100: physical is already 250 (lag 150), +10    -> lag 160: miss
    #   t=200: starts at 260 (lag 60), +10               -> lag 70: miss
    #   t=300: waits until 300 (lag 0), +10              -> lag 10: on time
    #   t=400: waits until 400 (lag 0), +10              -> lag 10: on time
    durations = [250 * MSEC] + [10 * MSEC] * 4
    log, misses = run_worker(durations, timeout=400 * MSEC)
    assert log == [
        ("start", 0, 0),
        ("handler", 0, 250),
        ("start", 100, 150),
        ("handler", 100, 160),
        ("start", 200, 60),
        ("handler", 200, 70),
        ("start", 300, 0),
        ("body", 300, 10),
        ("start", 400, 0),
        ("body", 400, 10),
    ]
    assert misses == [
        ((0, 0), "main.act", 250 * MSEC),
        ((100 * MSEC, 0), "main.act", 160 * MSEC),
        ((200 * MSEC, 0), "main.act", 70 * MSEC),
    ]


def test_same_durations_same_deadline_decisions_run_after_run():
    durations = [30, 60, 45, 120, 5, 51, 49, 200, 0, 90, 10]
    durations = [d * MSEC for d in durations]
    runs = [run_worker(durations, timeout=1_000 * MSEC) for _ in range(3)]
    assert runs[0] == runs[1] == runs[2]
    decisions = [(kind, t) for kind, t, _ in runs[0][0] if kind != "start"]
    # 60 and 120 ms overrun the 50 ms deadline; 120 ms makes t=400 start 20 ms late, so its
    # 5 ms call ends at lag 25 (on time); 51 misses, 49 does not; 200 ms at t=700 leaves
    # t=800 starting 100 ms late (its 0 ms call still misses); t=900 starts on time (physical
    # is exactly 900 ms) and its 90 ms call misses; t=1000 waits, then 10 ms: on time.
    assert decisions == [
        ("body", 0),
        ("handler", 100),
        ("body", 200),
        ("handler", 300),
        ("body", 400),
        ("handler", 500),
        ("body", 600),
        ("handler", 700),
        ("handler", 800),
        ("handler", 900),
        ("body", 1000),
    ]


def test_elapse_and_call_durations_are_equivalent():
    class Elapsing(Worker):
        def work(self) -> None:
            n = self.tag.time // (100 * MSEC)
            self.log.append(("start", self.tag.time // MSEC, self.lag() // MSEC))
            self.elapse(self.durations[n])
            self.reply.set(f"plan{n}")

    durations = [250 * MSEC] + [10 * MSEC] * 4
    log: list[Any] = []
    Environment(Elapsing(durations, log), timeout=400 * MSEC, clock=SimulatedClock()).run()
    assert log == run_worker(durations, timeout=400 * MSEC)[0]
