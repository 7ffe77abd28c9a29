"""The generators make plain data, deterministically per (seed, run index); the domain
shrinker minimises failing cases; Hypothesis is used through its public API only."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings

from replaykit.coach import load_scenario
from replaykit.coach.parsing import parse_reply
from replaykit.fuzz import engine
from replaykit.fuzz.case import Answer, FuzzCase
from replaykit.fuzz.strategies import (
    fuzz_case,
    latency_schedule,
    malformed_reply,
    measured_latency,
    near_deadline,
    perturbed_profile,
    strategy,
)
from replaykit.llm.latency import LATENCY_MODELS

M8 = LATENCY_MODELS["llama3-8b"]
pytestmark = pytest.mark.fast
#: No example database: nothing is written to the repository.
QUICK = settings(database=None, deadline=None, max_examples=50)


@QUICK
@given(strategy(measured_latency(M8)))
def test_measured_latency_stays_within_the_measured_range(ns: int) -> None:
    assert 129_100_000 <= ns <= 249_300_000


@QUICK
@given(strategy(near_deadline(250_000_000)))
def test_near_deadline_is_within_ten_ms(ns: int) -> None:
    assert abs(ns - 250_000_000) <= 10_000_000


@QUICK
@given(strategy(latency_schedule(M8, 250_000_000, max_calls=20)))
def test_schedules_are_non_negative_and_bounded(lat: list[int]) -> None:
    assert len(lat) <= 20 and all(v >= 0 for v in lat)


@QUICK
@given(strategy(malformed_reply))
def test_the_parser_never_raises_and_always_returns_a_token(text: str) -> None:
    token, message = parse_reply(text, load_scenario("stop_sign").parsing)
    assert token in ("NONE", "WARNING", "ACTUATE")
    assert token != "NONE" or message == ""


@QUICK
@given(strategy(perturbed_profile([(3,), (2,), (1,), (5,)])))
def test_perturbed_profiles_keep_their_length(actions: list[tuple[int, ...]]) -> None:
    assert len(actions) == 4
    assert all(a in ((0,), (1,), (2,), (3,), (5,)) for a in actions)


def test_a_case_is_a_pure_function_of_seed_and_index() -> None:
    gen = fuzz_case(M8, 250_000_000, [(3,)] * 10, max_calls=8)
    a = engine.draw(gen, 7, 3)
    assert a == engine.draw(gen, 7, 3)
    assert a != engine.draw(gen, 7, 4)
    # Pinned: a case does not change with the release of any dependency.
    assert engine.run_seed(7, 3) == PINNED_SEED
    assert a.to_json() == PINNED_CASE


PINNED_SEED = 11653310288349391908
PINNED_CASE = {
    "llm": [
        [249999000, "text", "WARN|Brake now."],
        [133520115, "text", "WARNING|distance_to_stop=20.00m speed=9.00m/s"],
        [201650230, "policy", ""],
        [193064345, "policy", ""],
        [250000001, "text", "WARNING|Check your mirror and steer right."],
        [250000001, "text", "WARNING|Stop sign ahead."],
    ],
    "tail_latency_ns": 198600000,
    "driver": [[0]] * 10,
    "jitter_ns": [],
}


def test_cases_round_trip_through_json() -> None:
    case = FuzzCase(
        (Answer(5, "text", "ACTUATE|\ufffd"), Answer(7, "error", "timeout")),
        11,
        ((3,), (0,)),
        (1, 2),
    )
    assert FuzzCase.from_json(json.loads(json.dumps(case.to_json()))) == case


MS = 1_000_000
TAIL = 198_600_000


def test_shrinking_keeps_only_the_answer_that_matters_at_its_threshold() -> None:
    # A failure that needs call #5 to say ACTUATE and to take more than 300 ms.
    def fails(case: FuzzCase) -> bool:
        a = case.llm[5] if len(case.llm) > 5 else Answer(case.tail_latency_ns)
        return a.kind == "text" and "ACTUATE" in a.text and a.latency_ns > 300 * MS

    noisy = FuzzCase(
        tuple(Answer(900 * MS, "text", "Sure!\nACTUATE|Brake now.") for _ in range(9)),
        TAIL,
        ((2,), (5,), (1,)),
        (3, 4),
    )
    shrunk, runs = engine.shrink(noisy, fails, script=[(2,), (2,), (1,)], floor_ns=129 * MS)
    normal = Answer(TAIL)
    (last,) = shrunk.llm[5:]
    assert shrunk.llm[:5] == (normal,) * 5
    assert last.kind == "text" and last.text == "ACTUATE"
    # The latency moved to the threshold (bisection to 0.1 ms), from above.
    assert 300 * MS < last.latency_ns <= 300 * MS + engine.LATENCY_PRECISION_NS
    assert (shrunk.driver, shrunk.jitter_ns) == (None, ())
    assert 0 < runs <= 300


def test_shrinking_reverts_only_the_driver_ticks_that_matter() -> None:
    profile = [(2,)] * 8

    def fails(case: FuzzCase) -> bool:
        return case.driver is not None and case.driver[6] == (5,)

    case = FuzzCase((), TAIL, ((1,), (3,), (4,), (6,), (1,), (3,), (5,), (6,)))
    shrunk, _ = engine.shrink(case, fails, script=profile)
    assert shrunk.driver == ((2,),) * 6 + ((5,), (2,))


def test_shrinking_respects_its_budget_and_a_passing_case() -> None:
    calls: list[FuzzCase] = []

    def fails(case: FuzzCase) -> bool:
        calls.append(case)
        return sum(a.kind == "text" for a in case.llm) >= 20

    big = FuzzCase(tuple(Answer(i * MS, "text", "x" * 50) for i in range(40)), TAIL)
    _, runs = engine.shrink(big, fails, max_runs=7)
    assert runs == len(calls) == 7
    same, runs = engine.shrink(big, lambda c: False)
    assert (same, runs) == (big, 1)


def test_no_hypothesis_internals_anywhere_in_replaykit() -> None:
    import ast
    from pathlib import Path

    import replaykit

    root = Path(replaykit.__file__).parent
    offenders = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.startswith("hypothesis.internal")]
        assert "hypothesis.internal" not in path.read_text(), path
    assert offenders == []
