"""Tamper campaign: change what a trace says, keep every CRC valid; verify must never agree.

Each mutant changes one statement of a good trace (a journal entry, an output, an event, a
log message, a digest, the summary, the manifest, a schema, a channel, a time) and is
written back with :mod:`.retrace`, so the framing is the original's and every CRC valid.
``replay verify`` must reject it: exit 1 (a divergence) or 2 (refused as unusable). A mutant
it calls identical (exit 0) is *accepted*, and the campaign fails; so does an internal error.

Every class runs twice: as is (the digest chain left as recorded, which alone betrays most
edits) and *re-chained*, where the forger also recomputes every tag digest and the summary
from the edited records, so only the replay can tell. A re-chained edit of a pure input the
program never observes (a token's arrival time, a real-clock duration, a zero-length call
made a nanosecond long before a tag the clock jumps to anyway, a configuration value the
replayed program never reads) is a consistent trace of another run, which only a signature
can tell apart (issue 17): those classes run as is only.

Sizes: the default (``--per-class 10``) makes about 2,300 mutants of four traces; the test
suite runs 1 per class on two.

    python -m tools.campaigns.tamper [--per-class N] [--seed S] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import random
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file: make ``tools.campaigns`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mcap.records import Channel, Message, Metadata, Schema

from replaykit.journal.canonical import chain
from replaykit.journal.entries import Manifest
from replaykit.trace.format import genesis
from tools.campaigns import retrace
from tools.campaigns.common import ROOT, run_inprocess

Layout = retrace.Layout
#: A mutation edits a layout in place and says what it did (None: not applicable here).
Mutation = Callable[[Layout, random.Random, "Src"], str | None]

GOLDEN = ROOT / "traces"
#: The default sources: simulated-clock golden traces of three scenarios (policy and the
#: embedded LLM), and a real-clock oracle run recorded for the campaign.
SOURCES = (
    "stop_sign-policy-beginner",
    "stop_sign-embedded-beginner",
    "lane_change-policy-advanced",
    "oracle-real",
)
DELTAS = (1, 2, 7, 1_000, 999_999, 1_000_000, 13_000_000, 40_000_000)


def canon(obj: Any) -> bytes:
    """Canonical JSON, as a forger who read the format doc writes it."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()


@dataclass
class Src:
    """A good trace to mutate."""

    name: str
    path: str
    raw: bytes
    clock: str

    def layout(self) -> Layout:
        return retrace.loads(self.raw)


# ------------------------------------------------------------------ layout helpers


def _messages(layout: Layout) -> list[tuple[retrace.Item, int, Message, str]]:
    topics = layout.topics()
    return [(it, k, m, topics[m.channel_id]) for it, k, m in layout.messages()]


def _pick(
    layout: Layout, rng: random.Random, want: Callable[[str, dict[str, Any]], bool]
) -> tuple[retrace.Item, int, Message, str, dict[str, Any]] | None:
    hits = [(it, k, m, t) for it, k, m, t in _messages(layout) if want(t, json.loads(m.data))]
    if not hits:
        return None
    it, k, m, t = rng.choice(hits)
    return it, k, m, t, json.loads(m.data)


def _set(it: retrace.Item, k: int, msg: Message, data: bytes, **times: int) -> None:
    it.records[k] = dataclasses.replace(msg, data=data, **times)


def _insert(it: retrace.Item, k: int, msg: Message) -> None:
    it.records.insert(k, msg)


def _channel(layout: Layout, topic: str) -> int | None:
    return next((cid for cid, t in layout.topics().items() if t == topic), None)


def _meta(layout: Layout, name: str) -> retrace.Item:
    return next(it for it in layout.items if it.metadata is not None and it.metadata.name == name)


def _summary(layout: Layout) -> dict[str, Any]:
    md = _meta(layout, "replaykit.summary").metadata
    assert md is not None
    return dict(json.loads(md.metadata["summary"]))


