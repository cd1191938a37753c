"""Decrease claims by composition: LyapunovStep(..., via=Quadratic(z, P)) = identity + exact PSD."""
import copy

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, LyapunovStep, Quadratic, verify_certificate


def _pd(via, relation="<="):
    robot = wb.load_robot("thesis-arm")
    sym, n = robot.symbolic(), robot.nv
    Kp, Kd = 30.0 * np.eye(n), 5.0 * np.eye(n)
    d = Domain("q, q_des in [-pi, pi]^n, qd in [-3, 3]^n")
    q, qd, qdes = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -3, 3), d.var("q_des", n, -np.pi, np.pi)
    e = qdes - q
    qdd = ca.solve(sym.M(q), sym.g(q) + Kp @ e - Kd @ qd - sym.h(q, qd))
    V = 0.5 * qd.T @ sym.M(q) @ qd + 0.5 * e.T @ Kp @ e
    return LyapunovStep("pd/decrease", "Vdot <= 0", V, [(q, qd), (qd, qdd)], 0, relation, d, via=via(qd, Kd), samples=60, starts=1)


def test_composition_proves_and_replays():
    c = _pd(lambda qd, Kd: Quadratic(qd, Kd))
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", v.evidence
    data = v.certificate["data"]
    assert data["psd"]["method"] == "ldl-exact" and data["identity"]["method"] in ("polynomial-reduction", "identity-test", "structural-zero")
    assert verify_certificate(c, v.certificate)
    t = copy.deepcopy(v.certificate)
    t["data"]["P"] = (2 * np.asarray(t["data"]["P"])).tolist()
    assert not verify_certificate(c, t), "a certificate for another P must be rejected"
    other = _pd(lambda qd, Kd: Quadratic(qd, 2 * Kd))
    assert not verify_certificate(other, v.certificate)


def test_psd_singular_P_is_enough_for_non_strict():
    # P = Kd (+) rank-deficient: z = (qd, qd), P = [[Kd, 0], [0, 0]] is PSD and singular
    def via(qd, Kd):
        n = Kd.shape[0]
        P = np.block([[Kd, np.zeros((n, n))], [np.zeros((n, n)), np.zeros((n, n))]])
        return Quadratic(ca.vertcat(qd, qd), P)

    v = _pd(via).evaluate()
    assert v.label == "holds (proven: composition)", v.evidence


def test_wrong_quadratic_or_indefinite_P_falls_back():
    v = _pd(lambda qd, Kd: Quadratic(qd, 2 * Kd)).evaluate()  # identity part false
    assert not (v.proven and v.certificate["method"] == "composition")
    assert "identity" in v.evidence["composition"]
    v = _pd(lambda qd, Kd: Quadratic(qd, -Kd)).evaluate()  # P not PSD
    assert "not positive semidefinite" in v.evidence["composition"]


def test_strict_step_not_decided_by_composition():
    v = _pd(lambda qd, Kd: Quadratic(qd, Kd), relation="<").evaluate()
    assert "strict" in v.evidence["composition"]
    assert v.verdict != "holds", "Vdot = 0 at qd = 0: a strict decrease never holds at a zero margin"
