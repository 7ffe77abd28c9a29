"""Ending a run (LF: Starvation, Timeout, TimeoutZero, Stop, StopZero, TimeLimit).

An empty event queue without keepalive ends the run one microstep after the last tag;
``timeout`` ends it at (timeout, 0), which is still processed; ``request_stop`` ends it at the
next microstep. Shutdown reactions run at the final tag.
"""

from __future__ import annotations

from typing import Any

from replaykit.reactor import MSEC, USEC, Reactor


class SuperDenseSender(Reactor):
    """LF Starvation's sender: ten zero-delay reschedules, then nothing."""

    def __init__(self, name: str, parent: Reactor, log: list[Any], iterations: int = 10) -> None:
        super().__init__(name, parent)
        self.log = log
        self.iterations = iterations
        self.iterator = 0
        self.loop = self.logical_action("loop")
        self.out = self.output("out")
        self.reaction(self.send, triggers=[self.startup, self.loop], effects=[self.out, self.loop])
        self.reaction(self.stop, triggers=[self.shutdown])

    def send(self) -> None:
        if self.iterator < self.iterations:
            self.loop.schedule(0)
        self.iterator += 1
        self.out.set(42)

    def stop(self) -> None:
        self.log.append((self.fqn, "shutdown", self.tag))


class Receiver(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        self.log.append((self.fqn, self.inp.value, self.tag))

    def stop(self) -> None:
        self.log.append((self.fqn, "shutdown", self.tag))


class Starvation(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.sender = SuperDenseSender("sender", self, log)
        self.receiver = Receiver("receiver", self, log)
        self.connect(self.sender.out, self.receiver.inp)


def test_starvation_ends_one_microstep_after_the_last_tag(run):
    log: list[Any] = []
    env = run(Starvation(log), timeout=1_000 * MSEC)
    assert log == [
        *(("main.receiver", 42, (0, m)) for m in range(11)),
        # Shutdown reactions by level: the sender's is its second reaction (level 1), the
        # receiver's comes after its input reaction (level 2).
        ("main.sender", "shutdown", (0, 11)),
        ("main.receiver", "shutdown", (0, 11)),
    ]
    assert env.tag == (0, 11)
    assert env.tags_processed == 12


class LoopedSender(Reactor):
    """LF lib/LoopedActionSender: ten messages in superdense time, then a break."""

    def __init__(self, name: str, parent: Reactor, break_interval: int) -> None:
        super().__init__(name, parent)
        self.break_interval = break_interval
        self.sent = 0
        self.out = self.output("out")
        self.act = self.logical_action("act")
        self.reaction(self.send, triggers=[self.startup, self.act], effects=[self.act, self.out])

    def send(self) -> None:
        self.out.set(self.sent)
        self.sent += 1
        if self.sent < 10:
            self.act.schedule(0)
        else:
            self.sent = 0
            self.act.schedule(self.break_interval)


class Consumer(Reactor):
    """Records the tags it receives at; optionally requests stop at one of them."""

    def __init__(self, name: str, parent: Reactor, log: list[Any], stop_at: Any = None) -> None:
        super().__init__(name, parent)
        self.log = log
        self.stop_at = stop_at
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        self.log.append((self.tag, self.inp.value))
        if self.tag == self.stop_at:
            self.request_stop()

    def stop(self) -> None:
        self.log.append((self.tag, "shutdown"))


class Looped(Reactor):
    def __init__(self, log: list[Any], stop_at: Any = None) -> None:
        super().__init__("main")
        self.consumer = Consumer("consumer", self, log, stop_at)
        self.producer = LoopedSender("producer", self, 1 * MSEC)
        self.connect(self.producer.out, self.consumer.inp)


def test_timeout_processes_the_final_tag(run):
    log: list[Any] = []
    run(Looped(log), timeout=11 * MSEC)
    expected = [((t * MSEC, m), m) for t in range(11) for m in range(10)]
    assert log == [*expected, ((11 * MSEC, 0), 0), ((11 * MSEC, 0), "shutdown")]


def test_timeout_zero(run):
    log: list[Any] = []
    run(Looped(log), timeout=0)
    assert log == [((0, 0), 0), ((0, 0), "shutdown")]


def test_request_stop_ends_at_the_next_microstep(run):
    log: list[Any] = []
    env = run(Looped(log, stop_at=(10 * MSEC, 8)), timeout=11 * MSEC)
    assert log[-3:] == [
        ((10 * MSEC, 8), 8),
        ((10 * MSEC, 9), 9),
        ((10 * MSEC, 9), "shutdown"),
    ]
    assert len(log) == 11 * 10 + 1  # ten microsteps at each of 0..10 ms, then shutdown
    assert env.tag == (10 * MSEC, 9)


class StopZeroSender(Reactor):
    """LF StopZero: both reactors request stop at (0, 0); the run ends at (0, 1)."""

    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.out = self.output("out")
        self.t = self.timer("t", 0, 1 * USEC)
        self.act = self.logical_action("act")
        self.reaction(self.tick, triggers=[self.t], effects=[self.out, self.act])
        self.reaction(self.react, triggers=[self.act])
        self.reaction(self.stop, triggers=[self.shutdown])

    def tick(self) -> None:
        self.log.append(("sender tick", self.tag))
        self.out.set(42)
        self.act.schedule(0)
        if self.tag == (0, 0):
            self.request_stop()

    def react(self) -> None:
        self.log.append(("sender act", self.tag))

    def stop(self) -> None:
        self.log.append(("sender shutdown", self.tag))


class StopZeroReceiver(Reactor):
    def __init__(self, name: str, parent: Reactor, log: list[Any]) -> None:
        super().__init__(name, parent)
        self.log = log
        self.inp = self.input("inp")
        self.reaction(self.receive, triggers=[self.inp])
        self.reaction(self.stop, triggers=[self.shutdown])

    def receive(self) -> None:
        self.log.append(("receiver got", self.inp.value, self.tag))
        self.request_stop()

    def stop(self) -> None:
        self.log.append(("receiver shutdown", self.tag))


class StopZero(Reactor):
    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.sender = StopZeroSender("sender", self, log)
        self.receiver = StopZeroReceiver("receiver", self, log)
        self.connect(self.sender.out, self.receiver.inp)


def test_stop_zero(run):
    log: list[Any] = []
    run(StopZero(log))
    # The action scheduled at (0, 0) lands on the stop tag (0, 1) and is processed there;
    # the timer's next firing at 1 us is not. The two shutdown reactions share a level, so
    # they run in declaration order: the sender was instantiated first.
    assert log == [
        ("sender tick", (0, 0)),
        ("receiver got", 42, (0, 0)),
        ("sender act", (0, 1)),
        ("sender shutdown", (0, 1)),
        ("receiver shutdown", (0, 1)),
    ]


class Early(Reactor):
    """Two stop requests: the earlier tag wins; a later request cannot postpone the end."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.t = self.timer("t", 0, 10 * MSEC)
        self.reaction(self.tick, triggers=[self.t])
        self.reaction(lambda: self.log.append(("shutdown", self.tag)), triggers=[self.shutdown])

    def tick(self) -> None:
        self.log.append(("tick", self.tag))
        if self.tag.time == 20 * MSEC:
            self.request_stop()


def test_request_stop_before_timeout_wins(run):
    log: list[Any] = []
    run(Early(log), timeout=1_000 * MSEC)
    assert log == [
        ("tick", (0, 0)),
        ("tick", (10 * MSEC, 0)),
        ("tick", (20 * MSEC, 0)),
        ("shutdown", (20 * MSEC, 1)),
    ]


def test_timeout_before_request_stop_wins(run):
    log: list[Any] = []
    run(Early(log), timeout=15 * MSEC)
    assert log == [("tick", (0, 0)), ("tick", (10 * MSEC, 0)), ("shutdown", (15 * MSEC, 0))]


class Quiet(Reactor):
    """Nothing but startup: the run is (0, 0) and then shutdown at (0, 1)."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.reaction(lambda: log.append(("startup", self.tag)), triggers=[self.startup])
        self.reaction(lambda: log.append(("shutdown", self.tag)), triggers=[self.shutdown])


def test_startup_only_program(run):
    log: list[Any] = []
    run(Quiet(log))
    assert log == [("startup", (0, 0)), ("shutdown", (0, 1))]
