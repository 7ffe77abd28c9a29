"""Fixtures for tests that run the ``replay`` command."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from replaykit.trace.recording import RunResult, record

ORACLE = "replaykit.examples.oracle"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def oracle_trace(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    """A 30-tick oracle run on the simulated clock, shared by a module's tests."""
    path = tmp_path_factory.mktemp("oracle") / "oracle.mcap"
    return record(ORACLE, {"ticks": 30, "deadline_ms": 150, "seed": 3, "median_ms": 90}, str(path))


def replay_cli(
    *args: str, env: dict[str, str] | None = None, timeout: float = 60
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m replaykit.cli.main ARGS`` in a subprocess."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full_env,
        cwd=ROOT,
    )
