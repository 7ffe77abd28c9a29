"""``replay verify``: prove a trace by re-recording its replay.

The invariant (``docs/trace-format.md``): a trace verifies if and only if every record in
it is either a canonical journal entry that the replay consumed exactly once, or a record
that re-recording the program on that journal produces, byte for byte, in the same order.

So the replay runs through the recorder's own code (:class:`MemoryRecorder`, the journal
boundary as its sink), under a journal source that holds the journal to its rules
(:class:`ReplaySource`). Each tag's re-recorded records (journal entries, outputs, deadline
and mode events, logs, the digest) are compared with the trace's as the tag ends; then the
summary, the manifest fields the program determines, the signatures (one key's valid
signature at every flush checkpoint of a signed trace, by a trusted key if the caller names
any: :mod:`replaykit.trace.signing`), and finally the whole file: the re-recording written
out by :class:`TraceWriter` with the trace's manifest must be the trace, byte for byte
(channels, schemas, chunks, indexes, times).
The first difference becomes a :class:`Divergence`: the tag, reaction and port, expected
and actual, and the journal entries that tag consumed.

:func:`proven` is the same check for the forensics commands: they observe the one replay
and report only if it proves the trace.
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .. import programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalDivergence, ReplaySource
from ..journal.guard import DeterminismLeak, guarded
from ..reactor import Environment, Observer, Observers, Tag
from ..trace.format import Attachment, genesis
from ..trace.reader import MAGIC, Trace, TraceError, read_trace
from ..trace.recorder import MemoryRecorder, Message, split_tags, write_trace
from .session import replay_end, replay_environment

if TYPE_CHECKING:  # cryptography is loaded only for traces that carry signatures
    from ..trace.signing import Keyring, SignatureStatus


class SourceChanged(ReplayKitError):
    """``--strict``: the program's source differs from the one that recorded the trace."""


class Unsigned(ReplayKitError):
    """``--key``: the trace carries no signature, so it cannot be from a trusted recorder."""


class Unverified(ReplayKitError):
    """A command that reports only on proven traces was given one that does not verify."""

    exit_code = 1


@dataclass
class Divergence:
    """The first place a trace differs from its re-recorded replay."""

    #: output, journal, event, digest, length, summary, manifest, attachment, signature,
    #: file, error
    kind: str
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
    #: Who signed it (a trace that verifies and carries signatures), checked against the
    #: trusted keys if any were given.
    signature: SignatureStatus | None = None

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
            "signature": self.signature.to_json() if self.signature else None,
        }


class _Stop(BaseException):
    """Raised inside the replay to stop at the first divergence."""


#: What a record on each fixed channel is, in a divergence message (the reader refuses any
#: other channel).
_WHAT = {
    "/journal/clock": "clock reading",
    "/journal/call": "call",
    "/journal/random": "random draw",
    "/journal/physical": "physical action",
    "/digest": "tag digest",
    "/events/deadline": "deadline event",
    "/events/mode": "mode event",
    "/foxglove/log": "log message",
    "/signature": "signature",
}


def _what(topic: str) -> str:
    if topic.startswith("/port/"):
        return f"output {topic[6:]}"
    return _WHAT[topic]


def _record(topic: str) -> str:
    """A record of ``topic``, named as a message's subject."""
    return f"output record of {topic[6:]}" if topic.startswith("/port/") else _WHAT[topic]


def _kind(topic: str) -> str:
    if topic.startswith("/port/"):
        return "output"
    if topic.startswith("/journal/"):
        return "journal"
    if topic == "/digest":
        return "digest"
    return "event"


