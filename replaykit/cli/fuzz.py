"""``replay fuzz`` and ``replay shrink``: property-based campaigns and trace minimisation.

``replay fuzz SCENARIO`` draws fuzz cases (LLM latencies and replies, driver actions) by
(seed, run index), runs each against the scenario's program in memory, checks the declared
properties, shrinks every failing property's first failure with the domain shrinker and
saves it as an MCAP trace. ``replay fuzz TRACE`` fuzzes the program of a verified trace
(an LF program's with ``--source FILE.lf``): its LLM latencies and replies and, where the
trace's clock model allows, its clock readings; its other calls keep their recorded
answers. ``replay fuzz --reproduce FILE`` reruns a saved failure.
``replay shrink`` minimises a recorded failing trace (e.g. a live run) with counterfactual
edits.

Exit codes (both commands): 0 every property held, 1 a property failed (in any run, shrunk
or not), 2 unusable input.
"""

from __future__ import annotations

import argparse
import os
import socket
import time
from typing import Any

from ..errors import ReplayKitError
from ..outputs import atomic_output, check_output, ensure_dir
from . import render
from .options import count, refuse, time_value

Sub = Any


class FuzzOptionError(ReplayKitError):
    """A bad ``replay fuzz``/``replay shrink`` option."""


#: Campaign options and their defaults; none of them applies to --reproduce.
CAMPAIGN_DEFAULTS: dict[str, Any] = {
    "runs": 100,
    "seed": 0,
    "properties": None,
    "workers": 1,
    "ray": None,
    # Under traces/runs/ (ignored by git and pytest): a regression corpus is curated by hand.
    "output": os.path.join("traces", "runs", "fuzz"),
    "time_budget": None,
    "driver": "beginner",
    "deadline": None,
    "model": None,
    "max_calls": 64,
    "min_calls": 0,
    "no_replies": False,
    "no_driver": False,
    "shrink_limit": 1,
    "shrink_runs": 200,
    "clock_overhead": None,
}

#: Options that describe a scenario's coach program, not a recorded run's.
SCENARIO_ONLY = ("driver", "model", "no_driver")


def _property_names() -> str:
    from ..fuzz import properties as props

    return ", ".join(sorted(props.PROPERTIES))


def add_fuzz(sub: Sub) -> None:
    """Register ``replay fuzz``."""
    p = sub.add_parser(
        "fuzz",
        help="fuzz LLM latency, replies and driver actions against properties",
        description="Run SCENARIO many times with fuzzed LLM latencies and replies and "
        "perturbed driver actions, check its properties, shrink and save every failure. "
        "Given a TRACE instead (that verifies; an LF program's with --source FILE.lf), fuzz "
        "its program: LLM latencies and replies, clock readings where its clock model "
        "allows (--clock-overhead), every other call answered as recorded; properties "
        "robustness and determinism-memory (a coach program's: its scenario's; --driver, "
        "--model and --no-driver are SCENARIO's only). "
        "Deterministic for a given --seed, whatever --workers or --ray. Exit 0 all held, "
        "1 a property failed in some run (shrunk or not), 2 unusable input.",
    )
    p.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?",
        help="scenario name or TOML file, or a TRACE.mcap whose program to fuzz (not with "
        "--reproduce)",
    )
    p.add_argument("--runs", type=count(0), help="runs (default 100)")
    p.add_argument("--seed", type=int, help="campaign seed (default 0)")
    p.add_argument(
        "--property",
        action="append",
        dest="properties",
        metavar="P",
        help=f"property to check (repeatable; default: the scenario's): {_property_names()}",
    )
    p.add_argument("--workers", type=count(1, 256), help="local worker processes (default 1)")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster, host:port (extra: ray)")
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="folder for the shrunk failures (default traces/runs/fuzz; move one into a "
        "corpus such as traces/regressions/ to keep it as a regression test)",
    )
    p.add_argument(  # the old spelling
        "--save", dest="output", default=argparse.SUPPRESS, help=argparse.SUPPRESS
    )
    p.add_argument(
        "--time-budget",
        type=time_value(positive=True),
        metavar="T",
        help="stop starting runs after this long (wall clock), e.g. 60s",
    )
    p.add_argument("--driver", help="driver profile (default beginner)")
    p.add_argument(
        "--deadline",
        type=time_value(positive=True),
        help="LLM deadline, e.g. 100ms (default: the model's)",
    )
    p.add_argument("--model", help="model key of the scenario (picks deadline and latency)")
    p.add_argument(
        "--max-calls",
        type=count(0, 10_000),
        help="LLM answers a case scripts (default 64; later calls: policy at median latency)",
    )
    p.add_argument(
        "--min-calls",
        type=count(0, 10_000),
        help="LLM answers a case scripts at least (default 0; reach late calls more often)",
    )
    p.add_argument(
        "--clock-overhead",
        type=time_value(),
        metavar="T",
        help="TRACE: physical time up to T may pass before each clock reading (the runtime's "
        "time between calls; default 2 ms on a real-clock trace, 0 on a simulated one, "
        "whose readings are determined; more than 0 makes the runs real-clock traces)",
    )
    p.add_argument("--no-replies", action="store_true", help="fuzz timing only")
    p.add_argument("--no-driver", action="store_true", help="keep the driver's script")
    p.add_argument(
        "--shrink-limit",
        type=count(0),
        help="failing runs shrunk and saved per property (default 1; 0: report only)",
    )
    p.add_argument(
        "--shrink-runs",
        type=count(0),
        help="runs the shrinker may spend per failure (default 200)",
    )
    p.add_argument(
        "--reproduce", metavar="FILE", help="rerun a saved failure (no campaign options)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_fuzz)


def _option(name: str) -> str:
    return "--" + {"properties": "property"}.get(name, name).replace("_", "-")


def _campaign_options(args: argparse.Namespace) -> None:
    """Fill in the defaults of the campaign options, refusing them with --reproduce."""
    for name, default in CAMPAIGN_DEFAULTS.items():
        given = getattr(args, name)
        if args.reproduce:
            if given not in (None, False):
                refuse(_option(name), "does not apply with --reproduce (the trace says it)")
        elif given is None:
            setattr(args, name, default)


def _probe_ray(address: str) -> None:
    """Refuse a Ray address nothing answers at, before a campaign waits on it."""
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        refuse("--ray", f"{address!r}: expected host:port (or auto)")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5):
            pass
    except OSError as e:
        refuse("--ray", f"{address}: no Ray cluster answers there ({e.strerror or e})")


