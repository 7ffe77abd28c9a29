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

from ..programs import Built, ProgramSpec
from ..reactor import Observer, Port, Reaction, Reactor, Tag, msec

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
            self.decide,
            triggers=[self.reading],
            effects=[self.command, self.late],
            deadline=deadline,
            handler=self.fallback,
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


def build(config: Mapping[str, Any], backend: Any) -> Built:
    """Build from ``{"ticks", "deadline_ms", "seed", "median_ms"}``; ``backend`` is only
    tested for None (a replay): the oracle is built from the config."""
    oracle = None
    if backend is not None:
        oracle = Oracle(int(config.get("seed", 1)), float(config.get("median_ms", 120.0)))
    ticks = int(config.get("ticks", 20))
    deadline = msec(float(config.get("deadline_ms", 150)))
    return Built(Main(ticks, deadline, oracle), timeout=None)


def _with_deadline(config: Mapping[str, Any], ns: int) -> dict[str, Any]:
    return {**config, "deadline_ms": ns / 1e6}


def _fill(config: Mapping[str, Any]) -> Any:
    def fill(name: str, request: Any, recorded: int | None) -> tuple[Any, int]:
        reading = int(request.get("reading", 0)) if isinstance(request, dict) else 0
        advice = "brake" if reading % 7 == 0 else "hold"
        median = round(float(config.get("median_ms", 120.0)) * 1e6)
        return {"advice": advice, "confidence": 1.0}, recorded if recorded is not None else median

    return fill


class Outcome(Observer):
    """Counts the controller's commands and fallbacks."""

    def __init__(self) -> None:
        self.commands: list[str] = []
        self.late = 0

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if port.name == "command":
            self.commands.append(str(value))
        elif port.name == "late":
            self.late += 1

    def summary(self) -> dict[str, Any]:
        """Commands issued, brakes, fallbacks."""
        return {
            "commands": len(self.commands),
            "brakes": self.commands.count("brake"),
            "fallbacks": self.late,
        }


#: Declared in the ``replaykit.programs`` entry-point group (pyproject.toml).
SPEC = ProgramSpec(
    PROGRAM_ID,
    build,
    ("replaykit.examples.oracle",),
    primary_call="oracle",
    with_deadline=_with_deadline,
    fill=_fill,
    fill_name="oracle rules",
    outcome=Outcome,
    verdict=lambda s: "no fallback" if s["fallbacks"] == 0 else "fallbacks",
)
