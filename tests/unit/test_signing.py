"""Signing keys and checkpoint signatures (replaykit.trace.signing), below the command line."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec, ed25519

from replaykit.cli.keys import command_line
from replaykit.reactor import Tag
from replaykit.trace import signing
from replaykit.trace.signing import KeyFileError, SignatureProblem, SignatureStatus

MANIFEST = "ab" * 32


def _key(tmp_path: Path, name: str = "k") -> tuple[signing.SigningKey, str]:
    path = str(tmp_path / name)
    signing.generate_key(path)
    return signing.load_signing_key(path), path


# ------------------------------------------------------------------------ key files


def test_generate_writes_a_private_key_only_its_owner_reads_and_a_public_pem(
    tmp_path: Path,
) -> None:
    path = str(tmp_path / "k")
    old = os.umask(0)  # the mode must not depend on the caller's umask
    try:
        public = signing.generate_key(path)
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(path + ".pub").st_mode) == 0o644
    text = Path(path).read_text()
    assert text.startswith("-----BEGIN PRIVATE KEY-----\n")
    assert Path(path + ".pub").read_text().startswith("-----BEGIN PUBLIC KEY-----\n")
    key = signing.load_signing_key(path)
    assert key.public.raw == public.raw
    assert signing.load_public_key(path + ".pub").raw == public.raw
    assert len(public.raw) == 32


def test_generate_never_overwrites(tmp_path: Path) -> None:
    path = tmp_path / "k"
    path.write_text("mine")
    with pytest.raises(KeyFileError, match="exists; a key is never overwritten"):
        signing.generate_key(str(path))
    assert path.read_text() == "mine"
    assert not (tmp_path / "k.pub").exists()
    other = tmp_path / "o"
    (tmp_path / "o.pub").write_text("theirs")
    with pytest.raises(KeyFileError, match=r"o\.pub: exists"):
        signing.generate_key(str(other))
    assert not other.exists()
    # Nor through a link planted where the key goes (even a dangling one).
    (tmp_path / "l").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(KeyFileError, match="exists"):
        signing.generate_key(str(tmp_path / "l"))
    assert not (tmp_path / "elsewhere").exists()


def test_fingerprint_is_openssh_s(tmp_path: Path) -> None:
    key, _ = _key(tmp_path)
    ssh_line = (
        ed25519.Ed25519PublicKey.from_public_bytes(key.public.raw)
        .public_bytes(serialization.Encoding.OpenSSH, serialization.PublicFormat.OpenSSH)
        .split()
    )
    blob = base64.b64decode(ssh_line[1])
    want = "SHA256:" + base64.b64encode(hashlib.sha256(blob).digest()).decode().rstrip("=")
    assert key.public.fingerprint == want
    assert len(want) == len("SHA256:") + 43
    if shutil.which("ssh-keygen"):
        pub = tmp_path / "k.ssh.pub"
        pub.write_bytes(b" ".join(ssh_line) + b"\n")
        out = subprocess.run(
            ["ssh-keygen", "-lf", str(pub)], capture_output=True, text=True, check=True
        )
        assert out.stdout.split()[1] == want


def test_keys_are_what_openssl_reads(tmp_path: Path) -> None:
    path = _key(tmp_path)[1]
    if not shutil.which("openssl"):
        pytest.skip("openssl is not installed")
    out = subprocess.run(
        ["openssl", "pkey", "-in", path, "-pubout"], capture_output=True, text=True, check=True
    )
    assert out.stdout == Path(path + ".pub").read_text()


def test_openssh_keys_are_read(tmp_path: Path) -> None:
    k = ed25519.Ed25519PrivateKey.generate()
    (tmp_path / "id").write_bytes(
        k.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.OpenSSH,
            serialization.NoEncryption(),
        )
    )
    (tmp_path / "id.pub").write_bytes(
        k.public_key().public_bytes(
            serialization.Encoding.OpenSSH, serialization.PublicFormat.OpenSSH
        )
        + b" me@host\n"
    )
    raw = k.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    assert signing.load_signing_key(str(tmp_path / "id")).public.raw == raw
    assert signing.load_public_key(str(tmp_path / "id.pub")).raw == raw


def _bad_key_files(tmp_path: Path) -> dict[str, tuple[str, str]]:
    """name -> (path, what the one-line error says)."""
    files: dict[str, tuple[str, str]] = {}

    def put(name: str, data: bytes, says: str) -> None:
        (tmp_path / name).write_bytes(data)
        files[name] = (str(tmp_path / name), says)

    put("empty", b"", "is not a")
    put("garbage", b"hello\n", "is not a")
    put("cut", b"-----BEGIN PRIVATE KEY-----\nMC4CAQAw\n", "is not a")
    put("huge", b"x" * (signing.MAX_KEY_BYTES + 1), "over 16 KiB: not a key file")
    ec_key = ec.generate_private_key(ec.SECP256R1())
    put(
        "ec",
        ec_key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        ),
        "key; replaykit signs with Ed25519",
    )
    put(
        "ec.pub",
        ec_key.public_key().public_bytes(
            serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
        ),
        "key; replaykit signs with Ed25519",
    )
    put(
        "locked",
        ed25519.Ed25519PrivateKey.generate().private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.BestAvailableEncryption(b"secret"),
        ),
        "is encrypted; replaykit reads unencrypted keys",
    )
    files["missing"] = (str(tmp_path / "nope"), "no such key file")
    files["folder"] = (str(tmp_path), "is a folder, not a key file")
    # Unreadable even for root: a path through a file.
    files["unreadable"] = (str(tmp_path / "garbage" / "k"), "cannot read: Not a directory")
    return files


def test_bad_private_keys_are_one_line_errors(tmp_path: Path) -> None:
    for name, (path, says) in _bad_key_files(tmp_path).items():
        if name == "ec.pub":
            says = "is a public key; signing takes the private key"
        with pytest.raises(KeyFileError) as e:
            signing.load_signing_key(path)
        assert says in str(e.value), (name, str(e.value))
        assert str(e.value).startswith(path + ": ")
        assert e.value.exit_code == 2
        assert "\n" not in str(e.value)
    _k, path = _key(tmp_path, "real")
    with pytest.raises(KeyFileError, match="is a public key; signing takes the private key"):
        signing.load_signing_key(path + ".pub")


def test_bad_public_keys_are_one_line_errors(tmp_path: Path) -> None:
    for name, (path, says) in _bad_key_files(tmp_path).items():
        if name in ("ec", "locked", "cut"):
            says = "is a private key; trust is given by its public key (.pub file)"
        with pytest.raises(KeyFileError) as e:
            signing.load_public_key(path)
        assert says in str(e.value), (name, str(e.value))
        assert "\n" not in str(e.value)


def test_a_folder_of_trusted_keys(tmp_path: Path) -> None:
    trust = tmp_path / "trusted"
    trust.mkdir()
    keys = [_key(trust, n)[0] for n in ("alice", "bob")]
    for n in ("alice", "bob"):
        os.unlink(trust / n)  # only the public halves are in the folder
    (trust / "README").write_text("not a key, and not a .pub file: ignored")
    ring = signing.load_trusted([str(trust)])
    assert sorted(ring.fingerprints()) == sorted(k.public.fingerprint for k in keys)
    found = ring.find(keys[1].public.raw)
    assert found is not None and found.source == str(trust / "bob.pub")
    # Files and folders together, the same key twice counted once.
    ring = signing.load_trusted([str(trust), str(trust / "alice.pub")])
    assert len(ring.keys) == 2
    (trust / "broken.pub").write_text("nonsense")
    with pytest.raises(KeyFileError, match=r"broken\.pub: is not a public key"):
        signing.load_trusted([str(trust)])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(KeyFileError, match=r"folder holds no public key \(\*\.pub file\)"):
        signing.load_trusted([str(empty)])


# ------------------------------------------------------------------------ signatures


def test_signed_message_is_the_documented_bytes() -> None:
    msg = signing.signed_message(Tag(1_000_000_000, 2), "cd" * 32, MANIFEST)
    assert msg == (
        b'replaykit signature v1|{"digest":"' + b"cd" * 32 + b'","manifest_digest":"'
        + b"ab" * 32 + b'","microstep":2,"time":1000000000}'
    )  # fmt: skip


def test_a_signature_record(tmp_path: Path) -> None:
    key, _ = _key(tmp_path)
    data = key.sign(Tag(5, 1), "cd" * 32, MANIFEST)
    body = json.loads(data)
    assert data == json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    assert set(body) == {
        "time",
        "microstep",
        "digest",
        "manifest_digest",
        "algorithm",
        "public_key",
        "signature",
    }
    assert (body["time"], body["microstep"], body["algorithm"]) == (5, 1, "ed25519")
    assert body["public_key"] == key.public.raw.hex()
    ed25519.Ed25519PublicKey.from_public_bytes(key.public.raw).verify(
        bytes.fromhex(body["signature"]), signing.signed_message(Tag(5, 1), "cd" * 32, MANIFEST)
    )
    # Ed25519 is deterministic: the same checkpoint signs to the same bytes.
    assert key.sign(Tag(5, 1), "cd" * 32, MANIFEST) == data


def _checkpoints(key: signing.SigningKey, n: int = 4) -> list[tuple[Tag, str, bytes | None]]:
    out: list[tuple[Tag, str, bytes | None]] = []
    for i in range(n):
        tag, digest = Tag(i * 1_000_000_000, 0), hashlib.sha256(bytes([i])).hexdigest()
        out.append((tag, digest, key.sign(tag, digest, MANIFEST)))
    return out


def test_audit_of_a_signed_trace(tmp_path: Path) -> None:
    key, path = _key(tmp_path)
    cps = _checkpoints(key)
    status = signing.audit(cps, MANIFEST)
    assert isinstance(status, SignatureStatus)
    assert status.signer.raw == key.public.raw and status.trusted is None
    assert status.checkpoints == [c[0] for c in cps]
    ring = signing.load_trusted([path + ".pub"])
    status = signing.audit(cps, MANIFEST, ring)
    assert isinstance(status, SignatureStatus)
    assert status.trusted is not None and status.trusted.source == path + ".pub"
    assert status.to_json()["trusted_key"] == path + ".pub"
    assert signing.audit([(c[0], c[1], None) for c in cps], MANIFEST) is None


def _problem(result: object) -> SignatureProblem:
    assert isinstance(result, SignatureProblem), result
    return result


def test_audit_names_the_first_checkpoint_that_fails(tmp_path: Path) -> None:
    key, _ = _key(tmp_path)
    other, other_path = _key(tmp_path, "other")
    cps = _checkpoints(key)
    t2 = cps[2][0]

    missing = [*cps[:2], (t2, cps[2][1], None), cps[3]]
    p = _problem(signing.audit(missing, MANIFEST))
    assert p.tag == t2 and "has no signature" in p.message

    moved = [*cps[:2], (t2, "ef" * 32, cps[2][2]), cps[3]]  # a chain that differs there
    p = _problem(signing.audit(moved, MANIFEST))
    assert p.tag == t2 and p.message.startswith(f"the signature at checkpoint {t2} names digest")

    p = _problem(signing.audit(cps, "00" * 32))
    assert p.tag == cps[0][0] and "names manifest_digest" in p.message

    spliced = [*cps[:2], (t2, cps[2][1], other.sign(t2, cps[2][1], MANIFEST)), cps[3]]
    p = _problem(signing.audit(spliced, MANIFEST))
    assert p.tag == t2
    assert p.message == (
        f"checkpoint {t2} is signed by {other.public.fingerprint}, the checkpoints before it "
        f"by {key.public.fingerprint}"
    )

    body = json.loads(cps[2][2] or b"")
    body["digest"] = "ef" * 32  # the forger patches the digest; the signature cannot follow
    patched = [*cps[:2], (t2, "ef" * 32, json.dumps(body).encode()), cps[3]]
    p = _problem(signing.audit(patched, MANIFEST))
    assert p.tag == t2 and "is not " + key.public.fingerprint + "'s signature" in p.message

    p = _problem(signing.audit(cps, MANIFEST, signing.load_trusted([other_path + ".pub"])))
    assert p.tag == cps[0][0]
    assert p.message == (
        f"checkpoint {cps[0][0]} is signed by {key.public.fingerprint}, which is not a "
        f"trusted key (trusted: {other.public.fingerprint})"
    )


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [
        ("algorithm", "rsa", "uses algorithm 'rsa', not ed25519"),
        ("public_key", "AB" * 32, "public key that is not 64 lowercase hex digits"),
        ("public_key", "ab" * 31, "public key that is not 64 lowercase hex digits"),
        ("signature", "ab" * 63, "signature that is not 128 lowercase hex digits"),
        ("signature", "AB" * 64, "signature that is not 128 lowercase hex digits"),
    ],
)
def test_audit_refuses_malformed_records(tmp_path: Path, field: str, value: str, says: str) -> None:
    key, _ = _key(tmp_path)
    cps = _checkpoints(key, 2)
    body = {**json.loads(cps[1][2] or b""), field: value}
    bad = [cps[0], (cps[1][0], cps[1][1], json.dumps(body).encode())]
    p = _problem(signing.audit(bad, MANIFEST))
    assert p.tag == cps[1][0] and says in p.message


def test_the_recorded_command_names_no_key_file() -> None:
    argv = ["run", "oracle", "--sign", "/keys/k", "--ticks", "3"]
    assert command_line(argv) == "replay run oracle --ticks 3"
    assert command_line(["run", "x", "--sign=/keys/k"]) == "replay run x"
    assert command_line(["run", "x", "--sig", "/keys/k", "--seed", "2"]) == "replay run x --seed 2"
    assert command_line(["run", "x", "--si=/k", "--seed=2"]) == "replay run x --seed=2"
    assert command_line(["run", "x", "--seed", "2"]) == "replay run x --seed 2"
