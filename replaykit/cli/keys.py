"""``replay keygen``, and the key options of ``run`` (``--sign``) and ``verify`` (``--key``).

Keys are files the user names; nothing from a trace is ever opened as a key (or as any
path). :mod:`replaykit.trace.signing` reads and writes them; this module only parses the
options and says what happened.
"""

from __future__ import annotations

import argparse
import os
import stat
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from ..reactor import Tag
from ..reactor.tag import format_time
from . import render

if TYPE_CHECKING:
    from ..trace.reader import Trace
    from ..trace.signing import Keyring, SignatureStatus, SigningKey

Sub = Any


def add_keygen(sub: Sub) -> None:
    p = sub.add_parser(
        "keygen",
        help="write an Ed25519 key pair for signing traces",
        description="Write a new Ed25519 private key to KEY (PEM PKCS#8, unencrypted, mode "
        "0600) and its public key to KEY.pub (PEM), and print the key's fingerprint "
        "(OpenSSH's SHA256:...). Record signed traces with `replay run`'s `--sign KEY`; "
        "check them with `replay verify`'s `--key KEY.pub` (or a folder of trusted .pub "
        "files). Neither file may exist already. Exit 0 written, 2 cannot write.",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="KEY",
        help="private key file to write (KEY.pub beside it)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_keygen)


def cmd_keygen(args: argparse.Namespace) -> int:
    from ..trace.signing import PUBLIC_SUFFIX, KeyFileError, generate_key

    try:  # a missing folder is made, as every writer does; only its owner may enter it
        os.makedirs(os.path.dirname(os.path.abspath(args.output)), mode=0o700, exist_ok=True)
    except OSError as e:
        raise KeyFileError(args.output, f"cannot create its folder: {e.strerror}") from None
    public = generate_key(args.output)
    data = {
        "private_key": args.output,
        "public_key": args.output + PUBLIC_SUFFIX,
        "fingerprint": public.fingerprint,
        "algorithm": "ed25519",
    }
    if args.json:
        render.print_json(data)
    else:
        render.console().print(
            render.text(
                f"wrote {args.output} (private, mode 0600) and {data['public_key']} (public): "
                f"ed25519 {public.fingerprint}"
            )
        )
    return 0


def add_sign_option(p: argparse.ArgumentParser) -> None:
    """``replay run --sign KEY``."""
    p.add_argument(
        "--sign",
        metavar="KEY",
        help="sign the trace at every flush checkpoint with this Ed25519 private key "
        "(`replay keygen`); the key itself never enters the trace",
    )


def signing_key(path: str | None) -> SigningKey | None:
    """The key of ``--sign`` (read before anything is recorded), or None."""
    if path is None:
        return None
    from ..trace.signing import load_signing_key

    key = load_signing_key(path)
    try:
        mode = os.stat(path).st_mode
    except OSError:
        mode = 0
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        print(
            f"replay: warning: {render.error_line(path)}: the private key is accessible to "
            f"others (mode {stat.S_IMODE(mode):04o}); chmod 600 it",
            file=sys.stderr,
        )
    return key


def command_line(argv: Sequence[str]) -> str:
    """The command a manifest records, without ``--sign``'s value: a trace names no key
    file (argparse accepts any unambiguous prefix of an option, ``--si`` included)."""
    out: list[str] = []
    skip = False
    for arg in argv:
        if skip:
            skip = False
            continue
        name = arg.split("=", 1)[0]
        if len(name) >= 4 and "--sign".startswith(name):
            skip = "=" not in arg
            continue
        out.append(arg)
    return " ".join(["replay", *out])


def add_key_option(p: argparse.ArgumentParser) -> None:
    """``replay verify --key PUB``."""
    p.add_argument(
        "--key",
        metavar="PUB",
        action="append",
        help="require a signature by this trusted Ed25519 public key (a .pub file, or a "
        "folder of them; repeatable): exit 1 at the first checkpoint whose signature fails, "
        "2 for an unsigned trace",
    )


def trusted_keys(paths: Sequence[str] | None) -> Keyring | None:
    """The keys of ``--key`` (every file read before any trace), or None."""
    if not paths:
        return None
    from ..trace.signing import load_trusted

    return load_trusted(paths)


def signed_by(status: SignatureStatus | None) -> str:
    """``; signed by ...`` for a verified trace's line ('' if it is unsigned)."""
    if status is None:
        return ""
    n = len(status.checkpoints)
    where = f"at {n} checkpoint{'s' * (n != 1)} to tag {status.checkpoints[-1]}"
    if status.trusted is not None:
        key = f"trusted key {status.trusted.source} ({status.signer.fingerprint})"
        return f"; signed by {key} {where}"
    return f"; signed by {status.signer.fingerprint} {where} (no key named to trust)"


def claimed_signature(trace: Trace) -> dict[str, Any]:
    """What an unproven trace's signature records say (for ``info``): nothing checked."""
    from ..trace.signing import fingerprint

    keys = []
    for s in trace.signatures:
        try:
            fp = fingerprint(bytes.fromhex(s.public_key))
        except ValueError:
            fp = "(not a key)"
        if fp not in keys:
            keys.append(fp)
    return {
        "algorithm": trace.signatures[0].algorithm,
        "signer": ", ".join(keys),
        "checkpoints": [[s.time, s.microstep] for s in trace.signatures],
        "signed_to": [trace.signatures[-1].time, trace.signatures[-1].microstep],
        "checked": False,
    }


def signature_rows(signature: dict[str, Any] | None) -> list[tuple[str, str]]:
    """``info``'s rows about the signer and the signed checkpoints."""
    if signature is None:
        return [("signed", "no")]
    tags = [Tag(*t) for t in signature["checkpoints"]]
    shown = [format_time(t.time) for t in tags]
    if len(shown) > 6:
        shown = [*shown[:3], "...", *shown[-2:]]
    if signature["checked"]:
        how = "valid at every checkpoint (trusted only if `replay verify --key` names it)"
    else:
        how = "claimed, not checked: the trace is not verified"
    return [
        ("signed by", f"{signature['algorithm']} {signature['signer']}: {how}"),
        ("checkpoints", f"{len(tags)}, to tag {tags[-1]}: {', '.join(shown)}"),
    ]
