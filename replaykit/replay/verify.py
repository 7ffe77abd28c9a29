"""``replay verify``: re-execute a trace and prove its outputs bit-identical.

The replay's output records are encoded exactly as the recorder encodes them and compared
tag by tag, record by record, with the trace's bytes and digests. The first difference stops
the run and becomes a :class:`Divergence`: the tag, reaction and port, expected and actual
values, and the journal entries that tag consumed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from .. import programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalDivergence
from ..journal.records import Digester, port_record
from ..reactor import Observer, Port, Reaction, Tag
from ..trace.reader import Trace, TraceError, read_trace
from .guard import DeterminismLeak
from .session import replay


class SourceChanged(ReplayKitError):
    """``--strict``: the program's source differs from the one that recorded the trace."""


@dataclass
class Divergence:
    """The first place a replay differs from its trace."""

    kind: str  # "output", "digest", "journal", "length"
    tag: tuple[int, int] | None
    message: str
    reaction: str = ""
    port: str = ""
    expected: Any = None
    actual: Any = None
    expected_records: list[dict[str, Any]] = field(default_factory=list)
    actual_records: list[dict[str, Any]] = field(default_factory=list)
    inputs: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "kind": self.kind,
            "tag": list(self.tag) if self.tag else None,
            "message": self.message,
            "reaction": self.reaction,
            "port": self.port,
            "expected": self.expected,
            "actual": self.actual,
            "expected_records": self.expected_records,
            "actual_records": self.actual_records,
            "inputs": self.inputs,
        }


@dataclass
class VerifyReport:
    """Outcome of verifying one trace."""

    path: str
    identical: bool
    tags: int
    outputs: int
    final_digest: str
    expected_digest: str
    source_changed: bool
    divergence: Divergence | None = None
    truncated: bool = False

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "path": self.path,
            "identical": self.identical,
            "tags": self.tags,
            "outputs": self.outputs,
            "final_digest": self.final_digest,
            "expected_digest": self.expected_digest,
            "source_changed": self.source_changed,
            "recovered_prefix": self.truncated,
            "divergence": self.divergence.to_json() if self.divergence else None,
        }


class _Stop(BaseException):
    """Raised inside the replay to stop at the first divergence."""


class _Comparer(Observer):
    """Compares the replay's records with the trace's as the run goes."""

    def __init__(self, trace: Trace) -> None:
        self.trace = trace
        self.expected = trace.ports_by_tag()
        self.digests = trace.digests
        self.digester = Digester()
        self.seq = 0
        self.tag_index = 0
        self.outputs = 0
        self.divergence: Divergence | None = None

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        data = port_record(tag.time, tag.microstep, self.seq, reaction.fqn, port.fqn, value)
        expected = self.expected.get((tag.time, tag.microstep), [])
        if self.seq >= len(expected) or expected[self.seq].data != data:
            exp = expected[self.seq].record if self.seq < len(expected) else None
            self.divergence = Divergence(
                kind="output",
                tag=(tag.time, tag.microstep),
                message=_output_message(exp, reaction.fqn, port.fqn, value),
                reaction=reaction.fqn,
                port=port.fqn,
                expected=None if exp is None else exp.value,
                actual=json.loads(data)["value"],
                expected_records=[json.loads(p.data) for p in expected],
                actual_records=[json.loads(r) for r in self.digester.records] + [json.loads(data)],
            )
            raise _Stop
        self.digester.add(data)
        self.seq += 1
        self.outputs += 1

    def tag_ended(self, tag: Tag) -> None:
        expected = self.expected.get((tag.time, tag.microstep), [])
        if self.seq != len(expected):
            missing = expected[self.seq].record
            self.divergence = Divergence(
                kind="output",
                tag=(tag.time, tag.microstep),
                message=f"replay did not write {missing.port} (recorded by {missing.reaction})",
                reaction=missing.reaction,
                port=missing.port,
                expected=missing.value,
                actual="<not written>",
                expected_records=[json.loads(p.data) for p in expected],
                actual_records=[json.loads(r) for r in self.digester.records],
            )
            raise _Stop
        digest, _ = self.digester.end(tag.time, tag.microstep)
        self.seq = 0
        if self.tag_index >= len(self.digests):
            self.divergence = Divergence(
                kind="length",
                tag=(tag.time, tag.microstep),
                message=f"replay continues past the trace's last tag to {tag}",
            )
            raise _Stop
        d = self.digests[self.tag_index]
        self.tag_index += 1
        if (d.time, d.microstep) != (tag.time, tag.microstep):
            self.divergence = Divergence(
                kind="length",
                tag=(tag.time, tag.microstep),
                message=f"replay processed tag {tag} where the trace has "
                f"{Tag(d.time, d.microstep)}",
            )
            raise _Stop
        if d.digest != digest:
            self.divergence = Divergence(
                kind="digest",
                tag=(tag.time, tag.microstep),
                message=f"digest differs at tag {tag} though every record matched "
                "(the trace's digest chain was altered)",
                expected=d.digest,
                actual=digest,
            )
            raise _Stop


