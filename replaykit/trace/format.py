"""The trace contract: format version, channel names, their schemas, and what is exempt.

See ``docs/trace-format.md`` for the prose version. Everything a reader relies on is here,
and every schema text a trace carries is produced here, once: verify compares whatever the
recorder writes.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import json
import typing
from importlib import resources
from typing import Any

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

#: The version this replaykit writes and reads (older ones are refused: see the format doc;
#: ``replay upgrade`` converts them). 3: schemas Foxglove's parser accepts, typed port values.
FORMAT_VERSION = 3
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


# ------------------------------------------------------------------------ schemas
#
# Every schema a trace carries is in the JSON Schema subset Foxglove's parser reads
# (``parseJsonSchema`` of Foxglove Studio, also Lichtblick's): an object's fields each have
# one ``type`` (boolean, string, number, integer, object with ``properties``, or array of
# one of those but array), or are a ``oneOf`` of numeric ``const``s; no ``$ref``, no null,
# no type lists. A field that may hold any JSON value (a call's request and reply, an
# untyped port's value) has no type there, so it is declared under ``patternProperties``
# (``^reply$``): the same meaning in JSON Schema, and not a field Foxglove's parser reads.
# ``tests/golden/test_foxglove.py`` runs that parser on every schema of every golden trace.

#: What pydantic writes for a model that is for its own use (titles made from field names,
#: defaults): not part of a trace's schemas.
_DROPPED = frozenset({"title", "default"})


def _subset(node: dict[str, Any], defs: dict[str, Any]) -> dict[str, Any]:
    """A pydantic JSON Schema node in Foxglove's subset: references inlined, titles and
    defaults dropped, untyped fields moved to patternProperties."""
    ref = node.get("$ref")
    if ref is not None:
        node = {**defs[ref.rsplit("/", 1)[1]], **{k: v for k, v in node.items() if k != "$ref"}}
    out = {k: v for k, v in node.items() if k not in _DROPPED and k != "$defs"}
    # What pydantic releases write differently for the same model, made one form (a trace's
    # bytes must not depend on the recorder's pydantic): a const is not also a one-member
    # enum (2.9 adds it), and an object's extra keys are allowed unless said otherwise
    # (2.10+ says so for a dict[str, Any]).
    if "const" in out and out.get("enum") == [out["const"]]:
        del out["enum"]
    if out.get("additionalProperties") is True:
        del out["additionalProperties"]
    if "anyOf" in out:
        raise TypeError(f"a union has no schema Foxglove reads: {node}")
    if "items" in out:
        out["items"] = _subset(out["items"], defs)
    if "properties" in out:
        props: dict[str, Any] = {}
        anything: dict[str, Any] = {}
        for name, sub in out["properties"].items():
            sub = _subset(sub, defs)
            if "type" in sub or "oneOf" in sub:
                props[name] = sub
            else:
                anything[f"^{name}$"] = sub
        out["properties"] = props
        if anything:
            out["patternProperties"] = anything
    return out


def json_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON Schema of a model's channel, as a trace carries it (``foxglove.Log``'s is
    Foxglove's own, verbatim from ``@foxglove/schemas``: the package file beside this one)."""
    if model is FoxgloveLog:
        return json.loads(resources.files(__package__).joinpath("foxglove.Log.json").read_text())
    raw = model.model_json_schema()
    return _subset(raw, raw.get("$defs", {}))


@functools.cache
def schema_text(model: type[BaseModel]) -> bytes:
    """The JSON Schema registered with a model's channel (every channel but a typed port's:
    see :func:`port_schema`)."""
    # Foxglove's in its own key order (its field order is the order panels show fields in).
    return json.dumps(json_schema(model), sort_keys=model is not FoxgloveLog).encode()


_SCALARS: dict[Any, str] = {bool: "boolean", int: "integer", float: "number", str: "string"}


def value_schema(value_type: Any) -> dict[str, Any] | None:
    """The JSON Schema of the values of a port declared with ``value_type``, as the trace
    records them (see ``journal/canonical.py``: an enum member is its name), or None when
    Foxglove's subset has no schema for it: ``None``, ``Any``, a union, a dict, a list of
    lists... (the port is then recorded as untyped)."""
    if value_type in _SCALARS:
        return {"type": _SCALARS[value_type]}
    if isinstance(value_type, type) and issubclass(value_type, enum.Enum):
        return {"type": "string", "enum": [m.name for m in value_type]}
    if typing.get_origin(value_type) is list:
        (item,) = typing.get_args(value_type)
        inner = value_schema(item)
        if inner is not None and inner["type"] != "array":
            return {"type": "array", "items": inner}
    return None


def _label(value_type: Any) -> str:
    """A type's name in a schema name: ``float``, ``Gear``, ``list[float]``."""
    if isinstance(value_type, type) and typing.get_origin(value_type) is None:
        return value_type.__name__
    return repr(value_type).replace("typing.", "")


@functools.cache
def port_schema(value_type: Any) -> tuple[str, bytes]:
    """The schema (name, text) of a port channel whose values have type ``value_type``: the
    ``PortRecord`` schema with ``value`` of that type (``replaykit.PortRecord.float``), or
    for an untyped port (no type, or none Foxglove's subset can say) ``PortRecord``'s own,
    whose ``value`` is any JSON value."""
    schema = json_schema(PortRecord)
    value = value_schema(value_type)
    if value is None:
        return schema_name(PortRecord), schema_text(PortRecord)
    schema["properties"]["value"] = value
    del schema["patternProperties"]
    schema["required"] = [*schema["required"], "value"]
    name = f"{schema_name(PortRecord)}.{_label(value_type)}"
    return name, json.dumps(schema, sort_keys=True).encode()


def typed_port(topic: str, name: str) -> bool:
    """Whether ``name`` is the schema name of a typed port's channel :func:`port_schema`
    writes (its text depends on the port's type, which only the program knows)."""
    return topic.startswith(PORT_PREFIX) and name.startswith(f"{schema_name(PortRecord)}.")


def model_for(topic: str) -> type[BaseModel] | None:
    """The model of a topic, or None if replaykit does not know it."""
    if topic.startswith(PORT_PREFIX):
        return PortRecord
    if topic == SIGNATURE:
        return Signature
    return CHANNELS.get(topic)
