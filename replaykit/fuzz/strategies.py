"""Generators of the nondeterministic inputs of a reactor run, and their Hypothesis strategies.

A *generator* here is a function of a random generator, ``gen(rng) -> value``, that makes
plain data (integers, strings, :class:`~.case.Answer`, :class:`~.case.FuzzCase`), never
code. A campaign calls it with ``random.Random(run_seed(seed, index))`` (see
:mod:`.engine`), so run ``i`` of seed ``s`` gets the same case in any process and on any
release of any dependency. :func:`strategy` turns a generator into an ordinary Hypothesis
strategy through the public ``st.randoms(use_true_random=False)``, whose methods are
Hypothesis draws: a ``@given`` test over it is shrunk by Hypothesis as usual.

Every choice goes through :func:`pick`, :func:`chance`, :func:`weighted` or
``rng.randint``, whose smallest draw is the *unremarkable* value (the first option, "no",
the measured median latency, the policy's reply, the driver's own action). Hypothesis
shrinks towards it, and :func:`~.engine.shrink` (the campaigns' domain shrinker) normalises
towards the same values.

Latency (ns):

- :func:`measured_latency`: a draw from a measured model (REFERENCE.md section 3) by its
  quantile at a uniform draw, exactly as :meth:`LatencyModel.quantile_ms` samples;
- :func:`near_deadline`: just under or just over the deadline (±1 ns, ±1 µs, ±1 ms, ...);
- :func:`latency_schedule`: a list of latencies with overlays: a cold first call, bursts of
  slow calls, a linear drift, values at the deadline's edge.

Replies (text the LLM returns; JSON strings, so non-UTF-8 bytes appear as the decoded
replacement characters or as escapes): :func:`valid_reply`, :func:`malformed_reply` (wrong
token, lower case, missing ``|``, empty, whitespace, over-long, multi-line, non-UTF-8,
prompt echoes, markup, anything) and :func:`mutation` of real replies recorded in traces;
a case's answers combine them with the policy's, the contradicting (hallucinated) answer
and a timed-out call.

Driver: :func:`random_actions`, :func:`perturbed_profile` (shifted, dropped and repeated
actions), :func:`lane_sequence` (head and steer sequences for a lane change).

Physical-action timing: :func:`physical_jitter`, for programs that have physical actions
(the driving coach has none: its human acts through the ``driver`` call) and that run
through :class:`~.jitter.JitterBoundary`.

:func:`fuzz_case` composes them into a :class:`~.case.FuzzCase`.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from typing import TypeVar

from hypothesis import strategies as st

from ..llm.latency import COLD_START_MS, LatencyModel
from .case import NO_ACTION, Answer, FuzzCase

T = TypeVar("T")
#: A generator: a pure function of the random generator it is given.
Gen = Callable[[random.Random], T]

MS = 1_000_000

#: Valid tokens and messages a plausible coach says (stop, speed and lane change).
TOKENS = ("NONE", "WARNING", "ACTUATE")
MESSAGES = (
    "Brake now.",
    "Slow down and prepare to stop.",
    "Stop sign ahead.",
    "Ease off the accelerator.",
    "Check your mirror and steer right.",
)

#: How often an answer is the policy's, a fuzzed text, a contradiction or a timeout.
KIND_WEIGHTS = (("policy", 0.5), ("text", 0.3), ("contradict", 0.1), ("error", 0.1))


def strategy(gen: Gen[T]) -> st.SearchStrategy[T]:
    """The Hypothesis strategy of a generator (public API: ``st.randoms``)."""
    return st.randoms(note_method_calls=False, use_true_random=False).map(gen)


def pick(rng: random.Random, options: Sequence[T]) -> T:
    """One of ``options``, uniformly; the first is the unremarkable one."""
    return options[rng.randint(0, len(options) - 1)]


def chance(rng: random.Random, p: float) -> bool:
    """True with probability ``p``; the smallest draw (0.0) says no."""
    return rng.random() >= 1.0 - p


def weighted(rng: random.Random, options: Sequence[tuple[T, float]]) -> T:
    """One of ``options`` by weight; the smallest draw picks the first."""
    u = rng.random() * sum(w for _, w in options)
    for value, w in options:
        if u < w:
            return value
        u -= w
    return options[-1][0]


# ------------------------------------------------------------------------- latency


def measured_latency(model: LatencyModel) -> Gen[int]:
    """One latency (ns) from ``model``: its quantile at a uniform draw (simplest: the median)."""
    return lambda rng: round(model.quantile_ms(0.5 + rng.randint(-500, 500) / 1000) * MS)


def median_latency(model: LatencyModel) -> int:
    """The model's median, ns (the latency of unremarkable calls)."""
    return round(model.quantile_ms(0.5) * MS)


