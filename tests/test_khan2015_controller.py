"""Controller (5.4)-(5.11), Phi (5.3) and observers (5.28)-(5.29), (5.40) against independent numpy.

The independent route is Pinocchio (CRBA, RNEA, Coriolis matrix, frame Jacobian) and
numpy formulas written here from the equations, never the workbench's CasADi graphs.
"""
from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

import workbench as wb
from khan2015_study import components, control, observers, thesis_loop
from workbench.components import observers as obs_lib
from workbench.loop.closed_loop import build_closed_loop
from workbench.components import controllers

SEED = 20150415


@pytest.fixture(scope="module")
def arm():
    return wb.load_robot("thesis-arm")


@pytest.fixture(scope="module")
def ur5():
    return wb.load_robot("ur5")


# ---------------------------------------------------------------- Pinocchio numerics
def pin_M(model, q):
    data = model.createData()
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def pin_h(model, q, v):
    return pin.rnea(model, model.createData(), q, v, np.zeros(model.nv))


def pin_Mdot(model, q, v):
    # Mdot = C + C^T for the Christoffel C (skew-symmetry of Mdot - 2C)
    C = pin.computeCoriolisMatrix(model, model.createData(), q, v)
    return C + C.T


def pin_J(robot, q):
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    J = pin.getFrameJacobian(robot.model, data, robot.tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return J[:3]


def scaled_model(robot, theta):
    """Pinocchio model with the true parameters: thesis masses m0 (1 + theta) or scaled bodies."""
    model = copy.deepcopy(robot.model)
    for b in range(1, model.njoints):
        I = model.inertias[b]
        if control.uses_thesis_masses(robot):
            model.inertias[b] = pin.Inertia(I.mass * (1 + theta[b - 1]), I.lever, I.inertia * (1 + theta[b - 1]))
        else:
            model.inertias[b] = pin.Inertia.FromDynamicParameters(I.toDynamicParameters() * (1 + theta[b - 1]))
    return model


def pin_Phi(robot, q, v):
    """Columns h(theta = e_j) - h0; for the thesis arm Theta is in kg (unit mass added)."""
    model = robot.model
    h0 = pin_h(model, q, v)
    cols = []
    for j in range(model.njoints - 1):
        th = np.zeros(model.njoints - 1)
        if control.uses_thesis_masses(robot):
            th[j] = 1.0 / model.inertias[j + 1].mass  # +1 kg
        else:
            th[j] = 1.0
        cols.append(pin_h(scaled_model(robot, th), q, v) - h0)
    return np.column_stack(cols)


def numpy_controller(robot, t, q, qd, qr, qrd, qrdd, ahat, etahat, Th, p):
    """(5.4)-(5.11) written directly from EQUATIONS.md with Sr = qrdd + Lambda edot."""
    n = robot.nv
    K, Lam = np.diag(p[:n]), np.diag(p[n : 2 * n])
    delta, sigma, ga, ge = p[2 * n : 2 * n + 4]
    Gam = np.diag(p[2 * n + 4 :])
    e, ed = qr - q, qrd - qd
    S = ed + Lam @ e
    Sr = qrdd + Lam @ ed
    M0, h0, M0d = pin_M(robot.model, q), pin_h(robot.model, q, qd), pin_Mdot(robot.model, q, qd)
    J = pin_J(robot, q)
    Phi = pin_Phi(robot, q, qd)
    d3 = delta * np.exp(-sigma * t) / 3
    nS, nSr, nJS = np.linalg.norm(S), np.linalg.norm(Sr), np.linalg.norm(S @ J.T)
    ta1 = ahat * S * (0.5 + ahat / (nS * ahat + d3) + ahat * (Sr @ Sr) / (nSr * nS * ahat + d3))
    ta2 = Phi @ Th + etahat**2 * (J.T @ J @ S) / (nJS * etahat + d3)
    tau = h0 + M0 @ Sr + (0.5 * M0d + K) @ S + ta1 + ta2
    return tau, ga * ((nSr + 1) * nS + 0.5 * S @ S), ge * nJS, Gam @ Phi.T @ S


def random_inputs(robot, rng):
    n, nth = robot.nv, control.theta_size(robot)
    q = rng.uniform(-np.pi, np.pi, n)
    vecs = [rng.normal(size=n) for _ in range(4)]
    p = np.concatenate([rng.uniform(0.5, 3, n), rng.uniform(1, 9, n), rng.uniform(0.05, 0.5, 4), rng.uniform(0.1, 1, nth)])
    return (float(rng.uniform(0, 15)), q, *vecs, float(rng.uniform(0.01, 1)), float(rng.uniform(0.01, 1)), rng.normal(size=nth), p)


@pytest.mark.parametrize("name", ["thesis-arm", "ur5"])
def test_controller_matches_numpy(name, arm, ur5):
    robot = arm if name == "thesis-arm" else ur5
    f = control.robust_adaptive_controller(robot)
    assert f.name_in() == ["t", "q", "qd", "qr", "qrd", "qrdd", "ahat", "etahat", "Thetahat", "p"]
    assert f.name_out() == ["tau", "ahat_dot", "etahat_dot", "Thetahat_dot"]
    rng = np.random.default_rng(SEED)
    for k in range(6):
        args = random_inputs(robot, rng)
        got = [np.array(v).ravel() for v in f(*args)]
        ref = [np.atleast_1d(v) for v in numpy_controller(robot, *args)]
        for nm, a, b in zip(f.name_out(), got, ref):
            assert np.allclose(a, b, rtol=1e-10, atol=1e-10), f"{name} {nm} draw {k} seed {SEED}: {a} vs {b}"


def test_printed_reading_uses_plant_acceleration(arm):
    f = control.robust_adaptive_controller(arm, reading="printed")
    g = control.robust_adaptive_controller(arm)
    rng = np.random.default_rng(SEED + 1)
    t, q, qd, qr, qrd, qrdd, ah, eh, th, p = random_inputs(arm, rng)
    # with qdd = qrdd both readings agree; with another qdd they differ
    a = np.array(f(t, q, qd, qr, qrd, qrdd, qrdd, ah, eh, th, p)[0]).ravel()
    b = np.array(g(t, q, qd, qr, qrd, qrdd, ah, eh, th, p)[0]).ravel()
    c = np.array(f(t, q, qd, qr, qrd, qrdd, qrdd + 1.0, ah, eh, th, p)[0]).ravel()
    assert np.allclose(a, b, atol=1e-12), f"seed {SEED + 1}"
    assert not np.allclose(a, c), f"seed {SEED + 1}"
    with pytest.raises(wb.WorkbenchError):
        control.robust_adaptive_controller(arm, reading="nope")


@pytest.mark.parametrize("name", ["thesis-arm", "ur5"])
def test_phi_linear_parameterization(name, arm, ur5):
    """(5.3): h(q, qd; true) == h0 + Phi Theta, with h from Pinocchio on the modified model."""
    robot = arm if name == "thesis-arm" else ur5
    Phi = control.phi_function(robot)
    rng = np.random.default_rng(SEED + 2)
    nth = control.theta_size(robot)
    for k in range(5):
        q, v = rng.uniform(-np.pi, np.pi, robot.nq), rng.normal(size=robot.nv)
        theta = rng.uniform(-0.5, 0.5, nth)  # relative
        model = scaled_model(robot, theta)
        if control.uses_thesis_masses(robot):
            Theta = np.array([robot.model.inertias[b].mass for b in (1, 2)]) * theta  # kg
        else:
            Theta = theta
        lhs = pin_h(model, q, v)
        rhs = pin_h(robot.model, q, v) + np.array(Phi(q, v)) @ Theta
        assert np.allclose(lhs, rhs, atol=1e-10), f"{name} draw {k} seed {SEED + 2}: {lhs} vs {rhs}"


def test_norm_has_finite_derivative_at_thesis_initial_state(arm):
    """At q(0) = [0.5, 0] the initial S is in the null space of J: ||J S|| = 0 (see control.norm)."""
    import casadi as ca

    cl = thesis_loop(arm)
    x0 = cl.initial_state([0.5, 0.0], [0.0, 0.0])
    J = pin_J(arm, np.array([0.5, 0.0]))
    assert np.linalg.norm(J @ np.array([-2.0, 4.0])) < 1e-12
    Jx = np.array(cl.jac(0.0, x0, cl.p0))
    assert np.all(np.isfinite(Jx))
    v = ca.SX.sym("v", 3)
    f = ca.Function("n", [v], [control.norm(v), ca.jacobian(control.norm(v), v)])
    val, d = f([3.0, 4.0, 0.0])
    assert float(val) == 5.0 and np.allclose(np.array(d).ravel(), [0.6, 0.8, 0.0])


# ---------------------------------------------------------------- observers
def _obs_ref(robot, x1h, x2h, tau):
    M0 = pin_M(robot.model, x1h)
    return np.linalg.solve(M0, tau - pin_h(robot.model, x1h, x2h))


def test_observers_match_numpy(arm):
    rng = np.random.default_rng(SEED + 3)
    fc, ft = observers.chgo(arm), observers.tvhgo(arm)
    fh = build_closed_loop(arm, controllers.pd_gravity(), observer=obs_lib.high_gain()).observer_fn
    assert fc.name_in() == ["x1hat", "x2hat", "y", "x2", "tau", "p"]
    assert ft.name_in() == ["t", "x1hat", "x2hat", "y", "x2", "tau", "p"]
    assert fh.name_in() == ["t", "y", "tau", "z", "p"]
    for k in range(5):
        x1h, x2h, y, x2, tau = (rng.normal(size=2) for _ in range(5))
        acc = _obs_ref(arm, x1h, x2h, tau)
        L = rng.uniform(0.5, 100, 4)
        a, b = (np.array(v).ravel() for v in fc(x1h, x2h, y, x2, tau, L))
        assert np.allclose(a, x2h + L[0] * (y - x1h) + L[1] * (x2 - x2h)), f"chgo (5.28) seed {SEED + 3}"
        assert np.allclose(b, acc + L[2] * (y - x1h) + L[3] * (x2 - x2h)), f"chgo (5.29) seed {SEED + 3}"
        t = rng.uniform(0, 5)
        lam, lmax, vs, L3 = rng.uniform(1, 100), rng.uniform(1, 100), rng.uniform(0.1, 3), rng.uniform(1, 500)
        l1 = lmax * (1 - np.exp(-vs * t))
        a, b = (np.array(v).ravel() for v in ft(t, x1h, x2h, y, x2, tau, [lam, lmax, vs, L3]))
        assert np.allclose(a, x2h + (1 + lam / 2) * (y - x1h) + (1 + l1) * (x2 - x2h)), f"tvhgo seed {SEED + 3}"
        assert np.allclose(b, acc + L3 * (y - x1h) + (1 + l1**4) * (x2 - x2h), rtol=1e-10), f"tvhgo seed {SEED + 3}"
        a1, a2, eps = rng.uniform(0.5, 3), rng.uniform(0.5, 3), rng.uniform(0.001, 0.1)
        zd = np.array(fh(0.0, y, tau, np.concatenate([x1h, x2h]), [a1, a2, eps])[0]).ravel()
        a, b = zd[:2], zd[2:]
        assert np.allclose(a, x2h + a1 / eps * (y - x1h)), f"hgo seed {SEED + 3}"
        assert np.allclose(b, acc + a2 / eps**2 * (y - x1h), rtol=1e-10), f"hgo seed {SEED + 3}"


# ---------------------------------------------------------------- closed loop
@pytest.mark.parametrize("obs", ["chgo", "tvhgo", "hgo"])
def test_closed_loop_jacobian_vs_finite_differences(arm, obs):
    cl = thesis_loop(arm, observer=obs, force={"amplitude": [1.0, 0.0, 2.0], "t_on": 0.5})
    p = cl.p0.copy()
    if obs == "chgo":
        p[cl.param_slices()["observer.L4"]] = 1e3  # moderate stiffness: keeps FD rounding small
    if obs == "tvhgo":
        p[cl.param_slices()["observer.lambda_max"]] = 5.0  # L4 = 1 + lambda1^4 moderate, same reason
    rng = np.random.default_rng(SEED + 4)
    x = rng.normal(size=cl.nx) * 0.5
    x[cl.state_slices()["ahat"]] = 0.3
    x[cl.state_slices()["etahat"]] = 0.2
    t = 1.3
    J = np.array(cl.jac(t, x, p))
    h = 1e-6
    Jfd = np.column_stack(
        [(np.array(cl.rhs(t, x + h * e, p)).ravel() - np.array(cl.rhs(t, x - h * e, p)).ravel()) / (2 * h) for e in np.eye(cl.nx)]
    )
    err = np.abs(J - Jfd) / (1 + np.abs(J))
    assert err.max() < 1e-5, f"{obs} seed {SEED + 4}: max rel err {err.max():.2e} at {np.unravel_index(err.argmax(), err.shape)}"


def test_closed_loop_jacobian_ur5(ur5):
    """Another robot (Theta = body scalings): Jacobian vs central differences."""
    cl = thesis_loop(ur5, observer="chgo", params={"observer": {"L4": 50.0}})
    rng = np.random.default_rng(SEED + 6)
    x = rng.normal(size=cl.nx) * 0.3
    J = np.array(cl.jac(0.7, x, cl.p0))
    h = 1e-6
    Jfd = np.column_stack(
        [(np.array(cl.rhs(0.7, x + h * e, cl.p0)).ravel() - np.array(cl.rhs(0.7, x - h * e, cl.p0)).ravel()) / (2 * h)
         for e in np.eye(cl.nx)]
    )
    err = np.abs(J - Jfd) / (1 + np.abs(J))
    assert err.max() < 1e-5, f"ur5 seed {SEED + 6}: max rel err {err.max():.2e}"


def test_closed_loop_rhs_matches_numpy_plant(arm):
    """qdd of the rhs equals M_true^{-1}(tau + J^T F - h_true) from Pinocchio on the 20 % heavier model."""
    cl = thesis_loop(arm, force={"amplitude": [1.5, 0.0, 1.5], "phase": [0, 0, np.pi / 2], "omega": 2.0, "t_on": 1.0})
    rng = np.random.default_rng(SEED + 5)
    x = rng.normal(size=cl.nx) * 0.5
    t = 2.2
    xd = np.array(cl.rhs(t, x, cl.p0)).ravel()
    tau, _, F, qr, *_ = (np.array(v).ravel() for v in cl.outputs(t, x, cl.p0))
    s = cl.split_state(x)
    assert np.allclose(qr, 0.5 * np.array([np.sin(t), np.cos(t)]))
    assert np.allclose(F, [1.5 * np.sin(2 * 1.2), 0, 1.5 * np.cos(2 * 1.2)])
    model = scaled_model(arm, [0.2, 0.2])
    qdd = np.linalg.solve(pin_M(model, s["q"]), tau + pin_J(arm, s["q"]).T @ F - pin_h(model, s["q"], s["qd"]))
    assert np.allclose(xd[2:4], qdd, atol=1e-10), f"seed {SEED + 5}"
    # controller fed by the estimates
    c = control.robust_adaptive_controller(arm)
    pc = cl.p0[: sum(sz for _, sz in control.controller_layout(2, 2))]
    qrd = 0.5 * np.array([np.cos(t), -np.sin(t)])
    tau_ref = np.array(c(t, s["qhat"], s["qdhat"], qr, qrd, -qr, s["ahat"], s["etahat"], s["Thetahat"], pc)[0]).ravel()
    assert np.allclose(tau, tau_ref)
