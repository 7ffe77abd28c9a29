"""``replay upgrade``: prove a format-1 trace by its own rules, then re-record it as format 2.

Format 1 chained only the output records into its digests, so a changed input could not be
told from a recorded one. An old trace is still worth keeping (a regression found by
fuzzing, say): this replays its journal, checks it as format-1 verify did (every output
record byte for byte, every digest of the old chain, every entry consumed) and, while doing
so, re-records the replay with the current recorder. Only if the old trace proves is the
new one written: the same run, with its inputs now under the digest chain.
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
from ..trace.format import FORMAT_VERSION, genesis
from ..trace.reader import Trace, read_trace
from ..trace.recorder import MemoryRecorder, save_atomically, write_trace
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
    """Prove the format-1 trace ``src`` and write it as a current trace to ``dst``."""
    old = read_trace(src, version=1)
    manifest = old.manifest.model_copy(update={"format_version": FORMAT_VERSION})
    rules = _OldRules(old)
    rec = MemoryRecorder(genesis=genesis(manifest))
    env, spec = replay_environment(
        old,
        observer=Observers(rec, rules),
        source=ReplaySource(old.entries, clock=old.manifest.clock),
        sink=rec.entry,
    )
    rec.enc.log_ports = spec.log_ports
    try:
        with guarded(env, True, spec.modules):
            env.run(until=replay_end(old))
    except JournalDivergence as e:
        raise UpgradeError(f"{src}: does not prove as a format-1 trace: {e}") from None
    except UpgradeError as e:
        raise UpgradeError(f"{src}: does not prove as a format-1 trace: {e}") from None
    if rules.tags != len(old.digests):
        raise UpgradeError(f"{src}: the replay ended before the trace's last tag")
    stopped = old.summary.stopped_by if old.summary is not None else "recovered"
    summary = rec.enc.summary(stopped)
    files = spec.attachments()
    save_atomically(dst, lambda f: write_trace(f, manifest, rec.tags, summary, attachments=files))
    return read_trace(dst)
