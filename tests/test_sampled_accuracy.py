"""The accuracy a sampled-data run gives for its tolerances (docs/guide/simulation.md, "Accuracy of
sampled runs"), against an independent reference: the robot's URDF loaded by Pinocchio, the plant
``qdd = aba(q, qd, tau)`` integrated by SciPy's Radau (rtol 1e-11, atol 1e-12, the Jacobian from
Pinocchio's ABA derivatives) over every period with the torque held, and the controller and observer
written here by hand on Pinocchio (gravity, crba, nonLinearEffects, aba) and stepped in numpy with the
run's step method. Nothing of the workbench is used by the reference but the URDF path and gravity."""
from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import workbench as wb
from workbench.codegen.discrete import DEFAULT_METHOD
from workbench.sim.sampled import DEFAULTS, SampledDataWarning

RTOL_REF, ATOL_REF = 1e-11, 1e-12


def _model(robot):
    model = pin.buildModelFromUrdf(str(robot.urdf))
    model.gravity.linear = np.asarray(robot.gravity, dtype=float)  # the design's constant (thesis arm: 9.8)
    assert model.nv == robot.nv
    return model


def reference_run(robot, control, observer, reference, q0, dt, T, method):
    """``(Q, TAU)``: the plant positions at the samples ``t_k`` (K + 1 rows, ``t_0 .. t_K``) and the
    torques applied (K rows) of the loop run at period ``dt`` (module docstring)."""
    model = _model(robot)
    data = model.createData()
    n = model.nv
    K = int(np.ceil(T / dt - 1e-9))
    q, v = np.array(q0, dtype=float), np.zeros(n)
    z = np.concatenate([q, v])  # (qhat, qdhat): start at the plant's state
    Q, TAU = np.zeros((K + 1, n)), np.zeros((K, n))
    Q[0] = q
    for k in range(K):
        t = k * dt
        y = q.copy()
        qr, qrd, qrdd = reference(t)
        qc, vc = (z[:n], z[n:]) if observer else (q, v)
        tau = control(model, data, qc, vc, qr, qrd, qrdd)
        TAU[k] = tau
        if observer:
            def F(zz):
                return observer(model, data, zz[:n], zz[n:], y, tau)
            if method == "euler":
                z = z + dt * F(z)
            else:  # classic RK4, y and tau held
                k1 = F(z)
                k2 = F(z + dt / 2 * k1)
                k3 = F(z + dt / 2 * k2)
                k4 = F(z + dt * k3)
                z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        def f(s, x):
            return np.concatenate([x[n:], pin.aba(model, data, x[:n], x[n:], tau)])

        def jac(s, x):
            pin.computeABADerivatives(model, data, x[:n], x[n:], tau)
            J = np.zeros((2 * n, 2 * n))
            J[:n, n:] = np.eye(n)
            J[n:, :n], J[n:, n:] = data.ddq_dq, data.ddq_dv
            return J

        sol = solve_ivp(f, (t, t + dt), np.concatenate([q, v]), method="Radau", jac=jac, rtol=RTOL_REF, atol=ATOL_REF)
        assert sol.success, sol.message
        q, v = sol.y[:n, -1], sol.y[n:, -1]
        Q[k + 1] = q
    return Q, TAU


def pd_gravity(Kp, Kd):
    return lambda m, d, q, v, qr, qrd, qrdd: pin.computeGeneralizedGravity(m, d, q) + Kp * (qr - q) + Kd * (qrd - v)


def computed_torque(Kp, Kd):
    def law(m, d, q, v, qr, qrd, qrdd):
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        return M @ (qrdd + Kd * (qrd - v) + Kp * (qr - q)) + pin.nonLinearEffects(m, d, q, v)
    return law


def luenberger(L1, L2):
    def f(m, d, qh, vh, y, tau):
        e = y - qh
        return np.concatenate([vh + L1 * e, pin.aba(m, d, qh, vh, tau) + L2 * e])
    return f


def high_gain(a1, a2, eps):
    return luenberger(a1 / eps, a2 / eps**2)


def sinusoid(A, w, off):
    off = np.asarray(off, dtype=float)
    return lambda t: (off + A * np.sin(w * t), A * w * np.cos(w * t) + 0 * off, -A * w * w * np.sin(w * t) + 0 * off)


