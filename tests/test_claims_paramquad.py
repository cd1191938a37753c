"""Quadratic forms with variable coefficients detected without via= (workbench/claims/paramquad.py)."""
import copy

import casadi as ca

from workbench.claims import Inequality, Domain, verify_certificate


def _young(factor):
    d = Domain("e1, e2 in [-1, 1]^2, lambda in [0.5, 50], z in [-1, 1]^6 (a term that cancels)")
    e1, e2 = d.var("e1", 2, -1, 1), d.var("e2", 2, -1, 1)
    lam, z = d.var("lambda", 1, 0.5, 50), d.var("z", 6, -1, 1)
    noise = ca.sin(z[0]) * z[1] + z[2] * z[3] * z[4] * z[5]  # on both sides: > 8 variables, no interval search
    lhs = ca.dot(e1, e2) + noise
    rhs = factor * lam * ca.dot(e1, e1) + ca.dot(e2, e2) / (2 * lam) + noise
    return Inequality(f"paramquad/young-{factor}", "e1^T e2 <= c lambda e1^T e1 + e2^T e2/(2 lambda)", lhs, rhs, d)


def test_young_inequality_proven_and_replayed():
    c = _young(0.5)  # a perfect square: P(lambda) = [[lambda/2, -1/2], [-1/2, 1/(2 lambda)]] (x) I, singular
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", v.evidence
    data = v.certificate["data"]
    assert data["route"] == "parametric-quadratic" and data["variables"] == ["e1[0]", "e1[1]", "e2[0]", "e2[1]"]
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["variables"] = bad["data"]["variables"][:3]
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    row = next(r for b in bad["data"]["psd"]["data"]["blocks"] for r in b["minors"] if r["factors"])
    row["factors"][0]["sign"] = -row["factors"][0]["sign"]
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["identity"]["method"] = "structural-zero"
    assert not verify_certificate(c, bad)


def test_too_weak_bound_fails_with_confirmed_counterexample():
    v = _young(0.25).evaluate()  # P(lambda) indefinite: e1 = e2 / lambda gives lhs > rhs
    assert v.verdict == "fails", v.evidence
    assert v.counterexample and "high_precision" in v.counterexample, v.counterexample
