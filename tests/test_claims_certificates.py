"""Certificates of the claims engine: every method's certificate re-verified by the
independent checker, tampered certificates rejected, and counterexamples confirmed in
ball arithmetic. Oracles: closed forms of small systems, exact rationals, numpy."""
from __future__ import annotations

import copy
import json
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

from workbench.claims import (
    Cond,
    Condition,
    Definiteness,
    Domain,
    Identity,
    Inequality,
    LyapunovLMI,
    LyapunovStep,
    record,
    table,
    verify_certificate,
)
from workbench.claims import certify as cert


def _young(n=2):
    d = Domain("Young")
    a, b = d.var("a", n, -1, 1), d.var("b", n, -1, 1)
    lam = d.var("lambda", 1, 0.1, 10)
    return Inequality("young", "a.b <= lam/2 a.a + b.b/(2 lam)", ca.dot(a, b), lam / 2 * ca.dot(a, a) + ca.dot(b, b) / (2 * lam), d)


def test_polynomial_reduction_certificate_and_recheck():
    d = Domain("trig")
    q = d.var("q", 2, -np.pi, np.pi)
    l1, l2 = d.var("l1", 1, 0.1, 2), d.var("l2", 1, 0.1, 2)
    # |p|^2 of a two-link tip = l1^2 + l2^2 + 2 l1 l2 cos q2 (needs sin^2 + cos^2 = 1 and angle addition)
    px = l1 * ca.cos(q[0]) + l2 * ca.cos(q[0] + q[1])
    py = l1 * ca.sin(q[0]) + l2 * ca.sin(q[0] + q[1])
    c = Identity("tip", "|p|^2", px**2 + py**2, l1**2 + l2**2 + 2 * l1 * l2 * ca.cos(q[1]), d, exact=False)
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "polynomial-reduction", v
    assert verify_certificate(c, v.certificate)
    wrong = Identity("tip-wrong", "|p|^2 with a sign error", px**2 + py**2, l1**2 + l2**2 - 2 * l1 * l2 * ca.cos(q[1]), d)
    w = wrong.evaluate()
    assert w.verdict == "fails" and not w.proven and w.certificate is None
    assert w.counterexample["high_precision"]["relative_residual_lower_bound"] > 1e-9


def test_sqrt_atoms_reduce():
    d = Domain("norm")
    x = d.var("x", 3, -2, 2)
    n = ca.sqrt(ca.sumsqr(x))
    c = Identity("norm", "||x||^2 = x.x and ||x|| x/||x|| ...", ca.vertcat(n * n, n**3), ca.vertcat(ca.sumsqr(x), ca.sumsqr(x) * n), d)
    v = c.evaluate()
    assert v.proven, v.evidence


def test_ldl_exact_certificate_and_witness():
    H = np.array([[1.0 / (i + j + 1) for j in range(8)] for i in range(8)])
    c = Definiteness("hilbert8", "8x8 Hilbert PD", ca.DM(H), "pd")
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "ldl-exact"
    assert verify_certificate(c, v.certificate)
    # an indefinite matrix: the exact witness u has u^T P u <= 0 (re-computed here in rationals)
    P = np.array([[2.0, 3.0], [3.0, 2.0]])
    w = Definiteness("indef", "", ca.DM(P), "pd").evaluate()
    assert w.verdict == "fails"
    u = [Fraction(s) for s in w.counterexample["exact"]["u"]]
    Pf = [[Fraction(a) for a in row] for row in P]
    assert sum(u[i] * Pf[i][j] * u[j] for i in range(2) for j in range(2)) <= 0
    # psd with a zero pivot holds exactly; pd does not
    Z = np.array([[1.0, 1.0], [1.0, 1.0]])
    assert Definiteness("psd", "", ca.DM(Z), "psd").evaluate().proven
    assert Definiteness("pd0", "", ca.DM(Z), "pd").evaluate().verdict == "fails"


