"""Import a run of the paper authors' LF coach programs from its console log.

The authors' programs (asu-kim/agentic-driving-coach, ``src/*.lf``) print, from
LLMInference, a block per reaction they run::

    #################LoggingforReference###############################
    [Relative DISTANCE]: 97.94
    ------------------------------------------------
    [speed]: 10.40
    ------------------------------------------------
    logical 600.0
    physical 659.831021
    [LLM] 171.7 ms -> NONE |

The body prints its block on entry (``physical`` is the clock just before the LLM call),
then ``[LLM] ms -> TOKEN | message`` after the call and the mid-reaction deadline check.
The deadline handler prints its own block and ``[DEADLINE] fallback -> TOKEN | message``,
unless it stays silent (its answer repeats the last one). A handler block followed by the
body's ``[LLM]`` line ran at the mid-reaction check; one that is not ran instead of the body.

:func:`parse_log` reads that into :class:`Reaction` records. :func:`import_log` turns them
into a :class:`~replaykit.replay.script.Script` for the coach (each ``[LLM]`` line is a
call at its tag with its reply and latency; each printed ``physical`` time is the clock
reading of the deadline check it belongs to), records it as a trace, and compares the
replaykit run with the log: every printed distance and speed, and every ``[DEADLINE]`` tag.
The readings the log does not print (a start whose handler ran silently, a mid-reaction
check that found no miss) are inferred as the last reading plus the latency since.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import ReplayKitError
from ..llm.protocol import Reply
from ..reactor import Observer, Port, Reaction as ExecReaction, Tag
from ..reactor.tag import MSEC, format_time
from .program import LLM_CALL, PROGRAM_ID
from .rle import Action
from .scenario import DriverProfile, Scenario, load_scenario, parse_scenario

#: Largest log the importer reads (the authors' logs are 5-23 kB).
MAX_LOG_BYTES = 16 * 1024 * 1024
#: Largest driver file (one action per line).
MAX_DRIVER_BYTES = 1024 * 1024
#: The reaction whose deadline checks the log's physical times are.
INFER = "main.coach.llm.infer"
#: Port names whose values the log prints.
DISTANCE_PORT = "main.environment.displacement"
SPEED_PORT = "main.car.velocity"

_BLOCK = re.compile(r"^#{8,}(LoggingforReference#+)?$")
_FIELD = re.compile(r"^\[(Relative DISTANCE|speed|head position|steer position)\]: (.*)$")
_TIME = re.compile(r"^(logical|physical) (\d+(?:\.\d+)?)$")
_LLM = re.compile(r"^\[LLM\] (\d+(?:\.\d+)?) ms -> (\S+) \|(?: (.*))?$")
_DEADLINE = re.compile(r"^\[DEADLINE\] fallback -> (\S+) \|(?: (.*))?$")


class LogError(ReplayKitError):
    """The log (or driver file) is not in the authors' format; names the line."""

    def __init__(self, path: str, line: int, problem: str) -> None:
        self.path = path
        self.line = line
        self.problem = problem
        where = f"{path}:{line}" if line else path
        super().__init__(f"{where}: {problem}")


@dataclass(frozen=True)
class Block:
    """One printed block: the values LLMInference saw, and the clocks when it printed."""

    line: int
    distance: str
    speed: str
    logical_ns: int
    physical_ns: int
    head: str | None = None
    steer: str | None = None


@dataclass(frozen=True)
class Fallback:
    """A ``[DEADLINE] fallback -> TOKEN | message`` line."""

    line: int
    token: str
    message: str


@dataclass(frozen=True)
class LLMLine:
    """An ``[LLM] ms -> TOKEN | message`` line."""

    line: int
    latency_ns: int
    token: str
    message: str


@dataclass
class Reaction:
    """One execution of LLMInference at one tag, as far as the log shows it.

    ``start`` is the body's block (None if the handler ran instead of the body);
    ``handler`` the handler's block and its ``[DEADLINE]`` line (at the mid-reaction check
    if the body ran, else at the start); ``llm`` the body's ``[LLM]`` line (None if the
    log ends during the call).
    """

    tag_ns: int
    start: Block | None = None
    handler: tuple[Block, Fallback] | None = None
    llm: LLMLine | None = None

    @property
    def blocks(self) -> list[Block]:
        """The blocks printed for this reaction."""
        out = [self.start] if self.start is not None else []
        return out + ([self.handler[0]] if self.handler is not None else [])


