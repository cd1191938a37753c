"""Decrease claims proven by a quadratic form detected automatically (no via=): identity + exact PSD."""
import copy

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Inequality, LyapunovStep, Quadratic, verify_certificate


def _pd(printed=lambda qd: 0, relation="<=", robot="thesis-arm", constants=False, via=None, seed=None):
    """PD + gravity on ``robot``: V = 1/2 qd^T M qd + 1/2 e^T Kp e has Vdot = -qd^T Kd qd (Kd = 5 I)."""
    rob = wb.load_robot(robot)
    n = rob.nv
    d = Domain("q, q_des in [-pi, pi]^n, qd in [-3, 3]^n")
    q, qd, qdes = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -3, 3), d.var("q_des", n, -np.pi, np.pi)
    e = qdes - q
    if constants:  # placements, inertias and gravity as symbols (a point box): a formal identity
        sk = rob.symbolic("constants")
        k0 = sk.parameterization.nominal["kappa"]
        kappa = d.var("kappa", k0.size, k0, k0)
        M, qdd = sk.M(q, kappa), sk.aba(q, qd, sk.g(q, kappa) + 30.0 * e - 5.0 * qd, kappa)
    else:
        sym = rob.symbolic()
        M = sym.M(q)
        qdd = ca.solve(M, sym.g(q) + 30.0 * e - 5.0 * qd - sym.h(q, qd))
    V = 0.5 * qd.T @ M @ qd + 15.0 * ca.dot(e, e)
    kw = {} if seed is None else {"seed": seed}
    return LyapunovStep("pd/decrease", "Vdot <= printed", V, [(q, qd), (qd, qdd)], printed(qd), relation, d,
                        samples=60, starts=1, via=None if via is None else via(qd), **kw)


def _detected(v):
    return v.proven and v.certificate["method"] == "composition" and "detected" in v.certificate["data"]


def test_pd_decrease_proven_without_via_and_replayed():
    c = _pd()
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", (c.seed, v.evidence)
    data = v.certificate["data"]
    assert data["variables"] == ["qd[0]", "qd[1]"] and data["P"] == [["5", "0"], ["0", "5"]], (c.seed, data)
    assert data["detected"]["P_from"].startswith("exact polarization") and data["sense"] == "psd"
    assert "other_routes" in v.evidence, "the routes tried first are named"
    assert verify_certificate(c, v.certificate), f"seed {c.seed}"
    for P in ([["10", "0"], ["0", "10"]], [["5", "1"], ["1", "5"]], [["5", "0"], ["0", "-5"]]):
        t = copy.deepcopy(v.certificate)
        t["data"]["P"] = P
        assert not verify_certificate(c, t), f"a certificate with a tampered P {P} must be rejected (seed {c.seed})"
    t = copy.deepcopy(v.certificate)
    t["data"]["variables"] = ["q[0]", "q[1]"]
    assert not verify_certificate(c, t), "a certificate naming other variables must be rejected"
    # the certificate is for this claim: another printed bound rejects it
    assert not verify_certificate(_pd(lambda qd: -ca.dot(qd, qd)), v.certificate)


def test_six_dof_decrease_with_a_smaller_bound():
    # UR5, 6 joints, > 100 variables (kappa): no interval or SOS route; Vdot <= -qd^T (4 I) qd
    c = _pd(lambda qd: -4.0 * ca.dot(qd, qd), robot="ur5", constants=True)
    v = c.evaluate()
    assert _detected(v), (c.seed, v.evidence)
    assert v.certificate["data"]["P"] == [["1" if i == j else "0" for j in range(6)] for i in range(6)], v.certificate["data"]["P"]
    assert "not tried" in v.evidence["other_routes"]
    assert verify_certificate(c, v.certificate), f"seed {c.seed}"
    t = copy.deepcopy(v.certificate)
    t["data"]["P"][0][0] = "2"
    assert not verify_certificate(c, t), f"tampered P accepted (seed {c.seed})"


def test_a_bound_that_is_too_tight_is_never_proven():
    # Vdot = -5 qd^T qd <= -6 qd^T qd is false: P = -I is not PSD; the sampled counterexample decides
    c = _pd(lambda qd: -6.0 * ca.dot(qd, qd))
    v = c.evaluate()
    assert v.verdict == "fails" and not v.proven, (c.seed, v.label)


def test_not_psd_falls_back_with_evidence():
    # x1^2 <= x0^2 + x2^2 + ... + x9^2 on {x0^2 >= 2 x1^2} (10 variables used: no interval
    # search): true, but P = diag(1, -1, 1, ..., 1) is indefinite
    d = Domain("x in [-1, 1]^10, x0^2 >= 2 x1^2")
    x = d.var("x", 10, -1, 1)
    d.require(x[0] ** 2 - 2 * x[1] ** 2, 0.0)
    c = Inequality("cone", "x1^2 <= x0^2 + sum x_i^2", x[1] ** 2, x[0] ** 2 + ca.sumsqr(x[2:]), d, samples=80, starts=1)
    v = c.evaluate()
    assert not _detected(v), (c.seed, v.label)
    assert "not positive semidefinite" in v.evidence.get("detected_quadratic", ""), (c.seed, v.evidence)


def test_wrong_guess_falls_back():
    # x0^2 + 1e-3 sin(x1)^2 is no quadratic form: the homogeneity test rejects it
    d = Domain("x in [-1, 1]^10")
    x = d.var("x", 10, -1, 1)
    r = x[0] ** 2 + ca.sin(x[1]) ** 2 * 1e-3  # not a quadratic form (homogeneity fails)
    from workbench.claims.autoquad import detect_quadratic

    c = Inequality("not-a-form", "-r <= 0", -r, 0, d, samples=80, starts=1)
    idx, note, _ = detect_quadratic(c)
    assert idx is None and "homogeneous" in note, (c.seed, note)
    v = c.evaluate()
    assert not _detected(v) and "detected_quadratic" not in v.evidence, (c.seed, v.label, v.evidence)


