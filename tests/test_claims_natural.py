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


def panda_passivity(sign=-1.0, minv=False):
    """Slotine-Li passivity-based control on the panda: ``Vdot = -ed^T K ed - e^T Lam K Lam e``
    (``sign=+1``: the second term's sign wrong, a false claim; ``minv``: the plant by the model's
    ``Minv`` instead of ``ca.solve``)."""
    robot = wb.load_robot("panda")
    sym, n = robot.symbolic(), robot.nv
    Lam, K = 2.0 * np.eye(n), 5.0 * np.eye(n)
    d, q, qd, qr, qrd, qrdd = _tracking_domain("panda", n)
    e, ed = qr - q, qrd - qd
    s, vr, ar = ed + Lam @ e, qrd + Lam @ e, qrdd + Lam @ ed
    M = sym.M(q)
    tau = M @ ar + sym.C(q, qd) @ vr + sym.g(q) + K @ s
    qdd = sym.Minv(q) @ (tau - sym.h(q, qd)) if minv else ca.solve(M, tau - sym.h(q, qd))
    V = 0.5 * s.T @ M @ s + e.T @ Lam @ K @ e
    flow = [(q, qd), (qd, qdd), (qr, qrd), (qrd, qrdd)]
    printed = -ed.T @ K @ ed + sign * e.T @ Lam @ K @ Lam @ e
    tag = ("" if sign < 0 else "-wrong-sign") + ("-Minv" if minv else "")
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


def ur5_energy_balance(minv=True):
    """The skew identity's passivity form on the UR5: ``d/dt (qd^T M qd / 2) = qd^T (tau - g)`` along
    ``qdd = Minv(q) (tau - h)`` (true because ``qd^T (Mdot - 2 C) qd = 0``; ``tau`` free)."""
    robot = wb.load_robot("ur5")
    sym, n = robot.symbolic(), robot.nv
    d = Domain("ur5: q in [-pi, pi]^6, qd in [-2, 2]^6, tau in [-50, 50]^6")
    q, qd, tau = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2), d.var("tau", n, -50, 50)
    qdd = sym.Minv(q) @ (tau - sym.h(q, qd)) if minv else ca.solve(sym.M(q), tau - sym.h(q, qd))
    return LyapunovStep("natural/ur5-energy-balance" + ("-Minv" if minv else ""), "d/dt (qd^T M qd / 2) = qd^T (tau - g)",
                        0.5 * qd.T @ sym.M(q) @ qd, [(q, qd), (qd, qdd)], qd.T @ (tau - sym.g(q)), "==", d)


def skew_by_jacobian(robot_name, c=2.0, form="C", jacobian=None):
    """``qd^T (Mdot - c C) qd = 0`` with ``Mdot`` the user's ``ca.jacobian(M(q) @ qd, q) @ qd``
    (``form="h"``: ``C qd`` as ``h - g``, RNEA's other folded constants; ``c=1``: a false claim)."""
    robot = wb.load_robot(robot_name)
    sym, n = robot.symbolic(), robot.nv
    d = Domain(f"{robot_name}: q in [-pi, pi]^n, qd in [-2, 2]^n")
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    Mdot = (jacobian or ca.jacobian)(sym.M(q) @ qd, q) @ qd
    Cqd = sym.C(q, qd) @ qd if form == "C" else sym.h(q, qd) - sym.g(q)
    return Identity(f"natural/{robot_name}-skew-jacobian-{form}-{c:g}", f"qd^T (Mdot - {c:g} C) qd = 0, Mdot by ca.jacobian",
                    qd.T @ Mdot - c * qd.T @ Cqd, 0, d)


