"""Fuzzing throughput: a campaign's passing runs are recorded as digests only (failures
get the full recorder), and its workers start from a fork server."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from replaykit.fuzz import properties as props
from replaykit.fuzz.campaign import CampaignSpec, case_of, check, execute, fuzz, run_campaign
from replaykit.fuzz.target import DigestRecorder, coach_target, run_case
from replaykit.replay.verify import verify
from replaykit.trace.recorder import MemoryRecorder

MS = 1_000_000


def _spec(names: tuple[str, ...], runs: int = 6) -> CampaignSpec:
    return CampaignSpec(coach_target("stop_sign", "beginner"), names, seed=3, runs=runs)


@pytest.mark.parametrize("index", range(6))
def test_a_digest_only_run_has_the_recorded_runs_final_digest(index: int) -> None:
    spec = _spec(("robustness",))
    case = case_of(spec, index)
    full = run_case(spec.target, case)
    digests = run_case(spec.target, case, records=False)
    assert type(full.recorder) is MemoryRecorder and full.recorder.tags
    assert isinstance(digests.recorder, DigestRecorder) and digests.recorder.tags == []
    assert digests.recorder.final_digest == full.recorder.final_digest
    assert digests.recorder.summary == full.recorder.summary
    assert execute(spec, index).digest == full.recorder.final_digest


def test_a_digest_only_run_cannot_be_saved(tmp_path: Path) -> None:
    spec = _spec(("robustness",))
    run = run_case(spec.target, case_of(spec, 0), records=False)
    with pytest.raises(TypeError, match="digests only"):
        run.recorder.save(str(tmp_path / "x.mcap"), None)  # type: ignore[arg-type]
    assert not (tmp_path / "x.mcap").exists()


def test_properties_that_read_the_records_get_them() -> None:
    spec = _spec(("robustness", "determinism-memory"))
    run, failures = check(spec.target, case_of(spec, 1), spec.properties, records=False)
    assert failures == [] and type(run.recorder) is MemoryRecorder
    assert props.get("determinism-memory").records and props.get("determinism").records
    assert not props.get("robustness").records and not props.get("safety").records
    # One registered without saying is given the records.
    assert props.Property("mine", "mine", props.Robustness).records


def test_a_failure_found_by_digest_is_saved_as_a_full_verifiable_trace(tmp_path: Path) -> None:
    target = coach_target("stop_sign", "beginner", deadline_ns=50 * MS)
    spec = CampaignSpec(target, ("timeliness",), seed=0, runs=4, max_calls=24)
    report = fuzz(spec, save=str(tmp_path), shrink_runs=10)
    assert report.failures and report.failures[0].trace
    rep = verify(report.failures[0].trace)
    assert rep.identical and rep.tags > 0 and rep.outputs > 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux has a fork server")
def test_workers_start_from_a_fork_server_and_report_their_cpu_time() -> None:
    from replaykit.fuzz.campaign import PRELOAD, _start_method

    assert _start_method().get_start_method() == "forkserver"
    assert "replaykit.fuzz.campaign" in PRELOAD
    spec = _spec(("robustness",), runs=20)
    batches: list[float] = []
    two = run_campaign(spec, workers=2, cpu=batches)
    assert [v.digest for v in two] == [v.digest for v in run_campaign(spec, workers=1)]
    assert len(batches) == 3 and all(s > 0 for s in batches)  # batches of 8, 8 and 4 runs
