"""Shared fixtures: coach traces recorded with the policy backend (fast, simulated clock)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from replaykit.cli.main import main

SCENARIOS = ("stop_sign", "speed_change", "lane_change")


def record_coach(path: Path, scenario: str, *extra: str) -> Path:
    """Record ``scenario`` with ``replay run --llm policy`` (the real CLI wiring)."""
    code = main(["run", scenario, "--llm", "policy", "-o", str(path), "--json", *extra])
    assert code == 0
    return path


@pytest.fixture(scope="session")
def coach_trace(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``coach_trace(scenario)``: a trace of that scenario, recorded once per session."""
    made: dict[str, Path] = {}

    def get(scenario: str) -> Path:
        if scenario not in made:
            folder = tmp_path_factory.mktemp(f"coach-{scenario}")
            made[scenario] = record_coach(folder / f"{scenario}.mcap", scenario)
        return made[scenario]

    return get
