"""replay sweep finds a critical latency scale and saves the runs on either side."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.replay.diff import diff
from replaykit.replay.session import RunResult
from replaykit.replay.verify import verify
from replaykit.replay.whatif import sweep
from replaykit.trace.reader import read_trace


def test_critical_latency_scale(stop_trace: RunResult, tmp_path: Path) -> None:
    res = sweep(
        read_trace(stop_trace.path),
        "latency-scale",
        1.0,
        2.0,
        tolerance=0.01,
        save_dir=str(tmp_path),
    )
    assert res.critical is not None
    lo, hi = res.critical
    assert 1.0 <= lo < hi <= 2.0 and hi - lo <= 0.01
    assert res.below == "stops before the sign"
    assert res.above == "does not stop before the sign"
    assert len(res.saved) == 2
    for path in res.saved:
        assert verify(path).identical
    a, b = (read_trace(p) for p in res.saved)
    assert res.first_divergence == diff(a, b).first_output is not None


def test_cli_json(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["sweep", stop_trace.path, "--latency-scale", "1..2", "-o", str(tmp_path), "--json"])
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["parameter"] == "latency-scale"
    assert data["critical"][0] < data["critical"][1]
    assert len(data["saved"]) == 2
