"""Cross-process determinism: the same trace verifies to the same digest everywhere.

A replay must not depend on anything the process happens to be: the hash seed (set and
dict iteration order of strings), the interpreter's dev mode (``-X dev``: extra checks,
different warnings and allocator), or whether replaykit runs from the checkout or from an
installed wheel. This campaign records traces, then verifies each one in fresh
subprocesses under every configuration and checks that every run reports the same final
digest, equal to the one recorded.

Run it from the repository root::

    python -m tools.campaigns.determinism                 # oracle, coach policy, embedded
    python -m tools.campaigns.determinism --no-embedded   # skip the embedded LLM run
    python -m tools.campaigns.determinism --no-wheel      # skip the fresh-venv wheel check
    python -m tools.campaigns.determinism --golden        # also the golden traces

Configurations: ``PYTHONHASHSEED`` 0, 1, 42 and ``random``, each with and without
``-X dev``, using the checkout; then a wheel built with ``pip wheel --no-deps`` from a copy
of the checkout's sources, installed with its core dependencies into a fresh virtualenv
(no system site-packages), run from a directory outside the checkout with hash seeds
``0`` and ``random`` (the latter under ``-X dev``). Exit 0 if every trace has exactly one
distinct digest across all configurations and every verify said identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Hash seeds every configuration set is run with (``random`` is what CPython does unset).
HASH_SEEDS = ("0", "1", "42", "random")

#: What a fresh venv needs to verify (the embedded backend is never used by verify).
CORE_DEPS = ("mcap", "pydantic", "rich", "ollama", "httpx", "hypothesis")


@dataclass(frozen=True)
class Config:
    """One way of running ``replay verify``: an interpreter, its flags and environment."""

    name: str
    python: str
    flags: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()
    cwd: str = str(ROOT)
    #: Where ``import replaykit`` must resolve (a check that the venv really is used).
    expect_package_under: str = ""

    def command(self, *args: str) -> list[str]:
        """The argv of ``replay ARGS`` under this configuration."""
        return [self.python, *self.flags, "-m", "replaykit.cli.main", *args]

    def environment(self) -> dict[str, str]:
        """The subprocess environment: ours, minus anything that would leak the checkout."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDEVMODE", "PYTHONPATH")}
        if self.expect_package_under:
            env.pop("VIRTUAL_ENV", None)
        env.update(self.env)
        return env


def checkout_configs(python: str = sys.executable) -> list[Config]:
    """Every hash seed, with and without ``-X dev``, from the checkout."""
    out = []
    for seed in HASH_SEEDS:
        for dev in (False, True):
            out.append(
                Config(
                    name=f"PYTHONHASHSEED={seed}" + (" -X dev" if dev else ""),
                    python=python,
                    flags=("-X", "dev") if dev else (),
                    env=(("PYTHONHASHSEED", seed),),
                )
            )
    return out


@dataclass
class Verified:
    """One trace verified under one configuration."""

    trace: str
    config: str
    digest: str
    identical: bool
    expected: str
    source_changed: bool
    seconds: float
    error: str = ""


def run_replay(config: Config, args: Sequence[str], timeout: float = 900) -> str:
    """Run ``replay ARGS`` under ``config``; return stdout (raise with stderr if it fails)."""
    r = subprocess.run(
        config.command(*args),
        capture_output=True,
        text=True,
        cwd=config.cwd,
        env=config.environment(),
        timeout=timeout,
    )
    if r.returncode != 0:
        raise RuntimeError(
            f"{' '.join(args[:2])} under {config.name}: exit {r.returncode}: "
            f"{r.stderr.strip() or r.stdout.strip()}"
        )
    return r.stdout


def record_traces(out: Path, *, embedded: bool = True) -> list[Path]:
    """Record the campaign's traces into ``out`` with the CLI (each in its own process)."""
    base = Config("record", sys.executable)
    runs = [
        ("oracle.mcap", ["run", "oracle", "--seed", "3"]),
        ("stop_sign-policy.mcap", ["run", "stop_sign", "--llm", "policy"]),
    ]
    if embedded:
        runs.append(("stop_sign-embedded.mcap", ["run", "stop_sign", "--llm", "embedded"]))
    paths = []
    for name, args in runs:
        path = out / name
        run_replay(base, [*args, "-o", str(path), "--json"])
        paths.append(path)
    return paths


def verify_all(config: Config, traces: Sequence[Path]) -> list[Verified]:
    """``replay verify --json`` of every trace in one process under ``config``."""
    if config.expect_package_under:
        where = subprocess.run(
            [config.python, *config.flags, "-c", "import replaykit; print(replaykit.__file__)"],
            capture_output=True,
            text=True,
            cwd=config.cwd,
            env=config.environment(),
            check=True,
        ).stdout.strip()
        if not where.startswith(config.expect_package_under):
            raise RuntimeError(f"{config.name}: replaykit imported from {where}, not the venv")
    started = time.perf_counter()
    stdout = run_replay(config, ["verify", "--json", *map(str, traces)])
    seconds = time.perf_counter() - started
    data = json.loads(stdout)
    reports = data if isinstance(data, list) else [data]
    out = []
    for path, rep in zip(traces, reports, strict=True):
        out.append(
            Verified(
                trace=path.name,
                config=config.name,
                digest=rep.get("final_digest", ""),
                identical=bool(rep.get("identical")),
                expected=rep.get("expected_digest", ""),
                source_changed=bool(rep.get("source_changed")),
                seconds=seconds / len(traces),
                error=rep.get("error", ""),
            )
        )
    return out


