"""Forensics of deadline misses, from a trace alone.

The trace is replayed (deterministically, with no backend) and proven as ``replay verify``
proves it, in the same replay: nothing is reported from a trace that does not verify, and
the misses are the replay's own. An observer sees what the recorded outputs do not say:
which reaction segments were handler and which were body, which port values were current,
which mode each modal reactor was in. Combined with the journal's clock readings and call
durations (proven records by then), that explains every miss:

- *where* it was caught: at reaction start (the handler ran instead of the body) or by the
  body's mid-reaction ``check_deadline()`` (the handler ran, then the body went on);
- *why*: the call at that tag was slow, or the reaction started late because earlier calls
  overran their period. LF's lag carries over, so the miss is put down to the call that
  contributed most to its lag (:mod:`.attribution`), not to the first call of a chain
  that never ends; what the call's server reported (a reply cut at ``num_predict``, a
  cold start) is said too;
- *what happened instead*: the handler's outputs, the mode, the state of every port;
- *what would have happened*: for a mid-reaction miss the late reply is in the trace, and
  the body's outputs after the handler are what an on-time reply would have produced.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .. import stats
from ..reactor import Mode, Observer, Port, Reaction, Reactor, Tag
from ..reactor.tag import format_duration as format_time
from ..trace.reader import Trace
from .attribution import Run, attribute, server_notes
from .verify import proven

TagKey = tuple[int, int]


@dataclass
class Call:
    """One external call made by a reaction with a deadline."""

    tag: TagKey
    reaction: str
    name: str
    latency_ns: int
    start_lag_ns: int | None
    check_lag_ns: int | None
    deadline_ns: int
    reply: Any
    origin: TagKey | None = None  # the call that contributed most to this start's lag

    @property
    def slack_ns(self) -> int | None:
        """Deadline minus lag at the mid-reaction check (negative: missed)."""
        return None if self.check_lag_ns is None else self.deadline_ns - self.check_lag_ns

    def to_json(self) -> dict[str, Any]:
        """Plain data."""
        return {
            "tag": list(self.tag),
            "reaction": self.reaction,
            "name": self.name,
            "latency_ns": self.latency_ns,
            "start_lag_ns": self.start_lag_ns,
            "check_lag_ns": self.check_lag_ns,
            "deadline_ns": self.deadline_ns,
            "slack_ns": self.slack_ns,
            "origin": list(self.origin) if self.origin else None,
            "server": self.reply.get("server") if isinstance(self.reply, dict) else None,
            "notes": server_notes(self.reply),
        }


@dataclass
class Miss:
    """One deadline violation, explained."""

    tag: TagKey
    reaction: str
    deadline_ns: int
    lag_ns: int
    where: str
    cause: str
    call: Call | None
    origin: Call | None
    cascade: list[TagKey]
    handler_outputs: list[tuple[str, Any]]
    body_outputs: list[tuple[str, Any]]
    modes: dict[str, str]
    state: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "tag": list(self.tag),
            "reaction": self.reaction,
            "deadline_ns": self.deadline_ns,
            "lag_ns": self.lag_ns,
            "late_by_ns": self.lag_ns - self.deadline_ns,
            "where": self.where,
            "cause": self.cause,
            "call": self.call.to_json() if self.call else None,
            "origin": self.origin.to_json() if self.origin else None,
            "cascade": [list(t) for t in self.cascade],
            "handler_outputs": [[p, v] for p, v in self.handler_outputs],
            "body_outputs": [[p, v] for p, v in self.body_outputs],
            "modes": self.modes,
            "state": self.state,
        }


@dataclass
class Explanation:
    """Every miss of a trace, the calls, and the summary figures."""

    path: str
    misses: list[Miss]
    calls: list[Call]
    deadlines: dict[str, int]
    cascades: dict[TagKey, list[TagKey]] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Counts, worst lag, longest cascade, latency percentiles, slack."""
        lat = sorted(c.latency_ns for c in self.calls)
        slack = [c.slack_ns for c in self.calls if c.slack_ns is not None]
        longest = max(self.cascades.items(), key=lambda kv: len(kv[1]), default=None)
        worst = max(self.misses, key=lambda m: m.lag_ns, default=None)
        lags = [c.check_lag_ns for c in self.calls if c.check_lag_ns is not None]
        return {
            "misses": len(self.misses),
            "caught_at_start": sum(m.where == "start" for m in self.misses),
            "caught_mid_reaction": sum(m.where == "check" for m in self.misses),
            "calls": len(self.calls),
            "worst_lag_ns": worst.lag_ns if worst else None,
            "worst_lag_tag": list(worst.tag) if worst else None,
            "longest_cascade": len(longest[1]) if longest else 0,
            "longest_cascade_origin": list(longest[0]) if longest else None,
            "latency_ns": _percentiles(lat),
            "min_slack_ns": min(slack) if slack else None,
            # With the latencies unchanged, this deadline clears every mid-reaction check.
            # A larger deadline also lets start-missed calls run, adding lag: `replay sweep`
            # finds the exact answer by re-execution.
            "deadline_clearing_observed_lags_ns": (max(lags) if lags else None),
            "deadlines": self.deadlines,
        }

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "path": self.path,
            "summary": self.summary(),
            "misses": [m.to_json() for m in self.misses],
            "calls": [c.to_json() for c in self.calls],
        }


