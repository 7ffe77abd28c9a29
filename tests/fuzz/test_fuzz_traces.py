"""Saved and recorded traces: recheck semantics, ``replay shrink``, jitter, the CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.coach import PROGRAM_ID, load_scenario
from replaykit.coach.registration import config
from replaykit.fuzz.campaign import check
from replaykit.fuzz.case import Answer, FuzzCase
from replaykit.fuzz.jitter import JitterBoundary
from replaykit.fuzz.recheck import recheck
from replaykit.fuzz.shrink_trace import save_shrunk, shrink_trace
from replaykit.fuzz.target import coach_target, run_case, save_run
from replaykit.journal.boundary import JournalBoundary, ModelSource, ReplaySource
from replaykit.llm.protocol import ChatRequest, Reply
from replaykit.reactor import MSEC, Environment, Reactor, SimulatedClock
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recorder import MemoryRecorder
from replaykit.trace.recording import record

pytestmark = pytest.mark.fast
MS = 1_000_000
SAFETY_NONE_AT_CONDITION = (
    "at 6.7 s (s = 24.22 m, v = 12.11 m/s) no actuation reached the car within 300 ms"
)


def _saved(tmp_path: Path, case: FuzzCase, prop: str, message: str) -> str:
    target = coach_target("stop_sign", "beginner")
    run, _ = check(target, case, (prop,))
    path = str(tmp_path / "t.mcap")
    save_run(
        run,
        path,
        {
            "property": prop,
            "message": message,
            "case": case.to_json(),
            "target": target.to_json(),
            "seed": 0,
            "run": 0,
        },
    )
    return path


def test_recheck_passes_while_the_failure_reproduces_and_fails_when_it_changes(
    tmp_path: Path,
) -> None:
    # Every LLM call answers NONE on time: nobody ever actuates.
    case = FuzzCase(tuple(Answer(150 * MS, "text", "NONE|") for _ in range(140)), 150 * MS)
    _, failures = check(coach_target("stop_sign", "beginner"), case, ("safety",))
    ((name, message),) = failures
    assert name == "safety" and message.startswith(SAFETY_NONE_AT_CONDITION)
    assert recheck(read_trace(_saved(tmp_path, case, "safety", message))) is None
    changed = recheck(read_trace(_saved(tmp_path, case, "safety", "an older message")))
    assert (
        changed
        == f"property safety fails differently: recorded 'an older message', now {message!r}"
    )
    fixed = recheck(read_trace(_saved(tmp_path, FuzzCase((), 150 * MS), "safety", message)))
    assert fixed is not None and fixed.startswith("property safety now holds")


class NoneBackend:
    """A live backend that always answers NONE in 150 ms (a useless coach)."""

    kind = "scripted"

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind}

    def complete(self, request: ChatRequest) -> Reply:
        return Reply("NONE|", (), 150 * MS)

    def close(self) -> None:
        pass


def test_replay_shrink_keeps_only_the_calls_that_matter(tmp_path: Path) -> None:
    live = str(tmp_path / "live.mcap")
    record(
        PROGRAM_ID,
        config(load_scenario("stop_sign"), "beginner"),
        live,
        live=NoneBackend(),
        backend={"kind": "scripted"},
    )
    trace = read_trace(live)
    result = shrink_trace(trace, "safety", max_runs=200)
    assert result.message.startswith(SAFETY_NONE_AT_CONDITION)
    # 57 recorded calls; 55 of them softened to the policy's reply at the median latency.
    assert (result.kept, result.calls) == ([43, 45], 57)
    out = str(tmp_path / "min.mcap")
    save_shrunk(trace, "safety", result, out)
    small = read_trace(out)
    assert small.manifest.edits is not None and small.manifest.origin is not None
    assert small.manifest.origin["trace"] == live
    assert verify(out).identical
    assert recheck(small) is None
    assert (
        main(["shrink", live, "--property", "safety", "-o", str(tmp_path / "cli.mcap"), "--json"])
        == 1  # the property fails (the minimal trace is saved)
    )


class Button(Reactor):
    """A timer presses a physical button every 100 ms; the press is logged with its tag."""

    def __init__(self) -> None:
        super().__init__("main")
        self.t = self.timer("t", 0, 100 * MSEC)
        self.press = self.physical_action("press", min_delay=1 * MSEC)
        self.seen = self.output("seen")
        self.reaction(lambda: self.press.schedule(0, "p"), triggers=[self.t], effects=[self.press])
        self.reaction(
            lambda: self.seen.set(self.tag.time), triggers=[self.press], effects=[self.seen]
        )


def test_physical_jitter_moves_tags_and_replays_without_a_model() -> None:
    rec = MemoryRecorder()
    env = Environment(
        Button(),
        timeout=300 * MSEC,
        clock=SimulatedClock(),
        boundary=JitterBoundary(
            ModelSource(lambda k, n, r: (None, 0)), [5 * MS, 0, 20 * MS], sink=rec.entry
        ),
        observer=rec,
    )
    env.run()
    presses = [e["time"] for e in rec.journal() if e["kind"] == "physical"]
    assert presses == [6 * MS, 101 * MS, 221 * MS]
    again = MemoryRecorder()
    Environment(
        Button(),
        timeout=300 * MSEC,
        clock=SimulatedClock(),
        # Format 2 chains the inputs into the digests: the replay re-records them too.
        boundary=JournalBoundary(ReplaySource(rec.journal()), sink=again.entry),
        observer=again,
    ).run()
    assert again.final_digest == rec.final_digest


def test_fuzz_cli_saves_and_reproduces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "fuzz",
            "stop_sign",
            "--runs",
            "4",
            "--seed",
            "0",
            "--deadline",
            "100ms",
            "--property",
            "timeliness",
            "--max-calls",
            "8",
            "--shrink-runs",
            "30",
            "-o",
            str(tmp_path),
            "--json",
        ]
    )
    assert code == 1
    data = json.loads(capsys.readouterr().out)
    assert data["counts"] == {"timeliness": 3} and data["runs"] == 4
    (f,) = data["failures"]
    assert main(["verify", f["trace"]]) == 0
    capsys.readouterr()
    assert main(["fuzz", "--reproduce", f["trace"], "--json"]) == 1
    again = json.loads(capsys.readouterr().out)
    assert (again["reproduces"], again["same_message"], again["verify_identical"]) == (
        True,
        True,
        True,
    )


def test_fuzz_cli_rejects_unknown_properties(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fuzz", "stop_sign", "--property", "nope"]) == 2
    assert "unknown property 'nope'" in capsys.readouterr().err


def test_a_fuzzed_run_is_an_ordinary_journal(tmp_path: Path) -> None:
    case = FuzzCase(
        (Answer(300 * MS, "text", "actuate|\ufffd\ufffd"), Answer(2128 * MS, "error", "timeout")),
        198_600_000,
    )
    run = run_case(coach_target("stop_sign", "beginner"), case)
    assert run.error is None and run.model.llm_calls == RUN_LLM_CALLS
    path = str(tmp_path / "f.mcap")
    save_run(run, path, {"property": "robustness"})
    assert verify(path).identical


RUN_LLM_CALLS = 55
