"""A small program with a blocking external call under a deadline.

A sensor ticks every 100 ms; a controller asks an external *oracle* (think: an LLM) what to
do, blocking inside its reaction, under a deadline. When the oracle is late the deadline
handler emits a safe fallback. The oracle's latency is drawn from a seeded log-normal model;
on a real clock the call really takes that long. It exercises every part of record and
replay before the driving coach does.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from typing import Any

from ..programs import Built, ProgramSpec, register
from ..reactor import Reactor, msec

PROGRAM_ID = "replaykit.examples.oracle"


class Oracle:
    """The outside world: a slow, sometimes late advisor with seeded latency."""

    def __init__(self, seed: int, median_ms: float = 120.0, sigma: float = 0.35) -> None:
        self._rng = random.Random(seed)
        self.median_ms = median_ms
        self.sigma = sigma

    def ask(self, reading: int, realtime: bool) -> tuple[dict[str, Any], int]:
        """Answer one request: (reply, latency in ns)."""
        latency = round(self.median_ms * math.exp(self._rng.gauss(0.0, self.sigma)) * 1e6)
        if realtime:
            import time

            time.sleep(latency / 1e9)
        advice = "brake" if reading % 7 == 0 else "hold"
        return {"advice": advice, "confidence": round(self._rng.random(), 3)}, latency


class Sensor(Reactor):
    """Emits an increasing reading every 100 ms."""

    def __init__(self, name: str, parent: Reactor, ticks: int) -> None:
        super().__init__(name, parent)
        self.ticks = ticks
        self.n = 0
        self.reading = self.output("reading")
        self.tick = self.timer("tick", 0, msec(100))
        self.reaction(self.on_tick, triggers=[self.tick], effects=[self.reading])

    def on_tick(self) -> None:
        self.n += 1
        self.reading.set(self.n)
        if self.n >= self.ticks:
            self.request_stop()


class Controller(Reactor):
    """Asks the oracle under a deadline; the handler falls back to ``hold``."""

    def __init__(self, name: str, parent: Reactor, oracle: Oracle | None, deadline: int) -> None:
        super().__init__(name, parent)
        self.oracle = oracle
        self.reading = self.input("reading")
        self.command = self.output("command")
        self.late = self.output("late")
        self.reaction(
            self.decide, triggers=[self.reading], effects=[self.command, self.late],
            deadline=deadline, handler=self.fallback,
        )

    def decide(self) -> None:
        reading = self.reading.value
        realtime = not self.env.clock.simulated

        def perform() -> tuple[dict[str, Any], int]:
            assert self.oracle is not None, "replay must never call the oracle"
            return self.oracle.ask(reading, realtime)

        reply = self.call("oracle", {"reading": reading}, perform)
        self.check_deadline()
        self.command.set(reply["advice"])

    def fallback(self) -> None:
        self.late.set(self.reading.value)
        self.command.set("hold")


class Main(Reactor):
    """Sensor -> Controller -> (command, late)."""

    def __init__(self, ticks: int, deadline: int, oracle: Oracle | None) -> None:
        super().__init__("main")
        self.sensor = Sensor("sensor", self, ticks)
        self.controller = Controller("controller", self, oracle, deadline)
        self.connect(self.sensor.reading, self.controller.reading)


def build(config: Mapping[str, Any], live: Any) -> Built:
    """Build from ``{"ticks", "deadline_ms", "seed", "median_ms"}``; ``live`` unused."""
    oracle = None
    if live is not None:
        oracle = Oracle(int(config.get("seed", 1)), float(config.get("median_ms", 120.0)))
    ticks = int(config.get("ticks", 20))
    deadline = msec(float(config.get("deadline_ms", 150)))
    return Built(Main(ticks, deadline, oracle), timeout=None)


SPEC = register(ProgramSpec(PROGRAM_ID, build, ("replaykit.examples.oracle",)))
