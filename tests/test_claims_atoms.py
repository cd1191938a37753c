"""Uninterpreted atoms and short-rational constants in the identity test (workbench/claims/atoms.py).

A residual with ``exp``, a guarded norm ``if_else(s > 0, sqrt(s), 0)`` or decimal gains folded
by CasADi (``2/0.06``) is proven when it vanishes for every function in place of those
operations; a false variant still fails with a confirmed counterexample, and a tampered
certificate fails replay.
"""
import copy
import math
from fractions import Fraction

import casadi as ca

from workbench.claims import Domain, Identity, LyapunovStep, verify_certificate
from workbench.claims.atoms import snap
from workbench.claims.identity_test import identity_test


def _norm(v):
    ss = ca.dot(v, v)
    pos = ss > 0
    return ca.if_else(pos, ca.sqrt(ca.if_else(pos, ss, 1)), 0)


def _domain():
    d = Domain("t in [0, 5], x in [-1, 1], y in [-1, 1]^2, a in [0, 2]")
    return d, d.var("t", 1, 0, 5), d.var("x", 1, -1, 1), d.var("y", 2, -1, 1), d.var("a", 1, 0, 2)


def test_norm_and_exp_identity_proven_and_replayed():
    d, t, x, y, a = _domain()
    E, n = 0.2 * ca.exp(-0.1 * t), _norm(y)
    lhs = E * (n * x + 1) / (n * a + E / 3)
    rhs = x * n * E / (n * a + E / 3) + E / (a * n + E / 3)
    c = Identity("atoms/true", "the same norm and exp on both sides", lhs, rhs, d)
    v = c.evaluate()
    assert v.label == "holds (proven: identity-test)", v.evidence
    data = v.certificate["data"]
    assert data["atoms"] is True and {"exp", "sqrt", "indicator"} <= set(data["bounds"]["atoms"])
    assert data["bounds"]["atom_collision_degree"] > 0
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["bounds"]["atom_collision_degree"] = 0
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["atoms"] = False
    assert not verify_certificate(c, bad)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["points"][0]["x"][1] = str(int(bad["data"]["points"][0]["x"][1]) + 1)
    assert not verify_certificate(c, bad)


def test_false_variant_fails_with_confirmed_counterexample():
    d, t, x, y, a = _domain()
    n = _norm(y)
    c = Identity("atoms/false", "a wrong factor 1 + x/100", ca.exp(-t) * n, ca.exp(-t) * n * (1 + 0.01 * x), d)
    v = c.evaluate()
    assert v.verdict == "fails", v.evidence
    assert v.counterexample and "high_precision" in v.counterexample, v.counterexample


def test_adaptation_step_with_decimal_gain_proven():
    """d/dt (a_true - ahat)^2 / (2 gamma) along ahat_dot = gamma ||y||: CasADi folds 2/0.06."""
    d, t, x, y, a = _domain()
    gamma = 0.03
    ahat_dot = gamma * _norm(y)
    c = LyapunovStep("atoms/adaptation", "Udot = -(a - x) ||y||", (a - x) ** 2 / (2 * gamma), [(x, ahat_dot)], -(a - x) * _norm(y), "==", d)
    v = c.evaluate()
    assert v.label == "holds (proven: identity-test)", v.evidence
    data = v.certificate["data"]
    assert data.get("constants_snapped") and data["bounds"]["constants_snapped"]["33.333333333333336"] == "100/3"
    assert verify_certificate(c, v.certificate)
    bad = copy.deepcopy(v.certificate)
    bad["data"]["constants_snapped"] = False
    assert not verify_certificate(c, bad)


def test_snap_reads_decimals_not_arbitrary_floats():
    assert snap(0.03) == Fraction(3, 100) and snap(2 / 0.06) == Fraction(100, 3)
    assert snap(0.5) == Fraction(1, 2)
    assert snap(1e-8) == Fraction(1, 10**8) and snap(1 / 1e8) == Fraction(1, 10**8)  # a short decimal
    assert snap(-1.00000001) == Fraction(-100000001, 10**8)
    assert snap(math.pi) == Fraction(math.pi)  # 355/113 is 2.7e-7 away: not a rounding of it
    assert snap(0.333333333333333) == Fraction(0.333333333333333)  # 15 digits: 6 ulp from 1/3


def test_plain_rational_identity_keeps_its_certificate():
    d, t, x, y, a = _domain()
    ok, cert = identity_test((x + a) ** 2 - x * x - 2 * x * a - a * a, d)
    assert ok is True and "atoms" not in cert["data"] and "constants_snapped" not in cert["data"]


def test_decimal_constants_read_as_the_numbers_they_denote():
    d, t, x, y, a = _domain()
    ok, cert = identity_test(0.1 * 3 * x - 0.3 * x, d, seed=3)
    assert ok is True and cert["data"]["constants_snapped"] is True, cert
    ok, why = identity_test(0.1 * 3 * x - 0.31 * x, d, seed=3)
    assert ok is False and "not a counterexample" in why, why
