"""Corruption campaign: damaged and crafted traces against every command that reads one.

For each mutated file (see :mod:`.mutations`) it runs ``replay verify``, ``info``,
``doctor``, ``diff`` (against the original), ``explain``, ``timeline``, ``whatif``,
``sweep``, ``plot``, ``shrink`` and ``recover -o`` in-process through
``replaykit.cli.main.main`` with output captured, each under a watchdog (a hang fails) and
tracemalloc (a peak over the limit fails), then ``verify`` on whatever ``recover`` and
``whatif`` wrote. The forensics commands run bounded (a coarse sweep tolerance, a few shrink
runs, a low-resolution plot). A
sample also runs as real subprocesses, to prove that no traceback reaches a terminal.
Every run must end with exit 0, 1 or 2, and exit 2 with exactly one ``replay: error:``
line on stderr; a traceback, exit 3 (internal error), a hang or a memory blow-up fails the
campaign.

Sizes: the full campaign (this script's default) tries 5,000 mutations and runs every
100th as subprocesses; ``tests/slow/test_corruption.py`` tries 300 in the normal suite.

    python -m tools.campaigns.corruption [--mutations N] [--seed S] [--workers W]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import random
import re
import shutil
import sys
import tempfile
import time
import tracemalloc
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file: make ``tools.campaigns`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tools.campaigns.common import (
    Outcome,
    limit_memory,
    make_sources,
    peak_rss_bytes,
    run_inprocess,
    run_subprocess,
    start_memory_meter,
)
from tools.campaigns.mutations import Mutant, Source, mutate, plan

COMMANDS = (
    "verify",
    "info",
    "doctor",
    "diff",
    "explain",
    "timeline",
    "whatif",
    "sweep",
    "plot",
    "shrink",
    "recover",
    "verify(recovered)",
    "verify(whatif)",
)
#: The commands also run as real subprocesses on a sample (the slow forensics ones are
#: covered in-process: a subprocess adds only the interpreter's start).
SUBPROCESS_COMMANDS = (
    "verify",
    "info",
    "doctor",
    "diff",
    "explain",
    "timeline",
    "whatif",
    "recover",
)
#: How often each source is the one mutated (the oracle trace is the quickest to replay).
SOURCE_WEIGHTS = {
    "oracle": 6,
    "lane_change": 2,
    "stop_sign": 1,
    "stop_sign_advanced": 1,
    "oracle_short": 8,
}


@dataclass
class Settings:
    """Campaign size and limits."""

    mutations: int = 5000
    seed: int = 1
    workers: int = max(1, min(4, os.cpu_count() or 1))
    subprocess_every: int = 100
    timeout: float = 30.0
    memory_limit: int = 256 * 2**20  # tracemalloc peak per command, on traced files
    address_space: int = 1 * 2**30  # extra address space a command may map (RLIMIT_AS)
    trace_every: int = 25  # measure every Nth file with tracemalloc (4x slower)
    keep: str | None = None  # directory to copy failing inputs into
    classes: tuple[str, ...] = ()  # only these mutation classes (default: all)
    progress: int = 0  # print a progress line to stderr every N files (0: never)
    weights: dict[str, int] = field(default_factory=lambda: dict(SOURCE_WEIGHTS))
    sources: tuple[str, ...] = ()  # only these golden traces (default: all)


@dataclass
class Run:
    """One command on one mutated file."""

    command: str
    label: str
    seconds: float
    peak: int
    failure: str
    detail: str
    message: str  # the stderr line of an exit 2, path removed
    subprocess: bool = False


@dataclass
class FileResult:
    """Everything run on one mutated file."""

    index: int
    cls: str
    detail: str
    source: str
    seconds: float
    runs: list[Run] = field(default_factory=list)
    kept: str = ""


@dataclass
class Report:
    """Aggregated figures of a campaign."""

    settings: Settings
    sources: dict[str, int]
    files: list[FileResult]
    wall: float
    rss: int

    @property
    def runs(self) -> list[Run]:
        """Every command run."""
        return [r for f in self.files for r in f.runs]

    def count(self, failure: str) -> int:
        """How many runs failed with ``failure``."""
        return sum(r.failure == failure for r in self.runs)

    @property
    def failures(self) -> list[tuple[FileResult, Run]]:
        """(file, run) of every run that broke the contract."""
        return [(f, r) for f in self.files for r in f.runs if r.failure]


# ----------------------------------------------------------------------------- workers

_STATE: dict[str, Any] = {}


def _init(sources: dict[str, str], workdir: str, settings: Settings) -> None:
    _STATE["sources"] = {name: Source.load(name, path) for name, path in sources.items()}
    _STATE["workdir"] = workdir
    _STATE["settings"] = settings


def _message(o: Outcome, paths: list[str]) -> str:
    lines = [ln for ln in o.stderr.splitlines() if ln.startswith("replay: error: ")]
    if not lines:
        return ""
    text = lines[0][len("replay: error: ") :]
    for p in paths:
        text = text.replace(p, "<file>")
    return re.sub(r"\d{3,}", "N", text)[:110]


def _record(o: Outcome, command: str, paths: list[str], sub: bool = False) -> Run:
    return Run(
        command,
        o.label,
        o.seconds,
        o.peak_bytes,
        o.failure,
        o.detail,
        _message(o, paths) if o.code == 2 else "",
        sub,
    )


def _cleanup(path: str) -> None:
    if os.path.islink(path) or os.path.isfile(path) or _is_fifo(path):
        os.unlink(path)
    elif os.path.isdir(path):
        shutil.rmtree(path)


def _is_fifo(path: str) -> bool:
    import stat

    try:
        return stat.S_ISFIFO(os.lstat(path).st_mode)
    except OSError:
        return False


def run_file(job: tuple[int, str, str, int, bool]) -> FileResult:
    """Make mutation ``index`` and run every command on it (in a worker)."""
    index, cls, source, seed, as_subprocess = job
    settings: Settings = _STATE["settings"]
    src: Source = _STATE["sources"][source]
    work = Path(_STATE["workdir"])
    dst = str(work / f"m{index}.mcap")
    out = str(work / f"m{index}.recovered.mcap")
    rng = random.Random(seed)
    started = time.perf_counter()
    try:
        mutant: Mutant = mutate(rng, cls, src, dst)
    except Exception as e:  # a bug in the campaign itself, not in replaykit
        raise RuntimeError(f"mutation {index} ({cls}) failed: {e!r}") from e
    edited = str(work / f"m{index}.whatif.mcap")
    shrunk = str(work / f"m{index}.shrunk.mcap")
    figure = str(work / f"m{index}.png")
    swept = str(work / f"m{index}.sweep")
    argvs = {
        "verify": ["verify", dst],
        "info": ["info", dst],
        "doctor": ["doctor", dst],
        "diff": ["diff", dst, src.path],
        "explain": ["explain", dst],
        "timeline": ["timeline", dst, "--around", "1s", "--window", "1"],
        "whatif": ["whatif", dst, "--set", "latency-scale=1.5", "-o", edited],
        "sweep": ["sweep", dst, "--latency-scale", "0.5..2", "--tolerance", "0.5", "-o", swept],
        "plot": ["plot", dst, "-o", figure, "--dpi", "10"],
        "shrink": ["shrink", dst, "--property", "safety", "--max-runs", "4", "-o", shrunk],
        "recover": ["recover", dst, "-o", out],
    }
    paths = [dst, out, edited, shrunk, figure, swept, src.path]
    result = FileResult(index, mutant.cls, mutant.detail, source, 0.0)
    written: dict[str, str] = {}
    traced = settings.trace_every > 0 and index % settings.trace_every == 0
    if traced:
        start_memory_meter()
    with limit_memory(settings.address_space):
        for command, argv in argvs.items():
            o = run_inprocess(argv, timeout=settings.timeout, memory_limit=settings.memory_limit)
            result.runs.append(_record(o, command, paths))
            if command in ("recover", "whatif") and o.code == 0:
                written[command] = out if command == "recover" else edited
        for command, path in written.items():
            name = "verify(recovered)" if command == "recover" else "verify(whatif)"
            o = run_inprocess(
                ["verify", path], timeout=settings.timeout, memory_limit=settings.memory_limit
            )
            result.runs.append(_record(o, name, paths))
    if traced:
        tracemalloc.stop()
    if as_subprocess:
        for command in SUBPROCESS_COMMANDS:
            argv = argvs[command]
            o = run_subprocess(argv, timeout=max(60.0, settings.timeout * 2))
            result.runs.append(_record(o, command, paths, sub=True))
    result.seconds = time.perf_counter() - started
    if any(r.failure for r in result.runs) and settings.keep:
        os.makedirs(settings.keep, exist_ok=True)
        kept = os.path.join(settings.keep, f"m{index}-{mutant.cls}.mcap")
        if os.path.isfile(dst) and not os.path.islink(dst):
            shutil.copyfile(dst, kept)
            result.kept = kept
    for path in paths[:-1]:
        _cleanup(path)
    return result


# ------------------------------------------------------------------------------ driver


def campaign(settings: Settings, sources: dict[str, Path] | None = None) -> Report:
    """Run a campaign; record golden sources first unless given."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="replaykit-corruption-") as tmp:
        if sources is None:
            sources = make_sources(Path(tmp) / "sources")
        work = Path(tmp) / "work"
        work.mkdir()
        rng = random.Random(settings.seed)
        names = [n for n in SOURCE_WEIGHTS if n in sources] or sorted(sources)
        names = [n for n in names if not settings.sources or n in settings.sources]
        weights = [settings.weights.get(n, 1) for n in names]
        classes = plan(settings.mutations, rng, settings.classes)
        jobs = [
            (
                i,
                cls,
                rng.choices(names, weights)[0],
                rng.randrange(2**32),
                settings.subprocess_every > 0 and i % settings.subprocess_every == 0,
            )
            for i, cls in enumerate(classes)
        ]
        init_args = ({n: str(p) for n, p in sources.items()}, str(work), settings)
        if settings.workers <= 1:
            _init(*init_args)
            files = [run_file(j) for j in jobs]
            rss = peak_rss_bytes()
        else:
            ctx = multiprocessing.get_context("fork")
            with ctx.Pool(settings.workers, _init, init_args) as pool:
                files = []
                for done in pool.imap_unordered(run_file, jobs, chunksize=4):
                    files.append(done)
                    if settings.progress and len(files) % settings.progress == 0:
                        bad = sum(1 for f in files for r in f.runs if r.failure)
                        print(
                            f"{len(files)}/{len(jobs)} files, {bad} failing runs, "
                            f"{time.perf_counter() - started:.0f} s",
                            file=sys.stderr,
                            flush=True,
                        )
                rss = max(pool.map(_rss, range(settings.workers * 4)))
        files.sort(key=lambda f: f.index)
        sizes = {n: p.stat().st_size for n, p in sources.items()}
    return Report(settings, sizes, files, time.perf_counter() - started, rss)


