"""Tags: superdense logical time, and helpers for time units.

A tag is ``(time, microstep)``: ``time`` is logical time in nanoseconds elapsed since the
start of execution, ``microstep`` orders events that share a time. Tags compare as tuples.
Elapsed time (rather than LF's absolute epoch time) keeps every tag of a run independent of
the wall clock, which is what makes two runs of one journal comparable bit for bit.
"""

from __future__ import annotations

import re
from decimal import Decimal
from typing import NamedTuple

NSEC = 1
USEC = 1_000
MSEC = 1_000_000
SEC = 1_000_000_000
MINUTE = 60 * SEC
HOUR = 60 * MINUTE
DAY = 24 * HOUR
WEEK = 7 * DAY

#: A time later than any a program reaches; used for "never stop".
FOREVER = 2**63 - 1


def nsec(n: float) -> int:
    """``n`` nanoseconds."""
    return round(n)


def usec(n: float) -> int:
    """``n`` microseconds, in nanoseconds."""
    return round(n * USEC)


def msec(n: float) -> int:
    """``n`` milliseconds, in nanoseconds."""
    return round(n * MSEC)


def sec(n: float) -> int:
    """``n`` seconds, in nanoseconds."""
    return round(n * SEC)


class Tag(NamedTuple):
    """A superdense logical time: nanoseconds since start and a microstep."""

    time: int
    microstep: int = 0

    def delay(self, duration: int) -> Tag:
        """The tag ``duration`` after this one, as LF's ``after`` computes it.

        A positive delay lands on microstep 0 of the later time; a zero delay is the next
        microstep of the same time.
        """
        if duration > 0:
            return Tag(self.time + duration, 0)
        return Tag(self.time, self.microstep + 1)

    def __str__(self) -> str:
        return f"({format_time(self.time)}, {self.microstep})"


def format_time(ns: int) -> str:
    """Render a duration in the largest unit it reaches (``1.5 s``, ``200 ms``, ``0 s``)."""
    for unit, name in ((SEC, "s"), (MSEC, "ms"), (USEC, "us")):
        if abs(ns) >= unit:
            return f"{ns / unit:g} {name}"
    return "0 s" if ns == 0 else f"{ns} ns"


def format_duration(ns: int, digits: int = 4) -> str:
    """A measured duration for people: ``175.1 ms`` (``digits`` significant digits)."""
    for unit, name in ((SEC, "s"), (MSEC, "ms"), (USEC, "us")):
        if abs(ns) >= unit:
            return f"{ns / unit:.{digits}g} {name}"
    return f"{ns} ns"


#: LF's time units (``org.lflang.TimeUnit``): every name LF accepts, in nanoseconds.
TIME_UNITS = {
    **dict.fromkeys(("nsec", "ns", "nsecs"), NSEC),
    **dict.fromkeys(("usec", "us", "usecs"), USEC),
    **dict.fromkeys(("msec", "ms", "msecs"), MSEC),
    **dict.fromkeys(("sec", "s", "secs", "second", "seconds"), SEC),
    **dict.fromkeys(("minute", "min", "mins", "minutes"), MINUTE),
    **dict.fromkeys(("hour", "h", "hours"), HOUR),
    **dict.fromkeys(("day", "d", "days"), DAY),
    **dict.fromkeys(("week", "wk", "weeks"), WEEK),
}

_TIME = re.compile(r"\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z]*)\s*")


def parse_time(text: str) -> int:
    """Parse an LF time value, ``"250 ms"``, ``"0.5 sec"``, ``"2 minutes"``: nanoseconds.

    As in LF, a unit is required (any of :data:`TIME_UNITS`, in any letter case), except for
    a plain ``0``. The number is decimal (``1.5``, ``2e3``) and exact; the result is rounded
    to the nanosecond. Non-finite numbers are not times, and neither is anything beyond
    :data:`FOREVER`. Raises ValueError with a one-line message.
    """
    m = _TIME.fullmatch(text)
    if m is None:
        raise ValueError(f"not a time: {text!r} (expected a number and a unit, e.g. 250 ms)")
    number, unit = m.group(1), m.group(2).lower()
    if not unit:
        if Decimal(number) == 0:
            return 0
        raise ValueError(f"{text!r} has no unit (e.g. {number} ms; units: {UNIT_NAMES})")
    scale = TIME_UNITS.get(unit)
    if scale is None:
        raise ValueError(f"{text!r}: unknown time unit {m.group(2)!r} (units: {UNIT_NAMES})")
    value = Decimal(number)
    # Compare magnitudes before multiplying: 1e999999 must not build a huge integer.
    if value.adjusted() > 20 or abs(ns := round(value * scale)) > FOREVER:
        raise ValueError(f"{text!r} is beyond the largest time (about 292 years)")
    return ns


#: The unit names, for messages.
UNIT_NAMES = (
    "nsec, usec, msec, sec, minute, hour, day, week (ns, us, ms, s, min, h, d, wk; plurals)"
)
