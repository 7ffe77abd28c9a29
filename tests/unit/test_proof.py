"""What ``replay verify`` proves: every record is re-recorded, the journal held to its rules.

Each test forges one statement of a good trace (CRCs valid, the layout otherwise the
original's: see ``tools/campaigns/retrace.py``) and checks the exact divergence verify
names; the campaign ``tools/campaigns/tamper.py`` does the same at scale.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Message, Metadata

from replaykit.cli.main import main
from replaykit.programs import Built, ProgramSpec, register
from replaykit.reactor import Reactor, msec
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult, record
from tools.campaigns import retrace
from tools.campaigns.tamper import canon, rechain

Edit = Callable[[retrace.Layout], None]


def forge(src: str, dst: Path, edit: Edit, *, rechained: bool = False) -> str:
    layout = retrace.load(src)
    edit(layout)
    if rechained:
        assert rechain(layout)
    retrace.write(layout, str(dst))
    assert dst.read_bytes() != Path(src).read_bytes()
    return str(dst)


def messages(layout: retrace.Layout, topic: str) -> list[tuple[retrace.Item, int, Message]]:
    topics = layout.topics()
    return [(it, k, m) for it, k, m in layout.messages() if topics[m.channel_id] == topic]


def replace(layout: retrace.Layout, topic: str, n: int, change: Callable[[dict], Any]) -> dict:
    it, k, m = messages(layout, topic)[n]
    body = json.loads(m.data)
    new = change(dict(body))
    it.records[k] = dataclasses.replace(m, data=canon(new) if isinstance(new, dict) else new)
    return body


# ---------------------------------------------------------------- the journal's rules


@pytest.mark.parametrize("order", ["forged first", "forged last", "identical"])
def test_duplicate_journal_key(oracle_trace: RunResult, tmp_path: Path, order: str) -> None:
    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/journal/call")[3]
        body = json.loads(m.data)
        if order != "identical":
            body["duration_ns"] += 1
        copy = dataclasses.replace(m, data=canon(body))
        it.records.insert(k + (order == "forged last"), copy)

    for rechained in (False, True):
        d = verify(forge(oracle_trace.path, tmp_path / "dup.mcap", edit, rechained=rechained))
        assert d.divergence is not None
        assert d.divergence.kind == "journal"
        assert d.divergence.message == (
            "the journal has two entries for (300 ms, 0) main.controller.decide #1 at tag "
            "(300 ms, 0) in main.controller.decide: expected call oracle, got call oracle"
        )


def test_request_edited_under_its_old_digest(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/call", 5, lambda b: {**b, "request": {"reading": 60}})

    d = verify(forge(oracle_trace.path, tmp_path / "req.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal" and d.tag == (500_000_000, 0)
    assert d.message.startswith(
        "call oracle: the recorded request is not the one its request_digest names at tag "
        "(500 ms, 0) in main.controller.decide"
    )


def test_program_asking_another_request_is_named(oracle_trace: RunResult, tmp_path: Path) -> None:
    # Request and digest changed together: the replayed program asks something else.
    import hashlib

    def edit(layout: retrace.Layout) -> None:
        def change(b: dict) -> dict:
            req = {"reading": 60}
            return {**b, "request": req, "request_digest": hashlib.sha256(canon(req)).hexdigest()}

        replace(layout, "/journal/call", 5, change)

    d = verify(forge(oracle_trace.path, tmp_path / "req2.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal" and d.tag == (500_000_000, 0)
    assert d.message.startswith("call oracle with a different request at tag (500 ms, 0)")


def test_duration_changed_is_not_the_simulated_clock(
    oracle_trace: RunResult, tmp_path: Path
) -> None:
    for delta in (1, 40_000_000):

        def edit(layout: retrace.Layout, delta: int = delta) -> None:
            replace(
                layout, "/journal/call", 2, lambda b: {**b, "duration_ns": b["duration_ns"] + delta}
            )

        path = forge(oracle_trace.path, tmp_path / f"dur{delta}.mcap", edit, rechained=True)
        d = verify(path).divergence
        assert d is not None and d.kind == "journal" and d.tag == (200_000_000, 0)
        assert d.message.startswith(
            "clock read (check_deadline) is not the simulated clock's reading at tag (200 ms, 0)"
        )


@pytest.mark.parametrize(
    "where,tag",
    [("after", (2_900_000_001, 0)), ("next microstep", (2_900_000_000, 1))],
)
def test_entry_after_the_last_tag(
    oracle_trace: RunResult, tmp_path: Path, where: str, tag: tuple[int, int]
) -> None:
    def edit(layout: retrace.Layout) -> None:
        _, _, m = messages(layout, "/journal/call")[-1]
        body = {**json.loads(m.data), "time": tag[0], "microstep": tag[1]}
        last_it, last_k, _ = messages(layout, "/digest")[-1]
        last_it.records.insert(
            last_k + 1,
            dataclasses.replace(m, data=canon(body), log_time=tag[0], publish_time=tag[0]),
        )

    for rechained in (False, True):
        path = forge(oracle_trace.path, tmp_path / "late.mcap", edit, rechained=rechained)
        d = verify(path).divergence
        assert d is not None and d.kind == "journal" and d.tag == tag
        assert d.message.startswith("1 journal entries left unconsumed; first")


def test_lag_must_be_reading_minus_tag(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/clock", 4, lambda b: {**b, "lag_ns": b["lag_ns"] + 1})

    d = verify(forge(oracle_trace.path, tmp_path / "lag.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal" and d.tag == (200_000_000, 0)
    assert d.message == "clock reading differs from the replay's in lag_ns"


@pytest.mark.parametrize(
    "text,problem",
    [
        ('"index":"1e0"', "index: Input should be a valid integer"),
        ('"index":true', "index: Input should be a valid integer"),
        ('"index":1.0', "index: Input should be a valid integer"),
    ],
)
def test_lax_json_is_refused(
    oracle_trace: RunResult, tmp_path: Path, text: str, problem: str
) -> None:
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/call", 0, lambda b: canon(b).replace(b'"index":1', text.encode()))

    path = forge(oracle_trace.path, tmp_path / "lax.mcap", edit)
    assert main(["verify", path]) == 2
    with pytest.raises(Exception, match=f"message on /journal/call violates its schema: {problem}"):
        read_trace(path)


def test_duplicate_json_key_is_not_canonical(oracle_trace: RunResult, tmp_path: Path) -> None:
    # A reader keeping the last copy sees the true value: the bytes still are not canonical.
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/call", 1, lambda b: b'{"duration_ns":1,' + canon(b)[1:])

    d = verify(forge(oracle_trace.path, tmp_path / "dupkey.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal" and d.tag == (100_000_000, 0)
    assert d.message == "call is not canonical JSON (key 'duration_ns' twice)"


# ------------------------------------------------------------ outputs, events, layout


def test_extra_port_record_between_tags(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/port/main.sensor.reading")[4]
        it.records.insert(k, m)

    d = verify(forge(oracle_trace.path, tmp_path / "extra.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "output" and d.tag == (400_000_000, 0)
    assert d.port == "main.sensor.reading" and d.reaction == "main.sensor.on_tick"
    assert d.message == "the trace has an output main.sensor.reading the replay does not produce"
    assert d.expected == {
        "microstep": 0,
        "port": "main.sensor.reading",
        "reaction": "main.sensor.on_tick",
        "seq": 0,
        "time": 400_000_000,
        "value": 5,
    }
    assert d.actual == "<nothing>"
    assert [r["seq"] for r in d.expected_records] == [0, 0, 1]  # the copy, then the tag's own
    assert d.actual_records == [d.expected]  # what the replay wrote up to there


def test_port_record_on_another_ports_channel(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        other = next(c for c, t in layout.topics().items() if t == "/port/main.controller.command")
        it, k, m = messages(layout, "/port/main.sensor.reading")[4]
        it.records[k] = dataclasses.replace(m, channel_id=other)

    d = verify(forge(oracle_trace.path, tmp_path / "chan.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "output" and d.tag == (400_000_000, 0)
    assert d.message == (
        "the trace's record of main.sensor.reading is on channel /port/main.controller.command"
    )


def test_log_time_and_publish_time(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit_log(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/port/main.sensor.reading")[4]
        it.records[k] = dataclasses.replace(m, log_time=m.log_time + 1)

    d = verify(forge(oracle_trace.path, tmp_path / "log.mcap", edit_log)).divergence
    assert d is not None and d.tag == (400_000_000, 0)
    assert (
        d.message
        == "output main.sensor.reading logged at 400000001 ns, not at its tag's time 400000000 ns"
    )

    def edit_publish(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/port/main.sensor.reading")[4]
        it.records[k] = dataclasses.replace(m, publish_time=m.publish_time + 1)

    d = verify(forge(oracle_trace.path, tmp_path / "pub.mcap", edit_publish)).divergence
    assert d is not None and d.kind == "file"
    assert d.message.startswith(
        "the file differs from what the recorder writes for this run, in its chunk record"
    )


@pytest.mark.parametrize("topic", ["/events/deadline", "/digest"])
def test_events_and_digests_are_re_recorded(
    oracle_trace: RunResult, tmp_path: Path, topic: str
) -> None:
    def edit(layout: retrace.Layout) -> None:
        if topic == "/digest":
            replace(layout, topic, 7, lambda b: {**b, "records": b["records"] + 1})
        else:
            replace(layout, topic, 0, lambda b: {**b, "lag_ns": b["lag_ns"] - 1})

    d = verify(forge(oracle_trace.path, tmp_path / "ev.mcap", edit)).divergence
    assert d is not None
    if topic == "/digest":
        assert d.kind == "digest" and d.tag == (700_000_000, 0)
        assert d.message == "tag digest differs from the replay's in records"
    else:
        assert d.kind == "event"
        assert d.message == "deadline event differs from the replay's in lag_ns"


def test_digest_chain_altered_alone(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/digest", 3, lambda b: {**b, "digest": "0" * 64})

    d = verify(forge(oracle_trace.path, tmp_path / "chain.mcap", edit)).divergence
    assert d is not None and d.kind == "digest" and d.tag == (300_000_000, 0)
    assert d.message == (
        "digest differs at tag (300 ms, 0) though every record matched (the trace's digest "
        "chain was altered)"
    )
    assert d.expected == {"digest": "0" * 64, "microstep": 0, "records": 5, "time": 300_000_000}


def test_summary_is_what_the_replay_counts(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        item = next(
            it for it in layout.items if it.metadata and it.metadata.name.endswith("summary")
        )
        s = json.loads(item.metadata.metadata["summary"])  # type: ignore[union-attr]
        s["deadline_misses"] = 0
        item.metadata = Metadata(name=item.metadata.name, metadata={"summary": canon(s).decode()})  # type: ignore[union-attr]

    d = verify(forge(oracle_trace.path, tmp_path / "sum.mcap", edit)).divergence
    assert d is not None and d.kind == "summary"
    assert d.message == "summary.deadline_misses says 0, the replay has 2"


def test_a_second_manifest_is_refused(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        layout.items.insert(0, dataclasses.replace(layout.items[0]))

    path = forge(oracle_trace.path, tmp_path / "two.mcap", edit)
    with pytest.raises(Exception, match="a second manifest"):
        read_trace(path)


def test_schema_replaced(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        it = next(it for it in layout.items if it.records)
        it.records[0] = dataclasses.replace(it.records[0], data=b"{}")

    d = verify(forge(oracle_trace.path, tmp_path / "schema.mcap", edit)).divergence
    assert d is not None and d.kind == "file"
    assert "in its chunk record at byte" in d.message


def test_manifest_config_is_in_the_chain(oracle_trace: RunResult, tmp_path: Path) -> None:
    # An edit to the configuration that changes no record still changes the run's name.
    def edit(layout: retrace.Layout) -> None:
        item = layout.items[0]
        m = json.loads(item.metadata.metadata["manifest"])  # type: ignore[union-attr]
        m["config"]["median_ms"] = 91
        item.metadata = Metadata(name=item.metadata.name, metadata={"manifest": canon(m).decode()})  # type: ignore[union-attr]

    d = verify(forge(oracle_trace.path, tmp_path / "cfg.mcap", edit)).divergence
    assert d is not None and d.kind == "digest" and d.tag == (0, 0)


# ------------------------------------------------------------ recorded values


class _Appender(Reactor):
    """Sets a list on its output, then keeps appending to the same list object."""

    def __init__(self) -> None:
        super().__init__("main")
        self.items: list[int] = []
        self.out = self.output("out")
        self.tick = self.timer("tick", 0, msec(100))
        self.reaction(self.on_tick, triggers=[self.tick], effects=[self.out])

    def on_tick(self) -> None:
        self.out.set(self.items)  # the same (mutable) list every time
        self.items.append(len(self.items))
        if len(self.items) >= 5:
            self.request_stop()


def _build_appender(config: Mapping[str, Any], live: Any) -> Built:
    return Built(_Appender(), timeout=None)


register(ProgramSpec("tests.unit.appender", _build_appender, modules=(__name__,)))


def test_a_mutable_value_is_recorded_as_it_was_set(tmp_path: Path) -> None:
    run = record("tests.unit.appender", {}, str(tmp_path / "append.mcap"))
    values = [p.record.value for p in read_trace(run.path).ports]
    assert values == [[], [0], [0, 1], [0, 1, 2], [0, 1, 2, 3]]
    assert verify(run.path).identical


# ------------------------------------------------------------ clocks and signatures


def test_real_clock_readings_never_go_back(tmp_path: Path) -> None:
    run = record(
        "replaykit.examples.oracle",
        {"ticks": 3, "deadline_ms": 150, "seed": 3, "median_ms": 20},
        str(tmp_path / "real.mcap"),
        simulated=False,
    )
    assert verify(run.path).identical  # a real-clock trace verifies (readings are inputs)

    def edit(layout: retrace.Layout) -> None:  # the second reading before the first
        first = json.loads(messages(layout, "/journal/clock")[0][2].data)
        replace(
            layout,
            "/journal/clock",
            1,
            lambda b: {**b, "value": first["value"] - 1, "lag_ns": first["value"] - 1 - b["time"]},
        )

    d = verify(forge(run.path, tmp_path / "back.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal"
    assert d.message.startswith("clock read (check_deadline) goes back in physical time")


def _signed(run: RunResult, path: Path, at: Callable[[Any], bool], bad: bool = False) -> str:
    from replaykit.trace import signing
    from replaykit.trace.recorder import split_tags, write_trace

    t = read_trace(run.path)
    tags, _, _ = split_tags(t.messages)
    key_path = str(path) + ".key"
    signing.generate_key(key_path)
    key = signing.load_signing_key(key_path)

    def sign(tag: Any, digest: str, manifest_digest: str) -> bytes | None:
        if not at(tag):
            return None
        data = key.sign(tag, digest, manifest_digest)
        return canon({**json.loads(data), "digest": "f" * 64}) if bad else data

    assert t.summary is not None
    with open(path, "wb") as f:
        write_trace(f, t.manifest, tags, t.summary, sign, ports=t.port_schemas)
    return str(path)


def test_signature_records_have_a_place(oracle_trace: RunResult, tmp_path: Path) -> None:
    # Signatures stand at flush checkpoints (tests/unit/test_signing.py checks what they
    # say): there they are not part of any digest and the trace still verifies.
    path = _signed(oracle_trace, tmp_path / "signed.mcap", lambda tag: True)
    t = read_trace(path)
    assert [(s.time, s.microstep) for s in t.signatures] == [
        (0, 0),
        (1_000_000_000, 0),
        (2_000_000_000, 0),
        (2_900_000_000, 1),
    ]
    report = verify(path)
    assert report.identical and report.signature is not None
    assert report.to_json()["signature"] == report.signature.to_json()
    assert report.signature.to_json()["checkpoints"] == [
        [0, 0],
        [1_000_000_000, 0],
        [2_000_000_000, 0],
        [2_900_000_000, 1],
    ]
    assert t.final_digest == oracle_trace.summary.final_digest

    d = verify(_signed(oracle_trace, tmp_path / "bad.mcap", lambda t: True, bad=True)).divergence
    assert d is not None and d.kind == "signature" and d.tag == (0, 0)
    assert d.message.startswith(
        "the signature at checkpoint (0 s, 0) names digest ffffffffffffffff"
    )

    def misplace(layout: retrace.Layout) -> None:  # the first signature moved one tag on
        it, k, m = messages(layout, "/signature")[0]
        del it.records[k]
        body = {**json.loads(m.data), "time": 100_000_000}
        jt, jk, _ = messages(layout, "/digest")[1]
        jt.records.insert(jk + 1, dataclasses.replace(m, data=canon(body), log_time=100_000_000))

    d = verify(forge(path, tmp_path / "moved.mcap", misplace)).divergence
    assert d is not None and d.kind == "signature"
    assert d.message == "a signature at tag (100 ms, 0), which is not a flush checkpoint"


# ------------------------------------------------- physical actions and random draws


class _Sampler(Reactor):
    """A timer reaction draws a random number, spends 5 ms and schedules a physical action;
    the action's reaction reads physical time and says what it got."""

    def __init__(self) -> None:
        super().__init__("main")
        self.n = 0
        self.t = self.timer("t", 0, msec(100))
        self.pa = self.physical_action("pa", min_delay=msec(2))
        self.out = self.output("out")
        self.reaction(self.sample, triggers=[self.t], effects=[self.pa])
        self.reaction(self.react, triggers=[self.pa], effects=[self.out])

    def sample(self) -> None:
        self.n += 1
        draw = self.random("jitter")
        self.elapse(msec(5))
        self.pa.schedule(0, {"n": self.n, "draw": round(draw, 6)})
        if self.n >= 4:
            self.request_stop()

    def react(self) -> None:
        self.out.set([self.pa.value, self.physical_time() - self.tag.time])


