"""The determinism guard: a reaction that reads the world behind the journal is named.

A small allow-listed program (registered here) has one reactor ``main.x`` whose reaction
``react`` runs every 100 ms and, at tag (200 ms, 0), performs the leak its config names.
The value read is thrown away, so the outputs do not depend on it: recording works, and a
replay without the guard is even bit-identical, which is exactly why the guard is needed.
"""

from __future__ import annotations

import datetime
import logging
import os
import random
import secrets
import socket
import threading
import time
from collections.abc import Callable, Mapping
from datetime import datetime as imported_datetime
from pathlib import Path
from time import time as imported_time
from typing import Any

import pytest

from replaykit import programs
from replaykit.cli.main import main as cli
from replaykit.coach import PROGRAM_ID as COACH
from replaykit.coach import load_scenario
from replaykit.coach.policy import policy_rule
from replaykit.coach.registration import config as coach_config
from replaykit.journal.guard import DeterminismGuard, DeterminismLeak
from replaykit.llm import LatencyModel, OllamaBackend, PolicyBackend
from replaykit.programs import Built, ProgramSpec
from replaykit.reactor import Environment, Reactor, Tag, msec
from replaykit.replay.verify import verify
from replaykit.testing.ollama_server import OllamaServer
from replaykit.trace.recording import record

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = sorted((ROOT / "traces").glob("*.mcap"))
LEAKY = "tests.reliability.leaky"
#: The real objects, kept in a dict: the guard rebinds module globals, not dict values.
REAL: dict[str, Any] = {"time": time.time, "datetime": datetime.datetime}


def _socket() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM):
        pass


def _swallowed() -> None:
    try:
        time.time()
    except Exception:
        pass  # a reaction that hides the leak does not hide it from the guard


def _connect() -> None:
    try:
        socket.create_connection(("127.0.0.1", 9), timeout=0.1).close()
    except OSError:
        pass  # nothing listens on the discard port: the attempt is the leak


def _logs() -> None:
    logging.getLogger("tests.reliability.leaky").error("logging stamps its record: allowed")


def _thread() -> None:
    # Only the reaction thread is guarded: another thread may read the clock.
    worker = threading.Thread(target=time.time)
    worker.start()
    worker.join()


