"""``replay import lf-log`` on the paper authors' nine logged runs (``tests/data/``).

Each log becomes a trace whose journal is the log's: every [LLM] call at its tag with its
reply and latency, every printed physical time as a clock reading. The coach then runs on
it and must reproduce every printed distance and speed (to the printed digit), every call
and every [DEADLINE] at the same tag; and the trace must verify.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.coach import load_scenario
from replaykit.importers.lflog import parse_log, read_driver, run_config, simulate
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace

DATA = Path(__file__).resolve().parents[1] / "data" / "agentic-driving-coach"
LOGS = DATA / "89106a6" / "logs"

#: How each run was made (scenario, driver file, model), from the data's runs.toml.
RUNS = {Path(r["log"]).stem: r for r in tomllib.loads((DATA / "runs.toml").read_text())["run"]}
# What each log holds: blocks, [LLM] lines, [DEADLINE] lines; and the clock readings it does
# not print (inferred as the last reading plus the latency since; raised to the next printed
# time where the log shows that the handler ran silently).
EXPECTED = {
    "stop_sign_novice_1b": (55, 51, 4, 131, 0),
    "stop_sign_novice_8b": (55, 50, 5, 124, 0),
    "stop_sign_novice_70b": (31, 26, 5, 124, 0),
    "stop_sign_intermediate_8b": (51, 46, 5, 98, 0),
    "stop_sign_intermediate_70b": (26, 21, 5, 96, 1),
    "speed_change_novice_8b": (40, 34, 6, 51, 0),
    "speed_change_novice_70b": (23, 18, 5, 52, 0),
    "lane_change_novice_8b": (27, 20, 7, 38, 0),
    "lane_change_novice_70b": (27, 20, 7, 39, 0),
}


def _import(
    capsys: pytest.CaptureFixture[str], log: str | Path, *args: str
) -> tuple[int, dict, list[str]]:
    """Exit code, the --json report (empty if none) and the stderr lines."""
    code = main(["import", "lf-log", str(log), *args, "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if out else {}, err.strip().splitlines()


def test_the_nine_runs_are_the_data() -> None:
    assert sorted(RUNS) == sorted(EXPECTED)
    assert sorted(p.stem for p in LOGS.glob("*.log")) == sorted(EXPECTED)


@pytest.mark.parametrize("log", sorted(EXPECTED))
def test_every_logged_value_is_reproduced_and_the_trace_verifies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], log: str
) -> None:
    run = RUNS[log]
    blocks, calls, deadlines, inferred, raised = EXPECTED[log]
    out = tmp_path / f"{log}.mcap"
    code, rep, _ = _import(
        capsys,
        DATA / run["log"],
        "--scenario",
        run["scenario"],
        "--driver",
        str(DATA / run["driver"]),
        "--model",
        run["model"],
        "-o",
        str(out),
    )
    assert code == 0, rep
    assert rep["mismatches"] == [] and rep["reproduced"]
    assert (rep["worst_distance_delta"], rep["worst_speed_delta"]) == (0.0, 0.0)
    assert (rep["blocks"], rep["calls_logged"], rep["calls_matched"]) == (blocks, calls, calls)
    assert (rep["deadlines_logged"], rep["deadlines_matched"]) == (deadlines, deadlines)
    assert rep["clock_readings_from_log"] == blocks
    assert (rep["clock_readings_inferred"], rep["clock_readings_raised"]) == (inferred, raised)
    report = verify(str(out))
    assert report.identical, report.to_json()
    trace = read_trace(str(out))
    m = trace.manifest
    assert m.clock == "real" and m.backend == {"kind": "script", "name": "lf-log"}
    assert m.origin is not None and m.origin["log"] == f"{log}.log"
    # The journal is the log's: one call per [LLM] line, one scripted reading per block.
    llm_calls = [e for e in trace.entries if e.kind == "call" and e.name == "llm"]
    assert len(llm_calls) == calls
    assert {e.source for e in llm_calls} == {"model:lf-log"}
    logged = parse_log(str(LOGS / f"{log}.log"))
    first = next(r for r in logged.reactions if r.llm is not None)
    assert (llm_calls[0].time, llm_calls[0].duration_ns) == (first.tag_ns, first.llm.latency_ns)  # type: ignore[union-attr]


def test_the_shipped_1b_profile_is_the_drivers_file_of_2857613(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    profile = load_scenario("stop_sign").driver("beginner_1b")
    assert profile.actions == read_driver(str(DATA / RUNS["stop_sign_novice_1b"]["driver"]), False)
    assert len(profile.actions) == 135
    code, rep, err = _import(
        capsys,
        LOGS / "stop_sign_novice_1b.log",
        "--scenario",
        "stop_sign",
        "--driver",
        "beginner_1b",
        "--model",
        "llama3.2-1b",
        "-o",
        str(tmp_path / "1b.mcap"),
    )
    assert code == 0 and rep["reproduced"], rep
    # The 127-tick beginner of 89106a6 is not what the 1B run drove.
    code, rep, err = _import(
        capsys,
        LOGS / "stop_sign_novice_1b.log",
        "--scenario",
        "stop_sign",
        "--driver",
        "beginner",
        "--model",
        "llama3.2-1b",
        "-o",
        str(tmp_path / "wrong.mcap"),
    )
    assert code == 1 and rep == {}
    assert len(err) == 1 and "the program cannot follow the log" in err[0], err


def test_a_changed_printed_value_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (LOGS / "stop_sign_novice_8b.log").read_text()
    assert text.count("[Relative DISTANCE]: 73.36\n") == 1
    forged = tmp_path / "forged.log"
    forged.write_text(text.replace("[Relative DISTANCE]: 73.36\n", "[Relative DISTANCE]: 73.37\n"))
    line = text[: text.index("[Relative DISTANCE]: 73.36")].count("\n")  # the block's header
    code, rep, err = _import(
        capsys,
        forged,
        "--scenario",
        "stop_sign",
        "--driver",
        "beginner",
        "-o",
        str(tmp_path / "forged.mcap"),
    )
    assert code == 1
    assert rep["mismatches"] == [f"line {line}: distance at 2.7 s is 73.36, the log says 73.37"]
    assert rep["worst_distance_delta"] == 0.01
    assert len(err) == 1 and "the run differs from the log" in err[0]
    # The trace is written all the same, and is a valid trace of what replaykit ran.
    assert verify(str(tmp_path / "forged.mcap")).identical


def test_a_wrong_model_misplaces_the_deadlines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The 8B run under the 1B deadline (186 ms instead of 250 ms).
    code, rep, err = _import(
        capsys,
        LOGS / "stop_sign_novice_8b.log",
        "--scenario",
        "stop_sign",
        "--driver",
        "beginner",
        "--model",
        "llama3.2-1b",
        "-o",
        str(tmp_path / "x.mcap"),
    )
    assert code == 1 and rep == {}
    assert len(err) == 1 and "the program cannot follow the log" in err[0], err


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("", "no LLMInference blocks"),
        ("[LLM] 12.0 ms -> NONE | \n", "bad.log:1: [LLM] line without its block"),
        (
            "#################LoggingforReference###############################\n"
            "[speed]: 1.00\nlogical 500.0\nphysical 501.0\n",
            "bad.log:1: block without Relative DISTANCE",
        ),
        ("\xff\xfe", "not UTF-8 text"),
    ],
)
def test_a_log_not_in_the_format_is_unusable_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, problem: str
) -> None:
    bad = tmp_path / "bad.log"
    bad.write_bytes(content.encode("latin-1") if content.startswith("\xff") else content.encode())
    code = main(
        ["import", "lf-log", str(bad), "--scenario", "stop_sign", "--driver", "beginner",
         "-o", str(tmp_path / "bad.mcap")]
    )  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and problem in err[0], err
    assert not (tmp_path / "bad.mcap").exists()


def test_missing_files_are_unusable_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = str(LOGS / "stop_sign_novice_8b.log")
    for args in (
        [str(tmp_path / "none.log"), "--driver", "beginner"],
        [log, "--driver", str(tmp_path / "none.txt")],
    ):
        code = main(["import", "lf-log", *args, "--scenario", "stop_sign", "-o", "x.mcap"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "cannot read" in err[0], err


def test_no_per_call_constant_fits_every_run() -> None:
    # The simulated clock charges time only to calls; the authors' runtime spends its own
    # time between them. A constant added to every latency can stand in for it in one run,
    # not in all: the 1B run needs at most 0.60 ms, the intermediate 8B run exactly 0.89 ms
    # (tools/clock_constant.py prints every run's window).
    def fits(log: str, overhead_us: int) -> bool:
        run = RUNS[log]
        cfg = run_config(run["scenario"], str(DATA / run["driver"]), run["model"])
        return simulate(parse_log(str(DATA / run["log"])), cfg, overhead_us * 1000).reproduced

    one_b, inter_8b = "stop_sign_novice_1b", "stop_sign_intermediate_8b"
    assert [fits(one_b, us) for us in (400, 410, 600, 610)] == [False, True, True, False]
    assert [fits(inter_8b, us) for us in (600, 880, 890, 900)] == [False, False, True, False]
