"""The randomized identity test (Schwartz-Zippel mod large primes) and its certificates.

True identities (trig, rational, 6-7-DoF dynamics built twice from the same M and h) are
proven with ``identity-test`` certificates that replay; tampered certificates are rejected;
false identities on the panda and the UR5 (a term left out, gains swapped) come out ``fails``
with a counterexample confirmed in 200-bit ball arithmetic.
"""
import math
import copy

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench.claims import Domain, Identity, verify_certificate
from workbench.claims.identity_test import identity_test, verify_identity_test


def _dom(n=2):
    d = Domain("test box")
    x = d.var("x", n, -2.0, 2.0)
    return d, x


@pytest.mark.parametrize("name", ["double-angle", "addition", "offset", "rational", "negative-multiple"])
def test_true_identities_pass_and_replay(name):
    d, x = _dom(2)
    a, b = x[0], x[1]
    r = {
        "double-angle": ca.sin(2 * a) - 2 * ca.sin(a) * ca.cos(a),
        "addition": ca.cos(a + b) - (ca.cos(a) * ca.cos(b) - ca.sin(a) * ca.sin(b)),
        "offset": ca.sin(a + 0.5) ** 2 + ca.cos(a + 0.5) ** 2 - 1,
        "rational": (a**2 - b**2) / (a - b + 3) - (a + b) * (a - b) / (a - b + 3),
        "negative-multiple": ca.sin(-3 * a) + 3 * ca.sin(a) - 4 * ca.sin(a) ** 3,
    }[name]
    ok, c = identity_test(r, d, seed=7)
    assert ok is True, (name, c)
    assert c["method"] == "identity-test" and c["probabilistic"] is True
    assert c["data"]["error_probability"] < 2.0**-60, c["data"]["error_bound"]
    assert verify_identity_test(r, d, c)


@pytest.mark.parametrize("name", ["sign", "missing-term", "float-constant"])
def test_non_identities_are_non_zero(name):
    d, x = _dom(2)
    a, b = x[0], x[1]
    r = {
        "sign": ca.sin(2 * a) + 2 * ca.sin(a) * ca.cos(a),
        "missing-term": ca.cos(a + b) - ca.cos(a) * ca.cos(b),
        # pi * 3 folded in binary is not the rounding of a short rational: not a formal identity
        # (0.1 * 3 and 0.3 are: both read as 3/10, tests/test_claims_atoms.py)
        "float-constant": math.pi * 3 * a - math.nextafter(math.pi * 3, 0) * a,
    }[name]
    ok, why = identity_test(r, d, seed=3)
    assert ok is False, (name, why)
    assert "not a counterexample" in why


def test_unsupported_operations_fall_back():
    d, x = _dom(2)
    for r in (ca.fabs(x[0]) - x[1], ca.fmin(x[0], x[1]) * x[0],  # undecided on the box [-2, 2]^2 ca.sqrt(x[0] ** 2 + 1) - x[1], ca.atan2(x[0], x[1]) + x[0],
              ca.if_else(x[0] > 0, x[0], x[1]) - x[1], ca.sin(x[0] * x[1]) - x[0]):
        ok, why = identity_test(r, d, seed=1)
        assert ok is None and "not applicable" in why, why


def test_tampered_certificate_rejected():
    d, x = _dom(2)
    r = ca.sin(x[0] + x[1]) - ca.sin(x[0]) * ca.cos(x[1]) - ca.cos(x[0]) * ca.sin(x[1])
    ok, c = identity_test(r, d, seed=11)
    assert ok and verify_identity_test(r, d, c)
    t = copy.deepcopy(c)
    t["data"]["points"][0]["x"][0] = str(int(t["data"]["points"][0]["x"][0]) + 1)
    assert not verify_identity_test(r, d, t), "a changed point must be rejected"
    t = copy.deepcopy(c)
    t["data"]["bounds"]["degree_numerator"] = 1
    assert not verify_identity_test(r, d, t), "a smaller degree bound must be rejected"
    t = copy.deepcopy(c)
    t["data"]["error_probability"] = 1e-300
    assert not verify_identity_test(r, d, t), "a smaller error probability must be rejected"
    t = copy.deepcopy(c)
    t["data"]["points"], t["data"]["primes"] = t["data"]["points"][:1], t["data"]["primes"][:1]
    assert not verify_identity_test(r, d, t), "dropping points must be rejected"
    t = copy.deepcopy(c)
    from workbench.claims.identity_test import _draw

    pt = t["data"]["points"][1]
    p, xs, ts = _draw(11, pt["index"] + 1, d.nx, t["data"]["angles"], t["data"]["prime_bits"])
    t["data"]["points"][1] = {"index": pt["index"] + 1, "x": [str(v) for v in xs], "t": {k: str(v) for k, v in ts.items()}}
    t["data"]["primes"][1] = str(p)
    assert not verify_identity_test(r, d, t), "points picked past a defined one must be rejected"
    wrong = r + 1e-3 * x[0] * x[1]
    assert not verify_identity_test(wrong, d, c), "the certificate of a true identity must not verify a false one"


def _arm(name):
    robot = wb.load_robot(name)
    sym, n = robot.symbolic(), robot.nv
    d = Domain(f"{name}: q in [-pi, pi]^n, qd, v in [-2, 2]^n")
    q, qd, v = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2), d.var("v", n, -2, 2)
    return sym, n, d, q, qd, v


