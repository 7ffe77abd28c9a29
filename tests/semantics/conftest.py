"""Shared helpers for the semantics suite, offered as fixtures (never import a conftest).

Each test builds a small reactor program, runs it with :func:`run` (which also enforces,
with :class:`~replaykit.reactor.SharingCheck`, that no reaction changes a shared port value
in place) and compares what its reactions recorded, ``(tag, value)`` pairs appended to a
plain list, with a literal list of what Lingua Franca produces. A
:class:`~replaykit.reactor.Tag` is a named tuple, so a recorded ``Tag(10_000_000, 0)`` equals
the literal ``(10 * MSEC, 0)`` in an expected list.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from replaykit.reactor import (
    Clock,
    Environment,
    Mode,
    Observer,
    Observers,
    Port,
    Reaction,
    Reactor,
    SharingCheck,
    SimulatedClock,
    Tag,
)

Run = Callable[..., Environment]


def _run(
    main: Reactor,
    *,
    timeout: int | None = None,
    fast: bool = True,
    keepalive: bool = False,
    clock: Clock | None = None,
    observer: Observer | None = None,
    check_sharing: bool = True,
) -> Environment:
    checks: list[Observer] = [SharingCheck()] if check_sharing else []
    watch = [*checks, *([observer] if observer is not None else [])]
    env = Environment(
        main,
        timeout=timeout,
        fast=fast,
        keepalive=keepalive,
        clock=clock if clock is not None else SimulatedClock(),
        observer=Observers(*watch) if watch else None,
    )
    env.run()
    return env


@pytest.fixture
def run() -> Run:
    """Run a program to its end; fast mode on a simulated clock unless told otherwise, with
    shared values checked (``check_sharing=False`` to see what an unchecked run does)."""
    return _run


class Recorder(Observer):
    """Keeps what the observer interface reports, as plain tuples easy to compare."""

    def __init__(self) -> None:
        self.writes: list[tuple[Tag, str, Any]] = []
        self.misses: list[tuple[Tag, str, int, str]] = []
        self.modes: list[tuple[Tag, str, str, bool]] = []
        self.starts: list[tuple[Tag, str, bool]] = []
        self.final: Tag | None = None

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        self.starts.append((tag, reaction.fqn, handler))

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.writes.append((tag, port.fqn, value))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.misses.append((tag, reaction.fqn, lag, where))

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self.modes.append((tag, old.fqn if old else "", new.fqn, history))

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        self.final = env.tag


@pytest.fixture
def recorder() -> Recorder:
    """An observer recording port writes, deadline misses, mode changes and the final tag."""
    return Recorder()
