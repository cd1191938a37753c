"""The constants parameterization ``robot.symbolic("constants")`` (workbench.model.generic).

* At the nominal ``kappa0`` every Function equals Pinocchio (M, h, g, tau, J, aba, Minv, the
  RNEA and ABA derivatives) or the numeric model (C, Mdot, Y, Ysl), on every known robot and
  on random trees with aligned axes (revolute, continuous, prismatic), at seeded states.
* ``R(u)`` is exactly orthogonal with determinant 1 (SymPy, and the identity test).
* Claims on the constants model are formal identities (``holds (proven: identity-test)``)
  where the float-constant model's are not; false ones (a term left out, gains swapped) come
  out ``fails`` with a counterexample confirmed in 200 bits.
* A design's own controller law evaluated on the bound constants model equals its
  ``controller_fn`` at ``kappa0``.
"""
from __future__ import annotations

import zlib

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from random_trees import TREE_SEEDS, random_tree

import workbench as wb
from workbench.claims import Domain, Identity, verify_certificate
from workbench.claims.identity_test import identity_test, verify_identity_test
from workbench.errors import WorkbenchError
from workbench.model.bound import bind
from workbench.model.generic import (
    constants_layout,
    constants_names,
    constants_values,
    quaternion_rotation,
    rotation_quaternion,
)

TOL = 1e-11


def _aligned_trees(k=6):
    out = []
    for s in TREE_SEEDS:
        t = random_tree(s)
        if all(np.sum(np.abs(m[2]) == 1.0) == 1 for m in t.moving):
            out.append(t)
        if len(out) == k:
            break
    return out


TREES = _aligned_trees()


def _load(source, tmp_path):
    if isinstance(source, str):
        return wb.load_robot(source)
    path = tmp_path / f"tree{source.seed}.urdf"
    path.write_text(source.urdf)
    return wb.load_robot(str(path), **source.load_kw)


def _rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / (1.0 + np.max(np.abs(b))))


def _pin_values(robot, q, v, a):
    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = np.array(pin.getFrameJacobian(model, data, robot.tip_id, pin.LOCAL_WORLD_ALIGNED))
    out = {
        "M": M,
        "h": np.array(pin.nonLinearEffects(model, data, q, v)),
        "g": np.array(pin.computeGeneralizedGravity(model, data, q)),
        "tau": np.array(pin.rnea(model, data, q, v, a)),
        "J": J,
        "aba": np.array(pin.aba(model, data, q, v, a)),
    }
    Mi = np.array(pin.computeMinverse(model, data, q))
    out["Minv"] = np.triu(Mi) + np.triu(Mi, 1).T
    dq, dv, da = pin.computeRNEADerivatives(model, data, q, v, a)
    out["rnea_derivatives"] = (np.array(dq), np.array(dv), np.triu(da) + np.triu(da, 1).T)
    dq, dv, dt = pin.computeABADerivatives(model, data, q, v, a)
    out["aba_derivatives"] = (np.array(dq), np.array(dv), np.triu(dt) + np.triu(dt, 1).T)
    return out


