"""The structured prompt (paper section III-C, REFERENCE.md section 4).

The system message comes verbatim from the scenario; the user message renders the runtime
values with two decimals through the scenario's template. The request also carries the raw
values (``rd``, ``v`` and, for lane change, ``head`` and ``steer``), so a model backend can
answer without parsing text, and the journal digest covers exactly what was asked.
"""

from __future__ import annotations

from ..llm.protocol import ChatRequest
from .plant import DEFAULT_HEAD, DEFAULT_STEER
from .scenario import Scenario


def user_message(scenario: Scenario, rd: float, v: float, head: str, steer: str) -> str:
    """The user message for the current values."""
    return scenario.prompt.user.format(rd=rd, v=v, head=head, steer=steer)


def build_request(
    scenario: Scenario,
    model: str,
    rd: float,
    v: float,
    head: str | None = None,
    steer: str | None = None,
) -> ChatRequest:
    """The chat request LLMInference sends for distance ``rd`` and velocity ``v``."""
    head = DEFAULT_HEAD if head is None else head
    steer = DEFAULT_STEER if steer is None else steer
    values: dict[str, object] = {"rd": rd, "v": v}
    if scenario.lane:
        values["head"] = head
        values["steer"] = steer
    return ChatRequest(
        model=model,
        system=scenario.prompt.system,
        user=user_message(scenario, rd, v, head, steer),
        temperature=scenario.prompt.temperature,
        num_predict=scenario.prompt.num_predict,
        values=values,
    )
