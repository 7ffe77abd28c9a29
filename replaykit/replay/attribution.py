"""Which call made a reaction late (each call's own contribution to the lag), and what the
call's server said about it.

LF's lag carries over. A reaction whose body blocks on a slow call ends after the logical
time of its next tag, so that execution starts late; if every call is slower than the
period, the lag never returns to zero and every later miss has the *first* call as the root
of its chain, however long ago it was. The root is not the answer to "which call made this
tag late?". This module answers it per call, from the recorded physical times alone:

- each execution ``k`` of the reaction starts at ``start_k = max(tag_k, end_{k-1}) +
  other_k``, where ``other_k`` is whatever else delayed it (other reactions' work, read
  from the trace and kept as it was), and ends ``busy_k`` later (its calls and the rest of
  its body);
- a call's *own contribution* to the lag of a later execution is how much earlier that
  execution would have started had the call taken no time, everything else recorded left
  as it was: the schedule recomputed from the call on, until it agrees with the recorded
  one again;
- the call that *mattered* for an execution is the one contributing the most to its lag
  (for a miss caught mid-reaction, the lag at the check, to which the execution's own
  call contributes all its latency); a call's *cascade* is the later executions for which
  it is that call.

The recomputation keeps the recorded schedule (which executions ran their body, and so
called, and which ran only their deadline handler): faster calls could have let a skipped
body run and call. ``replay whatif --set llm.latency@T=...`` re-executes to find out.

:func:`server_notes` reads the server's report a reply may carry (Ollama's ``done_reason``
and ``load_duration``): a reply cut at ``num_predict``, a call that paid for loading the
model.

Everything here is a pure function of recorded values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ..reactor.tag import format_duration

TagKey = tuple[int, int]


@dataclass(frozen=True, slots=True)
class Run:
    """One execution of a reaction: its tag and what the journal says of its physical time.

    ``start`` is the physical time at reaction start, ``end`` when it was done (its
    mid-reaction check, or start plus its calls), ``calls_ns`` the latency of its calls
    (zero if only its deadline handler ran).
    """

    tag: TagKey
    start: int
    end: int
    calls_ns: int = 0

    @property
    def lag(self) -> int:
        """Physical minus logical time at its start."""
        return self.start - self.tag[0]


@dataclass
class Blame:
    """The lag of every execution, split by the calls that caused it."""

    runs: Sequence[Run]
    #: ``shares[j]`` maps the index of an earlier run with calls to how many ns of run
    #: ``j``'s start lag its calls caused (only positive shares are kept)
    shares: list[dict[int, int]] = field(default_factory=list)

    def culprit(self, j: int, at_check: bool = False) -> tuple[int, int] | None:
        """(run index, ns) of the call that mattered most for run ``j``'s lag, or None if
        no call made it late. ``at_check``: the lag at its mid-reaction check, to which its
        own calls add their whole latency."""
        candidates = dict(self.shares[j])
        if at_check and self.runs[j].calls_ns > 0:
            candidates[j] = self.runs[j].calls_ns
        if not candidates:
            return None
        # the largest share; of equal ones, the latest call (the nearer cause)
        best = max(candidates.items(), key=lambda kv: (kv[1], kv[0]))
        return best

    def cascade(self, i: int) -> list[int]:
        """The later runs whose start lag run ``i``'s calls contributed most to."""
        out = []
        for j in range(i + 1, len(self.runs)):
            found = self.culprit(j)
            if found is not None and found[0] == i:
                out.append(j)
        return out


def attribute(runs: Sequence[Run]) -> Blame:
    """Split the start lag of each run (in tag order) among the calls of earlier runs."""
    n = len(runs)
    # The residual delay of each run beyond its tag and its predecessor's end, kept fixed.
    other = [
        max(0, r.start - max(r.tag[0], runs[k - 1].end if k else r.tag[0]))
        for k, r in enumerate(runs)
    ]
    busy = [max(0, r.end - r.start) for r in runs]
    blame = Blame(runs, [{} for _ in range(n)])
    for i, r in enumerate(runs):
        if r.calls_ns <= 0:
            continue
        end = r.end - min(r.calls_ns, busy[i])  # the call took no time
        for k in range(i + 1, n):
            start = max(runs[k].tag[0], end) + other[k]
            gained = runs[k].start - start
            if gained <= 0:
                break  # the schedule agrees with the recorded one from here on
            blame.shares[k][i] = gained
            end = start + busy[k]
    return blame


#: A server that spent at least this long getting the model ready had to load it.
COLD_START_NS = 100_000_000


def server_notes(reply: Any) -> list[str]:
    """What a recorded reply's server report says worth knowing, in words (none if the
    reply carries no report, or one that is not well-formed)."""
    server = reply.get("server") if isinstance(reply, dict) else None
    if not isinstance(server, dict):
        return []
    notes = []
    tokens = server.get("eval_count")
    if server.get("done_reason") == "length":
        count = f": {tokens} tokens" if _count(tokens) else ""
        notes.append(f"reply cut at num_predict{count}")
    load = server.get("load_duration")
    if isinstance(load, int) and not isinstance(load, bool) and load >= COLD_START_NS:
        notes.append(f"cold start: the server spent {format_duration(load)} loading the model")
    return notes


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0
