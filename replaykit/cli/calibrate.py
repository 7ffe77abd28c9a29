"""``replay calibrate``: the paper's deadline selection, as a recorded coach program.

The backend is imported only when a calibration runs (:mod:`replaykit.coach.calibrate`).
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from ..outputs import check_output
from . import render
from .options import refuse

Sub = Any


def add_calibrate(sub: Sub) -> None:
    """Register ``replay calibrate``."""
    p = sub.add_parser(
        "calibrate",
        help="measure LLM latency on the scenario's prompts and suggest a deadline",
        description="The paper's deadline selection (section IV-B): one call per state of a "
        "deterministic sweep (distance left from the start down to 0, velocity over the "
        "plausible range), latency min / median / p99 / max and the suggested deadline, the "
        "worst case. The sweep is recorded as a trace that `replay verify` accepts.",
    )
    p.add_argument(
        "--llm",
        choices=["embedded", "ollama", "policy"],
        default="embedded",
        help="LLM backend (default: embedded llama.cpp SmolLM2-135M)",
    )
    p.add_argument("--runs", type=int, default=300, help="calls to measure (default 300)")
    p.add_argument(
        "--scenario",
        default="stop_sign",
        help="scenario whose prompts are used (default stop_sign)",
    )
    p.add_argument(
        "--model",
        help="a model of the scenario's deadline table, else: the Ollama "
        "model name (ollama), a latency profile (policy) or a GGUF path (embedded)",
    )
    p.add_argument(
        "--host", help="Ollama host, --llm ollama only (default: $OLLAMA_HOST or 127.0.0.1:11434)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed for the backend (default 0)")
    p.add_argument(
        "--grammar",
        action="store_true",
        help="constrain replies to TOKEN|Message (--llm embedded only)",
    )
    p.add_argument(
        "--warmup",
        type=int,
        default=None,
        help="unrecorded calls first (default: 1 for an LLM, 0 for the policy)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE.mcap",
        help="trace to write (default: traces/runs/calibrate-<scenario>-<time>.mcap)",
    )
    p.add_argument("--record", dest="output", help=argparse.SUPPRESS)  # the old spelling
    p.add_argument("--json", action="store_true", help="machine-readable result")
    p.set_defaults(handler=cmd_calibrate)


def _backend(args: argparse.Namespace, scenario: Any) -> tuple[Any, str | None, str | None]:
    """(backend, deadline-table key or None, request model tag or None)."""
    from ..coach.policy import policy_rule
    from ..llm import make_backend

    key = args.model if args.model in scenario.models else None
    if args.llm == "policy":
        latency = args.model or scenario.default_model
        backend = make_backend(
            "policy", rule=policy_rule(scenario), latency=latency, seed=args.seed
        )
        return backend, key, None
    if args.llm == "ollama":
        backend = make_backend("ollama", model=args.model if key is None else None, host=args.host)
        return backend, key, args.model if key is None else None
    backend = make_backend(
        "embedded", model=args.model if key is None else None, seed=args.seed, grammar=args.grammar
    )
    return backend, key, None  # calibrate() warms it: loading is not a call's latency


def _model_name(identity: dict[str, Any], tag: str) -> str:
    """What answered: the embedded or Ollama model, the policy's latency profile, else the tag."""
    latency = identity.get("latency")
    if isinstance(latency, dict) and latency.get("name"):
        return f"policy model ({latency['name']} latency)"
    return str(identity.get("model") or tag)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run the sweep with a progress bar; print the table (or JSON)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.table import Table

    from ..coach.calibrate import MAX_RUNS, CalibrationError, calibrate
    from ..coach.scenario import load_scenario
    from .run import default_trace_path

    if not 1 <= args.runs <= MAX_RUNS:
        raise CalibrationError(f"--runs must be in 1..{MAX_RUNS}, got {args.runs}")
    if args.warmup is not None and args.warmup < 0:
        raise CalibrationError(f"--warmup must not be negative, got {args.warmup}")
    if args.host is not None and args.llm != "ollama":
        refuse("--host", f"applies to --llm ollama only, not --llm {args.llm}")
    if args.grammar and args.llm != "embedded":
        refuse("--grammar", f"applies to --llm embedded only, not --llm {args.llm}")
    if args.output:
        check_output(args.output)
    scenario = load_scenario(args.scenario)
    backend, key, tag = _backend(args, scenario)
    warmup = args.warmup if args.warmup is not None else (0 if args.llm == "policy" else 1)
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    path = args.output or default_trace_path(f"calibrate-{name}")
    con = render.console(stderr=True)
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=con,
        disable=args.json or not con.is_terminal,
        transient=True,
    )
    try:
        with render.shown(bar):
            task = bar.add_task(f"calibrate {args.llm}", total=args.runs)
            result = calibrate(
                scenario,
                backend,
                path,
                runs=args.runs,
                model=key,
                model_tag=tag,
                warmup=warmup,
                progress=lambda n: bar.update(task, completed=n),
            )
    finally:
        backend.close()
    if args.json:
        render.print_json(result.to_json())
        return 0
    s = result.stats
    table = Table(
        title=f"{result.scenario} · {args.llm} · {_model_name(result.backend, result.model_tag)}"
        f" · {s.calls} calls" + (f" ({s.errors} failed, not counted)" if s.errors else "")
    )
    for column in ("min", "median", "p99", "max", "mean (sd)", "suggested deadline"):
        table.add_column(column, justify="right")
    table.add_row(
        f"{s.min / 1e6:.1f} ms",
        f"{s.median / 1e6:.1f} ms",
        f"{s.p99 / 1e6:.1f} ms",
        f"{s.max / 1e6:.1f} ms",
        f"{s.mean / 1e6:.1f} ({s.sd / 1e6:.1f}) ms",
        f"[bold]{s.suggested_deadline_ns / 1e6:g} ms[/]",
    )
    out = render.console()
    out.print(table)
    out.print("deciles (ms): " + " ".join(f"{d / 1e6:.1f}" for d in s.deciles))
    out.print(
        f"suggested deadline = worst case of {s.calls} calls, rounded up to the ms; "
        f"use it with `replay run --deadline {s.suggested_deadline_ns / 1e6:g}ms`"
    )
    out.print(f"recorded -> [bold]{result.path}[/] (check it with `replay verify`)")
    return 0
