"""The paper authors' LF programs beside replaykit's built-in coach, on one journal.

:func:`feed` runs an authors' program on the journal of a recorded built-in coach run:
its driver file is the driver actions that run journaled, its n-th ``ollama.chat`` gets the
n-th LLM reply of that run with its latency (after checking it asks about the same distance
and speed), and the clock is the simulated one both runs share. :func:`series` pulls a
port's values per tag out of a trace.
"""

from __future__ import annotations

import os
import re
from typing import Any

from replaykit.coach.policy import policy_rule
from replaykit.coach.program import PROGRAM_ID
from replaykit.coach.registration import config as coach_config
from replaykit.coach.scenario import load_scenario
from replaykit.journal.boundary import ModelSource
from replaykit.lf.registration import config as lf_config
from replaykit.lf.registration import register_source, registered
from replaykit.lf.world import LiveWorld
from replaykit.llm import make_backend
from replaykit.reactor import Tag
from replaykit.trace.reader import Trace, read_trace
from replaykit.trace.recording import RunResult, record

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "lf", "agentic-driving-coach", "src")
DATA = os.path.normpath(DATA)
#: The path the authors' programs open their driver files under (their machine's).
AUTHORS_DIR = "/home/asurite.ad.asu.edu/dprahlad/agentic-driving-coach/src"

#: scenario -> (program, driver file, model key of the program's deadline, car, road ports)
PROGRAMS = {
    "stop_sign": ("StopSign.lf", "DriverBehaviorStop_beginner.txt", "llama3-8b", "c.v", "en.s"),
    "speed_change": (
        "SpeedChanging.lf",
        "DriverBehaviorSpeed_beginner.txt",
        "llama3-70b",
        "c.v",
        "en.s",
    ),
    "lane_change": (
        "LaneChanging.lf",
        "DriverBehaviorLane_beginner.txt",
        "llama3-70b",
        "c.v",
        "en.s",
    ),
}


def coach_run(scenario: str, path: str, seed: int = 7, latency: str | None = None) -> RunResult:
    """A built-in coach run with the policy backend (beginner driver), recorded to ``path``.

    Its deadline is the one the authors' program has (that of its model); ``latency`` names
    the latency model of the replies (default: that same model's).
    """
    sc = load_scenario(scenario)
    model = PROGRAMS[scenario][2]
    backend = make_backend("policy", rule=policy_rule(sc), latency=latency or model, seed=seed)
    return record(
        PROGRAM_ID,
        coach_config(sc, "beginner", model),
        path,
        live=backend,
        backend=backend.describe(),
    )


def driver_text(trace: Trace) -> str:
    """The driver file the journaled driver actions amount to, one line per tick."""
    lines = []
    for e in trace.entries:
        if getattr(e, "name", None) == "driver":
            action = e.reply
            lines.append(",".join(str(x) for x in action) if len(action) > 1 else str(action[0]))
    return "\n".join(lines) + "\n"


_NUMBERS = re.compile(r"=(-?\d+\.\d\d)m")


def feed(scenario: str, coach: Trace, path: str) -> RunResult:
    """Run the authors' program for ``scenario`` on ``coach``'s journal, recorded to ``path``."""
    program_file = os.path.join(DATA, PROGRAMS[scenario][0])
    spec = register_source(program_file)
    program = registered(spec.id)
    assert program is not None
    replies = [e for e in coach.entries if getattr(e, "name", None) == "llm"]
    text = driver_text(coach)
    asked: list[tuple[Any, Any]] = []

    def answer(key: Any, name: str, request: Any) -> tuple[Any, int]:
        if name == "open":
            assert request["path"].startswith(AUTHORS_DIR), request
            return {"text": text}, 0
        if name == "lf.start_time":
            return 0, 0
        assert name == "ollama.chat", name
        entry = replies[len(asked)]
        asked.append((request, entry))
        values = entry.request["values"]
        user = request["messages"][-1]["content"]
        rd, v = (float(x) for x in re.findall(r"=(-?\d+\.\d\d)", user)[:2])
        assert (rd, v) == (round(values["rd"], 2), round(values["v"], 2)), (user, values)
        return entry.reply, entry.duration_ns

    cfg = lf_config(program, coach.manifest.timeout_ns)
    result = record(
        spec.id, cfg, path, live=LiveWorld(None), source=ModelSource(answer, "coach journal")
    )
    assert len(asked) == len(replies), (len(asked), len(replies))
    return result


def series(trace: Trace, port: str) -> dict[tuple[int, int], Any]:
    """The values a port was set to, by tag (the last write of a tag)."""
    out = {}
    for p in trace.ports:
        if p.record.port == port:
            out[(p.record.time, p.record.microstep)] = p.record.value
    return out


def read(path: str) -> Trace:
    return read_trace(path)


def feed_imported(scenario: str, coach: Trace, path: str) -> RunResult:
    """Run the authors' program on the journal of an imported logged run (``replay import
    lf-log``): the logged clock readings at their tags (the program's other readings are
    inferred from them, as the importer infers the coach's), the logged replies and
    latencies at their tags, the driver file the run read, and the run's deadline (the
    authors changed the program's deadline with the model: a what-if edit here)."""
    from replaykit.lf.interpose import CHAT_CALL, OPEN_CALL
    from replaykit.lf.runtime import START_CALL
    from replaykit.replay.script import Script

    program_file = os.path.join(DATA, PROGRAMS[scenario][0])
    spec = register_source(program_file)
    program = registered(spec.id)
    assert program is not None
    script = Script(name="lf-log")
    script.call(OPEN_CALL, {"text": driver_text(coach)})
    script.call(START_CALL, 0)
    for e in coach.entries:
        if e.kind == "clock":
            script.clock(Tag(e.time, e.microstep), e.value, reason=e.reason)
        elif e.kind == "call" and e.name == "llm":
            script.call(CHAT_CALL, e.reply, e.duration_ns, at=Tag(e.time, e.microstep))
    sc = load_scenario(scenario)
    model = coach.manifest.config["model"]
    deadline = coach.manifest.config.get("deadline_ns") or sc.model(model).deadline
    cfg = {**lf_config(program, coach.manifest.timeout_ns), "deadline_ns": deadline}
    result, _source = script.record(spec.id, cfg, path)
    return result
