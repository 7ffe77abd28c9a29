"""Foxglove Studio's own parsers on the golden traces and on docs/foxglove-layout.json.

``tools/foxglove/check.js`` runs, under node, ``parseJsonSchema`` and the message path parser
of the published ``@foxglove/studio-base`` 1.48.0 (installed by ``npm ci`` in tools/foxglove:
``.ci/run`` and ``tools/install.sh --dev`` do it). Without node or that install the tests
skip, saying why; CI sets ``REPLAYKIT_REQUIRE_FOXGLOVE=1``, which makes that a failure.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader

from replaykit.journal.entries import CallEntry, FoxgloveLog, ModeEvent, PortRecord
from replaykit.trace.format import CHANNELS, PORT_PREFIX, json_schema, port_schema, schema_name

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "foxglove"
GOLDEN = sorted((ROOT / "traces").glob("*.mcap")) + sorted(
    (ROOT / "traces" / "regressions").glob("*.mcap")
)
LAYOUT = ROOT / "docs" / "foxglove-layout.json"
#: Messages per channel of a trace that Studio's deserializer is run on.
SAMPLE = 25


def _node() -> str:
    node = shutil.which("node")
    missing = (
        "node is not installed"
        if node is None
        else None
        if (TOOL / "node_modules" / "@foxglove" / "studio-base").is_dir()
        else "@foxglove/studio-base is not installed (run `npm ci` in tools/foxglove)"
    )
    if missing is not None:
        if os.environ.get("REPLAYKIT_REQUIRE_FOXGLOVE") == "1":
            pytest.fail(f"{missing}, and REPLAYKIT_REQUIRE_FOXGLOVE=1")
        pytest.skip(missing)
    assert node is not None
    return node


def _layout_paths() -> list[str]:
    layout = json.loads(LAYOUT.read_text())
    out = []
    for config in layout["configById"].values():
        out += [p["value"] for p in config.get("paths", [])]
        out += [config[k] for k in ("topicPath", "topicToRender") if k in config]
    return out


def _channels() -> list[dict[str, Any]]:
    """Every channel of every golden trace, with its schema and its first messages."""
    out: dict[tuple[str, str, str], dict[str, Any]] = {}
    for path in GOLDEN:
        with path.open("rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                assert schema is not None, f"{path.name}: {channel.topic} has no schema"
                key = (path.name, channel.topic, schema.data.decode())
                ch = out.setdefault(
                    key,
                    {
                        "trace": path.name,
                        "topic": channel.topic,
                        "schemaName": schema.name,
                        "schemaEncoding": schema.encoding,
                        "schema": schema.data.decode(),
                        "messages": [],
                    },
                )
                if len(ch["messages"]) < SAMPLE:
                    ch["messages"].append(message.data.decode())
    return list(out.values())


#: Schemas Studio must refuse (pydantic's own JSON Schema of models with a ``$ref``, a
#: nullable field, an untyped field): the parser is live, not a stand-in that accepts all.
_REFUSED = {
    "pydantic:foxglove.Log": FoxgloveLog.model_json_schema(),
    "pydantic:ModeEvent": {
        **ModeEvent.model_json_schema(),
        "properties": {"previous": {"anyOf": [{"type": "string"}, {"type": "null"}]}},
    },
    "pydantic:CallEntry": CallEntry.model_json_schema(),
}


@pytest.fixture(scope="module")
def studio() -> dict[str, Any]:
    """What Foxglove Studio's code makes of every golden channel and layout path."""
    node = _node()
    channels = _channels()
    refused = [
        {
            "topic": name,
            "schemaName": name,
            "schemaEncoding": "jsonschema",
            "schema": json.dumps(s),
            "messages": [],
        }
        for name, s in _REFUSED.items()
    ]
    request = {"channels": channels + refused, "paths": _layout_paths()}
    r = subprocess.run(
        [node, str(TOOL / "check.js")],
        input=json.dumps(request),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    answer: dict[str, Any] = json.loads(r.stdout)
    answer["request"] = channels
    return answer


def _golden(studio: dict[str, Any]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    n = len(studio["request"])
    return list(zip(studio["request"], studio["channels"][:n], strict=True))


def test_studio_accepts_every_schema_of_every_golden_trace(studio: dict[str, Any]) -> None:
    pairs = _golden(studio)
    refused = [f"{c['trace']} {c['topic']}: {a['error']}" for c, a in pairs if "error" in a]
    assert refused == []
    topics = {c["topic"] for c, _ in pairs}
    # Every fixed channel but /journal/random and /journal/physical (the coach draws no
    # random number and has no physical action) and the coach's ports are all covered.
    assert topics >= set(CHANNELS) - {"/journal/random", "/journal/physical"}
    assert sum(t.startswith(PORT_PREFIX) for t in topics) >= 13
    for request, answer in pairs:
        root = answer["datatypes"][request["schemaName"]]["definitions"]
        # Every declared field is a field of Studio's datatype (what panels can show).
        declared = set(json.loads(request["schema"])["properties"])
        assert {f["name"] for f in root if not f.get("isConstant")} == declared
        # Studio's deserializer leaves a replaykit message as it is.
        assert answer["messages"] == [json.loads(m) for m in request["messages"]]


def test_every_fixed_schema_is_accepted(studio: dict[str, Any], tmp_path: Path) -> None:
    """The fixed schemas no golden trace exercises (random draws, physical actions), and a
    typed port's for each type the programs declare, straight from ``format.py``."""
    node = _node()
    models = [*CHANNELS.values(), PortRecord]
    channels = [
        {
            "topic": schema_name(m),
            "schemaName": schema_name(m),
            "schemaEncoding": "jsonschema",
            "schema": json.dumps(json_schema(m)),
            "messages": [],
        }
        for m in models
    ]
    for value_type in (bool, int, float, str, list[float], list[str]):
        name, text = port_schema(value_type)
        channels.append(
            {
                "topic": name,
                "schemaName": name,
                "schemaEncoding": "jsonschema",
                "schema": text.decode(),
                "messages": [],
            }
        )
    r = subprocess.run(
        [node, str(TOOL / "check.js")],
        input=json.dumps({"channels": channels, "paths": []}),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    answers = json.loads(r.stdout)["channels"]
    assert [a.get("error") for a in answers] == [None] * len(channels)
    value = {
        a["topic"]: next(
            f for f in a["datatypes"][a["topic"]]["definitions"] if f["name"] == "value"
        )
        for a in answers
        if a["topic"].startswith("replaykit.PortRecord.")
    }
    assert value == {
        "replaykit.PortRecord.bool": {"name": "value", "type": "bool"},
        "replaykit.PortRecord.int": {"name": "value", "type": "float64"},
        "replaykit.PortRecord.float": {"name": "value", "type": "float64"},
        "replaykit.PortRecord.str": {"name": "value", "type": "string"},
        "replaykit.PortRecord.list[float]": {"name": "value", "type": "float64", "isArray": True},
        "replaykit.PortRecord.list[str]": {"name": "value", "type": "string", "isArray": True},
    }


def test_studio_refuses_pydantic_schemas_as_they_were(studio: dict[str, Any]) -> None:
    errors = {a["topic"]: a.get("error") for a in studio["channels"][len(studio["request"]) :]}
    assert errors == {
        "pydantic:foxglove.Log": "Unsupported type undefined for timestamp",
        "pydantic:ModeEvent": "Unsupported type undefined for previous",
        "pydantic:CallEntry": "Unsupported type undefined for request",
    }


def test_foxglove_log_is_the_official_schema(studio: dict[str, Any]) -> None:
    assert json_schema(FoxgloveLog) == studio["foxgloveLog"]
    log = next(a for c, a in _golden(studio) if c["topic"] == "/foxglove/log")
    fields = log["datatypes"]["foxglove.Log"]["definitions"]
    levels = {f["name"]: f["value"] for f in fields if f.get("isConstant")}
    assert levels == {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
    assert [f["name"] for f in fields if not f.get("isConstant")] == [
        "timestamp",
        "level",
        "message",
        "name",
        "file",
        "line",
    ]


def test_every_golden_message_is_what_its_schema_says() -> None:
    """A schema is a claim (a typed port's is the program's): every recorded message of
    every golden trace bears it out, checked by an independent JSON Schema validator."""
    validators: dict[bytes, jsonschema.Draft202012Validator] = {}
    typed = 0
    for path in GOLDEN:
        with path.open("rb") as f:
            for schema, _, message in make_reader(f).iter_messages():
                assert schema is not None
                v = validators.get(schema.data)
                if v is None:
                    body = json.loads(schema.data)
                    jsonschema.Draft202012Validator.check_schema(body)
                    v = validators[schema.data] = jsonschema.Draft202012Validator(body)
                v.validate(json.loads(message.data))
                typed += schema.name.startswith("replaykit.PortRecord.")
    assert typed > 1000


def _fields(datatypes: dict[str, Any], type_name: str) -> dict[str, Any]:
    return {f["name"]: f for f in datatypes[type_name]["definitions"] if not f.get("isConstant")}


def test_layout_paths_are_valid_for_studio(studio: dict[str, Any]) -> None:
    """Each path parses with Studio's message path grammar and names a topic and fields
    that Studio's datatypes for that topic (from the golden traces' schemas) have."""
    types = {}
    for request, answer in _golden(studio):
        types[request["topic"]] = (request["schemaName"], answer["datatypes"])
    for path, parsed in studio["paths"].items():
        assert parsed is not None, f"Studio's grammar does not parse {path!r}"
        assert parsed["topicName"] in types, path
        name, datatypes = types[parsed["topicName"]]
        for part in parsed["messagePath"]:
            fields = _fields(datatypes, name)
            if part["type"] == "filter":
                assert part["path"][0] in fields, (path, part)
            else:
                assert part["type"] == "name", (path, part)
                assert part["name"] in fields, (path, part["name"])
                name = fields[part["name"]]["type"]
        assert parsed["modifier"] is None, path


def test_layout_panels_are_studio_panels(studio: dict[str, Any]) -> None:
    assert {"Plot", "StateTransitions", "RosOut", "RawMessages", "3D"} <= set(studio["panels"])
    layout = json.loads(LAYOUT.read_text())
    for panel in layout["configById"]:
        assert panel.split("!", 1)[0] in studio["panels"], panel