register(ProgramSpec("tests.unit.sampler", lambda c, live: Built(_Sampler()), modules=(__name__,)))


def test_physical_actions_and_random_draws_are_proven(tmp_path: Path) -> None:
    run = record("tests.unit.sampler", {}, str(tmp_path / "sampler.mcap"), seed=7)
    t = read_trace(run.path)
    physical = [e for e in t.entries if e.kind == "physical"]
    assert [(e.time, e.microstep) for e in physical] == [
        (7_000_000, 0),
        (107_000_000, 0),
        (207_000_000, 0),
    ]
    # Each physical entry opens the records of the tag that consumed it.
    topics = [m.topic for m in t.messages]
    for e in physical:
        at = next(
            i
            for i, m in enumerate(t.messages)
            if m.topic == "/journal/physical" and json.loads(m.data)["time"] == e.time
        )
        assert at == 0 or topics[at - 1] == "/digest"
    assert {e.kind for e in t.entries} == {"physical", "random", "clock"}
    assert verify(run.path).identical

    def change_value(layout: retrace.Layout) -> None:
        replace(layout, "/journal/physical", 1, lambda b: {**b, "value": {**b["value"], "n": 9}})

    d = verify(forge(run.path, tmp_path / "pv.mcap", change_value, rechained=True)).divergence
    assert d is not None and d.kind == "output" and d.tag == (107_000_000, 0)
    assert d.message == "main.out differs"
    assert (d.expected[0]["n"], d.actual[0]["n"]) == (2, 9)  # recorded, replayed

    def change_draw(layout: retrace.Layout) -> None:
        replace(layout, "/journal/random", 0, lambda b: {**b, "value": 0.5})

    # The draw reaches the outputs only through the physical action's journaled value, so
    # a forger who re-chains the digests has a consistent trace (only a signature tells);
    # as is, the chain names the tag.
    d = verify(forge(run.path, tmp_path / "rv.mcap", change_draw)).divergence
    assert d is not None and d.kind == "digest" and d.tag == (0, 0)
    assert verify(forge(run.path, tmp_path / "rv2.mcap", change_draw, rechained=True)).identical

    def drop_physical(layout: retrace.Layout) -> None:
        it, k, _ = messages(layout, "/journal/physical")[2]
        del it.records[k]

    d = verify(forge(run.path, tmp_path / "pd.mcap", drop_physical, rechained=True)).divergence
    assert d is not None and d.kind == "length" and d.tag == (300_000_000, 0)
    assert d.message == "replay processed tag (300 ms, 0) where the trace has (207 ms, 0)"


