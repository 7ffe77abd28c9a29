"""Clocks: the only source of physical time the executor knows.

The scheduler never calls :mod:`time` itself. It asks a clock, and every read made on a
program's behalf goes through the environment's boundary, so that a journal can record it
live and answer it in replay.

- :class:`RealClock` is monotonic physical time; ``wait_until`` really waits (LF's default).
- :class:`SimulatedClock` is virtual time: waiting jumps forward at once, and a declared
  duration advances it. A run on it reproduces LF's lag and cascading deadline misses
  exactly, without sleeping.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar


class Clock(ABC):
    """Physical time in ns since the start of execution."""

    #: True if time only moves when told to (no real waiting).
    simulated: ClassVar[bool] = False

    @abstractmethod
    def start(self) -> None:
        """Make now() read 0 at the start of execution."""

    @abstractmethod
    def now(self) -> int:
        """Physical time, ns since start."""

    @abstractmethod
    def wait_until(
        self, t: int, cond: threading.Condition, interrupted: Callable[[], bool]
    ) -> bool:
        """Wait (holding ``cond``) until physical time reaches ``t``.

        Return False early if ``interrupted()`` becomes true (a physical action arrived).
        """

    @abstractmethod
    def sleep(self, duration: int) -> None:
        """A modelled duration passes (real: sleep it; simulated: advance by it)."""

    @abstractmethod
    def advance(self, duration: int) -> None:
        """A duration that really passed elsewhere is accounted for (real: nothing)."""


class RealClock(Clock):
    """Monotonic physical time."""

    simulated: ClassVar[bool] = False

    def __init__(self) -> None:
        self._t0 = time.monotonic_ns()

    def start(self) -> None:
        self._t0 = time.monotonic_ns()

    def now(self) -> int:
        return time.monotonic_ns() - self._t0

    def wait_until(
        self, t: int, cond: threading.Condition, interrupted: Callable[[], bool]
    ) -> bool:
        while True:
            remaining = t - self.now()
            if remaining <= 0:
                return True
            if interrupted():
                return False
            cond.wait(remaining / 1e9)

    def sleep(self, duration: int) -> None:
        if duration > 0:
            time.sleep(duration / 1e9)

    def advance(self, duration: int) -> None:
        pass


class SimulatedClock(Clock):
    """Virtual physical time: reactions take no time unless they declare a duration."""

    simulated: ClassVar[bool] = True

    def __init__(self, start_at: int = 0) -> None:
        self._start_at = start_at
        self._now = start_at

    def start(self) -> None:
        self._now = self._start_at

    def now(self) -> int:
        return self._now

    def wait_until(
        self, t: int, cond: threading.Condition, interrupted: Callable[[], bool]
    ) -> bool:
        if t > self._now:
            self._now = t
        return True

    def sleep(self, duration: int) -> None:
        if duration > 0:
            self._now += duration

    def advance(self, duration: int) -> None:
        if duration > 0:
            self._now += duration

    def set(self, now: int) -> None:
        """Jump to ``now`` (a counterfactual replay re-synchronises with recorded readings)."""
        self._now = now