def _eliminate(M, b):
    """M^-1 b by Gaussian elimination without pivoting (M positive definite), in SX: no sqrt
    (``casadi.solve`` on SX is a QR with square roots, which the identity test leaves out)."""
    n = M.shape[0]
    A = [[M[i, j] for j in range(n)] for i in range(n)]
    y = [b[i] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            f = A[i][k] / A[k][k]
            A[i] = [A[i][j] - f * A[k][j] for j in range(n)]
            y[i] = y[i] - f * y[k]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((A[i][j] * x[j] for j in range(i + 1, n)), ca.SX(0))) / A[i][i]
    return ca.vertcat(*x)


def test_solve_and_inv_proven_through_their_square_roots():
    """casadi.solve / casadi.inv on SX are a QR with sqrt: every value is c * prod r_j, evaluated exactly."""
    sym, n, d, q, qd, v = _arm("ur5")
    M = sym.M(q)
    for r in (ca.solve(M, ca.mtimes(M, v)) - v, ca.mtimes(ca.inv(M), ca.mtimes(M, v)) - v):
        ok, c = identity_test(r, d, seed=2)
        assert ok is True and c["data"]["bounds"]["square_roots"] >= n, c
        assert verify_identity_test(r, d, c)
    ok, why = identity_test(ca.solve(M, ca.mtimes(M, v)) - 1.0000001 * v, d, seed=2)
    assert ok is False, why


def test_sqrt_that_does_not_cancel_falls_back():
    d = Domain("x in [1, 2]")
    x = d.var("x", 1, 1, 2)
    for r in (ca.sqrt(x) + x - 3, ca.sqrt(x * x + 1) - x, ca.sqrt(x) * ca.sqrt(2 * x) - ca.sqrt(2) * x):
        ok, why = identity_test(r, d, seed=1)
        assert ok is None and "sqrt" in why, why
    ok, c = identity_test(ca.sqrt(x) * ca.sqrt(x) - x, d, seed=1)   # r^2 = A: exact
    assert ok is True and verify_identity_test(ca.sqrt(x) * ca.sqrt(x) - x, d, c)
    ok, why = identity_test(ca.sqrt(x) * ca.sqrt(x) - 2 * x, d, seed=1)
    assert ok is False, why


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_large_arm_identity_proven_by_identity_test(robot):
    """M^-1 (M v + h - h) = v on a 6-7-DoF arm: beyond the polynomial reduction, proven at graph size."""
    sym, n, d, q, qd, v = _arm(robot)
    M, h = sym.M(q), sym.h(q, qd)
    qdd = _eliminate(M, ca.mtimes(M, v) + h - h)
    c = Identity(f"{robot}/inverse", "M^-1 (M v + h - h) = v", qdd, v, d, samples=20, starts=0, budget=0.5)
    out = c.evaluate()
    assert out.verdict == "holds" and out.proven, out.evidence
    assert out.certificate["method"] in ("identity-test", "polynomial-reduction"), out.certificate["method"]
    if out.certificate["method"] == "identity-test":
        assert out.label == "holds (proven: identity-test)"
        assert out.certificate["probabilistic"] is True
        assert "probabilistic" in out.evidence["proof_kind"]
    assert verify_certificate(c, out.certificate)


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("mistake", ["gravity-left-out", "gains-swapped"])
def test_false_identity_on_large_arm_fails_confirmed(robot, mistake):
    """Computed torque with a mistake: the error-dynamics identity fails, confirmed in 200 bits."""
    sym, n, d, q, qd, v = _arm(robot)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    Kp, Kd = 100.0 * np.eye(n), 20.0 * np.eye(n)
    e, ed = qr - q, qrd - qd
    M, h = sym.M(q), sym.h(q, qd)
    if mistake == "gains-swapped":
        tau = ca.mtimes(M, qrdd + ca.mtimes(Kp, ed) + ca.mtimes(Kd, e)) + h
    else:
        tau = ca.mtimes(M, qrdd + ca.mtimes(Kd, ed) + ca.mtimes(Kp, e)) + h - sym.g(q)
    qdd = _eliminate(M, tau - h)
    res = (qrdd - qdd) + ca.mtimes(Kd, ed) + ca.mtimes(Kp, e)
    c = Identity(f"{robot}/{mistake}", "edd + Kd ed + Kp e = 0", res, ca.DM.zeros(n), d, samples=30, starts=1, budget=0.5)
    out = c.evaluate()
    assert out.verdict == "fails", (robot, mistake, out.evidence)
    ce = out.counterexample
    assert ce["high_precision"]["bits"] == 200 and ce["high_precision"]["relative_residual_lower_bound"] > c.tol, ce


def test_piecewise_decided_on_the_box():
    """fmin/fmax/fabs/if_else whose branch is fixed on the domain box are replaced by it (the
    identity holds on the domain, touching at a bound included)."""
    d = Domain("t in [2, 7]")
    t = d.var("t", 1, 2.0, 7.0)
    r = ca.fmin(1, ca.fmax(0, t / 2)) - 1 + ca.fabs(t) - t + ca.if_else(t >= 2, 0, 5)
    ok, c = identity_test(r, d, seed=5)
    assert ok is True and c["data"]["piecewise_decided_on_box"] >= 3, c
    assert verify_identity_test(r, d, c)
    ok, why = identity_test(ca.fmin(1, t / 2) - 1 + 1e-3 * t, d, seed=5)
    assert ok is False, why
    d2 = Domain("t in [1, 7]")
    t2 = d2.var("t", 1, 1.0, 7.0)
    ok, why = identity_test(ca.fmin(1, ca.fmax(0, t2 / 2)) - 1, d2, seed=5)
    assert ok is None and "not decided" in why, why
