"""The fallback policies and actuation tables (REFERENCE.md section 3) at boundary values."""

from __future__ import annotations

import math
from typing import Any

import pytest

from replaykit.coach import load_scenario
from replaykit.coach.fallback import actuation_command, fallback_policy
from replaykit.coach.scenario import Bounds

STOP = load_scenario("stop_sign")
SPEED = load_scenario("speed_change")
LANE = load_scenario("lane_change")

A, W, N = "ACTUATE", "WARNING", "NONE"


@pytest.mark.parametrize(
    ("rd", "v", "token"),
    [
        (0.0, 10.0, N),
        (-1.0, 10.0, N),
        (25.0, 2.51, A),
        (25.0, 2.5, N),
        (25.01, 9.0, N),
        (0.01, 3.0, A),
        (50.0, 12.0, N),
        (50.01, 10.01, W),
        (60.0, 10.01, W),
        (60.0, 7.99, W),
        (60.0, 10.0, N),
        (60.0, 8.0, N),
        (60.01, 12.0, N),
        (99.0, 12.01, W),
        (99.0, 7.99, W),
        (98.99, 13.0, N),
        (99.0, 12.0, N),
        (100.0, 8.0, N),
    ],
)
def test_stop(rd: float, v: float, token: str) -> None:
    assert fallback_policy(STOP.fallback, rd, v)[0] == token


def test_stop_messages() -> None:
    assert fallback_policy(STOP.fallback, 10, 5) == (A, "Brake now.")
    assert fallback_policy(STOP.fallback, 55, 12) == (W, "Adjust speed and prepare to stop.")
    assert fallback_policy(STOP.fallback, 99.5, 12.5) == (W, "Stop sign ahead.")
    assert fallback_policy(STOP.fallback, 70, 20) == (N, "")


@pytest.mark.parametrize(
    ("rd", "v", "token"),
    [
        (0.0, 20.0, N),
        (25.0, 12.01, A),
        (25.0, 10.99, A),
        (25.0, 12.0, N),
        (25.0, 11.0, N),
        (25.01, 20.0, N),
        (80.0, 18.01, W),
        (80.0, 15.99, W),
        (80.0, 18.0, N),
        (80.0, 16.0, N),
        (79.99, 20.0, N),
        (50.01, 15.01, W),
        (60.0, 12.99, W),
        (60.0, 15.0, N),
        (60.0, 13.0, N),
        (50.0, 20.0, N),
        (60.01, 20.0, N),
    ],
)
def test_speed(rd: float, v: float, token: str) -> None:
    assert fallback_policy(SPEED.fallback, rd, v)[0] == token


def test_speed_messages() -> None:
    assert fallback_policy(SPEED.fallback, 90, 19) == (W, "Speed limit change ahead.")
    assert fallback_policy(SPEED.fallback, 55, 16) == (W, "Slow down to 11 m/s.")
    assert fallback_policy(SPEED.fallback, 20, 16) == (A, "Brake now.")


@pytest.mark.parametrize(
    ("rd", "v", "steer", "token"),
    [
        (0.0, 10.0, "Center", N),
        (25.0, 18.01, "Center", A),
        (25.0, 17.99, "Rightmost", A),
        (25.0, 17.99, "Right", N),
        (25.0, 18.0, "Center", N),
        (25.01, 17.0, "Center", N),
        (50.01, 18.01, "Right", W),
        (60.0, 17.99, "Center", W),
        (60.0, 18.0, "Center", N),
        (50.0, 17.0, "Center", N),
        (60.01, 17.0, "Center", N),
        (80.0, 17.99, "Center", W),
        (80.0, 18.0, "Center", N),
        (79.99, 17.0, "Center", N),
    ],
)
def test_lane_intended_rule(rd: float, v: float, steer: str, token: str) -> None:
    assert fallback_policy(LANE.fallback, rd, v, steer=steer, head="Center")[0] == token


def test_lane_messages_and_no_unknown_token() -> None:
    assert fallback_policy(LANE.fallback, 90, 19) == (W, "Lane change ahead. Maintain speed.")
    assert fallback_policy(LANE.fallback, 55, 19) == (
        W,
        "Prepare to steer right soon. Maintain speed.",
    )
    assert fallback_policy(LANE.fallback, 10, 19) == (A, "Steer right now. Maintain speed.")
    # Before the car reports a steer position it counts as centred.
    assert fallback_policy(LANE.fallback, 10, 19, steer=None)[0] == A
    # The original's precedence bug made "v < 18" alone enough anywhere; not here.
    assert fallback_policy(LANE.fallback, 70, 10)[0] == N


def _command(scenario: object, rd: float, v: float) -> str | None:
    rule = actuation_command(scenario.planner.commands, rd, v)  # type: ignore[attr-defined]
    return None if rule is None else rule.command


def test_actuation_tables() -> None:
    assert _command(STOP, 10, 5) == "EmergencyBraking"
    assert _command(STOP, 90, 5) == "EmergencyBraking"
    assert _command(SPEED, 55, 16.01) == "GentleBraking"
    assert _command(SPEED, 60, 16.0) == "Cruise"
    assert _command(SPEED, 50.01, 10) == "Cruise"
    assert _command(SPEED, 50, 20) is None
    assert _command(SPEED, 25, 12.01) == "EmergencyBraking"
    assert _command(SPEED, 25, 12.0) == "GentleBraking"
    assert _command(SPEED, 40, 20) is None
    assert _command(LANE, 25, 18) == "Rightmost"
    assert _command(LANE, 0.01, 18) == "Rightmost"
    assert _command(LANE, 25.01, 18) is None
    assert _command(LANE, 0.0, 18) is None
    assert SPEED.planner.actuation_tokens == ("ACTUATE", "WARNING")
    assert STOP.planner.actuation_tokens == LANE.planner.actuation_tokens == ("ACTUATE",)


_EDGES = (-math.inf, -1.0, 0.0, 2.5, 8.0, 10.0, 12.0, 18.0, 25.0, 99.0, math.inf, math.nan)


@pytest.mark.parametrize(
    "bounds",
    [
        {},
        {"above": 2.5},
        {"at_least": 99.0},
        {"below": 10.0},
        {"at_most": 0.0},
        {"outside": (8.0, 12.0)},
        {"not_equal": 18.0},
        {"above": 50.0, "at_most": 60.0},
        {"at_least": 0.0, "outside": (8.0, 10.0), "not_equal": 18.0},
    ],
)
def test_a_bounds_predicate_agrees_with_holds(bounds: dict[str, Any]) -> None:
    b = Bounds(**bounds)
    predicate = b.predicate()
    assert [predicate(x) for x in _EDGES] == [b.holds(x) for x in _EDGES]
    assert (predicate == b.holds) == (len(bounds) > 1)


def test_fallback_policy_answers_alike_from_a_list_and_from_a_scenarios_tuple() -> None:
    # The tuple's rows are kept between calls (by identity); a list is read afresh.
    rules = list(STOP.fallback)
    for rd, v in [(0.0, 5.0), (20.0, 9.0), (55.0, 11.0), (100.0, 5.0), (70.0, 9.0)]:
        assert fallback_policy(rules, rd, v) == fallback_policy(STOP.fallback, rd, v)
    rules.reverse()
    assert fallback_policy(rules, 55.0, 11.0) == (W, "Adjust speed and prepare to stop.")
    assert fallback_policy(rules, 0.0, 5.0) == (A, "Brake now.")  # NONE came first
