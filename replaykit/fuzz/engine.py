"""Drawing cases by (seed, run index), and shrinking a failing case in the fuzzing domain.

A campaign must give run ``i`` of seed ``s`` the same case whether it runs in one process,
in a pool of workers or on a Ray cluster, and whatever release of Hypothesis is installed.
:func:`draw` therefore calls a generator (:mod:`.strategies`) with a ``random.Random``
seeded by ``(seed, index)`` alone: nothing depends on a search's state, on the modules a
process has loaded, or on any library's internals.

:func:`shrink` minimises a failing :class:`~.case.FuzzCase` with moves that mean something
for a reactor run with an LLM in the loop, each kept only while the property still fails:

1. *fewer LLM calls* (delta debugging): chunks of scripted answers, halving in size, become
   the unremarkable answer (the policy's reply at the tail latency); trailing unremarkable
   answers are dropped, since calls past the script get exactly that answer;
2. *fewer driver changes*: the profile's own script, else chunks of ticks reverted to it;
3. *less jitter*: none, else chunks of physical actions undelayed;
4. *plainer replies*: each remaining answer becomes the policy's, else the text ``NONE|``,
   else a shorter text (characters deleted in chunks);
5. *plainer latencies*: each remaining answer takes the tail latency, else moves towards
   the latency floor (the fastest measured call) by bisection to 0.1 ms, which leaves a
   deadline miss just over the deadline.

The passes repeat while they change something. Shrinking is bounded by a number of
executed runs (identical candidates are run once), so its result is deterministic. This
module uses no Hypothesis at all: Hypothesis's public API serves the ``@given`` tests over
the same generators (:func:`.strategies.strategy`).
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TypeVar

from .case import NO_ACTION, Answer, FuzzCase

T = TypeVar("T")

#: Latency bisection stops at this width, ns.
LATENCY_PRECISION_NS = 100_000
#: Most passes over the moves.
MAX_PASSES = 4


def run_seed(seed: int, index: int) -> int:
    """The generator seed of run ``index`` of campaign ``seed`` (stable across platforms)."""
    digest = hashlib.sha256(f"replaykit-fuzz:{seed}:{index}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


def draw(gen: Callable[[random.Random], T], seed: int, index: int) -> T:
    """The value ``gen`` makes for run ``index`` of campaign ``seed``."""
    return gen(random.Random(run_seed(seed, index)))


class _Budget:
    """Runs ``fails`` on new candidates until ``max_runs`` are spent; remembers verdicts."""

    def __init__(self, fails: Callable[[FuzzCase], bool], max_runs: int) -> None:
        self.fails = fails
        self.max_runs = max_runs
        self.runs = 0
        self.seen: dict[FuzzCase, bool] = {}

    def __call__(self, case: FuzzCase) -> bool:
        known = self.seen.get(case)
        if known is not None:
            return known
        if self.runs >= self.max_runs:
            return False
        self.runs += 1
        verdict = self.seen[case] = bool(self.fails(case))
        return verdict


def _normal(case: FuzzCase) -> Answer:
    return Answer(case.tail_latency_ns)


def _trim(case: FuzzCase) -> FuzzCase:
    """Drop trailing unremarkable answers and jitter (the same run, a shorter case)."""
    llm = list(case.llm)
    while llm and llm[-1] == _normal(case):
        llm.pop()
    jitter = list(case.jitter_ns)
    while jitter and jitter[-1] == 0:
        jitter.pop()
    return replace(case, llm=tuple(llm), jitter_ns=tuple(jitter))


def _ddmin(
    items: list[T],
    changed: Callable[[int], bool],
    plain: Callable[[int], T],
    keep: Callable[[list[T]], bool],
) -> list[T]:
    """Replace chunks of the ``changed`` positions by their ``plain`` value while ``keep``."""
    n = len(items)
    chunk = max(1, n)
    while True:
        for start in range(0, n, chunk):
            idx = [i for i in range(start, min(n, start + chunk)) if changed(i)]
            if not idx:
                continue
            trial = list(items)
            for i in idx:
                trial[i] = plain(i)
            if keep(trial):
                items = trial
        if chunk == 1:
            return items
        chunk = (chunk + 1) // 2


class _Shrinker:
    def __init__(self, fails: _Budget, script: Sequence[Sequence[int]], floor_ns: int) -> None:
        self.fails = fails
        self.script = [tuple(a) for a in script]
        self.floor_ns = floor_ns

    def ok(self, case: FuzzCase) -> bool:
        return self.fails(_trim(case))

    def calls(self, case: FuzzCase) -> FuzzCase:
        normal = _normal(case)
        llm = _ddmin(
            list(case.llm),
            lambda i: case.llm[i] != normal,
            lambda i: normal,
            lambda trial: self.ok(replace(case, llm=tuple(trial))),
        )
        return _trim(replace(case, llm=tuple(llm)))

    def driver(self, case: FuzzCase) -> FuzzCase:
        if case.driver is None:
            return case
        if self.ok(replace(case, driver=None)):
            return replace(case, driver=None)
        profile = [
            self.script[i] if i < len(self.script) else NO_ACTION for i in range(len(case.driver))
        ]
        actions = _ddmin(
            list(case.driver),
            lambda i: case.driver is not None and case.driver[i] != profile[i],
            lambda i: profile[i],
            lambda trial: self.ok(replace(case, driver=tuple(trial))),
        )
        return replace(case, driver=tuple(actions))

    def jitter(self, case: FuzzCase) -> FuzzCase:
        if not case.jitter_ns:
            return case
        delays = _ddmin(
            list(case.jitter_ns),
            lambda i: case.jitter_ns[i] != 0,
            lambda i: 0,
            lambda trial: self.ok(replace(case, jitter_ns=tuple(trial))),
        )
        return _trim(replace(case, jitter_ns=tuple(delays)))

    def _set(self, case: FuzzCase, i: int, a: Answer) -> FuzzCase:
        llm = list(case.llm)
        llm[i] = a
        return replace(case, llm=tuple(llm))

    def replies(self, case: FuzzCase) -> FuzzCase:
        for i in range(len(case.llm)):
            if i >= len(case.llm):
                break
            a = case.llm[i]
            if a.kind == "policy":
                continue
            for simpler in (Answer(a.latency_ns), Answer(a.latency_ns, "text", "NONE|")):
                if simpler != a and self.ok(self._set(case, i, simpler)):
                    case = self._set(case, i, simpler)
                    break
            a = case.llm[i]
            if a.kind == "text" and a.text != "NONE|":
                case = self._set(case, i, self._shorter(case, i, a))
        return _trim(case)

    def _shorter(self, case: FuzzCase, i: int, a: Answer) -> Answer:
        """Answer ``i``'s text with characters deleted while the property still fails."""

        def text(chars: list[str]) -> Answer:
            return Answer(a.latency_ns, "text", "".join(chars))

        chars = _ddmin(
            list(a.text),
            lambda j: True,
            lambda j: "",
            lambda trial: self.ok(self._set(case, i, text(trial))),
        )
        return text(chars)

    def latencies(self, case: FuzzCase) -> FuzzCase:
        for i in range(len(case.llm)):
            if i >= len(case.llm):
                break
            a = case.llm[i]
            if a.latency_ns == case.tail_latency_ns:
                continue
            if self.ok(self._set(case, i, replace(a, latency_ns=case.tail_latency_ns))):
                case = self._set(case, i, replace(a, latency_ns=case.tail_latency_ns))
                continue
            # Bisect between the floor (assumed to pass) and the failing latency.
            good, bad = self.floor_ns, a.latency_ns
            if good == bad:
                continue
            if self.ok(self._set(case, i, replace(a, latency_ns=good))):
                case = self._set(case, i, replace(a, latency_ns=good))
                continue
            while abs(bad - good) > LATENCY_PRECISION_NS:
                mid = (good + bad) // 2
                if self.ok(self._set(case, i, replace(a, latency_ns=mid))):
                    bad = mid
                else:
                    good = mid
            case = self._set(case, i, replace(a, latency_ns=bad))
        return _trim(case)


def shrink(
    case: FuzzCase,
    fails: Callable[[FuzzCase], bool],
    *,
    script: Sequence[Sequence[int]] = (),
    floor_ns: int = 0,
    max_runs: int = 300,
) -> tuple[FuzzCase, int]:
    """Minimise a failing case: (the smallest failing case found, runs spent).

    ``fails(case)`` runs the program and says whether the property still fails; at most
    ``max_runs`` distinct candidates are run. ``script`` is the driver profile's own
    actions and ``floor_ns`` the latency floor (see the module docstring). A case that does
    not fail is returned unchanged.
    """
    budget = _Budget(fails, max_runs)
    if not budget(case):
        return case, budget.runs
    s = _Shrinker(budget, script, floor_ns)
    current = _trim(case) if budget(_trim(case)) else case
    for _ in range(MAX_PASSES):
        before = current
        for move in (s.calls, s.driver, s.jitter, s.replies, s.latencies):
            current = move(current)
        if current == before or budget.runs >= max_runs:
            break
    return current, budget.runs
