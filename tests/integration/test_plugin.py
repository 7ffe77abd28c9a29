"""The pytest plugin turns trace files into regression tests."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from replaykit.trace.recording import RunResult
from tests.support.mcaptools import rewrite, ros2_bag


def _pytest(folder: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    """pytest on ``folder`` in a subprocess (``extra``: more options)."""
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir"]
    return subprocess.run(
        [*command, str(folder), *extra, str(folder)],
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


def test_only_replaykit_traces_are_collected(oracle_trace: RunResult, tmp_path: Path) -> None:
    traces = tmp_path / "traces"
    traces.mkdir()
    shutil.copy(oracle_trace.path, traces / "good.mcap")
    ros2_bag(str(traces / "chatter.mcap"))
    (traces / "broken.mcap").write_bytes(b"not an mcap file at all")
    r = _pytest(tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 failed, 1 passed" in r.stdout  # the ROS 2 bag is no test at all
    assert "chatter.mcap" not in r.stdout
    # a damaged file is collected and fails with one line that names it once
    assert f"\n{traces / 'broken.mcap'}: not an MCAP file (wrong magic bytes)\n" in r.stdout


def test_collection_can_be_turned_off(oracle_trace: RunResult, tmp_path: Path) -> None:
    shutil.copy(oracle_trace.path, tmp_path / "good.mcap")
    on = _pytest(tmp_path)
    off = _pytest(tmp_path, "-p", "no:replaykit")
    (tmp_path / "pytest.ini").write_text("[pytest]\nreplaykit_collect = false\n")
    ini = _pytest(tmp_path)
    assert on.returncode == 0 and "1 passed" in on.stdout
    assert off.returncode == ini.returncode == 5  # no tests collected
    assert "no tests ran" in off.stdout and "no tests ran" in ini.stdout
