"""LF's own Python test suite, run unmodified on replaykit (the test data's README names it).

Which programs are eligible follows LF's harness (``TestRegistry``): folders named
``failing``, ``knownfailed``, ``failed`` or ``fed-gen`` are skipped, files without a main
reactor are libraries; beyond that, federated and docker programs need an RTI, several
processes or docker, and are out of scope here. A program passes as LF's harness has it
(``TestBase.execute``): it exits with status 0 within 300 s. Each run is recorded
(``replay run FILE.lf --record``), and the trace is then verified (``replay verify
--source``); verification is reported beside the pass rule, not folded into it.

Run the whole suite with ``python tests/lf/harness.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

ROOT = os.path.join(
    os.path.dirname(__file__), "..", "data", "lf", "lingua-franca", "test", "Python", "src"
)
ROOT = os.path.normpath(ROOT)
SKIPPED_DIRS = ("failing", "knownfailed", "failed", "fed-gen")
OUT_OF_SCOPE_DIRS = ("federated", "docker")
#: LF's per-test limit (TestBase.execute).
TIMEOUT_S = 300.0

_MAIN = re.compile(r"^\s*(main|federated)\s+reactor\b", re.M)


@dataclass
class Result:
    """One program's outcome."""

    name: str
    exit_code: int | None
    seconds: float
    verified: bool | None
    message: str

    @property
    def passed(self) -> bool:
        return self.exit_code == 0


def programs(root: str = ROOT) -> tuple[list[str], dict[str, str]]:
    """(eligible programs, every other .lf file with why it is not run), by path under root."""
    eligible: list[str] = []
    excluded: dict[str, str] = {}
    for dirpath, dirs, files in os.walk(root):
        dirs.sort()
        rel_dir = os.path.relpath(dirpath, root)
        parts = [] if rel_dir == "." else rel_dir.split(os.sep)
        for f in sorted(files):
            if not f.endswith(".lf"):
                continue
            rel = os.path.join(rel_dir, f) if parts else f
            with open(os.path.join(dirpath, f), encoding="utf-8") as fh:
                text = fh.read()
            if any(p in SKIPPED_DIRS for p in parts):
                excluded[rel] = "skipped by LF's harness (failing folder)"
            elif any(p in OUT_OF_SCOPE_DIRS for p in parts):
                excluded[rel] = "federated or docker"
            elif not _MAIN.search(text):
                excluded[rel] = "library (no main reactor)"
            elif re.search(r"^\s*federated\s+reactor\b", text, re.M):
                excluded[rel] = "federated"
            else:
                eligible.append(rel)
    return eligible, excluded