def pd_gravity(robot_name="ur5", compensated=True, minv=False):
    """PD + gravity compensation (a constant reference ``qr``, user gain matrices): along the closed
    loop, ``Vdot = -qd^T Kd qd`` for ``V = qd^T M qd / 2 + e^T Kp e / 2`` (``compensated=False``: the
    law without ``g(q)``, a false claim)."""
    robot = wb.load_robot(robot_name)
    sym, n = robot.symbolic(), robot.nv
    d = Domain(f"{robot_name}: q, qr in [-pi, pi]^n, qd in [-2, 2]^n")
    q, qd, qr = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2), d.var("qr", n, -np.pi, np.pi)
    A = np.tril(np.ones((n, n))) / n
    Kp, Kd = 50.0 * np.eye(n) + 10.0 * A @ A.T, 8.0 * np.eye(n) + A @ A.T   # symmetric positive definite
    e = qr - q
    tau = Kp @ e - Kd @ qd + (sym.g(q) if compensated else 0)
    M = sym.M(q)
    qdd = sym.Minv(q) @ (tau - sym.h(q, qd)) if minv else ca.solve(M, tau - sym.h(q, qd))
    V = 0.5 * qd.T @ M @ qd + 0.5 * e.T @ Kp @ e
    tag = ("" if compensated else "-uncompensated") + ("-Minv" if minv else "")
    return LyapunovStep(f"natural/{robot_name}-pd-gravity" + tag, "Vdot = -qd^T Kd qd", V, [(q, qd), (qd, qdd)],
                        -qd.T @ Kd @ qd, "==", d)


TRUE = {"ur5-skew": ur5_skew, "ur5-computed-torque": ur5_computed_torque, "panda-passivity": panda_passivity}
FALSE = {"ur5-skew-Mdot-minus-C": lambda: ur5_skew(1.0), "panda-passivity-wrong-sign": lambda: panda_passivity(+1.0)}
# The same claims with M^-1 by the model's own Minv (ABA on unit torques); the skew identity in its
# passivity form (the energy balance along qdd = Minv (tau - h)).
TRUE_MINV = {"ur5-energy-balance-Minv": ur5_energy_balance, "ur5-computed-torque-Minv": lambda: ur5_computed_torque(minv=True),
             "panda-passivity-Minv": lambda: panda_passivity(minv=True)}
FALSE_MINV = {"panda-passivity-wrong-sign-Minv": lambda: panda_passivity(+1.0, minv=True)}
# Every claim of the outside check, as timed by bench/bench_check.py (the ``natural`` block).
ALL_TRUE = {**TRUE, **TRUE_MINV, "ur5-skew-jacobian-h": lambda: skew_by_jacobian("ur5", form="h"),
            "panda-skew-jacobian-h": lambda: skew_by_jacobian("panda", form="h"), "ur5-pd-gravity": pd_gravity,
            "ur5-pd-gravity-Minv": lambda: pd_gravity(minv=True)}
ALL_FALSE = {**FALSE, **FALSE_MINV, "ur5-skew-jacobian-h-Mdot-minus-C": lambda: skew_by_jacobian("ur5", c=1.0, form="h"),
             "ur5-pd-gravity-uncompensated": lambda: pd_gravity(compensated=False)}


def _proven_with_replayable_certificate(claim, v):
    msg = f"{claim.id} (seed {claim.seed}): {v.label}; {v.evidence.get('not_proven', '')}"
    assert v.verdict == "holds" and v.proven, msg
    assert v.certificate["method"] == "identity-test" and v.certificate["probabilistic"], msg
    assert v.certificate["data"]["error_probability"] < 2.0 ** -64, msg
    assert verify_certificate(claim, v.certificate), f"{claim.id} (seed {claim.seed}): certificate does not replay"
    bad = copy.deepcopy(v.certificate)
    bad["data"]["points"][0]["x"][0] = str(int(bad["data"]["points"][0]["x"][0]) + 1)
    assert not verify_certificate(claim, bad), f"{claim.id} (seed {claim.seed}): a tampered point must be rejected"
    return msg