def test_strict_on_a_domain_containing_zero_is_not_proven_this_way():
    c = _pd(lambda qd: -4.0 * ca.dot(qd, qd), relation="<")
    v = c.evaluate()
    assert v.verdict != "holds", f"Vdot = printed = 0 at qd = 0: a strict decrease never holds at a zero margin (seed {c.seed})"
    # the route itself, on a strict Inequality with P > 0: refused, x = 0 is in the domain
    from workbench.claims.autoquad import try_detected

    d = Domain("x in [-1, 1]^10")
    x = d.var("x", 10, -1, 1)
    A = np.diag(np.arange(1.0, 11.0))
    c = Inequality("strict", "-x^T A x < 0", -ca.mtimes([x.T, ca.DM(A), x]), 0, d, strict=True, samples=80, starts=1)
    w, note = try_detected(c)
    assert w is None and "lies in the domain" in note, (c.seed, note)
    assert c.evaluate().verdict != "holds", f"zero margin at x = 0 (seed {c.seed})"


def test_strict_on_a_punctured_domain_is_proven():
    d = Domain("x in [-1, 1]^10 minus x = 0")
    x = d.var("x", 10, -1, 1)
    d.punctured(x)
    A = np.eye(10) + 0.25 * (np.eye(10, k=1) + np.eye(10, k=-1))  # tridiagonal, positive definite
    c = Inequality("strict-punctured", "-x^T A x < 0 for x != 0", -ca.mtimes([x.T, ca.DM(A), x]), 0, d, strict=True, samples=80, starts=1)
    v = c.evaluate()
    assert _detected(v) and v.certificate["data"]["sense"] == "pd", (c.seed, v.evidence)
    assert "punctured" in v.certificate["data"]["detected"]["nonzero"]
    assert verify_certificate(c, v.certificate)
    # the same certificate on the unpunctured domain is rejected (x = 0 is in it)
    d2 = Domain("x in [-1, 1]^10")
    y = d2.var("x", 10, -1, 1)
    c2 = Inequality("strict-punctured", "-x^T A x < 0", -ca.mtimes([y.T, ca.DM(A), y]), 0, d2, strict=True)
    assert not verify_certificate(c2, v.certificate)


def test_products_of_gains_are_exact():
    # s = ed + l e with l = 0.1 (not a dyadic rational): P = K [1, l; l, l^2] has entries that
    # are no doubles; exact polarization gives them exactly, the identity is exact
    # (the SOS route proves this polynomial claim first: the route is called directly)
    from workbench.claims.autoquad import try_detected

    d = Domain("e, ed in [-1, 1]^5 each")
    e, ed = d.var("e", 5, -1, 1), d.var("ed", 5, -1, 1)
    s = ed + 0.1 * e
    c = Inequality("sliding", "-s^T K s <= 0", -0.7 * ca.dot(s, s), 0, d, samples=80, starts=1)
    v, note = try_detected(c)
    assert v is not None, (c.seed, note)
    assert _detected(v), (c.seed, v.evidence)
    P = v.certificate["data"]["P"]
    assert any("/" in p and len(p) > 30 for row in P for p in row), "entries are the exact products of the doubles"
    assert verify_certificate(c, v.certificate)


def test_explicit_via_is_unchanged():
    # the explicit certificate (floats, no detected field) with the right P
    c = _pd(via=lambda qd: Quadratic(qd, 5.0 * np.eye(2)))
    v = c.evaluate()
    assert v.label == "holds (proven: composition)" and "detected" not in v.certificate["data"], v.certificate["data"].keys()
    assert v.certificate["data"]["P"] == [[5.0, 0.0], [0.0, 5.0]]
    assert verify_certificate(c, v.certificate)
    # a wrong explicit P: no composition proof (the automatic route is not tried behind a via=)
    w = _pd(via=lambda qd: Quadratic(qd, 10.0 * np.eye(2))).evaluate()
    assert not (w.proven and w.certificate["method"] == "composition"), w.label
    assert "identity" in w.evidence["composition"] and "detected_quadratic" not in w.evidence


def test_wrong_guess_identity_false_falls_back():
    # r = |x|^2 + 1e-12 exp(x1) passes the float tests (the exp term is below their tolerances)
    # but is no quadratic form: the identity part is not proven, the claim stays unrefuted
    d = Domain("x in [-1, 1]^10")
    x = d.var("x", 10, -1, 1)
    c = Inequality("almost-a-form", "-r <= 0", -(ca.sumsqr(x) + 1e-12 * ca.exp(x[1])), 0, d, samples=80, starts=1)
    v = c.evaluate()
    assert v.label == "holds (unrefuted)", (c.seed, v.label)
    assert "identity" in v.evidence["detected_quadratic"] and "not proven" in v.evidence["detected_quadratic"], (c.seed, v.evidence)


def test_exact_term_reads_back_exactly():
    # the SX coefficient, walked in exact rationals at x = 1, is the rational itself
    from fractions import Fraction

    from workbench.claims.quadratic import exact_term
    from workbench.claims.walk import ExactBackend, walk

    x = ca.SX.sym("x")
    for c in (Fraction(5), Fraction(1, 3), Fraction(0.1) ** 2 * Fraction(0.7), Fraction(2**80 + 1, 8), -Fraction(0.3) ** 3):
        f = ca.Function("t", [x], [exact_term(c, x)])
        assert walk(f, [[Fraction(1)]], ExactBackend())[0][0] == c, c
