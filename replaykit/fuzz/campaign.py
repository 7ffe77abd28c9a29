"""Fuzzing campaigns: many runs, their verdicts, and every failure shrunk and saved.

A :class:`CampaignSpec` is plain data (target, properties, seed, number of runs, which
inputs to fuzz). Run ``i`` draws its case from ``(seed, i)`` alone (:func:`.engine.draw`),
so the verdicts are the same however the runs are spread: in this process, in a pool of
local worker processes (started from a fork server, :func:`_start_method`; a worker
receives the spec as JSON and rebuilds everything; nothing is shared), or as Ray tasks on
a cluster. Results are merged by run index, never by arrival order. A run is recorded as
digests only unless a property reads its records (:class:`.target.DigestRecorder`): a
failure is run again from its case, recorded in full, to be shrunk and saved.

Afterwards the parent reports every failing property (any failing run is a failure, shrunk
or not), shrinks its first failing runs (lowest index; ``shrink_limit`` per property) with
the domain shrinker (:func:`.engine.shrink`) and, with a save directory, writes each minimal
run as an MCAP trace whose manifest's ``fuzz`` field holds the
seed, run index, property, failure message and the minimal case. ``replay verify``,
``info`` and ``explain`` read it like any trace; ``replay fuzz --reproduce`` reruns it.

With a time budget the campaign stops handing out batches once the budget is spent; the runs
done are always a prefix ``0 .. n-1`` of the run indices, so a budgeted campaign equals an
unbudgeted one of ``n`` runs.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from ..errors import ReplayKitError
from . import engine
from . import properties as props
from .case import FuzzCase
from .strategies import Gen, floor_latency, fuzz_case
from .target import FuzzRun, FuzzTarget, prepare, run_case, save_run


class CampaignError(ReplayKitError):
    """A campaign cannot run (bad option, missing extra)."""


@dataclass(frozen=True)
class CampaignSpec:
    """Everything that decides a campaign's runs (plain data)."""

    target: FuzzTarget
    properties: tuple[str, ...]
    seed: int = 0
    runs: int = 100
    max_calls: int = 64
    replies: bool = True
    driver: bool = True
    recorded: tuple[str, ...] = ()
    min_calls: int = 0

    def to_json(self) -> dict[str, Any]:
        """Plain data (what a worker receives)."""
        return {
            "target": self.target.to_json(),
            "properties": list(self.properties),
            "seed": self.seed,
            "runs": self.runs,
            "max_calls": self.max_calls,
            "replies": self.replies,
            "driver": self.driver,
            "recorded": list(self.recorded),
            "min_calls": self.min_calls,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> CampaignSpec:
        """Inverse of :meth:`to_json`."""
        return cls(
            FuzzTarget.from_json(data["target"]),
            tuple(data["properties"]),
            int(data["seed"]),
            int(data["runs"]),
            int(data["max_calls"]),
            bool(data["replies"]),
            bool(data["driver"]),
            tuple(data["recorded"]),
            int(data.get("min_calls", 0)),
        )


@lru_cache(maxsize=32)
def generator(spec: CampaignSpec) -> Gen[FuzzCase]:
    """The case generator of a campaign (built once per process)."""
    prep = prepare(spec.target)
    return fuzz_case(
        prep.latency,
        prep.deadline_ns,
        prep.script,
        max_calls=spec.max_calls,
        replies=spec.replies,
        driver=spec.driver and bool(prep.script),
        lane=prep.lane,
        recorded=spec.recorded,
        min_calls=spec.min_calls,
        clock_ns=spec.target.clock_overhead_ns,
        clock_readings=spec.target.clock_readings,
    )


@dataclass(frozen=True)
class RunVerdict:
    """What one run found: failures as (property, message), its digest and size."""

    index: int
    failures: tuple[tuple[str, str], ...]
    digest: str
    llm_calls: int

    def to_json(self) -> list[Any]:
        """Compact plain form (workers return it)."""
        return [self.index, [list(f) for f in self.failures], self.digest, self.llm_calls]

    @classmethod
    def from_json(cls, data: list[Any]) -> RunVerdict:
        """Inverse of :meth:`to_json`."""
        return cls(
            int(data[0]), tuple((str(a), str(b)) for a, b in data[1]), str(data[2]), int(data[3])
        )


def check(
    target: FuzzTarget, case: FuzzCase, names: Sequence[str], records: bool = True
) -> tuple[FuzzRun, list[tuple[str, str]]]:
    """Run ``case`` under the checkers of ``names``; (the run, its failures). With
    ``records`` False the run is recorded as digests only, unless a property reads the
    records (a campaign's runs and shrink steps: only their verdicts and digests count)."""
    chosen = [props.get(n) for n in names]
    checkers = [p.checker() for p in chosen]
    run = run_case(target, case, checkers, records or any(p.records for p in chosen))
    failures = []
    for p, c in zip(chosen, checkers):
        try:
            verdict = c.verdict(run)
        except Exception as e:  # a checker that cannot judge a broken run
            verdict = None if run.error is not None else f"checker raised {e!r}"
        if verdict is not None:
            failures.append((p.name, verdict))
    return run, failures


def case_of(spec: CampaignSpec, index: int) -> FuzzCase:
    """The case of run ``index``."""
    return engine.draw(generator(spec), spec.seed, index)


def execute(spec: CampaignSpec, index: int) -> RunVerdict:
    """Draw, run and judge run ``index``."""
    case = case_of(spec, index)
    run, failures = check(spec.target, case, spec.properties, records=False)
    return RunVerdict(index, tuple(failures), run.recorder.final_digest, run.model.llm_calls)


def execute_batch(spec_json: str, indices: Sequence[int]) -> tuple[float, list[list[Any]]]:
    """Worker entry point (picklable, spawn-safe): the CPU seconds the batch took where it
    ran, and the verdicts of ``indices`` as plain data."""
    cpu = time.process_time()
    spec = CampaignSpec.from_json(json.loads(spec_json))
    verdicts = [execute(spec, i).to_json() for i in indices]
    return time.process_time() - cpu, verdicts


@dataclass
class Failure:
    """A failing property: where it first failed, and its shrunk, saved form.

    ``shrunk`` is False for a failure reported as found (``shrink_limit`` reached or 0);
    ``case`` is then the case as drawn.
    """

    property: str
    run: int
    message: str
    runs_failing: list[int]
    case: FuzzCase | None = None
    shrunk_message: str = ""
    shrink_runs: int = 0
    trace: str | None = None
    shrunk: bool = False

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json`` and tests."""
        return {
            "property": self.property,
            "run": self.run,
            "message": self.message,
            "runs_failing": self.runs_failing,
            "shrunk_message": self.shrunk_message,
            "shrink_runs": self.shrink_runs,
            "shrunk": self.shrunk,
            "trace": self.trace,
            "case": self.case.to_json() if self.case else None,
        }


@dataclass
class CampaignReport:
    """The outcome of a campaign."""

    spec: CampaignSpec
    verdicts: list[RunVerdict]
    failures: list[Failure] = field(default_factory=list)
    wall_seconds: float = 0.0
    workers: str = "1"

    @property
    def runs(self) -> int:
        """Runs executed."""
        return len(self.verdicts)

    @property
    def failing_runs(self) -> int:
        """Runs in which at least one property failed (the exit status looks at this)."""
        return sum(bool(v.failures) for v in self.verdicts)

    def counts(self) -> dict[str, int]:
        """Failing runs per property (every property of the campaign, 0 if none failed)."""
        out = dict.fromkeys(self.spec.properties, 0)
        for v in self.verdicts:
            for name, _ in v.failures:
                out[name] += 1
        return out

    def to_json(self) -> dict[str, Any]:
        """Plain data (the part that must be identical across worker layouts first)."""
        return {
            "seed": self.spec.seed,
            "runs": self.runs,
            "counts": self.counts(),
            "failing_runs": self.failing_runs,
            "failures": [f.to_json() for f in self.failures],
            "digests": [v.digest for v in self.verdicts],
            "wall_seconds": round(self.wall_seconds, 3),
            "workers": self.workers,
        }


Progress = Callable[[int, int], None]


def _batches(n: int, size: int) -> Iterator[list[int]]:
    for start in range(0, n, size):
        yield list(range(start, min(n, start + size)))


def run_campaign(
    spec: CampaignSpec,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    time_budget: float | None = None,
    progress: Progress | None = None,
    batch: int = 8,
    cpu: list[float] | None = None,
) -> list[RunVerdict]:
    """Execute every run of ``spec``; verdicts in run-index order.

    ``progress(done, failures)`` is called as runs complete. ``cpu``, if given, receives
    each batch's CPU seconds in the process that ran it (a worker's CPU time is not this
    process's, nor its waited-for children's: a fork server's workers are the server's).
    """
    started = time.perf_counter()
    out: dict[int, RunVerdict] = {}
    failing = 0

    def over() -> bool:
        return time_budget is not None and time.perf_counter() - started >= time_budget

    def take(result: tuple[float, list[list[Any]]]) -> None:
        nonlocal failing
        seconds, items = result
        if cpu is not None:
            cpu.append(seconds)
        for raw in items:
            v = RunVerdict.from_json(raw)
            out[v.index] = v
            failing += bool(v.failures)
        if progress is not None:
            progress(len(out), failing)

    spec_json = json.dumps(spec.to_json())
    if ray_address is not None:
        _run_ray(spec_json, spec.runs, batch, ray_address, take, over)
    elif workers <= 1:
        for indices in _batches(spec.runs, batch):
            if over():
                break
            take(execute_batch(spec_json, indices))
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=_start_method()) as pool:
            pending: set[Future[tuple[float, list[list[Any]]]]] = set()
            todo = _batches(spec.runs, batch)
            while True:
                while len(pending) < 2 * workers and not over():
                    nxt: list[int] | None = next(todo, None)
                    if nxt is None:
                        break
                    pending.add(pool.submit(execute_batch, spec_json, nxt))
                if not pending:
                    break
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    take(f.result())
    n = 0
    while n in out:
        n += 1
    return [out[i] for i in range(n)]


#: What a local worker's fork server imports once, before it forks any worker: the
#: campaign machinery and the coach (the built-in program; another program's modules are
#: imported by each worker's first run, :func:`.target.prepare`).
PRELOAD = ["replaykit.fuzz.campaign", "replaykit.coach.registration"]


def _start_method() -> Any:
    """How local workers start: from a fork server with :data:`PRELOAD` imported, where
    the platform has one (Linux, macOS), else spawned.

    A worker forked from a fork server starts in milliseconds with the modules loaded
    (spawning imports everything in every worker: about 1 s each on the 2-core machine),
    and, unlike a fork of this process, is safe whatever threads run here (the progress
    bar's refresh thread, a recorder's writer thread): the server is a fresh process that
    runs none. The server starts once per process and serves every later campaign.
    Workers receive the spec as JSON either way, so the verdicts are the same.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _run_ray(
    spec_json: str,
    runs: int,
    batch: int,
    address: str,
    take: Callable[[tuple[float, list[list[Any]]]], None],
    over: Callable[[], bool],
) -> None:
    try:
        import ray
    except ImportError:
        raise CampaignError(
            "--ray needs the optional extra: pip install 'replaykit[ray]'"
        ) from None
    if not ray.is_initialized():
        ray.init(
            address=address, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True
        )
    remote = ray.remote(execute_batch)
    refs = []
    for indices in _batches(runs, batch):
        if over():
            break
        refs.append(remote.remote(spec_json, indices))
    while refs:
        ready, refs = ray.wait(refs, num_returns=1)
        for r in ready:
            take(ray.get(r))


