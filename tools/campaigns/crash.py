"""Crash campaign: kill live recordings at random moments, then recover and verify.

Each trial starts ``replay run stop_sign --realtime -o F --echo-tags`` (the hidden
``--echo-tags`` prints ``tag <time_ns> <microstep>`` per ended tag) with the embedded
llama.cpp backend or the policy backend and SIGKILLs it at a random moment: after a random
number of reported tags plus a random fraction of a tag period, so a kill lands anywhere
(inside an LLM call or a chunk write included) whatever the speed of the machine. Then
``replay recover F -o R`` must succeed, ``replay verify R`` must pass on the prefix, and the
prefix may end at most one logical second before the last tag the child reported
(DESIGN.md 5: chunks are flushed at least once per logical second). A kill before the first
flush (under one logical second) leaves no complete tag: that is within the bound and
counted separately as an "empty prefix". SIGINT trials instead expect exit 130 and a
complete trace (footer, summary ``stopped_by=interrupt``) that verifies.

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
#: stop_sign ends after 169 tags (14.2 s logical, one tag per 100 ms and a few extra).
STOP_SIGN_TAGS = 169


@dataclass
class Trial:
    """One recording stopped by a signal, and what recovery and verification made of it."""

    backend: str
    signal: str
    after_tags: int  # the signal follows the child's report of this many tags...
    jitter: float  # ...by this many wall seconds
    reported: int | None = None  # time of the last tag the child reported (ns)
    tags_reported: int = 0
    child_exit: int | None = None
    recovered_end: int | None = None
    recovered: bool = False
    verified: bool = False
    complete: bool = False  # SIGINT: footer and summary present, stopped_by=interrupt
    empty: bool = False  # SIGKILL before the first flush: nothing to recover, within bound
    problem: str = ""
    messages: list[str] = field(default_factory=list)

    @property
    def lost_ns(self) -> int | None:
        """Logical time between the last reported tag and the end of what survived."""
        if self.reported is None:
            return None
        if self.empty:
            return self.reported  # nothing survived: everything up to it is lost
        if self.recovered_end is None:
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
        self.closed = False
        self.changed = threading.Condition()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            parts = line.split()
            if len(parts) == 3 and parts[0] == "tag":
                with self.changed:
                    self.tags.append(int(parts[1]))
                    self.changed.notify_all()
        with self.changed:
            self.closed = True
            self.changed.notify_all()

    def wait_for(self, n: int, timeout: float) -> bool:
        """Wait until ``n`` tags were reported (False: timeout, or the output ended first)."""
        with self.changed:
            self.changed.wait_for(lambda: len(self.tags) >= n or self.closed, timeout)
            return len(self.tags) >= n

    def finish(self, timeout: float = 30.0) -> None:
        """Wait until the child's stdout is closed (every line it wrote has been read)."""
        self.thread.join(timeout)


def _default_sigint() -> None:
    # A shell without job control starts background jobs with SIGINT ignored, and Python
    # installs no KeyboardInterrupt handler then: give the child the default disposition.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(backend: str, path: Path) -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "replaykit.cli.main", "run", "stop_sign", "--realtime"]
    argv += ["-o", str(path), "--echo-tags", *BACKENDS[backend]]
    return subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=_default_sigint,
    )


def trial(
    backend: str,
    sig: signal.Signals,
    after_tags: int,
    jitter: float,
    work: Path,
    index: int,
    timeout: float = 900.0,
) -> Trial:
    """Record; ``jitter`` s after the ``after_tags``-th reported tag send ``sig``; then
    recover and verify."""
    t = Trial(backend, sig.name, after_tags, jitter)
    path = work / f"{backend}-{index}.mcap"
    out = work / f"{backend}-{index}.recovered.mcap"
    proc = _start(backend, path)
    reader = _TagReader(proc)
    stderr = ""
    try:
        if not reader.wait_for(after_tags, timeout):
            t.problem = f"{after_tags} tags not reported within {timeout:g} s"
            return t
        time.sleep(jitter)
        if proc.poll() is not None:
            t.problem = f"the run ended (exit {proc.returncode}) before the signal"
            return t
        proc.send_signal(sig)
        t.child_exit = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.finish()
        if proc.stderr:
            stderr = proc.stderr.read()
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
    if (
        rec.code == 2
        and "no complete tag survived" in rec.stderr
        and t.reported is not None
        and t.reported < SEC
    ):
        t.empty = True  # killed before the first flush: less than a second lost
        return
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
        t.problem = (
            f"the interrupted trace ends at {trace.end_tag.time} before the last "
            f"reported tag {t.reported}"
        )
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
    #: Kill after a uniform number of tags in [1, max]: the policy run reaches all 169
    #: tags in ~15 s; the embedded one takes minutes on a busy machine.
    policy_max_tags: int = STOP_SIGN_TAGS - 5
    embedded_max_tags: int = 100
    policy_min_tags: int = 1
    embedded_min_tags: int = 1
    #: Then wait a uniform fraction of this (wall seconds; a tag period is 100 ms).
    max_jitter: float = 0.1