def is_trace(name: str) -> bool:
    """Whether ``replay fuzz``'s argument names a trace (a replaykit MCAP file)."""
    from ..trace.mcapscan import read_profile

    return name.endswith(".mcap") or read_profile(name) == "replaykit"


def _trace_spec(args: argparse.Namespace) -> Any:
    """A campaign on the program of a verified trace."""
    from dataclasses import replace

    from .. import programs
    from ..fuzz.target import prepare, trace_target
    from ..journal.canonical import encode
    from ..replay.verify import Unverified, proven
    from ..trace.reader import read_trace

    trace = read_trace(args.scenario)
    try:
        proven(trace, what="fuzz")
    except Unverified as e:
        raise FuzzOptionError(str(e)) from None
    sources = tuple(os.path.abspath(f) for f in getattr(args, "source", None) or ())
    target = trace_target(trace, sources, args.clock_overhead)
    if args.deadline is not None:
        spec = programs.get(target.program_id)
        if spec.with_deadline is None:
            refuse("--deadline", f"program {spec.id} declares no deadline edit")
        target = replace(
            target, config_json=encode(spec.with_deadline(target.config, args.deadline)).decode()
        )
    prep = prepare(target)
    coach = prep.scenario is not None
    kind = prep.kind
    if args.properties:
        names = list(args.properties)
    elif coach:
        names = None
    else:
        names = ["robustness", "determinism-memory"]
    scenario = prep.scenario.name if coach else None
    return _campaign(args, target, names, scenario, kind, coach, coach, "the program of this trace")


def _campaign(
    args: argparse.Namespace,
    target: Any,
    names: list[str] | None,
    scenario: str | None,
    kind: str,
    coach: bool,
    driver: bool,
    where: str,
) -> Any:
    """The campaign on ``target`` checking ``names`` (None: the scenario's properties),
    each of which must apply to ``where``."""
    from ..fuzz import properties as props
    from ..fuzz.campaign import CampaignSpec

    try:
        if names is None:
            assert scenario is not None  # only a coach program has scenario properties
            names = [p.name for p in props.for_scenario(scenario, kind)]
        for n in names:
            if not props.applicable(props.get(n), kind, coach):
                raise FuzzOptionError(f"property {n} does not apply to {where}")
    except props.UnknownProperty as e:
        raise FuzzOptionError(str(e.args[0])) from None
    return CampaignSpec(
        target,
        tuple(names),
        args.seed,
        args.runs,
        args.max_calls,
        not args.no_replies,
        driver,
        min_calls=args.min_calls,
    )


