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
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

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


def run_one(rel: str, workdir: str, verify: bool = True, root: str = ROOT) -> Result:
    """Record one program with ``replay run`` and verify its trace."""
    path = os.path.join(root, rel)
    trace = os.path.join(workdir, rel.replace(os.sep, "_") + ".mcap")
    started = time.perf_counter()
    cmd = [sys.executable, "-m", "replaykit.cli.main", "run", path, "--record", trace]
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=TIMEOUT_S, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired:
        return Result(rel, None, time.perf_counter() - started, None, "timed out after 300 s")
    seconds = time.perf_counter() - started
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    message = err[-1] if err else ""
    verified = None
    if verify and os.path.exists(trace) and os.path.getsize(trace) > 0:
        v = subprocess.run(
            [
                sys.executable,
                "-m",
                "replaykit.cli.main",
                "verify",
                trace,
                "--source",
                path,
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
        verified = v.returncode == 0
        if not verified and proc.returncode == 0:
            try:
                report = json.loads(v.stdout)[0]
                div = report.get("divergence") or {}
                message = "verify: " + str(div.get("message") or report.get("error"))
            except (ValueError, IndexError, KeyError):
                message = "verify: " + (v.stderr.strip().splitlines() or ["failed"])[-1]
    return Result(rel, proc.returncode, seconds, verified, message)


def run_all(
    names: list[str], jobs: int = 2, verify: bool = True, progress: bool = False
) -> list[Result]:
    with tempfile.TemporaryDirectory() as workdir, ThreadPoolExecutor(jobs) as pool:
        futures = [pool.submit(run_one, n, workdir, verify) for n in names]
        results = []
        for i, f in enumerate(futures):
            r = f.result()
            results.append(r)
            if progress:
                mark = "pass" if r.passed else f"FAIL({r.exit_code})"
                v = {True: "verified", False: "NOT VERIFIED", None: "-"}[r.verified]
                print(
                    f"[{i + 1}/{len(names)}] {mark:9} {v:12} {r.seconds:6.1f}s {r.name}  {r.message if not r.passed or not r.verified else ''}",
                    flush=True,
                )
        return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run LF's Python test suite on replaykit.")
    p.add_argument("names", nargs="*", help="programs (paths under test/Python/src); default all")
    p.add_argument("--jobs", type=int, default=2, help="programs run at once (default 2)")
    p.add_argument("--no-verify", action="store_true", help="do not verify the traces")
    p.add_argument("--json", action="store_true", help="machine-readable results")
    args = p.parse_args(argv)
    eligible, excluded = programs()
    names = args.names or eligible
    started = time.perf_counter()
    results = run_all(names, args.jobs, not args.no_verify, progress=not args.json)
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
