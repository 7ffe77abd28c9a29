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
replaykit run with the log: every printed distance, speed (and lane-change head and steer),
every call and every ``[DEADLINE]`` at its tag. :func:`simulate` runs the coach on the
logged latencies alone instead, with the clock model (a per-call constant added), which is
how ``tools/clock_constant.py`` shows that no constant reproduces every run.

The readings the log does not print (a start whose handler ran silently, a mid-reaction
check that found no miss) are inferred as the last reading plus the latency since. Where
that estimate lets a body run at a tag at which the log shows none, the log's evidence
wins: the handler ran there silently, so the reading was later, and it is raised to the
next time the log prints (:func:`_repair`). No fitted constant is involved.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..coach.plant import DEFAULT_HEAD, DEFAULT_STEER
from ..coach.program import DRIVER_CALL, LLM_CALL, PROGRAM_ID
from ..coach.registration import config
from ..coach.rle import Action
from ..coach.scenario import DriverProfile, Scenario, load_scenario, parse_scenario
from ..errors import ReplayKitError
from ..llm.protocol import Reply
from ..reactor import Observer, Port, Tag
from ..reactor import Reaction as ExecReaction
from ..reactor.tag import MSEC, format_time
from ..replay.script import Script, ScriptedSource, ScriptMismatch
from ..trace.recording import RunResult

#: Largest log the importer reads (the authors' logs are 5-23 kB).
MAX_LOG_BYTES = 16 * 1024 * 1024
#: Largest driver file (one action per line).
MAX_DRIVER_BYTES = 1024 * 1024
#: The reaction whose deadline checks the log's physical times are.
INFER = "main.coach.llm.infer"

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
            missing = [k for k in ("Relative DISTANCE", "speed") if k not in fields] + [
                k for k in ("logical", "physical") if k not in times
            ]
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

    def start_body(block: Block) -> Reaction:
        _no_open_body(path, open_body, block.line)
        r = Reaction(block.logical_ns, start=block)
        log.reactions.append(r)
        return r

    for ev in _events(path, text.splitlines()):
        if isinstance(ev, Block):
            if pending is not None:
                open_body = start_body(pending)
            pending = ev
        elif isinstance(ev, Fallback):
            if pending is None:
                raise LogError(path, ev.line, "[DEADLINE] line without its block")
            handler, pending = pending, None
            if open_body is not None and open_body.tag_ns == handler.logical_ns:
                open_body.handler = (handler, ev)  # at the mid-reaction check
            else:  # instead of the body
                _no_open_body(path, open_body, ev.line)
                open_body = None
                log.reactions.append(Reaction(handler.logical_ns, handler=(handler, ev)))
        else:
            if pending is not None:
                open_body, pending = start_body(pending), None
            if open_body is None:
                raise LogError(path, ev.line, "[LLM] line without its block")
            open_body.llm, open_body = ev, None
    if pending is not None:
        start_body(pending)  # the log ends during this body's call
    if not log.reactions:
        raise LogError(path, 0, "no LLMInference blocks (not a log of the coach programs)")
    return log


def _no_open_body(path: str, body: Reaction | None, line: int) -> None:
    if body is not None:
        assert body.start is not None
        raise LogError(path, line, f"the block of line {body.start.line} has no [LLM] line")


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
    """How a replaykit run of the coach compares with a log.

    Distances and speeds are compared at the printed precision (two decimals), so a
    reproduced value has ``|Δ|`` 0.00. ``calls_matched`` counts the logged ``[LLM]`` calls
    that the run made at the same tag.
    """

    blocks: int = 0
    worst_distance: float = 0.0
    worst_speed: float = 0.0
    calls_logged: int = 0
    calls_matched: int = 0
    deadlines_logged: int = 0
    deadlines_matched: int = 0
    readings_logged: int = 0
    readings_inferred: int = 0
    readings_raised: int = 0
    mismatches: list[str] = field(default_factory=list)

    @property
    def reproduced(self) -> bool:
        """Every printed value, every call and every [DEADLINE] tag reproduced."""
        return not self.mismatches

    def line(self) -> str:
        """One line for people."""
        return (
            f"{self.blocks} blocks compared, worst |Δ| distance {self.worst_distance:.2f} m, "
            f"speed {self.worst_speed:.2f} m/s; [LLM] {self.calls_matched} of "
            f"{self.calls_logged} and [DEADLINE] {self.deadlines_matched} of "
            f"{self.deadlines_logged} at the same tag; clock readings {self.readings_logged} "
            f"from the log, {self.readings_inferred + self.readings_raised} inferred"
        )

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "blocks": self.blocks,
            "worst_distance_delta": round(self.worst_distance, 2),
            "worst_speed_delta": round(self.worst_speed, 2),
            "calls_logged": self.calls_logged,
            "calls_matched": self.calls_matched,
            "deadlines_logged": self.deadlines_logged,
            "deadlines_matched": self.deadlines_matched,
            "clock_readings_from_log": self.readings_logged,
            "clock_readings_inferred": self.readings_inferred,
            "clock_readings_raised": self.readings_raised,
            "reproduced": self.reproduced,
            "mismatches": self.mismatches,
        }


