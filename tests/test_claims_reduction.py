"""Inequalities in fewer variables by composition: via=Reduction(z, w, form) = identity + bound on a box."""
import copy
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from workbench.claims import Domain, Inequality, LyapunovStep, Reduction, load_claims, verify_certificate
from workbench.errors import WorkbenchError

ROOT = Path(__file__).resolve().parent.parent
SEED = 20261218


def _chain(n=12, form=None, strict=False, rhs=0.0, box=None, seed=SEED):
    """``sum_i -(x_i - x_{i+1})^2 (sin^2 x_0 + cos^2 x_0) <= rhs`` over ``n`` variables (B&B not tried above 8)."""
    d = Domain("x in [-1, 1]^n")
    x = d.var("x", n, -1, 1)
    z = x[:-1] - x[1:]
    one = ca.sin(x[0]) ** 2 + ca.cos(x[0]) ** 2
    lhs = -ca.sumsqr(z) * one
    w = ca.SX.sym("w", n - 1)
    f = -ca.sumsqr(w) if form is None else form(w)
    return Inequality("chain", "sum -(x_i - x_{i+1})^2 <= rhs", lhs, rhs, d, strict=strict, seed=seed, samples=60, starts=1,
                      via=Reduction(z, w, f, box=box))


def test_separable_form_proves_in_one_variable_groups_and_replays():
    c = _chain()
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", (SEED, v.evidence)
    data = v.certificate["data"]
    assert data["route"] == "reduction" and data["identity"]["method"] in ("polynomial-reduction", "identity-test", "structural-zero")
    assert [g["variables"] for g in data["bound"]["groups"]] == [[i] for i in range(11)], "a separable form splits per entry"
    assert verify_certificate(c, v.certificate), SEED
    # tampered: a target raised (the targets' sum no longer <= -c0), a narrower box, a tree of another group
    t = copy.deepcopy(v.certificate)
    t["data"]["bound"]["groups"][0]["target"] = 1.0
    assert not verify_certificate(c, t), "targets summing above -c0 must be rejected"
    t = copy.deepcopy(v.certificate)
    t["data"]["box"]["lo"][3] = -0.5
    assert not verify_certificate(c, t), "a box not containing the enclosure of z must be rejected"
    t = copy.deepcopy(v.certificate)
    t["data"]["bound"]["groups"] = t["data"]["bound"]["groups"][:-1]
    assert not verify_certificate(c, t), "a certificate missing a group must be rejected"
    # the certificate of this claim does not prove another reduction (identity part false)
    other = _chain(form=lambda w: -2 * ca.sumsqr(w))
    assert not verify_certificate(other, v.certificate)


def test_wrong_form_falls_back_and_says_identity():
    v = _chain(form=lambda w: -2 * ca.sumsqr(w)).evaluate()  # F(z) != lhs - rhs
    assert not (v.proven and v.certificate["method"] == "composition"), v.evidence
    assert "identity part" in v.evidence["composition"], v.evidence["composition"]
    assert v.verdict == "holds", "the claim is true: another route decides it"


def test_form_positive_on_the_box_falls_back_and_says_bound():
    # z = (x0 - x1)^2 lies in [0, 4]; a given box [-1, 5] contains it, and F(w) = -w is positive at w < 0
    d = Domain("x in [-1, 1]^2")
    x = d.var("x", 2, -1, 1)
    z = (x[0] - x[1]) ** 2
    w = ca.SX.sym("w")
    c = Inequality("pos", "-(x0 - x1)^2 <= 0", -z, 0, d, seed=SEED, samples=60, starts=1, via=Reduction(z, w, -w, box=([-1.0], [5.0])))
    v = c.evaluate()
    assert "bound part failed" in v.evidence["composition"] and "no counterexample" in v.evidence["composition"], v.evidence
    assert v.verdict == "holds" and v.certificate["method"] != "composition", "the claim itself holds (other routes)"
    # a given box that does not contain the enclosure of z is refused
    c = Inequality("box", "-(x0 - x1)^2 <= 0", -z, 0, d, seed=SEED, samples=60, starts=1, via=Reduction(z, w, -w, box=([0.0], [1.0])))
    assert "box part failed" in c.evaluate().evidence["composition"]


