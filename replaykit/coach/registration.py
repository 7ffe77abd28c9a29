"""The coach program as a trace may name it (declared in the ``replaykit.programs`` entry points).

A trace's manifest carries :func:`config` of the run: the *full* scenario (so a replay does
not depend on the TOML file still saying the same thing), the driver profile, the model and
the deadline. :func:`build` rebuilds the program from it; in a replay ``backend`` is None and
no backend exists, which is fine because a replaying boundary never performs a call.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..llm.latency import latency_model
from ..programs import Built, ProgramSpec
from .program import PROGRAM_ID, build_program
from .scenario import Scenario, scenario_from_config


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


def build(cfg: Mapping[str, Any], backend: Any) -> Built:
    """Build from :func:`config` output (``scenario`` may also be a built-in name).

    The config comes from a trace, which is untrusted: a scenario is the embedded table or
    the name of a built-in one, never a path to read (:func:`scenario_from_config`).
    """
    scenario = scenario_from_config(cfg.get("scenario"))
    deadline = cfg.get("deadline_ns")
    program = build_program(
        scenario,
        str(cfg.get("driver")),
        backend,
        deadline_ns=int(deadline) if deadline is not None else None,
        model=cfg.get("model"),
    )
    return Built(program, timeout=program.timeout)


def _with_deadline(cfg: Mapping[str, Any], ns: int) -> dict[str, Any]:
    return {**cfg, "deadline_ns": ns}


def _fill(cfg: Mapping[str, Any]) -> Any:
    """The declared model of a counterfactual coach run.

    An LLM question the trace cannot answer gets the scenario's rules (the policy model),
    with the recorded latency of the call it stands in for, or the model's median. A driver
    tick the trace has not recorded gets the profile's scripted action.
    """
    from ..llm.protocol import ChatRequest, Reply
    from .policy import policy_rule

    scenario = scenario_from_config(cfg.get("scenario"))
    rule = policy_rule(scenario)
    script = scenario.driver(str(cfg.get("driver"))).actions
    model = str(cfg.get("model") or scenario.default_model)
    median = round(latency_model(model).quantile_ms(0.5) * 1e6)

    def fill(name: str, request: Any, recorded: int | None) -> tuple[Any, int]:
        if name == "driver":
            tick = int(request["tick"])
            return list(script[tick]) if tick < len(script) else [1], 0
        req = ChatRequest(**{k: v for k, v in request.items()})
        latency = recorded if recorded is not None else median
        return Reply(rule(req), latency_ns=latency).to_json(), latency

    return fill


def _driver_reply(value: str) -> list[int]:
    """``driver@T=CODES``: the driver's action codes at T, comma-separated (``1`` or ``0,2``)."""
    return [int(x) for x in value.split(",")]


def _outcome() -> Any:
    from .outcome import CoachOutcome

    class Outcome(CoachOutcome):
        def summary(self) -> Any:
            return super().summary().as_dict()

    return Outcome()


def _verdict(s: Mapping[str, Any]) -> str:
    if s["scenario"].startswith("stop"):
        ok = s["stopped"] and s["stop_offset"] >= 0
        return "stops before the sign" if ok else "does not stop before the sign"
    return "inside the envelope" if s["time_outside"] == 0 else "leaves the envelope"


#: Declared in the ``replaykit.programs`` entry-point group (pyproject.toml).
SPEC = ProgramSpec(
    PROGRAM_ID,
    build,
    ("replaykit.coach",),
    log_ports=frozenset({"main.coach.planner.planned_instr"}),
    primary_call="llm",
    with_deadline=_with_deadline,
    fill=_fill,
    fill_name="policy (the scenario's rules, at the recorded latency)",
    outcome=_outcome,
    verdict=_verdict,
    reply_edits={"driver": _driver_reply},
    latency_model=latency_model,
)