#: leak name -> (what the reaction does, kind, function named in the report)
LEAKS: dict[str, tuple[Callable[[], Any], str, str]] = {
    "time.time": (lambda: time.time(), "clock", "time.time"),
    "time.time_ns": (lambda: time.time_ns(), "clock", "time.time_ns"),
    "time.monotonic": (lambda: time.monotonic(), "clock", "time.monotonic"),
    "time.monotonic_ns": (lambda: time.monotonic_ns(), "clock", "time.monotonic_ns"),
    "time.perf_counter": (lambda: time.perf_counter(), "clock", "time.perf_counter"),
    "time.perf_counter_ns": (lambda: time.perf_counter_ns(), "clock", "time.perf_counter_ns"),
    "time.localtime": (lambda: time.localtime(), "clock", "time.localtime"),
    "time.gmtime": (lambda: time.gmtime(None), "clock", "time.gmtime"),
    "time.ctime": (lambda: time.ctime(), "clock", "time.ctime"),
    "time.strftime": (lambda: time.strftime("%H"), "clock", "time.strftime"),
    "from time import time": (lambda: imported_time(), "clock", "time.time"),
    "datetime.datetime.now": (lambda: datetime.datetime.now(), "clock", "datetime.now"),
    "from datetime import datetime": (
        lambda: imported_datetime.now(datetime.UTC),
        "clock",
        "datetime.now",
    ),
    "datetime.date.today": (lambda: datetime.date.today(), "clock", "date.today"),
    "datetime.datetime.utcnow": (lambda: datetime.datetime.utcnow(), "clock", "datetime.utcnow"),
    "datetime.datetime.today": (lambda: datetime.datetime.today(), "clock", "datetime.today"),
    "random.getrandbits": (lambda: random.getrandbits(8), "random", "random.getrandbits"),
    "Random.seed()": (
        lambda: random.Random(1).seed(),
        "seed",
        "random.Random() without a seed",
    ),
    "random.random": (lambda: random.random(), "random", "random.random"),
    "random.randint": (lambda: random.randint(1, 6), "random", "random.randint"),
    "random.Random()": (lambda: random.Random(), "seed", "random.Random() without a seed"),
    "os.urandom": (lambda: os.urandom(8), "entropy", "os.urandom"),
    "secrets.token_hex": (lambda: secrets.token_hex(), "entropy", "secrets.token_hex"),
    "secrets.choice": (lambda: secrets.choice("ab"), "entropy", "secrets.choice"),
    "os.getrandom": (lambda: os.getrandom(4), "entropy", "os.getrandom"),
    "random.SystemRandom.getrandbits": (
        lambda: random.SystemRandom().getrandbits(8),
        "entropy",
        "random.SystemRandom.getrandbits",
    ),
    "random.SystemRandom": (
        lambda: random.SystemRandom().random(),
        "entropy",
        "random.SystemRandom.random",
    ),
    "os.environ[]": (lambda: os.environ["PATH"], "environment", "os.environ"),
    "os.environ.get": (lambda: os.environ.get("HOME"), "environment", "os.environ"),
    "in os.environ": (lambda: "HOME" in os.environ, "environment", "os.environ"),
    "os.getenv": (lambda: os.getenv("HOME"), "environment", "os.getenv"),
    "os.getenvb": (lambda: os.getenvb(b"HOME"), "environment", "os.getenvb"),
    "iter(os.environ)": (lambda: list(os.environ), "environment", "os.environ"),
    "len(os.environ)": (lambda: len(os.environ), "environment", "os.environ"),
    "os.environ.copy": (lambda: os.environ.copy(), "environment", "os.environ"),
    "socket.socket": (_socket, "socket", "socket.socket"),
    "socket.create_connection": (
        _connect,
        "socket",
        "socket.create_connection",
    ),
    "socket.getaddrinfo": (
        lambda: socket.getaddrinfo("localhost", 80),
        "socket",
        "socket.getaddrinfo",
    ),
    "socket.gethostbyname": (
        lambda: socket.gethostbyname("localhost"),
        "socket",
        "socket.gethostbyname",
    ),
    "swallowed": (_swallowed, "clock", "time.time"),
    # Code run by exec has globals without a __name__: still the program's.
    "exec": (lambda: exec("import time; time.time()", {}), "clock", "time.time"),
}

#: Reactions that look like leaks but are not: deterministic, journaled or allowed.
CLEAN: dict[str, Callable[[], Any]] = {
    "nothing": lambda: None,
    "seeded random.Random": lambda: random.Random(42).random(),
    "time.localtime(0)": lambda: time.localtime(0),
    "time.strftime of a time": lambda: time.strftime("%H", time.gmtime(0)),
    "datetime(2020, 1, 1)": lambda: imported_datetime(2020, 1, 1),
    "datetime.fromtimestamp(0)": lambda: imported_datetime.fromtimestamp(0, datetime.UTC),
    "logging": _logs,
    "another thread": _thread,
}


class X(Reactor):
    """Every 100 ms: count, and at 200 ms do ``act`` (whose result is thrown away)."""

    def __init__(self, name: str, parent: Reactor, act: Callable[[], Any]) -> None:
        super().__init__(name, parent)
        self.act = act
        self.n = 0
        self.count = self.output("count")
        self.draw = self.output("draw")
        self.tick = self.timer("tick", offset=msec(100), period=msec(100))
        self.reaction(self.react, triggers=[self.tick], effects=[self.count, self.draw])

    def react(self) -> None:
        """The reaction the guard names."""
        self.n += 1
        if self.logical_time() == msec(200):
            self.act()
        # Reads through the boundary are journaled, so they are never leaks.
        self.draw.set(round(self.random("draw"), 6) + self.physical_time() * 0)
        self.count.set(self.n)


class Main(Reactor):
    """The top-level reactor."""

    def __init__(self, act: Callable[[], Any]) -> None:
        super().__init__("main")
        self.x = X("x", self, act)