class LogMismatch(ReplayKitError):
    """The program cannot follow the log (wrong scenario, driver or model?)."""

    exit_code = 1


class _Watch(Observer):
    """What LLMInference saw at each tag, and the tags where its handler spoke."""

    def __init__(self) -> None:
        self.latest: dict[str, Any] = {}
        self.seen: dict[int, dict[str, Any]] = {}
        self.spoke: set[int] = set()
        self._in_handler = False

    def reaction_started(self, tag: Tag, reaction: ExecReaction, handler: bool) -> None:
        self._in_handler = handler and reaction.fqn == INFER
        if reaction.fqn == INFER:
            self.seen.setdefault(tag.time, dict(self.latest))

    def reaction_resumed(self, tag: Tag, reaction: ExecReaction) -> None:
        self._in_handler = False

    def port_set(self, tag: Tag, reaction: ExecReaction, port: Port, value: Any) -> None:
        name = _WATCHED.get(port.fqn)
        if name is not None:
            self.latest[name] = value
        elif self._in_handler and port.fqn == CONTROL_PORT:
            self.spoke.add(tag.time)


#: The ports whose latest values LLMInference reads, by the name the log prints them under.
_WATCHED = {
    "main.environment.displacement": "distance",
    "main.car.velocity": "speed",
    "main.car.head_pos": "head",
    "main.car.steer_pos": "steer",
}
CONTROL_PORT = "main.coach.llm.control"


def build_script(log: Log) -> Script:
    """The journal the log implies: each [LLM] call at its tag with its reply and latency,
    each printed physical time as the reading of the deadline check it belongs to."""
    script = Script(name="lf-log")
    for r in log.reactions:
        if r.start is not None:
            script.clock(r.tag_ns, r.start.physical_ns, reason="deadline")
            if r.handler is not None:
                script.clock(r.tag_ns, r.handler[0].physical_ns, reason="check_deadline")
        elif r.handler is not None:
            script.clock(r.tag_ns, r.handler[0].physical_ns, reason="deadline")
        if r.llm is not None:
            script.call(LLM_CALL, _reply(r.llm), r.llm.latency_ns, at=r.tag_ns)
    # The driver's actions are the profile's, which the program performs itself.
    return script.perform(DRIVER_CALL)


def _reply(llm: LLMLine, overhead_ns: int = 0) -> dict[str, Any]:
    text = f"{llm.token}|{llm.message}"
    return Reply(text, latency_ns=llm.latency_ns + overhead_ns).to_json()


