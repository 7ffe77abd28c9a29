"""Reduced crash campaign, in the normal suite (< 60 s).

The full campaign is ``python -m tools.campaigns.crash`` (12 + 12 SIGKILLs at random
moments of policy- and embedded-backend recordings, 2 + 2 SIGINTs). Here: 4 SIGKILLs and
1 SIGINT of policy-backend recordings, 1 SIGKILL of an embedded-backend one.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.campaigns import crash  # noqa: E402

SEC = crash.SEC


def _embedded_available() -> bool:
    if importlib.util.find_spec("llama_cpp") is None:
        return False
    from replaykit.llm.embedded import default_model_path

    path = default_model_path()
    return path is not None and path.exists()


def _check(trials: list[crash.Trial]) -> None:
    for tr in trials:
        assert tr.ok, (tr.backend, tr.signal, tr.after_tags, tr.problem, tr.messages)
        if tr.signal == "SIGKILL":
            assert tr.empty or (tr.recovered and tr.verified)
            assert tr.lost_ns is not None and tr.lost_ns <= SEC
        else:
            assert tr.complete and tr.verified


def test_policy_backend_kills_and_interrupt() -> None:
    # Kill moments past the first flush (tag 11 is 1 s logical), so each leaves a prefix.
    settings = crash.Settings(
        policy_kills=4,
        embedded_kills=0,
        policy_interrupts=1,
        embedded_interrupts=0,
        policy_min_tags=11,
        policy_max_tags=40,
        seed=5,
    )
    trials = crash.campaign(settings)
    assert len(trials) == 5
    _check(trials)
    assert sum(tr.recovered for tr in trials if tr.signal == "SIGKILL") == 4


@pytest.mark.skipif(not _embedded_available(), reason="embedded llama.cpp model not installed")
def test_embedded_backend_kill() -> None:
    settings = crash.Settings(
        policy_kills=0,
        embedded_kills=1,
        policy_interrupts=0,
        embedded_interrupts=0,
        embedded_min_tags=11,
        embedded_max_tags=14,
        seed=5,
    )
    trials = crash.campaign(settings)
    assert len(trials) == 1
    _check(trials)
    assert trials[0].recovered and trials[0].verified
