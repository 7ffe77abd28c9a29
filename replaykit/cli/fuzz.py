"""``replay fuzz`` and ``replay shrink``: property-based campaigns and trace minimisation.

``replay fuzz SCENARIO`` draws fuzz cases (LLM latencies and replies, driver actions) by
(seed, run index), runs each against the scenario's program in memory, checks the declared
properties, shrinks every failing property's first failure with Hypothesis and saves it as
an MCAP trace. ``replay fuzz --reproduce FILE`` reruns a saved failure. ``replay shrink``
minimises a recorded failing trace (e.g. a live run) with counterfactual edits.

Exit codes: 0 every property held, 1 a property failed, 2 unusable input.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from ..errors import ReplayKitError
from ..reactor.tag import parse_time
from . import render

Sub = Any


class FuzzOptionError(ReplayKitError):
    """A bad ``replay fuzz``/``replay shrink`` option."""


def add_fuzz(sub: Sub) -> None:
    """Register ``replay fuzz``."""
    p = sub.add_parser(
        "fuzz",
        help="fuzz LLM latency, replies and driver actions against properties",
        description="Run SCENARIO many times with fuzzed LLM latencies and replies and "
        "perturbed driver actions, check its properties, shrink and save every failure. "
        "Deterministic for a given --seed, whatever --workers or --ray. Exit 0 all held, "
        "1 a property failed, 2 unusable input.",
    )
    p.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?",
        help="scenario name or TOML file (not with --reproduce)",
    )
    p.add_argument("--runs", type=int, default=100, help="runs (default 100)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument(
        "--property",
        action="append",
        dest="properties",
        metavar="P",
        help="property to check (repeatable; default: the scenario's)",
    )
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster (extra: ray)")
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        default=os.path.join("traces", "fuzz"),
        help="folder for the shrunk failures (default traces/fuzz)",
    )
    p.add_argument(  # the old spelling
        "--save", dest="output", default=argparse.SUPPRESS, help=argparse.SUPPRESS
    )
    p.add_argument(
        "--time-budget", type=float, metavar="SECONDS", help="stop starting runs after this long"
    )
    p.add_argument("--driver", default="beginner", help="driver profile (default beginner)")
    p.add_argument("--deadline", help="LLM deadline, e.g. 100ms (default: the model's)")
    p.add_argument("--model", help="model key of the scenario (picks deadline and latency)")
    p.add_argument(
        "--max-calls",
        type=int,
        default=64,
        help="LLM answers a case scripts (later calls: policy at median latency)",
    )
    p.add_argument(
        "--min-calls",
        type=int,
        default=0,
        help="LLM answers a case scripts at least (reach late calls more often)",
    )
    p.add_argument("--no-replies", action="store_true", help="fuzz timing only")
    p.add_argument("--no-driver", action="store_true", help="keep the driver's script")
    p.add_argument(
        "--shrink-limit",
        type=int,
        default=1,
        help="failing runs shrunk and saved per property (default 1)",
    )
    p.add_argument(
        "--shrink-runs",
        type=int,
        default=200,
        help="runs the shrinker may spend per failure (default 200)",
    )
    p.add_argument("--reproduce", metavar="FILE", help="rerun a saved failure")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_fuzz)


def _spec(args: argparse.Namespace) -> Any:
    from ..coach.scenario import load_scenario
    from ..fuzz import properties as props
    from ..fuzz.campaign import CampaignSpec
    from ..fuzz.target import coach_target

    if args.runs < 0 or args.workers < 1 or args.max_calls < 0:
        raise FuzzOptionError("--runs and --max-calls must be >= 0 and --workers >= 1")
    scenario = load_scenario(args.scenario)
    deadline = None
    if args.deadline:
        try:
            deadline = parse_time(args.deadline)
        except ValueError as e:
            raise FuzzOptionError(f"--deadline: {e}") from None
    if args.model and args.model not in scenario.models and deadline is None:
        raise FuzzOptionError(
            f"--model {args.model}: not in the scenario's deadline table "
            f"({', '.join(scenario.models)}); give --deadline too"
        )
    target = coach_target(scenario, args.driver, args.model, deadline)
    try:
        names = args.properties or [
            p.name for p in props.for_scenario(scenario.name, scenario.kind)
        ]
        for n in names:
            p = props.get(n)
            if not props.applicable(p, scenario.kind, True):
                raise FuzzOptionError(f"property {n} does not apply to a {scenario.kind} scenario")
    except props.UnknownProperty as e:
        raise FuzzOptionError(str(e.args[0])) from None
    return CampaignSpec(
        target,
        tuple(names),
        args.seed,
        args.runs,
        args.max_calls,
        not args.no_replies,
        not args.no_driver,
        min_calls=args.min_calls,
    )


def cmd_fuzz(args: argparse.Namespace) -> int:
    """Handler of ``replay fuzz``."""
    if args.reproduce:
        return _reproduce(args)
    if not args.scenario:
        raise FuzzOptionError("give a SCENARIO (or --reproduce FILE)")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from ..fuzz.campaign import fuzz

    spec = _spec(args)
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
    with bar:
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
    if args.json:
        render.print_json(report.to_json())
        return 1 if report.failures else 0
    out = render.console()
    counts = report.counts()
    table = Table(
        title=f"fuzz {args.scenario} · seed {spec.seed} · {report.runs} runs · "
        f"{report.runs / max(1e-9, report.wall_seconds):.1f} runs/s overall"
    )
    table.add_column("property")
    table.add_column("failing runs", justify="right")
    table.add_column("first")
    table.add_column("minimal failure")
    by = {f.property: f for f in report.failures}
    for name in spec.properties:
        f = by.get(name)
        table.add_row(
            name,
            str(counts[name]),
            "" if f is None else f"run {f.run}",
            "[green]held[/]" if f is None else f.shrunk_message or f.message,
            style=None if f is None else "red",
        )
    out.print(table)
    for f in report.failures:
        if f.case is not None:
            out.print(
                f"[bold]{f.property}[/] minimal case ({f.shrink_runs} shrink runs): "
                f"{f.case.describe()}",
                markup=True,
                highlight=False,
            )
        if f.trace:
            out.print(f"  saved -> [bold]{f.trace}[/]")
    return 1 if report.failures else 0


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
        # Modules named in a trace are never imported: the program must be allow-listed.
        target = FuzzTarget.from_json({**fz["target"], "modules": []})
        case = FuzzCase.from_json(fz["case"])
    except (KeyError, TypeError, ValueError) as e:
        raise FuzzOptionError(f"{args.reproduce}: malformed fuzz case: {e}") from None
    name = str(fz["property"])
    _, failures = check(target, case, (name,))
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
            con.print(f"[green]property {name} now holds[/] (recorded: {fz.get('message')})")
        else:
            con.print(f"[red]property {name} still fails[/]: {now}", highlight=False)
    return 1 if now is not None else 0


def add_shrink(sub: Sub) -> None:
    """Register ``replay shrink``."""
    p = sub.add_parser(
        "shrink",
        help="minimise a recorded failing trace while its property still fails",
        description="Re-execute TRACE with its LLM calls softened (policy reply) and shortened "
        "(median latency) wherever the property still fails, and save the minimal run with "
        "its edits. Exit 0 saved, 2 unusable input (or the property holds).",
    )
    p.add_argument("trace", metavar="TRACE", help="a trace that fails the property")
    p.add_argument("--property", required=True, metavar="P", help="the failing property")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="minimal trace to write")
    p.add_argument("--max-runs", type=int, default=300, help="re-executions allowed")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_shrink)


def cmd_shrink(args: argparse.Namespace) -> int:
    """Handler of ``replay shrink``."""
    from ..fuzz import properties as props
    from ..fuzz.shrink_trace import save_shrunk, shrink_trace
    from ..trace.reader import read_trace

    try:
        props.get(args.property)
    except props.UnknownProperty as e:
        raise FuzzOptionError(str(e.args[0])) from None
    trace = read_trace(args.trace)
    result = shrink_trace(trace, args.property, max_runs=args.max_runs)
    save_shrunk(
        trace,
        args.property,
        result,
        args.output,
        command=f"replay shrink {args.trace} --property {args.property}",
    )
    data = {
        "output": args.output,
        "property": args.property,
        "message": result.message,
        "llm_calls": result.calls,
        "kept_calls": result.kept,
        "runs": result.runs,
        "edits": len(result.edits),
    }
    if args.json:
        render.print_json(data)
    else:
        render.console().print(
            f"{args.property} still fails with {len(result.kept)} of {result.calls} LLM calls "
            f"as recorded (kept: {result.kept}); {result.runs} re-executions -> "
            f"[bold]{args.output}[/]\n  {result.message}",
            highlight=False,
        )
    return 0
