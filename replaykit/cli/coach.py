"""The coach's part of ``replay run``: options to a program config, and the summary table."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..errors import ReplayKitError
from ..reactor import Observer


class RunOptionError(ReplayKitError):
    """A ``replay run`` option does not fit the scenario."""


def prepare(
    args: argparse.Namespace,
) -> tuple[str, dict[str, Any], Any, dict[str, Any], int, Callable[[], Observer]]:
    """(program id, config, backend, backend identity, logical horizon, outcome factory)."""
    from ..coach.outcome import CoachOutcome
    from ..coach.policy import policy_rule
    from ..coach.program import PROGRAM_ID, build_program
    from ..coach.registration import config
    from ..coach.scenario import load_scenario
    from ..llm import make_backend, warm

    scenario = load_scenario(args.scenario)
    scenario.driver(args.driver)
    deadline = args.deadline
    model = args.model if args.model in scenario.models else None
    if args.llm == "policy":
        latency = args.model or model or scenario.default_model
        backend = make_backend(
            "policy",
            rule=policy_rule(scenario),
            latency=latency,
            seed=args.seed,
            realtime=args.realtime,
        )
    elif args.llm == "ollama":
        backend = make_backend(
            "ollama", model=args.model if model is None else None, host=args.host
        )
    else:
        backend = make_backend("embedded", seed=args.seed, grammar=args.grammar)
    cfg = config(scenario, args.driver, model, deadline)
    program = build_program(scenario, args.driver, None, deadline_ns=deadline, model=model)
    # Load the model before the run: loading is not part of any call's latency.
    warm(backend, program.coach.llm.model)
    described = backend.describe()
    if described.get("warm_error"):
        print(
            f"replay: warning: warming the model failed: {described['warm_error']}",
            file=sys.stderr,
        )
    identity = {**described, "deadline_ns": program.deadline, "model_key": program.model}
    return PROGRAM_ID, cfg, backend, identity, int(program.timeout or 0), CoachOutcome


def render_summary(con: Console, s: dict[str, Any]) -> None:
    """The end-of-run table: stop, envelope, instructions, actuations, misses, latency."""
    table = Table(
        title=f"{s['scenario']} · {s['driver']} · {s['model']} · deadline {s['deadline_ms']:g} ms",
        show_header=False,
    )
    if s["scenario"] == "stop_sign" or s.get("kind") == "stop":
        where = (
            f"stopped {s['stop_offset']:.2f} m before the sign"
            if s["stop_offset"] >= 0
            else f"{-s['stop_offset']:.2f} m past the sign"
        )
        table.add_row(
            "outcome",
            ("[green]" if s["stopped"] and s["stop_offset"] >= 0 else "[red]")
            + where
            + ("" if s["stopped"] else f" (still moving at {s['final_velocity']:.2f} m/s)"),
        )
    else:
        table.add_row(
            "outcome",
            f"final speed {s['final_velocity']:.2f} m/s, {s['final_remaining']:.2f} m left",
        )
    table.add_row("outside the safety envelope", f"{s['time_outside']:.1f} s")
    table.add_row("instructions spoken", str(s["instructions"]))
    table.add_row("actuation commands", str(s["actuations"]))
    table.add_row(
        "deadline misses",
        f"{s['deadline_misses']} executions of the LLM reaction "
        f"({s['misses_at_start']} late at start: the handler ran, no call; "
        f"{s['misses_at_check']} caught mid-reaction after a slow call)",
    )
    errors = s.get("llm_errors", 0)
    calls = f"{s['llm_calls']}"
    if errors:
        calls += f", [red]{errors} failed[/] (first: {escape(str(s.get('llm_error')))})"
    table.add_row("LLM calls", calls)
    if s["latency_median_ms"] is not None:
        table.add_row(
            "LLM latency" + (" (calls that answered)" if errors else ""),
            f"min {s['latency_min_ms']:.1f} ms · median "
            f"{s['latency_median_ms']:.1f} ms · max {s['latency_max_ms']:.1f} ms",
        )
    elif errors:
        table.add_row("LLM latency", "no call answered")
    con.print(table)