UR5_Q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]
ARM_Q0 = [0.3, -0.4]
#: (robot, workbench controller, observer, reference controller, reference observer, q0, rate, method, horizon)
CASES = {
    "ur5-pd-luenberger-euler-500Hz": ("ur5", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), wb.observers.luenberger(),
                                      pd_gravity(30.0, 5.0), luenberger(200.0, 1e4), UR5_Q0, 500.0, "euler", 0.4),
    "thesis-arm-pd-hgo-rk4-1kHz": ("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0),
                                   wb.observers.high_gain(alpha1=2.0, alpha2=1.0, eps=0.01),
                                   pd_gravity(30.0, 5.0), high_gain(2.0, 1.0, 0.01), ARM_Q0, 1000.0, "rk4", 0.4),
    "ur5-computed-torque-200Hz": ("ur5", wb.controllers.computed_torque(Kp=100.0, Kd=20.0), None,
                                  computed_torque(100.0, 20.0), None, UR5_Q0, 200.0, None, 0.5),
}


def _case(name):
    rob, ctrl, obs, rctrl, robs, q0, rate, method, T = CASES[name]
    d = wb.Design(rob, ctrl, observer=obs, reference=wb.references.sinusoid(amplitude=0.3, omega=2.0, offset=q0),
                  horizon=T, grid_step=T / 20, q0=q0, name=f"acc_{name.replace('-', '_')}")
    return d, rctrl, robs, rate, method or DEFAULT_METHOD


_REFS = {}


def _reference(name):
    if name not in _REFS:
        d, rctrl, robs, rate, method = _case(name)
        q0 = CASES[name][5]
        _REFS[name] = reference_run(d.robot, rctrl, robs, sinusoid(0.3, 2.0, q0), q0, 1.0 / rate, d.horizon, method)
    return _REFS[name]


def _run(d, rate, method, **extra):
    with warnings.catch_warnings():
        warnings.simplefilter("error", SampledDataWarning)  # the cases are stable at their rates
        s = {"rate": rate, **({} if method is None else {"method": method}), **extra}
        res = wb.simulate(d, sampling=s)
    assert res.summary["status"] == "ok", res.summary["status"]
    return res


def _errors(res, Q, TAU):
    Y, TA = res.samples["y"], res.samples["tau"]  # y_k = q(t_k): no quantization, no noise
    assert Y.shape == Q[:-1].shape
    return float(np.max(np.abs(Y - Q[:-1]))), float(np.max(np.abs(TA - TAU)))


def test_the_default_plant_solver_is_the_compiled_loop():
    assert DEFAULTS["plant_solver"] == "dopri5" and DEFAULTS["method"] == DEFAULT_METHOD


@pytest.mark.parametrize("name", list(CASES))
def test_default_run_is_within_its_tolerance(name):
    """The documented claim: with the default plant solver (dopri5) the positions at the samples are
    within the design's tolerance ``abstol + reltol max|q|`` of the reference (in practice far closer:
    one 5th-order step per period), at the default tolerances and at 100x looser ones."""
    d, _, _, rate, method = _case(name)
    Q, TAU = _reference(name)
    scale = float(np.max(np.abs(Q)))
    for solver in (None, {"reltol": 1e-5, "abstol": 1e-7}):
        dd = d if solver is None else d.with_changes(solver=solver)
        tol = dd.solver_options()
        res = _run(dd, rate, None if CASES[name][7] is None else method)
        assert res.parameters["sampling"]["plant_solver"] == "dopri5"
        eq, etau = _errors(res, Q, TAU)
        bound = float(tol["abstol"]) + float(tol["reltol"]) * scale
        assert eq <= bound, (name, solver, eq, bound)
        # the torque is a smooth function of the samples: its error is the position error times the
        # loop's gains (observer gain 1e4 at most here), far below a micro-newton-metre
        assert etau <= 1e4 * bound, (name, solver, etau)


def test_cvodes_error_grows_with_the_samples_and_tightens_with_the_tolerance():
    """The CVODES plant ("adams", an option and the tests' cross-check): each restart adds an error near
    the tolerance, so the error at the samples is above dopri5's but stays below ``K/10`` tolerances
    (docs), and it falls with the tolerance (measured about 5-9 reltol for K = 1000)."""
    name = "ur5-pd-luenberger-euler-500Hz"
    d, _, _, rate, method = _case(name)
    Q, TAU = _reference(name)
    K = Q.shape[0] - 1
    scale = float(np.max(np.abs(Q)))
    errs = []
    for rtol in (1e-6, 1e-9):
        dd = d.with_changes(solver={"reltol": rtol, "abstol": rtol / 100})
        res = _run(dd, rate, method, plant_solver="adams")
        eq, _ = _errors(res, Q, TAU)
        errs.append(eq)
        assert eq <= K / 10 * (rtol / 100 + rtol * scale), (rtol, eq, K)
    assert errs[1] < errs[0] / 30, errs  # 1000x tighter: much closer
    fused = _run(d, rate, method)
    assert _errors(fused, Q, TAU)[0] < errs[0], "the compiled loop at the default tolerances beats CVODES at 1e-6"
