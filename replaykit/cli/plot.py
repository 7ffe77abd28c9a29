"""``replay plot`` and ``replay calibrate`` (being written)."""

from __future__ import annotations

from typing import Any


def add_plot(sub: Any) -> None:
    """Placeholder until the plotting commands land."""


def add_calibrate(sub: Any) -> None:
    """Placeholder until the calibration command lands."""
