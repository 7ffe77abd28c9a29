"""Journal entries and trace records, as pydantic models.

Each model is the JSON Schema of one MCAP channel; the trace writer registers the schema
with the channel, and the reader validates every message against its model. Entries are
keyed by (tag, reaction, index in reaction): the index counts the boundary crossings one
reaction makes at one tag, so a replay can tell a missing question from a different one.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

#: Largest JSON payload (bytes) a single record may carry; a trace claiming more is refused.
MAX_RECORD_BYTES = 4 * 1024 * 1024


class Record(BaseModel):
    """Common fields: the tag a record belongs to."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    time: int = Field(ge=0, description="logical time of the tag, ns since start")
    microstep: int = Field(ge=0)


class Keyed(Record):
    """A journal entry made by a reaction: keyed by (tag, reaction, index)."""

    reaction: str = Field(description="fully qualified reaction name ('' outside reactions)")
    index: int = Field(ge=0, description="position among this reaction's entries at this tag")

    @property
    def key(self) -> tuple[int, int, str, int]:
        """(time, microstep, reaction, index)."""
        return (self.time, self.microstep, self.reaction, self.index)


class ClockEntry(Keyed):
    """A reading of physical time."""

    kind: Literal["clock"] = "clock"
    reason: str = Field(description="deadline, check_deadline, read, lag")
    value: int = Field(description="physical time, ns since start")
    lag_ns: int = Field(description="value minus the tag's logical time (for plotting)")


class CallEntry(Keyed):
    """An external call (e.g. an LLM request) and its answer."""

    kind: Literal["call"] = "call"
    name: str
    request_digest: str
    request: Any = None
    reply: Any = None
    duration_ns: int = Field(ge=0)
    source: str = Field(default="live", description="live, model:<name>, edit")


class RandomEntry(Keyed):
    """A random draw."""

    kind: Literal["random"] = "random"
    name: str
    value: float


class PhysicalEntry(Record):
    """A physical action and the tag it was assigned."""

    kind: Literal["physical"] = "physical"
    action: str
    value: Any = None


Entry = ClockEntry | CallEntry | RandomEntry | PhysicalEntry


class FoxgloveTime(BaseModel):
    """Foxglove's time type."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sec: int = Field(ge=0)
    nsec: int = Field(ge=0, lt=1_000_000_000)


class FoxgloveLog(BaseModel):
    """A ``foxglove.Log`` message: what a program says to people (the coach's instructions).

    Derived from port records (not part of any digest), so Foxglove's Log panel can show it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, title="foxglove.Log")

    timestamp: FoxgloveTime
    level: int = Field(ge=0, le=5)
    message: str
    name: str
    file: str
    line: int = Field(ge=0)


class PortRecord(Record):
    """A value a reaction set on a port."""

    seq: int = Field(ge=0, description="position among the records of this tag")
    reaction: str
    port: str
    value: Any = None


class TagDigest(Record):
    """The chained digest at the end of a tag: every record of the tag, inputs included."""

    digest: str
    records: int = Field(ge=0, description="how many records of this tag the digest covers")


class Signature(Record):
    """A signature over the chain digest at a flush checkpoint (the tag it names).

    Reserved for signed traces: verify checks where these records stand and that ``digest``
    is the chain digest of their tag; the signature itself is checked against a key the
    reader supplies, never one the trace names. No digest covers them.
    """

    digest: str = Field(description="the chain digest at this tag")
    manifest_digest: str = Field(description="SHA-256 of the manifest record's JSON, hex")
    algorithm: str = Field(description="e.g. ed25519")
    public_key: str = Field(description="the signer's public key, hex")
    signature: str = Field(description="signature over manifest_digest and digest, hex")


class DeadlineEvent(Record):
    """A deadline violation."""

    reaction: str
    deadline_ns: int
    lag_ns: int
    where: Literal["start", "check"]


class ModeEvent(Record):
    """A mode transition that took effect after this tag."""

    reactor: str
    previous: str = Field(description="the mode it left ('' if the reactor was in none)")
    mode: str
    history: bool


class Program(BaseModel):
    """Which program a trace ran: an allow-listed id and a digest of its source."""

    model_config = ConfigDict(extra="forbid")

    id: str
    source_digest: str


class Manifest(BaseModel):
    """Everything needed to rebuild and re-run the program of a trace."""

    model_config = ConfigDict(extra="forbid")

    format_version: int
    program: Program
    config: dict[str, Any]
    backend: dict[str, Any] = Field(default_factory=dict)
    clock: Literal["real", "simulated"]
    fast: bool
    timeout_ns: int | None = None
    keepalive: bool = False
    versions: dict[str, str] = Field(default_factory=dict)
    wall_clock_start: str = ""
    command: str = ""
    fuzz: dict[str, Any] | None = None
    edits: list[dict[str, Any]] | None = None
    origin: dict[str, Any] | None = None


class Summary(BaseModel):
    """Written when a recording finishes: where it ended and its final digest."""

    model_config = ConfigDict(extra="forbid")

    complete: bool
    end_time: int
    end_microstep: int
    tags: int
    final_digest: str
    outputs: int
    entries: int
    deadline_misses: int
    stopped_by: str = ""
    recovered: bool = False