def campaign(settings: Settings) -> list[Trial]:
    """Run every trial; return them in order."""
    rng = random.Random(settings.seed)
    plan: list[tuple[str, signal.Signals, int, float]] = []
    s = settings
    for backend, kills, ints, low, top in (
        ("policy", s.policy_kills, s.policy_interrupts, s.policy_min_tags, s.policy_max_tags),
        (
            "embedded",
            s.embedded_kills,
            s.embedded_interrupts,
            s.embedded_min_tags,
            s.embedded_max_tags,
        ),
    ):
        for sig, n in ((signal.SIGKILL, kills), (signal.SIGINT, ints)):
            plan += [
                (backend, sig, rng.randint(low, top), rng.uniform(0, s.max_jitter))
                for _ in range(n)
            ]
    with tempfile.TemporaryDirectory(prefix="replaykit-crash-") as tmp:
        return [trial(b, s, k, j, Path(tmp), i) for i, (b, s, k, j) in enumerate(plan)]


def _s(ns: int | None) -> str:
    return "-" if ns is None else f"{ns / SEC:.1f} s"


def render(trials: list[Trial], wall: float) -> None:
    """Print the campaign's figures with rich."""
    from rich.console import Console
    from rich.table import Table

    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    con.rule("[bold]replaykit crash campaign")
    t = Table(title="trials")
    cols: tuple[str, ...] = ("#", "backend", "signal", "after tag", "tags seen", "last seen")
    cols += ("prefix ends", "lost", "recovered", "verified", "result")
    for col in cols:
        t.add_column(col, justify="left" if col in ("backend", "signal", "result") else "right")
    for i, tr in enumerate(trials):
        lost = tr.lost_ns
        t.add_row(
            str(i),
            tr.backend,
            tr.signal,
            f"{tr.after_tags} +{tr.jitter * 1000:.0f} ms",
            str(tr.tags_reported),
            _s(tr.reported),
            "empty" if tr.empty else _s(tr.recovered_end),
            "-" if lost is None else f"{lost / SEC:.2f} s",
            "yes" if tr.recovered or tr.complete else "no",
            "yes" if tr.verified else "no",
            "[green]ok[/]" if tr.ok else "[red]failed[/]",
        )
    con.print(t)
    figures = Table(title="figures", show_header=False)
    figures.add_column()
    figures.add_column(justify="right")
    for backend in ("policy", "embedded", "all"):
        mine = [tr for tr in trials if backend == "all" or tr.backend == backend]
        kills = [tr for tr in mine if tr.signal == "SIGKILL"]
        ints = [tr for tr in mine if tr.signal == "SIGINT"]
        if not mine:
            continue
        losses = [tr.lost_ns / SEC for tr in kills if tr.lost_ns is not None]
        figures.add_row(f"[bold]{backend}[/]", "")
        figures.add_row("  kills", str(len(kills)))
        figures.add_row("  recovered", str(sum(tr.recovered for tr in kills)))
        figures.add_row("  verified", str(sum(tr.verified for tr in kills)))
        figures.add_row("  empty prefix (killed < 1 s)", str(sum(tr.empty for tr in kills)))
        if losses:
            figures.add_row(
                "  lost logical time max / median",
                f"{max(losses):.2f} s / {statistics.median(losses):.2f} s",
            )
        figures.add_row(
            "  SIGINT: complete and verified",
            f"{sum(tr.complete and tr.verified for tr in ints)} of {len(ints)}",
        )
    figures.add_row("failed trials", str(sum(not tr.ok for tr in trials)))
    figures.add_row("wall time", f"{wall:.0f} s")
    con.print(figures)
    for i, tr in enumerate(trials):
        if not tr.ok:
            con.print(f"#{i} {tr.backend} {tr.signal}: {tr.problem}", markup=False, soft_wrap=True)


def main(argv: list[str] | None = None) -> int:
    """Command line of the campaign; exit 0 when every trial passed."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    s = Settings()
    p.add_argument("--policy-kills", type=int, default=s.policy_kills)
    p.add_argument("--embedded-kills", type=int, default=s.embedded_kills)
    p.add_argument("--policy-interrupts", type=int, default=s.policy_interrupts)
    p.add_argument("--embedded-interrupts", type=int, default=s.embedded_interrupts)
    p.add_argument("--embedded-max-tags", type=int, default=s.embedded_max_tags)
    p.add_argument("--seed", type=int, default=s.seed)
    a = p.parse_args(argv)
    settings = Settings(
        policy_kills=a.policy_kills,
        embedded_kills=a.embedded_kills,
        policy_interrupts=a.policy_interrupts,
        embedded_interrupts=a.embedded_interrupts,
        embedded_max_tags=a.embedded_max_tags,
        seed=a.seed,
    )
    started = time.perf_counter()
    trials = campaign(settings)
    render(trials, time.perf_counter() - started)
    return 0 if all(tr.ok for tr in trials) else 1


if __name__ == "__main__":
    sys.exit(main())
