"""The recorder writes in the caller's thread in fast mode and from a writer thread on the
real clock: the same bytes either way, and a write error reported the same way."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import pytest

from replaykit.replay import session
from replaykit.trace.recorder import Recorder, RecordingError

ORACLE = "replaykit.examples.oracle"
CONFIG = {"ticks": 40, "deadline_ms": 150, "seed": 3, "median_ms": 60}


def _record(path: str, monkeypatch: pytest.MonkeyPatch, synchronous: bool | None) -> Any:
    if synchronous is not None:  # force the mode the fast run would not pick
        made: list[Recorder] = []

        def recorder(*args: Any, **kwargs: Any) -> Recorder:
            kwargs["synchronous"] = synchronous
            made.append(Recorder(*args, **kwargs))
            return made[-1]

        monkeypatch.setattr(session, "Recorder", recorder)
        result = session.record(ORACLE, CONFIG, path)
        assert made[0]._thread.ident is None if synchronous else made[0]._thread.ident
        return result
    return session.record(ORACLE, CONFIG, path)


def test_synchronous_and_threaded_recordings_are_byte_identical(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fast, threaded = tmp_path / "fast.mcap", tmp_path / "threaded.mcap"
    _record(str(fast), monkeypatch, None)  # fast mode: synchronous by default
    _record(str(threaded), monkeypatch, False)
    assert fast.read_bytes() == threaded.read_bytes()
    assert len(fast.read_bytes()) > 1000


@pytest.mark.parametrize("synchronous", [True, False])
def test_a_write_error_is_reported_once_the_run_ends(
    monkeypatch: pytest.MonkeyPatch, synchronous: bool
) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    with pytest.raises(RecordingError, match=r"^writing /dev/full failed: ") as e:
        _record("/dev/full", monkeypatch, synchronous)
    assert "No space left on device" in str(e.value)


def test_a_synchronous_recorder_ignores_records_after_finish(tmp_path: Path) -> None:
    made: list[Recorder] = []
    original = functools.partial(Recorder, synchronous=True)

    def recorder(*args: Any, **kwargs: Any) -> Recorder:
        made.append(original(*args, **kwargs))
        return made[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(session, "Recorder", recorder)
        session.record(ORACLE, CONFIG, str(tmp_path / "a.mcap"))
    size = (tmp_path / "a.mcap").stat().st_size
    made[0].entry("late", 0, b"{}")
    assert made[0].finish() is made[0].summary
    assert (tmp_path / "a.mcap").stat().st_size == size
