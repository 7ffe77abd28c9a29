"""What a fuzzed run keeps of a recorded one: the answers to the program's other calls.

Fuzzing a program from one of its traces (``replay fuzz TRACE``, e.g. an LF program's)
changes its LLM answers, latencies and clock readings; every other call it makes keeps the
answer the recorded run got: the driver file it opened, a line it read from ``input()``,
its start time, bytes of ``os.urandom``. Those answers are plain data taken from the
trace's journal (:func:`recorded_answers`), so they travel in a
:class:`~.target.FuzzTarget` to any worker, and no fuzzed run reads the world.

A call is matched by its name and request (its canonical bytes), not by its journal key:
with other latencies the same question comes at another tag. The n-th asking of a question
gets the n-th recorded answer, and the last one again after that (a file read twice has the
same content). A question the recorded run never asked has no answer: the run stops with
:class:`~.case.NoAnswer`, which robustness reports.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..journal.canonical import encode

#: One recorded answer: [name, request, reply, duration_ns].
Recorded = list[Any]


def recorded_answers(entries: Iterable[Any], llm: str) -> list[Recorded]:
    """The journal's calls other than ``llm`` (the fuzzed one), in the order they were made.

    ``entries`` are a trace's journal entries (pydantic models) or their plain-data form.
    """
    out: list[Recorded] = []
    for e in entries:
        d = e if isinstance(e, dict) else e.model_dump()
        if d.get("kind") == "call" and d["name"] != llm:
            out.append([d["name"], d["request"], d["reply"], d["duration_ns"]])
    return out


class World:
    """Answers questions from recorded answers (one instance per run: it counts askings)."""

    def __init__(self, answers: Iterable[Recorded]) -> None:
        self._answers: dict[tuple[str, bytes], list[tuple[Any, int]]] = {}
        for name, request, reply, duration in answers:
            key = (str(name), encode(request))
            self._answers.setdefault(key, []).append((reply, int(duration)))
        self._asked: dict[tuple[str, bytes], int] = {}

    def answer(self, name: str, request: Any) -> tuple[Any, int] | None:
        """(reply, duration_ns) the recorded run got for this question, or None."""
        key = (name, encode(request))
        got = self._answers.get(key)
        if got is None:
            return None
        n = self._asked.get(key, 0)
        self._asked[key] = n + 1
        return got[min(n, len(got) - 1)]