def test_divergence_messages_describe_the_entries(oracle_trace: RunResult, tmp_path: Path) -> None:
    from replaykit.journal.boundary import JournalDivergence, ReplaySource, describe_key

    assert describe_key((1_500_000_000, 2, "main.r", 3)) == "(1.5 s, 2) main.r #3"
    assert describe_key((0, 0, "", 0)) == "(0 s, 0) <outside reactions> #0"
    entries = [
        {
            "kind": "clock",
            "time": 0,
            "microstep": 0,
            "reaction": "r",
            "index": 0,
            "reason": "read",
            "value": 5,
            "lag_ns": 5,
        },
        {
            "kind": "random",
            "time": 0,
            "microstep": 0,
            "reaction": "r",
            "index": 1,
            "name": "n",
            "value": 0.5,
        },
        {"kind": "physical", "time": 9, "microstep": 1, "action": "main.pa", "value": None},
    ]
    src = ReplaySource(entries)
    with pytest.raises(JournalDivergence) as e:
        src._take((0, 0, "r", 0), "random", "name", "n", "random draw n")
    assert e.value.expected == "clock read (read) = 5" and e.value.actual == "random draw n"
    with pytest.raises(JournalDivergence) as e:
        src._take((0, 0, "r", 1), "clock", "reason", "read", "clock read (read)")
    assert e.value.expected == "random draw n"
    with pytest.raises(JournalDivergence) as e:
        ReplaySource([*entries, entries[0]])
    assert str(e.value) == (
        "the journal has two entries for (0 s, 0) r #0 at tag (0 s, 0) in r: expected clock "
        "read (read) = 5, got clock read (read) = 5"
    )
    with pytest.raises(JournalDivergence) as e:
        ReplaySource([*entries, {**entries[1], "index": 0, "kind": "random"}])
    assert e.value.actual == "random draw n"
    assert src.unconsumed() == entries[:2]
    assert src.unconsumed((0, 0)) == entries[:2]
    assert src.unconsumed((-1, 0)) == []
    assert [p["action"] for p in src.physical_entries()] == ["main.pa"]


