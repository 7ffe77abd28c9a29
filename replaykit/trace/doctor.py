"""``replay doctor``: is a trace whole and self-consistent? A structural check, no replay.

On top of the MCAP checks of :mod:`.mcapscan` (what ``mcap doctor`` checks: record
framing, CRCs, schema and channel records, chunk time ranges, the Statistics record, a
DataEnd and a Footer), it checks what replaykit's format promises (``docs/trace-format.md``):

- the header names the replaykit profile; every channel is a replaykit topic, JSON-encoded,
  with the schema this replaykit registers for it (another schema is a warning: an older
  or newer writer);
- every message validates against its channel's model, and its ``log_time`` is its tag's
  logical time;
- the manifest is there and valid, and so is the summary (a recording that did not finish
  has none: ``replay recover`` salvages it);
- tags ascend; every record of a tag (journal entries, outputs, events, logs) belongs to it,
  its port records are numbered 0, 1, ..., and all of them chain, with the previous digest
  (the first tag's from the manifest's identity), into the tag's recorded digest (so an
  edited input or output is found without re-executing anything); journal keys are unique
  and each reaction's indices at a tag count from 0 without gaps;
- the summary's counts, end tag and final digest are what the records add up to.

It never replays, builds a program or trusts a length: a damaged trace gets findings, not
a traceback. Whether the *program* still produces the recorded outputs is ``replay
verify``'s question.
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Any

from mcap.records import Message
from pydantic import ValidationError

from ..journal.canonical import chain
from ..journal.entries import MAX_RECORD_BYTES, Manifest, Summary
from ..reactor import Tag
from .format import (
    DIGEST,
    FORMAT_VERSION,
    MANIFEST,
    PORT_PREFIX,
    PROFILE,
    SIGNATURE,
    SUMMARY,
    genesis,
    model_for,
    schema_name,
    schema_text,
    typed_port,
)
from .mcapscan import ChannelInfo, Issue, Scan, read_profile, scan
from .reader import (
    TraceError,
    _check_fields,
    _check_summary,
    _parse_json_model,
    _parse_manifest,
    _Refused,
)

TagKey = tuple[int, int]

#: Findings of one kind beyond this many are counted, not listed.
MAX_REPEATS = 3


@dataclass
class Diagnosis:
    """What ``replay doctor`` found in one trace."""

    path: str
    issues: list[Issue]
    messages: int
    tags: int
    outputs: int
    entries: int
    final_digest: str
    complete: bool

    @property
    def ok(self) -> bool:
        """True if nothing is wrong (warnings allowed)."""
        return not any(i.severity == "error" for i in self.issues)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "path": self.path,
            "ok": self.ok,
            "errors": [i.message for i in self.issues if i.severity == "error"],
            "warnings": [i.message for i in self.issues if i.severity == "warning"],
            "messages": self.messages,
            "tags": self.tags,
            "outputs": self.outputs,
            "entries": self.entries,
            "final_digest": self.final_digest,
            "complete": self.complete,
        }


class NotATrace(TraceError):
    """An MCAP file, but of another profile (a ROS bag, say): nothing for doctor to judge."""

    def __init__(self, path: str, profile: str) -> None:
        self.profile = profile
        super().__init__(
            path,
            f"an MCAP file of profile {profile!r}, not a replaykit trace "
            "(`replay info` shows what it holds)",
        )


@dataclass
class _Checker:
    """Follows the messages of a trace in order and checks what they claim."""

    path: str
    issues: list[Issue] = field(default_factory=list)
    repeats: Counter[str] = field(default_factory=Counter)
    channels_checked: set[int] = field(default_factory=set)
    #: The current tag's records: (its tag if it names one, port seq or -1, topic, data).
    pending: list[tuple[TagKey | None, int, str, bytes]] = field(default_factory=list)
    #: Every ended tag: (tag, recorded digest, its (topic, data) records).
    ended: list[tuple[TagKey, str, list[tuple[str, bytes]]]] = field(default_factory=list)
    digest: str = ""
    last_tag: TagKey | None = None
    tags: int = 0
    outputs: int = 0
    entries: int = 0
    misses: int = 0
    keys: dict[tuple[int, int, str], list[int]] = field(default_factory=lambda: defaultdict(list))

    def error(self, kind: str, message: str) -> None:
        """An error; only the first :data:`MAX_REPEATS` of one ``kind`` are listed."""
        self.repeats[kind] += 1
        if self.repeats[kind] <= MAX_REPEATS:
            self.issues.append(Issue("error", message))

    def channel(self, ch: ChannelInfo, scan_: Scan) -> Any:
        model = model_for(ch.topic)
        if ch.id in self.channels_checked:
            return model
        self.channels_checked.add(ch.id)
        if model is None:
            self.error("topic", f"channel {ch.topic!r} is not a replaykit topic")
            return None
        if ch.message_encoding != "json":
            self.error("encoding", f"channel {ch.topic} is {ch.message_encoding!r}, not json")
        schema = scan_.schemas.get(ch.schema_id)
        if schema is None:
            self.error("schema", f"channel {ch.topic} has no schema")
        elif typed_port(ch.topic, schema.name) and schema.encoding == "jsonschema":
            pass  # its value's type is the program's: verify re-records and compares it
        elif schema.name != schema_name(model) or schema.encoding != "jsonschema":
            self.error(
                "schema",
                f"channel {ch.topic} has schema {schema.name!r} ({schema.encoding}), "
                f"expected {schema_name(model)!r} (jsonschema)",
            )
        elif schema.data != schema_text(model):
            self.issues.append(
                Issue(
                    "warning",
                    f"the schema of {ch.topic} differs from this replaykit's "
                    "(written by another version?)",
                )
            )
        return model

    def message(self, m: Message, ch: ChannelInfo | None, scan_: Scan) -> None:
        """Check one message (the scan's ``on_message``)."""
        if ch is None:
            return  # the scan has said so
        model = self.channel(ch, scan_)
        if model is None:
            return
        topic = ch.topic
        if len(m.data) > MAX_RECORD_BYTES:
            self.error("size", f"a message on {topic} exceeds {MAX_RECORD_BYTES} bytes")
            return
        try:
            parsed = model.model_validate_json(m.data, strict=True)
            _check_fields(topic, parsed)
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(x) for x in err["loc"]) or "message"
            self.error(
                f"invalid {topic}", f"a message on {topic} violates its schema: {loc}: {err['msg']}"
            )
            return
        except _Refused as e:
            self.error(f"invalid {topic}", str(e))
            return
        time = getattr(parsed, "time", None)
        if time is not None and m.log_time != time:
            self.error("log_time", f"a message on {topic} has log_time {m.log_time}, tag {time}")
        if topic == SIGNATURE:
            return  # no digest covers a signature
        if topic != DIGEST:
            tag = (parsed.time, parsed.microstep) if hasattr(parsed, "microstep") else None
            seq = parsed.seq if topic.startswith(PORT_PREFIX) else -1
            self.pending.append((tag, seq, topic, bytes(m.data)))
        if topic.startswith(PORT_PREFIX):
            self.outputs += 1
        elif topic.startswith("/journal/"):
            self.entries += 1
            if parsed.kind != "physical":
                self.keys[(parsed.time, parsed.microstep, parsed.reaction)].append(parsed.index)
        elif topic == "/events/deadline":
            self.misses += 1
        elif topic == "/digest":
            self.tag_digest((parsed.time, parsed.microstep), parsed.digest, parsed.records)

    def tag_digest(self, tag: TagKey, recorded: str, count: int) -> None:
        if self.last_tag is not None and tag <= self.last_tag:
            self.error("order", f"tag {_tag(tag)} comes after tag {_tag(self.last_tag)}")
        other = next((p[0] for p in self.pending if p[0] is not None and p[0] != tag), None)
        if other is not None:
            self.error("stray", f"a record of tag {_tag(other)} is recorded inside tag {_tag(tag)}")
        seqs = [p[1] for p in self.pending if p[1] >= 0]
        if seqs != list(range(len(seqs))):
            self.error("seq", f"the outputs of tag {_tag(tag)} are numbered {seqs}, not from 0 up")
        if count != len(self.pending):
            self.error(
                "count",
                f"the digest of tag {_tag(tag)} counts {count} records, found {len(self.pending)}",
            )
        self.ended.append((tag, recorded, [(p[2], p[3]) for p in self.pending]))
        self.pending = []
        self.last_tag = tag
        self.tags += 1

    def chain_check(self, start: str) -> None:
        """Chain every ended tag from ``start`` (the manifest's identity digest)."""
        digest = start
        for tag, recorded, records in self.ended:
            digest = chain(digest, tag[0], tag[1], records)
            if digest != recorded:
                self.error(
                    "digest",
                    f"tag {_tag(tag)}: its records do not chain to the recorded digest "
                    f"{recorded[:16]} (a record, an earlier tag or the manifest was altered)",
                )
                digest = recorded  # judge the next tags on their own
        self.digest = digest

    def keys_check(self) -> None:
        for (time, microstep, reaction), indexes in sorted(self.keys.items()):
            if sorted(indexes) != list(range(len(indexes))):
                self.error(
                    "keys",
                    f"journal entries of {reaction or '<outside reactions>'} at tag "
                    f"{Tag(time, microstep)} have indexes {sorted(indexes)}, not from 0 up",
                )

    def summarize_repeats(self) -> None:
        for kind, n in sorted(self.repeats.items()):
            if n > MAX_REPEATS:
                more = n - MAX_REPEATS
                self.issues.append(Issue("error", f"... and {more} more of that kind ({kind})"))


