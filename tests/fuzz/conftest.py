"""Fuzz tests: register the ``fast`` marker and make the test variants importable."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# Worker processes (spawn) import the variants module by name.
sys.path.insert(0, str(Path(__file__).parent))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "fast: quick fuzz tests (seconds)")