# ------------------------------------------------------- what a divergence report says


@pytest.mark.parametrize(
    "topic,n,field,what,kind",
    [
        ("/journal/clock", 2, "lag_ns", "clock reading", "journal"),
        ("/journal/physical", 1, "action", "physical action", "journal"),
        ("/digest", 2, "records", "tag digest", "digest"),
    ],
)
def test_each_record_kind_is_named(
    tmp_path: Path, topic: str, n: int, field: str, what: str, kind: str
) -> None:
    run = record("tests.unit.sampler", {}, str(tmp_path / "s.mcap"), seed=7)
    bodies: list[dict] = []

    def edit(layout: retrace.Layout) -> None:
        def change(b: dict) -> dict:
            bodies.append(b)
            v = b[field]
            return {**b, field: v + 1 if isinstance(v, int) else v + "x"}

        replace(layout, topic, n, change)

    report = verify(forge(run.path, tmp_path / "e.mcap", edit))
    d = report.divergence
    assert d is not None and not report.identical
    body = bodies[0]
    if topic == "/journal/physical":  # an action the program does not have
        assert d.kind == "journal" and d.message.startswith("physical action not in program")
        return
    assert d.kind == kind
    assert d.tag == (body["time"], body["microstep"])
    assert d.message == f"{what} differs from the replay's in {field}"
    assert d.actual == body and d.expected[field] != body[field]
    assert d.reaction == body.get("reaction", "")
    assert d.inputs == [
        e.model_dump() for e in read_trace(run.path).entries if (e.time, e.microstep) == d.tag
    ] or topic.startswith("/journal/")