def _child(path: str, trace: str, log: str, result: str, realtime: bool, verify: bool) -> None:
    """In a forked process: record one program, then verify its trace (results to files)."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    from replaykit.cli.main import main as replay

    args = ["run", path, "-o", trace, *(["--realtime"] if realtime else [])]
    code = replay(args)
    outcome: dict[str, object] = {"exit_code": code, "verified": None, "verify_message": ""}
    if verify and os.path.exists(trace) and os.path.getsize(trace) > 0:
        from replaykit.errors import ReplayKitError
        from replaykit.replay.verify import verify as verify_trace

        try:
            report = verify_trace(trace)
            outcome["verified"] = report.identical
            if report.divergence is not None:
                outcome["verify_message"] = report.divergence.message
        except ReplayKitError as e:
            outcome["verified"] = False
            outcome["verify_message"] = str(e)
    with open(result, "w", encoding="utf-8") as f:
        json.dump(outcome, f)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _last_error(log: str) -> str:
    try:
        with open(log, encoding="utf-8", errors="replace") as f:
            lines = [ln.rstrip() for ln in f if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if ln.startswith("replay:")]
    said = [ln for ln in lines if not ln.startswith("recorded ") and ".mcap" not in ln]
    return (errors or said or [""])[-1][:300]


def run_all(
    names: list[str],
    jobs: int = 2,
    verify: bool = True,
    realtime: bool = False,
    progress: bool = False,
    root: str = ROOT,
) -> list[Result]:
    """Run ``names``, ``jobs`` at a time, each in a process forked from this one.

    The parent imports replaykit (and loads the LF parser) once, so a program's run costs
    what the program costs, not an interpreter start-up.
    """
    import multiprocessing

    import replaykit.cli.main
    import replaykit.replay.verify  # noqa: F401
    from replaykit.lf.syntax import parser

    parser()
    fork = multiprocessing.get_context("fork")
    results: dict[str, Result] = {}
    with tempfile.TemporaryDirectory() as workdir:
        pending = list(enumerate(names))
        running: dict[str, tuple[Any, float, str, str]] = {}
        done = 0
        while pending or running:
            while pending and len(running) < jobs:
                i, rel = pending.pop(0)
                base = os.path.join(workdir, str(i))
                trace, log, result = base + ".mcap", base + ".log", base + ".json"
                proc = fork.Process(
                    target=_child,
                    args=(os.path.join(root, rel), trace, log, result, realtime, verify),
                )
                proc.start()
                running[rel] = (proc, time.perf_counter(), log, result)
            time.sleep(0.02)
            for rel, (proc, started, log, result) in list(running.items()):
                elapsed = time.perf_counter() - started
                if proc.is_alive() and elapsed < TIMEOUT_S:
                    continue
                if proc.is_alive():
                    proc.kill()
                    proc.join()
                    r = Result(rel, None, elapsed, None, "timed out after 300 s")
                else:
                    proc.join()
                    outcome: dict[str, Any] = {}
                    if os.path.exists(result):
                        with open(result, encoding="utf-8") as f:
                            outcome = json.load(f)
                    code = proc.exitcode
                    message = _last_error(log)
                    if code == 0 and outcome.get("verified") is False:
                        message = "verify: " + str(outcome.get("verify_message"))
                    r = Result(rel, code, elapsed, outcome.get("verified"), message)
                del running[rel]
                results[rel] = r
                done += 1
                if progress:
                    _show(done, len(names), r)
    return [results[n] for n in names]


def _show(i: int, n: int, r: Result) -> None:
    mark = "pass" if r.passed else f"FAIL({r.exit_code})"
    v = {True: "verified", False: "NOT VERIFIED", None: "-"}[r.verified]
    note = r.message if not r.passed or r.verified is False else ""
    print(f"[{i}/{n}] {mark:9} {v:12} {r.seconds:6.1f}s {r.name}  {note}", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run LF's Python test suite on replaykit.")
    p.add_argument("names", nargs="*", help="programs (paths under test/Python/src); default all")
    p.add_argument("--jobs", type=int, default=2, help="programs run at once (default 2)")
    p.add_argument("--no-verify", action="store_true", help="do not verify the traces")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="the real clock (LF's own runs) instead of the simulated one",
    )
    p.add_argument("--json", action="store_true", help="machine-readable results")
    args = p.parse_args(argv)
    eligible, excluded = programs()
    names = args.names or eligible
    started = time.perf_counter()
    results = run_all(names, args.jobs, not args.no_verify, args.realtime, progress=not args.json)
    wall = time.perf_counter() - started
    passed = sum(r.passed for r in results)
    verified = sum(bool(r.verified) for r in results)
    if args.json:
        print(json.dumps([r.__dict__ for r in results], indent=1))
    else:
        print(
            f"\n{passed}/{len(results)} pass ({100 * passed / max(1, len(results)):.1f} %), "
            f"{verified} traces verified, {len(excluded)} files not run, {wall:.0f} s"
        )
        for r in results:
            if not r.passed:
                print(f"  FAIL {r.name}: exit {r.exit_code}: {r.message}")
        for r in results:
            if r.passed and not r.verified:
                print(f"  NOT VERIFIED {r.name}: {r.message}")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
