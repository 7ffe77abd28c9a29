"""Reduced corruption campaign, in the normal suite (about a minute), plus the specific limits.

The full campaign is ``python -m tools.campaigns.corruption`` (5,000 mutations over four
golden traces, every 100th also as subprocesses). Here: 300 mutations over a short oracle
trace and the lane-change trace (9:1), every 150th as subprocesses, every 50th under
tracemalloc, through every command that reads a trace (forensics included).
"""

from __future__ import annotations

import json
import os
import random
import sys
import tracemalloc
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.campaigns import corruption  # noqa: E402
from tools.campaigns.common import make_sources, run_inprocess, run_subprocess  # noqa: E402
from tools.campaigns.mutations import NESTED, Source, m_special, rebuild, zstd_bomb  # noqa: E402

REDUCED = 300
MiB = 2**20


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Golden traces recorded for this module with ``replay run``."""
    return make_sources(tmp_path_factory.mktemp("golden"), ("oracle_short", "lane_change"))


@pytest.fixture(scope="module")
def oracle(sources: dict[str, Path]) -> Source:
    """The short oracle trace, parsed for mutation."""
    return Source.load("oracle_short", str(sources["oracle_short"]))


def test_reduced_campaign(sources: dict[str, Path]) -> None:
    settings = corruption.Settings(
        mutations=REDUCED,
        seed=11,
        workers=2,
        subprocess_every=150,
        trace_every=50,
        timeout=30.0,
        weights={"oracle_short": 9, "lane_change": 1},
    )
    report = corruption.campaign(settings, sources)
    assert len(report.files) == REDUCED
    runs = report.runs
    assert sum(r.subprocess for r in runs) >= 10
    assert not report.failures, [
        (f.cls, f.detail, r.command, r.failure, r.detail[-300:]) for f, r in report.failures[:10]
    ]
    assert report.count("hang") == 0 and report.count("traceback") == 0
    assert max(r.seconds for r in runs) < settings.timeout
    # Every class produced usable-input refusals, and intact-enough files still verified.
    labels = {r.label for r in runs}
    assert {"exit 0", "exit 2"} <= labels
    # Every command of the campaign ran, the forensics ones included, and each one both
    # refused unusable files (exit 2) and answered on others (it worked: exit 0, or the
    # trace does not verify: exit 1).
    commands = {r.command for r in runs}
    assert set(corruption.COMMANDS) - {"verify(recovered)", "verify(whatif)"} <= commands
    for command in ("timeline", "whatif", "sweep", "plot", "shrink"):
        seen = {r.label for r in runs if r.command == command}
        assert "exit 2" in seen and seen & {"exit 0", "exit 1"}, (command, seen)


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("replay: error: "), err
    return lines[0]


def _traced(argv: list[str]) -> tuple[int | None, int, str]:
    tracemalloc.start()
    try:
        out = run_inprocess(argv, timeout=30)
    finally:
        tracemalloc.stop()
    assert not out.failure, (out.failure, out.detail)
    return out.code, out.peak_bytes, out.stderr


@pytest.mark.parametrize("command", ["verify", "info", "recover"])
def test_two_gib_claim_allocates_nothing(oracle: Source, tmp_path: Path, command: str) -> None:
    dst = str(tmp_path / "claim.mcap")
    m_special("2GiB-record", oracle, dst)
    argv = [command, dst] + (["-o", str(tmp_path / "r.mcap")] if command == "recover" else [])
    code, peak, err = _traced(argv)
    assert code == 2
    line = _one_error_line(err)
    assert any(s in line for s in ("cut short", "impossible length", "claims more", "nothing to"))
    assert peak < 32 * MiB, f"peak {peak / MiB:.0f} MiB"


def test_zstd_bomb_is_refused_with_bounded_memory(oracle: Source, tmp_path: Path) -> None:
    # The format stores chunks uncompressed: a compressed one is refused unopened.
    for claim in (2**33, 1000, 16 * MiB):
        dst = tmp_path / f"bomb{claim}.mcap"
        dst.write_bytes(zstd_bomb(oracle, claim))
        code, peak, err = _traced(["verify", str(dst)])
        assert code == 2
        assert _one_error_line(err) == (
            f"replay: error: {dst}: a 'zstd'-compressed chunk: the replaykit format stores "
            "chunks uncompressed"
        )
        assert peak < 1 * MiB, f"peak {peak / MiB:.0f} MiB"


def test_deep_nesting_is_exit_2(oracle: Source, tmp_path: Path) -> None:
    with pytest.raises(RecursionError):
        json.loads(NESTED)  # what the reader must not let escape
    manifest = str(tmp_path / "nested-manifest.mcap")
    m_special("nested-manifest", oracle, manifest)
    message = str(tmp_path / "nested-message.mcap")
    m_special("nested-message", oracle, message)
    moderate = str(tmp_path / "moderate.mcap")

    def nest300(name: str, md: dict[str, str]) -> list[tuple[str, dict[str, str]]]:
        if name != "replaykit.manifest":
            return [(name, md)]
        doc = json.loads(md["manifest"])
        doc["backend"]["kind"] = json.loads("[" * 300 + "]" * 300)
        return [(name, {"manifest": json.dumps(doc)})]

    rebuild(oracle, moderate, metadata=nest300)
    for path, expected in (
        (manifest, "nests deeper than 100 levels"),
        (message, "recursion limit exceeded"),
        (moderate, "nests deeper than 100 levels"),
    ):
        for command in ("verify", "info", "explain", "diff", "recover"):
            extra = {"diff": [oracle.path], "recover": ["-o", str(tmp_path / "r.mcap")]}
            argv = [command, path, *extra.get(command, [])]
            out = run_inprocess(argv, timeout=30)
            assert out.code == 2 and not out.failure, (path, command, out.label, out.stderr)
            assert expected in _one_error_line(out.stderr)


def test_truncation_at_every_offset(oracle: Source, tmp_path: Path) -> None:
    """A cut inside and at the edges of every top-level record (the 8-byte length fields
    included) is exit 2 for verify and exit 0 or 2 for recover, never exit 3."""
    dst = tmp_path / "cut.mcap"
    cuts = sorted(
        {
            r.offset + d
            for r in oracle.recs
            if r.chunk is None
            for d in (0, 1, 5, 9, r.length // 2 + 9)
        }
        - {len(oracle.raw)}
    )
    assert len(cuts) > 40
    for cut in random.Random(3).sample(cuts, 60):
        dst.write_bytes(oracle.raw[:cut])
        v = run_inprocess(["verify", str(dst)], timeout=30)
        assert v.code == 2 and not v.failure, (cut, v.label, v.stderr)
        r = run_inprocess(["recover", str(dst), "-o", str(tmp_path / "r.mcap")], timeout=30)
        assert r.code in (0, 2) and not r.failure, (cut, r.label, r.stderr)


def test_special_inputs(oracle: Source, tmp_path: Path) -> None:
    expected = {
        "empty": "empty file",
        "directory": "is a directory",
        "missing": "no such file",
        "fifo": "not a regular file",
        "dev-null": "not a regular file",
        "sparse-3GiB": "byte limit",
        "only-magic": "cut short",
        "header-only": "cut short",
    }
    for kind, text in expected.items():
        dst = str(tmp_path / f"{kind}.mcap")
        m_special(kind, oracle, dst)
        out = run_inprocess(["verify", dst], timeout=10)
        assert out.code == 2 and not out.failure, (kind, out.label, out.stderr)
        assert text in _one_error_line(out.stderr), kind


def test_semantic_damage(oracle: Source, tmp_path: Path) -> None:
    """Fields the models accept but consumers cannot use: exit 2 with a precise line."""

    def edit(field: str, value: object, topic: str) -> str:
        dst = str(tmp_path / f"{field}.mcap")
        done = [False]

        def message(i: int, t: str, m: object) -> list[tuple[int, bytes]]:
            doc = json.loads(m.data)  # type: ignore[attr-defined]
            if t.startswith(topic) and not done[0]:
                done[0] = True
                if value is None:
                    doc.pop(field)
                else:
                    doc[field] = value
                return [(m.log_time, json.dumps(doc).encode())]  # type: ignore[attr-defined]
            return [(m.log_time, m.data)]  # type: ignore[attr-defined]

        rebuild(oracle, dst, message=message)
        return dst

    cases = {
        edit("value", None, "/port/"): "value: Field required",
        edit("value", 10**29, "/journal/clock"): "value: outside the 64-bit range",
        edit("duration_ns", 2**64, "/journal/call"): "duration_ns: outside the 64-bit range",
    }
    for path, text in cases.items():
        for command in ("verify", "diff", "explain"):
            argv = [command, path] + ([oracle.path] if command == "diff" else [])
            out = run_inprocess(argv, timeout=30)
            assert out.code == 2 and not out.failure, (path, command, out.label, out.stderr)
            assert text in _one_error_line(out.stderr)


def test_unbuildable_config_is_exit_2_for_verify(oracle: Source, tmp_path: Path) -> None:
    rng = random.Random(0)
    for value in ("x", None, "1e999", [1], {"a": 1}):
        dst = str(tmp_path / f"cfg{rng.randrange(10**6)}.mcap")

        def meta(
            name: str, md: dict[str, str], v: object = value
        ) -> list[tuple[str, dict[str, str]]]:
            if name != "replaykit.manifest":
                return [(name, md)]
            doc = json.loads(md["manifest"])
            doc["config"]["ticks"] = v
            return [(name, {"manifest": json.dumps(doc)})]

        rebuild(oracle, dst, metadata=meta)
        out = run_inprocess(["verify", dst], timeout=30)
        assert out.code == 2 and not out.failure, (value, out.label, out.stderr)
        assert "manifest config does not build program" in _one_error_line(out.stderr)


def test_subprocess_never_shows_a_traceback(oracle: Source, tmp_path: Path) -> None:
    dst = str(tmp_path / "bomb.mcap")
    Path(dst).write_bytes(zstd_bomb(oracle, 1000))
    for argv in (
        ["verify", dst],
        ["info", dst],
        ["explain", dst],
        ["diff", dst, oracle.path],
        ["recover", dst, "-o", str(tmp_path / "r.mcap")],
    ):
        out = run_subprocess(argv, timeout=60)
        assert out.code == 2 and not out.failure, (argv, out.label, out.stderr)
        _one_error_line(out.stderr)
    assert os.path.exists(oracle.path)
