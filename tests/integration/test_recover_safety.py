"""``replay recover`` never writes over its input, writes whole files, and its output and
every recorded trace pass ``pymcap-cli doctor``."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.replay.verify import verify
from replaykit.trace.recording import RunResult
from replaykit.trace.recover import recover


@pytest.mark.parametrize("link", ["symlink", "hardlink", "same path"])
def test_recover_refuses_its_own_input(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str], link: str
) -> None:
    src = tmp_path / "in.mcap"
    shutil.copy(oracle_trace.path, src)
    before = src.read_bytes()
    out = tmp_path / "out.mcap"
    if link == "symlink":
        out.symlink_to(src)
    elif link == "hardlink":
        os.link(src, out)
    else:
        out = src
    assert main(["recover", str(src), "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"replay: error: {out}: refusing to overwrite the trace being recovered"
    )
    assert src.read_bytes() == before


def test_recover_writes_whole_files_or_nothing(
    oracle_trace: RunResult,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    raw = Path(oracle_trace.path).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    out = tmp_path / "out.mcap"
    out.write_bytes(b"previous content")

    import replaykit.trace.recover as module

    real = module.write_trace

    def disk_full(stream: Any, *args: Any, **kwargs: Any) -> None:
        stream.write(b"\x89MCAP0\r\n half a trace")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(module, "write_trace", disk_full)
    assert main(["recover", str(cut), "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"replay: error: {out}: cannot write: No space left on device"
    )
    assert out.read_bytes() == b"previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap", "out.mcap"]
    monkeypatch.setattr(module, "write_trace", real)
    t = recover(str(cut), str(out))
    assert verify(str(out)).identical
    assert t.summary is not None and t.summary.recovered and t.summary.stopped_by == "recovered"


def test_doctor_finds_no_error(oracle_trace: RunResult, tmp_path: Path) -> None:
    doctor = shutil.which("pymcap-cli")
    if doctor is None:
        pytest.skip("pymcap-cli (the dev extra) is not installed")
    raw = Path(oracle_trace.path).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    recovered = tmp_path / "recovered.mcap"
    recover(str(cut), str(recovered))
    for path in (oracle_trace.path, str(recovered)):
        r = subprocess.run(
            [doctor, "doctor", path],
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "COLUMNS": "1000"},
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert "passed MCAP doctor checks" in r.stdout
