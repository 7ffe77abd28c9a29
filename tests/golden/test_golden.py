"""The golden traces: all present, all verify, and a live embedded run verifies too."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from replaykit.trace.reader import read_trace

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = sorted((ROOT / "traces").glob("*.mcap"))
SCENARIOS = ("stop_sign", "speed_change", "lane_change")


def test_every_golden_trace_is_there() -> None:
    names = {p.name for p in GOLDEN}
    expected = {
        f"{s}-policy-{d}.mcap" for s in SCENARIOS for d in ("beginner", "intermediate", "advanced")
    }
    expected |= {f"{s}-embedded-beginner.mcap" for s in SCENARIOS}
    assert names == expected
    assert len(GOLDEN) == 12


def test_replay_verify_all_from_the_shell() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", "verify", "--json", *map(str, GOLDEN)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    reports = json.loads(r.stdout)
    assert len(reports) == 12 and all(rep["identical"] for rep in reports)
    # Recorded by this source: no "the program's source differs" warning. A change to the
    # coach's code regenerates them (tools/make_golden.py), so they stay its proof.
    assert [rep["path"] for rep in reports if rep["source_changed"]] == []
    assert r.stderr == ""


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_manifest_names_backend_and_scenario(path: Path) -> None:
    m = read_trace(str(path)).manifest
    scenario, llm, driver = path.stem.split("-")
    assert m.program.id == "replaykit.coach.program:build_program"
    assert m.config["scenario"]["name"] == scenario
    assert m.config["driver"] == driver
    assert m.backend["kind"] == llm
    assert m.clock == "simulated"


def test_live_embedded_run_records_and_verifies(tmp_path: Path) -> None:
    """The Quickstart's main job: a live stop-sign run with the real embedded LLM."""
    out = tmp_path / "live.mcap"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "replaykit.cli.main",
            "run",
            "stop_sign",
            "-o",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["outcome"]["llm_calls"] >= 1
    trace = read_trace(str(out))
    calls = [e for e in trace.entries if e.kind == "call" and e.name == "llm"]
    assert calls and all(c.source == "live" for c in calls)
    assert trace.manifest.backend["kind"] == "embedded"
    v = subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", "verify", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert v.returncode == 0, v.stdout + v.stderr
    assert "identical" in v.stdout