def _fields(a: Any, b: Any) -> str:
    """The fields in which two records differ, for a one-line message."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = [k for k in sorted(set(a) | set(b)) if a.get(k, _ABSENT) != b.get(k, _ABSENT)]
        if keys:
            return ", ".join(keys)
        return "encoding (same content, other bytes: not canonical JSON)"
    return "content"


_ABSENT = object()


def _duplicate_key(data: bytes) -> str | None:
    """The first key a JSON object of ``data`` has twice, if any."""
    found: list[str] = []

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        keys = [k for k, _ in items]
        if not found and len(set(keys)) != len(keys):
            found.append(next(k for i, k in enumerate(keys) if k in keys[:i]))
        return dict(items)

    json.loads(data, object_pairs_hook=pairs)
    return found[0] if found else None


class _Rerecorder(MemoryRecorder):
    """Re-records the replay and compares each ended tag with the trace's records."""

    def __init__(
        self, trace: Trace, log_ports: frozenset[str], trusted: Keyring | None = None
    ) -> None:
        super().__init__(log_ports, genesis(trace.manifest))
        self.trace = trace
        self.expected, self.after, self.signatures = split_tags(trace.messages)
        self.divergence: Divergence | None = None
        self.trusted = trusted
        self.signature: SignatureStatus | None = None

    def tag_ended(self, tag: Tag) -> None:
        records = self.enc.end(tag)
        i = len(self.tags)
        key = (tag.time, tag.microstep)
        if i >= len(self.expected):
            self.divergence = Divergence(
                kind="length",
                tag=key,
                message=f"replay continues past the trace's last tag to {tag}",
            )
            raise _Stop
        want = self.expected[i]
        if want.tag != tag:
            self.divergence = Divergence(
                kind="length",
                tag=key,
                message=f"replay processed tag {tag} where the trace has {Tag(*want.tag)}",
            )
            raise _Stop
        self.compare(tag, records.messages, want.messages)
        self.tags.append(records)

    def compare(self, tag: Tag, got: list[Message], want: list[Message]) -> None:
        """First difference between the replay's records at ``tag`` and the trace's.

        Pairwise is enough: a tag's records end with its one digest record on both sides
        (``split_tags``, ``enc.end``), so if every pair matches, so do the lengths; a tag
        cut short by a divergence (:func:`_partial`) has no digest yet and is a prefix.
        """
        for k, (g, w) in enumerate(zip(got, want, strict=False)):
            if g != w:
                self.divergence = self._differ(tag, got, want, k)
                raise _Stop

    def _differ(self, tag: Tag, got: list[Message], want: list[Message], k: int) -> Divergence:
        key = (tag.time, tag.microstep)
        g, w = got[k], want[k]
        exp_ports = [json.loads(m[2]) for m in want if m[0].startswith("/port/")]
        act_ports = [json.loads(m[2]) for m in got[: k + 1] if m[0].startswith("/port/")]
        exp, act = json.loads(w[2]), json.loads(g[2])
        if want[k + 1 : k + 2] == [g]:
            # The trace has a record here that the replay does not produce.
            return Divergence(
                kind=_kind(w[0]),
                tag=key,
                message=f"the trace has {_a(_what(w[0]))} the replay does not produce",
                reaction=exp.get("reaction", ""),
                port=exp.get("port", "") if w[0].startswith("/port/") else "",
                expected=exp,
                actual="<nothing>",
                expected_records=exp_ports,
                actual_records=act_ports,
            )
        reaction = act.get("reaction", "")
        if w[0] == g[0] and w[1] != g[1]:
            message = f"{_what(g[0])} logged at {w[1]} ns, not at its tag's time {g[1]} ns"
            return Divergence(
                kind=_kind(g[0]),
                tag=key,
                message=message,
                reaction=reaction,
                expected=w[1],
                actual=g[1],
            )
        if w[0] == g[0] and (dup := _duplicate_key(w[2])) is not None:
            # Which copy a JSON parser keeps differs between parsers (and releases): say what
            # the bytes are, not what one parser made of them.
            return Divergence(
                kind=_kind(g[0]),
                tag=key,
                message=f"{_record(g[0])} is not canonical JSON (key {dup!r} twice)",
                reaction=reaction,
                expected=exp,
                actual=act,
            )
        if g[0].startswith("/port/") and w[0].startswith("/port/"):
            port = act["port"]
            if exp["port"] != port:
                message = f"replay wrote {port} where the trace has {exp['port']}"
            elif w[0] != g[0]:
                message = f"the trace's record of {port} is on channel {w[0]}"
            elif exp["value"] != act["value"]:
                message = f"{port} differs"
            else:
                message = f"output record of {port} differs in {_fields(exp, act)}"
            return Divergence(
                kind="output",
                tag=key,
                message=message,
                reaction=reaction,
                port=port,
                expected=exp["value"],
                actual=act["value"],
                expected_records=exp_ports,
                actual_records=act_ports,
            )
        if w[0] != g[0]:
            message = f"replay produces {_a(_what(g[0]))} where the trace has {_a(_what(w[0]))}"
        elif g[0] == "/digest" and _fields(exp, act) == "digest":
            message = (
                f"digest differs at tag {tag} though every record matched "
                "(the trace's digest chain was altered)"
            )
        else:
            message = f"{_what(g[0])} differs from the replay's in {_fields(exp, act)}"
        return Divergence(
            kind=_kind(g[0]),
            tag=key,
            message=message,
            reaction=reaction,
            expected=exp,
            actual=act,
        )


