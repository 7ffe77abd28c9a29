"""What an LF program reads from the world crosses the journal, and a replay reads none of it.

Each test records a small program live, checks the journal entries its reads left, and
verifies the trace after the world has changed (the file rewritten, stdin gone), under the
determinism guard and with ``open`` and sockets forbidden.
"""

from __future__ import annotations

import builtins
import os
import socket
import textwrap
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.lf.codegen import parse_code
from replaykit.lf.registration import register_source
from replaykit.lf.syntax import dedent_code, parse
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace


def write(tmp_path: Any, name: str, text: str) -> str:
    path = os.path.join(str(tmp_path), name)
    with open(path, "w", encoding="utf-8") as f:
        f.write(textwrap.dedent(text).lstrip())
    return path


def entries(trace: str, kind: str) -> list[Any]:
    return [e for e in read_trace(trace).entries if e.kind == kind]


WORLD = """
    target Python {
      timeout: 1 sec
    }

    preamble {=
      import time
      import random
      from time import perf_counter
    =}

    main reactor {
      output out
      timer t(0, 500 msec)
      state draws = {= [] =}

      reaction(t) -> out {=
        with open(self.path(), "r") as f:
          text = f.read().strip()
        t0 = perf_counter()
        time.sleep(0.25)
        slept = round((perf_counter() - t0) * 1000)
        out.set([text, slept, random.random(), os.urandom(2).hex(), time.time() > 0])
      =}

      method path() {=
        return os.path.join(lf.source_directory(), "data.txt")
      =}
    }
"""


