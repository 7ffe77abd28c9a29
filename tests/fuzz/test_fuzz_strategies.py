"""The strategies generate plain data, deterministically per (seed, run index)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replaykit.coach import load_scenario
from replaykit.coach.parsing import parse_reply
from replaykit.fuzz import engine
from replaykit.fuzz.case import Answer, FuzzCase
from replaykit.fuzz.strategies import (
    fuzz_cases,
    latency_schedules,
    malformed_replies,
    measured_latency,
    near_deadline,
    perturbed_profile,
)
from replaykit.llm.latency import LATENCY_MODELS

M8 = LATENCY_MODELS["llama3-8b"]
pytestmark = pytest.mark.fast
#: No example database: nothing is written to the repository.
QUICK = settings(database=None, deadline=None, max_examples=50)


@QUICK
@given(measured_latency(M8))
def test_measured_latency_stays_within_the_measured_range(ns: int) -> None:
    assert 129_100_000 <= ns <= 249_300_000


@QUICK
@given(near_deadline(250_000_000))
def test_near_deadline_is_within_ten_ms(ns: int) -> None:
    assert abs(ns - 250_000_000) <= 10_000_000


@QUICK
@given(latency_schedules(M8, 250_000_000, max_calls=20))
def test_schedules_are_non_negative_and_bounded(lat: list[int]) -> None:
    assert len(lat) <= 20 and all(v >= 0 for v in lat)


@QUICK
@given(malformed_replies())
def test_the_parser_never_raises_and_always_returns_a_token(text: str) -> None:
    token, message = parse_reply(text, load_scenario("stop_sign").parsing)
    assert token in ("NONE", "WARNING", "ACTUATE")
    assert token != "NONE" or message == ""


@QUICK
@given(perturbed_profile([(3,), (2,), (1,), (5,)]))
def test_perturbed_profiles_keep_their_length(actions: list[tuple[int, ...]]) -> None:
    assert len(actions) == 4
    assert all(a in ((0,), (1,), (2,), (3,), (5,)) for a in actions)


def test_a_case_is_a_pure_function_of_seed_and_index() -> None:
    strat = fuzz_cases(M8, 250_000_000, [(3,)] * 10, max_calls=8)
    a, ca = engine.draw(strat, 7, 3)
    b, cb = engine.draw(strat, 7, 3)
    c, _ = engine.draw(strat, 7, 4)
    assert a == b and ca == cb
    assert a != c
    assert engine.replay_choices(strat, ca) == a


def test_cases_round_trip_through_json() -> None:
    case = FuzzCase(
        (Answer(5, "text", "ACTUATE|\ufffd"), Answer(7, "error", "timeout")),
        11,
        ((3,), (0,)),
        (1, 2),
    )
    assert FuzzCase.from_json(json.loads(json.dumps(case.to_json()))) == case


def test_shrinking_minimises_a_list_to_its_essence() -> None:
    strat = st.lists(st.integers(0, 1000), max_size=20)
    value, choices = engine.draw(strat, 1, 0)
    for i in range(1, 200):
        if sum(value) > 2000:
            break
        value, choices = engine.draw(strat, 1, i)
    assert sum(value) > 2000
    shrunk, _, runs = engine.shrink(strat, choices, lambda v: sum(v) > 2000)
    assert shrunk == [1, 1000, 1000]
    assert runs > 0
