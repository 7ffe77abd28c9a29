"""What both campaigns share: running ``replay`` in-process under a watchdog and a memory
meter, running it as a subprocess, and judging an outcome against the CLI's contract.

The contract (DESIGN.md 6, ``replaykit/cli/main.py``): every command ends with exit 0, 1 or
2; exit 2 prints exactly one ``replay: error: ...`` line on stderr; exit 1 prints a report
naming the difference; nothing ever prints a Python traceback; exit 3 (internal error) is a
bug. A call that runs past its time limit is a hang, one that allocates past its memory
limit a memory failure.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import time
import traceback
import tracemalloc
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from replaykit.pytest_plugin import time_limit

ROOT = Path(__file__).resolve().parents[2]
TRACEBACK = "Traceback (most recent call last)"

#: Failure classes (anything else is an exit code the contract allows).
FAILURES = ("traceback", "internal", "hang", "memory", "stderr", "exit")


class Hang(BaseException):
    """Raised by the watchdog in the main thread; a BaseException so ``main`` cannot eat it."""


@dataclass
class Outcome:
    """How one command ended, and whether that breaks the contract."""

    command: str
    code: int | None
    seconds: float
    peak_bytes: int
    stdout: str
    stderr: str
    failure: str = ""  # one of FAILURES, "" when the contract holds
    detail: str = ""

    @property
    def label(self) -> str:
        """``exit N`` or the failure class."""
        return self.failure or f"exit {self.code}"


def watchdog(seconds: float) -> contextlib.AbstractContextManager[None]:
    """Raise :class:`Hang` in the main thread if the block runs longer than ``seconds``."""
    return time_limit(seconds, lambda: Hang(f"still running after {seconds:g} s"))


def judge(out: Outcome, memory_limit: int | None = None) -> Outcome:
    """Set ``out.failure`` if the outcome breaks the contract."""
    if out.failure:
        return out
    text = out.stdout + out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    if TRACEBACK in text:
        out.failure, out.detail = "traceback", out.stderr[-2000:]
    elif out.code == 3:
        out.failure, out.detail = "internal", out.stderr.strip()[:500]
    elif out.code not in (0, 1, 2):
        out.failure, out.detail = "exit", f"exit code {out.code}: {out.stderr.strip()[:300]}"
    elif out.code == 2 and (len(lines) != 1 or not lines[0].startswith("replay: error: ")):
        out.failure, out.detail = "stderr", f"exit 2 with stderr {out.stderr[:300]!r}"
    elif out.code == 1 and not (out.stdout.strip() or lines):
        out.failure, out.detail = "stderr", "exit 1 without saying what differs"
    elif "MemoryError" in text:  # the address-space cap (see limit_memory) was hit
        out.failure, out.detail = "memory", "MemoryError: " + text.strip()[-300:]
    elif memory_limit is not None and out.peak_bytes > memory_limit:
        out.failure = "memory"
        out.detail = f"peak {out.peak_bytes / 2**20:.1f} MiB > {memory_limit / 2**20:.0f} MiB"
    return out


def run_inprocess(
    argv: Sequence[str], *, timeout: float = 30.0, memory_limit: int | None = None
) -> Outcome:
    """``replaykit.cli.main.main(argv)`` with output captured, under watchdog and meter.

    Memory is tracemalloc's peak during the call when tracing is on (see
    :func:`start_memory_meter`; it slows a call down about four times), else 0.
    """
    from replaykit.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    tracing = tracemalloc.is_tracing()
    if tracing:
        tracemalloc.reset_peak()
    started = time.perf_counter()
    code: int | None = None
    failure = detail = ""
    try:
        with watchdog(timeout), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as e:  # argparse
                code = e.code if isinstance(e.code, int) else 2
    except Hang as e:
        failure, detail = "hang", str(e)
    except BaseException as e:  # escaped main(): what a terminal would show as a traceback
        failure = "traceback"
        detail = "".join(traceback.format_exception(e))[-3000:]
    seconds = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1] if tracing else 0
    result = Outcome(argv[0], code, seconds, peak, out.getvalue(), err.getvalue(), failure, detail)
    return judge(result, memory_limit)


def run_subprocess(argv: Sequence[str], *, timeout: float = 60.0) -> Outcome:
    """``python -m replaykit.cli.main ARGV`` as a real process (what a terminal sees)."""
    started = time.perf_counter()
    try:
        r = subprocess.run(
            [sys.executable, "-m", "replaykit.cli.main", *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=ROOT,
            env={**os.environ, "COLUMNS": "120"},
        )
    except subprocess.TimeoutExpired:
        return Outcome(
            argv[0],
            None,
            time.perf_counter() - started,
            0,
            "",
            "",
            "hang",
            f"subprocess still running after {timeout:g} s",
        )
    return judge(
        Outcome(argv[0], r.returncode, time.perf_counter() - started, 0, r.stdout, r.stderr)
    )


@contextlib.contextmanager
def limit_memory(extra: int) -> Iterator[None]:
    """Cap this process's address space at its current size plus ``extra`` bytes.

    Any allocation past the cap raises MemoryError, which :func:`judge` counts as a memory
    failure, so a blow-up fails fast instead of swapping. Restored on exit.
    """
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _address_space() + extra
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _address_space() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def start_memory_meter() -> None:
    """Trace allocations (needed by :func:`run_inprocess` to report peaks)."""
    if not tracemalloc.is_tracing():
        tracemalloc.start(1)


def peak_rss_bytes() -> int:
    """Peak resident set size of this process (Linux reports KiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def make_sources(
    directory: Path,
    kinds: Sequence[str] = ("oracle", "stop_sign", "stop_sign_advanced", "lane_change"),
) -> dict[str, Path]:
    """Record golden traces with ``replay run`` (simulated clock, no network) into ``directory``.

    ``oracle`` is the 30-tick example (``oracle_short``: 8 ticks); the others use the
    policy LLM backend.
    """
    argv = {
        "oracle": ["run", "oracle"],
        "oracle_short": ["run", "oracle", "--ticks", "8"],
        "stop_sign": ["run", "stop_sign", "--llm", "policy"],
        "stop_sign_advanced": ["run", "stop_sign", "--llm", "policy", "--driver", "advanced"],
        "lane_change": ["run", "lane_change", "--llm", "policy"],
    }
    directory.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    for kind in kinds:
        path = directory / f"{kind}.mcap"
        res = run_inprocess([*argv[kind], "-o", str(path)], timeout=120)
        if res.code != 0 or res.failure:
            raise RuntimeError(f"recording {kind} failed: {res.label}: {res.stderr.strip()}")
        out[kind] = path
    return out
