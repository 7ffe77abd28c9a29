"""LF's own Python test suite (lingua-franca d5251718, ``test/Python/src``), unmodified.

Every eligible program (see :mod:`tests.lf.harness`) is recorded with ``replay run`` and
its trace verified, on the simulated clock; the two programs whose pass depends on
physical time moving while a reaction runs also run on the real clock. LF's pass rule:
exit status 0. The failures are listed below with their causes; the test fails if one of
them starts to pass (so the list stays true) or if anything else fails.
"""

from __future__ import annotations

import pytest

from . import harness

#: Eligible programs that do not pass on the simulated clock, and why.
KNOWN_FAILURES = {
    "DeadlineAnytime.lf": (
        1,
        "busy-waits on check_deadline() for 10 ms of physical time; a simulated clock only "
        "moves when the program sleeps or calls out, so replaykit stops it with a clear "
        "error (it passes on the real clock)",
    ),
    "PhysicalConnection.lf": (
        1,
        "expects a physical connection to deliver at a logical time > 0; on the simulated "
        "clock the sending tag's physical time is 0, so the value arrives at (0, 1) (it "
        "passes on the real clock)",
    ),
    "SendsPointerTest.lf": (
        1,
        "sends a ctypes pointer on a port: it has no canonical encoding, and replaykit "
        "records every output value (encoded as it is set, so the error names the line)",
    ),
    "serialization/PersonProtocolBuffers.lf": (
        2,
        "target property 'protobufs' (protoc-generated classes) is not supported",
    ),
    "serialization/ProtoNoPacking.lf": (
        2,
        "target property 'protobufs' (protoc-generated classes) is not supported",
    ),
}

#: Programs that also run on the real clock, where LF runs everything.
REALTIME = ["DeadlineAnytime.lf", "PhysicalConnection.lf", "Deadline.lf", "SimpleDeadline.lf"]


@pytest.fixture(scope="module")
def results() -> dict[str, harness.Result]:
    eligible, _ = harness.programs()
    return {r.name: r for r in harness.run_all(eligible, jobs=2)}


def test_census() -> None:
    eligible, excluded = harness.programs()
    assert len(eligible) == 206
    reasons = sorted(set(excluded.values()))
    assert reasons == [
        "federated",
        "federated or docker",
        "library (no main reactor)",
        "skipped by LF's harness (failing folder)",
    ]
    assert len(eligible) + len(excluded) == 303


def test_pass_rate(results: dict[str, harness.Result]) -> None:
    passed = sum(r.passed for r in results.values())
    assert passed / len(results) >= 0.90
    unexpected = {
        n: (r.exit_code, r.message)
        for n, r in results.items()
        if not r.passed and n not in KNOWN_FAILURES
    }
    assert unexpected == {}


def test_known_failures_fail_as_listed(results: dict[str, harness.Result]) -> None:
    assert {n: results[n].exit_code for n in KNOWN_FAILURES} == {
        n: code for n, (code, _) in KNOWN_FAILURES.items()
    }


def test_every_passing_run_verifies(results: dict[str, harness.Result]) -> None:
    assert [n for n, r in results.items() if r.passed and not r.verified] == []


def test_realtime_runs_pass_and_verify() -> None:
    for r in harness.run_all(REALTIME, jobs=2, realtime=True):
        assert (r.name, r.exit_code, r.verified) == (r.name, 0, True), r.message
