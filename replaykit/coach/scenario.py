"""Scenarios: everything about a driving-coach run that is data rather than code.

A scenario is a TOML file (``scenarios/stop_sign.toml`` and its siblings) validated into a
:class:`Scenario`: the plant (distance, Δt, initial velocity), the timing of the program
(after-delays, the warning throttle, how long to run), the model-to-deadline table, the
driver profiles as run-length encoded scripts (:mod:`replaykit.coach.rle`), the structured
prompt, the parsing defaults, the fallback policy and the planner's actuation commands as
ordered rule lists (first match wins, evaluated by :mod:`replaykit.coach.fallback`; nothing
is ever evaluated as code), and the safety envelope used to judge a run.

A file may start from another with ``extends = "stop_sign"`` (a built-in name or a path
relative to the file) and override only what differs: tables merge key by key, everything
else (strings, numbers, arrays such as the rule lists, a table with a different ``kind``)
is replaced. That is how a user adds a driver profile or a variant without touching Python.

Any problem is a :class:`ScenarioError` with one line naming the file and the key, e.g.
``scenarios/x.toml: drivers.beginner.script: column 7: expected ...``.
"""

from __future__ import annotations

import string
import tomllib
from collections.abc import Callable, Mapping
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from ..errors import ReplayKitError
from ..reactor.tag import parse_time
from .plant import ACCELERATOR, BRAKE, COMMANDS, HEAD, STEER
from .rle import Action, ScriptSyntaxError, parse_script

#: Scenarios shipped with replaykit, by name.
BUILTIN = ("stop_sign", "speed_change", "lane_change")

#: The control tokens of the coach (REFERENCE.md section 3).
Token = Literal["NONE", "WARNING", "ACTUATE"]

#: How deep ``extends`` chains may go; deeper is almost certainly a mistake.
MAX_EXTENDS = 8

#: Largest scenario file read, bytes (files are user input).
MAX_FILE_BYTES = 1_000_000


class ScenarioError(ReplayKitError):
    """A scenario file is missing, unreadable or invalid; one line naming file and key."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(where + problem)


def _duration(value: Any) -> int:
    """A duration written as ``"500 ms"``/``"1 s"`` (or integer nanoseconds) -> ns."""
    if isinstance(value, bool):
        raise ValueError("a duration must be a string such as '500 ms'")
    if isinstance(value, int):
        ns = value
    elif isinstance(value, str):
        ns = parse_time(value)
    else:
        raise ValueError("a duration must be a string such as '500 ms'")
    if ns < 0:
        raise ValueError("a duration must not be negative")
    return ns


#: Nanoseconds, written in TOML as a string with a unit.
Duration = Annotated[int, BeforeValidator(_duration)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class Bounds(_Model):
    """A condition on one value; every bound given must hold (an unset bound is ignored).

    ``outside = [lo, hi]`` holds when the value is below ``lo`` or above ``hi`` (the
    "v is not between" of the original rules); ``not_equal`` is exact float inequality, as
    the original lane-change rules compare ``v`` with 18.
    """

    above: float | None = None
    at_least: float | None = None
    below: float | None = None
    at_most: float | None = None
    outside: tuple[float, float] | None = None
    not_equal: float | None = None

    @field_validator("outside")
    @classmethod
    def _ordered(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and value[0] > value[1]:
            raise ValueError("outside = [lo, hi] needs lo <= hi")
        return value

    def holds(self, x: float) -> bool:
        """True if ``x`` satisfies every bound."""
        if self.above is not None and not x > self.above:
            return False
        if self.at_least is not None and not x >= self.at_least:
            return False
        if self.below is not None and not x < self.below:
            return False
        if self.at_most is not None and not x <= self.at_most:
            return False
        if self.outside is not None and not (x < self.outside[0] or x > self.outside[1]):
            return False
        return not (self.not_equal is not None and x == self.not_equal)

    def predicate(self) -> Callable[[float], bool]:
        """A function equal to :meth:`holds`, cheaper to call where at most one bound is
        set (every rule of the built-in scenarios): the fallback policy asks per reaction."""
        given = [(name, getattr(self, name)) for name in _BOUNDS if getattr(self, name) is not None]
        if not given:
            return _always
        if len(given) > 1:
            return self.holds
        name, a = given[0]
        if name == "above":
            return lambda x: x > a
        if name == "at_least":
            return lambda x: x >= a
        if name == "below":
            return lambda x: x < a
        if name == "at_most":
            return lambda x: x <= a
        if name == "outside":
            lo, hi = a
            return lambda x: x < lo or x > hi
        return lambda x: x != a  # not_equal (for floats, NaN included, as holds)


#: Every bound of a :class:`Bounds`, in the order :meth:`Bounds.holds` checks them.
_BOUNDS = ("above", "at_least", "below", "at_most", "outside", "not_equal")


def _always(x: float) -> bool:
    return True


_ANY = Bounds()


class FallbackRule(_Model):
    """One row of the fallback policy: if every condition holds, answer (token, message)."""

    token: Token
    message: str = ""
    rd: Bounds = _ANY
    v: Bounds = _ANY
    steer_not: tuple[str, ...] = ()
    head_not: tuple[str, ...] = ()

    @model_validator(mode="after")
    def _message_matches_token(self) -> FallbackRule:
        if self.token == "NONE" and self.message:
            raise ValueError("a NONE rule has an empty message")
        if self.token != "NONE" and not self.message.strip():
            raise ValueError(f"a {self.token} rule needs a message")
        for name in (*self.steer_not, *self.head_not):
            if name not in STEER.values() and name not in HEAD.values():
                raise ValueError(f"unknown steer/head position {name!r}")
        return self


class ActuationRule(_Model):
    """One row of the planner's actuation table: where and when to send which command."""

    command: str
    rd: Bounds = _ANY
    v: Bounds = _ANY
    say: str = ""

    @field_validator("command")
    @classmethod
    def _known(cls, value: str) -> str:
        if value not in COMMANDS:
            raise ValueError(f"unknown command {value!r} (one of {', '.join(COMMANDS)})")
        return value

    @property
    def spoken(self) -> str:
        """What the planner says when it sends this command."""
        return self.say or f"Sent {self.command}"


