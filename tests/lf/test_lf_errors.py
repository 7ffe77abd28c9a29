"""Broken LF programs: one line each, where lfc would put it, and the documented exit code.

Exit codes of ``replay run FILE.lf``: 2 the program cannot be built (syntax, an unknown
reactor, a bad connection); 1 the run failed (a reaction raised, or read the world outside
the journal); otherwise the status the program passed to ``exit(n)``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest


def run_lf(
    tmp_path: object, name: str, source: str, *extra: str
) -> subprocess.CompletedProcess[str]:
    path = os.path.join(str(tmp_path), name)
    with open(path, "w", encoding="utf-8") as f:
        f.write(textwrap.dedent(source).lstrip())
    trace = os.path.join(str(tmp_path), "t.mcap")
    cmd = [sys.executable, "-m", "replaykit.cli.main", "run", path, "--record", trace, *extra]
    return subprocess.run(
        cmd, capture_output=True, text=True, check=False, stdin=subprocess.DEVNULL
    )


def one_line(proc: subprocess.CompletedProcess[str]) -> str:
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_syntax_error(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path,
        "Bad.lf",
        """
        target Python

        main reactor {
          timer t(0, 1 sec
          reaction(t) {= pass =}
        }
        """,
    )
    assert proc.returncode == 2
    path = os.path.join(str(tmp_path), "Bad.lf")
    assert one_line(proc) == f"replay: error: {path}:5:3: unexpected 'reaction'; expected ')'"


def test_unclosed_code_block(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path, "Open.lf", "target Python\nmain reactor {\n  reaction(startup) {=\n    x = 1\n}\n"
    )
    assert proc.returncode == 2
    assert one_line(proc).endswith(":3:21: code block '{=' is never closed by '=}'")


def test_unknown_reactor(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path,
        "Unknown.lf",
        """
        target Python

        reactor Known {
        }

        main reactor {
          a = new Missing()
        }
        """,
    )
    assert proc.returncode == 2
    assert one_line(proc).endswith("Unknown.lf:7:3: unknown reactor 'Missing' (known here: Known)")


def test_type_error_in_a_reaction(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path,
        "Typed.lf",
        """
        target Python

        reactor A {
          output out
          reaction(startup) -> out {=
            x = "a" + 1
            out.set(x)
          =}
        }

        main reactor {
          a = new A()
        }
        """,
    )
    assert proc.returncode == 1
    path = os.path.join(str(tmp_path), "Typed.lf")
    assert one_line(proc) == (
        f"replay: error: {path}:6: reaction Typed.a.reaction_1 at tag (0 s, 0) raised "
        'TypeError: can only concatenate str (not "int") to str'
    )


def test_wall_clock_outside_the_journal(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path,
        "Clock.lf",
        """
        target Python

        preamble {=
          import datetime
        =}

        main reactor {
          reaction(startup) {=
            print(datetime.datetime.now())
          =}
        }
        """,
    )
    assert proc.returncode == 1
    assert one_line(proc) == (
        "replay: error: reaction Clock.reaction_1 at tag (0 s, 0) read the wall clock "
        "(datetime.now) outside the journal boundary"
    )


def test_python_syntax_in_a_body(tmp_path: object) -> None:
    proc = run_lf(
        tmp_path,
        "Py.lf",
        """
        target Python

        main reactor {
          reaction(startup) {=
            if True
              pass
          =}
        }
        """,
    )
    assert proc.returncode == 2
    assert ":5:" in one_line(proc) and "invalid Python: expected ':'" in one_line(proc)


def test_types_are_refused(tmp_path: object) -> None:
    proc = run_lf(tmp_path, "T.lf", "target Python\nmain reactor {\n  input x: int\n}\n")
    assert proc.returncode == 2
    assert one_line(proc).endswith("T.lf:3:3: types are not allowed in the Python target")


@pytest.mark.parametrize(("body", "code"), [("exit(3)", 3), ("sys.exit(0)", 0), ("exit()", 0)])
def test_exit_status_is_the_programs(tmp_path: object, body: str, code: int) -> None:
    proc = run_lf(
        tmp_path,
        "Exit.lf",
        f"""
        target Python

        main reactor {{
          reaction(startup) {{=
            {body}
          =}}
          reaction(shutdown) {{=
            print("shutdown ran")
          =}}
        }}
        """,
    )
    assert proc.returncode == code, proc.stderr
    # exit() ends the run at once: no shutdown reactions, as in LF.
    assert "shutdown ran" not in proc.stdout


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", ":1:1: unexpected end of file"),
        (b"\xff\xfe\x00garbage", ": cannot read: not UTF-8 text"),
        (
            b"target C\nmain reactor {}\n",
            ":1:8: target C is not supported; replaykit runs the Python target",
        ),
        (b"target Python\nreactor A {}\n", ": no main reactor"),
        (
            b"target Python\nmain reactor { state x = " + b"[" * 3000 + b"]" * 3000 + b" }\n",
            ": the program nests too deeply",
        ),
        (b'target Python\nimport A from "nope.lf"\nmain reactor {}\n', ":2:1: cannot read "),
        (
            b"target Python\nreactor A { a = new A() }\nmain reactor { a = new A() }\n",
            ":2:1: reactor 'A' contains itself",
        ),
    ],
)
def test_hostile_programs_are_one_line_errors(
    tmp_path: object, content: bytes, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from replaykit.cli.main import main

    path = os.path.join(str(tmp_path), "H.lf")
    with open(path, "wb") as f:
        f.write(content)
    assert main(["run", path, "-o", os.path.join(str(tmp_path), "h.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"replay: error: {path}{message}"), err
