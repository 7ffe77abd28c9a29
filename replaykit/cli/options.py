"""Option types and output checks shared by every ``replay`` command.

Each time option is parsed by one ``argparse`` ``type=`` converter (:func:`time_value`,
:func:`time_range`), so every command accepts the same LF time values (``250 ms``,
``0.5 sec``, ``2 minutes``: a unit is required) and refuses the same bad ones (no unit, an
unknown unit, ``inf``, ``1e400 ms``, a negative time) with exit 2 and one line. Counts use
:func:`count`, factors :func:`scale`. Output paths are checked before any work starts and
written whole or not at all by :mod:`replaykit.outputs`.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import NoReturn

from ..errors import ReplayKitError
from ..reactor.tag import parse_time


def time_value(*, positive: bool = False) -> Callable[[str], int]:
    """An argparse type: an LF time (ns), never negative (``positive``: never zero)."""

    def convert(text: str) -> int:
        try:
            ns = parse_time(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        if ns < 0 or (positive and ns == 0):
            need = "positive" if positive else "zero or more"
            raise argparse.ArgumentTypeError(f"{text!r}: a time here must be {need}")
        return ns

    convert.__name__ = "time"  # argparse names the type in its messages
    return convert


def _bounds(text: str) -> tuple[str, str]:
    lo, sep, hi = text.partition("..")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r} is not a range A..B")
    return lo, hi


def time_range(text: str) -> tuple[int, int]:
    """An argparse type: ``A..B`` of LF times, ``0 < A < B``."""
    lo, hi = (time_value(positive=True)(t) for t in _bounds(text))
    if lo >= hi:
        raise argparse.ArgumentTypeError(f"{text!r}: the range must go upwards (A < B)")
    return lo, hi


def scale(text: str) -> float:
    """An argparse type: a finite positive factor."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a factor must be finite and positive")
    return value


def scale_range(text: str) -> tuple[float, float]:
    """An argparse type: ``A..B`` of factors, ``0 < A < B``."""
    lo, hi = (scale(t) for t in _bounds(text))
    if lo >= hi:
        raise argparse.ArgumentTypeError(f"{text!r}: the range must go upwards (A < B)")
    return lo, hi


def count(minimum: int = 0, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[minimum, maximum]``."""

    def convert(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if n < minimum or (maximum is not None and n > maximum):
            span = f"{minimum}..{maximum}" if maximum is not None else f">= {minimum}"
            raise argparse.ArgumentTypeError(f"{n} is out of range ({span})")
        return n

    convert.__name__ = "integer"
    return convert


class OptionError(ReplayKitError):
    """A bad option, or one that would be silently ignored (exit 2)."""

    exit_code = 2


def refuse(option: str, why: str) -> NoReturn:
    """An option that does not apply: exit 2 saying so, rather than ignore it."""
    raise OptionError(f"{option} {why}")
