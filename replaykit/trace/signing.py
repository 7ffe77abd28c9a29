"""Signed traces: Ed25519 keys, the signature of a flush checkpoint, and whom to trust.

A trace that verifies is consistent; a signature says who recorded it. ``replay run --sign
KEY`` signs, at every flush checkpoint, the chain digest at that tag together with the
digest of the manifest record (:func:`signed_message`): the chain digest already covers the
run's identity and every record up to the tag, the manifest digest adds the fields that
describe the recording (backend, versions, wall clock, command). The signature record
(``replaykit.Signature`` on ``/signature``) carries the signer's public key for display;
trust comes only from keys the reader names (:func:`load_trusted`), never from the trace,
which names no key file either.

Keys on disk, written by :func:`generate_key`: the private key as unencrypted PEM PKCS#8
(``-----BEGIN PRIVATE KEY-----``), mode 0600, and the public key beside it as
``KEY.pub`` in PEM (``-----BEGIN PUBLIC KEY-----``). OpenSSH's Ed25519 keys
(``ssh-keygen -t ed25519 -N ""``) are read too; fingerprints are OpenSSH's
(``SHA256:`` and the unpadded base64 of the key blob's SHA-256), so ``ssh-keygen -lf``
shows the same. Every problem with a key file is a :class:`KeyFileError`: one line, exit 2.

``cryptography`` is imported here only: a command that meets no signature never loads it.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from cryptography.exceptions import InvalidSignature, UnsupportedAlgorithm
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from ..errors import ReplayKitError
from ..journal.canonical import encode
from ..reactor import Tag

ALGORITHM = "ed25519"
#: Keeps a replaykit signature from meaning anything to another protocol using the key.
DOMAIN = b"replaykit signature v1|"
#: Largest key file read (an Ed25519 key in any of the formats is a few hundred bytes).
MAX_KEY_BYTES = 16 * 1024
#: What a public key file in a folder of trusted keys is called.
PUBLIC_SUFFIX = ".pub"

_HEX64 = re.compile(r"[0-9a-f]{64}\Z")
_HEX128 = re.compile(r"[0-9a-f]{128}\Z")
#: The OpenSSH wire form of an Ed25519 key: string "ssh-ed25519", then the 32-byte key.
_SSH_BLOB = b"\x00\x00\x00\x0bssh-ed25519\x00\x00\x00\x20"


class KeyFileError(ReplayKitError):
    """A key file is missing, unreadable, malformed or of the wrong kind (exit 2)."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


def fingerprint(raw: bytes) -> str:
    """OpenSSH's fingerprint of a raw Ed25519 public key: ``SHA256:<base64>``."""
    digest = hashlib.sha256(_SSH_BLOB + raw).digest()
    return "SHA256:" + base64.b64encode(digest).decode().rstrip("=")


@dataclass(frozen=True)
class PublicKey:
    """An Ed25519 public key and the file it was read from ('' for one a trace carries)."""

    raw: bytes
    source: str = ""

    @property
    def fingerprint(self) -> str:
        return fingerprint(self.raw)


def signed_message(tag: Tag, digest: str, manifest_digest: str) -> bytes:
    """The bytes signed at checkpoint ``tag``: the domain, then canonical JSON of the tag,
    the chain digest there and the manifest record's digest."""
    return DOMAIN + encode(
        {
            "digest": digest,
            "manifest_digest": manifest_digest,
            "microstep": tag.microstep,
            "time": tag.time,
        }
    )


class SigningKey:
    """A private key that signs checkpoints; :meth:`sign` is a trace writer's signer."""

    def __init__(self, key: Ed25519PrivateKey, source: str = "") -> None:
        self._key = key
        raw = key.public_key().public_bytes(
            serialization.Encoding.Raw, serialization.PublicFormat.Raw
        )
        self.public = PublicKey(raw, source)

    def sign(self, tag: Tag, digest: str, manifest_digest: str) -> bytes:
        """The ``replaykit.Signature`` record of checkpoint ``tag``, as canonical JSON."""
        signature = self._key.sign(signed_message(tag, digest, manifest_digest))
        return encode(
            {
                "time": tag.time,
                "microstep": tag.microstep,
                "digest": digest,
                "manifest_digest": manifest_digest,
                "algorithm": ALGORITHM,
                "public_key": self.public.raw.hex(),
                "signature": signature.hex(),
            }
        )


# ------------------------------------------------------------------------ key files


