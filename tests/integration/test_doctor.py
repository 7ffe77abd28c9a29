"""``replay doctor``: a trace's structure checked without replaying, and ``replay info`` on
an MCAP file that is not a trace."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.trace.doctor import doctor
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult
from tests.support.mcaptools import rewrite, ros2_bag

ROOT = Path(__file__).resolve().parents[2]
TRACES = sorted((ROOT / "traces").rglob("*.mcap"))


def _json(capsys: pytest.CaptureFixture[str], argv: list[str], code: int) -> Any:
    assert main(argv) == code
    return json.loads(capsys.readouterr().out)


def test_every_golden_and_regression_trace_is_healthy(capsys: pytest.CaptureFixture[str]) -> None:
    assert len(TRACES) >= 14
    reports = _json(capsys, ["doctor", "--json", *map(str, TRACES)], 0)
    for path, report in zip(TRACES, reports, strict=True):
        summary = read_trace(str(path)).summary
        assert summary is not None
        assert report["ok"] and report["complete"], report
        assert report["errors"] == [] and report["warnings"] == []
        assert (report["tags"], report["outputs"], report["entries"]) == (
            summary.tags,
            summary.outputs,
            summary.entries,
        )
        assert report["final_digest"] == summary.final_digest


def test_a_truncated_trace_is_found_cut_at_its_last_complete_tag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    golden = ROOT / "traces" / "stop_sign-policy-beginner.mcap"
    data = golden.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    report = _json(capsys, ["doctor", "--json", str(cut)], 1)
    assert not report["ok"] and not report["complete"]
    assert report["errors"] == [
        f"the record stream breaks after {report['messages']} messages: trace is cut short "
        "(truncated record)",
        "no summary: the recording did not finish (`replay recover` salvages what it holds)",
    ]
    # the tags it counted are the tags recovery finds complete
    salvaged = read_trace(str(cut), tolerate_truncation=True)
    assert 0 < report["tags"] == len(salvaged.digests)
    assert report["final_digest"] == salvaged.final_digest
    (warning,) = report["warnings"]
    assert warning.startswith("the trace is cut short after tag (") and "replay recover" in warning
    # and in words: one line on stderr says what is wrong
    assert main(["doctor", str(cut)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"replay: {cut}: {report['errors'][0]}"]


def test_an_edited_output_breaks_the_chain_at_its_tag(
    oracle_trace: RunResult, tmp_path: Path
) -> None:
    edited = tmp_path / "edited.mcap"

    def bump(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
        if topic == "/port/main.sensor.reading" and msg["value"] == 3:
            return {**msg, "value": 4}
        return msg

    assert rewrite(oracle_trace.path, str(edited), bump) == 1
    recorded = next(d for d in read_trace(oracle_trace.path).digests if d.time == 200_000_000)
    d = doctor(str(edited))
    # that tag only: the later tags are judged from the recorded digest on
    assert [i.message for i in d.issues] == [
        f"tag (200 ms, 0): its records do not chain to the recorded digest "
        f"{recorded.digest[:16]} (a record, an earlier tag or the manifest was altered)"
    ]
    assert not d.ok


def test_a_summary_that_lies_about_its_counts(oracle_trace: RunResult, tmp_path: Path) -> None:
    lying = tmp_path / "lying.mcap"

    def more_outputs(name: str, md: dict[str, str]) -> dict[str, str]:
        if name == "replaykit.summary":
            summary = json.loads(md["summary"])
            summary["outputs"] += 1
            return {"summary": json.dumps(summary)}
        return md

    rewrite(oracle_trace.path, str(lying), meta=more_outputs)
    d = doctor(str(lying))
    outputs = oracle_trace.summary.outputs
    assert [i.message for i in d.issues if i.severity == "error"] == [
        f"the summary's outputs is {outputs + 1}, the records give {outputs}"
    ]


def test_journal_keys_with_a_gap(oracle_trace: RunResult, tmp_path: Path) -> None:
    gap = tmp_path / "gap.mcap"
    first: list[int] = []

    def reindex(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
        if topic.startswith("/journal/") and msg.get("index") == 0 and not first:
            first.append(msg["time"])
            return {**msg, "index": 1}
        return msg

    rewrite(oracle_trace.path, str(gap), reindex)
    errors = [i.message for i in doctor(str(gap)).issues if i.severity == "error"]
    # the first entry of the first reaction now shares index 1 with the second; and as the
    # digest chain covers the inputs (format 2), the edited entry breaks its tag's digest
    recorded = read_trace(oracle_trace.path).digests[0].digest
    assert errors == [
        "journal entries of main.controller.decide at tag (0 s, 0) have indexes [1, 1, 2], "
        "not from 0 up",
        f"tag (0 s, 0): its records do not chain to the recorded digest {recorded[:16]} "
        "(a record, an earlier tag or the manifest was altered)",
    ]


def test_doctor_refuses_what_is_no_trace(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag.mcap"
    ros2_bag(str(bag))
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 64)
    assert main(["doctor", str(bag)]) == 2
    assert capsys.readouterr().err == (
        f"replay: error: {bag}: an MCAP file of profile 'ros2', not a replaykit trace "
        "(`replay info` shows what it holds)\n"
    )
    assert main(["doctor", str(junk), str(tmp_path / "missing.mcap")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"replay: error: {junk}: not an MCAP file (wrong magic bytes)",
        f"replay: error: {tmp_path / 'missing.mcap'}: no such file",
    ]


def test_info_on_a_ros2_bag_prints_what_mcap_info_would(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag.mcap"
    ros2_bag(str(bag), messages=5, period_ns=100_000_000)
    assert main(["info", str(bag)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[:6] == [
        "library:  rosbag2 (test)",
        "profile:  ros2",
        "messages: 5",
        "duration: 400ms",
        "start:    2023-11-14T22:13:20Z (1700000000.000000000)",
        "end:      2023-11-14T22:13:20.4Z (1700000000.400000000)",
    ]
    assert lines[6] == "compression:"
    assert lines[7].startswith("\tzstd: [1/1 chunks] [")
    assert lines[8:] == [
        "channels:",
        '\t(1) /chatter 5 msgs (12.50 Hz) {"offered_qos_profiles":""}  : '
        "std_msgs/msg/String [ros2msg]",
        "attachments: 0",
        "metadata: 0",
    ]
    data = _json(capsys, ["info", "--json", str(bag)], 0)
    assert (data["profile"], data["messages"], data["duration_ns"]) == ("ros2", 5, 400_000_000)
    assert [(c["topic"], c["messages"], c["schema"]) for c in data["channels"]] == [
        ("/chatter", 5, "std_msgs/msg/String")
    ]


def test_info_still_refuses_a_broken_trace(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not mcap")
    cut = tmp_path / "cut.mcap"
    data = (ROOT / "traces" / "stop_sign-policy-beginner.mcap").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert main(["info", str(junk)]) == 2
    assert main(["info", str(cut)]) == 2  # a replaykit trace, cut: not mcap info's business
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"replay: error: {junk}: not an MCAP file (wrong magic bytes)"
    assert err[1].startswith(f"replay: error: {cut}: trace is cut short")
