"""docs/foxglove-layout.json: a valid layout whose every topic and path is in a coach trace."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"

#: Panel types the layout may use, and the config key(s) naming message paths or topics.
PANELS = {
    "Plot": "paths",
    "StateTransitions": "paths",
    "RosOut": "topicToRender",
    "RawMessages": "topicPath",
}
#: Functions the layout may apply to a value: none. Foxglove Studio 1.48's message path
#: grammar (checked with Studio's own parser in tests/golden/test_foxglove.py) has only
#: argument-less modifiers; ``.@div(1000000)`` is a later Foxglove's.
FUNCTIONS: set[str] = set()

_TOPIC = re.compile(r'"((?:[^"\\]|\\.)*)"|(/[A-Za-z0-9_/-]+)')
_FILTER = re.compile(r'\{([A-Za-z0-9_]+)==(?:"([^"]*)"|(-?[0-9.]+))\}')
_PART = re.compile(r"\.(?:@([a-z]+)(?:\(([-0-9.e]+)\))?|([A-Za-z0-9_]+))")


def parse_path(path: str) -> tuple[str, list[tuple[str, Any]], list[str], list[str]]:
    """A Foxglove message path: (topic, filters, fields, functions)."""
    m = _TOPIC.match(path)
    assert m, f"no topic in {path!r}"
    topic = m.group(1).replace('\\"', '"') if m.group(1) is not None else m.group(2)
    rest = path[m.end() :]
    filters: list[tuple[str, Any]] = []
    while (f := _FILTER.match(rest)) is not None:
        filters.append((f.group(1), f.group(2) if f.group(2) is not None else float(f.group(3))))
        rest = rest[f.end() :]
    fields: list[str] = []
    functions: list[str] = []
    while rest:
        p = _PART.match(rest)
        assert p, f"cannot parse {rest!r} of {path!r}"
        if p.group(1):
            functions.append(p.group(1))
        else:
            assert not functions, f"field after a function in {path!r}"
            fields.append(p.group(3))
        rest = rest[p.end() :]
    # A topic with characters outside [A-Za-z0-9_/-] must be quoted (Foxglove's grammar).
    if not re.fullmatch(r"[A-Za-z0-9_/-]+", topic):
        assert path.startswith('"'), f"topic {topic!r} must be quoted in {path!r}"
    return topic, filters, fields, functions


def _layout_ids(node: Any) -> Iterator[str]:
    if isinstance(node, str):
        yield node
    else:
        assert set(node) >= {"first", "second", "direction"}
        assert node["direction"] in ("row", "column")
        assert 0 < node.get("splitPercentage", 50) < 100
        yield from _layout_ids(node["first"])
        yield from _layout_ids(node["second"])


def _references(layout: dict[str, Any]) -> Iterator[tuple[str, str, str]]:
    """(panel id, kind, path or topic) for everything the layout points at."""
    for panel, config in layout["configById"].items():
        kind = panel.split("!", 1)[0]
        key = PANELS[kind]
        if key == "paths":
            for entry in config[key]:
                yield panel, kind, entry["value"]
        else:
            yield panel, kind, config[key]


@pytest.fixture(scope="module")
def layout() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(LAYOUT.read_text())
    return data


@pytest.fixture(scope="module")
def messages(coach_trace: Callable[[str], Path]) -> dict[str, list[dict[str, Any]]]:
    """Every message of a freshly recorded stop-sign trace, by topic (schema names too)."""
    out: dict[str, list[dict[str, Any]]] = {}
    with coach_trace("stop_sign").open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append(json.loads(message.data))
            name = schema.name if schema is not None else None
            out.setdefault("schema:" + channel.topic, [{"name": name}])
    return out


def test_layout_structure(layout: dict[str, Any]) -> None:
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    ids = list(_layout_ids(layout["layout"]))
    assert sorted(ids) == sorted(layout["configById"]) and len(set(ids)) == len(ids)
    kinds = {i.split("!", 1)[0] for i in ids}
    assert kinds == set(PANELS)
    for panel, config in layout["configById"].items():
        if panel.startswith(("Plot!", "StateTransitions!")):
            assert config["paths"] and all(
                p["timestampMethod"] == "receiveTime" for p in config["paths"]
            )
    log = next(c for p, c in layout["configById"].items() if p.startswith("RosOut!"))
    assert log["topicToRender"] == "/foxglove/log"


def test_brief_panels_are_present(layout: dict[str, Any]) -> None:
    paths = {v for _, _, v in _references(layout)}
    for wanted in (
        '"/port/main.car.velocity".value',
        '"/port/main.environment.displacement".value',
        '"/port/main.coach.llm.control".value',
    ):
        assert wanted in paths
    assert any(p.startswith("/journal/clock") and ".lag_ns" in p for p in paths)
    assert any(p.startswith("/events/mode") for p in paths)


def test_every_reference_exists_in_a_coach_trace(
    layout: dict[str, Any], messages: dict[str, list[dict[str, Any]]]
) -> None:
    for panel, kind, ref in _references(layout):
        topic, filters, fields, functions = parse_path(ref)
        assert topic in messages, f"{panel}: topic {topic} is not in the trace"
        candidates = messages[topic]
        for field, wanted in filters:
            assert all(field in m for m in candidates), f"{panel}: no field {field} in {topic}"
            candidates = [m for m in candidates if m[field] == wanted]
            assert candidates, f"{panel}: no {topic} message has {field}=={wanted!r}"
        assert set(functions) <= FUNCTIONS, f"{panel}: unknown function in {ref}"
        for m in candidates:
            value: Any = m
            for field in fields:
                assert isinstance(value, dict) and field in value, f"{panel}: {ref}: no {field}"
                value = value[field]
            if kind == "Plot":
                assert isinstance(value, int | float) and not isinstance(value, bool), ref
            elif kind == "StateTransitions":
                assert isinstance(value, str | int | float | bool), ref
    assert messages["schema:/foxglove/log"] == [{"name": "foxglove.Log"}]


def test_path_parser() -> None:
    assert parse_path('"/port/a.b".value.@div(1000000)') == ("/port/a.b", [], ["value"], ["div"])
    assert parse_path('/events/mode{reactor=="main.coach.planner"}.mode') == (
        "/events/mode",
        [("reactor", "main.coach.planner")],
        ["mode"],
        [],
    )
    # Unquoted, the dots end the topic name: Foxglove would look for a topic "/port/a".
    assert parse_path("/port/a.b.value")[0] == "/port/a"
