"""Crash campaign: kill live recordings at random moments, then recover and verify.

Each trial starts ``replay run stop_sign --realtime --record F --echo-tags`` (the hidden
``--echo-tags`` prints ``tag <time_ns> <microstep>`` per ended tag) with the embedded
llama.cpp backend or the policy backend, lets it run for a random wall-clock time, and
SIGKILLs it. Then ``replay recover F -o R`` must succeed, ``replay verify R`` must pass on
the prefix, and the prefix may end at most one logical second before the last tag the child
reported (DESIGN.md 5: chunks are flushed at least once per logical second). SIGINT trials
instead expect exit 130 and a complete trace (footer, summary ``stopped_by=interrupt``)
that verifies.

Sizes: the full campaign (this script's default) kills 12 policy-backend and 12
embedded-backend recordings and interrupts 2 of each; ``tests/slow/test_crash_campaign.py``
kills 4 policy and 1 embedded recording and interrupts 1.

    python -m tools.campaigns.crash [--policy-kills N] [--embedded-kills N] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tools.campaigns`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tools.campaigns.common import ROOT, run_inprocess

SEC = 1_000_000_000
BACKENDS = {"policy": ["--llm", "policy"], "embedded": []}


@dataclass
class Trial:
    """One recording stopped by a signal, and what recovery and verification made of it."""

    backend: str
    signal: str
    delay: float  # wall seconds after the first reported tag
    reported: int | None = None  # time of the last tag the child reported (ns)
    tags_reported: int = 0
    child_exit: int | None = None
    recovered_end: int | None = None
    recovered: bool = False
    verified: bool = False
    complete: bool = False  # SIGINT: footer and summary present, stopped_by=interrupt
    problem: str = ""
    messages: list[str] = field(default_factory=list)

    @property
    def lost_ns(self) -> int | None:
        """Logical time between the last reported tag and the end of what survived."""
        if self.reported is None or self.recovered_end is None:
            return None
        return max(0, self.reported - self.recovered_end)

    @property
    def ok(self) -> bool:
        """The trial met every requirement."""
        return not self.problem


class _TagReader:
    """Reads the child's ``tag`` lines on a thread, so the kill moment is independent."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.tags: list[int] = []
        self.first = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            parts = line.split()
            if len(parts) == 3 and parts[0] == "tag":
                self.tags.append(int(parts[1]))
                self.first.set()

    def finish(self, timeout: float = 30.0) -> None:
        """Wait until the child's stdout is closed (every line it wrote has been read)."""
        self.thread.join(timeout)


def _start(backend: str, path: Path) -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "replaykit.cli.main", "run", "stop_sign", "--realtime",
            "--record", str(path), "--echo-tags", *BACKENDS[backend]]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def trial(backend: str, sig: signal.Signals, delay: float, work: Path, index: int,
          startup_timeout: float = 180.0) -> Trial:
    """Record, wait ``delay`` s after the first tag, send ``sig``, then recover/verify."""
    t = Trial(backend, sig.name, delay)
    path = work / f"{backend}-{index}.mcap"
    out = work / f"{backend}-{index}.recovered.mcap"
    proc = _start(backend, path)
    reader = _TagReader(proc)
    try:
        if not reader.first.wait(startup_timeout):
            t.problem = f"no tag reported within {startup_timeout:g} s"
            return t
        time.sleep(delay)
        if proc.poll() is not None:
            t.problem = f"the run ended (exit {proc.returncode}) before the signal"
            return t
        proc.send_signal(sig)
        t.child_exit = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.finish()
        stderr = proc.stderr.read() if proc.stderr else ""
        if proc.stderr:
            proc.stderr.close()
    t.tags_reported = len(reader.tags)
    t.reported = reader.tags[-1] if reader.tags else None
    if "Traceback" in stderr:
        t.problem = "the child printed a traceback: " + stderr.strip().splitlines()[-1]
        return t
    if sig == signal.SIGINT:
        _check_interrupted(t, path, stderr)
    else:
        _check_killed(t, path, out)
    for p in (path, out):
        if p.exists():
            p.unlink()
    return t


def _check_killed(t: Trial, path: Path, out: Path) -> None:
    if t.child_exit != -signal.SIGKILL:
        t.problem = f"child exit {t.child_exit}, expected death by SIGKILL"
        return
    rec = run_inprocess(["recover", str(path), "-o", str(out), "--json"], timeout=120)
    t.messages.append(f"recover: {rec.label} {rec.stderr.strip()}")
    if rec.code != 0 or rec.failure:
        t.problem = f"recover: {rec.label}: {rec.stderr.strip()}"
        return
    t.recovered = True
    t.recovered_end = int(json.loads(rec.stdout)["end_tag"][0])
    ver = run_inprocess(["verify", str(out)], timeout=300)
    t.messages.append(f"verify: {ver.label} {ver.stdout.strip()[:200]}")
    if ver.code != 0 or ver.failure:
        t.problem = f"verify of the recovered prefix: {ver.label}: {ver.stdout.strip()[:300]}"
        return
    t.verified = True
    lost = t.lost_ns
    if lost is not None and lost > SEC:
        t.problem = f"lost {lost / SEC:.3f} s of logical time (more than 1 s)"


