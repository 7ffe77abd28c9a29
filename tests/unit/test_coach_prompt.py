"""The structured prompt (REFERENCE.md section 4)."""

from __future__ import annotations

import re

import pytest

from replaykit.coach import load_scenario
from replaykit.coach.prompt import build_request


def test_stop_request() -> None:
    s = load_scenario("stop_sign")
    r = build_request(s, "llama3:8b", 98.98000000000002, 10.2)
    assert r.user == "distance_to_stop=98.98m speed=10.20m/s"
    assert (r.model, r.temperature, r.num_predict) == ("llama3:8b", 0.0, 30)
    assert r.values == {"rd": 98.98000000000002, "v": 10.2}
    assert r.system == s.prompt.system


def test_speed_and_lane_user_messages() -> None:
    speed = build_request(load_scenario("speed_change"), "m", 55.5551, 16.0)
    assert speed.user == "distance_to_sign=55.56m speed=16.00m/s"
    lane = build_request(load_scenario("lane_change"), "m", 98.2, 18.01, "Right", None)
    assert lane.user == "distance_to_maneuver=98.20m speed=18.01m/s head=Right steer=Center"
    assert lane.values == {"rd": 98.2, "v": 18.01, "head": "Right", "steer": "Center"}


@pytest.mark.parametrize("name", ["stop_sign", "speed_change", "lane_change"])
def test_system_message_states_the_format_and_the_fallback_thresholds(name: str) -> None:
    s = load_scenario(name)
    system = s.prompt.system
    assert "TOKEN|Message" in system and "NONE, WARNING, ACTUATE" in system
    assert "NONE|" in system and "anything else" in system
    numbers = {float(x) for x in re.findall(r"\d+(?:\.\d+)?", system)}
    for rule in s.fallback:
        for bound in (rule.rd, rule.v):
            for value in (bound.above, bound.at_least, bound.below, bound.at_most):
                if value is not None and value != 0.0:
                    assert value in numbers, (name, rule)
            for value in (*(bound.outside or ()), bound.not_equal):
                if value is not None:
                    assert value in numbers, (name, rule)


def test_request_json_is_plain_data() -> None:
    r = build_request(load_scenario("lane_change"), "m", 50.0, 18.0)
    data = r.to_json()
    assert data["values"] == {"rd": 50.0, "v": 18.0, "head": "Center", "steer": "Center"}
    assert data["temperature"] == 0.0 and data["num_predict"] == 30
