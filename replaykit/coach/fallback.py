"""Evaluating the rule tables of a scenario: the fallback policy and actuation commands.

Both are ordered lists of data rules (see :class:`~replaykit.coach.scenario.FallbackRule`
and :class:`~replaykit.coach.scenario.ActuationRule`); the first rule whose conditions all
hold wins. The deadline handler answers with :func:`fallback_policy` when the LLM is late;
the planner's actuation mode picks its command with :func:`actuation_command`.
"""

from __future__ import annotations

from collections.abc import Sequence

from .plant import DEFAULT_HEAD, DEFAULT_STEER
from .scenario import ActuationRule, FallbackRule


def fallback_policy(
    rules: Sequence[FallbackRule],
    rd: float,
    v: float,
    steer: str | None = None,
    head: str | None = None,
) -> tuple[str, str]:
    """The (token, message) of the first matching rule, or ``("NONE", "")``.

    Before the car has reported a steer or head position they count as centred, as the
    lane-change program assumes.
    """
    steer = DEFAULT_STEER if steer is None else steer
    head = DEFAULT_HEAD if head is None else head
    for rule in rules:
        if (
            rule.rd.holds(rd)
            and rule.v.holds(v)
            and steer not in rule.steer_not
            and head not in rule.head_not
        ):
            return rule.token, rule.message
    return "NONE", ""


def actuation_command(rules: Sequence[ActuationRule], rd: float, v: float) -> ActuationRule | None:
    """The first actuation rule that applies at (rd, v), or None (send nothing)."""
    for rule in rules:
        if rule.rd.holds(rd) and rule.v.holds(v):
            return rule
    return None
