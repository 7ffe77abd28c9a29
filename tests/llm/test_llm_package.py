"""The package facade: exports and the backend factory."""

from __future__ import annotations

import types
from pathlib import Path

import pytest

import replaykit.llm as llm
from replaykit.errors import ReplayKitError
from replaykit.llm import (
    BackendConfigError,
    BackendUnavailableError,
    FailureKind,
    LatencyModel,
    OllamaBackend,
    PolicyBackend,
    UnknownBackendError,
    failure,
    failure_kind,
    make_backend,
)


def test_all_is_exactly_the_public_names() -> None:
    assert sorted(llm.__all__) == sorted(set(llm.__all__))
    for name in llm.__all__:
        assert getattr(llm, name) is not None
    public = {
        name
        for name, value in vars(llm).items()
        if name.isidentifier()
        and not name.startswith("_")
        and not isinstance(value, types.ModuleType)
        and name not in ("annotations", "Path")
    }
    assert public == set(llm.__all__)


def test_every_backend_satisfies_the_protocol() -> None:
    policy = make_backend("policy", seed=1, rule=lambda _r: "NONE|")
    ollama = make_backend("ollama", model="llama3.2:1b", host="http://127.0.0.1:1")
    for backend in (policy, ollama):
        assert isinstance(backend, llm.Backend)
    assert isinstance(policy, PolicyBackend) and isinstance(ollama, OllamaBackend)
    assert policy.latency is llm.LATENCY_MODELS["llama3.2-1b"]


def test_factory_options() -> None:
    p = make_backend("policy", model="llama3:70b", seed=2, rule=lambda _r: "NONE|", realtime=True)
    assert isinstance(p, PolicyBackend)
    assert p.latency.name == "llama3-70b" and p.realtime and p.seed == 2
    fixed = LatencyModel.fixed(5)
    q = make_backend("policy", seed=0, rule=lambda _r: "", latency=fixed)
    assert isinstance(q, PolicyBackend) and q.latency is fixed
    r = make_backend("policy", seed=0, rule=lambda _r: "", latency="scaled:8b:2")
    assert isinstance(r, PolicyBackend) and r.latency.max_ms == pytest.approx(498.6)


def test_factory_errors(tmp_path: Path) -> None:
    with pytest.raises(UnknownBackendError, match="unknown backend kind 'gpt'"):
        make_backend("gpt")
    with pytest.raises(BackendConfigError, match="a rule is required"):
        make_backend("policy")
    with pytest.raises(BackendUnavailableError, match="replaykit\\[embedded\\]"):
        make_backend("embedded", model=str(tmp_path / "none.gguf"))
    for cls in (UnknownBackendError, BackendConfigError, BackendUnavailableError):
        assert issubclass(cls, ReplayKitError)


def test_failure_lines() -> None:
    line = failure(FailureKind.RESET, "peer closed\nconnection   early")
    assert line == "reset: peer closed connection early"
    assert failure_kind(line) is FailureKind.RESET
    assert failure_kind(None) is None and failure_kind("weird") is None
    long = failure(FailureKind.HTTP, "x" * 1000)
    assert len(long) < 220 and long.endswith("...")
