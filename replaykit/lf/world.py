"""The world a live LF run reads: its files (through ``--map-path``) and an LLM backend.

An LF program asks ``ollama.chat(model=..., messages=[...], options={...})``. Live, that
question is answered by the backend chosen with ``--llm``:

- ``ollama``: the official client against an Ollama server; ``--map-model OLD=NEW``
  renames the models the program asks for (to one the server has);
- ``embedded``: SmolLM2 on llama.cpp, in process, whatever model was asked for;
- ``policy``: replaykit's model of the LLM (:mod:`replaykit.llm.policy`): the rule table of
  the built-in scenario whose prompt the program's user message matches (the stop-sign,
  speed-change and lane-change messages of the authors' programs are the built-in
  scenarios' own), with the latency model of the model asked for.

Every answer is recorded by the journal as :meth:`Reply.to_json` (text, tokens with their
arrival offsets, latency, error), so a replay needs none of this.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import ReplayKitError
from ..llm.protocol import Backend, ChatRequest, Reply


class WorldOptionError(ReplayKitError):
    """A bad ``--map-path`` or ``--map-model``."""


def parse_maps(items: Sequence[str] | None, what: str) -> list[tuple[str, str]]:
    """``OLD=NEW`` pairs, in the order given."""
    out = []
    for item in items or ():
        old, sep, new = item.partition("=")
        if not sep or not old:
            raise WorldOptionError(f"{what} {item!r}: expected OLD=NEW")
        out.append((old, new))
    return out


class LiveWorld:
    """What a live run's journaled calls perform."""

    def __init__(
        self,
        backend: Backend | None,
        path_map: Sequence[tuple[str, str]] = (),
        model_map: Sequence[tuple[str, str]] = (),
        stdout: Any = None,
    ) -> None:
        self.backend = backend
        self.path_map = list(path_map)
        self.model_map = dict(model_map)
        #: Where the program's ``print`` goes (None: standard output).
        self.stdout = stdout

    def map_path(self, path: str) -> str:
        for old, new in self.path_map:
            if path == old:
                return new
            prefix = old.rstrip("/") + "/"
            if path.startswith(prefix):
                return new.rstrip("/") + "/" + path[len(prefix) :]
        return path

    def llm(self, api: str, request: dict[str, Any]) -> tuple[dict[str, Any], int]:
        if self.backend is None:
            reply = Reply("", (), 0, "backend: no LLM backend for this run (use --llm)")
            return reply.to_json(), 0
        reply = self.backend.complete(chat_request(request, self.model_map))
        return reply.to_json(), reply.latency_ns


def chat_request(request: dict[str, Any], model_map: dict[str, str]) -> ChatRequest:
    """The backend's question for an ``ollama`` request of the program."""
    messages = request.get("messages") or []
    system = "\n".join(m["content"] for m in messages if m.get("role") == "system")
    user = "\n".join(m["content"] for m in messages if m.get("role") != "system")
    options = request.get("options") or {}
    model = str(request.get("model", ""))
    return ChatRequest(
        model=model_map.get(model, model),
        system=system,
        user=user,
        temperature=float(options.get("temperature", 0.0)),
        num_predict=int(options.get("num_predict", 128)),
        seed=int(options.get("seed", 0)),
    )


# ---------------------------------------------------------------- policy backend


@functools.cache
def _templates() -> list[tuple[Any, re.Pattern[str]]]:
    """Each built-in scenario with a pattern matching its user message."""
    from ..coach.scenario import BUILTIN, load_scenario

    out = []
    for name in BUILTIN:
        scenario = load_scenario(name)
        out.append((scenario, _pattern(scenario.prompt.user)))
    return out


def _pattern(template: str) -> re.Pattern[str]:
    """A regex for a user-message template such as ``distance_to_stop={rd:.2f}m``."""
    parts = re.split(r"\{(\w+)(?::[^}]*)?\}", template)
    out = []
    for i, part in enumerate(parts):
        if i % 2 == 0:
            out.append(r"\s*".join(re.escape(w) for w in part.split()) if part.strip() else r"\s*")
        else:
            out.append(rf"(?P<{part}>-?[\w.]+)")
    return re.compile("".join(out).strip())


def scenario_of(user: str) -> tuple[Any, dict[str, Any]] | None:
    """The built-in scenario whose user message ``user`` is, with the values it carries."""
    for scenario, pattern in _templates():
        m = pattern.search(user)
        if m:
            values: dict[str, Any] = {}
            for key, text in m.groupdict().items():
                try:
                    values[key] = float(text)
                except ValueError:
                    values[key] = text
            return scenario, values
    return None


def policy_rule(request: ChatRequest) -> str:
    """The scenario's rules for an LF program's question (``NONE|`` if none matches)."""
    from ..coach.fallback import fallback_policy

    found = scenario_of(request.user)
    if found is None:
        return "NONE|"
    scenario, values = found
    steer, head = values.get("steer"), values.get("head")
    token, message = fallback_policy(
        scenario.fallback,
        float(values.get("rd", 0.0)),
        float(values.get("v", 0.0)),
        steer=None if steer is None else str(steer),
        head=None if head is None else str(head),
    )
    return f"{token}|{message}"


class PolicyByModel:
    """The policy backend with the latency model of the model each request names.

    ``latency`` (``--model``) forces one latency model for every request instead. Each
    model has its own seeded generator, so the n-th call to a model has the same latency
    whatever the program asks of other models in between.
    """

    kind = "policy"

    def __init__(self, latency: str | None, seed: int, realtime: bool = False) -> None:
        self.latency = latency
        self.seed = seed
        self.realtime = realtime
        self._by_model: dict[str, Backend] = {}

    def _backend(self, model: str) -> Backend:
        from ..llm import make_backend as make

        key = self.latency or model
        backend = self._by_model.get(key)
        if backend is None:
            backend = self._by_model[key] = make(
                "policy", rule=policy_rule, latency=key, seed=self.seed, realtime=self.realtime
            )
        return backend

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "note": "policy model standing in for an LLM; not an LLM",
            "rule": "the built-in scenario whose user message the program sends",
            "latency": self.latency or "the latency model of the model each request names",
            "seed": self.seed,
            "realtime": self.realtime,
        }

    def complete(self, request: ChatRequest) -> Reply:
        return self._backend(request.model).complete(request)

    def close(self) -> None:
        for b in self._by_model.values():
            b.close()


def make_backend(
    kind: str,
    *,
    model: str | None = None,
    host: str | None = None,
    seed: int = 0,
    realtime: bool = False,
    grammar: bool = False,
) -> Backend:
    """The backend of ``--llm kind`` for an LF program."""
    from ..llm import make_backend as make

    if kind == "policy":
        return PolicyByModel(model, seed, realtime)
    if kind == "ollama":
        return make("ollama", host=host)
    backend = make("embedded", seed=seed, grammar=grammar)
    load: Callable[[], Any] | None = getattr(backend, "load", None)
    if load is not None:
        load()  # loading is not part of any call's latency
    return backend
