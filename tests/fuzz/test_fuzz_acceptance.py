"""Hypothesis finds, shrinks and saves purpose-made bugs; saved failures replay and recheck."""

from __future__ import annotations

import re
from pathlib import Path

import fuzz_variants as variants
import pytest

from replaykit.cli.main import main
from replaykit.fuzz.campaign import CampaignSpec, fuzz
from replaykit.fuzz.case import FuzzCase
from replaykit.fuzz.recheck import recheck
from replaykit.fuzz.target import coach_target
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace

pytestmark = pytest.mark.fast
MS = 1_000_000
MODULES = ("fuzz_variants",)


def test_deadline_below_the_latency_floor_is_found_shrunk_and_saved(tmp_path: Path) -> None:
    spec = CampaignSpec(
        coach_target("stop_sign", "beginner", deadline_ns=100 * MS),
        ("timeliness",),
        seed=0,
        runs=4,
        max_calls=8,
    )
    report = fuzz(spec, save=str(tmp_path), shrink_runs=60)
    assert report.counts() == {"timeliness": FLOOR_FAILING}
    (f,) = report.failures
    # Minimal: no scripted answer at all; every call is the policy at the median latency.
    assert f.case == FuzzCase((), 198_600_000, None, ())
    assert f.shrunk_message == FLOOR_MESSAGE
    assert (
        f.trace is not None and Path(f.trace).name == f"stop_sign-timeliness-seed0-run{f.run}.mcap"
    )
    trace = read_trace(f.trace)
    assert trace.manifest.fuzz is not None
    assert (trace.manifest.fuzz["seed"], trace.manifest.fuzz["property"]) == (0, "timeliness")
    assert verify(f.trace).identical
    assert recheck(trace) is None
    assert main(["fuzz", "--reproduce", f.trace]) == 1
    assert main(["info", f.trace]) == 0


def test_a_planner_without_the_throttle_is_found(tmp_path: Path) -> None:
    buggy = coach_target("stop_sign", "beginner", program_id=variants.NO_THROTTLE, modules=MODULES)
    spec = CampaignSpec(buggy, ("throttle",), seed=0, runs=20, max_calls=24, min_calls=24)
    report = fuzz(spec, save=str(tmp_path), shrink_runs=20)
    (f,) = report.failures
    assert f.shrunk_message.startswith("two warnings ")
    assert "ms apart" in f.shrunk_message
    assert "less than the 1000 ms throttle: [VERBAL] WARNING | " in f.shrunk_message
    assert f.trace is not None and verify(f.trace).identical
    real = CampaignSpec(
        coach_target("stop_sign", "beginner"), ("throttle",), seed=0, runs=6, max_calls=12
    )
    assert fuzz(real).counts() == {"throttle": 0}


def test_a_parser_passing_lower_case_tokens_on_is_found(tmp_path: Path) -> None:
    buggy = coach_target(
        "stop_sign", "beginner", program_id=variants.LENIENT_PARSER, modules=MODULES
    )
    spec = CampaignSpec(buggy, ("tokens",), seed=0, runs=10, max_calls=24, min_calls=24)
    report = fuzz(spec, save=str(tmp_path), shrink_runs=20)
    (f,) = report.failures
    assert re.match(
        r"LLMInference emitted control token '(none|warning|actuate)' at tag ", f.shrunk_message
    )
    assert any(a.kind == "text" and a.text[:1].islower() for a in f.case.llm)
    real = CampaignSpec(
        coach_target("stop_sign", "beginner"), ("tokens",), seed=0, runs=6, max_calls=12
    )
    assert fuzz(real).counts() == {"tokens": 0}


FLOOR_FAILING = 3
FLOOR_MESSAGE = (
    "deadline miss (start) at tag (10.5 s, 0) with lag 128.6 ms, not more than the fastest "
    "measured call (129.1 ms): the deadline (100 ms) is below the latency floor"
)
