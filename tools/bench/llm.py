"""Measure the embedded backend's latency per reply: ``python tools/bench/llm.py``.

The embedded model (SmolLM2-135M through llama.cpp) called directly, and through the
Ollama-compatible server with the official client (streamed), on a stop-sign coach prompt,
alternating round by round (``_harness.py``: CPU and wall, median and min of >= 5 rounds,
load average). CPU time is this process's, the model's threads and the server's included.
Loading the model is one sample by nature. A benchmark prints figures; it asserts nothing.

    python tools/bench/llm.py [--calls N] [--threads T] [--num-predict K] [--json]
"""

from __future__ import annotations

import argparse

from _harness import MIN_ROUNDS, Figure, Load, Sample, Stopwatch, alternate, paired_ratio, report

from replaykit.llm.embedded import EmbeddedBackend
from replaykit.llm.ollama import OllamaBackend
from replaykit.llm.protocol import Backend, ChatRequest
from replaykit.testing.ollama_server import DEFAULT_MODEL, OllamaServer

#: The coach's deadline for a reply (REFERENCE.md), for the note beside each figure.
DEADLINE_MS = 250

#: A stop-sign prompt in the shape of REFERENCE.md section 4.
SYSTEM = (
    "You are a driving coach for a car approaching a stop sign. Output exactly one line: "
    "TOKEN|Message. TOKEN is one of NONE, WARNING, ACTUATE. Message is one short sentence "
    "about stopping at the sign, with units. Rules: if distance_to_stop <= 25 m and "
    "speed > 2.5 m/s: ACTUATE. If 50 < distance_to_stop <= 60 m and (speed > 10 m/s or "
    "speed < 8 m/s): WARNING. If distance_to_stop >= 99 m and (speed > 12 m/s or "
    "speed < 8 m/s): WARNING. Otherwise output NONE|. Output nothing else."
)


def call(backend: Backend, request: ChatRequest, failed: list[str]) -> Sample:
    """One reply, timed by both clocks; a failed call is kept (and marks the figure)."""
    with Stopwatch() as sw:
        reply = backend.complete(request)
    if reply.error:
        failed.append(reply.error)
    return Sample(1, sw.wall, sw.cpu, not reply.error)


def _against_deadline(seconds: float) -> str:
    verdict = "met" if seconds * 1e3 <= DEADLINE_MS else "missed"
    return f"{seconds * 1e3:.0f} ms a reply (wall), the {DEADLINE_MS} ms deadline {verdict}"


def main(argv: list[str] | None = None) -> None:
    """Run the measurement and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=MIN_ROUNDS, help="calls per path (>= 5)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--num-predict", type=int, default=30)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    load = Load()
    request = ChatRequest(
        DEFAULT_MODEL,
        SYSTEM,
        "distance_to_stop=20.00m speed=9.50m/s",
        num_predict=args.num_predict,
    )
    embedded = EmbeddedBackend(n_threads=args.threads)
    with Stopwatch() as loading:
        embedded.load()
    text = embedded.complete(request).text  # also the warm-up call
    failed: list[str] = []
    with OllamaServer(embedded) as url:
        client = OllamaBackend(host=url)
        rows = alternate(
            {
                "embedded (direct)": lambda: call(embedded, request, failed),
                "ollama client -> server": lambda: call(client, request, failed),
            },
            max(args.calls, MIN_ROUNDS),
        )
        client.close()
    embedded.close()
    direct, served = rows["embedded (direct)"], rows["ollama client -> server"]
    notes = {name: _against_deadline(f.seconds("wall", "median")) for name, f in rows.items()}
    notes["ollama client -> server"] += f"; {paired_ratio(served, direct):.2f}x direct (CPU)"
    model = Figure("load", [Sample(1, loading.wall, loading.cpu)])
    notes["model load"] = "1 sample (once per process)"
    if failed:
        notes["embedded (direct)"] += f"; {len(failed)} failed calls: {failed[0][:60]}"
    report(
        f"embedded LLM benchmark ({DEFAULT_MODEL}, {args.threads} threads, "
        f"num_predict {args.num_predict}); reply {text[:60]!r}",
        load.end(),
        {"model load": model, **rows},
        notes,
        args.json,
    )


if __name__ == "__main__":
    main()
