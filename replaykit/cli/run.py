"""``replay run``: a live, recorded run of a scenario (or of the oracle example)."""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from typing import Any

from ..reactor import Environment, Observer, Reaction, Tag
from ..reactor.tag import format_time
from . import render
from .keys import add_sign_option, command_line, signing_key

Sub = Any


def default_trace_path(name: str) -> str:
    """``traces/runs/<name>-<UTC timestamp>.mcap``."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    os.makedirs(os.path.join("traces", "runs"), exist_ok=True)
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
        help="run a scenario live and record it",
        description="Run SCENARIO (stop_sign, speed_change, lane_change, a scenario TOML file, "
        "or the 'oracle' example) and record every nondeterministic input and every output "
        "to an MCAP trace.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name or TOML file, or 'oracle'")
    p.add_argument(
        "--llm",
        choices=["embedded", "ollama", "policy"],
        default="embedded",
        help="LLM backend (default: embedded llama.cpp SmolLM2-135M)",
    )
    p.add_argument(
        "--model",
        help="model name (ollama) or latency profile (policy); also picks "
        "the deadline from the scenario's table",
    )
    p.add_argument("--host", help="Ollama host (default: $OLLAMA_HOST or 127.0.0.1:11434)")
    p.add_argument("--driver", default="beginner", help="driver profile (default: beginner)")
    p.add_argument("--deadline", help="LLM deadline, e.g. 250ms (default: the model's)")
    p.add_argument(
        "--grammar", action="store_true", help="constrain embedded replies to TOKEN|Message"
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--realtime",
        dest="realtime",
        action="store_true",
        default=False,
        help="real clock: wait for physical time (the LF default)",
    )
    mode.add_argument(
        "--fast",
        dest="realtime",
        action="store_false",
        help="simulated clock: no waiting; measured LLM latency advances virtual time (default)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed for the backend (default 0)")
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE.mcap",
        help="trace to write (default: traces/runs/<scenario>-<time>.mcap)",
    )
    p.add_argument("--record", dest="output", help=argparse.SUPPRESS)  # the old spelling
    p.add_argument("--ticks", type=int, default=30, help="oracle example only: ticks to run")
    p.add_argument("--echo-tags", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--guard",
        action="store_true",
        help="fail a reaction that reads the clock, randomness, the environment or the "
        "network outside the journal boundary (verify does by default)",
    )
    add_sign_option(p)
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.set_defaults(handler=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    from ..replay.session import record

    key = signing_key(args.sign)  # a bad key is refused before anything runs
    if args.scenario == "oracle":
        program, config, live, backend = (
            "replaykit.examples.oracle",
            {"ticks": args.ticks, "deadline_ms": 150, "seed": args.seed, "median_ms": 90},
            True,
            {"kind": "oracle", "model": "log-normal", "seed": args.seed},
        )
        horizon = args.ticks * 100_000_000
        summarize = None
    else:
        from .coach import prepare

        program, config, live, backend, horizon, summarize = prepare(args)
    path = args.output or default_trace_path(os.path.splitext(os.path.basename(args.scenario))[0])
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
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
    with bar:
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
            sign=key.sign if key is not None else None,
            command=command_line(sys.argv[1:]),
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
        "signer": key.public.fingerprint if key is not None else None,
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
            + (f", signed by {key.public.fingerprint}" if key is not None else "")
        )
    return 0
