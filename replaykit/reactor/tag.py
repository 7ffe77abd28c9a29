"""Tags: superdense logical time, and helpers for time units.

A tag is ``(time, microstep)``: ``time`` is logical time in nanoseconds elapsed since the
start of execution, ``microstep`` orders events that share a time. Tags compare as tuples.
Elapsed time (rather than LF's absolute epoch time) keeps every tag of a run independent of
the wall clock, which is what makes two runs of one journal comparable bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

NSEC = 1
USEC = 1_000
MSEC = 1_000_000
SEC = 1_000_000_000
MINUTE = 60 * SEC
HOUR = 60 * MINUTE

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


def parse_time(text: str) -> int:
    """Parse ``"250ms"``, ``"0.5 s"``, ``"100 msec"`` or a bare nanosecond count."""
    units = {
        "ns": NSEC,
        "nsec": NSEC,
        "us": USEC,
        "usec": USEC,
        "ms": MSEC,
        "msec": MSEC,
        "s": SEC,
        "sec": SEC,
        "secs": SEC,
        "min": MINUTE,
        "minute": MINUTE,
        "h": HOUR,
    }
    s = text.strip().lower()
    for name in sorted(units, key=len, reverse=True):
        if s.endswith(name):
            number = s[: -len(name)].strip()
            try:
                return round(float(number) * units[name])
            except ValueError:
                break
    try:
        return int(s)
    except ValueError:
        raise ValueError(f"not a time: {text!r} (expected e.g. 250ms, 0.5s)") from None