def test_interval_certificate_replay_and_tamper():
    import base64
    import zlib

    d = Domain("q box")
    q = d.var("q", 1, -np.pi, np.pi)
    M = ca.blockcat([[3 + 2 * ca.cos(q), 1 + ca.cos(q)], [1 + ca.cos(q), 1]])  # det = 2 + 0 > 0
    c = Definiteness("M", "two-link M PD", M, "pd", d)
    v = c.evaluate()
    assert v.proven and v.certificate["method"] == "interval", v.evidence
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["tree_zlib_b64"] = base64.b64encode(zlib.compress(b"0")).decode()  # one leaf: the whole box
    assert not verify_certificate(c, bad)


def test_sos_certificate_and_tamper():
    c = _young()
    v = c.evaluate()
    assert v.proven and v.certificate["method"] == "sos", v.evidence
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["gram"][0][0] = str(Fraction(bad["data"]["gram"][0][0]) + 1)
    assert not verify_certificate(c, bad)
    # the printed (false) variant has no certificate and a confirmed counterexample
    d = c.domain
    a, b = d.vars[0].sym, d.vars[1].sym
    lam = d.vars[2].sym
    f = Inequality("young-wrong", "", ca.dot(a, b), lam / 4 * ca.dot(a, a) + ca.dot(b, b) / (4 * lam), d).evaluate()
    assert f.verdict == "fails" and f.counterexample["high_precision"]["relative_violation_lower_bound"] > 1e-9


def test_lmi_certificate_and_refutation():
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    c = LyapunovLMI("hurwitz", "exists P > 0, A^T P + P A < 0", A)
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven
    P = np.asarray(v.certificate["data"]["P"])
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(np.linalg.eigvalsh(A.T @ P + P @ A) < 0)
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["P"] = (-P).tolist()
    assert not verify_certificate(c, bad)
    u = LyapunovLMI("unstable", "", np.array([[0.1, 1.0], [0.0, -1.0]])).evaluate()
    assert u.verdict == "fails" and u.counterexample["high_precision"]["real_part_lower_bound"] >= 0


def test_condition_items_and_hurwitz_cond():
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])
    c = Condition("c", "", [Cond("k > 0", 2.0, ">", 0.0), Cond("poles", lambda: (float(np.max(np.linalg.eigvals(A).real)), {}), "<", 0.0, hurwitz=A)])
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "items"
    assert verify_certificate(c, v.certificate)
    plain = Condition("c2", "", [Cond("poles", lambda: (-1.0, {}), "<", 0.0)]).evaluate()
    assert plain.verdict == "holds" and not plain.proven and "external" in plain.evidence["not_proven"]


def test_json_and_table_contract():
    c = _young()
    v = c.evaluate()
    rec = json.loads(json.dumps(record(c, v)))
    assert rec["verdict"] == "holds" and rec["proven"] is True and rec["certificate"]["method"] == "sos"
    d = Domain("x")
    x = d.var("x", 8, -1, 1)
    un = Inequality("big", "", ca.sumsqr(ca.sin(x)), 8.5, d, samples=40, starts=1)
    vu = un.evaluate()
    assert vu.verdict == "holds"
    t = table([(c, v), (un, vu)])
    assert "holds (proven: sos)" in t
    if not vu.proven:
        assert "holds (unrefuted)" in t
    assert "proven," in t.splitlines()[-1] and "unrefuted" in t.splitlines()[-1]


def test_hp_eval_matches_double_and_is_rigorous():
    rng = np.random.default_rng(12)
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * ca.exp(x[1]) / (1 + x[2] ** 2), ca.sqrt(ca.sumsqr(x)), ca.fmax(x[0], x[1]))])
    for k in range(20):
        p = rng.uniform(-2, 2, 3)
        (vals,) = cert.hp_eval(f, p)
        ref = np.asarray(f(ca.DM(p))).ravel()
        for a, r in zip(vals, ref):
            assert abs(float(a.mid()) - r) <= 1e-14 * (1 + abs(r)), f"seed 12, draw {k}"
            assert float(a.rad()) < 1e-50 * (1 + abs(r))
