"""Drawing cases by (seed, run index) and shrinking failures: the Hypothesis engine.

A campaign must give run ``i`` of seed ``s`` the same case whether it runs in one process,
in a pool of workers or on a Ray cluster, so a case cannot depend on a search's state.
:func:`draw` therefore generates each case independently from a random generator seeded by
``(seed, index)``, through Hypothesis's own data generation (the strategies are ordinary
Hypothesis strategies), and returns the choice sequence it made. :func:`shrink` hands that
choice sequence to Hypothesis's shrinker, which minimises it while the property still fails.

This is the only module that touches Hypothesis internals
(``hypothesis.internal.conjecture``); the public ``@given`` API runs a search, and a search
cannot be split by run index. No example database is used (nothing is written to the
repository), and shrinking is bounded by a number of runs, not by time, so its result is
deterministic.
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.control import BuildContext
from hypothesis.errors import StopTest
from hypothesis.internal.conjecture.data import ConjectureData, Status
from hypothesis.internal.conjecture.engine import ConjectureRunner, RunIsComplete
from hypothesis.internal.conjecture.providers import HypothesisProvider
from hypothesis.internal.escalation import InterestingOrigin

T = TypeVar("T")
Choices = tuple[Any, ...]


def run_seed(seed: int, index: int) -> int:
    """The generator seed of run ``index`` of campaign ``seed`` (stable across platforms)."""
    digest = hashlib.sha256(f"replaykit-fuzz:{seed}:{index}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


class _Provider(HypothesisProvider):
    """Hypothesis's provider without its constant pool.

    Hypothesis sometimes injects "interesting" constants, including ones mined from the
    modules loaded in the process; a parent and a worker load different modules, so the
    same (seed, index) would draw different cases. Edge values come from the strategies
    themselves instead.
    """

    def _maybe_draw_constant(self, choice_type: Any, constraints: Any, *, p: float = 0.05) -> None:
        return None


def draw(strategy: st.SearchStrategy[T], seed: int, index: int) -> tuple[T, Choices]:
    """The case of run ``index`` of campaign ``seed``, and the choices that made it.

    A draw Hypothesis rejects (an overrun of its choice budget) is retried with the next
    derived generator, so the result still depends on (seed, index) alone.
    """
    base = run_seed(seed, index)
    for attempt in range(100):
        data = ConjectureData(random=random.Random(base + attempt), provider=_Provider)
        try:
            value = _draw(data, strategy)
        except StopTest:
            continue
        data.freeze()
        return value, tuple(data.choices)
    raise RuntimeError(f"the strategy rejected 100 draws for run {index} of seed {seed}")


def _draw(data: ConjectureData, strategy: st.SearchStrategy[T]) -> T:
    # Strategies built with .map()/@composite need a build context, as inside @given.
    with BuildContext(data, is_final=False, wrapped_test=_draw):
        return data.draw(strategy)


def replay_choices(strategy: st.SearchStrategy[T], choices: Sequence[Any]) -> T:
    """The value ``strategy`` draws from a recorded choice sequence."""
    return _draw(ConjectureData.for_choices(list(choices)), strategy)


class _Budget(Exception):
    """The shrink budget is spent."""


_ORIGIN = InterestingOrigin.from_exception(AssertionError("property failed"))


def shrink(
    strategy: st.SearchStrategy[T],
    choices: Sequence[Any],
    fails: Callable[[T], bool],
    max_runs: int = 300,
) -> tuple[T, Choices, int]:
    """Minimise a failing case: (smallest failing value, its choices, runs spent).

    ``fails(value)`` re-runs the program and says whether the property still fails.
    Hypothesis's shrinker proposes simpler choice sequences (shorter lists, smaller
    integers, earlier ``one_of`` branches: the policy's reply, the median latency, the
    driver's own action); at most ``max_runs`` of them are executed.
    """
    runs = 0
    best_value: Any = replay_choices(strategy, choices)
    best_choices: Choices = tuple(choices)

    def test(data: ConjectureData) -> None:
        nonlocal runs
        value = _draw(data, strategy)
        if runs >= max_runs:
            raise _Budget
        runs += 1
        if fails(value):
            data.mark_interesting(_ORIGIN)

    conf = settings(
        database=None,
        max_examples=1,
        deadline=None,
        phases=[Phase.shrink],
        suppress_health_check=list(HealthCheck),
        report_multiple_bugs=False,
    )
    runner = ConjectureRunner(test, settings=conf, random=random.Random(0))
    try:
        result = runner.cached_test_function(list(choices))
        if getattr(result, "status", None) != Status.INTERESTING:
            return best_value, best_choices, runs
        runner.shrink_interesting_examples()
    except (_Budget, RunIsComplete, StopTest):
        pass
    if runner.interesting_examples:
        found = min(runner.interesting_examples.values(), key=lambda d: len(d.choices))
        best_choices = tuple(found.choices)
        best_value = replay_choices(strategy, best_choices)
    return best_value, best_choices, runs
