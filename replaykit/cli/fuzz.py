"""``replay fuzz`` and ``replay shrink`` (being written)."""

from __future__ import annotations

from typing import Any


def add_fuzz(sub: Any) -> None:
    """Placeholder until the fuzzing commands land."""


def add_shrink(sub: Any) -> None:
    """Placeholder until the fuzzing commands land."""
