"""A scripted journal source for the coach's unit tests, and tests of it.

:class:`ScriptedBackend` answers each request with the next reply of a list (text and
latency), the way a recorded journal would. It is not a mock of a backend we could run: it is
the smallest possible source of LLM replies, so a test fixes exactly what the coach hears and
when, and the executor's simulated clock turns the latencies into lag.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from replaykit.coach import CoachOutcome, CoachProgram, build_program
from replaykit.llm.protocol import Backend, ChatRequest, Reply
from replaykit.reactor import Environment, Observer, SimulatedClock, msec
from replaykit.reactor.port import Port
from replaykit.reactor.reaction import Reaction
from replaykit.reactor.tag import Tag

Script = Iterable[Reply | str | tuple[str, int]]


class ScriptedBackend:
    """Replies from a list; ``(text, latency_ns)``, a bare text (``latency`` default), or a
    :class:`Reply`. When the list runs out it answers ``then`` (default: ``NONE|``, nothing
    to say)."""

    kind = "scripted"

    def __init__(
        self, replies: Script = (), latency: int = msec(100), then: Reply | None = None
    ) -> None:
        self.replies: list[Reply] = [self._reply(r, latency) for r in replies]
        self.then = then if then is not None else Reply("NONE|", latency_ns=latency)
        self.requests: list[ChatRequest] = []

    @staticmethod
    def _reply(r: Reply | str | tuple[str, int], latency: int) -> Reply:
        if isinstance(r, Reply):
            return r
        if isinstance(r, str):
            return Reply(r, latency_ns=latency)
        return Reply(r[0], latency_ns=r[1])

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "replies": len(self.replies)}

    def complete(self, request: ChatRequest) -> Reply:
        index = len(self.requests)
        self.requests.append(request)
        return self.replies[index] if index < len(self.replies) else self.then

    def close(self) -> None:
        pass


class Writes(Observer):
    """Every port write as (tag, port fqn, value), and which reactions ran as handlers."""

    def __init__(self) -> None:
        self.writes: list[tuple[Tag, str, Any]] = []
        self.handlers: list[tuple[Tag, str]] = []

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        if handler:
            self.handlers.append((tag, reaction.fqn))

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.writes.append((tag, port.fqn, value))

    def of(self, fqn: str) -> list[tuple[Tag, Any]]:
        return [(t, v) for t, p, v in self.writes if p == fqn]


def run(
    scenario: str,
    driver: str,
    backend: Backend,
    *,
    fast: bool = True,
    deadline_ns: int | None = None,
    model: str | None = None,
) -> tuple[CoachProgram, CoachOutcome, Writes, Environment]:
    """Build and run one program on a simulated clock; return what it did."""
    from replaykit.reactor import Observers

    program = build_program(scenario, driver, backend, deadline_ns=deadline_ns, model=model)
    outcome = CoachOutcome(program)
    writes = Writes()
    env = Environment(
        program,
        clock=SimulatedClock(),
        timeout=program.timeout,
        fast=fast,
        observer=Observers(outcome, writes),
    )
    env.run()
    return program, outcome, writes, env


def test_scripted_backend_serves_in_order_then_none() -> None:
    b = ScriptedBackend(["NONE|", ("WARNING|x", 7)], latency=5)
    req = ChatRequest(model="m", system="s", user="u")
    assert isinstance(b, Backend)
    assert b.complete(req) == Reply("NONE|", latency_ns=5)
    assert b.complete(req) == Reply("WARNING|x", latency_ns=7)
    assert b.complete(req) == Reply("NONE|", latency_ns=5)
    assert len(b.requests) == 3