def _rss(_: int) -> int:
    return peak_rss_bytes()


# ----------------------------------------------------------------------------- figures


def render(report: Report) -> None:
    """Print the campaign's figures with rich."""
    from rich.console import Console
    from rich.table import Table

    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    runs = [r for r in report.runs if not r.subprocess]
    subs = [r for r in report.runs if r.subprocess]
    con.rule("[bold]replaykit corruption campaign")
    con.print("sources: " + ", ".join(f"{n} ({s:,} bytes)" for n, s in report.sources.items()))

    by_cls: dict[str, Counter[str]] = defaultdict(Counter)
    per_cls: Counter[str] = Counter()
    for f in report.files:
        per_cls[f.cls] += 1
        for r in f.runs:
            if not r.subprocess:
                by_cls[f.cls][r.label] += 1
    labels = ["exit 0", "exit 1", "exit 2"]
    t = Table(title="outcomes by mutation class (in-process command runs)")
    for col in ("class", "mutations", *labels, "failures"):
        t.add_column(col, justify="left" if col == "class" else "right")
    for cls in sorted(per_cls, key=lambda c: -per_cls[c]):
        c = by_cls[cls]
        bad = sum(v for k, v in c.items() if k not in labels)
        t.add_row(
            cls, str(per_cls[cls]), *(str(c[k]) for k in labels), f"[red]{bad}[/]" if bad else "0"
        )
    con.print(t)

    t = Table(title="outcomes by command")
    cols = (
        "command",
        "runs",
        *labels,
        "internal",
        "traceback",
        "hang",
        "memory",
        "stderr",
        "max s",
        "max MiB",
    )
    for col in cols:
        t.add_column(col, justify="left" if col == "command" else "right")
    for group, name in ((runs, ""), (subs, " [subprocess]")):
        for command in COMMANDS:
            rs = [r for r in group if r.command == command]
            if not rs:
                continue
            c = Counter(r.label for r in rs)
            t.add_row(
                command + name,
                str(len(rs)),
                *(str(c[k]) for k in labels),
                *(str(c[k]) for k in ("internal", "traceback", "hang", "memory", "stderr")),
                f"{max(r.seconds for r in rs):.2f}",
                f"{max(r.peak for r in rs) / 2**20:.1f}" if not name else "-",
            )
    con.print(t)

    flips: dict[str, Counter[str]] = defaultdict(Counter)
    for f in report.files:
        if f.cls.startswith("bitflip"):
            kind = f.detail.split(":")[0] + (" +crc" if f.cls.endswith("+crc") else "")
            flips[kind][f.runs[0].label] += 1
    t = Table(title="bit flips by record type (verify's exit)")
    for col in ("record type", "flips", *labels, "failures"):
        t.add_column(col, justify="left" if col == "record type" else "right")
    for kind in sorted(flips):
        c = flips[kind]
        t.add_row(
            kind,
            str(sum(c.values())),
            *(str(c[k]) for k in labels),
            str(sum(v for k, v in c.items() if k not in labels)),
        )
    con.print(t)

    messages = Counter(r.message for r in runs if r.message)
    t = Table(title=f"most frequent exit-2 messages ({len(messages)} distinct)")
    t.add_column("runs", justify="right")
    t.add_column("replay: error: <file>: ...")
    for msg, n in messages.most_common(15):
        t.add_row(str(n), msg.removeprefix("<file>: "))
    con.print(t)

    slowest = max(report.files, key=lambda f: f.seconds)
    peak = max(runs, key=lambda r: r.peak)
    traced = sum(1 for f in report.files if any(r.peak for r in f.runs))
    fails = report.failures
    figures = Table(title="figures", show_header=False)
    figures.add_column(justify="left")
    figures.add_column(justify="right")
    rows = [
        ("mutations tried", f"{len(report.files):,}"),
        ("command runs in-process", f"{len(runs):,}"),
        (
            "command runs as subprocesses",
            f"{len(subs):,} ({len(subs) // len(SUBPROCESS_COMMANDS)} files)",
        ),
        ("tracebacks", str(report.count("traceback"))),
        ("internal errors (exit 3)", str(report.count("internal"))),
        ("hangs", str(report.count("hang"))),
        ("memory over limit", str(report.count("memory"))),
        ("stderr contract broken", str(report.count("stderr"))),
        ("other exit codes", str(report.count("exit"))),
        ("max time per file", f"{slowest.seconds:.2f} s ({slowest.cls}, {slowest.source})"),
        (
            "max time per command",
            f"{max(r.seconds for r in runs):.2f} s (limit {report.settings.timeout:g} s)",
        ),
        (
            "peak traced memory per command",
            f"{peak.peak / 2**20:.1f} MiB ({peak.command}; "
            f"limit {report.settings.memory_limit / 2**20:.0f} MiB; {traced} files traced)",
        ),
        (
            "address space cap per command",
            f"+{report.settings.address_space / 2**20:.0f} MiB (RLIMIT_AS; MemoryError = failure)",
        ),
        ("peak RSS per worker", f"{report.rss / 2**20:.0f} MiB"),
        ("wall time", f"{report.wall:.0f} s with {report.settings.workers} worker(s)"),
    ]
    for k, v in rows:
        figures.add_row(k, v)
    con.print(figures)
    t = Table(title="slowest files")
    for col in ("#", "class", "source", "mutation", "seconds"):
        t.add_column(col, justify="right" if col == "seconds" else "left")
    for f in sorted(report.files, key=lambda f: -f.seconds)[:5]:
        t.add_row(str(f.index), f.cls, f.source, f.detail[:60], f"{f.seconds:.2f}")
    con.print(t)
    if fails:
        con.print(f"[bold red]{len(fails)} failing runs[/] (first 25):")
        for f, r in fails[:25]:
            last = r.detail.strip().splitlines()[-1] if r.detail.strip() else ""
            con.print(
                f"  #{f.index} {f.cls} [{f.source}] {f.detail[:70]!r} :: {r.command}"
                f"{' (subprocess)' if r.subprocess else ''} -> {r.failure}: {last[:200]}",
                markup=False,
                soft_wrap=True,
            )
    else:
        con.print(
            "[bold green]no failures: every run ended with exit 0, 1 or 2, and every "
            "exit 2 with one line[/]"
        )