def _check_interrupted(t: Trial, path: Path, stderr: str) -> None:
    if t.child_exit != 130:
        t.problem = f"child exit {t.child_exit} after SIGINT, expected 130: {stderr.strip()}"
        return
    info = run_inprocess(["info", str(path), "--json"], timeout=120)
    if info.code != 0:  # a complete trace reads without tolerance: footer present
        t.problem = f"info after SIGINT: {info.label}: {info.stderr.strip()}"
        return
    from replaykit.trace.reader import read_trace

    trace = read_trace(str(path))
    summary = trace.summary
    if summary is None or summary.stopped_by != "interrupt":
        t.problem = f"summary {summary!r}: expected stopped_by=interrupt"
        return
    t.complete = True
    t.recovered_end = trace.end_tag.time
    if t.reported is not None and trace.end_tag.time < t.reported:
        t.problem = (f"the interrupted trace ends at {trace.end_tag.time} before the last "
                     f"reported tag {t.reported}")
        return
    ver = run_inprocess(["verify", str(path)], timeout=300)
    if ver.code != 0 or ver.failure:
        t.problem = f"verify after SIGINT: {ver.label}: {ver.stdout.strip()[:300]}"
        return
    t.verified = True


@dataclass
class Settings:
    """How many trials of each kind, and the spread of the kill moments."""

    policy_kills: int = 12
    embedded_kills: int = 12
    policy_interrupts: int = 2
    embedded_interrupts: int = 2
    seed: int = 7
    #: Kill moments: uniform in [0, max] wall seconds after the first tag.
    policy_max_delay: float = 13.0  # the policy run takes ~14.5 s of wall time
    embedded_max_delay: float = 40.0  # the embedded run is slower than real time


def campaign(settings: Settings) -> list[Trial]:
    """Run every trial; return them in order."""
    rng = random.Random(settings.seed)
    plan: list[tuple[str, signal.Signals, float]] = []
    for backend, kills, ints, top in (
        ("policy", settings.policy_kills, settings.policy_interrupts, settings.policy_max_delay),
        ("embedded", settings.embedded_kills, settings.embedded_interrupts,
         settings.embedded_max_delay),
    ):
        plan += [(backend, signal.SIGKILL, rng.uniform(0.0, top)) for _ in range(kills)]
        plan += [(backend, signal.SIGINT, rng.uniform(0.5, top / 2)) for _ in range(ints)]
    with tempfile.TemporaryDirectory(prefix="replaykit-crash-") as tmp:
        return [trial(b, s, d, Path(tmp), i) for i, (b, s, d) in enumerate(plan)]


def render(trials: list[Trial], wall: float) -> None:
    """Print the campaign's figures with rich."""
    from rich.console import Console
    from rich.table import Table

    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    con.rule("[bold]replaykit crash campaign")
    t = Table(title="trials")
    for col in ("#", "backend", "signal", "after first tag", "tags seen", "last seen",
                "prefix ends", "lost", "recovered", "verified", "result"):
        t.add_column(col, justify="left" if col in ("backend", "signal", "result") else "right")
    for i, tr in enumerate(trials):
        lost = tr.lost_ns
        t.add_row(
            str(i), tr.backend, tr.signal, f"{tr.delay:.2f} s", str(tr.tags_reported),
            "-" if tr.reported is None else f"{tr.reported / SEC:.1f} s",
            "-" if tr.recovered_end is None else f"{tr.recovered_end / SEC:.1f} s",
            "-" if lost is None else f"{lost / SEC:.2f} s",
            "yes" if tr.recovered or tr.complete else "no", "yes" if tr.verified else "no",
            "[green]ok[/]" if tr.ok else f"[red]{tr.problem[:60]}[/]",
        )
    con.print(t)
    figures = Table(title="figures", show_header=False)
    figures.add_column()
    figures.add_column(justify="right")
    for backend in ("policy", "embedded", "all"):
        kills = [tr for tr in trials if tr.signal == "SIGKILL"
                 and (backend == "all" or tr.backend == backend)]
        ints = [tr for tr in trials if tr.signal == "SIGINT"
                and (backend == "all" or tr.backend == backend)]
        if not kills and not ints:
            continue
        lost = [tr.lost_ns / SEC for tr in kills if tr.lost_ns is not None]
        figures.add_row(f"[bold]{backend}[/]", "")
        figures.add_row("  kills", str(len(kills)))
        figures.add_row("  recovered", str(sum(tr.recovered for tr in kills)))
        figures.add_row("  verified", str(sum(tr.verified for tr in kills)))
        if lost:
            figures.add_row("  lost logical time max / median",
                            f"{max(lost):.2f} s / {statistics.median(lost):.2f} s")
        figures.add_row("  SIGINT: complete and verified",
                        f"{sum(tr.complete and tr.verified for tr in ints)} of {len(ints)}")
    figures.add_row("failed trials", str(sum(not tr.ok for tr in trials)))
    figures.add_row("wall time", f"{wall:.0f} s")
    con.print(figures)
    for tr in trials:
        if not tr.ok:
            con.print(f"[red]{tr.backend} {tr.signal} after {tr.delay:.2f} s:[/] {tr.problem}",
                      markup=True, soft_wrap=True)


def main(argv: list[str] | None = None) -> int:
    """Command line of the campaign; exit 0 when every trial passed."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    s = Settings()
    p.add_argument("--policy-kills", type=int, default=s.policy_kills)
    p.add_argument("--embedded-kills", type=int, default=s.embedded_kills)
    p.add_argument("--policy-interrupts", type=int, default=s.policy_interrupts)
    p.add_argument("--embedded-interrupts", type=int, default=s.embedded_interrupts)
    p.add_argument("--seed", type=int, default=s.seed)
    a = p.parse_args(argv)
    settings = Settings(a.policy_kills, a.embedded_kills, a.policy_interrupts,
                        a.embedded_interrupts, a.seed)
    started = time.perf_counter()
    trials = campaign(settings)
    render(trials, time.perf_counter() - started)
    return 0 if all(tr.ok for tr in trials) else 1


if __name__ == "__main__":
    sys.exit(main())