def doctor(path: str) -> Diagnosis:
    """Check the trace at ``path``; raises TraceError only for a file that is no trace at
    all (missing, not MCAP, or an MCAP file of another profile)."""
    profile = read_profile(path)
    if profile is not None and profile != PROFILE:
        raise NotATrace(path, profile)
    checker = _Checker(path)
    s = scan(path, checker.message)
    issues = list(s.issues)
    if s.stopped is not None or not s.footer:
        where = (
            f"after tag {_tag(checker.last_tag)}" if checker.last_tag else "before its first tag"
        )
        issues.append(
            Issue(
                "warning",
                f"the trace is cut short {where}: `replay recover` ends a copy at its last "
                "complete tag",
            )
        )
    if s.header is not None and s.header.profile != PROFILE:
        issues.append(Issue("error", f"the header's profile is {s.header.profile!r}"))
    checker.keys_check()
    if checker.pending:
        tags = sorted({p[0] for p in checker.pending if p[0] is not None})
        checker.issues.append(
            Issue(
                "warning",
                f"{len(checker.pending)} records"
                + (f" of tag {_tag(tags[0])}" if tags else "")
                + " have no digest (the last tag never ended)",
            )
        )
    manifest, summary = _metadata(path, s, checker)
    if manifest is not None:
        checker.chain_check(genesis(manifest))
    if summary is not None:
        _summary_agrees(summary, checker)
    checker.summarize_repeats()
    issues.extend(checker.issues)
    return Diagnosis(
        path=path,
        issues=issues,
        messages=s.messages,
        tags=checker.tags,
        outputs=checker.outputs,
        entries=checker.entries,
        final_digest=checker.digest if checker.tags else "",
        complete=bool(summary and summary.complete) and s.footer and s.stopped is None,
    )