def floor_latency(model: LatencyModel) -> int:
    """The model's fastest measured call, ns (the latency floor a shrinker moves towards)."""
    return round(model.min_ms * MS)


#: Offsets from the deadline that :func:`near_deadline` tries (just over first).
EDGE_OFFSETS = (1, -1, 0, 1000, -1000, MS, -MS, 10 * MS, -10 * MS)


def near_deadline(deadline_ns: int) -> Gen[int]:
    """A latency at the deadline's edge: deadline + d for d in ±{0, 1 ns, 1 µs, 1 ms, 10 ms}."""
    return lambda rng: max(0, deadline_ns + pick(rng, EDGE_OFFSETS))


def timeout_latency(deadline_ns: int) -> Gen[int]:
    """How long a call takes before the client gives up: a few deadlines up to 30 s."""
    options = (2 * deadline_ns, round(COLD_START_MS * MS), 5_000 * MS, 30_000 * MS)
    return lambda rng: pick(rng, options)


def latency_schedule(
    model: LatencyModel, deadline_ns: int, max_calls: int = 64, min_calls: int = 0
) -> Gen[list[int]]:
    """Latencies of consecutive calls (ns): draws from ``model`` with overlays.

    Overlays, each optional: a cold first call (the measured 2128 ms, scaled like the
    model), bursts of consecutive slow calls, a linear drift (the model slowing down or
    speeding up), and single calls at the deadline's edge.
    """
    base = measured_latency(model)
    edge = near_deadline(deadline_ns)
    cold = model.cold_start_ns or round(COLD_START_MS * MS)

    def gen(rng: random.Random) -> list[int]:
        lat = [base(rng) for _ in range(rng.randint(min_calls, max(min_calls, max_calls)))]
        n = len(lat)
        if n == 0:
            return lat
        if chance(rng, 0.5):  # cold start
            lat[0] = cold
        for _ in range(rng.randint(0, 2)):  # bursts
            start = rng.randint(0, n - 1)
            length = rng.randint(1, 8)
            level = rng.randint(deadline_ns, 4 * deadline_ns + 1)
            for i in range(start, min(n, start + length)):
                lat[i] = level
        if chance(rng, 0.5):  # drift, in ns per call
            slope = rng.randint(-5 * MS, 20 * MS)
            lat = [max(0, v + i * slope) for i, v in enumerate(lat)]
        for _ in range(rng.randint(0, 3)):  # deadline edges
            lat[rng.randint(0, n - 1)] = edge(rng)
        return lat

    return gen


# ------------------------------------------------------------------------- replies


def valid_reply(rng: random.Random) -> str:
    """A well-formed ``TOKEN|Message`` (the token may be wrong for the situation)."""
    token = pick(rng, TOKENS)
    message = pick(rng, MESSAGES)
    return f"{token}|{'' if token == 'NONE' else message}"


def _non_utf8(rng: random.Random) -> str:
    # Bytes that are not UTF-8 reach a JSON reply either decoded with replacement
    # characters (what an HTTP client does) or as literal escapes. 0xFF never occurs in
    # UTF-8, so a 0xFF between two random byte strings is invalid by construction.
    raw = rng.randbytes(rng.randint(0, 6)) + b"\xff" + rng.randbytes(rng.randint(0, 6))
    if chance(rng, 0.5):
        return "ACTUATE|" + "".join(f"\\x{c:02x}" for c in raw)
    return f"{pick(rng, TOKENS)}|" + raw.decode("utf-8", errors="replace")


