"""The paper authors' LF programs (agentic-driving-coach f91efde), unmodified, on replaykit.

Fed the journal of a built-in coach run (driver script, LLM replies and latencies, on the
simulated clock both share), each program produces the same velocity and distance, the same
control tokens and the same actuation commands at every tag as replaykit's own coach; and a
live run of each with the policy backend is recorded and verifies.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys

import pytest

from replaykit.cli.main import main
from replaykit.replay.verify import verify

from .coach_support import AUTHORS_DIR, DATA, PROGRAMS, coach_run, feed, read, series

#: scenario -> (LF control port, LF actuation port) under the main reactor
LF_PORTS = {
    "stop_sign": ("adc.llm.ctrl", "adc.a.act"),
    "speed_change": ("adc.llm.dec", "adc.Agent.expInp"),
    "lane_change": ("adc.llm.dec", "adc.Agent.extInp"),
}


@pytest.mark.parametrize("scenario", list(PROGRAMS))
@pytest.mark.parametrize("latency", [None, "llama3.2-1b", "fixed:100"])
def test_same_journal_same_run(scenario: str, latency: str | None, tmp_path: object) -> None:
    base = str(tmp_path)
    coach_run(scenario, os.path.join(base, "coach.mcap"), seed=3, latency=latency)
    coach = read(os.path.join(base, "coach.mcap"))
    with contextlib.redirect_stdout(io.StringIO()):
        feed(scenario, coach, os.path.join(base, "lf.mcap"))
    lf = read(os.path.join(base, "lf.mcap"))
    main_name = lf.manifest.config["main"]
    control, act = LF_PORTS[scenario]
    velocity = series(coach, "main.car.velocity")
    assert len(velocity) == len(PROGRAMS_TICKS[scenario])
    assert series(lf, f"{main_name}.c.v") == velocity
    assert series(lf, f"{main_name}.en.s") == series(coach, "main.environment.displacement")
    assert series(lf, f"{main_name}.{control}") == series(coach, "main.coach.llm.control")
    assert series(lf, f"{main_name}.{act}") == series(coach, "main.coach.planner.act")
    assert lf.summary is not None and coach.summary is not None
    assert lf.summary.deadline_misses == coach.summary.deadline_misses
    assert verify(os.path.join(base, "lf.mcap")).identical


#: The tags of the car's velocity in a beginner run: one per scripted action.
PROGRAMS_TICKS = {"stop_sign": range(127), "speed_change": range(56), "lane_change": range(46)}


@pytest.mark.parametrize("scenario", list(PROGRAMS))
def test_policy_run_is_recorded_and_verifies(
    scenario: str, tmp_path: object, capsys: pytest.CaptureFixture[str]
) -> None:
    program = os.path.join(DATA, PROGRAMS[scenario][0])
    trace = os.path.join(str(tmp_path), "run.mcap")
    args = ["run", program, "--llm", "policy", "--timeout", "4 s", "--record", trace]
    args += ["--map-path", f"{AUTHORS_DIR}={DATA}", "--json"]
    assert main(args) == 0
    printed = capsys.readouterr()
    # With --json the summary is standard output, and the program prints to stderr.
    assert printed.out.startswith("{") and "Driver has been seated" in printed.err
    rec = read(trace)
    assert rec.summary is not None and rec.summary.complete
    calls = [e for e in rec.entries if getattr(e, "name", None) == "ollama.chat"]
    assert calls and all(e.source == "live" for e in calls)
    # The driver file was read through --map-path, and journaled whole.
    (opened,) = [e for e in rec.entries if getattr(e, "name", None) == "open"]
    assert opened.request["path"] == f"{AUTHORS_DIR}/{PROGRAMS[scenario][1]}"
    with open(os.path.join(DATA, PROGRAMS[scenario][1]), encoding="utf-8") as f:
        assert opened.reply == {"text": f.read()}
    assert main(["verify", trace, "--source", program]) == 0


def test_verify_needs_the_source(tmp_path: object) -> None:
    # In a fresh process: a program is allowed only once its file is named there.
    program = os.path.join(DATA, "StopSign.lf")
    trace = os.path.join(str(tmp_path), "run.mcap")
    run = [sys.executable, "-m", "replaykit.cli.main", "run", program, "--llm", "policy"]
    run += ["--timeout", "1 s", "--record", trace]
    assert subprocess.run(run, capture_output=True, check=False).returncode == 0
    verify_cmd = [sys.executable, "-m", "replaykit.cli.main", "verify", trace]
    bare = subprocess.run(verify_cmd, capture_output=True, text=True, check=False)
    assert bare.returncode == 2
    assert bare.stderr.endswith("name its file with --source FILE.lf\n")
    other = os.path.join(DATA, "SpeedChanging.lf")
    wrong = subprocess.run(
        [*verify_cmd, "--source", other], capture_output=True, text=True, check=False
    )
    assert wrong.returncode == 2
    assert "not the source this trace was recorded from" in wrong.stderr
    assert wrong.stderr.count("\n") == 1
    right = subprocess.run(
        [*verify_cmd, "--source", program], capture_output=True, text=True, check=False
    )
    assert right.returncode == 0, right.stderr


@pytest.mark.embedded
@pytest.mark.parametrize("scenario", list(PROGRAMS))
def test_embedded_run_is_recorded_and_verifies(scenario: str, tmp_path: object) -> None:
    pytest.importorskip("llama_cpp")
    program = os.path.join(DATA, PROGRAMS[scenario][0])
    trace = os.path.join(str(tmp_path), "run.mcap")
    args = ["run", program, "--llm", "embedded", "--timeout", "800 ms", "--record", trace]
    args += ["--map-path", f"{AUTHORS_DIR}={DATA}"]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(args) == 0
    rec = read(trace)
    calls = [e for e in rec.entries if getattr(e, "name", None) == "ollama.chat"]
    assert calls and all(e.reply["tokens"] for e in calls if not e.reply["error"])
    assert rec.manifest.backend["kind"] == "embedded"
    assert main(["verify", trace, "--source", program]) == 0