@dataclass
class Log:
    """A parsed log: the reactions it shows, in order."""

    path: str
    reactions: list[Reaction] = field(default_factory=list)
    sha256: str = ""


def _ms_to_ns(text: str) -> int:
    # Decimal digits exactly, no float rounding: "500.506405" ms is 500_506_405 ns.
    whole, _, frac = text.partition(".")
    return int(whole) * MSEC + int((frac + "000000")[:6])


def _events(path: str, lines: list[str]) -> Iterator[Block | Fallback | LLMLine]:
    i = 0
    while i < len(lines):
        text = lines[i].strip()
        i += 1
        if _BLOCK.match(text):
            start = i
            fields: dict[str, str] = {}
            times: dict[str, int] = {}
            while i < len(lines) and "physical" not in times:
                t = lines[i].strip()
                i += 1
                if m := _FIELD.match(t):
                    fields[m.group(1)] = m.group(2).strip()
                elif m := _TIME.match(t):
                    times[m.group(1)] = _ms_to_ns(m.group(2))
                elif t and not t.startswith("---"):
                    raise LogError(path, i, f"unexpected line in a block: {t[:60]!r}")
            missing = [
                k for k in ("Relative DISTANCE", "speed") if k not in fields
            ] + [k for k in ("logical", "physical") if k not in times]
            if missing:
                raise LogError(path, start, f"block without {', '.join(missing)}")
            yield Block(
                start,
                fields["Relative DISTANCE"],
                fields["speed"],
                times["logical"],
                times["physical"],
                fields.get("head position"),
                fields.get("steer position"),
            )
        elif m := _LLM.match(text):
            yield LLMLine(i, _ms_to_ns(m.group(1)), m.group(2), (m.group(3) or "").strip())
        elif m := _DEADLINE.match(text):
            yield Fallback(i, m.group(1), (m.group(2) or "").strip())