def _a(what: str) -> str:
    return ("an " if what[0] in "aeiou" else "a ") + what


def _partial(rec: _Rerecorder, env: Environment | None) -> None:
    """After the replay stopped mid-tag: does a record made before it already differ?"""
    if env is None or len(rec.tags) >= len(rec.expected):
        return
    tag = env.tag
    want = rec.expected[len(rec.tags)]
    if want.tag != tag:
        return
    got = rec.enc.physical.get((tag.time, tag.microstep), []) + rec.enc.pending
    try:
        rec.compare(tag, got, want.messages)
    except _Stop:
        pass


_STOPPED_BY = re.compile(r"(end|interrupt|recovered|error: [A-Za-z_][A-Za-z0-9_]*)\Z")


def check(
    trace: Trace,
    *,
    observer: Observer | None = None,
    guard: bool = True,
    trusted: Keyring | None = None,
) -> VerifyReport:
    """Verify a trace read into memory, with ``observer`` watching the same replay.

    With ``trusted`` keys the trace must be signed, by one of them: an unsigned trace is
    :class:`Unsigned` (exit 2), another signer a divergence at the first checkpoint.
    """
    m = trace.manifest
    if trusted is not None and not trace.signatures:
        raise Unsigned(f"{trace.path}: the trace is not signed, and a trusted key was required")
    spec = programs.get(m.program.id)
    source_changed = spec.source_digest() != m.program.source_digest
    rec = _Rerecorder(trace, spec.log_ports, trusted)
    div: Divergence | None = None
    env: Environment | None = None
    summary = trace.summary
    complete = summary is not None and summary.complete

    try:
        env, _ = replay_environment(
            trace,
            observer=rec if observer is None else Observers(rec, observer),
            source=ReplaySource(trace.entries, clock=m.clock),
            sink=rec.entry,
        )
        with guarded(env, guard, spec.modules):
            env.run(until=replay_end(trace))
    except _Stop:
        div = rec.divergence
    except (DeterminismLeak, TraceError):
        # A leak is its own report; a manifest the program cannot be built from is
        # unusable input (exit 2), not a divergence.
        raise
    except JournalDivergence as e:
        _partial(rec, env)
        div = rec.divergence or Divergence(
            kind="journal",
            tag=(e.tag.time, e.tag.microstep) if e.tag else None,
            message=str(e),
            reaction=e.reaction,
            expected=e.expected,
            actual=e.actual,
        )
    except ReplayKitError as e:
        # Anything else the replayed program raised is a divergence from a run that did not.
        _partial(rec, env)
        div = rec.divergence or Divergence(kind="error", tag=None, message=str(e))
    if div is None:
        div = _after(trace, rec, env, spec.attachments())
    if div is not None and div.tag is not None and div.kind != "signature":
        div.inputs = [e.model_dump() for e in trace.entries if (e.time, e.microstep) == div.tag]
    return VerifyReport(
        path=trace.path,
        identical=div is None,
        tags=rec.enc.digester.tags,
        outputs=rec.enc.counts[0],
        final_digest=rec.enc.digester.digest,
        expected_digest=trace.final_digest,
        source_changed=source_changed,
        divergence=div,
        truncated=not complete,
        signature=rec.signature if div is None else None,
    )


