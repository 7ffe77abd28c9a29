"""Hypothesis strategies for the nondeterministic inputs of a reactor run.

Every strategy here generates plain data (integers, strings, :class:`~.case.Answer`,
:class:`~.case.FuzzCase`), never code, and each one is usable on its own in a ``@given``
test. They are ordered so that Hypothesis shrinks towards the *unremarkable*: the first
branch of every choice is the well-behaved one (the policy's reply, the measured median
latency, the driver's own action), so a shrunk failure keeps only what matters.

Latency (ns):

- :func:`measured_latency`: i.i.d. draws from a measured model (REFERENCE.md section 3),
  by inverse CDF of a uniform draw, exactly as :meth:`LatencyModel.quantile_ms` samples;
- :func:`near_deadline`: just under or just over the deadline (±1 ns, ±1 ms, ...);
- :func:`latency_schedules`: a list of latencies with overlays: a cold first call, bursts of
  slow calls, a linear drift, values at the deadline's edge, and timeouts.

Replies (text the LLM returns; JSON strings, so non-UTF-8 bytes appear as the decoded
replacement characters or as escapes):

- :func:`valid_replies`, :func:`malformed_replies` (wrong token, lower case, missing ``|``,
  empty, whitespace, over-long, multi-line, non-UTF-8, prompt echoes), :func:`mutations` of
  real replies recorded in traces, combined with the policy's and the contradicting
  (hallucinated) answers.

Driver: :func:`random_actions`, :func:`perturbed_profile` (shifted, dropped and repeated
actions), :func:`lane_sequences` (head and steer sequences for a lane change).

Physical-action timing: :func:`physical_jitter`, for programs that have physical actions
(the driving coach has none: its human acts through the ``driver`` call) and that run
through :class:`~.jitter.JitterBoundary`.

:func:`fuzz_cases` composes them into a :class:`~.case.FuzzCase`.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache, lru_cache

from hypothesis import strategies as st

from ..llm.latency import COLD_START_MS, LatencyModel
from .case import NO_ACTION, Answer, FuzzCase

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

# ------------------------------------------------------------------------- latency


def measured_latency(model: LatencyModel) -> st.SearchStrategy[int]:
    """One latency (ns) from ``model``: its quantile at a uniform draw (shrinks to the median)."""
    return st.integers(-500, 500).map(lambda u: round(model.quantile_ms(0.5 + u / 1000) * MS))


def median_latency(model: LatencyModel) -> int:
    """The model's median, ns (the latency of unremarkable calls)."""
    return round(model.quantile_ms(0.5) * MS)


def near_deadline(deadline_ns: int) -> st.SearchStrategy[int]:
    """A latency at the deadline's edge: deadline + d for d in ±{0, 1 ns, 1 µs, 1 ms, 10 ms}."""
    offsets = (1, -1, 0, 1000, -1000, MS, -MS, 10 * MS, -10 * MS)
    return st.sampled_from(offsets).map(lambda d: max(0, deadline_ns + d))


def timeout_latency(deadline_ns: int) -> st.SearchStrategy[int]:
    """How long a call takes before the client gives up: a few deadlines up to 30 s."""
    return st.sampled_from((2 * deadline_ns, round(COLD_START_MS * MS), 5_000 * MS, 30_000 * MS))


@st.composite
def latency_schedules(
    draw: st.DrawFn,
    model: LatencyModel,
    deadline_ns: int,
    max_calls: int = 64,
    min_calls: int = 0,
) -> list[int]:
    """Latencies of consecutive calls (ns): i.i.d. draws from ``model`` with overlays.

    Overlays, each optional: a cold first call (the measured 2128 ms, scaled like the
    model), bursts of consecutive slow calls, a linear drift (the model slowing down or
    speeding up), and single calls at the deadline's edge.
    """
    base = measured_latency(model)
    lat = draw(st.lists(base, min_size=min_calls, max_size=max_calls))
    n = len(lat)
    if n == 0:
        return lat
    if draw(st.booleans()):  # cold start
        cold = model.cold_start_ns or round(COLD_START_MS * MS)
        lat[0] = cold
    for _ in range(draw(st.integers(0, 2))):  # bursts
        start = draw(st.integers(0, n - 1))
        length = draw(st.integers(1, 8))
        level = draw(st.integers(deadline_ns, 4 * deadline_ns + 1))
        for i in range(start, min(n, start + length)):
            lat[i] = level
    if draw(st.booleans()):  # drift, in ns per call
        slope = draw(st.integers(-5 * MS, 20 * MS))
        lat = [max(0, v + i * slope) for i, v in enumerate(lat)]
    for _ in range(draw(st.integers(0, 3))):  # deadline edges
        lat[draw(st.integers(0, n - 1))] = draw(near_deadline(deadline_ns))
    return lat