def _percentiles(values: list[int]) -> dict[str, int] | None:
    # The one percentile definition of every report (replaykit.stats).
    return stats.summary(values)


class _Watcher(Observer):
    """Sees a replay from the inside: segments, outputs, modes, latest port values."""

    def __init__(self) -> None:
        self.segment: dict[TagKey, list[tuple[str, str, str, Any]]] = {}
        self.kind = "body"
        self.modes: dict[str, str] = {}
        self.modes_at: dict[TagKey, dict[str, str]] = {}
        self.state: dict[str, Any] = {}
        self.state_at: dict[TagKey, dict[str, Any]] = {}
        self.deadlines: dict[str, int] = {}
        #: Every miss of the replay: (tag, reaction, deadline, lag, where).
        self.missed: list[tuple[TagKey, str, int, int, str]] = []

    def started(self, env: Any) -> None:
        for r in env.reactions:
            if r.deadline is not None:
                self.deadlines[r.fqn] = r.deadline
        for reactor in env.reactors:
            if reactor.current_mode is not None:
                self.modes[reactor.fqn] = reactor.current_mode.name

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        self.kind = "handler" if handler else "body"

    def reaction_resumed(self, tag: Tag, reaction: Reaction) -> None:
        self.kind = "body"

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        # Modes and state as they were when the miss happened, before this tag's writes.
        key = (tag.time, tag.microstep)
        self.missed.append((key, reaction.fqn, reaction.deadline or 0, lag, where))
        self.modes_at[key] = dict(self.modes)
        self.state_at[key] = dict(self.state)

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.segment.setdefault((tag.time, tag.microstep), []).append(
            (reaction.fqn, self.kind, port.fqn, value)
        )
        self.state[port.fqn] = value

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self.modes[reactor.fqn] = new.name