@pytest.mark.parametrize("name", list(TRUE))
def test_true_natural_claims_are_proven(name):
    claim = TRUE[name]()
    v = claim.evaluate()
    msg = _proven_with_replayable_certificate(claim, v)
    data = v.certificate["data"]
    if name == "ur5-computed-torque":  # the QR of ca.solve: square roots evaluated exactly, same float graph
        assert data["bounds"].get("square_roots", 0) >= 6, msg
    if name == "panda-passivity":  # h vs C qd + g: different folded constants, proven on the exact model
        assert set(data["exact_model"]["calls_replaced"]) == {"M", "C", "g", "h"}, msg
        assert any(n.startswith("kappa_exact_") for n in data["point_box_variables"]), msg
        assert data["bounds"].get("square_roots", 0) >= 7, msg


def _fails_confirmed(claim):
    """``claim`` fails, with a counterexample confirmed in at least 200-bit ball arithmetic."""
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}"
    assert v.verdict == "fails" and not v.proven, msg
    hp = v.counterexample["high_precision"]
    low = hp.get("relative_residual_lower_bound", hp.get("relative_violation_lower_bound"))
    assert hp["bits"] >= 200 and low is not None and low > claim.tol, f"{msg}: not confirmed in ball arithmetic: {hp}"


@pytest.mark.parametrize("name", list(FALSE))
def test_subtly_false_natural_claims_fail_with_confirmed_counterexamples(name):
    _fails_confirmed(FALSE[name]())


@pytest.mark.parametrize("name", list(TRUE_MINV))
def test_true_claims_with_the_models_minv_are_proven(name):
    """``M^-1`` by the model's ``Minv`` (ABA on unit torques): CasADi rewrites ``Minv[i, j] * c``
    into ``c / x`` for an entry ``1 / x`` and ``c * (-y)`` into ``-(c * y)``; those operands are
    recorded with the steps back to the output (model/calls.py), so the claim is read on the exact
    model; the UR5's constant entry ``M[5, 5]`` is pinned to its float there (the same float in ``M``
    and folded into ``Minv``'s reading)."""
    claim = TRUE_MINV[name]()
    v = claim.evaluate()
    msg = _proven_with_replayable_certificate(claim, v)
    em = v.certificate["data"]["exact_model"]
    assert "Minv" in em["calls_replaced"] and "M" in em["calls_replaced"], msg
    assert em["constants_pinned"], msg
    # a tampered pin (the description says no pin): the rebuilt residual differs, the replay fails
    bad = copy.deepcopy(v.certificate)
    bad["data"]["exact_model"]["constants_pinned"] = {}
    assert not verify_certificate(claim, bad), f"{msg}: a certificate without its pins must not replay"


@pytest.mark.parametrize("name", list(FALSE_MINV))
def test_subtly_false_claims_with_the_models_minv_fail(name):
    _fails_confirmed(FALSE_MINV[name]())


def test_operands_of_minv_outputs_are_read_back_through_their_steps():
    """The recorded steps from an output to its operands (``-y``, ``1 / x``, ``d * y``, ``y / d``)
    give the operand's value: checked numerically on the UR5's ``Minv`` at a seeded point (seed 7)."""
    from workbench.model import calls

    sym = wb.load_robot("ur5").symbolic()
    q = ca.SX.sym("q", 6)
    out = sym.Minv(q)
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-np.pi, np.pi, 6)
    steps = 0
    for e in out.nonzeros():
        for y, how in calls.operands(e):
            assert calls.lookup(y.element_hash()) is not None, "seed 7: an operand of Minv is not recorded"
            f = ca.Function("f", [q], [y, calls.apply_steps(e, how)])
            a, b = (float(z) for z in f(q0))
            assert abs(a - b) <= 1e-12 * (1 + abs(a)), f"seed 7: {how}: {a} != {b}"
            steps += 1
    assert steps > 0, "seed 7: UR5's Minv has no negated / reciprocal entries to test"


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


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
@pytest.mark.parametrize("form", ["C", "h"])
def test_skew_identity_with_the_users_jacobian_is_proven(robot_name, form):
    """``Mdot`` by the user's ``ca.jacobian`` of a model output: against ``C`` (the same float graph
    as ``M``'s derivative) proven as built; against ``h - g`` (RNEA's folded constants) proven on the
    exact model, where the recorded ``casadi.jacobian`` call differentiates the rebuilt ``M(q) @ qd``."""
    claim = skew_by_jacobian(robot_name, form=form)
    v = claim.evaluate()
    msg = _proven_with_replayable_certificate(claim, v)
    if form == "h":
        assert v.certificate["data"]["exact_model"]["calls_replaced"].get("casadi.jacobian") == 1, msg


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_false_skew_identity_with_the_users_jacobian_fails(robot_name):
    claim = skew_by_jacobian(robot_name, c=1.0, form="h")
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}"
    assert v.verdict == "fails" and not v.proven, msg
    hp = v.counterexample["high_precision"]
    assert hp["bits"] >= 200 and hp["relative_residual_lower_bound"] > claim.tol, f"{msg}: {hp}"


