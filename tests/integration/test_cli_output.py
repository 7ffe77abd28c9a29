"""Output piped to a file or a program is plain text: no colour codes, no line wrapped."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "traces" / "stop_sign-policy-beginner.mcap"


def _piped(*args: str) -> subprocess.CompletedProcess[str]:
    """``replay ARGS`` with stdout and stderr pipes, in an environment that asks for colour
    and a narrow screen: neither may reach a pipe."""
    env = {**os.environ, "FORCE_COLOR": "1", "COLUMNS": "40", "TERM": "xterm-256color"}
    return subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=ROOT,
    )


def test_the_verify_line_stays_one_line() -> None:
    r = _piped("verify", str(GOLDEN))
    assert r.returncode == 0, r.stderr
    (line,) = r.stdout.splitlines()
    assert line.startswith(f"✓ {GOLDEN}: identical: 169 tags, 610 outputs, digest ")
    assert len(line) > 80


@pytest.mark.parametrize(
    "args",
    [
        ("info", str(GOLDEN)),
        ("doctor", str(GOLDEN)),
        ("explain", str(GOLDEN)),
        ("timeline", str(GOLDEN), "--around", "2s"),
        ("verify", str(GOLDEN), "/nonexistent.mcap"),
    ],
    ids=["info", "doctor", "explain", "timeline", "verify-error"],
)
def test_no_escape_codes_in_pipes(args: tuple[str, ...]) -> None:
    r = _piped(*args)
    assert r.stdout
    assert "\x1b" not in r.stdout and "\x1b" not in r.stderr


def test_long_rows_are_not_cut_to_a_screen() -> None:
    r = _piped("info", str(GOLDEN))
    backend = next(line for line in r.stdout.splitlines() if line.lstrip().startswith("backend"))
    # the whole backend identity, on one line
    assert "rule_module=replaykit.coach.policy, seed=1" in backend


def test_piped_tables_carry_no_padding() -> None:
    """rich pads every cell to its column; on a pipe, where nothing wraps, one long value
    (a fuzzed trace's campaign and case) would pad every line of the table to its width."""
    fuzzed = ROOT / "traces" / "regressions" / "stop_sign-safety-seed0-run26.mcap"
    r = _piped("info", str(fuzzed))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert [n for n, line in enumerate(lines) if line != line.rstrip(" ")] == []
    # The one long value is printed whole, on its own line; the other lines stay short.
    (fuzz,) = [line for line in lines if line.startswith(" fuzz ")]
    assert "seed=0" in fuzz and "property=safety" in fuzz and len(fuzz) > 2000
    assert max(len(line) for line in lines if not line.startswith(" fuzz ")) < 300
