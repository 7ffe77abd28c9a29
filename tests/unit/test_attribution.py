"""Each call's own contribution to the lag, computed from recorded physical times."""

from __future__ import annotations

from replaykit.reactor import msec
from replaykit.replay.attribution import Run, attribute, server_notes

MS = msec(1)


def _periodic(latencies_ms: list[int | None], period_ms: int = 100) -> list[Run]:
    """Runs of a reaction at 0, period, 2 period, ...: ``None`` is a run that skipped its body
    (the handler ran); start and end follow LF's carried-over lag exactly."""
    runs = []
    end = 0
    for k, lat in enumerate(latencies_ms):
        tag = k * period_ms * MS
        start = max(tag, end)
        spent = 0 if lat is None else lat * MS
        end = start + spent
        runs.append(Run((tag, 0), start, end, spent))
    return runs


def test_lag_that_drains_is_its_calls_alone() -> None:
    # 250 ms at tag 0: tags 100 and 200 start 150 and 50 ms late, tag 300 on time
    runs = _periodic([250, None, None, 20])
    blame = attribute(runs)
    assert [r.lag for r in runs] == [0, 150 * MS, 50 * MS, 0]
    assert blame.shares == [{}, {0: 150 * MS}, {0: 50 * MS}, {}]
    assert blame.cascade(0) == [1, 2]
    assert blame.culprit(3) is None
    assert blame.culprit(3, at_check=True) == (3, 20 * MS)  # its own call, at its check


def test_a_lag_that_never_drains_names_the_call_that_mattered() -> None:
    # a 150 ms call, then (while the lag is 50 ms) a 1 s call: the root of the chain is
    # the first call, but the misses after the second are the second's doing
    runs = _periodic([150, 1000, None, None, None, None])
    blame = attribute(runs)
    assert [r.lag // MS for r in runs] == [0, 50, 950, 850, 750, 650]
    # had the first call taken no time, the second would have started 50 ms earlier
    assert blame.shares[2] == {0: 50 * MS, 1: 950 * MS}
    assert [blame.culprit(j) for j in range(2, 6)] == [
        (1, 950 * MS),
        (1, 850 * MS),
        (1, 750 * MS),
        (1, 650 * MS),
    ]
    assert blame.cascade(0) == [1] and blame.cascade(1) == [2, 3, 4, 5]
    # the second call was late at its own check mostly by its own latency
    assert blame.culprit(1, at_check=True) == (1, 1000 * MS)


def test_equal_shares_go_to_the_nearer_call() -> None:
    # 150 ms then 100 ms: either call taken away, the third tag starts on time
    runs = _periodic([150, 100, None])
    blame = attribute(runs)
    assert runs[2].lag == 50 * MS
    assert blame.shares[2] == {0: 50 * MS, 1: 50 * MS}
    assert blame.culprit(2) == (1, 50 * MS)


def test_delay_from_elsewhere_is_nobodys_call() -> None:
    # the run at 100 ms starts 30 ms after its predecessor ended (other reactions' work):
    # that part of its lag stays when the call is taken away
    runs = [Run((0, 0), 0, 120 * MS, 120 * MS), Run((100 * MS, 0), 150 * MS, 150 * MS)]
    blame = attribute(runs)
    assert runs[1].lag == 50 * MS
    assert blame.shares[1] == {0: 20 * MS}


def test_server_notes() -> None:
    cut = {"server": {"done_reason": "length", "eval_count": 30, "load_duration": 2_000_000}}
    cold = {"server": {"done_reason": "stop", "load_duration": 2_128_000_000}}
    assert server_notes(cut) == ["reply cut at num_predict: 30 tokens"]
    assert server_notes(cold) == ["cold start: the server spent 2.128 s loading the model"]
    assert server_notes({"server": {"done_reason": "length"}}) == ["reply cut at num_predict"]
    for nothing in ({}, {"server": None}, {"server": "x"}, [], "text", {"server": {"x": 1}}):
        assert server_notes(nothing) == []
    assert server_notes({"server": {"load_duration": True, "eval_count": "30"}}) == []
