"""Forged forensics: a trace that lies about its latencies and misses is never reported on.

Every LLM ``duration_ns`` set to 1 ms, the deadline events dropped and the summary set to 0
misses: verify names the first lie (as is, and with the digest chain and summary recomputed
by the forger), and explain, timeline, whatif, sweep, plot and info report nothing from it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.replay.explain import explain
from replaykit.replay.verify import Unverified, verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult
from tools.campaigns import retrace
from tools.campaigns.tamper import canon, rechain

MS = 1_000_000


def _forge(src: str, dst: Path, rechained: bool) -> str:
    layout = retrace.load(src)
    topics = layout.topics()
    for item in layout.items:
        if item.metadata is not None and item.metadata.name == "replaykit.summary":
            s = json.loads(item.metadata.metadata["summary"])
            s["deadline_misses"] = 0
            item.metadata = type(item.metadata)(
                name=item.metadata.name, metadata={"summary": canon(s).decode()}
            )
            continue
        kept = []
        for r in item.records:
            topic = topics.get(getattr(r, "channel_id", -1), "")
            if topic == "/events/deadline":
                continue
            if topic == "/journal/call":
                body = json.loads(r.data)
                if body["name"] == "llm":
                    r = type(r)(
                        channel_id=r.channel_id,
                        log_time=r.log_time,
                        data=canon({**body, "duration_ns": MS}),
                        publish_time=r.publish_time,
                        sequence=r.sequence,
                    )
            kept.append(r)
        item.records = kept
    if rechained:
        assert rechain(layout)
        # The forger's summary says what the forged records say: no misses.
        assert (
            json.loads(
                next(
                    it.metadata.metadata["summary"]
                    for it in layout.items
                    if it.metadata is not None and it.metadata.name == "replaykit.summary"
                )
            )["deadline_misses"]
            == 0
        )
    retrace.write(layout, str(dst))
    return str(dst)


@pytest.mark.parametrize("rechained", [False, True], ids=["as-is", "re-chained"])
def test_forged_forensics_are_refused(
    stop_trace: RunResult,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    rechained: bool,
) -> None:
    truth = explain(read_trace(stop_trace.path)).summary()
    assert truth["misses"] == stop_trace.summary.deadline_misses > 0
    assert truth["latency_ns"]["p50"] > 100 * MS

    path = _forge(stop_trace.path, tmp_path / "forged.mcap", rechained)
    report = verify(path)
    assert not report.identical
    d = report.divergence
    assert d is not None
    # The first forged call's 1 ms is not what the simulated clock read after it (as is,
    # the digest chain would break at that tag's end too; re-chained, only the replay tells).
    first = next(
        e for e in read_trace(stop_trace.path).entries if e.kind == "call" and e.name == "llm"
    )
    # The coach reports each call's duration as its latency output (one latency per call),
    # so the forged duration shows at the first call as that output, or as the journal's
    # clock read after it.
    assert d.kind in ("journal", "output") and d.tag == (first.time, first.microstep)
    assert d.message.startswith(
        ("clock read (check_deadline) is not the simulated clock's", "main.coach.llm.latency")
    )
    assert main(["verify", path]) == 1
    capsys.readouterr()

    with pytest.raises(Unverified, match="explain reports only on traces that verify"):
        explain(read_trace(path))
    for argv in (
        ["explain", path],
        ["explain", path, "--json"],
        ["timeline", path, "--around", "2s"],
        ["whatif", path, "--set", "latency-scale=2", "-o", str(tmp_path / "w.mcap")],
        ["sweep", path, "--latency-scale", "1..2", "--save", str(tmp_path / "sw")],
        ["plot", path, "-o", str(tmp_path / "fig.png")],
    ):
        assert main(argv) == 1, argv
        captured = capsys.readouterr()
        assert "does not verify" in captured.err, argv
        # Nothing reported: no miss count, no latency, no figure, no what-if trace.
        assert "1 ms" not in captured.out and "misses" not in captured.out, argv
    assert not (tmp_path / "w.mcap").exists() and not (tmp_path / "fig.png").exists()

    assert main(["info", path, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["verified"] is False
    assert info["verification"].startswith("diverges at tag")
    assert info["deadline_misses"] is None and info["final_digest"] is None
    assert main(["info", path]) == 0
    out = capsys.readouterr().out
    assert "NO: diverges at tag" in out and "deadline misses" not in out


def test_info_of_a_verified_trace(
    stop_trace: RunResult, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", stop_trace.path, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["verified"] is True and info["verification"] == "identical"
    assert info["deadline_misses"] == stop_trace.summary.deadline_misses
    assert info["final_digest"] == stop_trace.summary.final_digest
    assert main(["info", stop_trace.path, "--no-verify", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["verified"] is None and info["deadline_misses"] is None
