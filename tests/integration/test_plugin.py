"""The pytest plugin turns trace files into regression tests."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from replaykit.replay.session import RunResult
from tests.support.mcaptools import rewrite


def _pytest(folder: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "--rootdir",
            str(folder),
            str(folder),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=folder,
    )


def test_traces_collected_and_verified(oracle_trace: RunResult, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    shutil.copy(oracle_trace.path, corpus / "good.mcap")

    def bump(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
        if topic == "/port/main.sensor.reading" and msg["value"] == 3:
            return {**msg, "value": 4}
        return msg

    rewrite(oracle_trace.path, str(corpus / "bad.mcap"), bump)
    r = _pytest(corpus)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 failed, 1 passed" in r.stdout
    assert "bad.mcap: diverges at tag (200000000, 0)" in r.stdout


def test_each_trace_has_a_time_limit(oracle_trace: RunResult, tmp_path: Path) -> None:
    corpus = tmp_path / "slow"
    corpus.mkdir()
    shutil.copy(oracle_trace.path, corpus / "good.mcap")
    (corpus / "pytest.ini").write_text("[pytest]\nreplaykit_timeout = 0.001\n")
    r = _pytest(corpus)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "good.mcap: verifying took longer than 0.001 s (replaykit_timeout)" in r.stdout
    (corpus / "pytest.ini").write_text("[pytest]\nreplaykit_timeout = 60\n")
    assert _pytest(corpus).returncode == 0
