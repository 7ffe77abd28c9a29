"""Measure the embedded backend's latency per reply: ``python tools/bench/llm.py``.

Prints each call's latency and the median, for the embedded model called directly and
through the Ollama-compatible server with the official client (streamed), on a stop-sign
coach prompt. A benchmark prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

from replaykit.llm.embedded import EmbeddedBackend
from replaykit.llm.ollama import OllamaBackend
from replaykit.llm.protocol import Backend, ChatRequest
from replaykit.testing.ollama_server import DEFAULT_MODEL, OllamaServer

#: A stop-sign prompt in the shape of REFERENCE.md section 4.
SYSTEM = (
    "You are a driving coach for a car approaching a stop sign. Output exactly one line: "
    "TOKEN|Message. TOKEN is one of NONE, WARNING, ACTUATE. Message is one short sentence "
    "about stopping at the sign, with units. Rules: if distance_to_stop <= 25 m and "
    "speed > 2.5 m/s: ACTUATE. If 50 < distance_to_stop <= 60 m and (speed > 10 m/s or "
    "speed < 8 m/s): WARNING. If distance_to_stop >= 99 m and (speed > 12 m/s or "
    "speed < 8 m/s): WARNING. Otherwise output NONE|. Output nothing else."
)


def measure(backend: Backend, request: ChatRequest, calls: int) -> list[float]:
    """Latency of ``calls`` identical requests, in ms (failed calls are reported)."""
    out = []
    for _ in range(calls):
        reply = backend.complete(request)
        if reply.error:
            print(f"  error: {reply.error}")
        out.append(reply.latency_ns / 1e6)
    return out


def _report(label: str, latencies: list[float]) -> None:
    figures = " ".join(f"{v:.0f}" for v in latencies)
    print(f"{label:<28} median {statistics.median(latencies):7.0f} ms   calls: {figures}")


def main(argv: list[str] | None = None) -> None:
    """Run the measurement and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--num-predict", type=int, default=30)
    args = parser.parse_args(argv)
    request = ChatRequest(
        DEFAULT_MODEL,
        SYSTEM,
        "distance_to_stop=20.00m speed=9.50m/s",
        num_predict=args.num_predict,
    )
    embedded = EmbeddedBackend(n_threads=args.threads)
    start = time.perf_counter()
    embedded.load()
    print(f"model load                   {1000 * (time.perf_counter() - start):7.0f} ms")
    print(f"reply: {embedded.complete(request).text!r}")
    _report("embedded (direct)", measure(embedded, request, args.calls))
    with OllamaServer(embedded) as url:
        client = OllamaBackend(host=url)
        _report("ollama client -> server", measure(client, request, args.calls))
        client.close()
    embedded.close()


if __name__ == "__main__":
    main()
