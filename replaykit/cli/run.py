"""``replay run``: a live, recorded run of a scenario (or of the oracle example)."""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from typing import Any

from ..outputs import check_output, ensure_dir
from ..reactor import Environment, Observer, Reaction, Tag
from ..reactor.tag import format_time
from . import render
from .options import count, refuse, time_value

Sub = Any


def default_trace_path(name: str) -> str:
    """``traces/runs/<name>-<UTC timestamp>.mcap`` (the folder created and checked)."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    ensure_dir(os.path.join("traces", "runs"), "the default folder")
    return os.path.join("traces", "runs", f"{name}-{stamp}.mcap")


class Progress(Observer):
    """Reports logical time to a rich progress bar (or to stdout with --tags)."""

    def __init__(self, update: Any, every: int, echo_tags: bool) -> None:
        self.update = update
        self.every = every
        self.next = 0
        self.echo = echo_tags

    def tag_ended(self, tag: Tag) -> None:
        if self.echo:
            sys.stdout.write(f"tag {tag.time} {tag.microstep}\n")
            sys.stdout.flush()
        if tag.time >= self.next:
            self.next = tag.time + self.every
            self.update(tag.time)

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        pass


def add_run(sub: Sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario or an LF program live and record it",
        description="Run SCENARIO (stop_sign, speed_change, lane_change, a scenario TOML file, "
        "the 'oracle' example, or an LF program FILE.lf) and record every nondeterministic "
        "input and every output to an MCAP trace.",
    )
    p.add_argument(
        "scenario", metavar="SCENARIO", help="scenario name or TOML file, 'oracle', or FILE.lf"
    )
    p.add_argument(
        "--llm",
        choices=["embedded", "ollama", "policy"],
        help="LLM backend (default: embedded llama.cpp SmolLM2-135M)",
    )
    p.add_argument(
        "--model",
        help="model name (ollama) or latency profile (policy); also picks "
        "the deadline from the scenario's table",
    )
    p.add_argument(
        "--host", help="Ollama host, --llm ollama only (default: $OLLAMA_HOST or 127.0.0.1:11434)"
    )
    p.add_argument("--driver", help="driver profile (default: beginner)")
    p.add_argument(
        "--deadline",
        type=time_value(positive=True),
        help="LLM deadline, e.g. 250ms (default: the model's)",
    )
    p.add_argument(
        "--grammar",
        action="store_true",
        help="constrain replies to TOKEN|Message (--llm embedded only)",
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--realtime",
        dest="realtime",
        action="store_true",
        default=False,
        help="real clock: wait for physical time, as LF programs run by default",
    )
    mode.add_argument(
        "--fast",
        dest="realtime",
        action="store_false",
        help="simulated clock: no waiting; measured LLM latency advances virtual time "
        "(replay run's default)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed for the backend (default 0)")
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE.mcap",
        help="trace to write (default: traces/runs/<scenario>-<time>.mcap)",
    )
    p.add_argument("--record", dest="output", help=argparse.SUPPRESS)  # the old spelling
    p.add_argument(
        "--ticks", type=count(1, 10_000_000), help="oracle example only: ticks to run (default 30)"
    )
    p.add_argument("--echo-tags", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--guard",
        action="store_true",
        help="fail a reaction that reads the clock, randomness, the environment or the "
        "network outside the journal boundary (verify does by default)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    from ..lf.cli import add_run_options

    add_run_options(p)
    p.set_defaults(handler=cmd_run)


#: Options the oracle example does not use.
_COACH_ONLY = ("llm", "model", "host", "driver", "deadline", "grammar")


def _check_options(args: argparse.Namespace) -> None:
    """Refuse options that would be silently ignored; fill in the defaults."""
    if args.scenario == "oracle":
        for name in _COACH_ONLY:
            if getattr(args, name) not in (None, False):
                refuse(f"--{name}", "does not apply to the oracle example")
        args.ticks = 30 if args.ticks is None else args.ticks
        return
    if args.ticks is not None:
        refuse("--ticks", "applies to the oracle example only (a scenario sets its own length)")
    args.llm = args.llm or "embedded"
    args.driver = args.driver or "beginner"
    if args.host is not None and args.llm != "ollama":
        refuse("--host", f"applies to --llm ollama only, not --llm {args.llm}")
    if args.grammar and args.llm != "embedded":
        refuse("--grammar", f"applies to --llm embedded only, not --llm {args.llm}")


def cmd_run(args: argparse.Namespace) -> int:
    from ..trace.recording import record

    _check_options(args)
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    path = check_output(args.output) if args.output else None
    if args.scenario == "oracle":
        program, config, live, backend = (
            "replaykit.examples.oracle",
            {"ticks": args.ticks, "deadline_ms": 150, "seed": args.seed, "median_ms": 90},
            True,
            {"kind": "oracle", "model": "log-normal", "seed": args.seed},
        )
        horizon = args.ticks * 100_000_000
        summarize = None
    elif args.scenario.endswith(".lf"):
        from ..lf.cli import prepare as prepare_lf

        program, config, live, backend, horizon, summarize = prepare_lf(args)
    else:
        from .coach import prepare

        program, config, live, backend, horizon, summarize = prepare(args)
    path = path or default_trace_path(name)
    con = render.console(stderr=True)
    started = time.perf_counter()
    outcome: Any = summarize() if summarize else None
    show_bar = not args.json and not args.echo_tags and con.is_terminal
    from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
    from rich.progress import Progress as Bar

    bar = Bar(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[logical]}"),
        TimeElapsedColumn(),
        console=con,
        disable=not show_bar,
        transient=True,
    )
    with render.shown(bar):
        task = bar.add_task(f"{args.scenario}", total=horizon or None, logical="0 s")

        def update(t: int) -> None:
            bar.update(task, completed=t, logical=format_time(t))

        prog = Progress(update, 100_000_000, args.echo_tags)
        from ..reactor import Observers

        observer: Observer = Observers(prog, outcome) if outcome is not None else prog
        result = record(
            program,
            config,
            path,
            live=live,
            simulated=not args.realtime,
            backend=backend,
            observer=observer,
            seed=args.seed,
            guard=args.guard,
        )
    wall = time.perf_counter() - started
    env: Environment = result.env
    data: dict[str, Any] = {
        "trace": path,
        "tags": result.summary.tags,
        "end_tag": [result.summary.end_time, result.summary.end_microstep],
        "deadline_misses": result.summary.deadline_misses,
        "final_digest": result.summary.final_digest,
        "wall_seconds": round(wall, 3),
        "reactions": env.reactions_executed,
    }
    if outcome is not None and hasattr(outcome, "summary"):
        data["outcome"] = outcome.summary().as_dict()
    if args.json:
        render.print_json(data)
    else:
        out = render.console()
        if outcome is not None:
            from .coach import render_summary

            render_summary(out, data["outcome"])
        out.print(
            f"recorded {result.summary.tags} tags to {format_time(result.summary.end_time)} "
            f"in {wall:.2f} s wall, {result.summary.deadline_misses} deadline misses -> "
            f"[bold]{path}[/]"
        )
    return env.exit_status or 0  # an LF program's exit(n)