# ------------------------------------------------------------------------- replies


@cache
def valid_replies() -> st.SearchStrategy[str]:
    """A well-formed ``TOKEN|Message`` (the token may be wrong for the situation)."""
    return st.builds(
        lambda t, m: f"{t}|{'' if t == 'NONE' else m}",
        st.sampled_from(TOKENS),
        st.sampled_from(MESSAGES),
    )


def _non_utf8() -> st.SearchStrategy[str]:
    # Bytes that are not UTF-8 reach a JSON reply either decoded with replacement
    # characters (what an HTTP client does) or as literal escapes. 0xFF never occurs in
    # UTF-8, so a 0xFF between two random byte strings is invalid by construction.
    raw = st.builds(lambda a, b: a + b"\xff" + b, st.binary(max_size=6), st.binary(max_size=6))
    decoded = st.tuples(st.sampled_from(TOKENS), raw).map(
        lambda p: f"{p[0]}|" + p[1].decode("utf-8", errors="replace")
    )
    escaped = raw.map(lambda b: "ACTUATE|" + "".join(f"\\x{c:02x}" for c in b))
    return st.one_of(decoded, escaped)


@cache
def malformed_replies() -> st.SearchStrategy[str]:
    """Replies a parser must survive: every way a small model gets the format wrong."""
    token = st.sampled_from(TOKENS)
    message = st.sampled_from(MESSAGES)
    return st.one_of(
        # wrong token
        st.builds(
            lambda t, m: f"{t}|{m}",
            st.sampled_from(("STOP", "BRAKE", "ACTUAT", "WARN", "OK", "TOKEN")),
            message,
        ),
        # lower case
        st.builds(lambda t, m: f"{t.lower()}|{m}", token, message),
        # missing bar
        st.builds(lambda t, m: f"{t} {m}", token, message),
        # empty and whitespace
        st.sampled_from(("", " ", "\n", "\t \n ", "|", "||")),
        # over-long
        st.builds(lambda t, m, k: f"{t}|" + m * k, token, message, st.integers(20, 400)),
        # multi-line: preamble first, or a second contradictory line
        st.builds(lambda t, m: f"Sure! Here is my answer:\n{t}|{m}", token, message),
        st.builds(lambda t, m: f"{t}|{m}\nNONE|", token, message),
        # non-UTF-8
        _non_utf8(),
        # prompt echoes
        st.sampled_from(
            (
                "WARNING|distance_to_stop=20.00m speed=9.00m/s",
                "ACTUATE|TOKEN|Message",
                "NONE|token message",
                "ACTUATE|rd=12.3 v=7.0",
            )
        ),
        # quoting and markup
        st.builds(lambda t, m: f'`{t}|"{m}"`', token, message),
        st.builds(lambda t, m: f"{t} | ${m}$", token, message),
        # anything at all
        st.text(max_size=80),
    )


def mutations(texts: Sequence[str]) -> st.SearchStrategy[str]:
    """Small edits of real replies (e.g. recorded in traces): case, deletions, insertions,
    truncation, the bar replaced or doubled, a line appended."""
    if not texts:
        return valid_replies()

    @st.composite
    def mutate(draw: st.DrawFn) -> str:
        t = draw(st.sampled_from(list(texts)))
        op = draw(
            st.sampled_from(
                ("same", "lower", "upper", "delete", "insert", "truncate", "bar", "newline")
            )
        )
        if op == "lower":
            return t.lower()
        if op == "upper":
            return t.upper()
        if op in ("delete", "insert", "truncate") and t:
            i = draw(st.integers(0, len(t) - 1))
            if op == "delete":
                return t[:i] + t[i + 1 :]
            if op == "truncate":
                return t[:i]
            return t[:i] + draw(st.sampled_from("|\n $`'\"xX\ufffd")) + t[i:]
        if op == "bar":
            return t.replace("|", draw(st.sampled_from(("", "||", ":", " | "))), 1)
        if op == "newline":
            return t + "\n" + draw(valid_replies())
        return t

    return mutate()


