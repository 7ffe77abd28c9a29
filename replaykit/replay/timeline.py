"""``replay timeline``: what happened at each tag around a moment.

The trace is replayed, and proven as ``replay verify`` proves it in the same replay (a trace
that does not verify is refused), under an observer that records, per tag, the reactions
that ran (body or deadline handler, and where a body resumed after a mid-reaction handler),
the outputs they wrote, and the mode changes; the journal supplies the inputs each tag
consumed and the deadline checks (clock readings and their lag).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..reactor import Mode, Observer, Port, Reaction, Reactor, Tag
from ..trace.reader import Trace
from .verify import proven

TagKey = tuple[int, int]


@dataclass
class TagView:
    """Everything at one tag."""

    tag: TagKey
    inputs: list[dict[str, Any]] = field(default_factory=list)
    #: Reaction segments in order: (reaction, body|handler|resumed, [(port, value)]).
    steps: list[tuple[str, str, list[tuple[str, Any]]]] = field(default_factory=list)
    modes: list[tuple[str, str | None, str]] = field(default_factory=list)
    misses: list[dict[str, Any]] = field(default_factory=list)
    active_modes: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "tag": list(self.tag),
            "inputs": self.inputs,
            "reactions": [
                {"reaction": r, "ran": k, "outputs": [[p, v] for p, v in out]}
                for r, k, out in self.steps
            ],
            "mode_changes": [{"reactor": r, "from": a, "to": b} for r, a, b in self.modes],
            "deadline_misses": self.misses,
            "modes": self.active_modes,
        }


class _Timeline(Observer):
    def __init__(self, lo: TagKey, hi: TagKey) -> None:
        self.lo, self.hi = lo, hi
        self.views: dict[TagKey, TagView] = {}
        self.modes: dict[str, str] = {}

    def _view(self, tag: Tag) -> TagView | None:
        key = (tag.time, tag.microstep)
        if not self.lo <= key <= self.hi:
            return None
        view = self.views.get(key)
        if view is None:
            view = self.views[key] = TagView(key, active_modes=dict(self.modes))
        return view

    def started(self, env: Any) -> None:
        for reactor in env.reactors:
            if reactor.current_mode is not None:
                self.modes[reactor.fqn] = reactor.current_mode.name

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        v = self._view(tag)
        if v is not None:
            v.steps.append((reaction.fqn, "handler" if handler else "body", []))

    def reaction_resumed(self, tag: Tag, reaction: Reaction) -> None:
        v = self._view(tag)
        if v is not None:
            v.steps.append((reaction.fqn, "resumed", []))

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        v = self._view(tag)
        if v is not None and v.steps:
            v.steps[-1][2].append((port.fqn, value))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        v = self._view(tag)
        if v is not None:
            v.misses.append(
                {
                    "reaction": reaction.fqn,
                    "lag_ns": lag,
                    "where": where,
                    "deadline_ns": reaction.deadline,
                }
            )

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        v = self._view(tag)
        if v is not None:
            v.modes.append((reactor.fqn, old.name if old else None, new.name))
        self.modes[reactor.fqn] = new.name


def timeline(trace: Trace, around: int, window: int = 3) -> list[TagView]:
    """``window`` tags on either side of the first tag at or after ``around``."""
    tags = [(d.time, d.microstep) for d in trace.digests]
    if not tags:
        return []
    centre = next((i for i, t in enumerate(tags) if t[0] >= around), len(tags) - 1)
    lo, hi = tags[max(0, centre - window)], tags[min(len(tags) - 1, centre + window)]
    watcher = _Timeline(lo, hi)
    proven(trace, watcher, what="timeline")
    for e in trace.entries:
        key = (e.time, e.microstep)
        if key in watcher.views:
            watcher.views[key].inputs.append(e.model_dump())
    return [watcher.views.get(t) or TagView(t) for t in tags if lo <= t <= hi]