def shrink_failure(
    spec: CampaignSpec, name: str, index: int, max_runs: int = 200
) -> tuple[FuzzCase, str, int]:
    """Shrink run ``index``'s failure of property ``name``: (case, message, runs spent)."""
    prep = prepare(spec.target)

    def fails(case: FuzzCase) -> bool:
        return any(n == name for n, _ in check(spec.target, case, (name,), records=False)[1])

    case, spent = engine.shrink(
        case_of(spec, index),
        fails,
        script=prep.script,
        floor_ns=floor_latency(prep.latency),
        max_runs=max_runs,
    )
    _, failures = check(spec.target, case, (name,), records=False)
    message = next((m for n, m in failures if n == name), "")
    return case, message, spent


def fuzz_manifest(
    spec: CampaignSpec, name: str, index: int, message: str, case: FuzzCase, shrink_runs: int
) -> dict[str, Any]:
    """The manifest ``fuzz`` field of a saved failure."""
    return {
        "seed": spec.seed,
        "run": index,
        "property": name,
        "message": message,
        "case": case.to_json(),
        "target": spec.target.public_json(),
        "shrunk": True,
        "shrink_runs": shrink_runs,
        "campaign": spec.to_json() | {"target": None},
    }


def trace_name(spec: CampaignSpec, name: str, index: int) -> str:
    """File name of a saved failure."""
    cfg = spec.target.config
    sc = cfg.get("scenario")
    if isinstance(sc, dict):
        scen = str(sc.get("name", "program"))
    else:  # a built-in name, or another program's own name for itself (an LF main reactor)
        scen = str(sc or cfg.get("main") or "program")
    scen = "".join(c if c.isalnum() or c in "-_" else "_" for c in scen)[:60]
    return f"{scen}-{name}-seed{spec.seed}-run{index}.mcap"