def _copy_sources(dest: Path) -> Path:
    """Copy what a wheel is built from (not the checkout itself: no build/ left there)."""
    src = dest / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(
        ROOT / "replaykit", src / "replaykit", ignore=shutil.ignore_patterns("__pycache__")
    )
    return src


def wheel_venv(work: Path, python: str = sys.executable) -> tuple[Path, Path]:
    """Build the wheel and install it with the core deps into a fresh venv.

    Returns (wheel, venv python). The venv has no system site-packages: replaykit and its
    dependencies are the venv's own (dependencies come from pip's cache or index).
    """
    src = _copy_sources(work)
    wheels = work / "wheels"
    quiet = ["--quiet", "--disable-pip-version-check"]
    subprocess.run(
        [python, "-m", "pip", "wheel", *quiet, "--no-deps", "-w", str(wheels), str(src)],
        check=True,
        capture_output=True,
        text=True,
    )
    (wheel,) = wheels.glob("replaykit-*.whl")
    venv = work / "venv"
    subprocess.run([python, "-m", "venv", str(venv)], check=True, capture_output=True)
    vpython = venv / "bin" / "python"
    subprocess.run(
        [str(vpython), "-m", "pip", "install", *quiet, str(wheel), *CORE_DEPS],
        check=True,
        capture_output=True,
        text=True,
    )
    return wheel, vpython


def wheel_configs(vpython: Path, cwd: Path) -> list[Config]:
    """The installed wheel, run from outside the checkout."""
    prefix = str(vpython.parent.parent)
    return [
        Config(
            "wheel venv, PYTHONHASHSEED=0",
            str(vpython),
            env=(("PYTHONHASHSEED", "0"),),
            cwd=str(cwd),
            expect_package_under=prefix,
        ),
        Config(
            "wheel venv, PYTHONHASHSEED=random -X dev",
            str(vpython),
            flags=("-X", "dev"),
            env=(("PYTHONHASHSEED", "random"),),
            cwd=str(cwd),
            expect_package_under=prefix,
        ),
    ]


@dataclass
class Campaign:
    """Every verification, and the verdict."""

    results: list[Verified] = field(default_factory=list)

    def digests(self) -> dict[str, set[str]]:
        """Distinct final digests per trace (the recorded one included)."""
        out: dict[str, set[str]] = {}
        for r in self.results:
            out.setdefault(r.trace, set()).update({r.digest, r.expected})
        return out

    @property
    def ok(self) -> bool:
        """One digest per trace, every verify identical, no error."""
        return all(len(d) == 1 for d in self.digests().values()) and all(
            r.identical and not r.error for r in self.results
        )

    def table(self) -> str:
        """trace x configuration -> digest, then the distinct count."""
        width = max((len(r.config) for r in self.results), default=10)
        tw = max((len(r.trace) for r in self.results), default=10)
        lines = [f"{'trace':<{tw}}  {'configuration':<{width}}  identical  digest"]
        for r in sorted(self.results, key=lambda r: r.trace):
            status = "yes" if r.identical else ("ERROR" if r.error else "NO")
            lines.append(f"{r.trace:<{tw}}  {r.config:<{width}}  {status:<9}  {r.digest[:16]}")
        counts = {t: len(d) for t, d in self.digests().items()}
        distinct = set(counts.values())
        if distinct == {1}:
            lines.append("distinct digests per trace: 1")
        else:
            lines.append(
                "distinct digests per trace: "
                + ", ".join(f"{t}={n}" for t, n in sorted(counts.items()))
            )
        return "\n".join(lines)


def run(
    traces: Sequence[Path], configs: Sequence[Config], campaign: Campaign | None = None
) -> Campaign:
    """Verify every trace under every configuration."""
    campaign = campaign or Campaign()
    for config in configs:
        campaign.results.extend(verify_all(config, traces))
    return campaign


def main(argv: Sequence[str] | None = None) -> int:
    """The campaign's command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--no-embedded",
        dest="embedded",
        action="store_false",
        help="do not record an embedded-LLM coach run",
    )
    p.add_argument(
        "--no-wheel",
        dest="wheel",
        action="store_false",
        help="skip the fresh-venv wheel configurations",
    )
    p.add_argument("--golden", action="store_true", help="also verify traces/*.mcap")
    p.add_argument("--keep", metavar="DIR", help="work in DIR and keep it (default: a temp dir)")
    args = p.parse_args(argv)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="determinism-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        t0 = time.perf_counter()
        recorded = work / "traces"
        recorded.mkdir(exist_ok=True)
        traces = record_traces(recorded, embedded=args.embedded)
        if args.golden:
            traces += sorted((ROOT / "traces").glob("*.mcap"))
        print(f"recorded {len(traces)} traces in {time.perf_counter() - t0:.1f} s", flush=True)
        configs = checkout_configs()
        if args.wheel:
            t1 = time.perf_counter()
            wheel, vpython = wheel_venv(work)
            print(
                f"built {wheel.name} into a fresh venv in {time.perf_counter() - t1:.1f} s",
                flush=True,
            )
            outside = work / "elsewhere"
            outside.mkdir(exist_ok=True)
            configs += wheel_configs(vpython, outside)
        campaign = run(traces, configs)
        print(campaign.table())
        print(f"{len(campaign.results)} verifications in {time.perf_counter() - t0:.1f} s")
        return 0 if campaign.ok else 1
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
