"""Resource bounds on the whole file: each hostile case exits 2 within 5 s and 500 MB.

Every case runs ``replay verify`` (and ``info``) as a real process, timed, its peak
resident memory read from the kernel (``wait4``), and its one error line naming the bound.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

from replaykit.trace.reader import MAX_RECORDS
from replaykit.trace.recording import RunResult

MiB = 2**20
MAGIC = b"\x89MCAP0\r\n"


def _run(argv: list[str]) -> tuple[int, float, int, str]:
    """Exit code, seconds, peak RSS (bytes) and stderr of ``replay ARGV``."""
    started = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "replaykit.cli.main", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert p.stderr is not None
    err = p.stderr.read().decode()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, time.perf_counter() - started, usage.ru_maxrss * 1024, err


def _chunk(records: bytes) -> bytes:
    content = (
        struct.pack("<QQQI", 0, 0, len(records), zlib.crc32(records))
        + struct.pack("<I", 0)
        + struct.pack("<Q", len(records))
        + records
    )
    return b"\x06" + struct.pack("<Q", len(content)) + content


def _head(trace: str) -> bytes:
    """The header and manifest of a real trace: a plausible start."""
    raw = Path(trace).read_bytes()
    pos = len(MAGIC)
    for _ in range(2):
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    return raw[:pos]


def _cases(trace: str, tmp: Path) -> dict[str, tuple[Path, str]]:
    cases: dict[str, tuple[Path, str]] = {}

    zeros = tmp / "zeros.mcap"
    zeros.write_bytes(bytes(64 * MiB))
    cases["64 MiB of zero bytes"] = (zeros, "not an MCAP file (wrong magic bytes)")

    empty_records = tmp / "empty-records.mcap"
    empty_records.write_bytes(_head(trace) + bytes(64 * MiB))
    cases["runs of empty records (opcode 0)"] = (
        empty_records,
        "a record of unknown type 0x00 at byte",
    )

    sparse = tmp / "sparse.mcap"
    with open(sparse, "wb") as f:
        f.write(_head(trace))
        f.truncate(2 * 2**30)
    cases["sparse 2 GiB file"] = (sparse, "bytes is over the 1073741824 byte limit")

    holey = tmp / "holey.mcap"
    with open(holey, "wb") as f:
        f.write(_head(trace))
        f.truncate(900 * MiB)
    cases["sparse 900 MiB file under the size limit"] = (holey, "a record of unknown type 0x00")

    import zstandard

    bomb = zstandard.ZstdCompressor().compress(bytes(256 * MiB))
    content = (
        struct.pack("<QQQI", 0, 0, 256 * MiB, 0)
        + struct.pack("<I", 4)
        + b"zstd"
        + struct.pack("<Q", len(bomb))
        + bomb
    )
    zstd = tmp / "zstd.mcap"
    zstd.write_bytes(_head(trace) + (b"\x06" + struct.pack("<Q", len(content)) + content) * 200)
    cases["zstd chunks inflating to 51 GB"] = (zstd, "compressed chunk")

    # Valid, tiny records past the record-count bound (each a schema record).
    schema = b"\x03" + struct.pack("<Q", 14) + struct.pack("<H", 1) + struct.pack("<I", 0) * 3
    per_chunk = 60_000
    many = tmp / "many.mcap"
    with open(many, "wb") as f:
        f.write(_head(trace))
        for _ in range(MAX_RECORDS // per_chunk + 2):
            f.write(_chunk(schema * per_chunk))
    cases["record count over the bound"] = (many, f"more than {MAX_RECORDS} records")

    meta = b"\x0c" + struct.pack("<Q", 8) + struct.pack("<I", 0) + struct.pack("<I", 0)
    metas = tmp / "metadata.mcap"
    metas.write_bytes(_head(trace) + meta * 1_000_000)
    cases["a million metadata records"] = (metas, "metadata '': not part of the replaykit format")
    return cases


@pytest.mark.parametrize("command", ["verify", "info"])
def test_hostile_files_exit_2_within_5_s_and_500_mb(
    oracle_trace: RunResult, tmp_path: Path, command: str
) -> None:
    for name, (path, problem) in _cases(oracle_trace.path, tmp_path).items():
        code, seconds, rss, err = _run([command, str(path)])
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1, (name, code, err[-500:])
        assert lines[0].startswith(f"replay: error: {path}: "), (name, lines[0])
        assert problem in lines[0], (name, lines[0])
        assert seconds < 5.0, (name, f"{seconds:.1f} s")
        assert rss < 500 * MiB, (name, f"{rss / MiB:.0f} MiB")