def _build(config: Mapping[str, Any], live: Any) -> Built:
    name = str(config["act"])
    act = LEAKS[name][0] if name in LEAKS else CLEAN[name]
    return Built(Main(act), timeout=msec(500))


programs.register(ProgramSpec(LEAKY, _build, (__name__,)))


def _record(tmp_path: Path, act: str, **kwargs: Any) -> str:
    path = str(tmp_path / "leaky.mcap")
    record(LEAKY, {"act": act}, path, seed=1, **kwargs)
    return path


@pytest.mark.parametrize("act", list(LEAKS))
def test_verify_names_the_leak(tmp_path: Path, act: str) -> None:
    path = _record(tmp_path, act)  # live, unguarded: records fine
    _, kind, call = LEAKS[act]
    with pytest.raises(DeterminismLeak) as info:
        verify(path)
    leak = info.value
    assert (leak.reaction, leak.reactor, leak.tag, leak.kind, leak.call) == (
        "main.x.react",
        "main.x",
        Tag(msec(200), 0),
        kind,
        call,
    )
    assert leak.exit_code == 1
    # The leaked value never reached an output: only the guard can see this leak.
    assert verify(path, guard=False).identical


def test_leak_message_names_reaction_tag_and_function(tmp_path: Path) -> None:
    path = _record(tmp_path, "time.time")
    with pytest.raises(DeterminismLeak) as info:
        verify(path)
    assert str(info.value) == (
        "reaction main.x.react at tag (200 ms, 0) read the wall clock (time.time) outside "
        "the journal boundary"
    )


@pytest.mark.parametrize(
    ("act", "what"),
    [
        ("random.random", "drew from the global random generator (random.random)"),
        ("random.Random()", "seeded a random generator from the OS (random.Random() without"),
        ("os.urandom", "read OS entropy (os.urandom)"),
        ("os.getenv", "read the environment (os.getenv)"),
        ("socket.socket", "opened a socket (socket.socket)"),
    ],
)
def test_leak_message_per_kind(tmp_path: Path, act: str, what: str) -> None:
    path = _record(tmp_path, act)
    with pytest.raises(
        DeterminismLeak, match=r"^reaction main\.x\.react at tag \(200 ms, 0\) "
    ) as info:
        verify(path)
    assert what in str(info.value)
    assert str(info.value).endswith(" outside the journal boundary")


@pytest.mark.parametrize("act", list(CLEAN))
def test_clean_program_verifies(tmp_path: Path, act: str) -> None:
    path = _record(tmp_path, act)
    report = verify(path)
    assert report.identical, report.to_json()
    assert report.tags == 6  # 0 (start), 100 .. 400 ms, and the stop tag at 500 ms


def test_cli_verify_reports_the_leak_and_no_guard_opts_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _record(tmp_path, "time.time")
    assert cli(["verify", path]) == 1
    err = capsys.readouterr().err
    assert err == (
        "replay: error: reaction main.x.react at tag (200 ms, 0) read the wall clock "
        "(time.time) outside the journal boundary\n"
    )
    assert cli(["verify", "--no-guard", path]) == 0
    assert "identical" in capsys.readouterr().out


def test_guarded_live_recording_stops_at_the_leak(tmp_path: Path) -> None:
    with pytest.raises(DeterminismLeak, match=r"at tag \(200 ms, 0\) read OS entropy"):
        _record(tmp_path, "os.urandom", guard=True)


def test_guarded_live_coach_run_through_ollama_is_clean(tmp_path: Path) -> None:
    """A guarded live run whose LLM call opens sockets and reads clocks inside the boundary."""
    scenario = load_scenario("stop_sign")
    server = OllamaServer(
        PolicyBackend(policy_rule(scenario), LatencyModel.fixed(5), seed=0), models=["llama3:8b"]
    )
    path = str(tmp_path / "coach.mcap")
    with server as url:
        backend = OllamaBackend(host=url, timeout=2.0)
        try:
            result = record(
                COACH, coach_config(scenario, "advanced"), path, live=backend, guard=True
            )
        finally:
            backend.close()
    assert len(server.requests) > 10
    assert verify(path).final_digest == result.summary.final_digest