def test_unrecorded_derivative_of_a_model_output_is_named_in_blocked():
    """A jacobian the recording does not see (the unwrapped casadi function, as when ``jacobian``
    was imported from casadi before the first recorded call): unproven, and the verdict says why."""
    from workbench.model import calls

    claim = skew_by_jacobian("ur5", form="h", jacobian=calls.original("jacobian"))
    v = claim.evaluate()
    msg = f"{claim.id} (seed {claim.seed}): {v.label}; {v.evidence.get('blocked')}"
    assert v.verdict == "holds" and not v.proven, msg
    assert "a derivative through the model's graph not taken by casadi.jacobian" in v.evidence["blocked"]["exact model"], msg


@pytest.mark.parametrize("minv", [False, True])
def test_pd_gravity_lyapunov_derivative_mixing_model_and_user_matrices_is_proven(minv):
    """``g(q)`` from the model in the law, user gain matrices, ``M``, ``h`` and ``M^-1`` (``ca.solve``
    or ``Minv``) from the model: ``Vdot = -qd^T Kd qd`` proven; without ``g(q)`` it fails."""
    claim = pd_gravity(minv=minv)
    v = claim.evaluate()
    msg = _proven_with_replayable_certificate(claim, v)
    assert {"g", "h", "M"} <= set(v.certificate["data"]["exact_model"]["calls_replaced"]), msg
    bad = pd_gravity(compensated=False, minv=minv)
    vb = bad.evaluate()
    assert vb.verdict == "fails" and vb.counterexample["high_precision"]["bits"] >= 200, f"{bad.id} (seed {bad.seed}): {vb.label}"


def test_derivative_records_same_results_bounded_and_dropped_whole():
    """The wrapped ``casadi.jacobian`` returns the unwrapped one's graph; its records of model
    outputs are bounded like the model calls' (the oldest dropped with its entries); expressions
    of other symbols are not recorded."""
    from workbench.model import calls

    sym = wb.load_robot("thesis-arm").symbolic()
    q, v = ca.SX.sym("q", 2), ca.SX.sym("v", 2)
    ex = sym.M(q) @ v
    J = ca.jacobian(ex, q)
    J0 = calls.original("jacobian")(ex, q)
    assert ca.jacobian is not calls.original("jacobian") and str(J) == str(J0)
    h = [e.element_hash() for e in J.nonzeros() if not e.is_leaf()]
    assert h and calls.lookup(h[0])[0].name == "jacobian"
    other = ca.SX.sym("w", 2)
    K = ca.jacobian(ca.sin(other) * 3.0, other)
    assert all(calls.lookup(e.element_hash()) is None for e in K.nonzeros())
    x = sym.g(q)
    for _ in range(calls.MAX_RECORDS):
        last = ca.jacobian(x * 1.5, q)
    assert all(calls.lookup(k) is None for k in h), "the oldest derivative record must be dropped with its entries"
    assert calls.lookup(next(e for e in last.nonzeros() if not e.is_leaf()).element_hash())[0].name == "jacobian"
