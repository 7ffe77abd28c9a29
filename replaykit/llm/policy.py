"""The policy backend: a *model* of an LLM, not an LLM.

It answers with a rule's text (typically the scenario's fallback policy rendered as a
``TOKEN|Message`` line) and a latency drawn from a :class:`~replaykit.llm.latency.LatencyModel`
with its own seeded RNG. It lets a simulated run reproduce the timing behaviour the authors
measured (deadline misses included) without a model, fast and deterministically: the same
seed and the same sequence of requests give the same replies, latencies and token offsets.

Everything it reports says ``kind="policy"`` so a trace can never pass it off as a real
model's answers.
"""

from __future__ import annotations

import random
import re
import time
from collections.abc import Callable
from typing import Any

from .errors import FailureKind, failure
from .latency import LatencyModel
from .protocol import ChatRequest, Reply, Token

#: A rule maps a request (use ``request.values``, not the prompt text) to the reply text.
Rule = Callable[[ChatRequest], str]

# Word-sized pieces with their leading whitespace, like an LLM's streamed tokens; the
# pieces always concatenate back to the text.
_PIECE = re.compile(r"\s*(?:[^\s|]+\|?|\|)|\s+")


def split_tokens(text: str) -> list[str]:
    """Split ``text`` into word-sized pieces that concatenate back to it exactly."""
    return _PIECE.findall(text)


def spread_tokens(pieces: list[str], latency_ns: int) -> tuple[Token, ...]:
    """Give ``pieces`` arrival offsets evenly spaced over the latency, the last at the end."""
    n = len(pieces)
    return tuple(Token(p, latency_ns * (i + 1) // n) for i, p in enumerate(pieces))


class PolicyBackend:
    """A rule with a latency model, standing in for an LLM in simulated runs.

    ``rule`` computes the answer; ``latency`` the response time, drawn from
    ``random.Random(seed)`` once per call, so the n-th call's latency depends only on the
    seed and n. With ``cold_start`` the first call takes the model's cold-start time
    instead of a draw (the RNG is not consumed for it). With ``realtime`` the call really
    sleeps for the latency, for live runs on a real clock.
    """

    kind = "policy"

    def __init__(
        self,
        rule: Rule,
        latency: LatencyModel,
        seed: int,
        realtime: bool = False,
        cold_start: bool = False,
    ) -> None:
        self.rule = rule
        self.latency = latency
        self.seed = seed
        self.realtime = realtime
        self.cold_start = cold_start
        self._rng = random.Random(seed)
        self._calls = 0
        self._pieces: dict[str, list[str]] = {}

    def describe(self) -> dict[str, Any]:
        """Identity for the manifest; says plainly that this is a model, not an LLM."""
        return {
            "kind": self.kind,
            "note": "policy model standing in for an LLM; not an LLM",
            "rule": getattr(self.rule, "__qualname__", repr(self.rule)),
            "rule_module": getattr(self.rule, "__module__", None),
            "latency": self.latency.describe(),
            "seed": self.seed,
            "realtime": self.realtime,
            "cold_start": self.cold_start,
        }

    def next_latency_ns(self) -> int:
        """Draw the latency of the next call (advances the call counter and the RNG)."""
        first = self._calls == 0
        self._calls += 1
        if first and self.cold_start and self.latency.cold_start_ns is not None:
            return self.latency.cold_start_ns
        return self.latency.sample_ns(self._rng)

    def complete(self, request: ChatRequest) -> Reply:
        """Answer with the rule's text after the modelled latency; a failing rule is an error."""
        latency_ns = self.next_latency_ns()
        if self.realtime:
            time.sleep(latency_ns / 1e9)
        try:
            text = self.rule(request)
        except Exception as exc:  # a broken rule must not take the program down
            return Reply(
                "",
                (),
                latency_ns,
                failure(FailureKind.BACKEND, f"rule raised {type(exc).__name__}: {exc}"),
            )
        if not isinstance(text, str):
            return Reply(
                "",
                (),
                latency_ns,
                failure(FailureKind.BACKEND, f"rule returned {type(text).__name__}"),
            )
        pieces = self._pieces.get(text)
        if pieces is None:  # a rule has few answers: split each once
            pieces = split_tokens(text)
            if len(self._pieces) < 64:
                self._pieces[text] = pieces
        return Reply(text, spread_tokens(pieces, latency_ns), latency_ns)

    def close(self) -> None:
        """Nothing to release."""
