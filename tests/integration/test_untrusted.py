"""Traces are untrusted input: damage gives exit 2 and one line, never a traceback."""

from __future__ import annotations

import os
import random
import socket
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.trace.recording import RunResult
from tests.support.mcaptools import rewrite

from .conftest import replay_cli


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("replay: error: ")
    return lines[0]


def _corrupt(
    src: str,
    dst: Path,
    offset: int | None = None,
    data: bytes | None = None,
    cut: int | None = None,
) -> str:
    raw = bytearray(Path(src).read_bytes())
    if cut is not None:
        raw = raw[:cut]
    if offset is not None and data is not None:
        raw[offset : offset + len(data)] = data
    dst.write_bytes(bytes(raw))
    return str(dst)


@pytest.mark.parametrize("command", ["verify", "info"])
def test_damaged_files(
    oracle_trace: RunResult, tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    size = os.path.getsize(oracle_trace.path)
    cases = {
        "truncated": (
            _corrupt(oracle_trace.path, tmp_path / "cut.mcap", cut=size // 2),
            "cut short",
        ),
        "empty": (_corrupt(oracle_trace.path, tmp_path / "empty.mcap", cut=0), "empty file"),
        "random": (str(tmp_path / "random.mcap"), "not an MCAP file"),
        "magic": (
            _corrupt(oracle_trace.path, tmp_path / "magic.mcap", 0, b"\x89MCAX"),
            "not an MCAP file",
        ),
        "missing": (str(tmp_path / "nope.mcap"), "no such file"),
        "directory": (str(tmp_path), "is a directory"),
    }
    Path(cases["random"][0]).write_bytes(random.Random(1).randbytes(5000))
    for name, (path, expected) in cases.items():
        assert main([command, path]) == 2, name
        line = _one_line_error(capsys)
        assert expected in line, (name, line)


def test_flipped_bits_never_traceback(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = Path(oracle_trace.path).read_bytes()
    rng = random.Random(7)
    outcomes: dict[int, int] = {}
    for i in range(40):
        pos = rng.randrange(8, len(raw))
        damaged = bytearray(raw)
        damaged[pos] ^= 1 << rng.randrange(8)
        p = tmp_path / f"flip{i}.mcap"
        p.write_bytes(bytes(damaged))
        code = main(["verify", str(p)])
        outcomes[code] = outcomes.get(code, 0) + 1
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err + captured.out
        assert code in (0, 1, 2), code
        if code == 2:
            assert len(captured.err.strip().splitlines()) == 1
    assert outcomes.get(2, 0) > 0


def test_foreign_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("pose", "jsonschema", b"{}")
        ch = w.register_channel("/robot/pose", "json", sid)
        w.add_message(ch, 0, b'{"x": 1}', 0)
        w.finish()
    assert main(["verify", str(path)]) == 2
    assert "MCAP profile '': not a replaykit trace" in _one_line_error(capsys)


def test_schema_violating_message(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dst = str(tmp_path / "bad.mcap")

    def transform(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
        if topic == "/journal/clock":
            return {**msg, "value": "soon"}
        return msg

    rewrite(oracle_trace.path, dst, transform)
    assert main(["verify", dst]) == 2
    line = _one_line_error(capsys)
    assert "message on /journal/clock violates its schema: value" in line


def test_newer_format_refused(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dst = str(tmp_path / "v99.mcap")

    def meta(name: str, md: dict[str, str]) -> dict[str, str]:
        if name == "replaykit.manifest":
            return {"manifest": md["manifest"].replace('"format_version":2', '"format_version":99')}
        return md

    rewrite(oracle_trace.path, dst, meta=meta)
    assert main(["info", dst]) == 2
    assert "format version 99 is newer than this replaykit reads (up to 2)" in _one_line_error(
        capsys
    )


def test_format_v1_refused_with_the_upgrade_command(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dst = str(tmp_path / "v1.mcap")

    def meta(name: str, md: dict[str, str]) -> dict[str, str]:
        if name == "replaykit.manifest":
            return {"manifest": md["manifest"].replace('"format_version":2', '"format_version":1')}
        return md

    rewrite(oracle_trace.path, dst, meta=meta)
    for command in ("info", "verify", "explain"):
        assert main([command, dst]) == 2
        assert _one_line_error(capsys) == (
            f"replay: error: {dst}: trace format version 1: its digests do not cover the "
            "inputs, so it cannot be proven; convert it with `replay upgrade v1.mcap -o "
            "NEW.mcap` (which replays and re-records it)"
        )


def test_program_outside_allow_list(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dst = str(tmp_path / "evil.mcap")

    def meta(name: str, md: dict[str, str]) -> dict[str, str]:
        if name == "replaykit.manifest":
            return {"manifest": md["manifest"].replace("replaykit.examples.oracle", "os:system")}
        return md

    rewrite(oracle_trace.path, dst, meta=meta)
    assert main(["verify", dst]) == 2
    line = _one_line_error(capsys)
    assert "trace names program 'os:system', which is not an installed program" in line


def test_replay_opens_no_socket_and_builds_no_backend(
    oracle_trace: RunResult,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("network access during replay")

    from replaykit.examples import oracle

    def no_backend(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("a backend was constructed during replay")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "__init__", refuse)
    monkeypatch.setattr(oracle.Oracle, "__init__", no_backend)
    assert main(["verify", oracle_trace.path]) == 0
    assert main(["info", oracle_trace.path]) == 0
    assert main(["diff", oracle_trace.path, oracle_trace.path]) == 0
    assert main(["recover", oracle_trace.path, "-o", str(tmp_path / "r.mcap")]) == 0
    assert main(["verify", str(tmp_path / "r.mcap")]) == 0
    capsys.readouterr()


def test_subprocess_error_is_one_line(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(b"garbage")
    r = replay_cli("verify", str(p))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"replay: error: {p}: not an MCAP file (wrong magic bytes)"
    ]