def generate_key(path: str) -> PublicKey:
    """Write a new key pair: the private key to ``path`` (0600), the public to ``path.pub``.

    Neither file may exist already: a key is never overwritten.
    """
    key = Ed25519PrivateKey.generate()
    private = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    public = key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    )
    pub_path = path + PUBLIC_SUFFIX
    for p in (path, pub_path):
        if os.path.lexists(p):
            raise KeyFileError(p, "exists; a key is never overwritten (remove it first)")
    _write_new(path, private, 0o600)
    try:
        _write_new(pub_path, public, 0o644)
    except KeyFileError:
        os.unlink(path)
        raise
    return SigningKey(key, path).public


def _write_new(path: str, data: bytes, mode: int) -> None:
    # O_EXCL: never through a file or a link planted there; the mode is set at creation,
    # so a private key is never readable by others, not even for a moment.
    try:
        fd = os.open(
            path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), mode
        )
    except OSError as e:
        raise KeyFileError(path, f"cannot write: {e.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(fd, mode)  # the umask may have taken bits the mode asks for
            f.write(data)
    except OSError as e:
        os.unlink(path)
        raise KeyFileError(path, f"cannot write: {e.strerror}") from None


def _read(path: str) -> bytes:
    if os.path.isdir(path):
        raise KeyFileError(path, "is a folder, not a key file")
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_KEY_BYTES + 1)
    except FileNotFoundError:
        raise KeyFileError(path, "no such key file") from None
    except OSError as e:
        raise KeyFileError(path, f"cannot read: {e.strerror}") from None
    if len(data) > MAX_KEY_BYTES:
        raise KeyFileError(path, f"over {MAX_KEY_BYTES // 1024} KiB: not a key file")
    return data


def _kind(data: bytes) -> str:
    """'private', 'public' or '' from a key file's text, for a message that says which."""
    if b"PRIVATE KEY-----" in data:
        return "private"
    if b"PUBLIC KEY-----" in data or data.lstrip().startswith(b"ssh-"):
        return "public"
    return ""


def load_signing_key(path: str) -> SigningKey:
    """Read an Ed25519 private key (PEM PKCS#8 or OpenSSH), unencrypted."""
    data = _read(path)
    if _kind(data) == "public":
        raise KeyFileError(path, "is a public key; signing takes the private key")
    try:
        if data.lstrip().startswith(b"-----BEGIN OPENSSH PRIVATE KEY-----"):
            key: Any = serialization.load_ssh_private_key(data, password=None)
        else:
            key = serialization.load_pem_private_key(data, password=None)
    except TypeError:  # cryptography's word for "this key needs a password"
        raise KeyFileError(
            path, "is encrypted; replaykit reads unencrypted keys (protected by mode 0600)"
        ) from None
    except (ValueError, UnsupportedAlgorithm):
        raise KeyFileError(path, "is not a private key in PEM (PKCS#8) or OpenSSH format") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise KeyFileError(path, f"is a {_algorithm(key)} key; replaykit signs with Ed25519")
    return SigningKey(key, path)


def load_public_key(path: str) -> PublicKey:
    """Read an Ed25519 public key (PEM or an OpenSSH ``ssh-ed25519`` line)."""
    data = _read(path)
    if _kind(data) == "private":
        raise KeyFileError(
            path, f"is a private key; trust is given by its public key ({PUBLIC_SUFFIX} file)"
        )
    try:
        if data.lstrip().startswith(b"ssh-"):
            key: Any = serialization.load_ssh_public_key(data.strip())
        else:
            key = serialization.load_pem_public_key(data)
    except (ValueError, UnsupportedAlgorithm):
        raise KeyFileError(path, "is not a public key in PEM or OpenSSH format") from None
    if not isinstance(key, Ed25519PublicKey):
        raise KeyFileError(path, f"is a {_algorithm(key)} key; replaykit signs with Ed25519")
    return PublicKey(
        key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw), path
    )


def _algorithm(key: Any) -> str:
    return type(key).__name__.removeprefix("_").replace("PrivateKey", "").replace("PublicKey", "")


class Keyring:
    """The public keys a reader trusts, from the files and folders they named."""

    def __init__(self, keys: Sequence[PublicKey]) -> None:
        self.keys: dict[bytes, PublicKey] = {}
        for k in keys:
            self.keys.setdefault(k.raw, k)

    def find(self, raw: bytes) -> PublicKey | None:
        return self.keys.get(raw)

    def fingerprints(self) -> list[str]:
        return [k.fingerprint for k in self.keys.values()]


def load_trusted(paths: Sequence[str]) -> Keyring:
    """The keys named: each path a public key file, or a folder whose ``*.pub`` files all
    are (a file in it that is not a public key is an error, not skipped)."""
    keys: list[PublicKey] = []
    for path in paths:
        if os.path.isdir(path):
            try:
                names = sorted(n for n in os.listdir(path) if n.endswith(PUBLIC_SUFFIX))
            except OSError as e:
                raise KeyFileError(path, f"cannot list: {e.strerror}") from None
            if not names:
                raise KeyFileError(path, f"folder holds no public key (*{PUBLIC_SUFFIX} file)")
            keys.extend(load_public_key(os.path.join(path, n)) for n in names)
        else:
            keys.append(load_public_key(path))
    return Keyring(keys)


