"""The latency models reproduce the measured deciles, deterministically per seed."""

from __future__ import annotations

import random
import statistics

import pytest

from replaykit.llm import (
    COLD_START_MS,
    DEADLINES_MS,
    LATENCY_MODELS,
    LatencyModel,
    UnknownBackendError,
    deadline_ns,
    latency_model,
)

TABLE = {
    "llama3.2-1b": [130.3, 142.9, 146.5, 148.5, 150.2, 152.2, 154.0, 156.2, 158.4, 161.8, 185.4],
    "llama3-8b": [129.1, 180.1, 186.5, 191.3, 194.8, 198.6, 204.7, 210.9, 223.1, 231.4, 249.3],
    "llama3-70b": [197.3, 426.4, 453.3, 488.5, 493.6, 501.1, 519.0, 566.7, 581.3, 590.3, 612.7],
}
N = 10_000


def test_table_is_the_reference() -> None:
    assert {name: list(m.quantiles_ms) for name, m in LATENCY_MODELS.items()} == TABLE
    assert DEADLINES_MS == {"llama3.2-1b": 186.0, "llama3-8b": 250.0, "llama3-70b": 613.0}
    assert COLD_START_MS == 2128.0
    m = LATENCY_MODELS["llama3-8b"]
    assert (m.mean_ms, m.sd_ms, m.p95_ms, m.p99_ms) == (201.9, 20.9, 234.9, 240.7)


@pytest.mark.parametrize("name", list(TABLE))
def test_draws_reproduce_the_deciles(name: str) -> None:
    model = LATENCY_MODELS[name]
    rng = random.Random(1234)
    draws = sorted(model.sample_ms(rng) for _ in range(N))
    deciles = TABLE[name]
    assert deciles[0] <= draws[0] and draws[-1] <= deciles[-1]  # bounds are exact
    for k in range(1, 10):
        # the empirical k-th decile lies within 1 % of probability of the table's
        below = sum(d <= deciles[k] for d in draws) / N
        assert abs(below - k / 10) < 0.01, (name, k, below)
        empirical = draws[k * N // 10]
        width = max(deciles[k] - deciles[k - 1], deciles[k + 1] - deciles[k])
        assert abs(empirical - deciles[k]) <= 0.1 * width, (name, k, empirical)
    # the interpolated distribution's mean is close to the measured one
    assert statistics.fmean(draws) == pytest.approx(model.mean_ms, rel=0.015)


@pytest.mark.parametrize("name", list(TABLE))
def test_quantile_function_hits_the_table(name: str) -> None:
    model = LATENCY_MODELS[name]
    assert model.quantile_ms(0.0) == TABLE[name][0]
    assert model.quantile_ms(1.0) == TABLE[name][-1]
    for k, value in enumerate(TABLE[name]):
        assert model.quantile_ms(k / 10) == pytest.approx(value, abs=1e-9)
    assert model.quantile_ms(0.05) == pytest.approx((TABLE[name][0] + TABLE[name][1]) / 2)
    assert model.max_ms <= DEADLINES_MS[name]


def test_sampling_is_deterministic_per_seed() -> None:
    model = LATENCY_MODELS["llama3-70b"]

    def seq(seed: int) -> list[int]:
        rng = random.Random(seed)
        return [model.sample_ns(rng) for _ in range(50)]

    assert seq(7) == seq(7)
    assert seq(7) != seq(8)
    assert all(isinstance(v, int) for v in seq(7))


def test_fixed_and_scaled() -> None:
    fixed = LatencyModel.fixed(150)
    rng = random.Random(0)
    assert {fixed.sample_ns(rng) for _ in range(100)} == {150_000_000}
    assert fixed.deadline_ns == 150_000_000
    slow = LATENCY_MODELS["llama3.2-1b"].scaled(2)
    assert slow.quantiles_ms == tuple(2 * v for v in TABLE["llama3.2-1b"])
    assert slow.deadline_ms == 372.0 and slow.cold_start_ms == 2 * COLD_START_MS
    assert slow.name == "scaled:llama3.2-1b:2"
    with pytest.raises(ValueError):
        LATENCY_MODELS["llama3-8b"].scaled(0)
    with pytest.raises(ValueError):
        LatencyModel("bad", (2.0, 1.0))


def test_lookup_by_name_alias_and_spec() -> None:
    assert latency_model("llama3.2:1b") is LATENCY_MODELS["llama3.2-1b"]
    assert latency_model("8b") is LATENCY_MODELS["llama3-8b"]
    assert latency_model("fixed:90").quantiles_ms == (90.0, 90.0)
    assert latency_model("scaled:llama3:70b:0.5").max_ms == pytest.approx(612.7 / 2)
    assert deadline_ns("llama3.2:1b") == 186_000_000
    assert deadline_ns("llama3-8b") == 250_000_000
    assert deadline_ns("llama3:70b") == 613_000_000
    for bad in ("gpt-4", "fixed:abc", "scaled:llama3-8b:x"):
        with pytest.raises(UnknownBackendError):
            latency_model(bad)
