"""The journal boundary's rules, each divergence in full (what ``replay verify`` reports).

A :class:`ReplaySource` is held to the journal's rules: one entry per key, the question
asked the one recorded, the simulated clock's readings, real readings never going back,
each call's request the one its digest names, every entry consumed. These tests drive a
source directly, at a tag with a nonzero microstep and a key with a nonzero index, and
check every field of the divergence; ``test_proof.py`` forges the same through traces.
"""

from __future__ import annotations

import hashlib
import json
import random
from types import SimpleNamespace
from typing import Any

import pytest

from replaykit.journal.boundary import (
    JournalBoundary,
    JournalDivergence,
    LiveSource,
    ModelSource,
    ReplaySource,
)
from replaykit.journal.canonical import encode
from replaykit.reactor import Environment, Reactor, SimulatedClock, Tag, msec
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult

KEY = (5_000_000, 2, "main.r", 3)
ORIGIN = Tag(0, 0)


def clock(value: int, reason: str = "read", key: tuple = KEY) -> dict[str, Any]:
    t, m, r, i = key
    return {
        "kind": "clock",
        "time": t,
        "microstep": m,
        "reaction": r,
        "index": i,
        "reason": reason,
        "value": value,
        "lag_ns": value - t,
    }


def call(request: Any, *, name: str = "oracle", key: tuple = KEY, **more: Any) -> dict[str, Any]:
    t, m, r, i = key
    return {
        "kind": "call",
        "time": t,
        "microstep": m,
        "reaction": r,
        "index": i,
        "name": name,
        "request_digest": hashlib.sha256(encode(request)).hexdigest(),
        "request": request,
        "reply": {"advice": "brake"},
        "duration_ns": 7,
        **more,
    }


def draw(value: float, name: str = "jitter", key: tuple = KEY) -> dict[str, Any]:
    t, m, r, i = key
    return {
        "kind": "random",
        "time": t,
        "microstep": m,
        "reaction": r,
        "index": i,
        "name": name,
        "value": value,
    }


def physical(time: int, microstep: int, action: str = "main.pa") -> dict[str, Any]:
    return {
        "kind": "physical",
        "time": time,
        "microstep": microstep,
        "action": action,
        "value": None,
    }


def bound(src: ReplaySource, *, now: int = 0, tag: Tag = ORIGIN) -> ReplaySource:
    """``src`` bound to a stand-in boundary whose environment has this clock and tag."""
    env = SimpleNamespace(clock=SimpleNamespace(now=lambda: now), tag=tag)
    src.bind(SimpleNamespace(env=env))  # type: ignore[arg-type]
    return src


def fields(e: JournalDivergence) -> tuple[Any, ...]:
    return (str(e), e.what, e.tag, e.reaction, e.expected, e.actual)


def digest(value: Any) -> str:
    return hashlib.sha256(encode(value)).hexdigest()


# ------------------------------------------------------------------- the questions


@pytest.mark.parametrize(
    "ask,label",
    [
        (lambda s: s.clock(KEY, "read"), "clock read (read)"),
        (lambda s: s.random(KEY, "jitter"), "random draw jitter"),
        (lambda s: s.call(KEY, "oracle", 1, digest(1), None), "call oracle"),
    ],
)
def test_a_question_the_journal_lacks(ask: Any, label: str) -> None:
    with pytest.raises(JournalDivergence) as e:
        ask(bound(ReplaySource([])))
    what = f"extra {label}: the journal has no entry (5 ms, 2) main.r #3"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected nothing, got {label}",
        what,
        (5_000_000, 2),
        "main.r",
        "nothing",
        label,
    )