def main(argv: list[str] | None = None) -> int:
    """Command line of the campaign; exit 0 when nothing failed."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    s = Settings()
    p.add_argument("--mutations", type=int, default=s.mutations)
    p.add_argument("--seed", type=int, default=s.seed)
    p.add_argument("--workers", type=int, default=s.workers)
    p.add_argument(
        "--subprocess-every",
        type=int,
        default=s.subprocess_every,
        help="run every Nth mutation also as subprocesses (0: never)",
    )
    p.add_argument("--timeout", type=float, default=s.timeout, help="seconds per command")
    p.add_argument("--memory-limit-mib", type=int, default=s.memory_limit // 2**20)
    p.add_argument(
        "--trace-every",
        type=int,
        default=s.trace_every,
        help="measure every Nth file with tracemalloc (0: never)",
    )
    p.add_argument("--keep", help="copy failing inputs into this directory")
    p.add_argument("--classes", nargs="*", help="only these mutation classes")
    p.add_argument("--sources", nargs="*", help="only these golden traces (oracle, ...)")
    a = p.parse_args(argv)
    settings = Settings(
        mutations=a.mutations,
        seed=a.seed,
        workers=a.workers,
        subprocess_every=a.subprocess_every,
        timeout=a.timeout,
        memory_limit=a.memory_limit_mib * 2**20,
        trace_every=a.trace_every,
        keep=a.keep,
        classes=tuple(a.classes or ()),
        sources=tuple(a.sources or ()),
        progress=250,
    )
    report = campaign(settings)
    render(report)
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())
