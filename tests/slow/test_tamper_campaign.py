"""Reduced tamper campaign, in the normal suite: no mutant is accepted as identical.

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