@pytest.mark.parametrize("source", wb.known_robots() + TREES, ids=lambda s: s if isinstance(s, str) else f"tree{s.seed}")
def test_functions_at_kappa0_equal_pinocchio(source, tmp_path):
    robot = _load(source, tmp_path)
    sk, sym = robot.symbolic("constants"), robot.symbolic()
    k0 = sk.parameterization.nominal["kappa"]
    assert k0.size == len(constants_names(robot)) == sum(s for _, s in constants_layout(robot))
    assert np.array_equal(k0, constants_values(robot))
    name = source if isinstance(source, str) else f"tree{source.seed}"
    seed = 4100 + zlib.crc32(name.encode()) % 10000
    rng = np.random.default_rng(seed)
    for k in range(4):
        q = pin.integrate(robot.model, pin.neutral(robot.model), rng.uniform(-np.pi, np.pi, robot.nv))
        v, a = rng.uniform(-2, 2, robot.nv), rng.uniform(-5, 5, robot.nv)
        ref = _pin_values(robot, q, v, a)
        args = {"M": (q,), "g": (q,), "J": (q,), "Minv": (q,), "h": (q, v), "tau": (q, v, a), "aba": (q, v, a),
                "rnea_derivatives": (q, v, a), "aba_derivatives": (q, v, a)}
        for fname, want in ref.items():
            got = getattr(sk, fname)(*args[fname], k0)
            got = [got] if not isinstance(got, (tuple, list)) else list(got)
            want = [want] if not isinstance(want, tuple) else list(want)
            for g_, w_ in zip(got, want):
                err = _rel(np.asarray(g_).reshape(np.shape(w_)), w_)
                assert err < TOL, f"{name} {fname}: relative error {err:.3g} vs Pinocchio (seed {seed}, state {k})"
        vr, ar = rng.uniform(-2, 2, robot.nv), rng.uniform(-5, 5, robot.nv)
        for fname, xs in (("C", (q, v)), ("C_analytic", (q, v)), ("Mdot", (q, v)), ("Y", (q, v, a)), ("Ysl", (q, v, vr, ar))):
            got, want = getattr(sk, fname)(*xs, k0), getattr(sym, "C" if fname == "C_analytic" else fname)(*xs)
            err = _rel(got, want)
            assert err < TOL, f"{name} {fname}: relative error {err:.3g} vs the numeric model (seed {seed}, state {k})"


def test_rotation_exactly_orthogonal_sympy():
    import sympy as sp

    x, y, z, w = sp.symbols("x y z w", real=True)
    u = ca.SX.sym("u", 4)
    f = ca.Function("R", [u], [quaternion_rotation(u)])
    # rebuild R(u) from the same SX graph in SymPy, instruction by instruction
    R = sp.Matrix(3, 3, lambda i, j: 0)
    Rsx = quaternion_rotation(u)
    subs = dict(zip([str(u[i]) for i in range(4)], (x, y, z, w)))
    for i in range(3):
        for j in range(3):
            R[i, j] = sp.sympify(str(Rsx[i, j]).replace("sq(", "sqr("), locals={"sqr": lambda a: a**2, **subs}, rational=True)
    assert sp.simplify(R.T * R - sp.eye(3)) == sp.zeros(3, 3)
    assert sp.simplify(R.det() - 1) == 0
    assert np.allclose(np.asarray(f([0, 0, 0, 2.0])), np.eye(3))


def test_rotation_exactly_orthogonal_identity_test():
    d = Domain("u in [-1, 1]^4 (any u != 0)")
    u = d.var("u", 4, -1.0, 1.0)
    R = quaternion_rotation(u)
    det = ca.det(R)
    r = ca.vertcat(ca.vec(ca.mtimes(R.T, R) - ca.DM.eye(3)), det - 1)
    ok, c = identity_test(r, d, seed=3)
    assert ok is True, c
    assert verify_identity_test(r, d, c)


def test_rotation_quaternion_round_trip_and_refusal():
    rng = np.random.default_rng(77)
    for k in range(20):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Q = Q if np.linalg.det(Q) > 0 else -Q
        u = rotation_quaternion(Q)
        assert abs(np.linalg.norm(u) - 1) < 1e-15 and u[3] >= 0
        assert np.max(np.abs(np.asarray(ca.DM(quaternion_rotation(ca.DM(u)))) - Q)) < 1e-14, f"seed 77, draw {k}"
    with pytest.raises(WorkbenchError, match="not a rotation"):
        rotation_quaternion(np.diag([1.0, 1.0, -1.0]), "test matrix")


