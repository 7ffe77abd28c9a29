"""Parsing an LLM reply into a control token and a message (REFERENCE.md section 3).

The rules are followed to the letter, in this order:

1. take the first line of the stripped reply and split it once on ``|``;
2. upper-case the token; a token outside NONE, WARNING, ACTUATE becomes NONE with an empty
   message (so ``WARNING slow down`` without a bar is NONE);
3. remove ``$`` and backticks anywhere in the message, then whitespace and surrounding
   double, then single, quotes;
4. drop a message that echoes the prompt (contains, case-insensitively, one of
   :data:`ECHO_MARKERS`);
5. a WARNING or ACTUATE without a message gets the scenario's default message;
6. NONE always has an empty message.

Nothing is truncated: an over-long reply is the backend's business (``num_predict``).
"""

from __future__ import annotations

from .scenario import Parsing

TOKENS = frozenset({"NONE", "WARNING", "ACTUATE"})

#: Substrings that betray a message repeating the prompt rather than coaching.
ECHO_MARKERS = ("token", "message", "rd=", "v=", "distance_to", "speed=")


def parse_reply(text: str, defaults: Parsing) -> tuple[str, str]:
    """Parse a raw reply into ``(token, message)``."""
    token, message = "NONE", ""
    raw = (text or "").strip()
    if raw:
        line = raw.splitlines()[0].strip()
        parts = [p.strip() for p in line.split("|", 1)]
        token = parts[0].upper().strip()
        if len(parts) == 2:
            message = parts[1].strip()
    if token not in TOKENS:
        return "NONE", ""
    message = message.replace("$", "").replace("`", "").strip().strip('"').strip("'")
    lowered = message.lower()
    if any(marker in lowered for marker in ECHO_MARKERS):
        message = ""
    if token == "NONE":
        return token, ""
    if not message:
        message = defaults.default_warning if token == "WARNING" else defaults.default_actuate
    return token, message
