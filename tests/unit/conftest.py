"""Shared fixtures: small recorded traces of the oracle example."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.trace.recording import RunResult, record

ORACLE = "replaykit.examples.oracle"


@pytest.fixture
def oracle_trace(tmp_path: Path) -> RunResult:
    """A 30-tick oracle run on the simulated clock, with deadline misses."""
    return record(
        ORACLE,
        {"ticks": 30, "deadline_ms": 150, "seed": 3, "median_ms": 90},
        str(tmp_path / "oracle.mcap"),
    )
