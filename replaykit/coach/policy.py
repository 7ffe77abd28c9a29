"""The scenario's rules as an answer model, for the ``policy`` backend.

The policy backend is a model, not an LLM: it answers each request with what the
scenario's own rule table says for the request's values (the same thresholds the prompt
states and the fallback applies), with latency drawn from a measured distribution. It makes
simulated runs fast and their outcome predictable, and it is the declared model that fills in
answers a what-if run needs but the trace does not have.
"""

from __future__ import annotations

from collections.abc import Callable

from ..llm.protocol import ChatRequest
from .fallback import fallback_policy
from .scenario import Scenario


def policy_rule(scenario: Scenario) -> Callable[[ChatRequest], str]:
    """``request -> "TOKEN|Message"`` from the scenario's rule table."""
    rules = scenario.fallback

    def rule(request: ChatRequest) -> str:
        values = request.values
        steer = values.get("steer")
        head = values.get("head")
        token, message = fallback_policy(
            rules,
            float(values.get("rd", 0.0)),
            float(values.get("v", 0.0)),
            steer=None if steer is None else str(steer),
            head=None if head is None else str(head),
        )
        return f"{token}|{message}"

    return rule