class Plant(_Model):
    """The physical set-up: distance to the sign, time step and initial velocity."""

    distance: float = Field(gt=0)
    dt: float = Field(gt=0, le=10)
    initial_velocity: float = Field(ge=0)

    @property
    def period(self) -> int:
        """The Driver's timer period, ns (one time step)."""
        return round(self.dt * 1e9)


class Timing(_Model):
    """Logical delays and limits of the program (REFERENCE.md sections 1 and 3)."""

    driver_delay: Duration
    actuation_delay: Duration
    warning_throttle: Duration
    settle: Duration = Field(default=1_000_000_000)
    duration: Duration | None = None


class ModelSpec(_Model):
    """One LLM: its Ollama tag and the deadline measured for it (worst case of 300 calls)."""

    tag: str = Field(min_length=1)
    deadline: Duration


class DriverProfile(_Model):
    """A scripted driver: one action per tick; ``ticks``, if given, is checked."""

    script: str
    ticks: int | None = Field(default=None, ge=1)
    description: str = ""

    @field_validator("script")
    @classmethod
    def _parses(cls, value: str) -> str:
        try:
            parse_script(value)
        except ScriptSyntaxError as e:
            raise ValueError(str(e)) from None
        return value

    @model_validator(mode="after")
    def _count(self) -> DriverProfile:
        if self.ticks is not None and len(self.actions) != self.ticks:
            raise ValueError(f"script has {len(self.actions)} ticks, ticks says {self.ticks}")
        return self

    @cached_property
    def actions(self) -> list[Action]:
        """The expanded script, one tuple per tick."""
        return parse_script(self.script)


USER_FIELDS = frozenset({"rd", "v", "head", "steer"})


class Prompt(_Model):
    """The structured prompt: a system message and a user-message template.

    The template is a :meth:`str.format` string over ``rd``, ``v``, ``head`` and ``steer``
    only, with no attribute or index access (checked at load).
    """

    system: str = Field(min_length=1)
    user: str = Field(min_length=1)
    temperature: float = Field(default=0.0, ge=0)
    num_predict: int = Field(default=30, ge=1, le=4096)

    @field_validator("user")
    @classmethod
    def _safe_template(cls, value: str) -> str:
        try:
            fields = [f for _, f, _, _ in string.Formatter().parse(value) if f is not None]
        except ValueError as e:
            raise ValueError(f"bad template: {e}") from None
        for f in fields:
            if f not in USER_FIELDS:
                raise ValueError(
                    f"template field {{{f}}} is not one of {', '.join(sorted(USER_FIELDS))}"
                )
        return value


class Parsing(_Model):
    """Messages used when the LLM gives a WARNING or ACTUATE token without a usable one."""

    default_warning: str = Field(min_length=1)
    default_actuate: str = Field(min_length=1)


class Planner(_Model):
    """The planner's actuation mode: which tokens it acts on and the command table."""

    actuation_tokens: tuple[Token, ...] = ("ACTUATE",)
    commands: tuple[ActuationRule, ...]


class HalfParabola(_Model):
    """Stop sign: flat until ``knee`` metres left, then scaled by sqrt(rd / knee) to 0."""

    kind: Literal["half_parabola"]
    desired: float
    lower: float
    upper: float
    knee: float = Field(gt=0)


class Smoothstep(_Model):
    """Speed change: the band moves from far to near values between two distances."""

    kind: Literal["smoothstep"]
    far: tuple[float, float]
    near: tuple[float, float]
    start: float
    end: float

    @model_validator(mode="after")
    def _order(self) -> Smoothstep:
        if not self.start > self.end:
            raise ValueError("start must be farther from the sign than end")
        return self


class Band(_Model):
    """Lane change: a constant band."""

    kind: Literal["band"]
    lower: float
    upper: float


Envelope = Annotated[HalfParabola | Smoothstep | Band, Field(discriminator="kind")]


class Scenario(_Model):
    """One scenario, validated. See the module docstring and ``scenarios/*.toml``."""

    name: str = Field(min_length=1)
    kind: Literal["stop", "speed", "lane"]
    description: str = ""
    plant: Plant
    timing: Timing
    default_model: str
    models: dict[str, ModelSpec]
    drivers: dict[str, DriverProfile]
    prompt: Prompt
    parsing: Parsing
    fallback: tuple[FallbackRule, ...]
    planner: Planner
    envelope: Envelope

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.default_model not in self.models:
            raise ValueError(f"default_model {self.default_model!r} is not in [models]")
        if not self.drivers:
            raise ValueError("at least one driver profile is needed")
        for name, profile in self.drivers.items():
            for i, action in enumerate(profile.actions):
                problem = _check_action(self.kind, action)
                if problem:
                    raise _KeyedError(f"drivers.{name}.script", f"tick {i}: {problem}")
        return self

    @property
    def lane(self) -> bool:
        """True for the lane-change scenario, whose car also reports steer and head."""
        return self.kind == "lane"

    def driver(self, name: str) -> DriverProfile:
        """The driver profile ``name``; a ScenarioError lists the known ones."""
        try:
            return self.drivers[name]
        except KeyError:
            known = ", ".join(sorted(self.drivers))
            raise ScenarioError(self.name, "drivers", f"no profile {name!r} ({known})") from None

    def model(self, name: str) -> ModelSpec:
        """The model ``name`` from the deadline table; a ScenarioError lists the known ones."""
        try:
            return self.models[name]
        except KeyError:
            known = ", ".join(sorted(self.models))
            raise ScenarioError(self.name, "models", f"no model {name!r} ({known})") from None

    def timeout(self, driver: str) -> int:
        """When a run with ``driver`` ends, ns: ``timing.duration`` if set, otherwise the
        script's length plus the driver delay plus ``timing.settle``.

        The original LF programs run with ``keepalive`` and no timeout, so they never end
        by themselves: the Driver's timer keeps firing after the script is over. Nothing
        moves after the last scripted action reaches the car, apart from at most a couple of
        200 ms actuation round trips, so the default margin of 1 s covers every run.
        """
        if self.timing.duration is not None:
            return self.timing.duration
        ticks = len(self.driver(driver).actions)
        return ticks * self.plant.period + self.timing.driver_delay + self.timing.settle


class _KeyedError(ValueError):
    """Raised inside validation to blame a specific key rather than the whole model."""

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key}: {problem}")


def _check_action(kind: str, action: Action) -> str:
    if kind == "lane":
        if len(action) != 3:
            return f"lane change needs accel,head,steer triples, got {action}"
        a, h, s = action
        if a not in ACCELERATOR and a not in BRAKE:
            return f"pedal code {a} is not 1-6"
        if h not in HEAD:
            return f"head code {h} is not 7-9"
        if s not in STEER:
            return f"steer code {s} is not 10-14"
        return ""
    if len(action) != 1:
        return f"this scenario takes single pedal codes, got {action}"
    if action[0] not in ACCELERATOR and action[0] not in BRAKE:
        return f"pedal code {action[0]} is not 1-6"
    return ""


# ------------------------------------------------------------------------------ loading


def scenario_dirs() -> list[Path]:
    """Where built-in scenarios are looked up: the repository's ``scenarios/`` folder (a
    source checkout), then the copies shipped inside the package (an installed wheel)."""
    here = Path(__file__).resolve().parent
    return [here.parent.parent / "scenarios", here.parent / "scenarios"]


def _find(name: str) -> Path:
    for d in scenario_dirs():
        candidate = d / f"{name}.toml"
        if candidate.is_file():
            return candidate
    raise ScenarioError(
        name, "", f"no such scenario file or built-in scenario (built-in: {', '.join(BUILTIN)})"
    )


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _read(path: Path, shown: str) -> dict[str, Any]:
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(shown, "", f"file is larger than {MAX_FILE_BYTES} bytes")
        with path.open("rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ScenarioError(shown, "", f"cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(shown, "", f"invalid TOML: {e}") from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        old = out.get(key)
        # A table of another kind (an envelope) replaces the base's instead of merging.
        if (
            isinstance(value, dict)
            and isinstance(old, dict)
            and value.get("kind", old.get("kind")) == old.get("kind")
        ):
            out[key] = _merge(old, value)
        else:
            out[key] = value
    return out


def _resolve(path: Path, chain: list[Path]) -> dict[str, Any]:
    shown = _display(path)
    if len(chain) > MAX_EXTENDS:
        raise ScenarioError(shown, "extends", f"more than {MAX_EXTENDS} levels of extends")
    if path.resolve() in chain:
        raise ScenarioError(shown, "extends", "extends itself (a cycle)")
    data = _read(path, shown)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str) or not parent:
        raise ScenarioError(shown, "extends", "must be a scenario name or a path")
    target = path.parent / parent
    if not (parent.endswith(".toml") and target.is_file()):
        target = _find(parent)
    return _merge(_resolve(target, [*chain, path.resolve()]), data)


def _key(loc: tuple[int | str, ...]) -> str:
    parts = [str(p) for p in loc if not (isinstance(p, str) and p in _UNION_TAGS)]
    return ".".join(parts)


_UNION_TAGS = frozenset({"half_parabola", "smoothstep", "band"})


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate already-loaded TOML data; ``source`` names it in errors."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        err = e.errors(include_url=False)[0]
        ctx = err.get("ctx") or {}
        cause = ctx.get("error")
        if isinstance(cause, _KeyedError):
            raise ScenarioError(source, cause.key, cause.problem) from None
        msg = str(err["msg"])
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        raise ScenarioError(source, _key(tuple(err["loc"])), msg) from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by built-in name (``stop_sign``) or from a TOML file path."""
    if isinstance(name_or_path, Path) or str(name_or_path).endswith(".toml"):
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(str(path), "", "no such file")
    else:
        path = _find(str(name_or_path))
    shown = _display(path)
    return parse_scenario(_resolve(path, []), shown)


def scenario_from_config(raw: Any, source: str = "manifest config") -> Scenario:
    """The scenario a program config names: an embedded table, or a built-in name.

    This is the one way a config (a trace's manifest, a fuzz target, a calibration) becomes
    a :class:`Scenario`; every builder, fill model and plot uses it. A config comes from a
    trace, which is untrusted, so it is never a path: nothing named in a trace is opened.
    """
    if isinstance(raw, Mapping):
        return parse_scenario(dict(raw), source)
    if isinstance(raw, str) and raw in BUILTIN:
        return load_scenario(raw)
    shown = repr(raw) if len(repr(raw)) <= 60 else repr(raw)[:57] + "..."
    raise ScenarioError(
        source,
        "scenario",
        f"{shown} is neither a table nor a built-in scenario ({', '.join(BUILTIN)})",
    )
