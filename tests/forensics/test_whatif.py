"""replay whatif: no edits reproduce the trace; one latency edit changes exactly what follows."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit import stats
from replaykit.cli.main import main
from replaykit.replay.explain import explain
from replaykit.replay.verify import verify
from replaykit.replay.whatif import EditError, whatif
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult


def test_no_edits_is_bit_for_bit(stop_trace: RunResult, tmp_path: Path) -> None:
    out = str(tmp_path / "same.mcap")
    w = whatif(read_trace(stop_trace.path), [], out)
    assert w.diff.same_outputs and w.diff.first_input is None
    assert read_trace(out).final_digest == stop_trace.summary.final_digest
    assert w.filled == [] and w.changes == {}
    assert verify(out).identical


def test_one_latency_edit_turns_a_miss_on_time(stop_trace: RunResult, tmp_path: Path) -> None:
    trace = read_trace(stop_trace.path)
    ex = explain(trace)
    # A miss caught mid-reaction: the call, started with some lag, was too slow. Give it a
    # latency that fits in what was left of the deadline.
    miss = next(
        m
        for m in ex.misses
        if m.where == "check" and m.call is not None and (m.call.start_lag_ns or 0) < 200_000_000
    )
    assert miss.call is not None
    t = miss.tag[0]
    room_ms = (250_000_000 - (miss.call.start_lag_ns or 0)) // 1_000_000 - 10
    out = str(tmp_path / "fast.mcap")
    w = whatif(trace, [f"latency@{t}ns={room_ms}ms"], out)
    new = read_trace(out)
    assert (t, 0) not in [(d.time, d.microstep) for d in new.deadlines]
    # Everything before the edited tag is identical; the first difference is at it.
    assert w.diff.first_output == (t, 0)
    assert w.first_change == (t, 0)
    before = {
        (p.record.time, p.record.microstep, p.record.port): p.data
        for p in trace.ports
        if p.record.time < t
    }
    after = {
        (p.record.time, p.record.microstep, p.record.port): p.data
        for p in new.ports
        if p.record.time < t
    }
    assert before == after
    assert w.after["deadline_misses"] < w.before["deadline_misses"]
    m = new.manifest
    assert m.edits is not None and {"edit": f"latency@{t}ns={room_ms}ms"} in m.edits
    assert m.origin == {"trace": "stop.mcap", "final_digest": stop_trace.summary.final_digest}
    assert verify(out).identical


def test_filled_answers_are_named_and_recorded(stop_trace: RunResult, tmp_path: Path) -> None:
    trace = read_trace(stop_trace.path)
    out = str(tmp_path / "scaled.mcap")
    w = whatif(trace, ["latency-scale=0.5"], out)
    assert w.filled, "faster replies reach states the trace never asked about"
    assert w.fill_model.startswith("policy")
    m = read_trace(out).manifest
    assert m.edits is not None
    assert sum("filled" in e for e in m.edits) == len(w.filled)
    calls = [e for e in read_trace(out).entries if e.kind == "call" and e.name == "llm"]
    assert {c.source for c in calls} <= {"edit", "model:" + w.fill_model}


def test_bad_edits_are_one_line_errors(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = read_trace(stop_trace.path)
    with pytest.raises(EditError, match=r"no llm call at 0\.55s"):
        whatif(trace, ["latency@0.55s=1ms"], str(tmp_path / "x.mcap"))
    assert (
        main(["whatif", stop_trace.path, "--set", "bogus=1", "-o", str(tmp_path / "y.mcap")]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'bogus'" in err[0]


def test_deadline_edit(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "d.mcap")
    assert main(["whatif", stop_trace.path, "--set", "deadline=2s", "-o", out]) == 0
    text = capsys.readouterr().out
    assert "deadline_misses" in text
    assert read_trace(out).manifest.config["deadline_ns"] == 2_000_000_000
    assert verify(out).identical


# ---------------------------------------------------------------- one latency, one place


def test_a_scaled_latency_is_one_latency_everywhere(stop_trace: RunResult, tmp_path: Path) -> None:
    original = read_trace(stop_trace.path)
    out = str(tmp_path / "x2.mcap")
    w = whatif(original, ["latency-scale=2"], out)
    new = read_trace(out)
    calls = sorted(
        (e for e in new.entries if e.kind == "call" and e.name == "llm"),
        key=lambda e: (e.time, e.microstep),
    )
    recorded = sorted(
        (e for e in original.entries if e.kind == "call" and e.name == "llm"),
        key=lambda e: (e.time, e.microstep),
    )
    # Every call took twice as long: the first (same question) exactly twice its recording.
    assert calls[0].duration_ns == 2 * recorded[0].duration_ns
    durations = {(c.time, c.microstep): c.duration_ns for c in calls}
    # The journal's reply, the latency port, explain and the outcome all say the same.
    assert all(c.reply["latency_ns"] == c.duration_ns for c in calls)
    port = {
        (p.record.time, p.record.microstep): p.record.value
        for p in new.ports
        if p.record.port == "main.coach.llm.latency"
    }
    assert port == durations
    assert {c.tag: c.latency_ns for c in explain(new).calls} == durations
    ms = sorted(durations.values())
    assert w.after["latency_median_ms"] == pytest.approx(stats.median(ms) / 1e6)
    assert w.after["latency_max_ms"] == ms[-1] / 1e6
    assert explain(new).summary()["latency_ns"]["p50"] == round(stats.median(ms))
    assert verify(out).identical


def test_fills_are_reported_with_what_edits_replaced(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = read_trace(stop_trace.path)
    out = str(tmp_path / "r.mcap")
    w = whatif(trace, ["latency-scale=2"], out, match="request")
    assert w.filled and all(f.edited == ("latency",) for f in w.filled)
    assert all(f.by_model for f in w.filled)
    args = ["whatif", stop_trace.path, "--set", "latency-scale=2", "--reuse", "request"]
    assert main([*args, "-o", str(tmp_path / "c.mcap")]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"{len(w.filled)} answers filled in by the declared model" in text
    assert f"{len(w.filled)} of them with an edited latency" in text
    # A reply edit on a call the trace cannot answer replaces the model's reply: not a fill.
    calls = sorted(
        (e for e in trace.entries if e.kind == "call" and e.name == "llm"),
        key=lambda e: (e.time, e.microstep),
    )
    k = w.filled[0].index
    w2 = whatif(
        trace,
        ["latency-scale=2", f"reply@{calls[k].time}ns=ACTUATE|Brake now."],
        str(tmp_path / "r2.mcap"),
        match="request",
    )
    edited = [f for f in w2.filled if f.index == k]
    assert edited and edited[0].edited == ("latency", "reply") and not edited[0].by_model
    assert w2.to_json()["filled_by_model"] == len(w2.filled) - 1


# ---------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("latency-scale=-1", "finite and positive"),
        ("latency-scale=inf", "finite and positive"),
        ("latency-scale=nan", "finite and positive"),
        ("deadline=0ms", "must be positive"),
        ("deadline=300", "has no unit"),
        ("deadline=inf s", "not a time"),
        ("latency@0.5s=-5ms", "zero or more"),
        ("latency@0.5s=1e400ms", "beyond the largest time"),
        ("latency@2.4x=1ms", "unknown time unit"),
    ],
)
def test_edits_are_validated_before_anything_runs(
    stop_trace: RunResult,
    tmp_path: Path,
    edit: str,
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "bad.mcap"
    assert main(["whatif", stop_trace.path, "--set", edit, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) == []  # no file, not even a partial one


def test_whatif_never_overwrites_its_input(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "in.mcap"
    copy.write_bytes(Path(stop_trace.path).read_bytes())
    link = tmp_path / "link.mcap"
    link.symlink_to(copy)
    before = copy.read_bytes()
    for out in (copy, link, tmp_path / "." / "in.mcap"):
        assert main(["whatif", str(copy), "--set", "deadline=300ms", "-o", str(out)]) == 2
        assert "is an input of this command" in capsys.readouterr().err
    assert copy.read_bytes() == before


def test_an_unwritable_output_exits_2_with_one_line(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    for out in (blocker / "x.mcap", tmp_path):
        assert main(["whatif", stop_trace.path, "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot" in err[0]


def test_the_program_declares_its_own_edits(stop_trace: RunResult, tmp_path: Path) -> None:
    # driver@T is the coach's edit (its spec's reply_edits), not a word of the generic layer.
    trace = read_trace(stop_trace.path)
    drives = sorted(
        (e.time, e.microstep) for e in trace.entries if e.kind == "call" and e.name == "driver"
    )
    t = drives[3][0]
    out = str(tmp_path / "driver.mcap")
    whatif(trace, [f"driver@{t}ns=0,2"], out)
    edited = [
        e
        for e in read_trace(out).entries
        if e.kind == "call" and e.name == "driver" and e.time == t
    ]
    assert [(e.reply, e.source) for e in edited] == [([0, 2], "edit")]
    with pytest.raises(EditError, match=r"\[CALL\.\]reply@T, driver@T\)$"):
        whatif(trace, ["bogus=1"], str(tmp_path / "x.mcap"))


def test_latency_model_draws_from_the_programs_profiles(
    stop_trace: RunResult, tmp_path: Path
) -> None:
    import random

    from replaykit.llm.latency import latency_model

    trace = read_trace(stop_trace.path)
    out = str(tmp_path / "model.mcap")
    whatif(trace, ["latency-model=llama3-70b:7"], out)
    rng = random.Random(7)
    model = latency_model("llama3-70b")
    calls = sorted(
        (e for e in read_trace(out).entries if e.kind == "call" and e.name == "llm"),
        key=lambda e: (e.time, e.microstep, e.reaction, e.index),
    )
    first = [model.sample_ns(rng) for _ in range(2)]
    assert [c.duration_ns for c in calls[:2]] == first
    assert {c.source for c in calls[:2]} == {"edit"}