@lru_cache(maxsize=64)
def _reply_choices(
    recorded: tuple[str, ...], deadline_ns: int
) -> st.SearchStrategy[tuple[str, str, int]]:
    """(kind, text, timeout latency) of one answer; built once per (recorded, deadline)."""
    text = st.one_of(valid_replies(), malformed_replies(), mutations(recorded))
    return st.one_of(
        st.just(("policy", "", 0)),
        text.map(lambda t: ("text", t, 0)),
        st.just(("contradict", "", 0)),
        timeout_latency(deadline_ns).map(lambda ns: ("error", "timeout", ns)),
    )


# -------------------------------------------------------------------------- driver

Action = tuple[int, ...]


def random_actions(lane: bool = False, max_size: int = 160) -> st.SearchStrategy[list[Action]]:
    """A random action script: pedal codes 1-6 (lane change: with head 7-9, steer 10-14)."""
    action: st.SearchStrategy[Action]
    if lane:
        action = st.tuples(st.integers(1, 6), st.integers(7, 9), st.integers(10, 14))
    else:
        action = st.integers(1, 6).map(lambda a: (a,))
    return st.lists(action, max_size=max_size)


def lane_sequences() -> st.SearchStrategy[list[Action]]:
    """Head and steer sequences for a lane change: check (head right or not), then steer
    towards the right (gradually or at once) or not at all, at cruise."""
    check = st.lists(st.sampled_from((8, 9)), min_size=1, max_size=12)
    steer = st.lists(st.sampled_from((14, 13, 12, 11, 10)), min_size=1, max_size=30)
    return st.builds(
        lambda h, s: [(2, head, 14) for head in h] + [(2, 9, w) for w in s], check, steer
    )


@st.composite
def perturbed_profile(draw: st.DrawFn, script: Sequence[Sequence[int]]) -> list[Action]:
    """The profile's script shifted (late or early start), with actions dropped (the human
    misses a tick) or repeated (the human holds a pedal a tick longer); length unchanged."""
    actions: list[Action] = [tuple(a) for a in script]
    n = len(actions)
    if n == 0:
        return actions
    shift = draw(st.integers(-5, 10))
    if shift > 0:
        actions = ([NO_ACTION] * shift + actions)[:n]
    elif shift < 0:
        actions = (actions[-shift:] + [NO_ACTION] * (-shift))[:n]
    for _ in range(draw(st.integers(0, 4))):
        i = draw(st.integers(0, n - 1))
        length = draw(st.integers(1, 10))
        if draw(st.booleans()):
            for j in range(i, min(n, i + length)):
                actions[j] = NO_ACTION
        else:
            for j in range(i + 1, min(n, i + 1 + length)):
                actions[j] = actions[i]
    return actions


def physical_jitter(max_ns: int = 50 * MS, max_size: int = 32) -> st.SearchStrategy[list[int]]:
    """Extra delays (ns) of successive physical actions (0 first: shrinks to no jitter)."""
    return st.lists(st.integers(0, max_ns), max_size=max_size)


# ---------------------------------------------------------------------------- cases


@st.composite
def fuzz_cases(
    draw: st.DrawFn,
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
) -> FuzzCase:
    """A whole :class:`FuzzCase`: latency schedule, replies, driver actions (and jitter).

    The LLM script holds up to ``max_calls`` answers; later calls get the policy's reply at
    the model's median latency (at least ``min_calls`` answers are scripted). With
    ``driver`` the profile ``script`` may be perturbed (or replaced by random actions or
    lane sequences of the same length).
    """
    lat = draw(latency_schedules(model, deadline_ns, max_calls, min(min_calls, max_calls)))
    llm: list[Answer] = []
    if replies:
        choice = _reply_choices(tuple(recorded), deadline_ns)
        for ns in lat:
            kind, text, timeout = draw(choice)
            llm.append(Answer(timeout if kind == "error" else ns, kind, text))
    else:
        llm = [Answer(ns) for ns in lat]
    actions: tuple[Action, ...] | None = None
    if driver and script and draw(st.booleans()):
        n = len(script)
        how = draw(
            st.sampled_from(("perturb", "random", "lane") if lane else ("perturb", "random"))
        )
        if how == "perturb":
            new = draw(perturbed_profile(script))
        else:
            new = draw(lane_sequences() if how == "lane" else random_actions(lane, n))
        actions = tuple((new + [NO_ACTION] * n)[:n])
    jit = tuple(draw(physical_jitter())) if jitter else ()
    return FuzzCase(tuple(llm), median_latency(model), actions, jit)
