"""The trace contract: format version, channel names and their schemas.

See ``docs/trace-format.md`` for the prose version. Everything a reader relies on is here.
"""

from __future__ import annotations

import json

from pydantic import BaseModel

from ..journal.entries import (
    CallEntry,
    ClockEntry,
    DeadlineEvent,
    FoxgloveLog,
    ModeEvent,
    PhysicalEntry,
    PortRecord,
    RandomEntry,
    TagDigest,
)

#: The version this replaykit writes; it reads this one and older.
FORMAT_VERSION = 1
PROFILE = "replaykit"
MANIFEST = "replaykit.manifest"
SUMMARY = "replaykit.summary"

#: Topic -> model, for the fixed channels.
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

#: Every model with a registered schema.
MODELS: tuple[type[BaseModel], ...] = (*CHANNELS.values(), PortRecord)

ENTRY_TOPICS = {
    "clock": "/journal/clock",
    "call": "/journal/call",
    "random": "/journal/random",
    "physical": "/journal/physical",
}


def schema_name(model: type[BaseModel]) -> str:
    """The MCAP schema name of a model (Foxglove's own for its types)."""
    if model is FoxgloveLog:
        return "foxglove.Log"
    return f"replaykit.{model.__name__}"


def schema_text(model: type[BaseModel]) -> bytes:
    """The JSON Schema registered with a model's channel."""
    return json.dumps(model.model_json_schema(), sort_keys=True).encode()


def model_for(topic: str) -> type[BaseModel] | None:
    """The model of a topic, or None if replaykit does not know it."""
    if topic.startswith(PORT_PREFIX):
        return PortRecord
    return CHANNELS.get(topic)
