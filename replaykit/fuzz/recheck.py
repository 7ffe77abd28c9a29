"""Re-checking a saved failure: does the recorded property still fail as recorded?

A trace saved by ``replay fuzz`` or ``replay shrink`` records, in its manifest's ``fuzz``
field, the property it violates and the failure message. :func:`recheck` replays the trace
(from its journal, never calling a backend) with that property's checker attached and
compares the verdict with the recorded one:

- it still fails with the same message: the regression reproduces, and :func:`recheck`
  returns None (the corpus item *passes*: the known failure is still exactly there);
- it now holds: the behaviour changed, typically because the bug was fixed, and the item
  *fails* with a message saying so (update the trace, or remove it from the corpus);
- it fails differently: the item fails and shows both messages.

So a corpus of saved failures is a set of pinned behaviours: any change to them, the fix
included, is reported, and nobody forgets to retire a trace. The pytest plugin calls it for
every trace whose manifest records a property. ``determinism`` is re-checked by
``replay verify`` itself (the plugin verifies every trace first), so here it holds when the
replay completes.
"""

from __future__ import annotations

from typing import Any

from ..reactor import Observers
from ..trace.reader import Trace
from . import properties as props


class _Replayed:
    """Stands in for a fuzz run when a checker judges a replay."""

    def __init__(self, error: BaseException | None, env: Any = None) -> None:
        self.error = error
        self.env = env


def current_verdict(trace: Trace, name: str) -> str | None:
    """The property's verdict on a replay of ``trace`` (None: it holds)."""
    from ..replay.session import replay

    if name in ("determinism", "determinism-memory"):
        from ..replay.verify import verify

        report = verify(trace.path, trace=trace)
        d = report.divergence
        return None if report.identical else f"replay verify diverges: {d.message if d else ''}"
    checker = props.get(name).checker()
    error: BaseException | None = None
    env: Any = None
    try:
        env = replay(trace, observer=Observers(checker))
    except Exception as e:
        error = e
    run: Any = _Replayed(error, env)
    return checker.verdict(run)


def recheck(trace: Trace) -> str | None:
    """None if the trace's recorded property still fails exactly as recorded, else why not."""
    fuzz = trace.manifest.fuzz or {}
    name = str(fuzz.get("property", ""))
    if not name:
        return None
    recorded = str(fuzz.get("message", ""))
    try:
        now = current_verdict(trace, name)
    except props.UnknownProperty as e:
        return str(e.args[0])
    if now is None:
        return (
            f"property {name} now holds: the recorded failure no longer reproduces "
            f"(was: {recorded}); if the bug was fixed, update or remove this trace"
        )
    if recorded and now != recorded:
        return f"property {name} fails differently: recorded {recorded!r}, now {now!r}"
    return None
