"""Campaigns are deterministic per seed, whatever the worker layout (local pool, Ray)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from replaykit.fuzz.campaign import CampaignSpec, fuzz, run_campaign
from replaykit.fuzz.target import coach_target

MS = 1_000_000


def _spec(runs: int, **kw: Any) -> CampaignSpec:
    return CampaignSpec(
        coach_target("stop_sign", "beginner"),
        ("robustness", "liveness", "safety", "tokens"),
        seed=11,
        runs=runs,
        max_calls=24,
        **kw,
    )


def _comparable(report: Any) -> dict[str, Any]:
    data = report.to_json()
    for f in data["failures"]:
        f["trace"] = Path(f["trace"]).name if f["trace"] else None
    return {k: v for k, v in data.items() if k not in ("wall_seconds", "workers")}


@pytest.mark.fast
def test_one_and_two_workers_give_identical_results(tmp_path: Path) -> None:
    spec = _spec(12)
    one = fuzz(spec, workers=1, save=str(tmp_path / "a"), shrink_runs=10)
    two = fuzz(spec, workers=2, save=str(tmp_path / "b"), shrink_runs=10)
    assert _comparable(one) == _comparable(two)
    assert one.counts() == CAMPAIGN_COUNTS
    for f in one.failures:
        assert f.trace is not None
        assert (tmp_path / "a" / Path(f.trace).name).read_bytes() != b""


CAMPAIGN_COUNTS = {"robustness": 0, "liveness": 9, "safety": 0, "tokens": 0}


@pytest.mark.slow
def test_two_hundred_fuzzed_runs_replay_bit_identically() -> None:
    spec = CampaignSpec(
        coach_target("stop_sign", "beginner"),
        ("determinism-memory",),
        seed=5,
        runs=200,
        max_calls=48,
    )
    verdicts = run_campaign(spec, workers=2)
    assert len(verdicts) == 200
    assert [v.index for v in verdicts if v.failures] == []
    assert len({v.digest for v in verdicts}) > 150  # the cases really differ


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def ray_head(monkeypatch: pytest.MonkeyPatch) -> Any:
    """A Ray head on 127.0.0.1, started for this test and stopped by its own process group
    (never ``ray stop``, which would stop every Ray cluster of the user)."""
    # A throwaway local cluster without token authentication (recent Ray enables it by
    # default); the client reads the mode when ray is imported.
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    ray = pytest.importorskip("ray")
    exe = shutil.which("ray")
    if exe is None:
        pytest.skip("the ray command is not installed")
    port = _free_port()
    head = subprocess.Popen(
        [
            exe,
            "start",
            "--head",
            "--block",
            f"--port={port}",
            "--node-ip-address=127.0.0.1",
            "--include-dashboard=false",
            "--num-cpus=2",
            "--disable-usage-stats",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env={**os.environ, "RAY_AUTH_MODE": "disabled"},
    )
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and head.poll() is None:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        if head.poll() is not None:
            pytest.skip("the Ray head did not start")
        yield f"127.0.0.1:{port}"
    finally:
        ray.shutdown()
        head.send_signal(signal.SIGTERM)  # ray start --block stops what it started
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


def test_a_ray_campaign_equals_the_local_one(ray_head: str, tmp_path: Path) -> None:
    spec = _spec(8)
    local = fuzz(spec, workers=1, save=str(tmp_path / "local"), shrink_runs=10)
    remote = fuzz(spec, ray_address=ray_head, save=str(tmp_path / "ray"), shrink_runs=10)
    assert _comparable(local) == _comparable(remote)