def _metadata(path: str, s: Scan, checker: _Checker) -> tuple[Manifest | None, Summary | None]:
    """Check the manifest and the summary records; each if it is usable."""
    manifests = [m for m in s.metadata if m.name == MANIFEST]
    summaries = [m for m in s.metadata if m.name == SUMMARY]
    if not manifests:
        checker.error("manifest", "no replaykit manifest (the file was cut before it?)")
    manifest: Manifest | None = None
    for m in manifests[:1]:
        try:
            manifest = _parse_manifest(path, m.metadata, FORMAT_VERSION)
        except TraceError as e:
            checker.error("manifest", e.problem)
    if len(manifests) > 1 or len(summaries) > 1:
        checker.error("metadata", "more than one manifest or summary record")
    if not summaries:
        checker.error(
            "summary",
            "no summary: the recording did not finish (`replay recover` salvages what it holds)",
        )
        return manifest, None
    try:
        summary: Summary = _parse_json_model(path, summaries[0].metadata, "summary", Summary)
        _check_summary(path, summary)
    except TraceError as e:
        checker.error("summary", e.problem)
        return manifest, None
    return manifest, summary


def _summary_agrees(summary: Summary, c: _Checker) -> None:
    """The summary's figures are what the records add up to."""
    claims = [
        ("tags", summary.tags, c.tags),
        ("outputs", summary.outputs, c.outputs),
        ("entries", summary.entries, c.entries),
        ("deadline_misses", summary.deadline_misses, c.misses),
        ("final_digest", summary.final_digest, c.digest if c.tags else summary.final_digest),
    ]
    if c.last_tag is not None:
        end = (summary.end_time, summary.end_microstep)
        if end != c.last_tag:
            c.error(
                "summary", f"the summary ends at tag {_tag(end)}, the records at {_tag(c.last_tag)}"
            )
    for name, claimed, actual in claims:
        if claimed != actual:
            c.error(
                "summary",
                f"the summary's {name} is {_short(claimed)}, the records give {_short(actual)}",
            )


def _tag(tag: TagKey) -> str:
    return str(Tag(*tag))


def _short(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return text[:16] if isinstance(value, str) and len(value) == 64 else text
