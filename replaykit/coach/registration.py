"""Registers the coach program in replaykit's allow-list of programs (``replaykit.programs``).

A trace's manifest carries :func:`config` of the run: the *full* scenario (so a replay does
not depend on the TOML file still saying the same thing), the driver profile, the model and
the deadline. :func:`build` rebuilds the program from it; in a replay ``live`` is None and
no backend exists, which is fine because a replaying boundary never performs a call.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..programs import Built, ProgramSpec, register
from .program import PROGRAM_ID, build_program
from .scenario import Scenario, load_scenario, parse_scenario


def config(
    scenario: Scenario,
    driver: str,
    model: str | None = None,
    deadline_ns: int | None = None,
) -> dict[str, Any]:
    """The manifest config of a run: plain JSON data that :func:`build` accepts."""
    return {
        "scenario": scenario.model_dump(mode="json"),
        "driver": driver,
        "model": model or scenario.default_model,
        "deadline_ns": deadline_ns,
    }


def build(cfg: Mapping[str, Any], live: Any) -> Built:
    """Build from :func:`config` output (``scenario`` may also be a name or a path)."""
    raw = cfg.get("scenario")
    if isinstance(raw, Mapping):
        scenario = parse_scenario(dict(raw), "manifest config")
    else:
        scenario = load_scenario(str(raw))
    deadline = cfg.get("deadline_ns")
    program = build_program(
        scenario,
        str(cfg.get("driver")),
        live,
        deadline_ns=int(deadline) if deadline is not None else None,
        model=cfg.get("model"),
    )
    return Built(program, timeout=program.timeout)


SPEC = register(ProgramSpec(
    PROGRAM_ID, build, ("replaykit.coach",),
    log_ports=frozenset({"main.coach.planner.planned_instr"}),
))