def _output_message(expected: Any, reaction: str, port: str, value: Any) -> str:
    if expected is None:
        return f"replay wrote an extra value to {port} (from {reaction})"
    if expected.port != port:
        return f"replay wrote {port} where the trace has {expected.port}"
    return f"{port} differs"


def verify(
    path: str, *, strict: bool = False, trace: Trace | None = None, guard: bool = True
) -> VerifyReport:
    """Verify one trace; raise :class:`TraceError` if it cannot be used.

    With ``guard`` (the default) the replay runs under the determinism guard: a reaction
    that reads the clock, randomness, the environment or the network outside the journal
    boundary raises :class:`~replaykit.replay.guard.DeterminismLeak` (exit code 1).
    """
    trace = trace if trace is not None else read_trace(path)
    spec = programs.get(trace.manifest.program.id)
    source_changed = spec.source_digest() != trace.manifest.program.source_digest
    if source_changed and strict:
        raise SourceChanged(
            f"{path}: program {spec.id} source differs from the one that recorded this trace"
        )
    comparer = _Comparer(trace)
    try:
        replay(trace, observer=comparer, guard=guard)
    except _Stop:
        pass
    except (DeterminismLeak, TraceError):
        # A leak is its own report; a manifest the program cannot be built from is
        # unusable input (exit 2), not a divergence.
        raise
    except JournalDivergence as e:
        comparer.divergence = Divergence(
            kind="journal",
            tag=(e.tag.time, e.tag.microstep) if e.tag else None,
            message=str(e),
            reaction=e.reaction,
            expected=e.expected,
            actual=e.actual,
        )
    except ReplayKitError as e:
        # Anything else the replayed program raised is a divergence from a run that did not.
        comparer.divergence = Divergence(kind="error", tag=None, message=str(e))
    if comparer.divergence is None and comparer.tag_index != len(trace.digests):
        nxt = trace.digests[comparer.tag_index]
        comparer.divergence = Divergence(
            kind="length",
            tag=(nxt.time, nxt.microstep),
            message=f"replay ended before the trace's tag {Tag(nxt.time, nxt.microstep)}",
        )
    div = comparer.divergence
    if div is not None and div.tag is not None:
        div.inputs = [e.model_dump() for e in trace.entries if (e.time, e.microstep) == div.tag]
    expected_digest = trace.final_digest
    return VerifyReport(
        path=path,
        identical=div is None,
        tags=comparer.digester.tags,
        outputs=comparer.outputs,
        final_digest=comparer.digester.digest,
        expected_digest=expected_digest,
        source_changed=source_changed,
        divergence=div,
        truncated=trace.summary is None or not trace.summary.complete,
    )
