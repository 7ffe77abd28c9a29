"""The shortcuts of the canonical encoding and of the recorder's records give exactly what
their general paths give; a write that fails is reported at the end of the run and loses
nothing that reached the disk."""

from __future__ import annotations

import enum
import json
from pathlib import Path
from typing import Any

import pytest

from replaykit import programs
from replaykit.journal.boundary import JournalBoundary, LiveSource
from replaykit.journal.canonical import CanonicalError, encode, roundtrip, to_plain
from replaykit.reactor import Environment, SimulatedClock, Tag
from replaykit.replay.verify import verify
from replaykit.trace.recorder import Recorder, RecordingError, TagEncoder
from replaykit.trace.recording import make_manifest
from replaykit.trace.recover import recover

ORACLE = "replaykit.examples.oracle"


class _Failing:
    """A signer that fails at its ``n``-th checkpoint with ``error``."""

    def __init__(self, n: int, error: BaseException) -> None:
        self.n = n
        self.error = error

    def __call__(self, tag: Tag, digest: str, manifest: str) -> bytes | None:
        self.n -= 1
        if self.n == 0:
            raise self.error
        return None


def test_a_failed_write_is_reported_at_the_end_and_keeps_what_reached_the_disk(
    tmp_path: Path,
) -> None:
    cfg = {"ticks": 30, "deadline_ms": 150, "seed": 1}
    manifest = make_manifest(ORACLE, cfg)
    path = tmp_path / "t.mcap"
    spec = programs.get(ORACLE)
    built = spec.build(cfg, True)
    rec = Recorder(str(path), manifest, sign=_Failing(3, OSError("disk full")))
    env = Environment(
        built.main,
        clock=SimulatedClock(),
        boundary=JournalBoundary(LiveSource(1), sink=rec.entry),
        observer=rec,
    )
    with pytest.raises(RecordingError, match=r"writing .*t\.mcap failed: disk full"):
        env.run()  # the run ends, then the recorder reports (stopped -> finish)
    assert env.tag is not None and env.tag.time > 2_000_000_000  # the run went on to its end
    assert rec.finish() is None  # reported once
    # What reached the disk before the failure is recoverable and verifies.
    kept = recover(str(path), str(tmp_path / "r.mcap"))
    assert kept.end_tag.time == 1_000_000_000
    assert verify(str(tmp_path / "r.mcap")).identical


# --------------------------------------------------------------- canonical shortcuts


class _Gear(enum.Enum):
    DRIVE = 1


_GENERAL = json.JSONEncoder(
    sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
).encode

VALUES: list[Any] = [
    0,
    -7,
    2**80,
    True,
    None,
    0.1,
    -0.0,
    1e-7,
    1e300,
    5e-324,
    float("nan"),
    float("-inf"),
    'quote " newline \n é \U0001f600',
    (1, (2, 3)),
    {"b": 1, "a": [2.5, {"z": None, "y": _Gear.DRIVE}], "É": (), "e": {}},
    b"\x00\xff",
    _Gear.DRIVE,
]


# Ids by type (pytest numbers repeats): a repr carries quotes, backslashes and non-ASCII
# text, which tools that pass test ids on a command line (mutmut) cannot select.
@pytest.mark.parametrize("value", VALUES, ids=lambda v: type(v).__name__)
def test_encode_and_roundtrip_agree_with_the_general_encoder(value: Any) -> None:
    plain, data = roundtrip(value)
    assert data == _GENERAL(to_plain(value)).encode() == encode(value)
    # What the program is handed is what a replay decodes from the bytes, key order too.
    decoded = json.loads(data)
    assert json.dumps(plain) == json.dumps(decoded)
    assert type(plain) is type(decoded)


def test_roundtrip_hands_back_no_container_of_the_value() -> None:
    inner = [1, 2]
    value = {"a": inner, "b": inner}
    plain, _ = roundtrip(value)
    assert plain["a"] is not inner and plain["a"] is not plain["b"]
    inner.append(3)
    assert plain == {"a": [1, 2], "b": [1, 2]}


def test_a_non_string_key_is_refused_before_sorting() -> None:
    with pytest.raises(CanonicalError, match="dict key 1 is not a string"):
        roundtrip({"a": 0, 1: 0})


@pytest.mark.parametrize(
    ("deadline", "lag", "where"),
    [(None, 0, "start"), (10**12, 3, 'odd "where"\n'), (5, 2.5, "x")],
    # Plain ids: a newline in a test id breaks tools that pass ids on a command line (mutmut).
    ids=["no-deadline", "quoted-where", "float-lag"],
)
def test_spliced_event_records_are_the_canonical_encoding(
    deadline: int | None, lag: Any, where: str
) -> None:
    enc = TagEncoder()
    tag = Tag(7, 2)
    enc.deadline(tag, "main.a", deadline, lag, where)
    enc.mode(tag, "main.é", "", 'new "mode"', True)
    enc.mode(tag, "main.r", "A", "B", False)
    assert [d for _, _, d in enc.pending] == [
        encode(
            {
                "time": 7,
                "microstep": 2,
                "reaction": "main.a",
                "deadline_ns": deadline,
                "lag_ns": lag,
                "where": where,
            }
        ),
        encode(
            {
                "time": 7,
                "microstep": 2,
                "reactor": "main.é",
                "previous": "",
                "mode": 'new "mode"',
                "history": True,
            }
        ),
        encode(
            {
                "time": 7,
                "microstep": 2,
                "reactor": "main.r",
                "previous": "A",
                "mode": "B",
                "history": False,
            }
        ),
    ]
