"""Cross-process determinism: a trace verifies to its recorded digest in any process.

Uses :mod:`tools.campaigns.determinism`: traces are recorded with the CLI (the oracle
example and a policy-backed stop-sign run), then verified in fresh subprocesses under
``PYTHONHASHSEED`` 0, 1, 42 and ``random``, each with and without ``-X dev``, and from a
wheel installed into a fresh virtualenv (about 50 s, most of it pip). Every run must report
the recorded final digest. The embedded-LLM trace is left to the script (it needs the model
and a minute of inference).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from replaykit.trace.reader import read_trace

ROOT = Path(__file__).resolve().parents[2]


def _campaign() -> ModuleType:
    path = ROOT / "tools" / "campaigns" / "determinism.py"
    spec = importlib.util.spec_from_file_location("determinism_campaign", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


det = _campaign()
CONFIGS = det.checkout_configs()


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> dict[Path, str]:
    """The recorded traces and the final digest each one recorded."""
    paths = det.record_traces(tmp_path_factory.mktemp("traces"), embedded=False)
    return {p: read_trace(str(p)).final_digest for p in paths}


def test_configurations_are_what_they_say() -> None:
    assert [c.name for c in CONFIGS] == [
        f"PYTHONHASHSEED={s}{d}" for s in ("0", "1", "42", "random") for d in ("", " -X dev")
    ]
    seen = set()
    for config in CONFIGS:
        out = subprocess.run(
            [
                config.python,
                *config.flags,
                "-c",
                "import sys; print(sys.flags.dev_mode, sys.flags.hash_randomization, hash('tag'))",
            ],
            capture_output=True,
            text=True,
            env=config.environment(),
            check=True,
        ).stdout.split()
        assert out[0] == str("-X dev" in config.name)
        seed = dict(config.env)["PYTHONHASHSEED"]
        assert out[1] == ("0" if seed == "0" else "1")
        seen.add(out[2])
    # string hashes really differ between the seeds (the dev-mode twins share theirs)
    assert len(seen) >= 4


@pytest.mark.parametrize("config", CONFIGS, ids=[c.name for c in CONFIGS])
def test_verify_reports_the_recorded_digest(config: Any, traces: dict[Path, str]) -> None:
    results = det.verify_all(config, list(traces))
    assert [r.trace for r in results] == [p.name for p in traces]
    for r, (path, recorded) in zip(results, traces.items(), strict=True):
        assert r.error == "" and r.identical, (path.name, r)
        assert r.digest == r.expected == recorded
        assert not r.source_changed


def test_fresh_venv_wheel_reports_the_recorded_digest(
    tmp_path: Path, traces: dict[Path, str]
) -> None:
    wheel, vpython = det.wheel_venv(tmp_path)
    assert wheel.name == "replaykit-0.1.0-py3-none-any.whl"
    # A fresh venv: no system site-packages, so replaykit and its deps are the venv's own.
    cfg = (vpython.parent.parent / "pyvenv.cfg").read_text()
    assert "include-system-site-packages = false" in cfg
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    campaign = det.run(list(traces), det.wheel_configs(vpython, outside))
    assert len(campaign.results) == 2 * len(traces)
    for r in campaign.results:
        recorded = next(d for p, d in traces.items() if p.name == r.trace)
        assert r.identical and r.digest == recorded and not r.source_changed, r
    assert campaign.ok
    assert campaign.table().endswith("distinct digests per trace: 1")
