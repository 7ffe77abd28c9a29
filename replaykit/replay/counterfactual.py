"""A journal source for counterfactual runs: reuse what still applies, model the rest.

A what-if run, a sweep point or a shrinking step re-executes a recorded trace with some of
its inputs changed. :class:`CounterfactualSource` answers the program's questions so that:

- a call is matched to the recorded call of the same name *in the same position* (the
  k-th ``llm`` call answers with the k-th recorded reply), not by tag, because an earlier
  change moves later calls to other tags; the recorded answer is reused when the question
  (request digest) is the same;
- an :class:`Edit` replaces the latency and/or reply of a call;
- where the program asks something the trace cannot answer (a new request, or more calls
  than were recorded), a declared *fill* model answers, and the answer is logged with what
  edits then replaced in it (so a report never credits the model with an edited answer);
- a call has one latency: its duration; an LLM reply's own ``latency_ns`` is kept equal to
  it when an edit or a fill sets the duration;
- clock readings come from the journal for as long as the run is still in step with the
  recording (same key, same question, nothing changed yet), so a run with no edits
  reproduces the original bit for bit; from the first change on, physical time is
  simulated from the last recorded reading, advanced by the (edited) call durations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from ..errors import ReplayKitError
from ..journal.boundary import Key, LiveSource, Plain
from ..journal.entries import Entry
from ..reactor import Environment, SimulatedClock
from ..reactor.tag import SEC, format_time

#: A counterfactual run may last this many times the recorded run's logical length, plus
#: the margin, before it is called endless: a manifest config or an edit that makes the
#: program run on (a fill model answers for ever) must not keep a command busy for ever.
RUN_LIMIT_FACTOR = 4
RUN_LIMIT_MARGIN_NS = 10 * SEC


class EndlessRun(ReplayKitError):
    """A counterfactual run did not end within its limit (unusable config or edits)."""


def run_limit(timeout: int | None, recorded_end_ns: int) -> tuple[int, bool]:
    """(the timeout to run with, whether it is the limit rather than the program's own)."""
    limit = RUN_LIMIT_FACTOR * max(0, recorded_end_ns) + RUN_LIMIT_MARGIN_NS
    if timeout is not None and timeout <= limit:
        return timeout, False
    return limit, True


def check_ended(env: Environment, limit: int, capped: bool, path: str) -> None:
    """Raise :class:`EndlessRun` if a capped run reached its limit instead of ending."""
    if capped and env.tag.time >= limit:
        raise EndlessRun(
            f"{path}: the counterfactual run did not end within {format_time(limit)} of "
            f"logical time ({RUN_LIMIT_FACTOR}x the recorded run plus "
            f"{format_time(RUN_LIMIT_MARGIN_NS)}): its config or edits make the program run on"
        )


#: ``fill(name, request, recorded_duration or None) -> (reply, duration_ns)``.
Fill = Callable[[str, Any, int | None], tuple[Any, int]]


@dataclass(frozen=True)
class Edit:
    """A change to the k-th call named ``name`` (``index``), or to all of them (None).

    ``latency_ns`` replaces its duration, ``scale`` multiplies it, ``reply`` replaces its
    answer (for the LLM, the reply text goes into the reply's ``text``).
    """

    name: str
    index: int | None = None
    latency_ns: int | None = None
    scale: float | None = None
    reply: Any = None
    label: str = ""

    def __post_init__(self) -> None:
        # An edit is validated before any run: a negative or non-finite duration would write
        # a trace that breaks its own schema.
        if self.latency_ns is not None and (
            not isinstance(self.latency_ns, int) or self.latency_ns < 0
        ):
            raise ValueError(f"a latency must be zero or more nanoseconds, not {self.latency_ns}")
        if self.scale is not None and not (
            math.isfinite(self.scale) and self.scale > 0 and self.scale * 1e12 < 2**63
        ):
            raise ValueError(f"a latency scale must be finite and positive, not {self.scale:g}")
        if self.index is not None and self.index < 0:
            raise ValueError(f"a call index must be zero or more, not {self.index}")

    def to_json(self) -> dict[str, Any]:
        """Plain data, for the manifest."""
        return {
            "name": self.name,
            "index": self.index,
            "latency_ns": self.latency_ns,
            "scale": self.scale,
            "reply": self.reply,
            "label": self.label,
        }


@dataclass
class Filled:
    """An answer the trace did not have, given by the fill model."""

    key: Key
    name: str
    index: int
    reason: str
    #: What edits then replaced in this answer (``latency``, ``reply``).
    edited: tuple[str, ...] = ()

    @property
    def by_model(self) -> bool:
        """True if the model's reply stands (an edit did not replace it)."""
        return "reply" not in self.edited

    def to_json(self) -> dict[str, Any]:
        """Plain data, for the manifest."""
        return {
            "tag": [self.key[0], self.key[1]],
            "reaction": self.key[2],
            "name": self.name,
            "call_index": self.index,
            "reason": self.reason,
            "edited": list(self.edited),
        }


@dataclass
class _Calls:
    recorded: list[Plain] = field(default_factory=list)
    asked: int = 0


class CounterfactualSource(LiveSource):
    """Answers from a recorded journal, changed by ``edits``, filled in by ``fill``."""

    name = "counterfactual"

    def __init__(
        self,
        entries: Iterable[Entry | Plain],
        edits: Iterable[Edit] = (),
        fill: Fill | None = None,
        fill_name: str = "none",
        match: str = "request",
    ) -> None:
        if match not in ("request", "position"):
            raise ValueError(f"match must be 'request' or 'position', not {match!r}")
        #: ``request``: reuse a recorded answer only for the same question (the default);
        #: ``position``: reuse the k-th recorded answer for the k-th call whatever it asks
        #: (the same replies arriving at other times: what a latency sweep means).
        self.match = match
        super().__init__(0)
        self.clock_reads: dict[Key, Plain] = {}
        self.calls: dict[str, _Calls] = {}
        self.randoms: dict[Key, Plain] = {}
        for e in entries:
            d = e if isinstance(e, dict) else e.model_dump()
            if d["kind"] == "clock":
                self.clock_reads[(d["time"], d["microstep"], d["reaction"], d["index"])] = d
            elif d["kind"] == "call":
                self.calls.setdefault(d["name"], _Calls()).recorded.append(d)
            elif d["kind"] == "random":
                self.randoms[(d["time"], d["microstep"], d["reaction"], d["index"])] = d
        for c in self.calls.values():
            c.recorded.sort(key=lambda d: (d["time"], d["microstep"], d["reaction"], d["index"]))
        self.edits = list(edits)
        self.fill = fill
        self.fill_name = fill_name
        self.filled: list[Filled] = []
        #: True while the run is still in step with the recording.
        self.in_step = True
        self.first_change: Key | None = None
        # The recorded questions in the order they were asked: a run that skips one (a
        # handler ran instead of a body that called) is out of step from the next question.
        self._order = sorted(
            [*self.clock_reads, *self.randoms]
            + [
                (d["time"], d["microstep"], d["reaction"], d["index"])
                for c in self.calls.values()
                for d in c.recorded
            ]
        )
        self._next = 0

    def _leave_step(self, key: Key) -> None:
        if self.in_step:
            self.in_step = False
            self.first_change = key

    def _in_order(self, key: Key) -> bool:
        """Whether ``key`` is the next recorded question (if so, it is taken)."""
        if self.in_step and self._next < len(self._order) and self._order[self._next] == key:
            self._next += 1
            return True
        self._leave_step(key)
        return False

    def clock(self, key: Key, reason: str) -> int:
        clock = self.boundary.env.clock
        if self._in_order(key):
            rec = self.clock_reads.get(key)
            if rec is not None and rec["reason"] == reason:
                if isinstance(clock, SimulatedClock):
                    clock.set(rec["value"])
                value: int = rec["value"]
                return value
            self._leave_step(key)
        now: int = clock.now()
        return now

    def random(self, key: Key, name: str) -> float:
        rec = self.randoms.get(key)
        if self._in_order(key) and rec is not None and rec["name"] == name:
            value: float = rec["value"]
            return value
        self._leave_step(key)
        return super().random(key, name)

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        self._in_order(key)
        calls = self.calls.setdefault(name, _Calls())
        k = calls.asked
        calls.asked += 1
        rec = calls.recorded[k] if k < len(calls.recorded) else None
        origin = "replay"
        filled: int | None = None
        if rec is not None and (
            self.match == "position" or rec["request_digest"] == request_digest
        ):
            reply, duration = rec["reply"], int(rec["duration_ns"])
            # A reused answer is the recorded input, origin included (so no edits is the
            # original run, digest for digest).
            origin = rec.get("source", "live")
            if (rec["time"], rec["microstep"], rec["reaction"], rec["index"]) != key or (
                rec["request_digest"] != request_digest
            ):
                self._leave_step(key)
        else:
            if self.fill is None:
                from ..journal.boundary import JournalDivergence
                from ..reactor import Tag

                raise JournalDivergence(
                    f"call {name} #{k} needs an answer the trace does not have and no model "
                    "is declared",
                    Tag(key[0], key[1]),
                    key[2],
                    "a recorded answer",
                    "a new question",
                )
            recorded = int(rec["duration_ns"]) if rec is not None else None
            reply, duration = self.fill(name, request, recorded)
            reason = "new request" if rec is not None else "more calls than recorded"
            filled = len(self.filled)
            self.filled.append(Filled(key, name, k, reason))
            origin = f"model:{self.fill_name}"
            self._leave_step(key)
        edited: set[str] = set()
        for edit in self.edits:
            if edit.name == name and (edit.index is None or edit.index == k):
                if edit.latency_ns is not None:
                    duration = edit.latency_ns
                    edited.add("latency")
                if edit.scale is not None:
                    duration = round(duration * edit.scale)
                    edited.add("latency")
                if edit.reply is not None:
                    reply = _apply_reply(reply, edit.reply)
                    edited.add("reply")
                origin = "edit"
                self._leave_step(key)
        if edited and filled is not None:
            f = self.filled[filled]
            self.filled[filled] = Filled(f.key, f.name, f.index, f.reason, tuple(sorted(edited)))
        return _with_latency(reply, duration), duration, origin


def _with_latency(reply: Any, duration: int) -> Any:
    """An LLM reply carries its own ``latency_ns``: keep it equal to the call's duration."""
    latency = reply.get("latency_ns") if isinstance(reply, dict) else None
    if isinstance(latency, int) and latency != duration:
        return {**reply, "latency_ns": duration}
    return reply


def _apply_reply(recorded: Any, new: Any) -> Any:
    """An LLM reply object gets its text replaced; any other answer is replaced whole."""
    if isinstance(recorded, dict) and "text" in recorded and isinstance(new, str):
        return {**recorded, "text": new, "error": None}
    return new
