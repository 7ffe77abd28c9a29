"""The trace contract: format version, channel names, their schemas, and what is exempt.

See ``docs/trace-format.md`` for the prose version. Everything a reader relies on is here,
and every schema text a trace carries is produced here, once: verify compares whatever the
recorder writes.
"""

from __future__ import annotations

import functools
import hashlib
import json

from mcap.writer import IndexType
from pydantic import BaseModel

from ..journal.canonical import encode
from ..journal.entries import (
    CallEntry,
    ClockEntry,
    DeadlineEvent,
    FoxgloveLog,
    Manifest,
    ModeEvent,
    PhysicalEntry,
    PortRecord,
    RandomEntry,
    Signature,
    TagDigest,
)

#: The version this replaykit writes and reads (version 1 is refused: see the format doc).
FORMAT_VERSION = 2
PROFILE = "replaykit"
#: The MCAP header's library field (no version in it: a verified trace is byte-identical
#: to what any replaykit of this format writes).
LIBRARY = "replaykit"
MANIFEST = "replaykit.manifest"
SUMMARY = "replaykit.summary"

#: Topic -> model, for the fixed channels (registered up front, in this order).
CHANNELS: dict[str, type[BaseModel]] = {
    "/journal/clock": ClockEntry,
    "/journal/call": CallEntry,
    "/journal/random": RandomEntry,
    "/journal/physical": PhysicalEntry,
    "/digest": TagDigest,
    "/events/deadline": DeadlineEvent,
    "/events/mode": ModeEvent,
    "/foxglove/log": FoxgloveLog,
}
#: Output channels are one per port: ``/port/<fully qualified port name>``.
PORT_PREFIX = "/port/"
#: Signature records at flush checkpoints (registered when the first one is written). No
#: digest covers them; verify checks them separately.
SIGNATURE = "/signature"
DIGEST = "/digest"

#: Every model with a registered schema, in registration order.
MODELS: tuple[type[BaseModel], ...] = (*CHANNELS.values(), PortRecord, Signature)

ENTRY_TOPICS = {
    "clock": "/journal/clock",
    "call": "/journal/call",
    "random": "/journal/random",
    "physical": "/journal/physical",
}

#: Manifest fields that describe the recording itself, not the run: the only ones verify
#: does not derive or check (they must still parse strictly and be canonical JSON).
EXEMPT_MANIFEST_FIELDS = (
    "versions",
    "wall_clock_start",
    "command",
    "backend",
    "fast",
    "fuzz",
    "edits",
    "origin",
)

#: Manifest fields that say which run this is: the digest chain starts from a digest of
#: them, so the final digest names the program, its configuration and its clock too.
IDENTITY_FIELDS = ("format_version", "program.id", "config", "clock", "timeout_ns", "keepalive")


def genesis(manifest: Manifest) -> str:
    """The digest the chain of a trace with this manifest starts from."""
    identity = {
        "format_version": manifest.format_version,
        "program": manifest.program.id,
        "config": manifest.config,
        "clock": manifest.clock,
        "timeout_ns": manifest.timeout_ns,
        "keepalive": manifest.keepalive,
    }
    return hashlib.sha256(b"replaykit trace v2|" + encode(identity)).hexdigest()


#: A file a trace carries for people to read, never for replaykit to run or parse (an LF
#: program's source): (name, media type, content). The program determines them, so a
#: re-recording writes the same ones and verify's file comparison covers them.
Attachment = tuple[str, str, bytes]
#: Most attachments a trace may carry, and their largest total content (bytes).
MAX_ATTACHMENTS = 64
MAX_ATTACHMENT_BYTES = 8 * 1024 * 1024
#: Longest attachment name or media type (characters).
MAX_ATTACHMENT_NAME = 1024


def index_types(attachments: bool) -> IndexType:
    """The MCAP indexes a trace has: an attachment index only if there are attachments (an
    empty attachment index group is an error to ``mcap doctor``)."""
    kinds = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA
    return kinds | IndexType.ATTACHMENT if attachments else kinds


#: A flush checkpoint at least once per this much logical time (ns).
CHECKPOINT_EVERY = 1_000_000_000


def schema_name(model: type[BaseModel]) -> str:
    """The MCAP schema name of a model (Foxglove's own for its types)."""
    if model is FoxgloveLog:
        return "foxglove.Log"
    return f"replaykit.{model.__name__}"


@functools.cache
def schema_text(model: type[BaseModel]) -> bytes:
    """The JSON Schema registered with a model's channel."""
    return json.dumps(model.model_json_schema(), sort_keys=True).encode()


def model_for(topic: str) -> type[BaseModel] | None:
    """The model of a topic, or None if replaykit does not know it."""
    if topic.startswith(PORT_PREFIX):
        return PortRecord
    if topic == SIGNATURE:
        return Signature
    return CHANNELS.get(topic)
