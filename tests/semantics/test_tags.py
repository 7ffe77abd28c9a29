"""Tags, their arithmetic and time units (LF: superdense time, TimeState, FloatLiteral)."""

from __future__ import annotations

from typing import Any

import pytest

from replaykit.reactor import (
    FOREVER,
    HOUR,
    MINUTE,
    MSEC,
    NSEC,
    SEC,
    USEC,
    Reactor,
    Tag,
    format_time,
    msec,
    nsec,
    parse_time,
    sec,
    usec,
)
from replaykit.reactor.tag import TIME_UNITS


def test_units_are_nanoseconds():
    assert (NSEC, USEC, MSEC, SEC) == (1, 1_000, 1_000_000, 1_000_000_000)
    assert (MINUTE, HOUR) == (60_000_000_000, 3_600_000_000_000)
    assert (nsec(7), usec(1.5), msec(2.5), sec(0.25)) == (7, 1_500, 2_500_000, 250_000_000)
    assert FOREVER == 2**63 - 1


def test_after_arithmetic():
    assert Tag(5, 3).delay(10) == (15, 0)
    assert Tag(5, 3).delay(0) == (5, 4)
    assert Tag(0).delay(0).delay(0) == (0, 2)


def test_tags_order_lexicographically():
    tags = [Tag(1, 0), Tag(0, 7), Tag(1, 1), Tag(0, 0)]
    assert sorted(tags) == [(0, 0), (0, 7), (1, 0), (1, 1)]
    assert Tag(0, 10**6) < Tag(1, 0)


@pytest.mark.parametrize(
    ("text", "ns"),
    [
        ("250ms", 250 * MSEC),
        ("0.5 s", 500 * MSEC),
        ("100 msec", 100 * MSEC),
        ("3 usec", 3 * USEC),
        ("2 min", 2 * MINUTE),
        ("1h", HOUR),
        ("0", 0),
        ("7 nsec", 7),
        ("2 msecs", 2 * MSEC),
        ("1 second", SEC),
        ("3 seconds", 3 * SEC),
        ("1 minute", MINUTE),
        ("2 hours", 2 * HOUR),
        ("1 day", 24 * HOUR),
        ("2 weeks", 14 * 24 * HOUR),
        ("1 wk", 7 * 24 * HOUR),
        ("1.5e3 us", 1500 * USEC),
        ("0.1234567891 s", 123456789),
    ],
)
def test_parse_time(text, ns):
    assert parse_time(text) == ns


def test_every_lf_unit_name_is_accepted():
    # The names of org.lflang.TimeUnit (lingua-franca core, v0.14).
    lf = "nsec ns nsecs usec us usecs msec ms msecs sec s secs second seconds minute min mins "
    lf += "minutes hour h hours day d days week wk weeks"
    assert sorted(TIME_UNITS) == sorted(lf.split())
    assert all(parse_time(f"2 {u}") == 2 * TIME_UNITS[u] for u in TIME_UNITS)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("soon", "not a time: 'soon'"),
        ("42", "'42' has no unit"),
        ("2.4x", "unknown time unit 'x'"),
        ("inf s", "not a time: 'inf s'"),
        ("nan ms", "not a time"),
        ("1e400ms", "beyond the largest time"),
        ("1e999999999 s", "beyond the largest time"),
        ("", "not a time"),
    ],
)
def test_parse_time_rejects_what_is_not_an_lf_time(text, message):
    with pytest.raises(ValueError, match=message):
        parse_time(text)


def test_format_time():
    assert [format_time(t) for t in (0, 17, 1500, 200 * MSEC, 1500 * MSEC)] == [
        "0 s",
        "17 ns",
        "1.5 us",
        "200 ms",
        "1.5 s",
    ]
    assert str(Tag(1500 * MSEC, 2)) == "(1.5 s, 2)"


class TimeState(Reactor):
    """LF TimeState: a state variable holding a time value, read at startup."""

    def __init__(self, log: list[Any]) -> None:
        super().__init__("main")
        self.log = log
        self.baz = 500 * MSEC
        self.a = self.logical_action("a")
        self.reaction(self.start, triggers=[self.startup], effects=[self.a])
        self.reaction(self.react, triggers=[self.a])

    def start(self) -> None:
        self.log.append((self.tag, self.logical_time(), self.baz))
        self.a.schedule(self.baz)

    def react(self) -> None:
        self.log.append((self.tag, self.logical_time(), format_time(self.logical_time())))


def test_time_state_drives_a_schedule(run):
    log: list[Any] = []
    run(TimeState(log))
    assert log == [((0, 0), 0, 500_000_000), ((500 * MSEC, 0), 500_000_000, "500 ms")]
