"""A recorded Ollama run: the official client over real HTTP against the test server.

The trace's journal keeps each reply's server report (every timing field, the token counts
and the done reason), its manifest names the server's version and the model's digest, and
the model was loaded before the first call.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.llm import EmbeddedBackend, LatencyModel, PolicyBackend
from replaykit.llm.protocol import STAT_FIELDS, Reply
from replaykit.replay.explain import explain
from replaykit.replay.verify import verify
from replaykit.testing.ollama_server import SERVER_VERSION, Fault, OllamaServer
from replaykit.trace.reader import read_trace

MODEL = "smollm2:135m"

#: The stop sign with a four-tick driver (a few LLM questions) and replies cut at six tokens.
SHORT = """\
extends = "stop_sign"

[timing]
settle = "200 ms"

[prompt]
num_predict = 6

[drivers.short]
ticks = 4
script = "3x2 1x2"
"""


def _run(tmp_path: Path, url: str, *extra: str) -> Path:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "run.mcap"
    argv = ["run", str(scenario), "--llm", "ollama", "--host", url, "--model", MODEL]
    code = main([*argv, "--driver", "short", "-o", str(out), "--json", *extra])
    assert code == 0
    return out


@pytest.mark.embedded
def test_an_ollama_run_records_every_timing_field_and_the_server(
    tmp_path: Path, embedded: EmbeddedBackend
) -> None:
    server = OllamaServer(embedded, models=[MODEL])
    with server as url:
        path = _run(tmp_path, url, "--deadline", "10s")  # questions are asked, not skipped
    trace = read_trace(str(path))
    backend = trace.manifest.backend
    assert backend["kind"] == "ollama"
    assert backend["server_version"] == SERVER_VERSION
    assert backend["model_digest"] == embedded.model_sha256()
    assert backend["warm_model"] == MODEL and backend["warm_done_reason"] == "load"
    assert backend["warm_ns"] > 0 and "warm_error" not in backend
    # the warm-up was an empty chat, sent before any question
    assert server.requests[0]["messages"] == [] and server.requests[0]["model"] == MODEL
    calls = [e for e in trace.entries if e.kind == "call" and e.name == "llm"]
    assert calls  # how many fit under the deadline depends on the machine's speed
    for call in calls:
        assert set(call.reply["server"]) == {"done_reason", *STAT_FIELDS}
        reply = Reply.from_json(call.reply)
        # SmolLM2 never says all it wants to in six tokens: every reply is cut, and says so
        assert reply.server is not None and reply.server.done_reason == "length"
        assert reply.server.eval_count == 6
        # the server's time is a separate fact from the call's latency, and inside it
        assert call.duration_ns == reply.latency_ns
        assert reply.server.total_duration is not None
        assert reply.server.total_duration < call.duration_ns
    assert len(server.requests) == len(calls) + 1
    assert verify(str(path)).identical
    _explain_says_the_replies_were_cut(tmp_path, path, len(calls))


def _explain_says_the_replies_were_cut(tmp_path: Path, path: Path, calls: int) -> None:
    """``replay explain`` shows the server's report: at a 1 ms deadline (a what-if of the
    same run, every answer from the trace) each call is a miss whose cause says the reply
    was cut at num_predict."""
    tight = tmp_path / "tight.mcap"
    assert main(["whatif", str(path), "--set", "deadline=1ms", "-o", str(tight), "--json"]) == 0
    ex = explain(read_trace(str(tight)))
    checked = [m for m in ex.misses if m.where == "check"]
    assert checked and len(checked) <= calls
    for m in checked:
        assert m.cause.startswith("call llm took ")
        assert m.cause.endswith("; reply cut at num_predict: 6 tokens")
    for c in ex.calls:
        data = c.to_json()
        assert set(data["server"]) == {"done_reason", *STAT_FIELDS}
        assert data["notes"] == ["reply cut at num_predict: 6 tokens"]


def test_a_failed_warm_up_is_recorded_and_the_run_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    refusing = OllamaServer(PolicyBackend(lambda _r: "NONE|", LatencyModel.fixed(1), 0))
    refusing.fault = Fault.REFUSE
    with refusing as url:
        path = _run(tmp_path, url)
    err = capsys.readouterr().err
    assert err.startswith("replay: warning: warming the model failed: connect: ")
    backend = read_trace(str(path)).manifest.backend
    assert backend["server_version"] is None and backend["model_digest"] is None
    assert backend["warm_error"].startswith("connect: ")
    assert verify(str(path)).identical
