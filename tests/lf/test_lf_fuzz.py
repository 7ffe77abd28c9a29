"""``replay fuzz TRACE``: fuzzing the program of a verified trace (the authors' StopSign.lf,
named with ``--source``, and a built-in coach trace), reduced to a few runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.trace.reader import read_trace

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "lf", "agentic-driving-coach")
SRC = os.path.normpath(os.path.join(DATA, "src"))
PROGRAM = os.path.join(SRC, "StopSign.lf")
SOURCE = ["--source", PROGRAM]
COACH = os.path.join(
    os.path.dirname(__file__), "..", "..", "traces", "stop_sign-policy-beginner.mcap"
)
TIMEOUT = (
    "the run raised LFReactionError: {}:34: reaction StopSign.adc.llm.reaction_1 at tag "
    "(500 ms, 0) raised ResponseError: timeout"
)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A 3 s policy-backed run of StopSign.lf."""
    path = str(tmp_path_factory.mktemp("lffuzz") / "base.mcap")
    mapping = f"/home/asurite.ad.asu.edu/dprahlad/agentic-driving-coach/src={SRC}"
    args = ["run", PROGRAM, "--llm", "policy", "--seed", "1", "--timeout", "3 s"]
    assert main([*args, "--map-path", mapping, "-o", path]) == 0
    return path


def _fuzz(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    """A campaign in this process; its failures go where ``-o`` says (the tests give a
    temporary folder: the default, traces/runs/fuzz, is the user's)."""
    assert "-o" in args
    capsys.readouterr()
    code = main(["fuzz", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "replaykit.cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


def _stable(report: dict[str, Any]) -> dict[str, Any]:
    """The report without what may differ between identical campaigns (time, file names)."""
    failures = [{k: v for k, v in f.items() if k != "trace"} for f in report["failures"]]
    return {**{k: v for k, v in report.items() if k != "wall_seconds"}, "failures": failures}


def test_fuzz_an_lf_trace_shrinks_saves_and_reproduces(
    base: str, tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "out")
    args = [base, *SOURCE, "--runs", "6", "--seed", "3"]
    code, report = _fuzz(capsys, *args, "-o", out)
    # The authors' LLM reaction does not catch ollama's ResponseError: a timeout reply
    # ends the run (robustness); what is journaled still replays identically.
    assert code == 1
    assert report["runs"] == 6 and report["seed"] == 3
    assert report["counts"] == {"determinism-memory": 0, "robustness": 3}
    [failure] = report["failures"]
    assert failure["property"] == "robustness"
    assert failure["runs_failing"] == [2, 3, 5]
    assert failure["shrunk"] is True
    assert failure["shrunk_message"] == TIMEOUT.format(os.path.abspath(PROGRAM))
    # Shrunk to one answer: the timeout error at the model's median latency.
    assert failure["case"]["llm"] == [[198_600_000, "error", "timeout"]]
    assert failure["case"]["clock_ns"] == [] and failure["case"]["driver"] is None
    saved = failure["trace"]
    assert saved == os.path.join(out, "StopSign-robustness-seed3-run2.mcap")
    trace = read_trace(saved)
    assert trace.manifest.program.id == read_trace(base).manifest.program.id
    # No path to open and no recorded answers in the saved case's target: the journal has them.
    assert set(trace.manifest.fuzz["target"]) == {
        "program_id",
        "config",
        "latency",
        "clock_overhead_ns",
        "clock_readings",
    }
    capsys.readouterr()
    assert main(["verify", saved, *SOURCE]) == 0
    assert main(["fuzz", "--reproduce", saved, *SOURCE]) == 1
    assert "property robustness still fails: " + TIMEOUT.format(
        os.path.abspath(PROGRAM)
    ) in " ".join(capsys.readouterr().out.split())
    # In a fresh process (a program is allowed only once its file is named there): without
    # the program's file nothing runs.
    bare = _replay("fuzz", "--reproduce", saved)
    assert bare.returncode == 2
    assert bare.stderr.endswith("name its file with --source FILE.lf\n")

    # The same seed, the same campaign (every verdict and digest).
    again, report2 = _fuzz(capsys, *args, "-o", str(tmp_path / "again"))
    assert again == 1 and _stable(report2) == _stable(report)
    _, report3 = _fuzz(capsys, base, *SOURCE, "--runs", "6", "--seed", "4", "-o", out + "4")
    assert report3["digests"] != report["digests"]

    # Worker processes load the program from the same --source file (spawned, they inherit
    # nothing), and the campaign is the same whatever the workers.
    two = _replay("fuzz", *args, "-o", out + "2", "--workers", "2", "--json")
    assert two.returncode == 1
    parallel = json.loads(two.stdout)
    assert parallel["workers"] == "2"
    assert {**_stable(parallel), "workers": "1"} == _stable(report)
    bare = _replay("fuzz", base, "--runs", "2", "-o", out)
    assert bare.returncode == 2
    assert bare.stderr.endswith("name its file with --source FILE.lf\n")


def test_clock_overhead_changes_the_runs_and_they_still_replay(
    base: str, tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [base, *SOURCE, "--runs", "4", "--seed", "5", "--property", "determinism-memory"]
    args += ["-o", str(tmp_path)]
    code, plain = _fuzz(capsys, *args)
    assert code == 0 and plain["counts"] == {"determinism-memory": 0}
    code, late = _fuzz(capsys, *args, "--clock-overhead", "5 ms")
    # Each run's journal (readings up to 5 ms later) replays identically in memory.
    assert code == 0 and late["counts"] == {"determinism-memory": 0}
    assert late["digests"] != plain["digests"]


def test_fuzz_a_builtin_coach_trace(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    code, report = _fuzz(
        capsys,
        COACH,
        "--runs",
        "2",
        "--seed",
        "1",
        "--property",
        "robustness",
        "--property",
        "safety",
        "-o",
        str(tmp_path),
    )
    assert code == 0
    assert report["runs"] == 2 and report["counts"] == {"robustness": 0, "safety": 0}
    assert len(set(report["digests"])) == 2


def test_fuzz_refuses_unverified_traces_and_scenario_options(
    base: str, tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    tampered = str(tmp_path / "t.mcap")
    edit = ["--topic", "/port/StopSign.c.v", "--at", "0.5 s", "--value", "99"]
    assert main(["tamper", base, "-o", tampered, *edit, *SOURCE]) == 0
    capsys.readouterr()
    assert main(["fuzz", tampered, *SOURCE, "--runs", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not verify" in err and "StopSign.c.v differs" in err
    for option in (["--driver", "expert"], ["--model", "llama3-8b"], ["--no-driver"]):
        assert main(["fuzz", base, *SOURCE, *option]) == 2
        err = capsys.readouterr().err
        why = "describes a scenario's coach; a trace's program is fuzzed"
        assert err == f"replay: error: {option[0]} {why}\n"
    assert main(["fuzz", "stop_sign", "--clock-overhead", "1 ms"]) == 2
    assert "--clock-overhead applies to fuzzing a trace" in capsys.readouterr().err
    assert main(["fuzz", PROGRAM]) == 2
    assert "fuzz an LF program from a trace of it" in capsys.readouterr().err