def test_output_divergence_report_in_full(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/port/main.controller.command", 2, lambda b: {**b, "value": "brake!"})

    d = verify(forge(oracle_trace.path, tmp_path / "o.mcap", edit)).divergence
    assert d is not None
    got = d.to_json()
    recorded = [
        p
        for p in read_trace(oracle_trace.path).ports
        if (p.record.time, p.record.microstep) == (200_000_000, 0)
    ]
    assert [json.loads(p.data) for p in recorded] == [
        {
            "microstep": 0,
            "port": "main.sensor.reading",
            "reaction": "main.sensor.on_tick",
            "seq": 0,
            "time": 200_000_000,
            "value": 3,
        },
        {
            "microstep": 0,
            "port": "main.controller.command",
            "reaction": "main.controller.decide",
            "seq": 1,
            "time": 200_000_000,
            "value": got["actual"],
        },
    ]
    assert got == {
        "kind": "output",
        "tag": [200_000_000, 0],
        "message": "main.controller.command differs",
        "reaction": "main.controller.decide",
        "port": "main.controller.command",
        "expected": "brake!",
        "actual": got["actual"],
        "expected_records": [
            json.loads(recorded[0].data),
            {**json.loads(recorded[1].data), "value": "brake!"},
        ],
        "actual_records": [json.loads(p.data) for p in recorded],
        "inputs": [
            e.model_dump()
            for e in read_trace(oracle_trace.path).entries
            if (e.time, e.microstep) == (200_000_000, 0)
        ],
    }
    assert len(got["inputs"]) == 3 and got["actual"] in ("hold", "brake")


def test_missing_and_extra_records_in_full(oracle_trace: RunResult, tmp_path: Path) -> None:
    def drop(layout: retrace.Layout) -> None:
        it, k, _ = messages(layout, "/events/deadline")[0]
        del it.records[k]

    first = read_trace(oracle_trace.path).deadlines[0]
    d = verify(forge(oracle_trace.path, tmp_path / "drop.mcap", drop)).divergence
    assert d is not None and d.kind == "event" and d.tag == (first.time, first.microstep)
    assert (
        d.message
        == "replay produces a deadline event where the trace has an output main.controller.late"
    )
    assert d.expected["port"] == "main.controller.late" and d.actual == first.model_dump()

    def extra(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/events/deadline")[0]
        it.records.insert(k, m)

    d = verify(forge(oracle_trace.path, tmp_path / "extra.mcap", extra)).divergence
    assert d is not None and d.kind == "event" and d.tag == (first.time, first.microstep)
    assert d.message == "the trace has a deadline event the replay does not produce"
    assert d.expected == first.model_dump() and d.actual == "<nothing>"
    assert d.reaction == "main.controller.decide"

    def tail(layout: retrace.Layout) -> None:
        _, _, m = messages(layout, "/events/deadline")[0]
        last_it, last_k, _ = messages(layout, "/digest")[-1]
        last_it.records.insert(last_k + 1, m)

    d = verify(forge(oracle_trace.path, tmp_path / "tail.mcap", tail)).divergence
    assert d is not None and d.kind == "event" and d.tag == (first.time, first.microstep)
    assert d.message == "the trace has a deadline event after its last tag's digest"
    assert d.expected == first.model_dump() and d.actual == "<nothing>"


def _dup_key(data: bytes) -> bytes:
    """The same record, its first key written twice (same value): not canonical JSON."""
    body = json.loads(data)
    first = sorted(body)[0]
    pair = json.dumps(first) + ":" + json.dumps(body[first], separators=(",", ":"))
    return ("{" + pair + "," + canon(body).decode()[1:]).encode()


def _spaced(data: bytes) -> bytes:
    """The same record with a space after its opening brace: not canonical JSON."""
    return b"{ " + data[1:]


@pytest.mark.parametrize("mangle", ["duplicate", "space"])
@pytest.mark.parametrize(
    "program,topic,what",
    [
        ("sampler", "/journal/clock", "clock reading"),
        ("sampler", "/journal/random", "random draw"),
        ("sampler", "/journal/physical", "physical action"),
        ("sampler", "/digest", "tag digest"),
        ("oracle", "/journal/call", "call"),
        ("oracle", "/events/deadline", "deadline event"),
        ("coach", "/events/mode", "mode event"),
        ("coach", "/foxglove/log", "log message"),
        ("sampler", "/port/main.out", "output record of main.out"),
    ],
)
def test_a_record_that_is_not_canonical_is_named(
    tmp_path: Path, oracle_trace: RunResult, program: str, topic: str, what: str, mangle: str
) -> None:
    if program == "sampler":
        src = record("tests.unit.sampler", {}, str(tmp_path / "s.mcap"), seed=7).path
    elif program == "oracle":
        src = oracle_trace.path
    else:
        from tests.forensics.conftest import record_coach

        src = record_coach(tmp_path / "coach.mcap").path
    first: list[str] = []
    bodies: list[dict] = []
    logged: list[int] = []

    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, topic)[1]
        bodies.append(json.loads(m.data))
        first.append(sorted(bodies[0])[0])
        logged.append(m.log_time)
        data = _dup_key(m.data) if mangle == "duplicate" else _spaced(m.data)
        it.records[k] = dataclasses.replace(m, data=data)

    # Re-chained (but for the digest record itself, which re-chaining writes anew).
    d = verify(forge(src, tmp_path / "dup.mcap", edit, rechained=topic != "/digest")).divergence
    assert d is not None
    kind = (
        "output"
        if topic.startswith("/port/")
        else "journal"
        if topic.startswith("/journal/")
        else "digest"
        if topic == "/digest"
        else "event"
    )
    assert d.kind == kind
    if mangle == "duplicate":
        # Named from the bytes, whichever copy a JSON parser keeps.
        assert d.message == f"{what} is not canonical JSON (key {first[0]!r} twice)"
        assert d.tag is not None and d.tag[0] == logged[0]
        assert (d.reaction, d.expected, d.actual) == (
            bodies[0].get("reaction", ""),
            bodies[0],
            bodies[0],
        )
        return
    tail = "(same content, other bytes: not canonical JSON)"
    if topic.startswith("/port/"):
        assert d.message == f"{what} differs in encoding {tail}"
    else:
        assert d.message == f"{what} differs from the replay's in encoding {tail}"
        assert d.expected == d.actual


def test_a_physical_action_the_program_lacks(tmp_path: Path) -> None:
    from replaykit.journal.boundary import JournalDivergence, ModelSource

    run = record("tests.unit.sampler", {}, str(tmp_path / "s.mcap"), seed=7)

    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/physical", 0, lambda b: {**b, "action": "main.nope"})

    d = verify(forge(run.path, tmp_path / "nope.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "journal" and d.tag is None
    assert (d.reaction, d.expected, d.actual) == ("", "main.nope", "no such action")
    assert d.message == "physical action not in program: expected main.nope, got no such action"
    with pytest.raises(JournalDivergence, match="physical action not in program"):
        from replaykit.journal.boundary import env_trigger

        env_trigger(type("E", (), {"triggers": []})(), "x")
    assert ModelSource(lambda k, n, r: (None, 0), name="m").name == "m"


def test_a_model_source_names_itself_in_every_answer(tmp_path: Path) -> None:
    from replaykit.journal.boundary import ModelSource

    asked: list[Any] = []

    def answer(key: Any, name: str, request: Any) -> tuple[Any, int]:
        asked.append((key, name, request))
        return {"advice": "hold", "confidence": 0.5}, msec(20) + len(asked)

    run = record(
        "replaykit.examples.oracle",
        {"ticks": 3, "deadline_ms": 150, "seed": 3, "median_ms": 90},
        str(tmp_path / "m.mcap"),
        source=ModelSource(answer, name="fixed"),
    )
    calls = [e for e in read_trace(run.path).entries if e.kind == "call"]
    assert [(c.source, c.duration_ns, c.reply) for c in calls] == [
        ("model:fixed", msec(20) + i, {"advice": "hold", "confidence": 0.5}) for i in (1, 2, 3)
    ]
    assert [(k[:2], n, r) for k, n, r in asked] == [
        ((t, 0), "oracle", {"reading": i}) for i, t in ((1, 0), (2, 100_000_000), (3, 200_000_000))
    ]
    assert verify(run.path).identical


def test_a_file_difference_names_the_record(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/port/main.sensor.reading")[4]
        it.records[k] = dataclasses.replace(m, publish_time=m.publish_time + 1)

    path = forge(oracle_trace.path, tmp_path / "pub.mcap", edit)
    a, b = Path(oracle_trace.path).read_bytes(), Path(path).read_bytes()
    first = next(i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y)
    pos = 8  # the top-level record holding that byte, by the MCAP framing
    while pos + 9 + int.from_bytes(a[pos + 1 : pos + 9], "little") <= first:
        pos += 9 + int.from_bytes(a[pos + 1 : pos + 9], "little")
    assert a[pos] == 0x06  # a chunk
    d = verify(path).divergence
    assert d is not None and (d.kind, d.tag) == ("file", None)
    assert d.message == (
        f"the file differs from what the recorder writes for this run, in its chunk record "
        f"at byte {pos}"
    )


def test_the_verify_report_in_full(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep = verify(oracle_trace.path)
    assert rep.to_json() == {
        "path": oracle_trace.path,
        "identical": True,
        "tags": 31,
        "outputs": oracle_trace.summary.outputs,
        "final_digest": oracle_trace.summary.final_digest,
        "expected_digest": oracle_trace.summary.final_digest,
        "source_changed": False,
        "recovered_prefix": False,
        "divergence": None,
        "signature": None,
    }
    assert main(["verify", "--json", oracle_trace.path]) == 0
    assert json.loads(capsys.readouterr().out) == rep.to_json()

    def edit(layout: retrace.Layout) -> None:
        item = next(
            it for it in layout.items if it.metadata and it.metadata.name.endswith("summary")
        )
        s = json.loads(item.metadata.metadata["summary"])  # type: ignore[union-attr]
        s["stopped_by"] = "crashed"
        item.metadata = Metadata(name=item.metadata.name, metadata={"summary": canon(s).decode()})  # type: ignore[union-attr]

    rep = verify(forge(oracle_trace.path, tmp_path / "s.mcap", edit))
    assert not rep.identical and rep.divergence is not None
    assert rep.to_json()["divergence"] == {
        "kind": "summary",
        "tag": None,
        "message": "summary.stopped_by 'crashed' is not how a recording stops",
        "reaction": "",
        "port": "",
        "expected": None,
        "actual": None,
        "expected_records": [],
        "actual_records": [],
        "inputs": [],
    }
    assert rep.final_digest == oracle_trace.summary.final_digest and rep.tags == 31


def test_manifest_fields_the_program_determines(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        item = layout.items[0]
        m = json.loads(item.metadata.metadata["manifest"])  # type: ignore[union-attr]
        m["timeout_ns"] = 5_000_000_000
        item.metadata = Metadata(name=item.metadata.name, metadata={"manifest": canon(m).decode()})  # type: ignore[union-attr]

    d = verify(forge(oracle_trace.path, tmp_path / "t.mcap", edit, rechained=True)).divergence
    assert d is not None and d.kind == "manifest" and d.tag is None
    assert d.message == (
        "manifest.timeout_ns says 5000000000, the program built from its config has None"
    )
    assert (d.expected, d.actual) == (5_000_000_000, None)


def test_a_summary_divergence_names_both_values(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        item = next(
            it for it in layout.items if it.metadata and it.metadata.name.endswith("summary")
        )
        s = json.loads(item.metadata.metadata["summary"])  # type: ignore[union-attr]
        s["entries"] += 7
        item.metadata = Metadata(name=item.metadata.name, metadata={"summary": canon(s).decode()})  # type: ignore[union-attr]

    d = verify(forge(oracle_trace.path, tmp_path / "e.mcap", edit)).divergence
    n = oracle_trace.summary.entries
    assert d is not None and (d.kind, d.tag, d.expected, d.actual) == ("summary", None, n + 7, n)
    assert d.message == f"summary.entries says {n + 7}, the replay has {n}"


def test_proven_names_the_divergence(oracle_trace: RunResult, tmp_path: Path) -> None:
    from replaykit.replay.verify import Unverified, proven

    proven(read_trace(oracle_trace.path))  # a verified trace: nothing raised

    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/port/main.sensor.reading", 4, lambda b: {**b, "value": 99})

    path = forge(oracle_trace.path, tmp_path / "p.mcap", edit)
    with pytest.raises(Unverified) as e:
        proven(read_trace(path), what="the test")
    assert str(e.value) == (
        f"{path}: does not verify (diverges at tag (400 ms, 0): main.sensor.reading differs); "
        "the test reports only on traces that verify (`replay verify` shows the divergence)"
    )
    assert e.value.exit_code == 1


def test_journal_divergence_text() -> None:
    from replaykit.journal.boundary import JournalDivergence
    from replaykit.reactor import Tag

    e = JournalDivergence("what", Tag(5, 1), "main.r", "a", "b")
    assert (str(e), e.what, e.tag, e.reaction, e.expected, e.actual) == (
        "what at tag (5 ns, 1) in main.r: expected a, got b",
        "what",
        (5, 1),
        "main.r",
        "a",
        "b",
    )
    assert str(JournalDivergence("w", None, "", 1, 2)) == "w: expected 1, got 2"
    assert JournalDivergence("w", None, "", 1, 2).exit_code == 1


def test_proven_without_a_tag_and_for_this_command(oracle_trace: RunResult, tmp_path: Path) -> None:
    from replaykit.replay.verify import Unverified, proven

    def edit(layout: retrace.Layout) -> None:
        item = next(
            it for it in layout.items if it.metadata and it.metadata.name.endswith("summary")
        )
        s = json.loads(item.metadata.metadata["summary"])  # type: ignore[union-attr]
        s["stopped_by"] = "crashed"
        item.metadata = Metadata(name=item.metadata.name, metadata={"summary": canon(s).decode()})  # type: ignore[union-attr]

    path = forge(oracle_trace.path, tmp_path / "s.mcap", edit)
    with pytest.raises(Unverified) as e:
        proven(read_trace(path))
    assert str(e.value) == (
        f"{path}: does not verify (diverges: summary.stopped_by 'crashed' is not how a "
        "recording stops); this command reports only on traces that verify (`replay verify` "
        "shows the divergence)"
    )


# ------------------------------------------- a record that differs before the replay stops


def test_a_record_before_a_journal_divergence_is_the_one_named(
    oracle_trace: RunResult, tmp_path: Path
) -> None:
    # At (500 ms, 0) the sensor's reading comes before the call: forge both, and the
    # reading (the first record that differs) is what verify names, not the call.
    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/port/main.sensor.reading", 5, lambda b: {**b, "value": 99})
        replace(layout, "/journal/call", 5, lambda b: {**b, "request": {"reading": 99}})

    d = verify(forge(oracle_trace.path, tmp_path / "two.mcap", edit, rechained=True)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message, d.port, d.expected, d.actual) == (
        "output",
        (500_000_000, 0),
        "main.sensor.reading differs",
        "main.sensor.reading",
        99,
        6,
    )


class _Prober(Reactor):
    """A timer schedules a physical action; its reaction sets an output, then reads the
    physical clock (so a forged reading stops the replay after the tag's first records)."""

    def __init__(self) -> None:
        super().__init__("main")
        self.n = 0
        self.t = self.timer("t", 0, msec(100))
        self.pa = self.physical_action("pa", min_delay=msec(2))
        self.out = self.output("out")
        self.echo = self.output("echo")
        self.reaction(self.tick, triggers=[self.t], effects=[self.pa])
        self.reaction(self.react, triggers=[self.pa], effects=[self.out, self.echo])

    def tick(self) -> None:
        self.n += 1
        self.pa.schedule(0, self.n)
        if self.n >= 3:
            self.request_stop()

    def react(self) -> None:
        self.out.set(self.pa.value)
        self.echo.set(-self.pa.value)
        self.physical_time()


register(ProgramSpec("tests.unit.prober", lambda c, live: Built(_Prober()), modules=(__name__,)))


def test_records_before_a_stop_include_the_physical_action(tmp_path: Path) -> None:
    run = record("tests.unit.prober", {}, str(tmp_path / "p.mcap"))
    assert verify(run.path).identical

    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/journal/clock", 0, lambda b: {**b, "value": b["value"] + 1, "lag_ns": 1})

    d = verify(forge(run.path, tmp_path / "c.mcap", edit, rechained=True)).divergence
    # The tag's physical action and output were re-recorded as the trace has them: the
    # forged reading is what differs.
    assert d is not None
    assert (d.kind, d.tag, d.reaction, d.expected, d.actual) == (
        "journal",
        (2_000_000, 0),
        "main.react",
        "2000000 ns (the simulated clock after the recorded call durations)",
        "2000001 ns in the journal",
    )
    assert [e["kind"] for e in d.inputs] == ["physical", "clock"]


def test_the_records_a_divergence_shows(tmp_path: Path) -> None:
    # The trace's output records of the tag, and the replay's up to the one that differs.
    run = record("tests.unit.prober", {}, str(tmp_path / "p.mcap"))

    def edit(layout: retrace.Layout) -> None:
        replace(layout, "/port/main.out", 1, lambda b: {**b, "value": 7})

    d = verify(forge(run.path, tmp_path / "o.mcap", edit)).divergence
    tag = {"time": 102_000_000, "microstep": 0, "reaction": "main.react"}
    out = {**tag, "port": "main.out", "seq": 0, "value": 2}
    echo = {**tag, "port": "main.echo", "seq": 1, "value": -2}
    assert d is not None
    assert (d.kind, d.tag, d.message, d.expected, d.actual) == (
        "output",
        (102_000_000, 0),
        "main.out differs",
        7,
        2,
    )
    assert (d.expected_records, d.actual_records) == ([{**out, "value": 7}, echo], [out])


def test_a_record_logged_at_another_time_in_full(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/journal/call")[4]
        it.records[k] = dataclasses.replace(m, log_time=m.log_time - 1)

    d = verify(forge(oracle_trace.path, tmp_path / "log.mcap", edit)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message, d.reaction, d.port, d.expected, d.actual) == (
        "journal",
        (400_000_000, 0),
        "call logged at 399999999 ns, not at its tag's time 400000000 ns",
        "main.controller.decide",
        "",
        399_999_999,
        400_000_000,
    )


def test_the_key_a_record_has_twice() -> None:
    from replaykit.replay.verify import _duplicate_key

    assert _duplicate_key(b'{"a":1,"b":2,"c":3,"b":4}') == "b"
    assert _duplicate_key(b'[{"a":1},{"x":{"y":1,"y":1}},{"z":1,"z":2}]') == "y"
    assert _duplicate_key(b'{"a":1,"b":{"a":2}}') is None


def test_records_past_the_replays_end(oracle_trace: RunResult, tmp_path: Path) -> None:
    late = (3_000_000_000, 0)

    def extra_tag(layout: retrace.Layout) -> None:  # a whole tag after the last one
        _, _, port = messages(layout, "/port/main.sensor.reading")[-1]
        it, k, digest = messages(layout, "/digest")[-1]
        for n, m in enumerate((port, digest)):
            body = {**json.loads(m.data), "time": late[0], "microstep": late[1]}
            it.records.insert(k + 1 + n, dataclasses.replace(m, data=canon(body), log_time=late[0]))

    d = verify(
        forge(oracle_trace.path, tmp_path / "tag.mcap", extra_tag, rechained=True)
    ).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message) == (
        "length",
        late,
        "replay ended before the trace's tag (3 s, 0)",
    )

    def after_digest(layout: retrace.Layout) -> None:  # a record of the last tag, after it
        _, _, m = messages(layout, "/port/main.sensor.reading")[-1]
        it, k, _ = messages(layout, "/digest")[-1]
        body = {**json.loads(m.data), "time": 2_900_000_000, "microstep": 1}
        it.records.insert(k + 1, dataclasses.replace(m, data=canon(body), log_time=2_900_000_000))

    d = verify(forge(oracle_trace.path, tmp_path / "after.mcap", after_digest)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.reaction, d.port) == ("output", (2_900_000_000, 1), "", "")
    assert d.message == "the trace has an output main.sensor.reading after its last tag's digest"
    assert d.actual == "<nothing>" and d.expected["microstep"] == 1


def test_an_extra_record_without_a_reaction(tmp_path: Path) -> None:
    from tests.forensics.conftest import record_coach

    run = record_coach(tmp_path / "coach.mcap")

    def edit(layout: retrace.Layout) -> None:
        it, k, m = messages(layout, "/events/mode")[0]
        it.records.insert(k, m)

    first = json.loads(messages(retrace.load(run.path), "/events/mode")[0][2].data)
    # Not re-chained: the tag's digest, the record after the copy, matches the replay's.
    d = verify(forge(run.path, tmp_path / "mode.mcap", edit)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message, d.reaction, d.port, d.expected) == (
        "event",
        (first["time"], first["microstep"]),
        "the trace has a mode event the replay does not produce",
        "",
        "",
        first,
    )

    def log_after(layout: retrace.Layout) -> None:  # a log message has no microstep field
        _, _, m = messages(layout, "/foxglove/log")[0]
        it, k, _ = messages(layout, "/digest")[-1]
        it.records.insert(k + 1, m)
        logged.append(m.log_time)

    logged: list[int] = []
    d = verify(forge(run.path, tmp_path / "log.mcap", log_after)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message) == (
        "event",
        (logged[0], 0),
        "the trace has a log message after its last tag's digest",
    )


def test_a_replay_past_the_traces_last_tag(oracle_trace: RunResult, tmp_path: Path) -> None:
    def edit(layout: retrace.Layout) -> None:  # the stop tag (2.9 s, 1) has only its digest
        it, k, m = messages(layout, "/digest")[-1]
        assert json.loads(m.data)["microstep"] == 1
        del it.records[k]

    d = verify(forge(oracle_trace.path, tmp_path / "cut.mcap", edit)).divergence
    assert d is not None
    assert (d.kind, d.tag, d.message) == (
        "length",
        (2_900_000_000, 1),
        "replay continues past the trace's last tag to (2.9 s, 1)",
    )


def test_a_trusted_key_requires_a_signed_trace(oracle_trace: RunResult, tmp_path: Path) -> None:
    from replaykit.replay.verify import Unsigned
    from replaykit.trace import signing

    path = _signed(oracle_trace, tmp_path / "signed.mcap", lambda tag: True)
    ring = signing.load_trusted([path + ".key.pub"])
    report = verify(path, trusted=ring)
    assert report.identical and report.signature is not None
    assert report.signature.trusted is not None
    with pytest.raises(Unsigned) as e:
        verify(oracle_trace.path, trusted=ring)
    assert str(e.value) == (
        f"{oracle_trace.path}: the trace is not signed, and a trusted key was required"
    )


def test_strict_verify_of_an_unchanged_program(oracle_trace: RunResult) -> None:
    report = verify(oracle_trace.path, strict=True)
    assert report.identical and not report.source_changed and report.path == oracle_trace.path