def test_non_unit_axis_refused(tmp_path):
    urdf = """<robot name="tilted">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""
    path = tmp_path / "tilted.urdf"
    path.write_text(urdf)
    robot = wb.load_robot(str(path))
    with pytest.raises(WorkbenchError, match="joint axes along"):
        robot.symbolic("constants")


def _generic(name, drive=None):
    robot = wb.load_robot(name, drive=drive)
    sk, n = robot.symbolic("constants"), robot.nv
    k0 = sk.parameterization.nominal["kappa"]
    d = Domain(f"{name}'s kinematic tree: q in [-pi, pi]^n, qd, v in [-2, 2]^n, kappa at the URDF's values")
    q, qd, v = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2), d.var("v", n, -2, 2)
    kappa = d.var("kappa", k0.size, k0, k0)
    return robot, sk, n, d, q, qd, v, kappa


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_aba_inverts_rnea_formally_on_constants_model(robot):
    """aba(q, v, M a + h) = a: a formal identity on the constants model, not on the float one."""
    r, sk, n, d, q, qd, v, kappa = _generic(robot)
    qdd = sk.aba(q, qd, ca.mtimes(sk.M(q, kappa), v) + sk.h(q, qd, kappa), kappa)
    c = Identity(f"{robot}/aba-inverse", "aba(q, qd, M v + h) = v for every arm of this tree", qdd, v, d,
                 samples=20, starts=0, budget=0.5)
    out = c.evaluate()
    assert out.label == "holds (proven: identity-test)", out.evidence
    assert out.certificate["data"]["point_box_variables"] == ["kappa"]
    assert "kappa" in out.evidence["for_every"]
    assert verify_certificate(c, out.certificate)
    # the same statement on the float-constant model is not a formal identity (constant folding)
    sym = r.symbolic()
    d2 = Domain("float model")
    q2, qd2, v2 = d2.var("q", n, -np.pi, np.pi), d2.var("qd", n, -2, 2), d2.var("v", n, -2, 2)
    ok, why = identity_test(sym.aba(q2, qd2, ca.mtimes(sym.M(q2), v2) + sym.h(q2, qd2)) - v2, d2, seed=0)
    assert ok is False, why


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("mistake", ["gravity-left-out", "gains-swapped"])
def test_false_identity_on_constants_model_fails_confirmed(robot, mistake):
    """Computed torque with a mistake, on the constants model: fails, confirmed in 200 bits."""
    r, sk, n, d, q, qd, v, kappa = _generic(robot)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    Kp, Kd = 100.0, 20.0
    e, ed = qr - q, qrd - qd
    M, h = sk.M(q, kappa), sk.h(q, qd, kappa)
    if mistake == "gains-swapped":
        tau = ca.mtimes(M, qrdd + Kp * ed + Kd * e) + h
    else:
        tau = ca.mtimes(M, qrdd + Kd * ed + Kp * e) + h - sk.g(q, kappa)
    res = (qrdd - sk.aba(q, qd, tau, kappa)) + Kd * ed + Kp * e
    c = Identity(f"{robot}/{mistake}", "edd + Kd ed + Kp e = 0", res, ca.DM.zeros(n), d, samples=30, starts=1, budget=0.5)
    out = c.evaluate()
    assert out.verdict == "fails", (robot, mistake, out.evidence)
    ce = out.counterexample
    assert ce["high_precision"]["bits"] == 200 and ce["high_precision"]["relative_residual_lower_bound"] > c.tol, ce


def test_design_law_on_bound_model_equals_controller_fn():
    """cl.controller_on(bind(constants model)) at kappa0 is the design's controller_fn (seeded states)."""
    design = wb.Design("ur5", wb.controllers.computed_torque(Kp=100.0, Kd=20.0), horizon=1.0)
    cl = design.closed_loop()
    robot = design.robot
    sk = robot.symbolic("constants")
    k0 = sk.parameterization.nominal["kappa"]
    f = cl.controller_on(bind(sk))
    assert f.name_in()[-1] == "kappa" and f.n_in() == cl.controller_fn.n_in() + 1
    p = cl.block_vector("controller")
    seed = 5150
    rng = np.random.default_rng(seed)
    for k in range(5):
        x = [rng.uniform(-2, 2, robot.nv) for _ in range(5)]
        want = np.asarray(cl.controller_fn(0.0, *x, p)).ravel()
        got = np.asarray(f(0.0, *x, p, k0)).ravel()
        assert _rel(got, want) < TOL, f"seed {seed}, state {k}: {got} vs {want}"


