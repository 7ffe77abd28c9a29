"""The coach program through the journal: record a run to a trace, then verify its replay."""

from __future__ import annotations

from pathlib import Path

from test_coach_support import llm_script

from replaykit import programs
from replaykit.coach import PROGRAM_ID, CoachOutcome, load_scenario
from replaykit.coach.registration import config
from replaykit.reactor import msec
from replaykit.replay.verify import verify


def test_coach_is_allow_listed() -> None:
    assert PROGRAM_ID in programs.known()


def test_manifest_config_round_trips_the_full_scenario() -> None:
    scenario = load_scenario("lane_change")
    built = programs.get(PROGRAM_ID).build(config(scenario, "beginner"), None)
    assert built.main.scenario == scenario  # type: ignore[attr-defined]
    assert built.timeout == scenario.timeout("beginner")


def test_record_then_verify_is_bit_identical(tmp_path: Path) -> None:
    replies = [("WARNING|Ease off the pedal.", msec(700))] + [
        ("ACTUATE|Brake now.", msec(120)) if i % 7 == 3 else ("NONE|", msec(150))
        for i in range(200)
    ]
    path = str(tmp_path / "stop.mcap")
    outcome = CoachOutcome()
    result, _ = llm_script(replies).record(
        PROGRAM_ID, config(load_scenario("stop_sign"), "beginner"), path, observer=outcome
    )
    assert result.summary.deadline_misses > 0
    assert outcome.summary().actuations > 0
    report = verify(path)
    assert report.identical and not report.source_changed, report.to_json()
    assert report.final_digest == result.summary.final_digest
