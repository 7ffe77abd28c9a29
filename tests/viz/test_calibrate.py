"""``replay calibrate``: exact statistics, a deterministic sweep, a trace that verifies."""

from __future__ import annotations

import json
import math
import random
import statistics
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from replaykit.cli.main import main
from replaykit.coach.calibrate import PROGRAM_ID, latency_stats, states, velocity_range
from replaykit.coach.scenario import load_scenario
from replaykit.replay.verify import verify


def _journal_calls(path: Path) -> list[dict[str, Any]]:
    """The /journal/call messages, read with the mcap library alone (not replaykit)."""
    with path.open("rb") as f:
        return [
            json.loads(message.data)
            for _, channel, message in make_reader(f).iter_messages(topics=["/journal/call"])
        ]


def _calibrate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], *args: str
) -> tuple[Path, dict[str, Any]]:
    path = tmp_path / "cal.mcap"
    capsys.readouterr()
    assert main(["calibrate", "-o", str(path), "--json", *args]) == 0
    return path, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("scenario", ["stop_sign", "lane_change"])
def test_policy_stats_equal_an_independent_computation(
    scenario: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, data = _calibrate(
        tmp_path, capsys, "--llm", "policy", "--runs", "57", "--scenario", scenario
    )
    calls = _journal_calls(path)
    assert len(calls) == 57
    lat = [c["duration_ns"] for c in calls]
    assert lat == [c["reply"]["latency_ns"] for c in calls]
    got = data["latency_ns"]
    assert got["calls"] == 57 and got["errors"] == 0
    assert got["min"] == min(lat)
    assert got["max"] == max(lat)
    assert got["median"] == statistics.median(lat)
    assert got["p99"] == statistics.quantiles(lat, n=100, method="inclusive")[98]
    assert got["deciles"][1:-1] == statistics.quantiles(lat, n=10, method="inclusive")
    assert got["mean"] == statistics.fmean(lat)
    assert got["suggested_deadline_ns"] == math.ceil(max(lat) / 1e6) * 1_000_000
    assert data["trace"] == str(path)


def test_policy_300_runs_recovers_the_papers_deadline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The policy's latency model is the measured llama3-8b distribution (max 249.3 ms);
    # the worst of 300 draws rounds up to the paper's 250 ms deadline.
    _, data = _calibrate(tmp_path, capsys, "--llm", "policy", "--runs", "300")
    lat = data["latency_ns"]
    assert 240 < lat["ms"]["max"] <= 249.3
    assert lat["ms"]["suggested_deadline"] == 250.0
    assert lat["ms"]["min"] >= 129.1 and 180 < lat["ms"]["median"] < 215


def test_calibration_trace_verifies(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, data = _calibrate(
        tmp_path, capsys, "--llm", "policy", "--runs", "20", "--scenario", "speed_change"
    )
    report = verify(str(path))
    assert report.identical and report.final_digest == data["final_digest"]
    assert main(["verify", str(path)]) == 0
    capsys.readouterr()
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["manifest"]["program"]["id"] == PROGRAM_ID
    assert info["channels"]["/journal/call"] == 20 and info["deadline_misses"] == 0


def test_sweep_is_a_deterministic_grid() -> None:
    sc = load_scenario("stop_sign")
    grid = states(sc, 300)
    assert grid == states(sc, 300) and len(grid) == 300
    assert grid[0][0] == 100.0 and grid[-1][0] == 0.0
    rds = [s[0] for s in grid]
    assert rds == sorted(rds, reverse=True)
    lo, hi = velocity_range(sc)
    assert (lo, hi) == (0.0, 14.0)
    assert {s[1] for s in grid} == {round(lo + (hi - lo) * k / 10, 2) for k in range(11)}
    lane = states(load_scenario("lane_change"), 200)
    assert len({(s[2], s[3]) for s in lane}) > 5


def test_latency_stats_match_statistics() -> None:
    rng = random.Random(7)
    for n in (1, 2, 3, 10, 101, 300):
        xs = [rng.randrange(100_000_000, 300_000_000) for _ in range(n)]
        s = latency_stats(xs)
        assert (s.min, s.max, s.median) == (min(xs), max(xs), statistics.median(xs))
        if n > 1:
            assert s.p99 == statistics.quantiles(xs, n=100, method="inclusive")[98]


def test_bad_runs_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--llm", "policy", "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err


@pytest.mark.embedded
def test_embedded_small_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from replaykit.llm import BackendUnavailableError, EmbeddedBackend

    try:
        EmbeddedBackend()
    except BackendUnavailableError as exc:
        pytest.skip(str(exc))
    path, data = _calibrate(tmp_path, capsys, "--llm", "embedded", "--runs", "2")
    assert data["latency_ns"]["calls"] + data["latency_ns"]["errors"] == 2
    assert data["backend"]["kind"] == "embedded"
    assert verify(str(path)).identical
    assert PROGRAM_ID == "replaykit.calibrate"