def test_design_law_claim_with_swapped_gains_fails_confirmed():
    """The UR5 example's route (the design's law on the bound constants model, the plant aba on
    it) with the claim's gains swapped: fails, counterexample confirmed in 200 bits."""
    design = wb.Design("ur5", wb.controllers.computed_torque(Kp=100.0, Kd=20.0), horizon=1.0)
    cl, robot = design.closed_loop(), design.robot
    r, sk, n, d, q, qd, v, kappa = _generic("ur5")
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    tau = cl.controller_on(bind(sk, kappa=kappa))(0, q, qd, qr, qrd, qrdd, cl.block_vector("controller"), kappa)
    res = (qrdd - sk.aba(q, qd, tau, kappa)) + 100.0 * (qrd - qd) + 20.0 * (qr - q)
    c = Identity("ur5/design-gains-swapped", "edd + Kp ed + Kd e = 0 (wrong)", res, ca.DM.zeros(n), d, samples=30, starts=1, budget=0.5)
    out = c.evaluate()
    assert out.verdict == "fails", out.evidence
    assert out.counterexample["high_precision"]["relative_residual_lower_bound"] > c.tol, out.counterexample


def test_bound_model_errors():
    sk = wb.load_robot("thesis-arm").symbolic("constants")
    view = bind(sk)
    assert view.bound_inputs[0][0] == "kappa" and view.nv == sk.nv
    with pytest.raises(WorkbenchError, match="no 'base'"):
        view.base
    with pytest.raises(WorkbenchError, match="no parameter input"):
        bind(sk, pi=ca.SX.sym("pi", 20))
    with pytest.raises(WorkbenchError, match="entries"):
        bind(sk, kappa=ca.SX.sym("k", 3))


ARMATURE = [0.31, 0.29, 0.17, 0.023, 0.021, 0.019]


def test_armature_is_a_constant_symbol():
    """With an armature, kappa ends with one entry per joint, which enters M (and so tau, aba) exactly
    as the numeric model's; without one kappa has no such block."""
    plain = wb.load_robot("ur5")
    assert [b for b, _ in constants_layout(plain)][-1] == "tip.placement"
    robot = wb.load_robot("ur5", drive={"armature": ARMATURE, "viscous": 0.2})
    layout, names = constants_layout(robot), constants_names(robot)
    assert layout[-1] == ("armature", 6) and names[-6:] == [f"armature.{k}" for k in range(1, 7)], layout[-1]
    sk = robot.symbolic("constants")
    k0 = sk.parameterization.nominal["kappa"]
    assert k0.size == len(names) == constants_values(plain).size + 6 and np.array_equal(k0[-6:], ARMATURE)
    assert np.array_equal(k0[:-6], constants_values(plain))
    rng = np.random.default_rng(4301)
    q, v, a = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6)
    ref = _pin_values(robot, q, v, a)
    for fname, args in (("M", (q,)), ("tau", (q, v, a)), ("aba", (q, v, a))):
        err = _rel(np.asarray(getattr(sk, fname)(*args, k0)).reshape(np.shape(ref[fname])), ref[fname])
        assert err < TOL, f"{fname} with armature: relative error {err:.3g} vs Pinocchio (seed 4301)"
    # the armature is a symbol: another value moves M's diagonal by exactly the change
    k1 = k0.copy()
    k1[-6:] += 0.5
    dM = np.asarray(sk.M(q, k1)) - np.asarray(sk.M(q, k0))
    assert np.allclose(dM, 0.5 * np.eye(6), rtol=0, atol=1e-12), dM
    kap = ca.SX.sym("kappa", k0.size)
    M = sk.M(ca.DM(q), kap)
    assert all(ca.depends_on(M[i, i], kap[k0.size - 6 + i]) for i in range(6))
    assert not any(ca.depends_on(M[0, 1], kap[k0.size - 6 + i]) for i in range(6))


def test_aba_inverts_rnea_formally_with_armature():
    """aba(q, v, M a + h) = a stays a formal identity when the arm has an armature (now in kappa)."""
    r, sk, n, d, q, qd, v, kappa = _generic("ur5", drive={"armature": ARMATURE})
    qdd = sk.aba(q, qd, ca.mtimes(sk.M(q, kappa), v) + sk.h(q, qd, kappa), kappa)
    c = Identity("ur5/aba-inverse-armature", "aba(q, qd, M v + h) = v for every arm of this tree and armature",
                 qdd, v, d, samples=20, starts=0, budget=0.5)
    out = c.evaluate()
    assert out.label == "holds (proven: identity-test)", out.evidence
    assert verify_certificate(c, out.certificate)