def parse_log(path: str) -> Log:
    """Read a log of the authors' programs into the reactions it shows."""
    try:
        size = os.path.getsize(path)
        if size > MAX_LOG_BYTES:
            raise LogError(path, 0, f"larger than {MAX_LOG_BYTES} bytes")
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise LogError(path, 0, f"cannot read: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise LogError(path, 0, f"not UTF-8 text (byte {e.start})") from None
    log = Log(path, sha256=hashlib.sha256(data).hexdigest())
    open_body: Reaction | None = None  # a body whose [LLM] line has not come yet
    pending: Block | None = None  # a block not yet known to be a body's or a handler's
    for ev in _events(path, text.splitlines()):
        if isinstance(ev, Block):
            if pending is not None:
                open_body = _body(log, pending, open_body)
            pending = ev
        elif isinstance(ev, Fallback):
            if pending is None:
                raise LogError(path, ev.line, "[DEADLINE] line without its block")
            handler, pending = pending, None
            if open_body is not None and open_body.tag_ns == handler.logical_ns:
                open_body.handler = (handler, ev)  # at the mid-reaction check
            else:
                open_body = _close(path, open_body, ev.line)
                log.reactions.append(Reaction(handler.logical_ns, handler=(handler, ev)))
        else:
            if pending is not None:
                open_body = _body(log, pending, open_body)
                pending = None
            if open_body is None:
                raise LogError(path, ev.line, "[LLM] line without its block")
            open_body.llm = ev
            open_body = None
    if pending is not None:
        _body(log, pending, open_body)
    if not log.reactions:
        raise LogError(path, 0, "no LLMInference blocks (not a log of the coach programs)")
    return log


def _close(path: str, body: Reaction | None, line: int) -> None:
    if body is not None:
        assert body.start is not None
        raise LogError(path, line, f"the block of line {body.start.line} has no [LLM] line")
    return None


def _body(log: Log, block: Block, open_body: Reaction | None) -> Reaction:
    _close(log.path, open_body, block.line)
    r = Reaction(block.logical_ns, start=block)
    log.reactions.append(r)
    return r


def read_driver(path: str, lane: bool) -> list[Action]:
    """The authors' driver file: one action code per line (lane change: ``a,h,s``)."""
    try:
        if os.path.getsize(path) > MAX_DRIVER_BYTES:
            raise LogError(path, 0, f"larger than {MAX_DRIVER_BYTES} bytes")
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise LogError(path, 0, f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise LogError(path, 0, "not UTF-8 text") from None
    actions: list[Action] = []
    for n, raw in enumerate(lines, 1):
        text = raw.strip()
        if not text:
            continue
        try:
            action = tuple(int(x) for x in text.split(","))
        except ValueError:
            raise LogError(path, n, f"not an action code: {text[:40]!r}") from None
        if len(action) != (3 if lane else 1):
            raise LogError(path, n, f"expected {'accel,head,steer' if lane else 'one code'}")
        actions.append(action)
    if not actions:
        raise LogError(path, 0, "no actions")
    return actions


def _encode_script(actions: list[Action]) -> str:
    return " ".join(",".join(str(c) for c in a) for a in actions)


# ------------------------------------------------------------------------ importing


@dataclass
class Comparison:
    """How the replaykit run compares with the log."""

    blocks: int = 0
    worst_distance: float = 0.0
    worst_speed: float = 0.0
    mismatches: list[str] = field(default_factory=list)
    deadlines_logged: int = 0
    deadlines_matched: int = 0
    readings_logged: int = 0
    readings_inferred: int = 0
    readings_raised: int = 0

    @property
    def reproduced(self) -> bool:
        """Every printed value and every [DEADLINE] tag reproduced."""
        return not self.mismatches and self.deadlines_matched == self.deadlines_logged

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "blocks": self.blocks,
            "worst_distance_delta": round(self.worst_distance, 6),
            "worst_speed_delta": round(self.worst_speed, 6),
            "deadlines_logged": self.deadlines_logged,
            "deadlines_matched": self.deadlines_matched,
            "clock_readings_from_log": self.readings_logged,
            "clock_readings_inferred": self.readings_inferred,
            "clock_readings_raised": self.readings_raised,
            "reproduced": self.reproduced,
            "mismatches": self.mismatches,
        }


class _Watch(Observer):
    """What LLMInference saw at each tag, and the tags where its handler spoke."""

    def __init__(self) -> None:
        self.latest: dict[str, Any] = {}
        self.seen: dict[int, tuple[Any, Any]] = {}
        self.spoke: set[int] = set()
        self._in_handler = False

    def reaction_started(self, tag: Tag, reaction: ExecReaction, handler: bool) -> None:
        self._in_handler = handler and reaction.fqn == INFER
        if reaction.fqn == INFER:
            self.seen.setdefault(tag.time, (self.latest.get("s"), self.latest.get("v")))

    def reaction_resumed(self, tag: Tag, reaction: ExecReaction) -> None:
        self._in_handler = False

    def port_set(self, tag: Tag, reaction: ExecReaction, port: Port, value: Any) -> None:
        if port.fqn == DISTANCE_PORT:
            self.latest["s"] = value
        elif port.fqn == SPEED_PORT:
            self.latest["v"] = value
        elif self._in_handler and port.fqn == "main.coach.llm.control":
            self.spoke.add(tag.time)


def build_script(log: Log) -> Any:
    """The journal the log implies: each [LLM] call at its tag, each printed clock."""
    from ..replay.script import Script

    script = Script(name="lf-log")
    for r in log.reactions:
        if r.start is not None:
            script.clock(r.tag_ns, r.start.physical_ns, reason="deadline")
            if r.handler is not None:
                script.clock(r.tag_ns, r.handler[0].physical_ns, reason="check_deadline")
        elif r.handler is not None:
            script.clock(r.tag_ns, r.handler[0].physical_ns, reason="deadline")
        if r.llm is not None:
            text = f"{r.llm.token}|{r.llm.message}"
            reply = Reply(text, latency_ns=r.llm.latency_ns).to_json()
            script.call(LLM_CALL, reply, r.llm.latency_ns, at=r.tag_ns)
    script.perform("driver")
    return script


def import_log(
    log_path: str,
    scenario: str | Scenario,
    driver_path: str,
    out: str,
    *,
    model: str | None = None,
    deadline_ns: int | None = None,
) -> tuple[Comparison, Any]:
    """Import ``log_path`` as a trace at ``out``; compare the run with the log.

    ``driver_path`` is the driver file the logged run read; it becomes the scenario's driver
    profile ``imported`` in the trace's config. ``model`` picks the deadline (default: the
    scenario's); ``deadline_ns`` overrides it.
    """
    from .registration import config

    log = parse_log(log_path)
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    actions = read_driver(driver_path, sc.lane)
    data = sc.model_dump(mode="json")
    data["drivers"] = {
        **data["drivers"],
        "imported": DriverProfile(script=_encode_script(actions)).model_dump(mode="json"),
    }
    sc = parse_scenario(data, "imported scenario")
    cfg = config(sc, "imported", model, deadline_ns)
    script = build_script(log)
    raised = _repair(log, script, cfg)
    watch = _Watch()
    origin = {
        "import": "lf-log",
        "log": os.path.basename(log_path),
        "log_sha256": log.sha256,
        "driver": os.path.basename(driver_path),
    }
    result, source = script.record(PROGRAM_ID, cfg, out, observer=watch, origin=origin)
    comparison = compare(log, watch, len(source.inferred))
    comparison.readings_raised = raised
    return comparison, result


def _repair(log: Log, script: Any, cfg: Mapping[str, Any]) -> int:
    """Where the program would call the LLM at a tag the log shows nothing for, the logged
    run's handler ran there silently: its deadline reading is raised to the next time the
    log prints (the reading lies between the estimate and that time). Returns how many."""
    from ..replay.script import ScriptMismatch

    shown = {r.tag_ns for r in log.reactions}
    printed = sorted((b.logical_ns, b.physical_ns) for r in log.reactions for b in r.blocks)
    raised = 0
    while True:
        try:
            script.run(PROGRAM_ID, cfg)
            return raised
        except ScriptMismatch as e:
            t = e.tag.time if e.tag is not None else None
            later = [p for lt, p in printed if t is not None and lt > t]
            if e.call != LLM_CALL or t is None or t in shown or not later:
                raise
            script.clock(t, later[0], reason="deadline")
            shown.add(t)
            raised += 1


def compare(log: Log, watch: _Watch, inferred: int) -> Comparison:
    """Every block's printed distance and speed, and every [DEADLINE] tag, against the run."""
    c = Comparison(readings_inferred=inferred)
    for r in log.reactions:
        c.readings_logged += len(r.blocks)
        seen = watch.seen.get(r.tag_ns)
        for b in r.blocks:
            c.blocks += 1
            if seen is None:
                c.mismatches.append(f"line {b.line}: LLMInference did not run at {_at(r)}")
                continue
            s, v = seen
            for what, printed, value in (("distance", b.distance, s), ("speed", b.speed, v)):
                got = 0.0 if value is None else float(value)
                delta = abs(float(printed) - got)
                if what == "distance":
                    c.worst_distance = max(c.worst_distance, delta)
                else:
                    c.worst_speed = max(c.worst_speed, delta)
                if f"{got:.2f}" != printed:
                    c.mismatches.append(
                        f"line {b.line}: {what} at {_at(r)} is {got:.2f}, the log says {printed}"
                    )
        if r.handler is not None:
            c.deadlines_logged += 1
            if r.tag_ns in watch.spoke:
                c.deadlines_matched += 1
            else:
                c.mismatches.append(
                    f"line {r.handler[1].line}: [DEADLINE] at {_at(r)}, the handler was silent"
                )
    logged = {r.tag_ns for r in log.reactions if r.handler is not None}
    for t in sorted(watch.spoke - logged):
        c.mismatches.append(f"the handler spoke at {format_time(t)}, the log has no [DEADLINE]")
    return c


def _at(r: Reaction) -> str:
    return format_time(r.tag_ns)


def config_summary(c: Mapping[str, Any]) -> str:
    """One line for people."""
    return (
        f"{c['blocks']} blocks, worst |Δ| distance {c['worst_distance_delta']:.2f} m, "
        f"speed {c['worst_speed_delta']:.2f} m/s; [DEADLINE] {c['deadlines_matched']} of "
        f"{c['deadlines_logged']} at the same tag"
    )
