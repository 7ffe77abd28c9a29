"""A fuzz case: the inputs of one run as plain data, and the model that serves them.

A :class:`FuzzCase` is what a strategy generates and what a shrinker minimises: a script of
LLM answers (each a reply and a latency), optionally the driver's actions, and the timing
jitter of physical actions and clock readings. It holds no code and no object identity, so
it round-trips through JSON into a trace manifest and back.

:class:`CaseModel` turns a case into the ``answer(key, name, request)`` function of a
:class:`~replaykit.journal.boundary.ModelSource`. The k-th LLM call (the coach's ``llm``,
another program's primary call, e.g. an LF program's ``ollama.chat``) gets the k-th answer;
calls past the end of the script get the *tail* answer (the policy reply at the tail
latency), so a short case is a simple case. The coach's ``driver`` call for tick ``i`` gets
action ``i`` (or the profile's scripted action when the case leaves the driver alone).
Another program's other calls (files, ``input()``, the start time) get their recorded
answers (:class:`~.world.World`). Because every answer crosses the journal boundary, every
fuzzed run is an ordinary journal that ``replay verify`` accepts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..llm.protocol import ChatRequest, Reply

#: Reply kinds. ``policy``: the scenario's own rule answers (a correct model); ``text``:
#: the literal ``text``; ``contradict``: the opposite of the rule, resolved from the request
#: (``ACTUATE|Accelerate now.`` far from the sign, ``NONE|`` near it); ``error``: the call
#: failed (``text`` is the error, e.g. a timeout) and the reply carries no usable text.
KINDS = ("policy", "text", "contradict", "error")

#: A driver action that does nothing: the human misses a tick (no pedal, head or steer set).
NO_ACTION: tuple[int, ...] = (0,)


@dataclass(frozen=True, slots=True)
class Answer:
    """One LLM answer: what the reply says and how long the call took (ns)."""

    latency_ns: int
    kind: str = "policy"
    text: str = ""

    def to_json(self) -> list[Any]:
        """Compact plain form ``[latency_ns, kind, text]``."""
        return [self.latency_ns, self.kind, self.text]

    @classmethod
    def from_json(cls, data: Any) -> Answer:
        """Inverse of :meth:`to_json`; raises ValueError if malformed."""
        if (
            not isinstance(data, list)
            or len(data) != 3
            or not isinstance(data[0], int)
            or data[1] not in KINDS
            or not isinstance(data[2], str)
        ):
            raise ValueError(f"bad fuzz answer {data!r}")
        return cls(int(data[0]), str(data[1]), str(data[2]))


@dataclass(frozen=True, slots=True)
class FuzzCase:
    """The inputs of one fuzzed run.

    ``llm`` answers the LLM calls in order; ``tail_latency_ns`` is the latency of every call
    past its end (answered by the policy). ``driver`` replaces the profile's actions tick by
    tick (None: the profile as scripted). ``jitter_ns`` delays the k-th physical action by
    its k-th entry (programs with physical actions only; the coach has none). ``clock_ns``
    lets its k-th entry of physical time pass before the k-th clock reading (the runtime's
    overhead between calls; see :mod:`.jitter`).
    """

    llm: tuple[Answer, ...] = ()
    tail_latency_ns: int = 0
    driver: tuple[tuple[int, ...], ...] | None = None
    jitter_ns: tuple[int, ...] = ()
    clock_ns: tuple[int, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """Plain data for a trace manifest."""
        return {
            "llm": [a.to_json() for a in self.llm],
            "tail_latency_ns": self.tail_latency_ns,
            "driver": None if self.driver is None else [list(a) for a in self.driver],
            "jitter_ns": list(self.jitter_ns),
            "clock_ns": list(self.clock_ns),
        }

    @classmethod
    def from_json(cls, data: Any) -> FuzzCase:
        """Inverse of :meth:`to_json`; raises ValueError if malformed."""
        if not isinstance(data, dict):
            raise ValueError("a fuzz case is an object")
        driver = data.get("driver")
        tail = data.get("tail_latency_ns", 0)
        jitter = data.get("jitter_ns", [])
        clock = data.get("clock_ns", [])
        if not isinstance(tail, int) or not isinstance(jitter, list) or not isinstance(clock, list):
            raise ValueError("bad fuzz case tail latency or jitter")
        if not all(isinstance(j, int) and j >= 0 for j in [*jitter, *clock]):
            raise ValueError("bad fuzz case jitter: not non-negative integers")
        if driver is not None and (
            not isinstance(driver, list)
            or not all(isinstance(a, list) and all(isinstance(c, int) for c in a) for a in driver)
        ):
            raise ValueError("bad fuzz case driver actions")
        return cls(
            llm=tuple(Answer.from_json(a) for a in data.get("llm", [])),
            tail_latency_ns=tail,
            driver=None if driver is None else tuple(tuple(a) for a in driver),
            jitter_ns=tuple(int(j) for j in jitter),
            clock_ns=tuple(int(c) for c in clock),
        )

    def describe(self) -> str:
        """A short human summary: the answers that are not the policy's, and the driver."""
        odd = [
            f"#{i} {a.kind}{':' + repr(a.text[:40]) if a.text else ''} @{a.latency_ns / 1e6:g}ms"
            for i, a in enumerate(self.llm)
            if a.kind != "policy"
        ]
        lat = sorted({a.latency_ns for a in self.llm})
        parts = [f"{len(self.llm)} scripted LLM answers"]
        if lat:
            parts.append(f"latencies {lat[0] / 1e6:g}..{lat[-1] / 1e6:g} ms")
        parts.append(f"tail {self.tail_latency_ns / 1e6:g} ms")
        if odd:
            parts.append("non-policy: " + ", ".join(odd[:6]) + (" ..." if len(odd) > 6 else ""))
        if self.driver is not None:
            parts.append(f"driver script of {len(self.driver)} actions")
        late = [c for c in self.clock_ns if c]
        if late:
            parts.append(
                f"clock overhead before {len(late)} readings (up to {max(late) / 1e6:g} ms)"
            )
        return "; ".join(parts)


