"""Traces: recorded runs verify, and an independent reader sees the same thing."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import jsonschema

from replaykit.journal.canonical import GENESIS, chain
from replaykit.replay.verify import verify
from replaykit.trace.format import FORMAT_VERSION
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult, record
from tests.support.mcaptools import metadata, raw_messages

ORACLE = "replaykit.examples.oracle"


def test_record_then_verify_identical(oracle_trace: RunResult) -> None:
    rep = verify(oracle_trace.path)
    assert rep.identical
    assert rep.final_digest == oracle_trace.summary.final_digest
    assert rep.tags == oracle_trace.summary.tags == 31
    assert rep.outputs == oracle_trace.summary.outputs


def test_same_inputs_same_digest(tmp_path: Path) -> None:
    cfg = {"ticks": 12, "deadline_ms": 150, "seed": 5}
    a = record(ORACLE, cfg, str(tmp_path / "a.mcap"))
    b = record(ORACLE, cfg, str(tmp_path / "b.mcap"))
    c = record(ORACLE, {**cfg, "seed": 6}, str(tmp_path / "c.mcap"))
    assert a.summary.final_digest == b.summary.final_digest
    assert a.summary.final_digest != c.summary.final_digest


def test_independent_reader_validates_every_message(oracle_trace: RunResult) -> None:
    msgs = raw_messages(oracle_trace.path)
    assert msgs, "no messages"
    validators: dict[bytes, jsonschema.Draft202012Validator] = {}
    for topic, msg, schema in msgs:
        v = validators.setdefault(schema, jsonschema.Draft202012Validator(json.loads(schema)))
        v.validate(json.loads(msg.data))
        # log_time is logical time: the tag's time field.
        assert msg.log_time == json.loads(msg.data)["time"], topic
    by_topic: dict[str, int] = {}
    for topic, _, _ in msgs:
        by_topic[topic] = by_topic.get(topic, 0) + 1
    trace = read_trace(oracle_trace.path)
    assert by_topic == dict(trace.counts)


def test_digest_chain_recomputed_from_raw_records(oracle_trace: RunResult) -> None:
    # Format v2: a tag's digest covers every record of the tag (inputs, outputs, events),
    # each with its channel, in file order; the digest record closes the tag.
    msgs = raw_messages(oracle_trace.path)
    group: list[tuple[str, bytes]] = []
    # The chain starts from a digest of the manifest's identity (program, config, clock).
    m = json.loads(metadata(oracle_trace.path)["replaykit.manifest"]["manifest"])
    identity = {
        "format_version": 2,
        "program": m["program"]["id"],
        "config": m["config"],
        "clock": m["clock"],
        "timeout_ns": m["timeout_ns"],
        "keepalive": m["keepalive"],
    }
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    d = hashlib.sha256(b"replaykit trace v2|" + text.encode()).hexdigest()
    assert d != GENESIS
    tags = 0
    seen: set[str] = set()
    for topic, msg, _ in msgs:
        body = json.loads(msg.data)
        if topic != "/digest":
            group.append((topic, bytes(msg.data)))
            seen.add(topic.split("/")[1])
            continue
        d = chain(d, body["time"], body["microstep"], group)
        assert body["digest"] == d
        assert body["records"] == len(group)
        assert all(
            json.loads(data)["time"] == body["time"] for t, data in group if t != "/foxglove/log"
        )
        tags += 1
        group = []
    assert group == []
    assert seen >= {"journal", "port", "events"}
    assert tags == oracle_trace.summary.tags
    assert d == oracle_trace.summary.final_digest


def test_manifest_and_summary_metadata(oracle_trace: RunResult) -> None:
    md = metadata(oracle_trace.path)
    manifest = json.loads(md["replaykit.manifest"]["manifest"])
    assert manifest["format_version"] == FORMAT_VERSION
    assert manifest["program"]["id"] == ORACLE
    assert manifest["config"] == {"ticks": 30, "deadline_ms": 150, "seed": 3, "median_ms": 90}
    assert manifest["clock"] == "simulated"
    assert set(manifest["versions"]) >= {"replaykit", "python", "platform", "mcap"}
    summary = json.loads(md["replaykit.summary"]["summary"])
    assert summary["complete"] is True
    assert summary["stopped_by"] == "end"
    assert summary["final_digest"] == oracle_trace.summary.final_digest


def test_deadline_events_match_handler_outputs(oracle_trace: RunResult) -> None:
    trace = read_trace(oracle_trace.path)
    late_tags = [
        (p.record.time, p.record.microstep)
        for p in trace.ports
        if p.record.port == "main.controller.late"
    ]
    miss_tags = [(d.time, d.microstep) for d in trace.deadlines]
    assert late_tags == miss_tags
    assert all(d.lag_ns > d.deadline_ns for d in trace.deadlines)
    assert len(miss_tags) == oracle_trace.summary.deadline_misses > 0