def test_reads_are_journaled_and_replayed_without_the_world(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    program = write(tmp_path, "World.lf", WORLD)
    data = os.path.join(str(tmp_path), "data.txt")
    with open(data, "w", encoding="utf-8") as f:
        f.write("first\n")
    trace = os.path.join(str(tmp_path), "world.mcap")
    assert main(["run", program, "-o", trace]) == 0
    outs = [p.record.value for p in read_trace(trace).ports]
    assert [o[0] for o in outs] == ["first", "first", "first"]
    assert [o[1] for o in outs] == [250, 250, 250]  # the simulated clock slept
    assert len({o[2] for o in outs}) == 3
    calls = [e.name for e in entries(trace, "call")]
    assert calls.count("open") == 3 and calls.count("os.urandom") == 3
    assert calls.count("lf.start_time") == 1
    reasons = {e.reason for e in entries(trace, "clock")}
    assert {"time.perf_counter", "time.time"} <= reasons
    assert len(entries(trace, "random")) == 3
    # The world changes; the replay neither sees it nor touches it.
    with open(data, "w", encoding="utf-8") as f:
        f.write("second\n")
    register_source(program)

    real_open = builtins.open

    def guarded_open(file: Any, *args: Any, **kwargs: Any) -> Any:
        assert os.fspath(file) != data, "replay opened the program's file"
        return real_open(file, *args, **kwargs)

    def no_socket(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("replay opened a socket")

    monkeypatch.setattr(os, "urandom", lambda n: b"\0" * n)
    monkeypatch.setattr(builtins, "open", guarded_open)
    with monkeypatch.context() as m:
        m.setattr(socket.socket, "__init__", no_socket)
        report = verify(trace)
    assert report.identical, report.divergence


def test_a_seeded_generator_stays_local(tmp_path: Any) -> None:
    program = write(
        tmp_path,
        "Seeded.lf",
        """
        target Python

        preamble {=
          import random
        =}

        main reactor {
          output out
          reaction(startup) -> out {=
            r = random.Random(42)
            out.set([r.randint(0, 10**6) for _ in range(3)])
          =}
        }
        """,
    )
    trace = os.path.join(str(tmp_path), "s.mcap")
    assert main(["run", program, "-o", trace]) == 0
    import random

    expected = random.Random(42)
    assert read_trace(trace).ports[0].record.value == [expected.randint(0, 10**6) for _ in range(3)]
    assert entries(trace, "random") == []


def test_input_is_journaled(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    program = write(
        tmp_path,
        "Ask.lf",
        """
        target Python

        main reactor {
          output out
          reaction(startup) -> out {=
            out.set(input("name? "))
          =}
        }
        """,
    )
    trace = os.path.join(str(tmp_path), "a.mcap")
    monkeypatch.setattr(builtins, "input", lambda prompt="": "Ada")
    assert main(["run", program, "-o", trace]) == 0
    (call,) = [e for e in entries(trace, "call") if e.name == "input"]
    assert (call.request, call.reply) == ({"prompt": "name? "}, {"line": "Ada"})
    monkeypatch.setattr(builtins, "input", lambda prompt="": "Bob")
    assert verify(trace).identical


def test_commands_work_on_lf_traces(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    data = os.path.join(os.path.dirname(__file__), "..", "data", "lf", "agentic-driving-coach")
    src = os.path.normpath(os.path.join(data, "src"))
    program = os.path.join(src, "StopSign.lf")
    mapping = f"/home/asurite.ad.asu.edu/dprahlad/agentic-driving-coach/src={src}"
    a, b = (os.path.join(str(tmp_path), f"{n}.mcap") for n in "ab")
    for seed, path in ((1, a), (2, b)):
        args = ["run", program, "--llm", "policy", "--seed", str(seed), "--timeout", "3 s"]
        assert main([*args, "--map-path", mapping, "-o", path]) == 0
    capsys.readouterr()
    source = ["--source", program]
    assert main(["diff", a, b, *source]) == 1
    assert "inputs first differ" in capsys.readouterr().out
    assert main(["explain", a, *source, "--json"]) == 0
    assert '"misses"' in capsys.readouterr().out
    assert main(["timeline", a, "--around", "1s", *source]) == 0
    assert "StopSign.adc.llm.reaction_1" in capsys.readouterr().out
    out = os.path.join(str(tmp_path), "w.mcap")
    edit = ["whatif", a, "--set", "latency@0.5s=10ms", *source]
    assert main([*edit, "-o", out]) == 0
    assert "every answer came from the trace or an edit" in capsys.readouterr().out
    assert main(["verify", out, *source]) == 0
    # By request, the questions the edit changed are new: the LF program's declared model
    # (the policy backend) answers them.
    out = os.path.join(str(tmp_path), "w2.mcap")
    assert main([*edit, "-o", out, "--reuse", "request"]) == 0
    assert "answers filled in by the declared model policy" in capsys.readouterr().out
    assert main(["verify", out, *source]) == 0


def test_code_blocks_end_at_the_first_real_end_marker(tmp_path: Any) -> None:
    body = '    s = "=}"  # =} too\n    t = """\n=}\n"""\n    print(s, t)'
    text = f"target Python\nmain reactor {{\n  reaction(startup) {{=\n{body}\n  =}}\n}}\n"
    model = parse(text, "M.lf")
    code = model.reactors[0].reactions[0].code
    # The string's "=}" at column 0 sets the margin, so nothing is dedented (as in lfc),
    # and the block still compiles at its lines.
    assert (code.line, code.text) == (4, body)
    statements = parse_code(code, "M.lf")
    assert [s.lineno for s in statements] == [4, 5, 8]


def test_time_units_and_literals() -> None:
    text = textwrap.dedent(
        """
        target Python { timeout: 2 secs, fast: true, files: ["a/b.py"] }
        main reactor(p = 3 msec, q = -.5, r = "x") {
          timer t(100 usec, 1 min)
          state n = 0
          s = new X()
        }
        """
    )
    model = parse(text, "T.lf")
    assert model.properties["timeout"].ns == 2_000_000_000
    assert model.properties["fast"] is True and model.properties["files"] == ["a/b.py"]
    main_ = model.reactors[0]
    assert [
        p.default.text if hasattr(p.default, "text") else p.default.ns for p in main_.parameters
    ] == [
        3_000_000,
        "-0.5",
        '"x"',
    ]
    timer = main_.timers[0]
    assert (timer.offset.ns, timer.period.ns) == (100_000, 60_000_000_000)
    # "0" followed by the instance "s": a literal, not the time "0 s".
    assert main_.states[0].init.text == "0" and main_.instantiations[0].name == "s"


def test_dedent_drops_a_comment_after_the_opening() -> None:
    from lark import Token

    token = Token("CODE", "{=  # why\n      a = 1\n        b = 2\n  =}", line=7)
    assert dedent_code(token) == ("a = 1\n  b = 2", 8)
