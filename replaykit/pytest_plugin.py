"""pytest plugin: every recorded trace is a regression test.

Installed with replaykit (entry point ``pytest11``). pytest collects each replaykit trace
under the paths it collects as one test item, which verifies the trace bit-identically and,
if the trace records a property (a saved fuzzing failure or a shrunk trace), re-checks it:
a saved failure stays a permanent regression test with no code.

A file is a replaykit trace by its MCAP profile (``replaykit``, in the file's header): other
MCAP files, such as ROS 2 bags, are left alone. A ``.mcap`` file whose header cannot be read
at all is collected, so that a damaged trace fails rather than vanishes.

Options (``pytest.ini``, ``pyproject.toml`` or ``setup.cfg``):

- ``replaykit_collect = false`` turns collection off (as ``-p no:replaykit`` does for one
  run, which also drops the plugin's options);
- ``replaykit_traces`` is a glob of the file names to consider (default ``*.mcap``);
- ``replaykit_timeout`` is the time one trace may take to verify (seconds, default 120, 0
  for none): a trace is untrusted input.
"""

from __future__ import annotations

import contextlib
import fnmatch
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addini("replaykit_traces", "glob of trace files to collect as tests", default="*.mcap")
    parser.addini(
        "replaykit_collect",
        "collect replaykit traces (MCAP files of the replaykit profile) as tests",
        type="bool",
        default=True,
    )
    parser.addini(
        "replaykit_timeout", "seconds one trace may take to verify (0: no limit)", default="120"
    )


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    config = parent.config
    if not config.getini("replaykit_collect") or file_path.suffix != ".mcap":
        return None
    if not fnmatch.fnmatch(file_path.name, config.getini("replaykit_traces")):
        return None
    from .trace.format import PROFILE
    from .trace.mcapscan import read_profile

    profile = read_profile(str(file_path))
    if profile is not None and profile != PROFILE:
        return None  # another tool's MCAP file (a ROS 2 bag, say): not ours to test
    return TraceFile.from_parent(parent, path=file_path)


class TraceFile(pytest.File):
    """A trace file: one item."""

    def collect(self) -> list[pytest.Item]:
        return [TraceItem.from_parent(self, name=self.path.name)]


class TraceFailure(Exception):
    """A trace no longer replays identically, or its property check changed."""


@contextlib.contextmanager
def time_limit(seconds: float, expired: Callable[[], BaseException]) -> Iterator[None]:
    """Raise ``expired()`` in the main thread if the block runs longer than ``seconds``.

    A SIGALRM interval timer, so only in the main thread (elsewhere, and for ``seconds <= 0``,
    no limit); the previous handler is restored. The trace items use it, and so do the
    campaigns in ``tools/campaigns/`` (their watchdog): one timer, one place.
    """
    if seconds <= 0 or threading.current_thread() is not threading.main_thread():
        yield
        return

    def fire(signum: int, frame: FrameType | None) -> None:
        raise expired()

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


class TraceItem(pytest.Item):
    """Verify one trace and re-check its recorded property."""

    def runtest(self) -> None:
        limit = float(self.config.getini("replaykit_timeout") or 0)
        message = f"verifying took longer than {limit:g} s (replaykit_timeout)"
        with time_limit(limit, lambda: TraceFailure(message)):
            self._check()

    def _check(self) -> None:
        from .replay.verify import verify
        from .trace.reader import read_trace

        trace = read_trace(str(self.path))
        report = verify(str(self.path), trace=trace)
        if not report.identical:
            d = report.divergence
            assert d is not None
            raise TraceFailure(
                f"diverges at tag {d.tag}: {d.message} (expected {d.expected!r}, got {d.actual!r})"
            )
        fuzz = trace.manifest.fuzz or {}
        if fuzz.get("property"):
            from .fuzz.recheck import recheck

            problem = recheck(trace)
            if problem is not None:
                raise TraceFailure(problem)

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        from .errors import ReplayKitError

        if isinstance(excinfo.value, TraceFailure | AssertionError | ReplayKitError):
            text = str(excinfo.value)
            # A trace error names its file already: say the path once.
            return text if text.startswith(f"{self.path}:") else f"{self.path}: {text}"
        return str(super().repr_failure(excinfo))

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, 0, f"trace {self.path.name}"