@pytest.mark.parametrize(
    "entry,ask,recorded,label",
    [
        (
            clock(9),
            lambda s: s.random(KEY, "jitter"),
            "clock read (read) = 9",
            "random draw jitter",
        ),
        (clock(9), lambda s: s.clock(KEY, "lag"), "clock read (read) = 9", "clock read (lag)"),
        (draw(0.25), lambda s: s.random(KEY, "noise"), "random draw jitter", "random draw noise"),
        (call(1), lambda s: s.call(KEY, "other", 1, digest(1), None), "call oracle", "call other"),
        (physical(5_000_000, 2), lambda s: s.clock(KEY, "read"), None, "clock read (read)"),
    ],
)
def test_a_different_question(entry: dict, ask: Any, recorded: str | None, label: str) -> None:
    src = bound(ReplaySource([entry]))
    if recorded is None:  # a physical entry answers no question: the journal lacks this one
        with pytest.raises(JournalDivergence, match=r"^extra clock read \(read\)"):
            ask(src)
        return
    with pytest.raises(JournalDivergence) as e:
        ask(src)
    assert fields(e.value) == (
        f"different question at tag (5 ms, 2) in main.r: expected {recorded}, got {label}",
        "different question",
        (5_000_000, 2),
        "main.r",
        recorded,
        label,
    )


def test_answers_come_from_the_journal() -> None:
    c2 = (5_000_000, 2, "main.r", 4)
    c3 = (5_000_000, 2, "main.r", 5)
    src = bound(
        ReplaySource([clock(11), draw(0.25, key=c2), call([1, 2], key=c3, source="model:m")])
    )
    assert src.clock(KEY, "read") == 11
    assert src.random(c2, "jitter") == 0.25
    assert src.call(c3, "oracle", [1, 2], digest([1, 2]), None) == (
        {"advice": "brake"},
        7,
        "model:m",
    )
    assert src.unconsumed() == []
    # A plain entry without ``source`` (the model's default) answers as a live call.
    plain = {k: v for k, v in call(3).items() if k != "source"}
    assert bound(ReplaySource([plain])).call(KEY, "oracle", 3, digest(3), None)[2] == "live"


def test_one_entry_per_key() -> None:
    with pytest.raises(JournalDivergence) as e:
        ReplaySource([clock(9), draw(0.5)])
    what = "the journal has two entries for (5 ms, 2) main.r #3"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected clock read (read) = 9, got random draw "
        "jitter",
        what,
        (5_000_000, 2),
        "main.r",
        "clock read (read) = 9",
        "random draw jitter",
    )
    # Physical entries have no key: two at one tag are two actions.
    assert len(list(ReplaySource([physical(1, 0), physical(1, 0)]).physical_entries())) == 2


# ---------------------------------------------------------------------- the clock


def test_the_simulated_clock_reading() -> None:
    assert bound(ReplaySource([clock(9)], clock="simulated"), now=9).clock(KEY, "read") == 9
    with pytest.raises(JournalDivergence) as e:
        bound(ReplaySource([clock(9)], clock="simulated"), now=8).clock(KEY, "read")
    what = "clock read (read) is not the simulated clock's reading"
    expected = "8 ns (the simulated clock after the recorded call durations)"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected {expected}, got 9 ns in the journal",
        what,
        (5_000_000, 2),
        "main.r",
        expected,
        "9 ns in the journal",
    )
    # Without a clock named, the reading is not checked against the environment's.
    assert bound(ReplaySource([clock(9)]), now=8).clock(KEY, "read") == 9


def test_real_clock_readings_never_go_back() -> None:
    k2, k3 = (5_000_000, 2, "main.r", 4), (5_000_000, 2, "main.r", 5)
    src = bound(ReplaySource([clock(10), clock(10, key=k2), clock(9, key=k3)], clock="real"))
    assert src.clock(KEY, "read") == 10
    assert src.clock(k2, "read") == 10  # the same reading again: time did not go back
    with pytest.raises(JournalDivergence) as e:
        src.clock(k3, "read")
    what = "clock read (read) goes back in physical time"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected at least 10 ns (the previous reading), "
        "got 9 ns",
        what,
        (5_000_000, 2),
        "main.r",
        "at least 10 ns (the previous reading)",
        "9 ns",
    )
    # The first reading is compared with nothing before it; without a clock, nothing at all.
    assert bound(ReplaySource([clock(0)], clock="real")).clock(KEY, "read") == 0
    src = bound(ReplaySource([clock(10), clock(9, key=k2)]))
    assert (src.clock(KEY, "read"), src.clock(k2, "read")) == (10, 9)


