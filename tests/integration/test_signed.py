"""Signed traces end to end: keygen, run --sign, verify --key, info, recover, forgeries."""

from __future__ import annotations

import dataclasses
import json
import signal
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from replaykit.cli.main import main
from replaykit.journal.boundary import ReplaySource
from replaykit.reactor import Tag
from replaykit.replay.verify import Unsigned, verify
from replaykit.trace import signing
from replaykit.trace.reader import read_trace
from replaykit.trace.recorder import Signer, TraceWriter, split_tags, write_trace
from replaykit.trace.recording import record
from replaykit.trace.rewrite import dumps, load

from .conftest import ORACLE, ROOT, replay_cli

SEC = 1_000_000_000
CONFIG = {"ticks": 30, "deadline_ms": 150, "seed": 3, "median_ms": 90}


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("keys")
    for name in ("recorder", "forger"):
        assert main(["keygen", "-o", str(d / name)]) == 0
    return {"recorder": d / "recorder", "forger": d / "forger", "dir": d}


def _signed_oracle(path: Path, key: Path) -> str:
    record(ORACLE, CONFIG, str(path), sign=signing.load_signing_key(str(key)).sign)
    return str(path)


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ------------------------------------------------------------------ a signed live run


def test_signed_live_run_verifies_with_its_key_and_fails_with_another(
    keys: dict[str, Path], tmp_path: Path
) -> None:
    trace = tmp_path / "signed.mcap"
    r = replay_cli(
        "run", "stop_sign", "--llm", "policy", "--seed", "1", "--json",
        "--sign", str(keys["recorder"]), "-o", str(trace),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    recorder = signing.load_signing_key(str(keys["recorder"])).public
    forger = signing.load_signing_key(str(keys["forger"])).public
    assert json.loads(r.stdout)["signer"] == recorder.fingerprint

    ok = replay_cli("verify", "--key", f"{keys['recorder']}.pub", "--json", str(trace))
    assert ok.returncode == 0, ok.stderr
    sig = json.loads(ok.stdout)["signature"]
    assert sig["signer"] == recorder.fingerprint
    assert sig["trusted_key"] == f"{keys['recorder']}.pub"
    t = read_trace(str(trace))
    # One checkpoint per logical second and the last tag: the run ends at 14.2 s.
    assert len(sig["checkpoints"]) == len(t.signatures) == 16
    assert sig["signed_to"] == [t.end_tag.time, t.end_tag.microstep]

    bad = replay_cli("verify", "--key", f"{keys['forger']}.pub", str(trace))
    assert bad.returncode == 1
    assert bad.stderr.strip() == (
        f"replay: {trace}: diverges at tag (0 s, 0): checkpoint (0 s, 0) is signed by "
        f"{recorder.fingerprint}, which is not a trusted key (trusted: {forger.fingerprint})"
    )
    # A folder of trusted keys that holds the recorder's.
    assert replay_cli("verify", "--key", str(keys["dir"]), str(trace)).returncode == 0
    # Without a key: consistent and validly signed, and said to be untrusted.
    plain = replay_cli("verify", str(trace))
    assert plain.returncode == 0
    assert f"signed by {recorder.fingerprint} at 16 checkpoints" in plain.stdout
    assert "(no key named to trust)" in plain.stdout

    # Signing adds records no digest covers: the same run unsigned has the same digest.
    unsigned = tmp_path / "unsigned.mcap"
    r = replay_cli("run", "stop_sign", "--llm", "policy", "--seed", "1", "-o", str(unsigned))
    assert r.returncode == 0, r.stderr
    assert read_trace(str(unsigned)).final_digest == t.final_digest
    need = replay_cli("verify", "--key", f"{keys['recorder']}.pub", str(unsigned))
    assert need.returncode == 2
    assert _one_line(need.stderr) == (
        f"replay: error: {unsigned}: the trace is not signed, and a trusted key was required"
    )


def test_the_key_never_enters_the_trace(keys: dict[str, Path], tmp_path: Path) -> None:
    from cryptography.hazmat.primitives import serialization

    trace = tmp_path / "s.mcap"
    r = replay_cli(
        "run", "oracle", "--ticks", "12", "--sign", str(keys["recorder"]), "-o", str(trace)
    )
    assert r.returncode == 0, r.stderr
    raw = trace.read_bytes()
    private = serialization.load_pem_private_key(keys["recorder"].read_bytes(), None)
    seed = private.private_bytes(
        serialization.Encoding.Raw,
        serialization.PrivateFormat.Raw,
        serialization.NoEncryption(),
    )
    pem_body = b"".join(keys["recorder"].read_bytes().splitlines()[1:-1])
    for secret in (seed, seed.hex().encode(), pem_body, str(keys["dir"]).encode(), b"--sign"):
        assert secret not in raw
    manifest = read_trace(str(trace)).manifest
    assert manifest.command.endswith("run oracle --ticks 12 -o " + str(trace))


def test_verify_opens_no_file_the_trace_names(keys: dict[str, Path], tmp_path: Path) -> None:
    path = _signed_oracle(tmp_path / "s.mcap", keys["recorder"])
    ring = signing.load_trusted([f"{keys['recorder']}.pub"])
    verify(path, trusted=ring)  # every module it needs is loaded now
    opened: list[str] = []
    watching = [True]

    def hook(event: str, args: tuple[Any, ...]) -> None:
        if watching[0] and event == "open" and isinstance(args[0], str):
            opened.append(args[0])

    sys.addaudithook(hook)
    try:
        rep = verify(path, trusted=ring)
    finally:
        watching[0] = False
    assert rep.identical and rep.signature is not None
    # The trace, and the allow-listed program's own source (for its digest): nothing else.
    package = str(Path(signing.__file__).parents[1])
    assert [p for p in opened if not (p.startswith(package) and p.endswith(".py"))] == [path]


def test_info_shows_the_signer_and_the_checkpoints(
    keys: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _signed_oracle(tmp_path / "s.mcap", keys["recorder"])
    fp = signing.load_signing_key(str(keys["recorder"])).public.fingerprint
    assert main(["info", "--json", path]) == 0
    sig = json.loads(capsys.readouterr().out)["signature"]
    assert sig["signer"] == fp and sig["checked"] is True
    assert sig["checkpoints"] == [[0, 0], [SEC, 0], [2 * SEC, 0], [2_900_000_000, 1]]
    assert main(["info", path]) == 0
    out = capsys.readouterr().out
    assert f"ed25519 {fp}: valid at every checkpoint" in out
    assert "4, to tag (2.9 s, 1): 0 s, 1 s, 2 s, 2.9 s" in out
    # Without the replay, what the records say is shown as a claim.
    assert main(["info", "--no-verify", "--json", path]) == 0
    sig = json.loads(capsys.readouterr().out)["signature"]
    assert sig["signer"] == fp and sig["checked"] is False
    unsigned = tmp_path / "u.mcap"
    record(ORACLE, CONFIG, str(unsigned))
    assert main(["info", str(unsigned)]) == 0
    assert "signed              no" in capsys.readouterr().out.replace("│", " ")


# ------------------------------------------------------------------------- forgeries


def _forged_run(original: str, out: Path, sign: Signer | None) -> tuple[str, Tag]:
    """The forger's way: change one reply (the first on-time 'hold' after 1.5 s) and re-run
    the program on the edited journal, which makes a new, consistent trace."""
    trace = read_trace(original)
    entries = [e.model_dump() for e in trace.entries]
    call = next(
        e
        for e in entries
        if e["kind"] == "call"
        and e["time"] > 1_500_000_000
        and e["reply"]["advice"] == "hold"
        and e["duration_ns"] < 100_000_000
    )
    call["reply"] = {**call["reply"], "advice": "brake"}
    record(ORACLE, CONFIG, str(out), source=ReplaySource(entries, clock="simulated"), sign=sign)
    return str(out), Tag(call["time"], call["microstep"])


def test_a_changed_reply_rerun_verifies_without_the_key_and_fails_with_it(
    keys: dict[str, Path], tmp_path: Path
) -> None:
    original = _signed_oracle(tmp_path / "signed.mcap", keys["recorder"])
    forger = signing.load_signing_key(str(keys["forger"]))
    forged, _at = _forged_run(original, tmp_path / "forged.mcap", forger.sign)
    assert read_trace(forged).final_digest != read_trace(original).final_digest
    ring = signing.load_trusted([f"{keys['recorder']}.pub"])
    assert verify(forged).identical  # consistent, and validly signed by the forger
    rep = verify(forged, trusted=ring)
    assert not rep.identical and rep.divergence is not None
    assert rep.divergence.kind == "signature" and rep.divergence.tag == (0, 0)
    assert rep.divergence.message.startswith(
        f"checkpoint (0 s, 0) is signed by {forger.public.fingerprint}, which is not a trusted"
    )
    # Unsigned, the forgery is consistent too; with a key it is refused (exit 2).
    stripped, _ = _forged_run(original, tmp_path / "stripped.mcap", None)
    assert verify(stripped).identical
    with pytest.raises(Unsigned):
        verify(stripped, trusted=ring)


def _respliced(original: str, forged: str, out: Path, sign: Signer) -> str:
    """The forged run's records under the original's manifest, with ``sign`` at checkpoints."""
    src, run = read_trace(original), read_trace(forged)
    tags, _, _ = split_tags(run.messages)
    assert run.summary is not None
    with open(out, "wb") as f:
        write_trace(f, src.manifest, tags, run.summary, sign, ports=run.port_schemas)
    return str(out)


def test_the_first_checkpoint_after_a_changed_reply_is_named(
    keys: dict[str, Path], tmp_path: Path
) -> None:
    original = _signed_oracle(tmp_path / "signed.mcap", keys["recorder"])
    _, _, sigs = split_tags(read_trace(original).messages)
    forged, at = _forged_run(original, tmp_path / "forged.mcap", None)
    forger = signing.load_signing_key(str(keys["forger"]))
    first_bad = Tag(2 * SEC, 0)  # the first checkpoint at or after the changed reply
    assert Tag(SEC, 0) < at < first_bad
    ring = signing.load_trusted([f"{keys['recorder']}.pub"])

    def keep_then_sign(tag: Tag, digest: str, manifest: str) -> bytes:
        # The recorder's signatures where the records are still the recorded ones.
        return sigs[tag] if tag < at else forger.sign(tag, digest, manifest)

    def patch(tag: Tag, digest: str, manifest: str) -> bytes:
        return json.dumps({**json.loads(sigs[tag]), "digest": digest}).encode()

    for how, sign, says in (
        (
            "spliced",
            keep_then_sign,
            f"checkpoint (2 s, 0) is signed by {forger.public.fingerprint}, the checkpoints "
            "before it by ",
        ),
        ("patched", patch, "the signature at checkpoint (2 s, 0) is not "),
    ):
        path = _respliced(original, forged, tmp_path / f"{how}.mcap", sign)
        for trusted in (None, ring):
            rep = verify(path, trusted=trusted)
            assert rep.divergence is not None, how
            assert rep.divergence.kind == "signature", (how, rep.divergence.message)
            assert rep.divergence.tag == (first_bad.time, first_bad.microstep), how
            assert rep.divergence.message.startswith(says), (how, rep.divergence.message)


def test_a_truncated_signed_trace_is_a_signed_prefix_not_a_whole_run(
    keys: dict[str, Path], tmp_path: Path
) -> None:
    original = _signed_oracle(tmp_path / "signed.mcap", keys["recorder"])
    trace = read_trace(original)
    tags, _, sigs = split_tags(trace.messages)
    ring = signing.load_trusted([f"{keys['recorder']}.pub"])
    k = next(i for i, t in enumerate(tags) if t.tag == Tag(SEC, 0)) + 1
    assert trace.summary is not None
    # Claimed complete at 1 s: the program does not end there, the replay says so.
    with open(tmp_path / "short.mcap", "wb") as f:
        write_trace(
            f,
            trace.manifest,
            tags[:k],
            trace.summary,
            lambda t, d, m: sigs.get(t),
            ports=trace.port_schemas,
        )
    rep = verify(str(tmp_path / "short.mcap"), trusted=ring)
    assert rep.divergence is not None and rep.divergence.kind != "signature"


# ---------------------------------------------------------------- crashes and recovery


@pytest.mark.parametrize("tags_before_kill", [12, 26])
def test_sigkilled_signed_recording_recovers_to_a_signed_prefix(
    keys: dict[str, Path], tmp_path: Path, tags_before_kill: int
) -> None:
    path = tmp_path / "cut.mcap"
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "replaykit.cli.main", "run", "oracle", "--realtime",
            "--ticks", "40", "--echo-tags", "--sign", str(keys["recorder"]), "-o", str(path),
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    assert proc.stdout is not None
    last = 0
    for _ in range(tags_before_kill):
        line = proc.stdout.readline()
        assert line.startswith("tag "), line
        last = int(line.split()[1])
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    out = tmp_path / "recovered.mcap"
    assert main(["recover", str(path), "-o", str(out)]) == 0
    kept = read_trace(str(out))
    assert kept.summary is not None and kept.summary.recovered
    assert kept.end_tag.time >= last - SEC
    # Signed to its last tag: every record is covered by the last signature.
    assert (kept.signatures[-1].time, kept.signatures[-1].microstep) == tuple(kept.end_tag)
    rep = verify(str(out), trusted=signing.load_trusted([f"{keys['recorder']}.pub"]))
    assert rep.identical, rep.divergence
    assert rep.truncated and rep.signature is not None
    assert rep.signature.checkpoints[-1] == kept.end_tag
    assert [(s.time, s.microstep) for s in kept.signatures] == [
        tuple(t) for t in rep.signature.checkpoints
    ]


def test_recover_drops_an_unsigned_tail(keys: dict[str, Path], tmp_path: Path) -> None:
    # Tags past the last signed checkpoint survive a crash only when a chunk filled up
    # before it; recovery keeps the signed prefix (the cut file keeps the rest).
    original = _signed_oracle(tmp_path / "signed.mcap", keys["recorder"])
    trace = read_trace(original)
    tags, _, sigs = split_tags(trace.messages)
    cut = tmp_path / "cut.mcap"
    with open(cut, "wb") as f:
        w = TraceWriter(f, trace.manifest, lambda t, d, m: sigs.get(t), ports=trace.port_schemas)
        past = [t for t in tags if t.tag.time <= 2_500_000_000]
        for t in past:
            if t.tag.time > 2 * SEC:
                w.sign = None
            w.write_tag(t)
        w.w.flush()  # the unsigned tail is on disk, as a full chunk would put it
    cut_trace = read_trace(str(cut), tolerate_truncation=True)
    assert cut_trace.end_tag.time == 2_500_000_000
    out = tmp_path / "recovered.mcap"
    kept = read_trace(str(out)) if main(["recover", str(cut), "-o", str(out)]) == 0 else None
    assert kept is not None and kept.end_tag == Tag(2 * SEC, 0)
    ring = signing.load_trusted([f"{keys['recorder']}.pub"])
    rep = verify(str(out), trusted=ring)
    assert rep.identical and rep.signature is not None
    assert rep.signature.checkpoints == [Tag(0, 0), Tag(SEC, 0), Tag(2 * SEC, 0)]


# ------------------------------------------------------------------- bad key options


def test_bad_keys_on_the_command_line(keys: dict[str, Path], tmp_path: Path) -> None:
    trace = tmp_path / "never.mcap"
    for key, says in (
        (tmp_path / "missing", "no such key file"),
        (Path(f"{keys['recorder']}.pub"), "is a public key; signing takes the private key"),
        (tmp_path, "is a folder, not a key file"),
    ):
        r = replay_cli("run", "oracle", "--ticks", "3", "--sign", str(key), "-o", str(trace))
        assert r.returncode == 2
        assert _one_line(r.stderr) == f"replay: error: {key}: {says}"
        assert not trace.exists()  # refused before anything was recorded
    signed = _signed_oracle(tmp_path / "s.mcap", keys["recorder"])
    (tmp_path / "junk.pub").write_text("ssh-ed25519 AAAA\n")
    for key, says in (
        (tmp_path / "junk.pub", "is not a public key in PEM or OpenSSH format"),
        (keys["recorder"], "is a private key; trust is given by its public key (.pub file)"),
        (tmp_path / "nope.pub", "no such key file"),
    ):
        r = replay_cli("verify", "--key", str(key), signed)
        assert r.returncode == 2
        assert _one_line(r.stderr) == f"replay: error: {key}: {says}"
    r = replay_cli("keygen", "-o", str(keys["recorder"]))
    assert r.returncode == 2
    assert "exists; a key is never overwritten" in _one_line(r.stderr)
    r = replay_cli("keygen", "-o", str(tmp_path / "new" / "k"))
    assert r.returncode == 0, r.stderr
    assert stat.S_IMODE((tmp_path / "new").stat().st_mode) == 0o700
    assert stat.S_IMODE((tmp_path / "new" / "k").stat().st_mode) == 0o600
    r = replay_cli("keygen", "-o", str(tmp_path / "s.mcap" / "k"))  # a file where a folder goes
    assert r.returncode == 2
    assert _one_line(r.stderr) == (
        f"replay: error: {tmp_path / 's.mcap' / 'k'}: cannot create its folder: File exists"
    )


def test_verifying_an_unsigned_trace_loads_no_cryptography(tmp_path: Path) -> None:
    path = tmp_path / "u.mcap"
    record(ORACLE, CONFIG, str(path))
    code = (
        "import sys\n"
        "from replaykit.cli.main import main\n"
        f"assert main(['verify', {str(path)!r}]) == 0\n"
        "print(sorted(m for m in sys.modules if m.startswith('cryptography')))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "[]"


def test_a_private_key_others_can_read_is_warned_about(
    keys: dict[str, Path], tmp_path: Path
) -> None:
    loose = tmp_path / "loose"
    loose.write_bytes(keys["recorder"].read_bytes())
    loose.chmod(0o644)
    out = str(tmp_path / "t.mcap")
    r = replay_cli("run", "oracle", "--ticks", "3", "--sign", str(loose), "-o", out)
    assert r.returncode == 0
    assert _one_line(r.stderr) == (
        f"replay: warning: {loose}: the private key is accessible to others (mode 0644); "
        "chmod 600 it"
    )


# ----------------------------------------------------------------- a signed LF program

LF_PROGRAM = """\
target Python {
  timeout: 2500 msec
}

main reactor Ticks {
  state n = 0
  timer t(0, 500 msec)

  reaction(t) {=
    self.n += 1
  =}
}
"""


def test_a_signed_lf_trace_verifies_from_its_source_with_the_key(
    keys: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The .lf text rides as an attachment after the manifest, the signatures in the chunks:
    # verify re-records both (the attachment from --source, the trace's own signatures).
    program = tmp_path / "Ticks.lf"
    program.write_text(LF_PROGRAM)
    trace = tmp_path / "ticks.mcap"
    assert main(["run", str(program), "--sign", str(keys["recorder"]), "-o", str(trace)]) == 0
    capsys.readouterr()
    t = read_trace(str(trace))
    assert [(a.name, a.data) for a in t.attachments] == [("Ticks.lf", LF_PROGRAM.encode())]
    checkpoints = [(0, 0), (SEC, 0), (2 * SEC, 0), (2_500_000_000, 0)]
    assert [(s.time, s.microstep) for s in t.signatures] == checkpoints
    recorder = signing.load_signing_key(str(keys["recorder"])).public.fingerprint
    pub, other = f"{keys['recorder']}.pub", f"{keys['forger']}.pub"

    assert main(["verify", str(trace), "--source", str(program), "--key", pub, "--json"]) == 0
    sig = json.loads(capsys.readouterr().out)["signature"]
    assert sig["signer"] == recorder and sig["signed_to"] == [2_500_000_000, 0]
    assert main(["verify", str(trace), "--source", str(program), "--key", other]) == 1
    assert "which is not a trusted key" in capsys.readouterr().err
    assert main(["info", str(trace), "--source", str(program), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["signature"]["signer"] == recorder and info["signature"]["checked"] is True
    assert [a["name"] for a in info["attachments"]] == ["Ticks.lf"]

    # Another attachment under the recorder's own signatures: the file comparison says so
    # before any signature is consulted (the signatures are still the recorder's).
    layout = load(str(trace))
    item = next(it for it in layout.items if it.attachment is not None)
    assert item.attachment is not None
    item.attachment = dataclasses.replace(item.attachment, data=b"main reactor Evil {}\n")
    forged = tmp_path / "forged.mcap"
    forged.write_bytes(dumps(layout))
    assert main(["verify", str(forged), "--source", str(program), "--key", pub]) == 1
    assert "is not the program's file of that name" in capsys.readouterr().err

    # Cut inside its last chunk and recovered: the attachment and the prefix signed to the
    # 2 s checkpoint survive, and verify from the source with the key.
    with open(trace, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes  # type: ignore[union-attr]
    assert [c.message_start_time for c in chunks] == [0, 500_000_000, 1_500_000_000, 2_500_000_000]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(trace.read_bytes()[: chunks[-1].chunk_start_offset + 20])
    out = tmp_path / "recovered.mcap"
    assert main(["recover", str(cut), "-o", str(out)]) == 0
    kept = read_trace(str(out))
    assert [(a.name, a.data) for a in kept.attachments] == [("Ticks.lf", LF_PROGRAM.encode())]
    assert [(s.time, s.microstep) for s in kept.signatures] == [(0, 0), (SEC, 0), (2 * SEC, 0)]
    capsys.readouterr()
    assert main(["verify", str(out), "--source", str(program), "--key", pub, "--json"]) == 0
    sig = json.loads(capsys.readouterr().out)["signature"]
    assert sig["signer"] == recorder and sig["signed_to"] == [2 * SEC, 0]