def _after(
    trace: Trace, rec: _Rerecorder, env: Environment | None, attachments: list[Attachment]
) -> Divergence | None:
    """Everything past the per-tag records: the rest of the trace, summary, manifest, file."""
    done = len(rec.tags)
    if done < len(rec.expected):
        nxt = rec.expected[done].tag
        return Divergence(
            kind="length",
            tag=(nxt.time, nxt.microstep),
            message=f"replay ended before the trace's tag {nxt}",
        )
    if rec.after:
        topic, time, data = rec.after[0]
        body = json.loads(data)
        tag = (time, body.get("microstep", 0))
        return Divergence(
            kind=_kind(topic),
            tag=tag,
            message=f"the trace has {_a(_what(topic))} after its last tag's digest",
            expected=body,
            actual="<nothing>",
        )
    summary = trace.summary
    assert summary is not None and env is not None
    if not _STOPPED_BY.match(summary.stopped_by):
        return Divergence(
            kind="summary",
            tag=None,
            message=f"summary.stopped_by {summary.stopped_by[:40]!r} is not how a recording stops",
        )
    want = rec.enc.summary(summary.stopped_by)
    for name in type(want).model_fields:
        a, b = getattr(summary, name), getattr(want, name)
        if a != b:
            return Divergence(
                kind="summary",
                tag=None,
                message=f"summary.{name} says {a!r}, the replay has {b!r}",
                expected=a,
                actual=b,
            )
    m = trace.manifest
    for name, built in (("timeout_ns", env.timeout), ("keepalive", env.keepalive)):
        if getattr(m, name) != built:
            return Divergence(
                kind="manifest",
                tag=None,
                message=f"manifest.{name} says {getattr(m, name)!r}, the program built from "
                f"its config has {built!r}",
                expected=getattr(m, name),
                actual=built,
            )
    return _attachments(trace, attachments) or _signatures_and_file(trace, rec, attachments)


def _attachments(trace: Trace, files: list[Attachment]) -> Divergence | None:
    """The trace's attachments must be the program's files (an LF program's: the source
    the user named), in order: re-recording writes those."""
    got = [(a.name, a.media_type, a.data) for a in trace.attachments]
    for k in range(max(len(got), len(files))):
        g = got[k] if k < len(got) else None
        w = files[k] if k < len(files) else None
        if g == w:
            continue
        if g is None:
            message = f"the trace lacks the program's file {w[0][:80]!r} as an attachment"  # type: ignore[index]
        elif w is None:
            message = f"the trace has an attachment {g[0][:80]!r}, which is no file of the program"
        elif g[:2] != w[:2]:
            message = (
                f"the trace's attachment {g[0][:80]!r} ({g[1][:40]}) is not the program's "
                f"file {w[0][:80]!r} ({w[1]})"
            )
        else:
            message = f"the trace's attachment {g[0][:80]!r} is not the program's file of that name"
        return Divergence(kind="attachment", tag=None, message=message)
    return None


def _signatures_and_file(
    trace: Trace, rec: _Rerecorder, attachments: list[Attachment]
) -> Divergence | None:
    left = dict(rec.signatures)
    checkpoints: list[tuple[Tag, str, bytes | None]] = []
    manifest_digest = ""

    def sign(tag: Tag, digest: str, manifest: str) -> bytes | None:
        # The trace's own signature at each checkpoint goes into the re-recording, so the
        # file comparison covers its place and bytes; audit() below checks what it says.
        nonlocal manifest_digest
        manifest_digest = manifest
        data = left.pop(tag, None)
        checkpoints.append((tag, digest, data))
        return data

    out = io.BytesIO()
    summary = rec.enc.summary(trace.summary.stopped_by)  # type: ignore[union-attr]
    write_trace(out, trace.manifest, rec.tags, summary, sign, attachments, rec.enc.schemas)
    if left:
        tag = min(left)
        return Divergence(
            kind="signature",
            tag=(tag.time, tag.microstep),
            message=f"a signature at tag {tag}, which is not a flush checkpoint",
        )
    want = out.getvalue()
    got = trace.raw[:]
    if want != got:
        return _file_difference(want, got)
    if not rec.signatures:
        return None
    # Last: a failed signature is reported only for a file that is otherwise exactly what
    # replaykit writes for this run (so it is what tells a consistent forgery).
    from ..trace import signing

    result = signing.audit(checkpoints, manifest_digest, rec.trusted)
    if isinstance(result, signing.SignatureProblem):
        return Divergence(
            kind="signature",
            tag=(result.tag.time, result.tag.microstep),
            message=result.message,
            expected=result.expected,
            actual=result.actual,
        )
    rec.signature = result
    return None


