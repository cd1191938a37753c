"""Definiteness on a box by exact leading principal minors, block by block (workbench/claims/minors.py)."""
import copy

import casadi as ca

from workbench.claims import Definiteness, Domain, verify_certificate


def _claim(lam_lo):
    d = Domain(f"k in [0.01, 20]^2, lambda in [{lam_lo}, 20]^2")
    k, lam = d.var("k", 2, 0.01, 20), d.var("lambda", 2, lam_lo, 20)
    K, L = ca.diag(k), ca.diag(lam)
    Q = ca.blockcat([[-L @ K @ L, K - L @ K], [K - K @ L, -K]])  # per joint k_i [[-l_i^2, 1 - l_i], [1 - l_i, -1]]
    return Definiteness(f"minors/lambda>{lam_lo}", "Q negative definite", Q, "nd", d)


def test_block_minors_prove_a_tight_condition_and_replay():
    c = _claim(0.51)  # det of each block k^2 (2 l - 1): margin 0.02 k^2 at the bound
    v = c.evaluate()
    assert v.label == "holds (proven: minors)", v.evidence
    data = v.certificate["data"]
    assert [b["indices"] for b in data["blocks"]] == [[0, 2], [1, 3]]
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["blocks"][0]["minors"][1]["factors"][0]["sign"] = -1
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["blocks"][1]["minors"][0]["coefficient"] = "2"
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["blocks"] = bad["data"]["blocks"][:1]
    assert not verify_certificate(c, bad)


def test_tree_tampering_fails_replay():
    d = Domain("kd in [0.01, 20]^2, l in [0.83, 3.6]^2")
    kd, lam = d.var("kd", 2, 0.01, 20), d.var("l", 2, 0.83, 3.6)
    K, L = ca.diag(kd), ca.diag(lam)
    # per joint kd [[l - 2 l^3, 3 (1 - l^2)/2], [3 (1 - l^2)/2, -l]]: det > 0 iff l^2 in (7 - sqrt 40, 7 + sqrt 40)
    Q = ca.blockcat([[K @ (L - 2 * L @ L @ L), 1.5 * K @ (ca.SX.eye(2) - L @ L)], [1.5 * K @ (ca.SX.eye(2) - L @ L), -K @ L]])
    c = Definiteness("minors/quartic", "Q negative definite", Q, "nd", d)
    v = c.evaluate()
    assert v.label == "holds (proven: minors)", v.evidence
    trees = [f["tree"] for b in v.certificate["data"]["blocks"] for m in b["minors"] for f in m["factors"]]
    assert any(len(t) > 1 for t in trees), trees  # the quartic factor needed bisection
    bad = copy.deepcopy(v.certificate)
    for b in bad["data"]["blocks"]:
        for m in b["minors"]:
            for f in m["factors"]:
                if len(f["tree"]) > 1:
                    f["tree"] = "L"
    assert not verify_certificate(c, bad)


def test_false_condition_fails_with_confirmed_counterexample():
    v = _claim(0.3).evaluate()  # 2 l - 1 < 0 for l < 1/2
    assert v.verdict == "fails", v.evidence
    assert v.counterexample and ("high_precision" in v.counterexample or "exact" in v.counterexample), v.counterexample
