"""Evaluating the rule tables of a scenario: the fallback policy and actuation commands.

Both are ordered lists of data rules (see :class:`~replaykit.coach.scenario.FallbackRule`
and :class:`~replaykit.coach.scenario.ActuationRule`); the first rule whose conditions all
hold wins. The deadline handler answers with :func:`fallback_policy` when the LLM is late;
the planner's actuation mode picks its command with :func:`actuation_command`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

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
    for token, message, rd_holds, v_holds, steer_not, head_not in _plan(rules):
        if rd_holds(rd) and v_holds(v) and steer not in steer_not and head not in head_not:
            return token, message
    return "NONE", ""


#: A rule as :func:`fallback_policy` evaluates it: token, message, the two bounds as
#: predicates (Bounds.predicate), steer_not, head_not.
_Row = tuple[
    str, str, Callable[[float], bool], Callable[[float], bool], tuple[str, ...], tuple[str, ...]
]
#: The rows of each rule table seen, by identity (the table is kept, so its id stays its
#: own): the deadline handler and the policy backend evaluate one table per reaction.
_PLANS: dict[int, tuple[Sequence[FallbackRule], tuple[_Row, ...]]] = {}


def _plan(rules: Sequence[FallbackRule]) -> tuple[_Row, ...]:
    entry = _PLANS.get(id(rules))
    if entry is not None and entry[0] is rules:
        return entry[1]
    rows = tuple(
        (r.token, r.message, r.rd.predicate(), r.v.predicate(), r.steer_not, r.head_not)
        for r in rules
    )
    if type(rules) is tuple:  # immutable (a Scenario's): worth keeping
        if len(_PLANS) >= 64:
            _PLANS.clear()
        _PLANS[id(rules)] = (rules, rows)
    return rows


def actuation_command(rules: Sequence[ActuationRule], rd: float, v: float) -> ActuationRule | None:
    """The first actuation rule that applies at (rd, v), or None (send nothing)."""
    for rule in rules:
        if rule.rd.holds(rd) and rule.v.holds(v):
            return rule
    return None