def test_strict_claim_at_zero_margin_is_not_proven():
    v = _chain(strict=True).evaluate()  # sup of the form is 0 (at x_i = x_{i+1})
    assert "bound part" in v.evidence["composition"], v.evidence.get("composition")
    assert v.verdict != "holds", (SEED, v.label, "a strict claim never holds at a zero margin")


def test_strict_claim_with_a_margin_is_proven_and_a_non_strict_certificate_is_not_enough():
    c = _chain(strict=True, rhs=0.5, form=lambda w: -ca.sumsqr(w) - 0.5)
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", (SEED, v.evidence)
    assert v.certificate["data"]["bound"]["strict"] and verify_certificate(c, v.certificate)
    cn = _chain(strict=False, rhs=0.5, form=lambda w: -ca.sumsqr(w) - 0.5)
    vn = cn.evaluate()
    assert vn.proven and not vn.certificate["data"]["bound"]["strict"], vn.evidence
    assert not verify_certificate(c, vn.certificate), "a non-strict bound does not prove a strict claim"


def test_coupled_terms_are_grouped():
    # F = -(w0 - w1)^2 - w2^2 - 0.25: groups {0, 1} and {2}
    d = Domain("x in [-1, 1]^4")
    x = d.var("x", 4, -1, 1)
    z = x[:-1] - x[1:]
    lhs = -(z[0] - z[1]) ** 2 - z[2] ** 2
    w = ca.SX.sym("w", 3)
    c = Inequality("coupled", "coupled", lhs, 0.25, d, seed=SEED, samples=60, starts=1,
                   via=Reduction(z, w, -(w[0] - w[1]) ** 2 - w[2] ** 2 - 0.25))
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", v.evidence
    assert [g["variables"] for g in v.certificate["data"]["bound"]["groups"]] == [[0, 1], [2]]
    assert verify_certificate(c, v.certificate)


def test_lyapunov_step_via_reduction():
    import workbench as wb

    robot = wb.load_robot("thesis-arm")
    sym, n = robot.symbolic(), robot.nv
    Kp, Kd = 30.0 * np.eye(n), 5.0 * np.eye(n)
    d = Domain("q, q_des in [-pi, pi]^n, qd in [-3, 3]^n")
    q, qd, qdes = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -3, 3), d.var("q_des", n, -np.pi, np.pi)
    e = qdes - q
    qdd = ca.solve(sym.M(q), sym.g(q) + Kp @ e - Kd @ qd - sym.h(q, qd))
    V = 0.5 * qd.T @ sym.M(q) @ qd + 0.5 * e.T @ Kp @ e
    w = ca.SX.sym("w", n)
    c = LyapunovStep("pd/decrease", "Vdot <= 0", V, [(q, qd), (qd, qdd)], 0, "<=", d, via=Reduction(qd, w, -w.T @ Kd @ w),
                     samples=60, starts=1, seed=SEED)
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", v.evidence
    assert verify_certificate(c, v.certificate)


def test_sliding_mode_reaching_is_proven_by_composition():
    (c,) = [c for c in load_claims(str(ROOT / "derivations/examples/claims_sliding_mode.py")) if c.id == "sliding_mode/reaching"]
    assert c.domain.nx == 10 and isinstance(c.via, Reduction)
    v = c.evaluate()
    assert v.label == "holds (proven: composition)", v.evidence
    assert verify_certificate(c, v.certificate)


def test_bad_reduction_is_one_clear_error():
    w = ca.SX.sym("w", 2)
    y = ca.SX.sym("y")
    with pytest.raises(WorkbenchError, match="symbols other than w"):
        Reduction(ca.SX.sym("z", 2), w, w[0] + y)
    with pytest.raises(WorkbenchError, match="shape"):
        Reduction(ca.SX.sym("z", 3), w, w[0])
    with pytest.raises(WorkbenchError, match="box"):
        Reduction(ca.SX.sym("z", 2), w, w[0], box=([0], [1]))


def test_free_symbols_in_the_claim_are_one_clear_error():
    d = Domain("x in [-1, 1]")
    x = d.var("x", 1, -1, 1)
    y = ca.SX.sym("y")
    w = ca.SX.sym("w")
    c = Inequality("free", "-x^2 - y^2 <= 0", -x**2 - y**2, 0, d, via=Reduction(x, w, -w**2), seed=SEED)
    with pytest.raises(WorkbenchError, match="not domain variables"):
        c.evaluate()