def _set_meta(layout: Layout, name: str, key: str, body: dict[str, Any]) -> None:
    it = _meta(layout, name)
    it.metadata = Metadata(name=name, metadata={key: canon(body).decode()})


def _delta(rng: random.Random) -> int:
    return rng.choice(DELTAS) * rng.choice((1, -1))


def _is(topic: str, *prefixes: str) -> Callable[[str, dict[str, Any]], bool]:
    return lambda t, b: any(t.startswith(p) for p in prefixes)


# --------------------------------------------------------------------- mutations


def m_dup_key(order: str) -> Mutation:
    """The same (tag, reaction, index) twice; ``order``: forged-first, forged-last, identical."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: t in ("/journal/call", "/journal/clock"))
        if hit is None:
            return None
        it, k, m, topic, body = hit
        forged = dict(body)
        if order != "identical":
            if topic == "/journal/call":
                forged["duration_ns"] = max(0, forged["duration_ns"] + _delta(rng))
            else:
                forged["value"] += _delta(rng)
                forged["lag_ns"] = forged["value"] - forged["time"]
        copy_ = dataclasses.replace(m, data=canon(forged))
        _insert(it, k + (order == "forged-last"), copy_)
        return f"{topic} {body['time']} #{body['index']} ({order})"

    return mutate


def m_entry_after_end(where: str) -> Mutation:
    """A journal entry for a tag the run never reached, or its last tag's next microstep."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: t == "/journal/call")
        if hit is None:
            return None
        _it, _k, m, _t, body = hit
        summary = _summary(layout)
        forged = dict(body)
        if where == "next-microstep":
            forged["time"], forged["microstep"] = summary["end_time"], summary["end_microstep"] + 1
        else:
            forged["time"] = summary["end_time"] + rng.choice((1, 100_000_000, 2_000_000_000))
        last = max(
            (x for x in _messages(layout) if x[3] == "/digest"),
            key=lambda x: json.loads(x[2].data)["time"],
        )
        item, k = last[0], last[1]
        new = dataclasses.replace(
            m, data=canon(forged), log_time=forged["time"], publish_time=forged["time"]
        )
        _insert(item, k + rng.choice((0, 1)), new)  # before or after the last digest
        return f"call at ({forged['time']}, {forged['microstep']})"

    return mutate


