"""Output paths: the commands create missing parent folders (the Quickstart relies on it)."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.cli.main import main


def test_run_recover_and_whatif_create_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = tmp_path / "new" / "runs" / "first.mcap"
    assert main(["run", "oracle", "--ticks", "5", "-o", str(trace)]) == 0
    assert trace.exists()
    assert main(["verify", str(trace)]) == 0
    recovered = tmp_path / "other" / "r.mcap"
    assert main(["recover", str(trace), "-o", str(recovered)]) == 0
    assert recovered.exists()
    edited = tmp_path / "third" / "w.mcap"
    assert main(["whatif", str(trace), "-o", str(edited)]) == 0
    assert edited.exists()
    capsys.readouterr()