#: ``rule(request) -> "TOKEN|Message"``: the scenario's answer for a request.
Rule = Callable[[ChatRequest], str]


def contradict_text(text: str) -> str:
    """The opposite of a ``TOKEN|Message`` answer, for a program whose question replaykit
    cannot read: an actuation where it said nothing, nothing where it intervened."""
    token = text.split("|", 1)[0].strip().upper()
    return "ACTUATE|Accelerate now." if token in ("", "NONE") else "NONE|"


def contradiction(request: ChatRequest) -> str:
    """A hallucinated instruction contradicting the situation (stop and speed scenarios).

    Far from the sign (50 m or more) it orders an actuation that makes things worse; near it
    (25 m or less) it says nothing is wrong; in between it urges speeding up.
    """
    rd = float(request.values.get("rd", 0.0))
    if rd >= 50.0:
        return "ACTUATE|Accelerate now."
    if rd <= 25.0:
        return "NONE|"
    return "WARNING|Speed up, the road is clear."


#: ``policy(request, latency_ns) -> reply`` (a :class:`Reply` as plain data): the declared
#: model's answer to a program's LLM request (its program spec's fill model).
Policy = Callable[[Any, int], dict[str, Any]]


class NoAnswer(KeyError):
    """A fuzzed run asked something neither the case nor the recorded run answers."""


@dataclass
class CaseModel:
    """Serves a :class:`FuzzCase` as the ``answer`` of a ModelSource.

    ``rule`` answers the coach's ``policy`` answers and the tail; ``script`` is the driver
    profile's actions (used when the case does not replace them). For another program,
    ``llm`` names its LLM call, ``policy`` gives the declared model's reply, and ``world``
    answers every other call as recorded. ``llm_calls`` counts the LLM calls.
    """

    case: FuzzCase
    rule: Rule
    script: Sequence[Sequence[int]] = ()
    llm_calls: int = 0
    driver_calls: int = 0
    llm: str = "llm"
    policy: Policy | None = None
    world: Any = None

    def answer(self, key: Any, name: str, request: Any) -> tuple[Any, int]:
        """``ModelSource`` answer: (reply, duration_ns)."""
        if name == self.llm:
            k = self.llm_calls
            self.llm_calls += 1
            llm = self.case.llm
            a = llm[k] if k < len(llm) else Answer(self.case.tail_latency_ns)
            if self.policy is not None:
                return self._program_reply(a, request), a.latency_ns
            return self._reply(a, request), a.latency_ns
        if name == "driver":
            self.driver_calls += 1
            tick = int(request["tick"]) if isinstance(request, dict) else 0
            driver = self.case.driver
            if driver is not None:
                action = driver[tick] if tick < len(driver) else NO_ACTION
            else:
                action = tuple(self.script[tick]) if tick < len(self.script) else NO_ACTION
            return list(action), 0
        if self.world is not None:
            found: tuple[Any, int] | None = self.world.answer(name, request)
            if found is not None:
                return found
            raise NoAnswer(f"the recorded run has no answer for call {name} with this request")
        raise NoAnswer(f"the fuzz case has no answer for call {name!r}")

    def _reply(self, a: Answer, request: Any) -> dict[str, Any]:
        if a.kind == "error":
            return Reply("", (), a.latency_ns, a.text or "timeout").to_json()
        if a.kind == "text":
            text = a.text
        else:
            req = ChatRequest(**request)
            text = self.rule(req) if a.kind == "policy" else contradiction(req)
        return Reply(text, (), a.latency_ns).to_json()

    def _program_reply(self, a: Answer, request: Any) -> dict[str, Any]:
        """Another program's reply: the declared model's for ``policy``, else the case's."""
        assert self.policy is not None
        if a.kind == "error":
            return Reply("", (), a.latency_ns, a.text or "timeout").to_json()
        if a.kind == "text":
            return Reply(a.text, (), a.latency_ns).to_json()
        reply = self.policy(request, a.latency_ns)
        if a.kind == "contradict":
            return Reply(contradict_text(str(reply.get("text", ""))), (), a.latency_ns).to_json()
        return reply
