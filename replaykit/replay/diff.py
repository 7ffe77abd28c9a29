"""``replay diff``: where two runs part, and why.

Both traces are aligned by tag. The report names the first tag where their inputs differ
and the first where their outputs differ, counts the tags that differ, and keeps the
neighbourhood of the first output difference for a side-by-side view.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from ..journal.canonical import encode
from ..trace.reader import Trace

TagKey = tuple[int, int]


@dataclass
class DiffReport:
    """The comparison of two traces."""

    a: str
    b: str
    same_outputs: bool
    first_input: TagKey | None
    first_input_detail: str
    first_output: TagKey | None
    first_output_detail: str
    tags_a: int
    tags_b: int
    differing_tags: int
    neighbourhood: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "a": self.a,
            "b": self.b,
            "same_outputs": self.same_outputs,
            "first_input_divergence": list(self.first_input) if self.first_input else None,
            "first_input_detail": self.first_input_detail,
            "first_output_divergence": list(self.first_output) if self.first_output else None,
            "first_output_detail": self.first_output_detail,
            "tags": [self.tags_a, self.tags_b],
            "differing_tags": self.differing_tags,
            "neighbourhood": self.neighbourhood,
        }


def _outputs(trace: Trace) -> dict[TagKey, list[tuple[str, Any]]]:
    out: dict[TagKey, list[tuple[str, Any]]] = {}
    for p in trace.ports:
        r = p.record
        out.setdefault((r.time, r.microstep), []).append((r.port, json.loads(p.data)["value"]))
    for d in trace.digests:
        out.setdefault((d.time, d.microstep), [])
    return out


def _inputs(trace: Trace) -> dict[TagKey, list[bytes]]:
    out: dict[TagKey, list[bytes]] = {}
    for e in trace.entries:
        data = e.model_dump()
        data.pop("source", None)
        out.setdefault((e.time, e.microstep), []).append(encode(data))
    return out


def _first(a: dict[TagKey, Any], b: dict[TagKey, Any]) -> tuple[TagKey | None, int]:
    first: TagKey | None = None
    count = 0
    for tag in sorted(set(a) | set(b)):
        if a.get(tag) != b.get(tag):
            count += 1
            if first is None:
                first = tag
    return first, count


def _detail_outputs(a: list[tuple[str, Any]] | None, b: list[tuple[str, Any]] | None) -> str:
    if a is None:
        return "only the second trace has this tag"
    if b is None:
        return "only the first trace has this tag"
    da, db = dict(a), dict(b)
    for port in sorted(set(da) | set(db)):
        if da.get(port, "<absent>") != db.get(port, "<absent>"):
            return f"{port}: {da.get(port, '<absent>')!r} vs {db.get(port, '<absent>')!r}"
    # Same final values: the writes differ in number or order (e.g. a handler also wrote).
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return f"write #{i}: {x[0]}={x[1]!r} vs {y[0]}={y[1]!r}"
    longer, n = (a, len(b)) if len(a) > len(b) else (b, len(a))
    who = "first" if longer is a else "second"
    extra = ", ".join(p.rsplit(".", 1)[-1] for p, _ in longer[n:])
    return f"the {who} run also writes {extra} (same final values)"


def _detail_inputs(a: list[bytes] | None, b: list[bytes] | None) -> str:
    if a is None or b is None:
        return "only one trace has inputs at this tag"
    for x, y in zip(a, b, strict=False):
        if x != y:
            dx, dy = json.loads(x), json.loads(y)
            for d in (dx, dy):
                # The request is identified by its digest, the reply by its text and error.
                d.pop("request", None)
                reply = d.get("reply")
                if isinstance(reply, dict) and "text" in reply:
                    d["reply"] = reply["text"] if reply.get("error") is None else reply["error"]
            other_request = dx.pop("request_digest", None) != dy.pop("request_digest", None)
            keys = [k for k in sorted(set(dx) | set(dy)) if dx.get(k) != dy.get(k)]
            who = dx.get("reaction") or dx.get("action", "")
            return (
                f"{dx.get('kind')} {dx.get('name') or dx.get('reason', '')} of {who}: "
                + ", ".join(
                    [f"{k} {_short(dx.get(k))} vs {_short(dy.get(k))}" for k in keys]
                    + (["a different request"] if other_request else [])
                )
            )
    return f"{len(a)} vs {len(b)} entries"


def _short(v: Any) -> str:
    s = json.dumps(v, sort_keys=True)
    return s if len(s) <= 60 else s[:57] + "..."


def diff(a: Trace, b: Trace, context: int = 2) -> DiffReport:
    """Compare two traces tag by tag."""
    oa, ob = _outputs(a), _outputs(b)
    ia, ib = _inputs(a), _inputs(b)
    first_out, count = _first(oa, ob)
    first_in, _ = _first(ia, ib)
    hood: list[dict[str, Any]] = []
    if first_out is not None:
        tags = sorted(set(oa) | set(ob))
        i = tags.index(first_out)
        for tag in tags[max(0, i - context) : i + context + 1]:
            hood.append(
                {
                    "tag": list(tag),
                    "a": oa.get(tag),
                    "b": ob.get(tag),
                    "same": oa.get(tag) == ob.get(tag),
                }
            )
    return DiffReport(
        a=a.path,
        b=b.path,
        same_outputs=first_out is None,
        first_input=first_in,
        first_input_detail=_detail_inputs(ia.get(first_in), ib.get(first_in)) if first_in else "",
        first_output=first_out,
        first_output_detail=(
            _detail_outputs(oa.get(first_out), ob.get(first_out)) if first_out else ""
        ),
        tags_a=len(a.digests),
        tags_b=len(b.digests),
        differing_tags=count,
        neighbourhood=hood,
    )
