"""Latency models: the measured LLM response-time distributions, for simulated runs.

The authors measured 300 calls per model (REFERENCE.md section 3). A :class:`LatencyModel`
keeps the deciles of those calls (min, 10 %, ..., 90 %, max) and samples by inverse-CDF
linear interpolation between them: a uniform draw ``u`` in [0, 1) picks the segment
``floor(10 u)`` and a point inside it. Draws therefore never leave [min, max] and their
quantiles converge on the table. Sampling takes the caller's :class:`random.Random`, so the
sequence is a pure function of the seed.

Each model also carries its deadline (the worst case of the 300 calls, rounded as the
authors did), the measured mean and standard deviation, p95/p99 and the cold first call.
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass, replace
from typing import Any

from .errors import UnknownBackendError

#: The cold first call the authors observed (model load plus first inference), ms.
COLD_START_MS = 2128.0


@dataclass(frozen=True, slots=True)
class LatencyModel:
    """A latency distribution given by equally spaced quantiles, in milliseconds.

    ``quantiles_ms`` holds ``k + 1`` non-decreasing values at probabilities ``0, 1/k, ...,
    1`` (for the measured models ``k = 10``: the deciles with min and max). The summary
    figures (mean, sd, p95, p99) are the measured ones, kept for reports; sampling uses only
    the quantiles.
    """

    name: str
    quantiles_ms: tuple[float, ...]
    deadline_ms: float | None = None
    mean_ms: float | None = None
    sd_ms: float | None = None
    p95_ms: float | None = None
    p99_ms: float | None = None
    cold_start_ms: float | None = None

    def __post_init__(self) -> None:
        q = self.quantiles_ms
        if len(q) < 2:
            raise ValueError(f"latency model {self.name!r} needs at least two quantiles")
        if any(not math.isfinite(v) or v < 0 for v in q):
            raise ValueError(f"latency model {self.name!r} has a negative or non-finite quantile")
        if any(b < a for a, b in itertools.pairwise(q)):
            raise ValueError(f"latency model {self.name!r} quantiles must be non-decreasing")

    @property
    def min_ms(self) -> float:
        """The smallest latency the model can produce."""
        return self.quantiles_ms[0]

    @property
    def max_ms(self) -> float:
        """The largest latency the model can produce."""
        return self.quantiles_ms[-1]

    def quantile_ms(self, p: float) -> float:
        """The latency at probability ``p`` in [0, 1], interpolating linearly between quantiles."""
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"probability must be in [0, 1], got {p}")
        q = self.quantiles_ms
        pos = p * (len(q) - 1)
        i = min(int(pos), len(q) - 2)
        return q[i] + (pos - i) * (q[i + 1] - q[i])

    def sample_ms(self, rng: random.Random) -> float:
        """One latency draw in ms, consuming exactly one ``rng.random()``."""
        return self.quantile_ms(rng.random())

    def sample_ns(self, rng: random.Random) -> int:
        """One latency draw in integer nanoseconds (what replies and journals carry)."""
        return round(self.sample_ms(rng) * 1_000_000)

    @property
    def deadline_ns(self) -> int | None:
        """The deadline in integer nanoseconds, if the model has one."""
        return None if self.deadline_ms is None else round(self.deadline_ms * 1_000_000)

    @property
    def cold_start_ns(self) -> int | None:
        """The cold first call in integer nanoseconds, if the model has one."""
        return None if self.cold_start_ms is None else round(self.cold_start_ms * 1_000_000)

    @classmethod
    def fixed(cls, ms: float, name: str | None = None) -> LatencyModel:
        """A model that always answers in ``ms`` (deadline ``ms`` too, no cold start)."""
        return cls(
            name or f"fixed:{ms:g}",
            (float(ms), float(ms)),
            deadline_ms=float(ms),
            mean_ms=float(ms),
            sd_ms=0.0,
            p95_ms=float(ms),
            p99_ms=float(ms),
        )

    def scaled(self, factor: float, name: str | None = None) -> LatencyModel:
        """This model with every figure (quantiles, deadline, summaries) multiplied by ``factor``.

        Useful for "what if the LLM were twice as slow" runs; a scaled model keeps the shape
        of the measured distribution.
        """
        if not math.isfinite(factor) or factor <= 0:
            raise ValueError(f"scale factor must be positive, got {factor}")

        def s(v: float | None) -> float | None:
            return None if v is None else v * factor

        return replace(
            self,
            name=name or f"scaled:{self.name}:{factor:g}",
            quantiles_ms=tuple(v * factor for v in self.quantiles_ms),
            deadline_ms=s(self.deadline_ms),
            mean_ms=s(self.mean_ms),
            sd_ms=s(self.sd_ms),
            p95_ms=s(self.p95_ms),
            p99_ms=s(self.p99_ms),
            cold_start_ms=s(self.cold_start_ms),
        )

    def describe(self) -> dict[str, Any]:
        """JSON-compatible identity of the model, for the trace manifest."""
        return {
            "name": self.name,
            "quantiles_ms": list(self.quantiles_ms),
            "deadline_ms": self.deadline_ms,
            "mean_ms": self.mean_ms,
            "sd_ms": self.sd_ms,
            "p95_ms": self.p95_ms,
            "p99_ms": self.p99_ms,
            "cold_start_ms": self.cold_start_ms,
        }


# name: deciles (min, 10 %, ..., 90 %, max) and "deadline mean sd p95 p99", all ms.
_MEASURED = {
    "llama3.2-1b": (
        "130.3 142.9 146.5 148.5 150.2 152.2 154.0 156.2 158.4 161.8 185.4",
        "186 152.7 8.7 167.8 182.4",
    ),
    "llama3-8b": (
        "129.1 180.1 186.5 191.3 194.8 198.6 204.7 210.9 223.1 231.4 249.3",
        "250 201.9 20.9 234.9 240.7",
    ),
    "llama3-70b": (
        "197.3 426.4 453.3 488.5 493.6 501.1 519.0 566.7 581.3 590.3 612.7",
        "613 497.8 94.7 597.2 602.5",
    ),
}


def _measured(name: str, deciles: str, summary: str) -> LatencyModel:
    deadline, mean, sd, p95, p99 = (float(v) for v in summary.split())
    return LatencyModel(
        name,
        tuple(float(v) for v in deciles.split()),
        deadline_ms=deadline,
        mean_ms=mean,
        sd_ms=sd,
        p95_ms=p95,
        p99_ms=p99,
        cold_start_ms=COLD_START_MS,
    )


#: The three measured models of REFERENCE.md section 3, by canonical name.
LATENCY_MODELS: dict[str, LatencyModel] = {
    name: _measured(name, *figures) for name, figures in _MEASURED.items()
}

#: Other spellings of the measured models (Ollama tags, short sizes).
ALIASES: dict[str, str] = {
    "llama3.2:1b": "llama3.2-1b",
    "1b": "llama3.2-1b",
    "llama3:8b": "llama3-8b",
    "llama3.1:8b": "llama3-8b",
    "8b": "llama3-8b",
    "llama3:70b": "llama3-70b",
    "llama3.1:70b": "llama3-70b",
    "70b": "llama3-70b",
}

#: Deadline per model, ms: the worst case of the 300 measured calls.
DEADLINES_MS: dict[str, float] = {
    name: m.deadline_ms for name, m in LATENCY_MODELS.items() if m.deadline_ms is not None
}


def canonical_model_name(name: str) -> str:
    """The canonical name (``llama3.2-1b`` ...) of a measured model or one of its aliases."""
    key = name.strip().lower()
    key = ALIASES.get(key, key)
    if key not in LATENCY_MODELS:
        known = sorted([*LATENCY_MODELS, *ALIASES])
        raise UnknownBackendError("latency model", name, known)
    return key


def deadline_ns(model: str) -> int:
    """The coach's deadline for ``model`` (a canonical name or alias), in nanoseconds."""
    return round(DEADLINES_MS[canonical_model_name(model)] * 1_000_000)


def latency_model(spec: str) -> LatencyModel:
    """Look a latency model up by spec.

    ``spec`` is a measured model's name or alias (``llama3-8b``, ``llama3:8b``, ``8b``),
    ``fixed:<ms>`` or ``scaled:<name>:<factor>``.
    """
    kind, _, rest = spec.partition(":")
    if kind == "fixed" and rest:
        try:
            return LatencyModel.fixed(float(rest))
        except ValueError:
            pass
    elif kind == "scaled" and rest:
        base, _, factor = rest.rpartition(":")
        try:
            return latency_model(base).scaled(float(factor))
        except ValueError:
            pass
    else:
        return LATENCY_MODELS[canonical_model_name(spec)]
    raise UnknownBackendError(
        "latency model", spec, [*LATENCY_MODELS, "fixed:<ms>", "scaled:<name>:<factor>"]
    )