def explain(trace: Trace) -> Explanation:
    """Explain every deadline miss of ``trace``; :class:`Unverified` if it does not verify."""
    watcher = _Watcher()
    proven(trace, watcher, what="explain")
    deadlines = watcher.deadlines
    # Per (tag, reaction) of a reaction with a deadline: its clock readings and calls.
    reads: dict[tuple[TagKey, str], dict[str, int]] = {}
    calls_at: dict[tuple[TagKey, str], list[Any]] = {}
    for e in trace.entries:
        if e.kind == "physical" or e.reaction not in deadlines:
            continue
        key = ((e.time, e.microstep), e.reaction)
        if e.kind == "clock":
            reads.setdefault(key, {}).setdefault(e.reason, e.value)
        elif e.kind == "call":
            calls_at.setdefault(key, []).append(e)
    calls: list[Call] = []
    by_reaction: dict[str, list[Run]] = {}
    for (tag, reaction), r in sorted(reads.items()):
        start = r.get("deadline")
        check = r.get("check_deadline")
        made = calls_at.get((tag, reaction), [])
        spent = sum(c.duration_ns for c in made)
        end = check if check is not None else (start or 0) + spent
        began = start if start is not None else tag[0]
        by_reaction.setdefault(reaction, []).append(Run(tag, began, end, spent))
        for c in made:
            calls.append(
                Call(
                    tag=tag,
                    reaction=reaction,
                    name=c.name,
                    latency_ns=c.duration_ns,
                    start_lag_ns=None if start is None else start - tag[0],
                    check_lag_ns=None if check is None else check - tag[0],
                    deadline_ns=deadlines[reaction],
                    reply=c.reply,
                )
            )
    # Each miss is put down to the call that contributed most to its lag; a call's
    # cascade is the later tags it is that call for.
    origin_of: dict[tuple[TagKey, str], TagKey] = {}
    check_origin: dict[tuple[TagKey, str], TagKey] = {}
    cascades: dict[TagKey, list[TagKey]] = {}
    for reaction, runs in by_reaction.items():
        blame = attribute(runs)
        for j, run in enumerate(runs):
            for at_check, table in ((False, origin_of), (True, check_origin)):
                found = blame.culprit(j, at_check=at_check)
                if found is not None and found[0] != j:
                    table[(run.tag, reaction)] = runs[found[0]].tag
            if run.calls_ns > 0:
                later = [runs[k].tag for k in blame.cascade(j)]
                if later:
                    cascades[run.tag] = later
    call_index = {(c.tag, c.reaction): c for c in calls}
    for c in calls:
        c.origin = origin_of.get((c.tag, c.reaction))
    misses: list[Miss] = []
    for tag, reaction, deadline_ns, lag_ns, where in watcher.missed:
        call = call_index.get((tag, reaction))
        mattered = check_origin if where == "check" else origin_of
        origin_tag = mattered.get((tag, reaction))
        origin = call_index.get((origin_tag, reaction)) if origin_tag else None
        outputs = [s for s in watcher.segment.get(tag, []) if s[0] == reaction]
        handler = [(p, v) for _, kind, p, v in outputs if kind == "handler"]
        body = [(p, v) for _, kind, p, v in outputs if kind == "body"]
        if where == "check" and call is not None:
            cause = f"call {call.name} took {format_time(call.latency_ns)}"
            if origin is not None:  # an earlier call's lag mattered more than its own
                cause += (
                    f" after starting {format_time(call.start_lag_ns or 0)} late (cascade "
                    f"mostly from the call at {Tag(*origin.tag)}, "
                    f"{format_time(origin.latency_ns)})"
                )
            cause += "".join(f"; {note}" for note in server_notes(call.reply))
        elif origin is not None:
            cause = (
                f"started {format_time(lag_ns)} late: cascade mostly from the call at "
                f"{Tag(*origin.tag)} ({format_time(origin.latency_ns)})"
            )
            cause += "".join(f"; {note}" for note in server_notes(origin.reply))
        else:
            cause = f"started {format_time(lag_ns)} late"
        misses.append(
            Miss(
                tag=tag,
                reaction=reaction,
                deadline_ns=deadline_ns,
                lag_ns=lag_ns,
                where=where,
                cause=cause,
                call=call,
                origin=origin,
                cascade=cascades.get(origin.tag, []) if origin else cascades.get(tag, []),
                handler_outputs=handler,
                body_outputs=body,
                modes=watcher.modes_at.get(tag, {}),
                state=watcher.state_at.get(tag, {}),
            )
        )
    return Explanation(trace.path, misses, calls, deadlines, cascades)
