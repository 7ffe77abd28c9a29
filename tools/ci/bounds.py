"""The dependency bounds of pyproject.toml, as pip constraints or requirement names.

    python tools/ci/bounds.py lower [EXTRA ...]   # name==lower-bound, one per line
    python tools/ci/bounds.py names [EXTRA ...]   # every dependency's name

CI installs replaykit with ``lower`` as constraints to prove the lower bounds, and with
``pip install -U`` of ``names`` to run on the newest releases (README "Development").
Only the standard library is used, so this runs before anything is installed.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_REQ = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*(?:\[[^\]]*\])?\s*(.*)$")


def requirements(extras: list[str]) -> list[str]:
    """The core dependencies and those of ``extras``, as written in pyproject.toml."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    optional = project.get("optional-dependencies", {})
    for extra in extras:
        if extra not in optional:
            raise SystemExit(f"no extra {extra!r} (have: {', '.join(sorted(optional))})")
        reqs += optional[extra]
    return reqs


def parse(req: str) -> tuple[str, str | None]:
    """(name, lower bound or None) of one requirement."""
    m = _REQ.match(req.split(";")[0])
    if m is None:
        raise SystemExit(f"cannot read requirement {req!r}")
    name, spec = m.group(1).lower(), m.group(2)
    lower = None
    for part in spec.split(","):
        part = part.strip()
        if part.startswith(">=") or part.startswith("=="):
            lower = part[2:].strip()
    return name, lower


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("lower", "names"):
        print(__doc__, file=sys.stderr)
        return 2
    seen: dict[str, str | None] = {}
    for req in requirements(argv[1:]):
        name, lower = parse(req)
        if lower is None:
            raise SystemExit(f"{req!r} has no lower bound (every dependency needs one)")
        seen[name] = max(seen.get(name) or lower, lower, key=_version_key)
    for name, lower in seen.items():
        print(f"{name}=={lower}" if argv[0] == "lower" else name)
    return 0


def _version_key(v: str | None) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", v or "0"))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