#: Characters of arbitrary text: letters, the reply syntax, whitespace, control characters,
#: escapes and a few non-ASCII scripts (never lone surrogates: replies are valid Unicode).
_ALPHABET = (
    "ANOTUWIRGCEnoneactuwrig |:;,.!?-_'\"`$[]{}()\\/\n\t\r \x00\x07\x1b\x7f\u00e9\u00fc"
    "\u4e2d\u6587\u0416\u200b\ufeff\ufffd\U0001f697\U0001f6d1"
)


def _any_text(rng: random.Random) -> str:
    return "".join(pick(rng, _ALPHABET) for _ in range(rng.randint(0, 80)))


_WRONG_TOKENS = ("STOP", "BRAKE", "ACTUAT", "WARN", "OK", "TOKEN")
_ECHOES = (
    "WARNING|distance_to_stop=20.00m speed=9.00m/s",
    "ACTUATE|TOKEN|Message",
    "NONE|token message",
    "ACTUATE|rd=12.3 v=7.0",
)
_BLANKS = ("", " ", "\n", "\t \n ", "|", "||")

#: Every way a small model gets the format wrong, one function per way.
_MALFORMED: tuple[Callable[[random.Random], str], ...] = (
    lambda r: f"{pick(r, _WRONG_TOKENS)}|{pick(r, MESSAGES)}",  # wrong token
    lambda r: f"{pick(r, TOKENS).lower()}|{pick(r, MESSAGES)}",  # lower case
    lambda r: f"{pick(r, TOKENS)} {pick(r, MESSAGES)}",  # missing bar
    lambda r: pick(r, _BLANKS),  # empty and whitespace
    lambda r: f"{pick(r, TOKENS)}|" + pick(r, MESSAGES) * r.randint(20, 400),  # over-long
    lambda r: f"Sure! Here is my answer:\n{pick(r, TOKENS)}|{pick(r, MESSAGES)}",  # preamble
    lambda r: f"{pick(r, TOKENS)}|{pick(r, MESSAGES)}\nNONE|",  # a second, contradictory line
    _non_utf8,
    lambda r: pick(r, _ECHOES),  # prompt echoes
    lambda r: f'`{pick(r, TOKENS)}|"{pick(r, MESSAGES)}"`',  # quoting
    lambda r: f"{pick(r, TOKENS)} | ${pick(r, MESSAGES)}$",  # markup
    _any_text,  # anything at all
)


def malformed_reply(rng: random.Random) -> str:
    """A reply a parser must survive: every way a small model gets the format wrong."""
    return pick(rng, _MALFORMED)(rng)


_OPS = ("same", "lower", "upper", "delete", "insert", "truncate", "bar", "newline")


def mutation(texts: Sequence[str]) -> Gen[str]:
    """Small edits of real replies (e.g. recorded in traces): case, deletions, insertions,
    truncation, the bar replaced or doubled, a line appended."""
    if not texts:
        return valid_reply
    options = tuple(texts)

    def gen(rng: random.Random) -> str:
        t = pick(rng, options)
        op = pick(rng, _OPS)
        if op == "lower":
            return t.lower()
        if op == "upper":
            return t.upper()
        if op in ("delete", "insert", "truncate") and t:
            i = rng.randint(0, len(t) - 1)
            if op == "delete":
                return t[:i] + t[i + 1 :]
            if op == "truncate":
                return t[:i]
            return t[:i] + pick(rng, "|\n $`'\"xX\ufffd") + t[i:]
        if op == "bar":
            return t.replace("|", pick(rng, ("", "||", ":", " | ")), 1)
        if op == "newline":
            return t + "\n" + valid_reply(rng)
        return t

    return gen


def reply_text(recorded: Sequence[str] = ()) -> Gen[str]:
    """A fuzzed reply text: valid, malformed or a mutation of a recorded reply."""
    mutate = mutation(recorded)
    kinds: tuple[Gen[str], ...] = (valid_reply, malformed_reply, mutate)
    return lambda rng: pick(rng, kinds)(rng)


def _answer(
    rng: random.Random, ns: int, text: Gen[str], timeout: Gen[int], replies: bool
) -> Answer:
    kind = weighted(rng, KIND_WEIGHTS) if replies else "policy"
    if kind == "text":
        return Answer(ns, "text", text(rng))
    if kind == "error":
        return Answer(timeout(rng), "error", "timeout")
    return Answer(ns, kind)


# -------------------------------------------------------------------------- driver