def _spec(args: argparse.Namespace) -> Any:
    from ..coach.scenario import load_scenario
    from ..fuzz.target import coach_target

    if args.scenario.endswith(".lf"):
        raise FuzzOptionError(
            f"{args.scenario}: fuzz an LF program from a trace of it: `replay run "
            f"{args.scenario} -o BASE.mcap`, then `replay fuzz BASE.mcap --source "
            f"{args.scenario}`"
        )
    if is_trace(args.scenario):
        return _trace_spec(args)
    if args.clock_overhead is not None:
        refuse("--clock-overhead", "applies to fuzzing a trace (a scenario's clock is simulated)")
    scenario = load_scenario(args.scenario)
    deadline = args.deadline
    if args.model and args.model not in scenario.models and deadline is None:
        raise FuzzOptionError(
            f"--model {args.model}: not in the scenario's deadline table "
            f"({', '.join(scenario.models)}); give --deadline too"
        )
    target = coach_target(scenario, args.driver, args.model, deadline)
    return _campaign(
        args,
        target,
        args.properties or None,
        scenario.name,
        scenario.kind,
        True,
        not args.no_driver,
        f"a {scenario.kind} scenario",
    )


def cmd_fuzz(args: argparse.Namespace) -> int:
    """Handler of ``replay fuzz``."""
    if args.scenario and not args.reproduce and is_trace(args.scenario):
        # Checked before the defaults fill them in: only what the user gave is refused.
        for name in SCENARIO_ONLY:
            if getattr(args, name) not in (None, False):
                refuse(_option(name), "describes a scenario's coach; a trace's program is fuzzed")
    _campaign_options(args)
    if args.reproduce:
        if args.scenario:
            refuse("SCENARIO", "does not apply with --reproduce (the trace names its program)")
        return _reproduce(args)
    if not args.scenario:
        raise FuzzOptionError("give a SCENARIO (or --reproduce FILE)")
    spec = _spec(args)
    if args.ray:
        _probe_ray(args.ray)
    if args.output:
        ensure_dir(args.output, "-o folder")
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from ..fuzz.campaign import fuzz

    con = render.console(stderr=True)
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]} runs/s"),
        TextColumn("[red]{task.fields[failing]} failing"),
        TimeElapsedColumn(),
        console=con,
        disable=args.json or not con.is_terminal,
        transient=True,
    )
    started = time.perf_counter()
    with render.shown(bar):
        task = bar.add_task(f"fuzz {args.scenario}", total=spec.runs, rate="-", failing=0)

        def progress(done: int, failing: int) -> None:
            rate = done / max(1e-9, time.perf_counter() - started)
            bar.update(task, completed=done, rate=f"{rate:.1f}", failing=failing)

        report = fuzz(
            spec,
            workers=args.workers,
            ray_address=args.ray,
            time_budget=args.time_budget,
            save=args.output,
            shrink_limit=args.shrink_limit,
            shrink_runs=args.shrink_runs,
            progress=progress,
            command=" ".join(["replay", "fuzz", args.scenario]),
        )
    failed = 1 if report.failing_runs else 0
    if args.json:
        render.print_json(report.to_json())
        return failed
    out = render.console()
    counts = report.counts()
    table = Table(
        title=f"fuzz {args.scenario} · seed {spec.seed} · {report.runs} runs · "
        f"{report.failing_runs} failing · "
        f"{report.runs / max(1e-9, report.wall_seconds):.1f} runs/s overall"
    )
    table.add_column("property")
    table.add_column("failing runs", justify="right")
    table.add_column("first")
    table.add_column("minimal failure")
    by: dict[str, Any] = {}
    for failure in report.failures:
        by.setdefault(failure.property, failure)
    for name in spec.properties:
        f = by.get(name)
        if f is None:
            verdict = "[green]held[/]"
        elif f.shrunk:
            verdict = escape(f.shrunk_message or f.message)
        else:
            verdict = escape(f.message) + " [dim](not shrunk: --shrink-limit 0)[/]"
        table.add_row(
            name,
            str(counts[name]),
            "" if f is None else f"run {f.run}",
            verdict,
            style=None if f is None else "red",
        )
    out.print(table)
    for f in report.failures:
        if f.case is not None and f.shrunk:
            out.print(
                f"[bold]{f.property}[/] minimal case ({f.shrink_runs} shrink runs): "
                + escape(f.case.describe()),
                markup=True,
                highlight=False,
            )
        if f.trace:
            out.print(f"  saved -> [bold]{escape(f.trace)}[/]")
    return failed


