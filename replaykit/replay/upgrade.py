"""``replay upgrade``: prove a trace of an older format by its own rules, then re-record it
in the current one.

An old trace is still worth keeping (a regression found by fuzzing, say). This replays its
journal with the current recorder and checks the old trace by its format's rules; only if
it proves is the new one written: the same run, in the current format.

- Format 1 chained only the output records into its digests, so a changed input could not
  be told from a recorded one. It is checked as format-1 verify did: every output record
  byte for byte, every digest of the old chain, every entry consumed.
- Format 2 wrote pydantic's JSON Schemas, which Foxglove's parser refuses, and no port
  value types. It is checked as format-2 verify did, record for record: every message the
  replay records (journal entries, outputs, events, digests of the old chain) byte for
  byte, in order, and the summary; only the schema records, which changed, are not
  compared. The new file's digests are chained from the new format's identity.
"""

from __future__ import annotations

import hashlib
from typing import Any

from ..errors import ReplayKitError
from ..journal.boundary import JournalDivergence, ReplaySource
from ..journal.canonical import encode, string
from ..journal.guard import guarded
from ..journal.records import port_record
from ..reactor import Observer, Observers, Port, Reaction, Tag
from ..trace.format import FORMAT_VERSION, SIGNATURE, genesis
from ..trace.reader import OLDER, Trace, read_trace
from ..trace.recorder import MemoryRecorder
from .session import replay_end, replay_environment

#: Where format 1's chain started.
GENESIS_V1 = hashlib.sha256(b"replaykit canonical v1").hexdigest()


class UpgradeError(ReplayKitError):
    """The old trace does not prove by its own rules, so it is not converted."""

    exit_code = 1


def chain_v1(previous: str, time: int, microstep: int, records: list[bytes]) -> str:
    """Format 1's tag digest: the tag and its output records after the previous digest."""
    h = hashlib.sha256(previous.encode())
    h.update(f"|{time}|{microstep}|{len(records)}|".encode())
    for r in records:
        h.update(len(r).to_bytes(8, "little"))
        h.update(r)
    return h.hexdigest()


class _OldRules(Observer):
    """Format 1's verify: output records and the output-only digest chain."""

    def __init__(self, trace: Trace) -> None:
        self.expected = trace.ports_by_tag()
        self.digests = trace.digests
        self.records: list[bytes] = []
        self.digest = GENESIS_V1
        self.tags = 0

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        data = port_record(
            tag.time,
            tag.microstep,
            len(self.records),
            string(reaction.fqn),
            string(port.fqn),
            encode(value),
        )
        want = self.expected.get((tag.time, tag.microstep), [])
        k = len(self.records)
        if k >= len(want) or want[k].data != data:
            raise UpgradeError(f"output {port.fqn} at tag {tag} is not the recorded one")
        self.records.append(data)

    def tag_ended(self, tag: Tag) -> None:
        want = self.expected.get((tag.time, tag.microstep), [])
        if len(self.records) != len(want):
            raise UpgradeError(f"the replay wrote fewer outputs at tag {tag} than recorded")
        if self.tags >= len(self.digests):
            raise UpgradeError(f"the replay continues past the trace's last tag to {tag}")
        d = self.digests[self.tags]
        self.digest = chain_v1(self.digest, tag.time, tag.microstep, self.records)
        if (d.time, d.microstep) != tag or d.digest != self.digest:
            raise UpgradeError(f"the digest at tag {tag} is not the one the replay computes")
        self.records = []
        self.tags += 1


def upgrade(src: str, dst: str) -> Trace:
    """Prove the trace ``src`` of an older format and write it as a current trace to ``dst``."""
    old = read_trace(src, version=OLDER)
    version = old.manifest.format_version
    manifest = old.manifest.model_copy(update={"format_version": FORMAT_VERSION})
    # Format 1's chain is not the one the recorder computes; format 2's is, from its identity.
    rec = MemoryRecorder(genesis=genesis(manifest if version == 1 else old.manifest))
    rules = _OldRules(old) if version == 1 else None
    env, spec = replay_environment(
        old,
        observer=rec if rules is None else Observers(rec, rules),
        source=ReplaySource(old.entries, clock=old.manifest.clock),
        sink=rec.entry,
    )
    rec.enc.log_ports = spec.log_ports
    try:
        with guarded(env, True, spec.modules):
            env.run(until=replay_end(old))
    except (JournalDivergence, UpgradeError) as e:
        raise UpgradeError(f"{src}: does not prove as a format-{version} trace: {e}") from None
    stopped = old.summary.stopped_by if old.summary is not None else "recovered"
    rec.summary = rec.enc.summary(stopped)
    if rules is not None and rules.tags != len(old.digests):
        raise UpgradeError(f"{src}: the replay ended before the trace's last tag")
    if rules is None:
        problem = _format_2_difference(old, rec)
        if problem:
            raise UpgradeError(f"{src}: does not prove as a format-2 trace: {problem}")
    # Saved with the new manifest: a format-2 chain is re-chained from the new identity.
    rec.save(dst, manifest, spec.attachments())
    return read_trace(dst)


def _format_2_difference(old: Trace, rec: MemoryRecorder) -> str:
    """How the replay's records differ from the format-2 trace's ('' if they do not)."""
    want = [(m.topic, m.log_time, m.data) for m in old.messages if m.topic != SIGNATURE]
    got = rec.messages
    for k, (g, w) in enumerate(zip(got, want, strict=False)):
        if g != w:
            return f"its record #{k} ({w[0]} at {w[1]} ns) is not the one the replay records"
    if len(got) != len(want):
        return f"the replay records {len(got)} messages, the trace has {len(want)}"
    if old.summary is not None and rec.summary != old.summary:
        return "its summary differs"
    return ""
