"""Coach traces for the forensics tests, recorded once per session with the policy model."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.coach.policy import policy_rule
from replaykit.coach.program import PROGRAM_ID
from replaykit.coach.registration import config
from replaykit.coach.scenario import load_scenario
from replaykit.llm import make_backend
from replaykit.trace.recording import RunResult, record


def record_coach(
    path: Path,
    scenario: str = "stop_sign",
    driver: str = "beginner",
    model: str = "llama3-8b",
    seed: int = 0,
) -> RunResult:
    """A fast (simulated-clock) coach run with the policy backend."""
    sc = load_scenario(scenario)
    backend = make_backend("policy", rule=policy_rule(sc), latency=model, seed=seed)
    return record(
        PROGRAM_ID, config(sc, driver, model), str(path), live=backend, backend=backend.describe()
    )


@pytest.fixture(scope="session")
def stop_trace(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    return record_coach(tmp_path_factory.mktemp("coach") / "stop.mcap")
