"""The benchmark and tool scripts run as documented: ``python tools/...``, from any folder,
with nothing but an installed replaykit (no ``PYTHONPATH``, no repository on ``sys.path``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# _harness.py is the benchmarks' shared measuring code, imported by them, not a script.
SCRIPTS = sorted(
    p.relative_to(ROOT)
    for p in (ROOT / "tools" / "bench").glob("*.py")
    if not p.name.startswith("_")
)


@pytest.mark.parametrize("script", SCRIPTS, ids=str)
def test_a_benchmark_starts_without_pythonpath(script: Path, tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run(
        [sys.executable, str(ROOT / script), "--help"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout
