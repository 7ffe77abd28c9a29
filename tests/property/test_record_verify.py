"""Record, then verify: bit-identical for generated programs, journals and timed programs."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replaykit.programs import Built, ProgramSpec, register
from replaykit.reactor import Reactor, msec
from replaykit.replay.verify import verify
from replaykit.trace.recording import record

from .test_determinism import TIMEOUT, ReactorSpec, build, programs

SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# Generated programs are registered under a key: the trace's config names the key, and the
# builder (allow-listed in this test process only) looks the specification up.
_SPECS: dict[str, ReactorSpec] = {}


def _build_generated(config: Mapping[str, Any], live: Any) -> Built:
    return Built(build(_SPECS[str(config["key"])]), timeout=TIMEOUT)


register(ProgramSpec("tests.generated", _build_generated, ("tests.property.test_determinism",)))


def _roundtrip(program: str, config: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = str(Path(d) / "t.mcap")
        result = record(program, config, path)
        report = verify(path)
        assert report.identical, report.divergence
        assert report.final_digest == result.summary.final_digest
        assert report.tags == result.summary.tags


@SETTINGS
@given(programs())
def test_generated_programs_record_and_verify(spec: ReactorSpec) -> None:
    key = str(len(_SPECS))
    _SPECS[key] = spec
    _roundtrip("tests.generated", {"key": key})


@SETTINGS
@given(
    ticks=st.integers(1, 40),
    deadline=st.integers(1, 400),
    seed=st.integers(0, 2**32),
    median=st.floats(1.0, 400.0),
)
def test_generated_journals_record_and_verify(
    ticks: int, deadline: int, seed: int, median: float
) -> None:
    _roundtrip(
        "replaykit.examples.oracle",
        {"ticks": ticks, "deadline_ms": deadline, "seed": seed, "median_ms": median},
    )


# ---------------------------------------------- timed programs from the semantics suite


class _Cascade(Reactor):
    """DeadlineHandledAbove-like: a slow body (modelled duration) makes later tags late."""

    def __init__(self) -> None:
        super().__init__("main")
        self.t = self.timer("t", 0, msec(100))
        self.out = self.output("out")
        self.n = 0
        self.reaction(
            self.body, triggers=[self.t], effects=[self.out], deadline=msec(50), handler=self.late
        )

    def body(self) -> None:
        self.n += 1
        self.elapse(msec(230) if self.n % 4 == 1 else msec(10))
        self.out.set(("body", self.n, self.check_deadline()))
        if self.n == 12:
            self.request_stop()

    def late(self) -> None:
        self.out.set(("handler", self.n))


class _Physical(Reactor):
    """A physical action tagged from the (simulated) clock, plus random draws and reads."""

    def __init__(self) -> None:
        super().__init__("main")
        self.t = self.timer("t", 0, msec(70))
        self.p = self.physical_action("p", min_delay=msec(5))
        self.out = self.output("out")
        self.n = 0
        self.reaction(self.tick, triggers=[self.t], effects=[self.p, self.out])
        self.reaction(self.sensed, triggers=[self.p], effects=[self.out])

    def tick(self) -> None:
        self.n += 1
        self.elapse(round(self.random("jitter") * msec(30)))
        self.p.schedule(0, self.n)
        self.out.set(("tick", self.n, self.physical_time()))
        if self.n == 9:
            self.request_stop()

    def sensed(self) -> None:
        self.out.set(("sensed", self.p.value, self.lag()))


class _Wire(Reactor):
    """A physical connection (LF ``~>``): its receiving tags are clock readings, journaled."""

    def __init__(self) -> None:
        super().__init__("main")
        self.t = self.timer("t", 0, msec(40))
        self.out = self.output("out")
        self.inp = self.input("inp")
        self.sender = _Sender("sender", self)
        self.n = 0
        self.connect(self.sender.out, self.sender.inp, physical=True, after=msec(3))
        self.reaction(self.tick, triggers=[self.t], effects=[self.sender.inp2])
        self.reaction(self.seen, triggers=[self.sender.got], effects=[self.out])

    def tick(self) -> None:
        self.n += 1
        self.sender.inp2.set(self.n)
        if self.n == 8:
            self.request_stop()

    def seen(self) -> None:
        self.out.set(("seen", self.sender.got.value, self.tag.time))


class _Sender(Reactor):
    def __init__(self, name: str, parent: Reactor) -> None:
        super().__init__(name, parent)
        self.inp = self.input("inp")
        self.inp2 = self.input("inp2")
        self.out = self.output("out")
        self.got = self.output("got")
        self.reaction(self.send, triggers=[self.inp2], effects=[self.out])
        self.reaction(self.arrived, triggers=[self.inp], effects=[self.got])

    def send(self) -> None:
        self.elapse(round(self.random("jitter") * msec(20)))
        self.out.set(("sent", self.inp2.value))

    def arrived(self) -> None:
        self.got.set(("arrived", self.inp.value, self.lag()))


_TIMED: dict[str, Callable[[], Reactor]] = {
    "cascade": _Cascade,
    "physical": _Physical,
    "wire": _Wire,
}
register(
    ProgramSpec(
        "tests.timed",
        lambda c, live: Built(_TIMED[str(c["name"])]()),
        ("tests.property.test_record_verify",),
    )
)


def test_timed_programs_record_and_verify() -> None:
    for name in _TIMED:
        _roundtrip("tests.timed", {"name": name})