def test_cli_run_guard(tmp_path: Path) -> None:
    oracle = str(tmp_path / "oracle.mcap")
    assert cli(["run", "oracle", "--guard", "-o", oracle, "--json"]) == 0
    coach = str(tmp_path / "coach.mcap")
    assert cli(["run", "stop_sign", "--llm", "policy", "--guard", "-o", coach, "--json"]) == 0
    assert verify(oracle).identical and verify(coach).identical


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_golden_traces_verify_under_the_guard(path: Path) -> None:
    report = verify(str(path))
    assert report.identical, report.to_json()
    assert report.final_digest == report.expected_digest


def test_guard_uninstalls_cleanly() -> None:
    originals = {
        "time.time": time.time,
        "time.perf_counter_ns": time.perf_counter_ns,
        "random.random": random.random,
        "os.urandom": os.urandom,
        "os.getenv": os.getenv,
        "secrets.token_hex": secrets.token_hex,
        "socket.getaddrinfo": socket.getaddrinfo,
    }
    environ_dict = dict(vars(type(os.environ)))
    socket_init = vars(socket.socket)["__init__"]
    seed = vars(random.Random)["seed"]
    env = Environment(Main(CLEAN["nothing"]))
    with DeterminismGuard(env, (__name__,)) as guard:
        assert time.time is not originals["time.time"]
        assert imported_time is not originals["time.time"]  # rebound in this module
        assert imported_datetime is not REAL["datetime"]
        assert datetime.datetime is imported_datetime  # ``import datetime`` sees it too
        # The stand-in passes for the real type and makes real instances.
        assert isinstance(REAL["datetime"](2020, 1, 1), imported_datetime)
        assert type(imported_datetime(2020, 1, 1)) is REAL["datetime"]
        # Outside a reaction (env.current_reaction is None) nothing is a leak.
        assert time.time() > 0 and os.getenv("PATH") is not None
        assert type(imported_datetime.now(datetime.UTC)) is REAL["datetime"]
    assert guard.leak is None
    assert imported_time is originals["time.time"]
    assert imported_datetime is REAL["datetime"] and datetime.datetime is REAL["datetime"]
    current = {
        "time.time": time.time,
        "time.perf_counter_ns": time.perf_counter_ns,
        "random.random": random.random,
        "os.urandom": os.urandom,
        "os.getenv": os.getenv,
        "secrets.token_hex": secrets.token_hex,
        "socket.getaddrinfo": socket.getaddrinfo,
    }
    assert current == originals
    assert dict(vars(type(os.environ))) == environ_dict
    assert vars(socket.socket)["__init__"] is socket_init
    assert vars(random.Random)["seed"] is seed
    assert not any(k in vars(env.boundary) for k in ("call", "read_clock", "random"))
    assert not any(k in vars(env.clock) for k in ("now", "advance"))


def test_guard_refuses_a_thread_guarded_twice() -> None:
    env = Environment(Main(CLEAN["nothing"]))
    with DeterminismGuard(env), pytest.raises(RuntimeError, match="already guarded"):
        DeterminismGuard(Environment(Main(CLEAN["nothing"]))).__enter__()
    assert time.time is REAL["time"]  # the failed enter left nothing installed


def test_a_guard_on_another_thread_leaves_the_patches_in_place() -> None:
    def guard_and_leave() -> None:
        with DeterminismGuard(Environment(Main(CLEAN["nothing"]))):
            pass

    with DeterminismGuard(Environment(Main(CLEAN["nothing"]))):
        patched = time.time
        assert patched is not REAL["time"]
        worker = threading.Thread(target=guard_and_leave)
        worker.start()
        worker.join()
        assert time.time is patched  # the last guard out uninstalls, not the first
    assert time.time is REAL["time"]


def test_a_method_the_environment_had_set_is_restored() -> None:
    env = Environment(Main(CLEAN["nothing"]))

    def read_clock(reason: str) -> int:
        return 7

    env.boundary.read_clock = read_clock  # type: ignore[method-assign]
    with DeterminismGuard(env):
        assert env.boundary.read_clock is not read_clock  # wrapped as allowed code
        assert env.boundary.read_clock("read") == 7
    assert env.boundary.read_clock is read_clock