def run_config(
    scenario: str | Scenario,
    driver: str,
    model: str | None = None,
    deadline_ns: int | None = None,
) -> dict[str, Any]:
    """The coach's config for a logged run: ``driver`` is the driver file the run read
    (it becomes the scenario's profile ``imported``) or the name of one of its profiles."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    profile = driver
    if os.path.exists(driver) or driver not in sc.drivers:
        actions = read_driver(driver, sc.lane)
        data = sc.model_dump(mode="json")
        data["drivers"] = {
            **data["drivers"],
            "imported": DriverProfile(script=_encode_script(actions)).model_dump(mode="json"),
        }
        sc, profile = parse_scenario(data, "imported scenario"), "imported"
    return config(sc, profile, model, deadline_ns)


def import_log(
    log_path: str,
    scenario: str | Scenario,
    driver: str,
    out: str,
    *,
    model: str | None = None,
    deadline_ns: int | None = None,
) -> tuple[Comparison, RunResult]:
    """Import ``log_path`` as a trace at ``out`` and compare the run with the log.

    See :func:`run_config` for ``driver``; ``model`` picks the deadline (default: the
    scenario's), ``deadline_ns`` overrides it. Nothing is written if the program cannot
    follow the log at all (:class:`LogMismatch`).
    """
    log = parse_log(log_path)
    cfg = run_config(scenario, driver, model, deadline_ns)
    script = build_script(log)
    raised = _repair(log, script, cfg)
    watch = _Watch()
    origin = {
        "import": "lf-log",
        "log": os.path.basename(log_path),
        "log_sha256": log.sha256,
        "driver": os.path.basename(driver),
    }
    result, source = script.record(PROGRAM_ID, cfg, out, observer=watch, origin=origin)
    c = compare(log, watch, _asked(source))
    c.readings_inferred, c.readings_raised = len(source.inferred), raised
    return c, result


def simulate(log: Log, cfg: Mapping[str, Any], overhead_ns: int) -> Comparison:
    """The coach on the log's latencies alone, each plus ``overhead_ns``, every clock
    reading simulated (no reading from the log): the clock model that charges time only
    to calls, compared with the log. Replies are served in order."""
    script = Script(name="lf-log latencies").perform(DRIVER_CALL)
    for r in log.reactions:
        if r.llm is not None:
            d = r.llm.latency_ns + overhead_ns
            script.call(LLM_CALL, _reply(r.llm, overhead_ns), d)
    script.otherwise(LLM_CALL, Reply("NONE|").to_json(), 0)
    watch = _Watch()
    _, source = script.run(PROGRAM_ID, cfg, observer=watch)
    c = compare(log, watch, _asked(source))
    c.readings_inferred = len(source.inferred)
    return c


def _asked(source: ScriptedSource) -> list[int]:
    return [key[0] for key, name, _ in source.asked if name == LLM_CALL]


def _repair(log: Log, script: Script, cfg: Mapping[str, Any]) -> int:
    """Raise the readings the estimate gets wrong, from what the log shows; return how many.

    Where the program calls the LLM at a tag at which the log shows nothing, the logged
    run's handler ran there, silently, instead of the body: the reading was later than the
    estimate (the runtime's own work between calls is not in the latencies). It lies
    between the estimate and the next time the log prints, and is raised to the latter.
    """
    shown = {r.tag_ns for r in log.reactions}
    printed = sorted((b.logical_ns, b.physical_ns) for r in log.reactions for b in r.blocks)
    raised = 0
    while True:
        try:
            script.run(PROGRAM_ID, cfg)
            return raised
        except ScriptMismatch as e:
            t = e.tag.time if e.tag is not None else -1
            later = [p for lt, p in printed if lt > t]
            if e.call != LLM_CALL or t < 0 or t in shown or not later:
                raise LogMismatch(
                    f"{log.path}: the program cannot follow the log (wrong scenario, driver "
                    f"or model?): {e}"
                ) from None
            script.clock(t, later[0], reason="deadline")
            shown.add(t)
            raised += 1


def compare(log: Log, watch: _Watch, asked: list[int]) -> Comparison:
    """Every block's printed values, every [LLM] tag and every [DEADLINE] tag, against the
    run; ``asked`` lists the tags (ns) at which the run called the LLM, in order."""
    c = Comparison()
    for r in log.reactions:
        c.readings_logged += len(r.blocks)
        seen = watch.seen.get(r.tag_ns)
        for b in r.blocks:
            c.blocks += 1
            if seen is None:
                c.mismatches.append(f"line {b.line}: LLMInference did not run at {_at(r)}")
                continue
            for what, printed in (("distance", b.distance), ("speed", b.speed)):
                value = seen.get(what)
                got = f"{0.0 if value is None else float(value):.2f}"
                delta = abs(float(printed) - float(got))
                if what == "distance":
                    c.worst_distance = max(c.worst_distance, delta)
                else:
                    c.worst_speed = max(c.worst_speed, delta)
                if got != printed:
                    c.mismatches.append(
                        f"line {b.line}: {what} at {_at(r)} is {got}, the log says {printed}"
                    )
            for what, shown, default in (
                ("head", b.head, DEFAULT_HEAD),
                ("steer", b.steer, DEFAULT_STEER),
            ):
                pose = str(seen.get(what) or default)
                if shown is not None and pose != shown:
                    c.mismatches.append(
                        f"line {b.line}: {what} at {_at(r)} is {pose}, the log says {shown}"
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
    calls = [r for r in log.reactions if r.llm is not None]
    c.calls_logged = len(calls)
    c.calls_matched = sum(1 for r, t in zip(calls, asked) if r.tag_ns == t)
    if c.calls_matched != c.calls_logged or len(asked) != len(calls):
        first = next((r for r, t in zip(calls, asked) if r.tag_ns != t), None)
        where = f" (first: line {first.llm.line})" if first and first.llm else ""
        c.mismatches.append(
            f"{len(asked)} LLM calls, {c.calls_matched} of the log's {len(calls)} at the "
            f"logged tag{where}"
        )
    return c


def _at(r: Reaction) -> str:
    return format_time(r.tag_ns)
