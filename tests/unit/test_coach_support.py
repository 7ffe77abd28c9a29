"""Running the coach on a scripted journal, for its unit tests, and tests of the script.

A test fixes exactly what the coach hears and when with the public
:class:`~replaykit.replay.script.Script`: the LLM's replies in order (text and latency), the
driver's actions performed by the program itself (its profile), and every clock reading
inferred from the call latencies, so the simulated clock turns latency into lag.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from replaykit.coach import PROGRAM_ID, CoachOutcome, CoachProgram, load_scenario
from replaykit.coach.program import DRIVER_CALL, LLM_CALL
from replaykit.coach.registration import config
from replaykit.llm.protocol import Reply
from replaykit.reactor import Environment, Observer, Observers, msec
from replaykit.reactor.port import Port
from replaykit.reactor.reaction import Reaction
from replaykit.reactor.tag import Tag
from replaykit.replay.script import Script

Replies = Iterable[Reply | str | tuple[str, int]]


def _reply(r: Reply | str | tuple[str, int], latency: int) -> Reply:
    if isinstance(r, Reply):
        return r
    if isinstance(r, str):
        return Reply(r, latency_ns=latency)
    return Reply(r[0], latency_ns=r[1])


def llm_script(
    replies: Replies = (), latency: int = msec(100), then: Reply | None = None
) -> Script:
    """The LLM answers ``replies`` in order (``(text, latency_ns)``, a bare text at
    ``latency``, or a :class:`Reply`), then ``then`` (default: ``NONE|``, nothing to say),
    each taking its latency; the driver acts as its profile says."""
    script = Script(name="test").perform(DRIVER_CALL)
    for r in replies:
        reply = _reply(r, latency)
        script.call(LLM_CALL, reply.to_json(), reply.latency_ns)
    last = then if then is not None else Reply("NONE|", latency_ns=latency)
    return script.otherwise(LLM_CALL, last.to_json(), last.latency_ns)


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
    script: Script,
    *,
    deadline_ns: int | None = None,
    model: str | None = None,
) -> tuple[CoachProgram, CoachOutcome, Writes, Environment]:
    """Run the coach on ``script`` (not recorded); return what it did (the script's source
    is ``env.boundary.source``)."""
    outcome = CoachOutcome()
    writes = Writes()
    cfg = config(load_scenario(scenario), driver, model, deadline_ns)
    env, _ = script.run(PROGRAM_ID, cfg, observer=Observers(outcome, writes))
    assert isinstance(env.main, CoachProgram)
    return env.main, outcome, writes, env


def test_llm_script_serves_in_order_then_none() -> None:
    _, outcome, _, env = run(
        "stop_sign", "advanced", llm_script(["NONE|", ("WARNING|x", msec(7))], latency=msec(5))
    )
    source = env.boundary.source  # type: ignore[attr-defined]
    assert [lat for _, lat in outcome.latencies[:3]] == [msec(5), msec(7), msec(5)]
    asked = [name for _, name, _ in source.asked]
    assert asked.count(LLM_CALL) == len(outcome.latencies) > 3
    assert asked.count(DRIVER_CALL) == len(load_scenario("stop_sign").driver("advanced").actions)
