"""Crash safety: a recording killed mid-run loses at most one logical second."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recover import recover

from .conftest import ROOT

SEC = 1_000_000_000


def _start(path: Path, ticks: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "replaykit.cli.main",
            "run",
            "oracle",
            "--realtime",
            "--ticks",
            str(ticks),
            "--echo-tags",
            "-o",
            str(path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )


def _last_tag_after(proc: subprocess.Popen[str], n: int) -> int:
    """Read the child's tag lines until ``n`` tags ended; return the last tag's time."""
    assert proc.stdout is not None
    last = 0
    for _ in range(n):
        line = proc.stdout.readline()
        assert line.startswith("tag "), line
        last = int(line.split()[1])
    return last


@pytest.mark.parametrize("tags_before_kill", [12, 26])
def test_sigkill_then_recover_and_verify(tmp_path: Path, tags_before_kill: int) -> None:
    path = tmp_path / "cut.mcap"
    proc = _start(path, ticks=40)
    seen = _last_tag_after(proc, tags_before_kill)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    out = tmp_path / "recovered.mcap"
    kept = recover(str(path), str(out))
    assert kept.summary is not None and kept.summary.recovered
    # At most one logical second lost relative to the last tag the child reported.
    assert kept.end_tag.time >= seen - SEC
    rep = verify(str(out))
    assert rep.identical, rep.divergence
    assert rep.tags == len(kept.digests)


def test_sigint_gives_clean_trace(tmp_path: Path) -> None:
    path = tmp_path / "int.mcap"
    proc = _start(path, ticks=40)
    seen = _last_tag_after(proc, 6)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 130
    trace = read_trace(str(path))  # complete file: footer and summary present
    assert trace.summary is not None
    assert trace.summary.stopped_by == "interrupt"
    assert trace.end_tag.time >= seen
    assert verify(str(path)).identical


def test_recover_refuses_in_place(tmp_path: Path) -> None:
    from replaykit.trace.reader import TraceError

    p = tmp_path / "x.mcap"
    p.write_bytes(b"")
    with pytest.raises(TraceError, match="refusing to overwrite"):
        recover(str(p), str(p))


def test_hash_seed_does_not_change_digest(tmp_path: Path) -> None:
    from .conftest import replay_cli

    path = tmp_path / "h.mcap"
    r = replay_cli("run", "oracle", "--ticks", "15", "-o", str(path), "--json")
    assert r.returncode == 0, r.stderr
    digests = set()
    for seed in ("0", "1", "12345"):
        v = replay_cli("verify", "--json", str(path), env={"PYTHONHASHSEED": seed})
        assert v.returncode == 0, v.stderr
        import json

        digests.add(json.loads(v.stdout)["final_digest"])
    assert len(digests) == 1
    _ = os
    _ = time