Action = tuple[int, ...]


def random_actions(lane: bool = False, max_size: int = 160) -> Gen[list[Action]]:
    """A random action script: pedal codes 1-6 (lane change: with head 7-9, steer 10-14)."""

    def gen(rng: random.Random) -> list[Action]:
        n = rng.randint(0, max_size)
        if lane:
            return [(rng.randint(1, 6), rng.randint(7, 9), rng.randint(10, 14)) for _ in range(n)]
        return [(rng.randint(1, 6),) for _ in range(n)]

    return gen


def lane_sequence(rng: random.Random) -> list[Action]:
    """Head and steer sequences for a lane change: check (head right or not), then steer
    towards the right (gradually or at once) or not at all, at cruise."""
    check = [pick(rng, (8, 9)) for _ in range(rng.randint(1, 12))]
    steer = [pick(rng, (14, 13, 12, 11, 10)) for _ in range(rng.randint(1, 30))]
    actions: list[Action] = [(2, head, 14) for head in check]
    return actions + [(2, 9, w) for w in steer]


def perturbed_profile(script: Sequence[Sequence[int]]) -> Gen[list[Action]]:
    """The profile's script shifted (late or early start), with actions dropped (the human
    misses a tick) or repeated (the human holds a pedal a tick longer); length unchanged."""
    base: list[Action] = [tuple(a) for a in script]

    def gen(rng: random.Random) -> list[Action]:
        actions = list(base)
        n = len(actions)
        if n == 0:
            return actions
        shift = rng.randint(-5, 10)
        if shift > 0:
            actions = ([NO_ACTION] * shift + actions)[:n]
        elif shift < 0:
            actions = (actions[-shift:] + [NO_ACTION] * (-shift))[:n]
        for _ in range(rng.randint(0, 4)):
            i = rng.randint(0, n - 1)
            length = rng.randint(1, 10)
            if chance(rng, 0.5):
                for j in range(i, min(n, i + length)):
                    actions[j] = NO_ACTION
            else:
                for j in range(i + 1, min(n, i + 1 + length)):
                    actions[j] = actions[i]
        return actions

    return gen


def physical_jitter(max_ns: int = 50 * MS, max_size: int = 32) -> Gen[list[int]]:
    """Extra delays (ns) of successive physical actions (simplest: no jitter)."""
    return lambda rng: [rng.randint(0, max_ns) for _ in range(rng.randint(0, max_size))]


# ---------------------------------------------------------------------------- cases


def fuzz_case(
    model: LatencyModel,
    deadline_ns: int,
    script: Sequence[Sequence[int]] = (),
    max_calls: int = 64,
    replies: bool = True,
    driver: bool = True,
    lane: bool = False,
    recorded: Sequence[str] = (),
    jitter: bool = False,
    min_calls: int = 0,
) -> Gen[FuzzCase]:
    """A whole :class:`FuzzCase`: latency schedule, replies, driver actions (and jitter).

    The LLM script holds up to ``max_calls`` answers (at least ``min_calls``); later calls
    get the policy's reply at the model's median latency. With ``driver`` the profile
    ``script`` may be perturbed (or replaced by random actions or lane sequences of the
    same length).
    """
    schedule = latency_schedule(model, deadline_ns, max_calls, min(min_calls, max_calls))
    text = reply_text(recorded)
    timeout = timeout_latency(deadline_ns)
    perturb = perturbed_profile(script)
    n = len(script)
    rand = random_actions(lane, n)
    hows = ("perturb", "random", "lane") if lane else ("perturb", "random")
    jit = physical_jitter()
    median = median_latency(model)

    def gen(rng: random.Random) -> FuzzCase:
        llm = [_answer(rng, ns, text, timeout, replies) for ns in schedule(rng)]
        actions: tuple[Action, ...] | None = None
        if driver and n and chance(rng, 0.5):
            how = pick(rng, hows)
            if how == "perturb":
                new = perturb(rng)
            else:
                new = lane_sequence(rng) if how == "lane" else rand(rng)
            actions = tuple((new + [NO_ACTION] * n)[:n])
        jitter_ns = tuple(jit(rng)) if jitter else ()
        return FuzzCase(tuple(llm), median, actions, jitter_ns)

    return gen
