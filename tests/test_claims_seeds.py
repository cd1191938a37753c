"""No seed dependence: every khan2015 claim gets the same verdict under 10 seeds.

Claims decided by a seed-free method (a certificate, exact evaluation of constants, an
interval or exact-LDL counterexample) are deterministic by construction; the test checks
that flag and re-runs the others -- the sampling-decided ones -- under 10 further seeds
with reduced budgets (40 samples, 1 IPOPT start; the proof search, which is seed-free
and already failed for them, is skipped).
"""
from __future__ import annotations

import pytest

from workbench.claims import counts, load_claims, verify_certificate

SEEDS = [1, 2, 3, 5, 8, 13, 21, 34, 55, 89]


@pytest.fixture(scope="module")
def baseline():
    claims = load_claims("khan2015")
    return [(c, c.evaluate()) for c in claims]


def test_deterministic_flag(baseline):
    for c, v in baseline:
        if v.proven:
            assert v.evidence["deterministic"], c.id
            assert v.certificate is not None, c.id
        else:
            assert v.certificate is None, c.id


def test_every_khan2015_certificate_rechecks(baseline):
    bad = [c.id for c, v in baseline if v.proven and not verify_certificate(c, v.certificate)]
    assert not bad, bad
    k = counts(baseline)
    # the audit's goal: at least 80 % of the holds proven
    assert k["proven"] >= 0.8 * k["holds"], k


def test_every_khan2015_failure_is_confirmed(baseline):
    for c, v in baseline:
        if v.verdict == "fails":
            hp = (v.counterexample or {}).get("high_precision")
            assert hp, f"{c.id}: a failure without a high-precision confirmation"


def test_same_verdict_under_ten_seeds(baseline):
    moving = [(c, v) for c, v in baseline if not v.evidence["deterministic"]]
    assert moving, "expected some sampling-decided claims"
    bad = []
    for c, v in moving:
        c.samples, c.starts, c.prove = 40, 1, False
        for s in SEEDS:
            c.seed = s
            w = c.evaluate()
            if w.verdict != v.verdict:
                bad.append(f"{c.id}: seed {s} gives {w.verdict}, default seed {v.verdict}")
    assert not bad, "\n".join(bad)
