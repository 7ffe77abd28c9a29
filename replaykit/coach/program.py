"""The driving-coach program: Driver, Car, Roadway (the paper's Environment) and Coach.

Wired and timed as REFERENCE.md section 1, and as the authors' LF programs run:

- the Driver's timer fires at offset 0 every Δt (100 ms) and emits the next scripted
  action; its outputs reach the car ``after 500 ms`` (human perception to action);
- the Car reacts to accelerator, brake and actuate using the *latest* value of each input,
  present or not (LF inputs keep their last value: ``.value``, never ``is_present``, except
  for the actuation command, which only counts at the tag it arrives);
- the Roadway subtracts the new velocity times Δt from the distance left, clamps at 0
  and latches "passed";
- the Coach runs LLMInference on every new car state; its deadline handler is the fallback
  policy; the modal Planner throttles warnings to one per second of logical time and sends
  an actuation command one coach cycle after an ACTUATE, which reaches the car ``after
  200 ms``.

The LLM is called through the environment's boundary (``self.call``), so a live run records
the reply and its latency, a replay serves them back, and on a simulated clock the latency
advances virtual time exactly as a blocking call makes later tags late in LF.

Use :func:`build_program`; :data:`PROGRAM_ID` names it for trace manifests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import ValidationError
from ..llm.protocol import Backend, ChatRequest, Reply
from ..reactor.reactor import Reactor
from ..reactor.tag import Tag
from .fallback import actuation_command, fallback_policy
from .parsing import parse_reply
from .plant import (
    ACCELERATOR,
    BRAKE,
    DEFAULT_HEAD,
    DEFAULT_STEER,
    HEAD,
    STEER,
    Road,
    acceleration,
    apply_command,
    next_velocity,
)
from .prompt import build_request
from .rle import Action
from .scenario import Scenario, load_scenario

#: Import path of :func:`build_program`, recorded in trace manifests.
PROGRAM_ID = "replaykit.coach.program:build_program"

#: Name of the external call LLMInference makes through the boundary.
LLM_CALL = "llm"
#: Name of the boundary crossing through which the Driver's actions enter the program.
DRIVER_CALL = "driver"
#: How many distinct replies LLMInference keeps parsed (a real model rarely repeats one).
_PARSED_KEPT = 64


class Driver(Reactor):
    """A scripted human driver: one action per timer tick, nothing after the script ends."""

    def __init__(self, name: str, parent: Reactor, script: Sequence[Action], period: int):
        super().__init__(name, parent)
        self.script = list(script)
        self.instr = self.input("instr", type=str)
        self.accelerator = self.output("accelerator", type=str)
        self.brake = self.output("brake", type=str)
        self.steer = self.output("steer", type=str)
        self.head = self.output("head", type=str)
        self.tick = self.timer("tick", offset=0, period=period)
        #: Index of the next scripted action.
        self.index = 0
        # The coach's instruction is a trigger so the topology matches the paper's (the coach
        # speaks to the driver); a scripted driver hears it but does not change its script.
        self.reaction(
            self.drive,
            triggers=[self.tick, self.instr],
            effects=[self.accelerator, self.brake, self.head, self.steer],
        )

    def drive(self) -> None:
        """Emit the next scripted action (on timer ticks only).

        The human is outside the program: each action crosses the journal boundary like an
        LLM reply, so a trace records what the driver did, a replay serves it back, and a
        what-if can change it. Live, the answer is the profile's script.
        """
        if not self.tick.is_present or self.index >= len(self.script):
            return
        scripted = self.script[self.index]
        action = tuple(self.call(DRIVER_CALL, {"tick": self.index}, lambda: (list(scripted), 0)))
        self.index += 1
        pedal = action[0]
        if pedal in ACCELERATOR:
            self.accelerator.set(ACCELERATOR[pedal])
        elif pedal in BRAKE:
            self.brake.set(BRAKE[pedal])
        if len(action) == 3:
            self.head.set(HEAD[action[1]])
            self.steer.set(STEER[action[2]])


class Car(Reactor):
    """The car: velocity from the latest pedal values and any actuation command."""

    def __init__(
        self,
        name: str,
        parent: Reactor,
        initial_velocity: float,
        dt: float,
        reports_pose: bool,
    ) -> None:
        super().__init__(name, parent)
        self.dt = dt
        self.reports_pose = reports_pose
        #: Current velocity, m/s.
        self.v = initial_velocity
        self.accelerator = self.input("accelerator", type=str)
        self.brake = self.input("brake", type=str)
        self.steer = self.input("steer", type=str)
        self.head = self.input("head", type=str)
        self.actuate = self.input("actuate", type=str)
        self.velocity = self.output("velocity", type=float)
        # Named *_pos because the inputs already use steer and head.
        self.steer_pos = self.output("steer_pos", type=str)
        self.head_pos = self.output("head_pos", type=str)
        self.reaction(
            self.update,
            triggers=[self.accelerator, self.brake, self.actuate],
            sources=[self.steer, self.head],
            effects=[self.velocity, self.head_pos, self.steer_pos],
        )

    def update(self) -> None:
        """One plant step at each tag where a pedal value or a command arrives."""
        accelerator = self.accelerator.value
        brake = self.brake.value
        steer = self.steer.value
        if self.actuate.is_present:
            accelerator, brake, steer = apply_command(self.actuate.value, accelerator, brake, steer)
        self.v = next_velocity(self.v, acceleration(accelerator, brake), self.dt)
        self.velocity.set(self.v)
        if self.reports_pose:
            self.head_pos.set(self.head.value)
            self.steer_pos.set(steer)


class Roadway(Reactor):
    """The road: distance left to the sign or manoeuvre point (``displacement``).

    The paper's Environment reactor; renamed so that ``Environment`` means only the
    executor. Its instance keeps the name ``environment``: traces name its ports.
    """

    def __init__(self, name: str, parent: Reactor, distance: float, dt: float) -> None:
        super().__init__(name, parent)
        self.dt = dt
        self.road = Road(distance)
        self.v = self.input("v", type=float)
        self.displacement = self.output("displacement", type=float)
        self.reaction(self.update, triggers=[self.v], effects=[self.displacement])

    def update(self) -> None:
        """Advance by the new velocity."""
        self.displacement.set(self.road.advance(float(self.v.value), self.dt))


class LLMInference(Reactor):
    """Asks the LLM for a control token and an instruction; falls back when late.

    The reaction's deadline handler (:meth:`fallback`) runs instead of the body when the
    reaction starts late, and also mid-body when the LLM call itself overran
    (:meth:`~replaykit.reactor.Reactor.check_deadline`); in that case the body goes on and its
    outputs overwrite the handler's at the same tag.

    A reply with ``error`` set (refused connection, timeout, server error) is no usable
    reply: the body treats it as a missed reply and runs the deadline handler's fallback
    (which stays silent if it would repeat itself). ``latency`` (ns) reports each call's
    latency, as the original programs print it: the duration the journal boundary accounted
    for (measured live, recorded in the journal, edited by a what-if).
    """

    def __init__(
        self,
        name: str,
        parent: Reactor,
        scenario: Scenario,
        backend: Backend | None,
        model: str,
        deadline: int,
    ) -> None:
        super().__init__(name, parent)
        self.scenario = scenario
        self.backend = backend
        self.model = model
        self.s = self.input("s", type=float)
        self.v = self.input("v", type=float)
        self.st = self.input("st", type=str)
        self.h = self.input("h", type=str)
        self.control = self.output("control", type=str)
        self.instruction = self.output("instruction", type=str)
        self.latency = self.output("latency", type=int)
        #: What the handler emitted last; it stays silent rather than repeat it.
        self.last_fallback: tuple[str, str] = ("", "")
        #: (tag, error) of every call whose reply was an error (the run summary counts them).
        self.failed: list[tuple[Tag, str]] = []
        # Replies parsed so far (see _parse).
        self._parsed: dict[str, tuple[str, str]] = {}
        self.reaction(
            self.infer,
            triggers=[self.s, self.v, self.st, self.h],
            effects=[self.control, self.instruction, self.latency],
            deadline=deadline,
            handler=self.fallback,
        )

    def _inputs(self) -> tuple[float, float, str, str]:
        # Inputs keep their last value; before the first, the original programs assume 0 and
        # a centred head and wheel.
        s, v = self.s.value, self.v.value
        h, st = self.h.value, self.st.value
        return (
            0.0 if s is None else float(s),
            0.0 if v is None else float(v),
            DEFAULT_HEAD if h is None else str(h),
            DEFAULT_STEER if st is None else str(st),
        )

    def infer(self) -> None:
        """Build the prompt, call the LLM (blocking), check the deadline, emit the reply."""
        rd, v, head, steer = self._inputs()
        if rd <= 0.0:
            self.control.set("NONE")
            self.instruction.set("")
            return
        request = build_request(self.scenario, self.model, rd, v, head, steer)
        answer, duration = self.timed_call(LLM_CALL, request.to_json(), self._perform(request))
        reply = Reply.from_json(answer)
        # The duration the boundary accounted for (and a what-if may have edited), not the
        # reply's own field: one latency per call, everywhere.
        self.latency.set(duration)
        missed = self.check_deadline()
        if reply.error is not None:
            self.failed.append((self.tag, reply.error))
            if not missed:
                # A failed call is a missed reply: the safe rules answer instead.
                self.fallback()
            return
        token, message = self._parse(reply.text)
        self.control.set(token)
        self.instruction.set(message)

    def _parse(self, text: str) -> tuple[str, str]:
        # parse_reply is a function of the text alone, and a model repeats itself: the
        # policy backend has a handful of answers a run.
        parsed = self._parsed.get(text)
        if parsed is None:
            parsed = parse_reply(text, self.scenario.parsing)
            if len(self._parsed) < _PARSED_KEPT:
                self._parsed[text] = parsed
        return parsed

    def _perform(self, request: ChatRequest) -> Any:
        backend = self.backend

        def perform() -> tuple[Any, int]:
            # The reply crosses the boundary as JSON: that is what a journal records and
            # what a replay serves back.
            if backend is None:
                raise ValidationError("the coach was built without a backend (replay only)")
            reply = backend.complete(request)
            return reply.to_json(), reply.latency_ns

        return perform

    def fallback(self) -> None:
        """Deadline handler: the scenario's fallback policy, silent if it would repeat.

        The original handler writes to an undeclared ``ctrl`` port (a bug that would raise
        in the authors' programs); this writes ``control``, the intended port.
        """
        rd, v, head, steer = self._inputs()
        answer = fallback_policy(self.scenario.fallback, rd, v, steer=steer, head=head)
        if answer == self.last_fallback:
            return
        self.last_fallback = answer
        self.control.set(answer[0])
        self.instruction.set(answer[1])


class Planner(Reactor):
    """A modal reactor deciding what to say and when to take over.

    ``monitoring`` (initial): an ACTUATE (with distance left) is spoken if new and switches
    to ``actuation``; a WARNING is spoken if new and at least ``warning_throttle`` of
    logical time has passed since the last warning, then switches to ``warning``.
    ``warning``: ACTUATE as above, NONE back to ``monitoring``, WARNING throttled again.
    ``actuation``: at the next coach cycle, if the latest token is still one the scenario
    acts on and distance is left, send the first matching command of the scenario's table
    and say so; in every case return to ``monitoring``.

    Transitions take effect after the tag (LF semantics), which is why the actuation
    happens one coach cycle after the ACTUATE token.
    """

    def __init__(self, name: str, parent: Reactor, scenario: Scenario) -> None:
        super().__init__(name, parent)
        self.scenario = scenario
        self.throttle = scenario.timing.warning_throttle
        self.ctrl = self.input("ctrl", type=str)
        self.instr = self.input("instr", type=str)
        self.s = self.input("s", type=float)
        self.v = self.input("v", type=float)
        self.act = self.output("act", type=str)
        self.planned_instr = self.output("planned_instr", type=str)
        #: Logical time of the last warning (ns); far in the past initially, as the original.
        self.last_warn_ns = -1_000_000_000_000
        #: The last instruction spoken, so the same text is never repeated back to back.
        self.last_printed = ""
        self.monitoring = self.mode("monitoring", initial=True)
        self.warning = self.mode("warning")
        self.actuation = self.mode("actuation")
        triggers = [self.ctrl, self.instr, self.s, self.v]
        with self.monitoring:
            self.reaction(
                self.on_monitoring,
                triggers=triggers,
                effects=[self.warning, self.actuation, self.planned_instr],
            )
        with self.warning:
            self.reaction(
                self.on_warning,
                triggers=triggers,
                effects=[self.monitoring, self.actuation, self.planned_instr],
            )
        with self.actuation:
            self.reaction(
                self.on_actuation,
                triggers=[self.ctrl, self.s, self.v],
                effects=[self.act, self.monitoring, self.planned_instr],
            )

    def _read(self) -> tuple[str, str, float, float]:
        ctrl, instr, s, v = self.ctrl.value, self.instr.value, self.s.value, self.v.value
        return (
            str(ctrl or "NONE").strip(),
            str(instr or "").strip(),
            0.0 if s is None else float(s),
            0.0 if v is None else float(v),
        )

    def _speak_if_new(self, token: str, text: str) -> None:
        if text and text != self.last_printed:
            self.planned_instr.set(f"[VERBAL] {token} | {text}")
            self.last_printed = text

    def _warn(self, token: str, text: str) -> None:
        now = self.logical_time()
        if now - self.last_warn_ns >= self.throttle:
            self._speak_if_new(token, text)
            # The time is noted even when the text was not new, as the original does.
            self.last_warn_ns = now

    def on_monitoring(self) -> None:
        """Mode ``monitoring``."""
        token, text, rd, _ = self._read()
        if token == "ACTUATE" and rd > 0.0:
            self._speak_if_new(token, text)
            self.set_mode(self.actuation)
            return
        if token == "WARNING":
            self._warn(token, text)
            self.set_mode(self.warning)

    def on_warning(self) -> None:
        """Mode ``warning``."""
        token, text, rd, _ = self._read()
        if token == "ACTUATE" and rd > 0.0:
            self._speak_if_new(token, text)
            self.set_mode(self.actuation)
            return
        if token == "NONE":
            self.set_mode(self.monitoring)
            return
        if token == "WARNING":
            self._warn(token, text)

    def on_actuation(self) -> None:
        """Mode ``actuation``: one coach cycle after the ACTUATE that entered it."""
        token, _, rd, v = self._read()
        planner = self.scenario.planner
        if token in planner.actuation_tokens and rd > 0.0:
            # Where no command applies nothing is sent or said (the original speed-change
            # program announces "no action"; the lane-change one says it sent emergency
            # braking although it steers): the intended rule is to report what was sent.
            rule = actuation_command(planner.commands, rd, v)
            if rule is not None:
                self.act.set(rule.command)
                self.planned_instr.set(f"[VERBAL] {token} | {rule.spoken}")
        self.set_mode(self.monitoring)


class Coach(Reactor):
    """The agentic coach: LLMInference feeding the Planner."""

    def __init__(
        self,
        name: str,
        parent: Reactor,
        scenario: Scenario,
        backend: Backend | None,
        model: str,
        deadline: int,
    ) -> None:
        super().__init__(name, parent)
        self.s = self.input("s", type=float)
        self.v = self.input("v", type=float)
        self.st = self.input("st", type=str)
        self.h = self.input("h", type=str)
        self.act = self.output("act", type=str)
        self.instr = self.output("instr", type=str)
        self.llm = LLMInference("llm", self, scenario, backend, model, deadline)
        self.planner = Planner("planner", self, scenario)
        self.connect(self.s, self.llm.s)
        self.connect(self.v, self.llm.v)
        self.connect(self.st, self.llm.st)
        self.connect(self.h, self.llm.h)
        self.connect(self.llm.control, self.planner.ctrl)
        self.connect(self.llm.instruction, self.planner.instr)
        self.connect(self.s, self.planner.s)
        self.connect(self.v, self.planner.v)
        self.connect(self.planner.act, self.act)
        self.connect(self.planner.planned_instr, self.instr)


class CoachProgram(Reactor):
    """The top-level reactor ``main``, with the run's parameters for callers to read."""

    def __init__(
        self,
        scenario: Scenario,
        driver: str,
        backend: Backend | None,
        model: str,
        model_tag: str,
        deadline: int,
    ) -> None:
        super().__init__("main")
        self.scenario = scenario
        self.driver_name = driver
        self.model = model
        self.deadline = deadline
        #: When the run should end, ns (pass it as the environment's ``timeout``).
        self.timeout = scenario.timeout(driver)
        plant, timing = scenario.plant, scenario.timing
        profile = scenario.driver(driver)
        self.driver = Driver("driver", self, profile.actions, plant.period)
        self.car = Car("car", self, plant.initial_velocity, plant.dt, scenario.lane)
        self.environment = Roadway("environment", self, plant.distance, plant.dt)
        self.coach = Coach("coach", self, scenario, backend, model_tag, deadline)
        d, c, e, k = self.driver, self.car, self.environment, self.coach
        self.connect(d.accelerator, c.accelerator, after=timing.driver_delay)
        self.connect(d.brake, c.brake, after=timing.driver_delay)
        self.connect(d.steer, c.steer, after=timing.driver_delay)
        self.connect(d.head, c.head, after=timing.driver_delay)
        self.connect(c.velocity, e.v)
        self.connect(c.velocity, k.v)
        self.connect(c.steer_pos, k.st)
        self.connect(c.head_pos, k.h)
        self.connect(e.displacement, k.s)
        self.connect(k.act, c.actuate, after=timing.actuation_delay)
        self.connect(k.instr, d.instr)


def build_program(
    scenario: Scenario | str,
    driver: str,
    backend: Backend | None,
    deadline_ns: int | None = None,
    model: str | None = None,
) -> CoachProgram:
    """Build the coach program for ``scenario`` (a Scenario, a built-in name or a path).

    ``driver`` names a profile of the scenario. ``model`` is a key of its deadline table
    (default: the scenario's ``default_model``); its Ollama tag goes into every request and
    its deadline is LLMInference's, unless ``deadline_ns`` overrides it (then ``model`` may
    also be a tag the table does not know). ``backend`` may be None only for a replay,
    whose boundary answers every call from the journal. Run it with
    ``Environment(program, timeout=program.timeout, ...)``.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    name = model or sc.default_model
    if name in sc.models:
        spec = sc.model(name)
        tag, deadline = spec.tag, spec.deadline
    elif deadline_ns is not None:
        tag, deadline = name, deadline_ns
    else:
        sc.model(name)  # raises, listing the known models
        raise AssertionError("unreachable")
    if deadline_ns is not None:
        if deadline_ns < 0:
            raise ValidationError(f"deadline_ns must not be negative, got {deadline_ns}")
        deadline = deadline_ns
    sc.driver(driver)
    return CoachProgram(sc, driver, backend, name, tag, deadline)