def m_request(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A call's recorded request edited, its request_digest kept."""
    hit = _pick(layout, rng, lambda t, b: t == "/journal/call")
    if hit is None:
        return None
    it, k, m, _t, body = hit
    req = body["request"]
    if isinstance(req, dict) and req:
        key = rng.choice(sorted(req))
        req = {**req, key: _perturb(req[key], rng)}
    else:
        req = _perturb(req, rng)
    _set(it, k, m, canon({**body, "request": req}))
    return f"request of call at {body['time']}"


def _perturb(value: Any, rng: random.Random) -> Any:
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + _delta(rng)
    if isinstance(value, float):
        return value + rng.choice((1e-9, 0.5, -3.0))
    if isinstance(value, str):
        return value + rng.choice((" ", "x", "!")) if value else "x"
    if isinstance(value, list):
        return [*value, 0] if not value or rng.random() < 0.5 else value[:-1]
    if isinstance(value, dict):
        return {**value, "x": 1}
    return 0


def m_field(topic: str, name: str, timed: bool = False) -> Mutation:
    """An integer field of a message on ``topic`` changed by 1 ns to 40 ms (with ``timed``,
    only of a call that took time: one a later clock reading observes)."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(
            layout,
            rng,
            lambda t, b: (
                t.startswith(topic) and isinstance(b.get(name), int) and (not timed or b[name] > 0)
            ),
        )
        if hit is None:
            return None
        it, k, m, t, body = hit
        new = max(0, body[name] + _delta(rng))
        if new == body[name]:
            new += 1
        forged = {**body, name: new}
        if topic == "/journal/clock" and name == "value":
            forged["lag_ns"] = new - body["time"]  # consistent lag: only the reading changed
        _set(it, k, m, canon(forged))
        return f"{t} {name} {body[name]} -> {new}"

    return mutate


def m_tokens(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A reply token's text or arrival offset changed."""
    hit = _pick(
        layout,
        rng,
        lambda t, b: (
            t == "/journal/call"
            and isinstance(b.get("reply"), dict)
            and bool(b["reply"].get("tokens"))
        ),
    )
    if hit is None:
        return None
    it, k, m, _t, body = hit
    tokens = [list(x) for x in body["reply"]["tokens"]]
    j = rng.randrange(len(tokens))
    if rng.random() < 0.5:
        tokens[j][1] = max(0, tokens[j][1] + _delta(rng))
    else:
        tokens[j][0] = tokens[j][0] + "x"
    _set(it, k, m, canon({**body, "reply": {**body["reply"], "tokens": tokens}}))
    return f"token {j} of the call at {body['time']}"


def m_lax(kind: str) -> Mutation:
    """Lax JSON for an integer field: a string ("5e8"), true, or a float."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: True)
        if hit is None:
            return None
        it, k, m, t, body = hit
        names = [n for n, v in body.items() if isinstance(v, int) and not isinstance(v, bool)]
        if not names:
            return None
        name = rng.choice(names)
        v = body[name]
        text = canon(body).decode()
        old = f'"{name}":{v}'
        if kind == "string":
            new = f'"{name}":"{v:.0e}"' if v >= 10 else f'"{name}":"{v}"'
        elif kind == "bool":
            new = f'"{name}":true'
        else:
            new = f'"{name}":{float(v)!r}' if rng.random() < 0.5 else f'"{name}":{v:.1e}'
        if old not in text:
            return None
        _set(it, k, m, text.replace(old, new, 1).encode())
        return f"{t} {name}: {new}"

    return mutate


def m_dup_json_key(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A JSON key twice in one message (the real value last, or a forged one last)."""
    hit = _pick(layout, rng, lambda t, b: True)
    if hit is None:
        return None
    it, k, m, t, body = hit
    name = rng.choice(sorted(body))
    forged = _perturb(body[name], rng)
    text = canon(body).decode()
    pair = json.dumps(name) + ":" + json.dumps(forged, separators=(",", ":"), ensure_ascii=False)
    # Forged copy first (a reader keeping the last sees the truth) or last (the forgery).
    first = rng.random() < 0.5
    text = "{" + pair + "," + text[1:] if first else text[:-1] + "," + pair + "}"
    _set(it, k, m, text.encode())
    return f"{t} key {name} twice"


def m_extra_port(where: str) -> Mutation:
    """An extra port record: between tags, at another microstep, or after the end."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: t.startswith("/port/"))
        if hit is None:
            return None
        it, k, m, t, body = hit
        forged = dict(body)
        if where == "microstep":
            forged["microstep"] += 1
        elif where == "after-end":
            s = _summary(layout)
            forged["time"] = s["end_time"] + rng.choice((0, 1, 100_000_000))
            forged["microstep"] = s["end_microstep"] + (forged["time"] == s["end_time"])
        new = dataclasses.replace(
            m, data=canon(forged), log_time=forged["time"], publish_time=forged["time"]
        )
        if where == "after-end":
            msgs = _messages(layout)
            last = msgs[-1]
            _insert(last[0], last[1] + 1, new)
        else:
            _insert(it, k + rng.choice((0, 1)), new)
        return f"{t} copy at ({forged['time']}, {forged['microstep']})"

    return mutate


def m_port_channel(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A port record moved to another port's channel."""
    ports = [cid for cid, t in layout.topics().items() if t.startswith("/port/")]
    hit = _pick(layout, rng, lambda t, b: t.startswith("/port/"))
    if hit is None or len(ports) < 2:
        return None
    it, k, m, t, _body = hit
    other = rng.choice([c for c in ports if c != m.channel_id])
    it.records[k] = dataclasses.replace(m, channel_id=other)
    return f"{t} record on {layout.topics()[other]}"


def m_times(which: str) -> Mutation:
    """A message's log_time or publish_time scrambled."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: True)
        if hit is None:
            return None
        it, k, m, t, _b = hit
        value = max(0, getattr(m, which) + _delta(rng))
        it.records[k] = dataclasses.replace(m, **{which: value})
        return f"{t} {which} {getattr(m, which)} -> {value}"

    return mutate


def m_event(topic: str) -> Mutation:
    """A deadline or mode event, or a log message, edited, dropped or duplicated."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: t == topic)
        if hit is None:
            return None
        it, k, m, t, body = hit
        how = rng.choice(("edit", "drop", "duplicate"))
        if how == "drop":
            del it.records[k]
        elif how == "duplicate":
            _insert(it, k, m)
        else:
            name = rng.choice(sorted(body))
            body = {**body, name: _perturb(body[name], rng)}
            _set(it, k, m, canon(body))
            how = f"edit {name}"
        return f"{t} {how}"

    return mutate


def m_digest(which: str) -> Mutation:
    """A digest record's count or digest changed."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        hit = _pick(layout, rng, lambda t, b: t == "/digest")
        if hit is None:
            return None
        it, k, m, _t, body = hit
        if which == "records":
            body = {**body, "records": max(0, body["records"] + rng.choice((1, -1)))}
        else:
            d = body["digest"]
            body = {**body, "digest": ("0" if d[0] != "0" else "1") + d[1:]}
        _set(it, k, m, canon(body))
        return f"digest {which} at {body['time']}"

    return mutate


def m_summary(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A summary field changed (counts, end tag, digest, how it stopped)."""
    s = _summary(layout)
    name = rng.choice(sorted(s))
    v = s[name]
    if isinstance(v, bool):
        s[name] = not v
    elif isinstance(v, int):
        s[name] = max(0, v + rng.choice((1, -1, 100)))
        if s[name] == v:
            s[name] += 1
    elif name == "final_digest":
        s[name] = ("0" if v[0] != "0" else "1") + v[1:]
    else:
        s[name] = rng.choice(("interrupt", "recovered", "error: X", "end ", ""))
        if s[name] == v:
            s[name] = "interrupt"
    _set_meta(layout, "replaykit.summary", "summary", s)
    return f"summary.{name}"


def m_second_meta(name: str) -> Mutation:
    """A second, edited manifest or summary placed before the real one."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        real = _meta(layout, name)
        assert real.metadata is not None
        key = "manifest" if name.endswith("manifest") else "summary"
        body = json.loads(real.metadata.metadata[key])
        if key == "summary":
            body["deadline_misses"] = 0
        else:
            body["config"] = {**body["config"], "forged": True}
        fake = retrace.Item(metadata=Metadata(name=name, metadata={key: canon(body).decode()}))
        at = layout.items.index(real)
        pos = rng.randrange(0, at + 1) if key == "summary" else at
        layout.items.insert(pos, fake)
        return f"a second {key} before the real one"

    return mutate


def m_manifest(which: str) -> Mutation:
    """A manifest field of the run's identity changed. ``run``: timeout, keepalive, or a real
    clock said to be simulated, which the replay checks; ``config``: a configuration value
    (re-chained, one the replayed program never reads, such as the oracle's seed, makes a
    consistent trace); ``relabel``: a simulated clock said to be real (the weaker claim:
    re-chained, consistent too). The last two run as is only."""

    def mutate(layout: Layout, rng: random.Random, src: Src) -> str | None:
        it = _meta(layout, "replaykit.manifest")
        assert it.metadata is not None
        body = json.loads(it.metadata.metadata["manifest"])
        if which == "relabel":
            if body["clock"] != "simulated":
                return None
            body["clock"] = "real"
            _set_meta(layout, "replaykit.manifest", "manifest", body)
            return "manifest.clock simulated -> real"
        if which == "config":
            return _edit_manifest(layout, rng, body, "config")
        names = ["timeout_ns", "keepalive"] + (["clock"] * (body["clock"] == "real"))
        return _edit_manifest(layout, rng, body, rng.choice(names))

    return mutate


def _edit_manifest(layout: Layout, rng: random.Random, body: dict[str, Any], name: str) -> str:
    if name == "config":
        cfg = body["config"]
        key = rng.choice(sorted(cfg))
        body["config"] = {**cfg, key: _perturb(cfg[key], rng)}
    elif name == "clock":
        body["clock"] = "simulated"
    elif name == "timeout_ns":
        body["timeout_ns"] = (body["timeout_ns"] or 0) + rng.choice((1, 100_000_000))
    else:
        body["keepalive"] = not body["keepalive"]
    _set_meta(layout, "replaykit.manifest", "manifest", body)
    return f"manifest.{name}"


def m_schema(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """An embedded schema replaced (by {}, true, or a loosened one)."""
    schemas = [
        (it, k, r) for it in layout.items for k, r in enumerate(it.records) if isinstance(r, Schema)
    ]
    it, k, r = rng.choice(schemas)
    data = rng.choice((b"{}", b"true", r.data.replace(b'"additionalProperties": false', b"")))
    if data == r.data:
        data = b"{}"
    it.records[k] = dataclasses.replace(r, data=data)
    return f"schema {r.name} -> {data[:20]!r}"


def m_channel(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """A channel record's topic swapped with another's, or its schema id changed."""
    chans = [
        (it, k, r)
        for it in layout.items
        for k, r in enumerate(it.records)
        if isinstance(r, Channel)
    ]
    (ia, ka, a), (ib, kb, b) = rng.sample(chans, 2)
    if rng.random() < 0.5 and a.schema_id != b.schema_id:
        ia.records[ka] = dataclasses.replace(a, schema_id=b.schema_id)
        return f"channel {a.topic} with {b.topic}'s schema"
    ia.records[ka] = dataclasses.replace(a, topic=b.topic)
    ib.records[kb] = dataclasses.replace(b, topic=a.topic)
    return f"channels {a.topic} and {b.topic} swapped"


def m_header(layout: Layout, rng: random.Random, src: Src) -> str | None:
    """The header's library changed."""
    layout.header = dataclasses.replace(layout.header, library=rng.choice(("", "x", "replaykit ")))
    return "header library"


#: name -> (mutation, may re-chain, may re-chain on a real-clock trace)
CLASSES: dict[str, tuple[Mutation, bool, bool]] = {
    "dup-key forged first": (m_dup_key("forged-first"), True, True),
    "dup-key forged last": (m_dup_key("forged-last"), True, True),
    "dup-key identical": (m_dup_key("identical"), True, True),
    "entry after the last tag": (m_entry_after_end("after"), True, True),
    "entry at the last tag's next microstep": (m_entry_after_end("next-microstep"), True, True),
    "request edited under its digest": (m_request, True, True),
    "duration_ns ±1 ns..40 ms": (m_field("/journal/call", "duration_ns"), False, False),
    "duration_ns of a timed call": (m_field("/journal/call", "duration_ns", True), True, False),
    "reply tokens": (m_tokens, False, False),
    "lag_ns ±1 ns..40 ms": (m_field("/journal/clock", "lag_ns"), True, True),
    "clock value ±1 ns..40 ms": (m_field("/journal/clock", "value"), True, False),
    "lax JSON: string for int": (m_lax("string"), True, True),
    "lax JSON: true for int": (m_lax("bool"), True, True),
    "lax JSON: float for int": (m_lax("float"), True, True),
    "duplicate JSON keys": (m_dup_json_key, True, True),
    "extra port record in a tag": (m_extra_port("between"), True, True),
    "extra port record at another microstep": (m_extra_port("microstep"), True, True),
    "extra port record after the end": (m_extra_port("after-end"), True, True),
    "port record on another port's channel": (m_port_channel, True, True),
    "log_time scrambled": (m_times("log_time"), True, True),
    "publish_time scrambled": (m_times("publish_time"), True, True),
    "deadline event": (m_event("/events/deadline"), True, True),
    "mode event": (m_event("/events/mode"), True, True),
    "/foxglove/log message": (m_event("/foxglove/log"), True, True),
    "digest record count": (m_digest("records"), False, False),
    "digest value": (m_digest("digest"), False, False),
    "summary field": (m_summary, False, False),
    "second manifest before the real one": (m_second_meta("replaykit.manifest"), True, True),
    "second summary before the real one": (m_second_meta("replaykit.summary"), False, False),
    "manifest timeout, keepalive or clock": (m_manifest("run"), True, True),
    "manifest config value": (m_manifest("config"), False, False),
    "manifest clock relabelled real": (m_manifest("relabel"), False, False),
    "schema replaced": (m_schema, True, True),
    "channel record": (m_channel, True, True),
    "header library": (m_header, True, True),
}


def rechain(layout: Layout) -> bool:
    """Recompute every tag digest and the summary from the (edited) records, as a forger
    who knows the format would. False if the edit leaves nothing to chain from."""
    try:
        md = _meta(layout, "replaykit.manifest").metadata
        assert md is not None
        digest = genesis(Manifest.model_validate_json(md.metadata["manifest"]))
        s = _summary(layout)
    except (StopIteration, ValueError, KeyError):
        return False
    group: list[tuple[str, bytes]] = []
    counts = Counter[str]()
    tags = 0
    last = (0, 0)
    for it, k, m, topic in _messages(layout):
        if topic == "/signature":
            continue
        if topic != "/digest":
            group.append((topic, bytes(m.data)))
            counts[topic.split("/")[1]] += topic != "/events/mode" or 0
            if topic == "/events/deadline":
                counts["misses"] += 1
            continue
        try:
            body = json.loads(m.data)
            digest = chain(digest, body["time"], body["microstep"], group)
        except (ValueError, KeyError, TypeError):
            return False
        body.update(digest=digest, records=len(group))
        _set(it, k, m, canon(body))
        tags += 1
        last = (body["time"], body["microstep"])
        group = []
    outputs = sum(1 for _, _, _, t in _messages(layout) if t.startswith("/port/"))
    entries = sum(1 for _, _, _, t in _messages(layout) if t.startswith("/journal/"))
    s.update(
        final_digest=digest,
        tags=tags,
        outputs=outputs,
        entries=entries,
        deadline_misses=counts["misses"],
        end_time=last[0],
        end_microstep=last[1],
    )
    _set_meta(layout, "replaykit.summary", "summary", s)
    return True


# ---------------------------------------------------------------------- campaign


@dataclass
class Result:
    """One mutant and how verify judged it."""

    source: str
    cls: str
    rechained: bool
    detail: str
    code: int | None
    label: str
    message: str


@dataclass
class Report:
    """The campaign's figures."""

    results: list[Result] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def accepted(self) -> list[Result]:
        return [r for r in self.results if r.code == 0]

    @property
    def errors(self) -> list[Result]:
        return [r for r in self.results if r.label not in ("exit 0", "exit 1", "exit 2")]

    def table(self) -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {}
        for r in self.results:
            row = out.setdefault(r.cls, Counter())  # type: ignore[arg-type]
            row["mutants"] += 1
            row["rechained"] += r.rechained
            row[r.label] += 1
        return {k: dict(v) for k, v in out.items()}


def make_real_oracle(directory: Path) -> Path:
    """A short oracle run on the real clock (its readings are physical time)."""
    from replaykit.trace.recording import record

    path = directory / "oracle-real.mcap"
    record(
        "replaykit.examples.oracle",
        {"ticks": 6, "deadline_ms": 150, "seed": 3, "median_ms": 90},
        str(path),
        simulated=False,
    )
    return path


def load_sources(names: tuple[str, ...], directory: Path) -> list[Src]:
    """The named sources (golden traces, or the real-clock oracle recorded now)."""
    out = []
    for name in names:
        path = make_real_oracle(directory) if name == "oracle-real" else GOLDEN / f"{name}.mcap"
        raw = path.read_bytes()
        clock = json.loads(
            _meta(retrace.loads(raw), "replaykit.manifest").metadata.metadata["manifest"]
        )["clock"]  # type: ignore[union-attr]
        out.append(Src(name, str(path), raw, clock))
    return out


def run(
    per_class: int = 10,
    seed: int = 1,
    sources: tuple[str, ...] = SOURCES,
    classes: tuple[str, ...] = (),
    progress: bool = False,
) -> Report:
    """Make and verify ``per_class`` mutants of each class, per source and mode."""
    rng = random.Random(seed)
    report = Report()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="replaykit-tamper-") as tmp:
        srcs = load_sources(sources, Path(tmp))
        for src in srcs:
            assert retrace.dumps(src.layout()) == src.raw, f"{src.name}: retrace is not faithful"
        path = str(Path(tmp) / "mutant.mcap")
        for name, (mutate, may_rechain, real_rechain) in CLASSES.items():
            if classes and name not in classes:
                continue
            for src in srcs:
                modes = [False]
                if may_rechain and (src.clock == "simulated" or real_rechain):
                    modes.append(True)
                for rechained in modes:
                    made = tries = 0
                    while made < per_class and tries < per_class * 5:
                        tries += 1
                        layout = src.layout()
                        detail = mutate(layout, rng, src)
                        if detail is None:
                            break
                        if rechained and not rechain(layout):
                            continue
                        data = retrace.dumps(layout)
                        if data == src.raw:
                            continue  # the edit changed nothing: not a mutant
                        Path(path).write_bytes(data)
                        out = run_inprocess(["verify", path], timeout=60)
                        lines = (out.stderr.strip() or out.stdout.strip()).splitlines()
                        report.results.append(
                            Result(
                                src.name,
                                name,
                                rechained,
                                detail,
                                out.code,
                                out.label,
                                lines[-1][:300] if lines else "",
                            )
                        )
                        made += 1
                if progress:
                    print(f"{name} / {src.name}: {len(report.results)} mutants", file=sys.stderr)
    report.seconds = time.perf_counter() - started
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-class", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sources", nargs="*", default=list(SOURCES))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    report = run(args.per_class, args.seed, tuple(args.sources), progress=not args.json)
    table = report.table()
    if args.json:
        print(
            json.dumps(
                {
                    "mutants": len(report.results),
                    "accepted": len(report.accepted),
                    "errors": len(report.errors),
                    "seconds": round(report.seconds, 1),
                    "classes": table,
                    "accepted_examples": [dataclasses.asdict(r) for r in report.accepted[:20]],
                },
                indent=2,
            )
        )
    else:
        from rich.console import Console
        from rich.table import Table

        t = Table(title=f"tamper campaign: {len(report.results)} mutants")
        for col in ("class", "mutants", "re-chained", "exit 1", "exit 2", "ACCEPTED", "errors"):
            t.add_column(col, justify="right" if col != "class" else "left")
        for cls, row in table.items():
            errors = sum(
                v
                for k, v in row.items()
                if k not in ("mutants", "rechained", "exit 0", "exit 1", "exit 2")
            )
            t.add_row(
                cls,
                str(row["mutants"]),
                str(row.get("rechained", 0)),
                str(row.get("exit 1", 0)),
                str(row.get("exit 2", 0)),
                str(row.get("exit 0", 0)),
                str(errors),
            )
        Console().print(t)
        for r in report.accepted[:20]:
            print(
                f"ACCEPTED {r.source} {r.cls} "
                f"({'re-chained' if r.rechained else 'as is'}): {r.detail}"
            )
        for r in report.errors[:20]:
            print(f"ERROR {r.source} {r.cls}: {r.label} {r.message}")
        print(
            f"{len(report.results)} mutants, {len(report.accepted)} accepted as identical, "
            f"{len(report.errors)} errors, {report.seconds:.0f} s"
        )
    sys.exit(1 if report.accepted or report.errors else 0)


if __name__ == "__main__":
    main()
