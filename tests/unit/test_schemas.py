"""The schemas a trace carries: Foxglove's JSON Schema subset, typed ports, the fallback.

Foxglove's own parser runs on them in tests/golden/test_foxglove.py; this checks the
derivation itself.
"""

from __future__ import annotations

import enum
import json
from typing import Any

from replaykit.journal.entries import PortRecord
from replaykit.reactor import Environment, Reactor, SimulatedClock
from replaykit.trace.format import MODELS, json_schema, port_schema, schema_text, value_schema
from replaykit.trace.recorder import MemoryRecorder


class Gear(enum.Enum):
    LOW = 1
    HIGH = 2


def _walk(node: Any) -> list[dict[str, Any]]:
    if isinstance(node, dict):
        return [node] + [n for v in node.values() for n in _walk(v)]
    if isinstance(node, list):
        return [n for v in node for n in _walk(v)]
    return []


def test_no_reference_null_or_type_list_in_any_schema() -> None:
    for model in MODELS:
        for node in _walk(json.loads(schema_text(model))):
            assert not {"$ref", "$defs", "anyOf", "allOf"} & set(node), (model, node)
            assert node.get("type") != "null" and not isinstance(node.get("type"), list)
        for name, sub in json.loads(schema_text(model))["properties"].items():
            assert "type" in sub or "oneOf" in sub, (model, name)


def test_untyped_fields_are_pattern_properties() -> None:
    call = json_schema(MODELS[1])
    assert call["patternProperties"] == {"^reply$": {}, "^request$": {}}
    assert call["additionalProperties"] is False
    assert "reply" not in call["properties"]


def test_value_schemas() -> None:
    assert value_schema(float) == {"type": "number"}
    assert value_schema(bool) == {"type": "boolean"}
    assert value_schema(Gear) == {"type": "string", "enum": ["LOW", "HIGH"]}
    assert value_schema(list[int]) == {"type": "array", "items": {"type": "integer"}}
    # No schema in Foxglove's subset: the port is recorded as untyped.
    for t in (None, Any, dict[str, float], list[list[float]], float | None, object):
        assert value_schema(t) is None, t
        assert port_schema(t) == ("replaykit.PortRecord", schema_text(PortRecord))


def test_typed_port_schema() -> None:
    name, text = port_schema(Gear)
    assert name == "replaykit.PortRecord.Gear"
    schema = json.loads(text)
    assert schema["properties"]["value"] == {"type": "string", "enum": ["LOW", "HIGH"]}
    assert schema["required"][-1] == "value" and "patternProperties" not in schema
    assert port_schema(list[str])[0] == "replaykit.PortRecord.list[str]"


class _Shift(Reactor):
    def __init__(self, name: str, parent: Reactor | None) -> None:
        super().__init__(name, parent)
        self.gear = self.output("gear", type=Gear)
        self.speeds = self.output("speeds", 2, type=float)
        self.note = self.output("note")
        t = self.timer("t", 0)
        self.reaction(self.go, triggers=[t], effects=[self.gear, self.speeds, self.note])

    def go(self) -> None:
        self.gear.set(Gear.HIGH)
        self.speeds[1].set(2.5)
        self.note.set({"any": "json"})


def test_a_recording_registers_each_ports_declared_type() -> None:
    rec = MemoryRecorder()
    Environment(_Shift("main", None), observer=rec, clock=SimulatedClock()).run()
    assert rec.enc.schemas == {
        "/port/main.gear": port_schema(Gear),
        "/port/main.speeds[1]": port_schema(float),
        "/port/main.note": port_schema(None),
    }
    values = {t: json.loads(d)["value"] for t, _, d in rec.messages if t.startswith("/port/")}
    assert values == {
        "/port/main.gear": "HIGH",
        "/port/main.speeds[1]": 2.5,
        "/port/main.note": {"any": "json"},
    }