def _file_difference(want: bytes, got: bytes) -> Divergence:
    """Name the first record at which the file differs from the re-recorded one."""
    at = next((i for i, (a, b) in enumerate(zip(want, got)) if a != b), min(len(want), len(got)))
    # The reader accepts no byte past the closing magic, so ``got`` never extends ``want``.
    name, start = _record_at(want, at)
    message = (
        f"the file differs from what the recorder writes for this run, in its {name} "
        f"record at byte {start}"
    )
    return Divergence(kind="file", tag=None, message=message)


_RECORDS = {
    0x01: "header",
    0x02: "footer",
    0x03: "schema",
    0x04: "channel",
    0x05: "message",
    0x06: "chunk",
    0x07: "message index",
    0x08: "chunk index",
    0x09: "attachment",
    0x0A: "attachment index",
    0x0B: "statistics",
    0x0C: "metadata",
    0x0D: "metadata index",
    0x0E: "summary offset",
    0x0F: "data end",
}


def _record_at(raw: bytes, offset: int) -> tuple[str, int]:
    """The top-level record of ``raw`` that holds byte ``offset`` (the file is well framed)."""
    pos = len(MAGIC)
    while pos + 9 <= len(raw):
        end = pos + 9 + int.from_bytes(raw[pos + 1 : pos + 9], "little")
        if offset < end:
            return _RECORDS.get(raw[pos], "unknown"), pos
        pos = end
    return "closing magic", pos


def verify(
    path: str,
    *,
    strict: bool = False,
    trace: Trace | None = None,
    guard: bool = True,
    trusted: Keyring | None = None,
) -> VerifyReport:
    """Verify one trace; raise :class:`TraceError` if it cannot be used.

    With ``guard`` (the default) the replay runs under the determinism guard: a reaction
    that reads the clock, randomness, the environment or the network outside the journal
    boundary raises :class:`~replaykit.journal.guard.DeterminismLeak` (exit code 1). With
    ``trusted`` keys (:func:`replaykit.trace.signing.load_trusted`) the trace must also be
    signed by one of them at every flush checkpoint (:class:`Unsigned` if it is not signed).
    """
    trace = trace if trace is not None else read_trace(path)
    spec = programs.get(trace.manifest.program.id)
    if strict and spec.source_digest() != trace.manifest.program.source_digest:
        raise SourceChanged(
            f"{path}: program {spec.id} source differs from the one that recorded this trace"
        )
    report = check(trace, guard=guard, trusted=trusted)
    report.path = path
    return report


def proven(trace: Trace, observer: Observer | None = None, *, what: str = "this command") -> None:
    """Replay ``trace`` under ``observer`` and prove it; :class:`Unverified` if it does not.

    The forensics commands observe this one replay, so what they report (misses, latencies,
    outcomes) comes from the replay of a trace that verifies, never from unchecked records.
    """
    report = check(trace, observer=observer)
    if not report.identical:
        d = report.divergence
        assert d is not None
        at = f" at tag {Tag(*d.tag)}" if d.tag else ""
        raise Unverified(
            f"{trace.path}: does not verify (diverges{at}: {d.message}); {what} reports only "
            "on traces that verify (`replay verify` shows the divergence)"
        )