# ----------------------------------------------------------------------- the calls


def test_a_call_with_another_request() -> None:
    src = bound(ReplaySource([call({"reading": 1})]))
    asked = digest({"reading": 2})
    with pytest.raises(JournalDivergence) as e:
        src.call(KEY, "oracle", {"reading": 2}, asked, None)
    recorded = digest({"reading": 1})
    what = "call oracle with a different request"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected digest {recorded[:12]}, got digest "
        f"{asked[:12]}",
        what,
        (5_000_000, 2),
        "main.r",
        f"digest {recorded[:12]}",
        f"digest {asked[:12]}",
    )


@pytest.mark.parametrize("recorded,asked", [({"reading": 60}, {"reading": 1}), (1, True)])
def test_a_request_edited_under_its_digest(recorded: Any, asked: Any) -> None:
    # The recorded request changed, its digest left as the program's request has it (a
    # bool for an int compares equal in Python: the types are compared too).
    entry = {**call(asked), "request": recorded}
    src = bound(ReplaySource([entry]))
    with pytest.raises(JournalDivergence) as e:
        src.call(KEY, "oracle", asked, digest(asked), None)
    what = "call oracle: the recorded request is not the one its request_digest names"
    theirs = f"digest {digest(recorded)[:12]} of the recorded request"
    assert fields(e.value) == (
        f"{what} at tag (5 ms, 2) in main.r: expected digest {digest(asked)[:12]}, got {theirs}",
        what,
        (5_000_000, 2),
        "main.r",
        f"digest {digest(asked)[:12]}",
        theirs,
    )


# ------------------------------------------------------------------- the leftovers


def test_every_entry_is_consumed() -> None:
    late = (7_000_000, 0, "main.q", 1)
    src = bound(ReplaySource([call(1, key=late), physical(6_000_000, 1), clock(9)]), tag=Tag(5, 0))
    src.clock(KEY, "read")
    with pytest.raises(JournalDivergence) as e:
        src.finish()
    # The earliest leftover is named (a physical action, which has no reaction).
    what = "2 journal entries left unconsumed; first"
    assert fields(e.value) == (
        f"{what} at tag (6 ms, 1): expected physical action main.pa, got no such question",
        what,
        (6_000_000, 1),
        "",
        "physical action main.pa",
        "no such question",
    )
    src = bound(ReplaySource([call(1, key=late), physical(8_000_000, 0)]), tag=Tag(5, 0))
    with pytest.raises(JournalDivergence) as e:
        src.finish()
    assert fields(e.value)[2:] == ((7_000_000, 0), "main.q", "call oracle", "no such question")


def test_a_physical_action_at_the_last_tag_was_consumed() -> None:
    # The run injected it before it began; it is left over only past the last tag.
    bound(ReplaySource([physical(6_000_000, 1)]), tag=Tag(6_000_000, 1)).finish()
    with pytest.raises(JournalDivergence, match=r"^1 journal entries left unconsumed"):
        bound(ReplaySource([physical(6_000_000, 2)]), tag=Tag(6_000_000, 1)).finish()


# ------------------------------------------------------------------ live and model


def test_live_and_model_sources_name_their_answers() -> None:
    def perform() -> tuple[Any, int]:
        return "reply", 5.0  # type: ignore[return-value]

    assert LiveSource().call(KEY, "oracle", 1, digest(1), perform) == ("reply", 5, "live")
    model = ModelSource(lambda key, name, request: ((key, name, request), 4.0))  # type: ignore[arg-type,return-value]
    assert model.name == "model"
    assert model.call(KEY, "oracle", 1, digest(1), perform) == (
        (KEY, "oracle", 1),
        4,
        "model:model",
    )


def test_sources_draw_from_their_seed() -> None:
    rng = random.Random(42)
    want = [rng.random(), rng.random()]
    for src in (LiveSource(42), ModelSource(lambda k, n, r: (None, 0), seed=42)):
        assert [src.random(KEY, "a"), src.random(KEY, "b")] == want


