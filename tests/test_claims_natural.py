"""Claims written the way a user writes them from the docs (issue 32), proven or refuted.

The outside check: five claims on the panda and the UR5 with the robot's standard
``robot.symbolic()`` model (float constants folded by CasADi) and the closed loop's
acceleration as ``ca.solve(M, tau - h)`` (a QR with square roots on SX). Three are true and
must be ``holds (proven)`` with a certificate that replays (and a tampered one that does not);
two are subtly false and must ``fail`` with a counterexample confirmed in 200-bit arithmetic.
Every random draw is seeded by the claim id (``Claim.seed``, printed in the messages).
"""
import copy

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench.claims import Domain, Identity, LyapunovStep, verify_certificate


def _tracking_domain(robot, n):
    d = Domain(f"{robot}: q, qr in [-pi, pi]^n, qd, qrd in [-2, 2]^n, qrdd in [-4, 4]^n")
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    return d, q, qd, qr, qrd, qrdd


def panda_passivity(sign=-1.0):
    """Slotine-Li passivity-based control on the panda: ``Vdot = -ed^T K ed - e^T Lam K Lam e``
    (``sign=+1``: the second term's sign wrong, a false claim)."""
    robot = wb.load_robot("panda")
    sym, n = robot.symbolic(), robot.nv
    Lam, K = 2.0 * np.eye(n), 5.0 * np.eye(n)
    d, q, qd, qr, qrd, qrdd = _tracking_domain("panda", n)
    e, ed = qr - q, qrd - qd
    s, vr, ar = ed + Lam @ e, qrd + Lam @ e, qrdd + Lam @ ed
    M = sym.M(q)
    tau = M @ ar + sym.C(q, qd) @ vr + sym.g(q) + K @ s
    qdd = ca.solve(M, tau - sym.h(q, qd))
    V = 0.5 * s.T @ M @ s + e.T @ Lam @ K @ e
    flow = [(q, qd), (qd, qdd), (qr, qrd), (qrd, qrdd)]
    printed = -ed.T @ K @ ed + sign * e.T @ Lam @ K @ Lam @ e
    tag = "" if sign < 0 else "-wrong-sign"
    return LyapunovStep("natural/panda-passivity-Vdot" + tag, "Vdot = -ed^T K ed - e^T Lam K Lam e", V, flow, printed, "==", d)


def ur5_computed_torque(minv=False):
    """Computed torque on the UR5: ``edd + Kd ed + Kp e = 0`` (the plant by ``ca.solve``, or by ``Minv``)."""
    robot = wb.load_robot("ur5")
    sym, n = robot.symbolic(), robot.nv
    Kp, Kd = 100.0, 20.0
    d, q, qd, qr, qrd, qrdd = _tracking_domain("ur5", n)
    e, ed = qr - q, qrd - qd
    M, h = sym.M(q), sym.h(q, qd)
    tau = M @ (qrdd + Kd * ed + Kp * e) + h
    qdd = sym.Minv(q) @ (tau - h) if minv else ca.solve(M, tau - h)
    return Identity("natural/ur5-computed-torque" + ("-Minv" if minv else ""), "edd + Kd ed + Kp e = 0",
                    (qrdd - qdd) + Kd * ed + Kp * e, ca.DM.zeros(n), d)


def ur5_skew(c=2.0):
    """``qd^T (Mdot - 2 C) qd = 0`` on the UR5 (``c=1``: ``Mdot - C``, a false claim)."""
    robot = wb.load_robot("ur5")
    sym, n = robot.symbolic(), robot.nv
    d = Domain("ur5: q in [-pi, pi]^6, qd in [-2, 2]^6")
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    tag = "" if c == 2.0 else "-Mdot-minus-C"
    return Identity("natural/ur5-skew" + tag, f"qd^T (Mdot - {c:g} C) qd = 0", qd.T @ (sym.Mdot(q, qd) - c * sym.C(q, qd)) @ qd, 0, d)


TRUE = {"ur5-skew": ur5_skew, "ur5-computed-torque": ur5_computed_torque, "panda-passivity": panda_passivity}
FALSE = {"ur5-skew-Mdot-minus-C": lambda: ur5_skew(1.0), "panda-passivity-wrong-sign": lambda: panda_passivity(+1.0)}


