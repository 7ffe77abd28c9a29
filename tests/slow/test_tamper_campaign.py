"""Reduced tamper campaign, in the normal suite: no mutant is accepted as identical, signed
or not.

The full campaign is ``python -m tools.campaigns.tamper`` (about 2,300 mutants of four
traces, every class as is and re-chained); its figures are in README "Guarantees". Here:
one mutant per class, mode and source, on the policy stop-sign golden trace and a
real-clock oracle run.
"""

from __future__ import annotations

from tools.campaigns import tamper


def test_reduced_tamper_campaign() -> None:
    report = tamper.run(per_class=1, seed=5, sources=("stop_sign-policy-beginner", "oracle-real"))
    table = report.table()
    assert set(table) == set(tamper.CLASSES)
    assert len(report.results) >= 90
    assert sum(r.rechained for r in report.results) >= 40
    assert not report.errors, [(r.cls, r.detail, r.label, r.message) for r in report.errors]
    assert not report.accepted, [(r.source, r.cls, r.detail) for r in report.accepted]
    assert {r.code for r in report.results} == {1, 2}


#: The classes the unsigned campaign runs as is only: re-chained, they are consistent traces
#: of another run (an input the program never observes changed), for a signature to tell.
CONSISTENT = {
    "duration_ns ±1 ns..40 ms",
    "duration_ns of a timed call",
    "reply tokens",
    "clock value ±1 ns..40 ms",
    "manifest config value",
    "manifest clock relabelled real",
}


def test_reduced_signed_tamper_campaign() -> None:
    report = tamper.run(
        per_class=1, seed=5, sources=("stop_sign-policy-beginner", "oracle-real"), signed=True
    )
    assert set(report.table()) == set(tamper.CLASSES)
    assert not report.errors, [(r.cls, r.detail, r.label, r.message) for r in report.errors]
    assert not report.accepted, [(r.source, r.cls, r.forgery, r.detail) for r in report.accepted]
    assert len(report.results) >= 250
    # Every re-chained mutant is tried with the signatures kept, patched, re-signed by the
    # forger's key and stripped.
    rechained = [r for r in report.results if r.rechained]
    assert {r.forgery for r in rechained} == set(tamper.FORGERIES)
    # The consistent forgeries: the replay alone accepts them, the signature check does not.
    consistent = report.consistent
    assert all(r.by_signature and r.code in (1, 2) for r in consistent)
    assert {r.cls for r in consistent} >= CONSISTENT
    for cls in CONSISTENT:
        assert {r.forgery for r in consistent if r.cls == cls} == set(tamper.FORGERIES), cls
    # A stripped trace is refused as unsigned (exit 2); the others fail at a checkpoint.
    assert {r.code for r in consistent if r.forgery == "strip"} == {2}
    assert {r.code for r in consistent if r.forgery != "strip"} == {1}