# -------------------------------------------------------------- what the sink gets


def test_a_live_call_is_journaled_as_live(oracle_trace: RunResult) -> None:
    calls = [e for e in read_trace(oracle_trace.path).entries if e.kind == "call"]
    assert len(calls) == 30 and {c.source for c in calls} == {"live"}


# ----------------------------------------------------------- the keys and the sink


class _Asker(Reactor):
    """Two reactions at each of two tags cross the boundary: keys count per reaction."""

    def __init__(self) -> None:
        super().__init__("main")
        self.t = self.timer("t", 0, msec(100))
        self.reaction(self.ask, triggers=[self.t])
        self.reaction(self.read, triggers=[self.t])

    def ask(self) -> None:
        self.physical_time()
        self.random("r")
        self.call("ask", (1, "two"), lambda: ((3, [4]), msec(5)))
        if self.tag.time:
            self.request_stop()

    def read(self) -> None:
        self.physical_time()


def test_the_boundary_keys_and_journals_each_crossing() -> None:
    sunk: list[tuple[str, int, dict[str, Any]]] = []
    boundary = JournalBoundary(
        LiveSource(5), lambda t, time, data: sunk.append((t, time, json.loads(data)))
    )
    env = Environment(_Asker(), clock=SimulatedClock(), boundary=boundary)
    env.run()
    end = env.tag
    assert boundary.read_clock("read") == msec(105)
    rng = random.Random(5)
    ask = hashlib.sha256(b'[1,"two"]').hexdigest()

    def crossings(t: int) -> list[tuple[str, int, dict[str, Any]]]:
        tag = {"time": t, "microstep": 0}
        a, r = {**tag, "reaction": "main.ask"}, {**tag, "reaction": "main.read"}
        return [
            (
                "/journal/clock",
                t,
                {**a, "index": 0, "kind": "clock", "reason": "read", "value": t, "lag_ns": 0},
            ),
            (
                "/journal/random",
                t,
                {**a, "index": 1, "kind": "random", "name": "r", "value": rng.random()},
            ),
            (
                "/journal/call",
                t,
                {
                    **a,
                    "index": 2,
                    "kind": "call",
                    "name": "ask",
                    "request": [1, "two"],
                    "request_digest": ask,
                    "reply": [3, [4]],
                    "duration_ns": msec(5),
                    "source": "live",
                },
            ),
            (
                "/journal/clock",
                t,
                {
                    **r,
                    "index": 0,
                    "kind": "clock",
                    "reason": "read",
                    "value": t + msec(5),
                    "lag_ns": msec(5),
                },
            ),
        ]

    # Read after the run, outside any reaction: at the last tag, reaction "", index 0.
    outside = {"time": end.time, "microstep": end.microstep, "reaction": "", "index": 0}
    read = {"kind": "clock", "reason": "read", "value": msec(105)}
    assert sunk == [
        *crossings(0),
        *crossings(msec(100)),
        ("/journal/clock", end.time, {**outside, **read, "lag_ns": msec(105) - end.time}),
    ]


class _Waiter(Reactor):
    def __init__(self) -> None:
        super().__init__("main")
        self.seen: list[tuple[int, int, Any]] = []
        self.pa = self.physical_action("pa")
        self.reaction(self.react, triggers=[self.pa])

    def react(self) -> None:
        self.seen.append((self.tag.time, self.tag.microstep, self.pa.value))


def test_a_replayed_physical_action_comes_at_its_recorded_tag() -> None:
    sunk: list[tuple[str, int, bytes]] = []
    entry = {**physical(msec(5), 1), "value": {"n": [1]}}
    boundary = JournalBoundary(ReplaySource([entry]), lambda *s: sunk.append(s))
    main = _Waiter()
    env = Environment(main, clock=SimulatedClock(), boundary=boundary)
    env.run()
    assert main.seen == [(msec(5), 1, {"n": [1]})]
    assert sunk == [("/journal/physical", msec(5), encode(entry))]