def fuzz(
    spec: CampaignSpec,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    time_budget: float | None = None,
    save: str | None = None,
    shrink_limit: int = 1,
    shrink_runs: int = 200,
    progress: Progress | None = None,
    command: str = "",
) -> CampaignReport:
    """Run a campaign, shrink the first failures of each property, save them."""
    started = time.perf_counter()
    verdicts = run_campaign(
        spec, workers=workers, ray_address=ray_address, time_budget=time_budget, progress=progress
    )
    report = CampaignReport(
        spec, verdicts, workers=f"ray:{ray_address}" if ray_address else str(workers)
    )
    by_prop: dict[str, list[tuple[int, str]]] = {}
    for v in verdicts:
        for n, m in v.failures:
            by_prop.setdefault(n, []).append((v.index, m))
    if save:
        os.makedirs(save, exist_ok=True)
    for name in spec.properties:
        found = by_prop.get(name, [])
        failing = [i for i, _ in found]
        for k, (index, message) in enumerate(found[: max(1, shrink_limit)]):
            if k >= shrink_limit:  # reported as found, not shrunk (--shrink-limit 0)
                f = Failure(name, index, message, failing, case_of(spec, index))
                report.failures.append(f)
                continue
            case, shrunk_message, spent = shrink_failure(spec, name, index, shrink_runs)
            f = Failure(name, index, message, failing, case, shrunk_message, spent, shrunk=True)
            if save and shrunk_message:
                run, _ = check(spec.target, case, (name,))
                path = os.path.join(save, trace_name(spec, name, index))
                save_run(
                    run,
                    path,
                    fuzz_manifest(spec, name, index, shrunk_message, case, spent),
                    command=command,
                )
                f.trace = path
            report.failures.append(f)
    report.wall_seconds = time.perf_counter() - started
    return report