@pytest.mark.parametrize("name", list(TRUE))
def test_true_natural_claims_are_proven(name):
    claim = TRUE[name]()
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}; {v.evidence.get('not_proven', '')}"
    assert v.verdict == "holds" and v.proven, msg
    assert v.certificate["method"] == "identity-test" and v.certificate["probabilistic"], msg
    assert v.certificate["data"]["error_probability"] < 2.0 ** -64, msg
    assert verify_certificate(claim, v.certificate), f"{claim.id} (seed {claim.seed}): certificate does not replay"
    bad = copy.deepcopy(v.certificate)
    bad["data"]["points"][0]["x"][0] = str(int(bad["data"]["points"][0]["x"][0]) + 1)
    assert not verify_certificate(claim, bad), f"{claim.id} (seed {claim.seed}): a tampered point must be rejected"
    data = v.certificate["data"]
    if name == "ur5-computed-torque":  # the QR of ca.solve: square roots evaluated exactly, same float graph
        assert data["bounds"].get("square_roots", 0) >= 6, msg
    if name == "panda-passivity":  # h vs C qd + g: different folded constants, proven on the exact model
        assert set(data["exact_model"]["calls_replaced"]) == {"M", "C", "g", "h"}, msg
        assert any(n.startswith("kappa_exact_") for n in data["point_box_variables"]), msg
        assert data["bounds"].get("square_roots", 0) >= 7, msg


@pytest.mark.parametrize("name", list(FALSE))
def test_subtly_false_natural_claims_fail_with_confirmed_counterexamples(name):
    claim = FALSE[name]()
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}"
    assert v.verdict == "fails" and not v.proven, msg
    hp = v.counterexample["high_precision"]
    low = hp.get("relative_residual_lower_bound", hp.get("relative_violation_lower_bound"))
    assert hp["bits"] >= 200 and low is not None and low > claim.tol, f"{msg}: not confirmed in ball arithmetic: {hp}"


def test_minv_of_the_model_stays_unproven_and_says_why():
    """``M^-1`` by the model's ``Minv`` (ABA on unit torques: other folded constants than CRBA's
    ``M``): CasADi rewrites ``Minv[i, j] * c`` (a division) into the output's own operands, so the
    claim's graph reaches inside ``Minv`` and cannot be read on the exact model; the verdict says so."""
    claim = ur5_computed_torque(minv=True)
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}; {v.evidence.get('not_proven', '')}"
    assert v.verdict == "holds" and not v.proven, msg
    assert "inside the outputs of Minv" in v.evidence["blocked"]["exact model"], msg


def test_unproven_claim_says_which_operation_blocked_which_method():
    """A true identity through an operation no route evaluates: the verdict names it per route."""
    robot = wb.load_robot("ur5")
    sym, n = robot.symbolic(), robot.nv
    d = Domain("ur5: q in [-pi, pi]^6, qd in [-2, 2]^6")
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    w = qd.T @ qd
    lhs = sym.h(q, qd) + ca.exp(ca.log(1 + w)) - 1 - w     # h = C qd + g needs the exact model; exp(log(.)) blocks it
    claim = Identity("natural/blocked", "h + exp(log(1 + |qd|^2)) - 1 - |qd|^2 = C qd + g", lhs, sym.C(q, qd) @ qd + sym.g(q), d,
                     samples=30, starts=1, exact=False)
    ver = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {ver.label}; {ver.evidence}"
    assert ver.verdict == "holds" and not ver.proven, msg
    blocked = ver.evidence["blocked"]
    assert "non-rational operation log" in blocked["graph as built (identity test, polynomial reduction, SymPy)"], msg
    assert "non-rational operation log" in blocked["exact model"] and "inside the outputs" not in blocked["exact model"], msg


def test_call_records_are_bounded_and_dropped_whole():
    """Recording keeps at most MAX_RECORDS calls alive; a dropped call's nodes are not looked up."""
    from workbench.model import calls

    sym = wb.load_robot("thesis-arm").symbolic()
    q = ca.SX.sym("q", 2)
    first = sym.M(q)
    h = [e.element_hash() for e in first.nonzeros() if not e.is_leaf()]
    assert h and calls.lookup(h[0]) is not None and calls.lookup(h[0])[0].name == "M"
    for _ in range(calls.MAX_RECORDS):
        last = sym.g(q)
    assert all(calls.lookup(x) is None for x in h), "the oldest record must be dropped with its entries"
    assert calls.lookup(last.nonzeros()[0].element_hash())[0].name == "g"
    num = sym.M(np.zeros(2))  # numeric calls are not recorded
    assert isinstance(num, ca.DM)