def _reproduce(args: argparse.Namespace) -> int:
    from ..fuzz.campaign import check
    from ..fuzz.case import FuzzCase
    from ..fuzz.target import FuzzTarget
    from ..replay.verify import verify
    from ..trace.reader import read_trace

    trace = read_trace(args.reproduce)
    fz = trace.manifest.fuzz or {}
    if "case" not in fz or "target" not in fz or "property" not in fz:
        raise FuzzOptionError(f"{args.reproduce}: not a saved fuzz failure (no fuzz case)")
    try:
        # Modules and files named in a trace are never imported or opened: the program must
        # be allow-listed (an LF program's file named with --source); the answers of its
        # other calls are the trace's own journal.
        target = FuzzTarget.from_json({**fz["target"], "modules": [], "sources": [], "world": []})
        case = FuzzCase.from_json(fz["case"])
    except (KeyError, TypeError, ValueError) as e:
        raise FuzzOptionError(f"{args.reproduce}: malformed fuzz case: {e}") from None
    from dataclasses import replace

    from .. import programs
    from ..fuzz.world import recorded_answers
    from ..journal.canonical import encode

    llm = programs.get(target.program_id).primary_call or "llm"
    target = replace(target, world_json=encode(recorded_answers(trace.entries, llm)).decode())
    name = str(fz["property"])
    from ..replay.session import on_trace_data

    _, failures = on_trace_data(
        lambda: check(target, case, (name,)), args.reproduce, "fuzz target does not run"
    )
    now = next((m for n, m in failures if n == name), None)
    report = verify(args.reproduce, trace=trace)
    data = {
        "trace": args.reproduce,
        "property": name,
        "recorded": fz.get("message"),
        "now": now,
        "reproduces": now is not None,
        "same_message": now == fz.get("message"),
        "verify_identical": report.identical,
    }
    if args.json:
        render.print_json(data)
    else:
        con = render.console()
        con.print(
            f"{args.reproduce}: replay verify {'identical' if report.identical else 'DIVERGES'}"
        )
        if now is None:
            con.print(f"property {name} now holds (recorded: {fz.get('message')})", markup=False)
        else:
            con.print(f"property {name} still fails: {now}", highlight=False, markup=False)
    return 1 if now is not None else 0


def add_shrink(sub: Sub) -> None:
    """Register ``replay shrink``."""
    p = sub.add_parser(
        "shrink",
        help="minimise a recorded failing trace while its property still fails",
        description="Re-execute TRACE with its LLM calls softened (policy reply) and shortened "
        "(median latency) wherever the property still fails, and save the minimal run with "
        "its edits. Exit 1 the property fails (the minimal trace is saved), 0 it holds "
        "(nothing to shrink, nothing written), 2 unusable input.",
    )
    p.add_argument("trace", metavar="TRACE", help="a trace that fails the property")
    p.add_argument(
        "--property", required=True, metavar="P", help=f"the failing property: {_property_names()}"
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="minimal trace to write (not TRACE)"
    )
    p.add_argument(
        "--max-runs", type=count(1), default=300, help="re-executions allowed (default 300)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_shrink)


def cmd_shrink(args: argparse.Namespace) -> int:
    """Handler of ``replay shrink``."""
    from ..fuzz import properties as props
    from ..fuzz.shrink_trace import PropertyHolds, save_shrunk, shrink_trace
    from ..trace.reader import read_trace

    try:
        props.get(args.property)
    except props.UnknownProperty as e:
        raise FuzzOptionError(str(e.args[0])) from None
    check_output(args.output, inputs=(args.trace,))
    trace = read_trace(args.trace)
    try:
        result = shrink_trace(trace, args.property, max_runs=args.max_runs)
    except PropertyHolds as e:
        if args.json:
            render.print_json({"property": args.property, "holds": True, "output": None})
        else:
            render.console().print(f"{e}; nothing written", markup=False, highlight=False)
        return 0
    with atomic_output(args.output) as tmp:
        save_shrunk(
            trace,
            args.property,
            result,
            tmp,
            command=f"replay shrink {args.trace} --property {args.property}",
        )
    data = {
        "output": args.output,
        "property": args.property,
        "holds": False,
        "message": result.message,
        "llm_calls": result.calls,
        "kept_calls": result.kept,
        "runs": result.runs,
        "edits": len(result.edits),
    }
    if args.json:
        render.print_json(data)
    else:
        con = render.console()
        con.print(
            f"{args.property} still fails with {len(result.kept)} of {result.calls} LLM calls "
            f"as recorded (kept: {result.kept}); {result.runs} re-executions -> {args.output}",
            markup=False,
            highlight=False,
        )
        con.print(f"  {result.message}", markup=False, highlight=False)
    return 1
