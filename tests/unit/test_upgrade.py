"""``replay upgrade``: a format-1 trace is proven by its own rules, then re-recorded."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.replay.upgrade import UpgradeError, upgrade
from replaykit.replay.verify import verify
from replaykit.trace.format import FORMAT_VERSION, port_schema
from replaykit.trace.reader import OLDER, TraceError, read_trace
from tools.campaigns import retrace

V1 = Path(__file__).resolve().parents[1] / "data" / "v1" / "oracle-format1.trace"
V2 = V1.parents[1] / "v2" / "oracle-format2.trace"


def test_format_1_is_refused_and_upgraded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(TraceError, match="trace format version 1: its digests do not cover"):
        read_trace(str(V1))
    old = read_trace(str(V1), version=1)
    out = tmp_path / "new.mcap"
    assert main(["upgrade", str(V1), "-o", str(out)]) == 0
    assert f"upgraded 9 tags to format {FORMAT_VERSION}" in capsys.readouterr().out
    new = read_trace(str(out))
    assert new.manifest.format_version == FORMAT_VERSION
    assert new.manifest.model_dump(exclude={"format_version"}) == old.manifest.model_dump(
        exclude={"format_version"}
    )
    # The same run: the same outputs byte for byte, the same inputs, now under the chain.
    assert [p.data for p in new.ports] == [p.data for p in old.ports]
    assert [e.model_dump() for e in new.entries] == [e.model_dump() for e in old.entries]
    assert new.final_digest != old.final_digest
    rep = verify(str(out))
    assert rep.identical and rep.final_digest == new.final_digest


def _tampered(src: Path, dst: Path) -> Path:
    """A copy of ``src`` with the first sensor reading one higher (CRCs valid)."""
    layout = retrace.load(str(src))
    topics = layout.topics()
    for it, k, m in layout.messages():
        if topics[m.channel_id] == "/port/main.sensor.reading":
            body = json.loads(m.data)
            body["value"] += 1
            data = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
            it.records[k] = type(m)(
                channel_id=m.channel_id,
                log_time=m.log_time,
                data=data,
                publish_time=m.publish_time,
                sequence=m.sequence,
            )
            break
    retrace.write(layout, str(dst))
    return dst


def test_a_tampered_format_1_trace_is_not_converted(tmp_path: Path) -> None:
    bad = _tampered(V1, tmp_path / "bad.trace")
    with pytest.raises(
        UpgradeError, match=r"output main\.sensor\.reading at tag .* is not the recorded one"
    ):
        upgrade(str(bad), str(tmp_path / "never.mcap"))
    assert not (tmp_path / "never.mcap").exists()
    assert main(["upgrade", str(bad), "-o", str(tmp_path / "never.mcap")]) == 1


def test_upgrade_refuses_a_current_trace_and_its_own_output(tmp_path: Path) -> None:
    copy = tmp_path / "v1.trace"
    shutil.copy(V1, copy)
    assert main(["upgrade", str(copy), "-o", str(copy)]) == 2
    out = tmp_path / "new.mcap"
    upgrade(str(copy), str(out))
    with pytest.raises(
        TraceError, match=f"trace format version {FORMAT_VERSION} is current: no upgrade"
    ):
        upgrade(str(out), str(tmp_path / "again.mcap"))


def test_format_2_is_refused_and_upgraded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(TraceError, match="trace format version 2: its schemas are not the ones"):
        read_trace(str(V2))
    assert main(["verify", str(V2)]) == 2
    capsys.readouterr()
    old = read_trace(str(V2), version=OLDER)
    out = tmp_path / "new.mcap"
    assert main(["upgrade", str(V2), "-o", str(out)]) == 0
    assert f"upgraded 9 tags to format {FORMAT_VERSION}" in capsys.readouterr().out
    new = read_trace(str(out))
    assert new.manifest.format_version == FORMAT_VERSION
    # Every record but the digests byte for byte; the digests chained from the new identity.
    kept = [(m.topic, m.data) for m in new.messages if m.topic != "/digest"]
    assert kept == [(m.topic, m.data) for m in old.messages if m.topic != "/digest"]
    assert len(new.digests) == len(old.digests) == 9
    assert new.final_digest != old.final_digest
    assert {name for name, _ in old.port_schemas.values()} == {"replaykit.PortRecord"}
    assert new.port_schemas == {
        "/port/main.sensor.reading": port_schema(int),
        "/port/main.controller.command": port_schema(str),
        "/port/main.controller.late": port_schema(int),
    }
    rep = verify(str(out))
    assert rep.identical and rep.final_digest == new.final_digest


def test_a_tampered_format_2_trace_is_not_converted(tmp_path: Path) -> None:
    bad = _tampered(V2, tmp_path / "bad.trace")
    with pytest.raises(UpgradeError, match=r"record #\d+ \(/port/main\.sensor\.reading at"):
        upgrade(str(bad), str(tmp_path / "never.mcap"))
    assert not (tmp_path / "never.mcap").exists()
