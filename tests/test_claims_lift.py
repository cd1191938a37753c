"""Guarded norms as lifted variables (workbench/claims/lift.py): a bound through ||v||, v^T v
and a law's guarded norm proven with a replayable certificate; a bound without its margin
fails with a confirmed counterexample; a tampered certificate fails the replay."""
import copy

import casadi as ca

from workbench.claims import Domain, Inequality, verify_certificate


def _norm(v):
    # the controllers' guarded norm (derivations/khan2015/controller.py): finite derivative at 0
    ss = ca.dot(v, v)
    pos = ss > 0
    return ca.if_else(pos, ca.sqrt(ca.if_else(pos, ss, 1)), 0)


def _claim(margin, strict=False):
    """-v^T tau <= -a ||v|| + margin delta(t), tau = a^2 v/(a ||v|| + delta(t)) (a robust term),
    v = y + 3 z over y, z in [-1, 1]^2: the slack is delta^2/(a ||v|| + delta) > 0 (as small as 1e-4)."""
    d = Domain("y, z in [-1, 1]^2, a in [0, 5], t in [0, 15]")
    y, z = d.var("y", 2, -1, 1), d.var("z", 2, -1, 1)
    a, t = d.var("a", 1, 0, 5), d.var("t", 1, 0, 15)
    v = y + 3 * z
    dl = 0.2 * ca.exp(-0.1 * t) / 3
    tau = a**2 * v / (a * _norm(v) + dl)
    return Inequality(f"lift/margin-{margin}", "-v^T tau <= -a ||v|| + c delta", -ca.dot(v, tau), -a * _norm(v) + margin * dl, d, strict=strict)


def test_guarded_norm_bound_proven_and_replayed():
    c = _claim(1.0)
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.method == "lifted-norms", v.evidence
    data = v.certificate["data"]
    assert data["guards"] == 1 and [k["case"] for k in data["cases"]] == [[True], [False]], data
    assert all(k["signs"][0] * k["signs"][1] == -1 for k in data["cases"])
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["cases"][0]["N"] = "-1"
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["cases"] = bad["data"]["cases"][:1]  # the ||v|| = 0 case left out
    assert not verify_certificate(c, bad)


def test_strict_claim_proven_only_with_a_margin():
    v = _claim(1.0, strict=True).evaluate()
    assert v.verdict == "holds" and v.method == "lifted-norms", v.evidence
    # no margin: -v^T tau + a ||v|| = a ||v|| delta/(a ||v|| + delta) > 0 wherever a v != 0
    c = _claim(0.0)
    w = c.evaluate()
    assert w.verdict == "fails", (w.evidence, c.seed)
    assert w.counterexample and "high_precision" in w.counterexample, w.counterexample


def test_squared_norm_read_as_the_lifted_variable():
    # ||v||^2 (v^T v) against the norm of the same vector: (||v|| - 1)^2 + 1/10 > 0, exact in l = ||v||
    d = Domain("y in [-2, 2]^3")
    y = d.var("y", 3, -2, 2)
    c = Inequality("lift/square", "2 ||y|| < y^T y + 1.1", 2 * _norm(y), ca.dot(y, y) + 1.1, d, strict=True)
    v = c.evaluate()
    assert v.verdict == "holds" and v.method == "lifted-norms", v.evidence
    assert verify_certificate(c, v.certificate)


def test_norm_2_of_a_sum_of_squares_lifted_without_a_guard():
    # casadi.norm_2: sqrt(v^T v) with no guard; both cases (||v|| > 0, v = 0) are read
    d = Domain("y, z in [-1, 1]^2, a in [0.5, 2]")
    y, z, a = d.var("y", 2, -1, 1), d.var("z", 2, -1, 1), d.var("a", 1, 0.5, 2)
    v = y - 2 * z
    c = Inequality("lift/norm_2", "a ||v||^2/(||v|| + 1) < a ||v|| + 1/10", a * ca.dot(v, v) / (ca.norm_2(v) + 1), a * ca.norm_2(v) + 0.1, d, strict=True)
    w = c.evaluate()
    assert w.verdict == "holds" and w.method == "lifted-norms", w.evidence
    assert [k["case"] for k in w.certificate["data"]["cases"]] == [[True], [False]]
    assert verify_certificate(c, w.certificate)


def test_norm_of_a_configuration_dependent_vector():
    # ||J(q) y|| with sin/cos of q: the Groebner basis holds s^2 + c^2 - 1 and l^2 - |J y|^2
    d = Domain("q in [-3, 3], y in [-1, 1]^2, a in [0, 3]")
    q, y, a = d.var("q", 1, -3, 3), d.var("y", 2, -1, 1), d.var("a", 1, 0, 3)
    J = ca.vertcat(ca.horzcat(-ca.sin(q), 0), ca.horzcat(ca.cos(q), 1))
    v = ca.mtimes(J, y)
    lhs = -(a**2) * ca.dot(v, v) / (a * _norm(v) + 0.05)
    c = Inequality("lift/jacobian", "-a^2 |J y|^2/(a |J y| + d) < -a |J y| + d", lhs, -a * _norm(v) + 0.05, d, strict=True)
    w = c.evaluate()
    assert w.verdict == "holds" and w.method == "lifted-norms", w.evidence
    assert verify_certificate(c, w.certificate)