# --------------------------------------------------------------- checking a trace


class Checkpoint(NamedTuple):
    """A flush checkpoint of a re-recorded trace and the trace's signature record there."""

    tag: Tag
    digest: str
    data: bytes | None


@dataclass
class SignatureStatus:
    """Who signed a trace whose every checkpoint carries a valid signature."""

    signer: PublicKey
    checkpoints: list[Tag]
    #: The trusted key that matched (its file), or None when no keys were named.
    trusted: PublicKey | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "algorithm": ALGORITHM,
            "signer": self.signer.fingerprint,
            "public_key": self.signer.raw.hex(),
            "checkpoints": [list(t) for t in self.checkpoints],
            "signed_to": list(self.checkpoints[-1]),
            "trusted": None if self.trusted is None else True,
            "trusted_key": None if self.trusted is None else self.trusted.source,
        }


class SignatureProblem(NamedTuple):
    """The first checkpoint whose signature fails, and why."""

    tag: Tag
    message: str
    expected: Any = None
    actual: Any = None


def audit(
    checkpoints: Sequence[tuple[Tag, str, bytes | None]],
    manifest_digest: str,
    trusted: Keyring | None = None,
) -> SignatureStatus | SignatureProblem | None:
    """Check the signatures at a trace's checkpoints (in order), against ``trusted`` if given.

    None for an unsigned trace (no checkpoint has a signature). A signed trace is what a
    signing recorder writes: one key's valid signature at every checkpoint, each naming
    that checkpoint's chain digest and the manifest's digest.
    """
    if all(c[2] is None for c in checkpoints):
        return None
    signer: PublicKey | None = None
    verifier: Ed25519PublicKey | None = None
    for c in map(Checkpoint._make, checkpoints):
        at = f"checkpoint {c.tag}"
        if c.data is None:
            return SignatureProblem(
                c.tag, f"{at} has no signature (a signed trace is signed at every checkpoint)"
            )
        body = json.loads(c.data)
        for name, want in (("digest", c.digest), ("manifest_digest", manifest_digest)):
            if body[name] != want:
                return SignatureProblem(
                    c.tag,
                    f"the signature at {at} names {name} {str(body[name])[:16]}, "
                    f"the trace's is {want[:16]}",
                    want,
                    body[name],
                )
        malformed = _malformed(body)
        if malformed:
            return SignatureProblem(c.tag, f"the signature at {at} {malformed}")
        raw = bytes.fromhex(body["public_key"])
        if signer is None:
            signer = PublicKey(raw)
            if trusted is not None:
                known = trusted.find(raw)
                if known is None:
                    return SignatureProblem(
                        c.tag,
                        f"{at} is signed by {signer.fingerprint}, which is not a trusted key "
                        f"(trusted: {', '.join(trusted.fingerprints())})",
                        trusted.fingerprints(),
                        signer.fingerprint,
                    )
                signer = known
            try:
                verifier = Ed25519PublicKey.from_public_bytes(raw)
            except ValueError:
                return SignatureProblem(c.tag, f"the signature at {at} names no Ed25519 key")
        elif raw != signer.raw:
            return SignatureProblem(
                c.tag,
                f"{at} is signed by {fingerprint(raw)}, the checkpoints before it by "
                f"{signer.fingerprint}",
                signer.fingerprint,
                fingerprint(raw),
            )
        assert verifier is not None
        try:
            verifier.verify(
                bytes.fromhex(body["signature"]), signed_message(c.tag, c.digest, manifest_digest)
            )
        except InvalidSignature:
            return SignatureProblem(
                c.tag,
                f"the signature at {at} is not {signer.fingerprint}'s signature of that "
                "checkpoint: the records or the manifest changed since it was signed",
            )
    assert signer is not None
    return SignatureStatus(
        PublicKey(signer.raw),
        [c[0] for c in checkpoints],
        signer if trusted is not None else None,
    )


def _malformed(body: dict[str, Any]) -> str:
    if body["algorithm"] != ALGORITHM:
        return f"uses algorithm {str(body['algorithm'])[:20]!r}, not {ALGORITHM}"
    if not _HEX64.match(body["public_key"]):
        return "has a public key that is not 64 lowercase hex digits"
    if not _HEX128.match(body["signature"]):
        return "has a signature that is not 128 lowercase hex digits"
    return ""
