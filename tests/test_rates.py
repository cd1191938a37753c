"""Sample-rate limits, noise gain and linearization (workbench.analysis.rates, issue 19 part 3).

Every random draw is seeded; the seed is in the assertion message.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench.analysis import rates
from workbench.analysis.loop_linearization import linearizer
from workbench.loop import scenarios as scn
from workbench.loop.designs import design_from_scenario

RK4 = 2.785293563405282  # real-axis RK4 stability limit: |R(-x)| = 1

SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base_link"/>
  <joint name="slide" type="prismatic">
    <parent link="base_link"/><child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="100" velocity="10"/>
  </joint>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="cart"/><child link="tip"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"""


def _round6(v):
    return float(f"{v:.6g}")


@pytest.fixture(scope="module")
def chgo():
    return design_from_scenario(scn.validate(scn.load_scenario("ch5-chgo-case4")))


def _slider(tmp_path, m=2.0, kp=0.0, kd=0.0, observer=None):
    """A 1-DOF horizontal slider (no gravity along the joint), PD law ``kp e + kd ed`` and,
    optionally, the linear observer ``qhat' = qdhat + l1 e, qdhat' = tau/m + l2 e``
    (error matrix ``[[-l1, 1], [-l2, 0]]``)."""
    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER.format(m=m))
    ctrl = wb.Controller("pd", lambda c: c.p["kp"] * c.e + c.p["kd"] * c.ed, params={"kp": kp, "kd": kd})
    obs = None
    if observer is not None:
        l1, l2 = observer

        def law(c):
            e = c.y - c.z["qhat"]
            return {"qhat": c.z["qdhat"] + c.p["l1"] * e, "qdhat": c.tau / c.p["m"] + c.p["l2"] * e}

        obs = wb.Observer("lin", law, params={"l1": l1, "l2": l2, "m": m}, states={"qhat": "q", "qdhat": "qd"})
    return wb.Design(str(path), ctrl, observer=obs, horizon=2.0, name="slider")


# ---------------------------------------------------------------------------
def _chgo_error_matrix(design, t):
    """The CHGO's error matrix d(xhat_dot)/d(xhat) at the reference, from the study's own
    observer Function (derivations/khan2015/observers.py), not from workbench.analysis.rates."""
    from derivations.khan2015 import observers as kobs

    f = kobs.chgo(design.robot)
    n = design.robot.nv
    x1, x2 = ca.SX.sym("x1", n), ca.SX.sym("x2", n)
    qr = np.array([0.5 * math.sin(t), 0.5 * math.cos(t)])  # thesis: qr = 0.5 [sin t, cos t]
    qrd = np.array([0.5 * math.cos(t), -0.5 * math.sin(t)])
    cl = design.closed_loop()
    tau = np.asarray(cl.outputs(t, rates.reference_state(design, t), design.parameter_values())[0]).ravel()
    L = [51.0, 1.0, 50.0, 1e8 + 1]  # the scenario's gains (thesis 5.6.1)
    out = f(x1, x2, qr, qrd, tau, L)
    J = ca.Function("J", [x1, x2], [ca.jacobian(ca.vertcat(*out), ca.vertcat(x1, x2))])
    return np.asarray(J(qr, qrd))


def test_chgo_explicit_euler_limit_is_two_over_lambda_max(chgo):
    ts = [0.0, 2.25, 7.0, 11.5]
    res = chgo.rate_limits(samples=ts)
    want_e, want_r = math.inf, math.inf
    for t in ts:
        lam = np.linalg.eigvals(_chgo_error_matrix(chgo, t))
        # real (a near-double pair at -L4 splits by round-off into +-0.3i: 3e-9 relative)
        assert np.all(lam.real < 0) and np.max(np.abs(lam.imag)) <= 1e-6 * np.max(np.abs(lam)), lam
        big = float(np.max(np.abs(lam)))
        assert 1e8 < big < 1.0001e8 + 1e3, big  # L4 = 1e8 + 1: an eigenvalue near -1e8
        want_e, want_r = min(want_e, 2.0 / big), min(want_r, RK4 / big)
    got = res["observer"]
    assert got["euler"] == pytest.approx(_round6(want_e), rel=2e-6), (got, want_e)
    assert got["rk4"] == pytest.approx(_round6(want_r), rel=2e-6), (got, want_r)
    assert want_e < 2e-8 and got["euler"] == 2e-8  # the issue: dt < 2e-8 s (2/(1e8 + 1 + ...) to 6 digits)
    assert got["zoh"] == math.inf
    assert any("zoh" in n and "refused" in n for n in res["notes"])  # the CHGO is not linear in z
    # the sampled loop is no better than its observer with an explicit update
    assert res["closed_loop"]["euler"] <= got["euler"] * (1 + 1e-6)


def test_rk4_real_axis_constant():
    """|R(-x)| = 1 at the constant (an independent root of the polynomial)."""
    r = np.roots([1 / 24, -1 / 6, 1 / 2, -1])  # (R(-x) - 1) / x = 0 (R(-x) = +1 at the limit)
    real = sorted(v.real for v in r if abs(v.imag) < 1e-9 and v.real > 0)
    assert real[0] == pytest.approx(RK4, rel=1e-12)
    assert rates.RK4_REAL_LIMIT == pytest.approx(RK4, rel=1e-15)


@pytest.mark.parametrize("seed", [19, 20, 21])
def test_slider_observer_closed_form(tmp_path, seed):
    rng = np.random.default_rng(seed)
    a, b = sorted(rng.uniform(5.0, 500.0, 2))  # real error eigenvalues -a, -b
    d = _slider(tmp_path, kp=4.0, kd=3.0, observer=(a + b, a * b))
    res = d.rate_limits(samples=3)
    msg = f"seed {seed}: a={a}, b={b}, {res}"
    assert res["observer"]["euler"] == pytest.approx(_round6(2.0 / b), rel=2e-6), msg
    assert res["observer"]["rk4"] == pytest.approx(_round6(RK4 / b), rel=2e-6), msg
    assert res["observer"]["zoh"] == math.inf, msg
    assert not any("refused" in n for n in res["notes"]), msg  # this observer is linear in z
    # complex pair -s +- i w: euler |1 + dt lambda| = 1 at dt = 2 s / (s^2 + w^2)
    s, w = rng.uniform(5.0, 100.0), rng.uniform(5.0, 300.0)
    d = _slider(tmp_path, kp=4.0, kd=3.0, observer=(2 * s, s * s + w * w))
    res = d.rate_limits(samples=2, substeps=2)
    msg = f"seed {seed}: s={s}, w={w}, {res}"
    assert res["observer"]["euler"] == pytest.approx(_round6(2 * s / (s * s + w * w)), rel=2e-6), msg
    # rk4 (2 substeps): first positive root of |R(h lambda)|^2 = 1, h = dt/2, from polynomial roots
    lam = complex(-s, w)
    u = lam / abs(lam)  # R(h lam) as a polynomial in x = h |lam|: coefficients u^k / k!
    c = np.array([1, 1, 1 / 2, 1 / 6, 1 / 24]) * u ** np.arange(5)
    p, pc = np.polynomial.Polynomial(c), np.polynomial.Polynomial(np.conj(c))
    roots = (p * pc - 1).roots()
    x = min(r.real for r in roots if abs(r.imag) < 1e-7 and r.real > 1e-9)
    assert res["observer"]["rk4"] == pytest.approx(_round6(2 * x / abs(lam)), rel=2e-6), msg


@pytest.mark.parametrize("seed", [5, 6, 7, 8])
def test_slider_sampled_pd_closed_form(tmp_path, seed):
    """PD on a double integrator, plant exact with the torque held: stable iff
    dt < min(2 kd / kp, 2 m / kd) (Jury), whatever the update method (no controller states)."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.5, 3.0)
    kp, kd = rng.uniform(1.0, 400.0), rng.uniform(1.0, 60.0)
    d = _slider(tmp_path, m=m, kp=kp, kd=kd)
    res = d.rate_limits(samples=2)
    want = _round6(min(2 * kd / kp, 2 * m / kd))
    for meth in ("euler", "rk4", "zoh"):
        assert res["closed_loop"][meth] == pytest.approx(want, rel=2e-6), f"seed {seed}: {meth} {res} vs {want}"
        assert res["observer"][meth] == math.inf
    assert any("no observer" in n for n in res["notes"])


def test_loop_map_euler_is_the_linearized_controller_step(chgo):
    """With euler the frozen loop map equals the Jacobian of the actual controller_step
    (plant: the exact ZOH discretization)."""
    lz = linearizer(chgo)
    t, dt = 3.0, 1e-8
    m = lz.at(t)
    dc = chgo.discretize("euler")
    qr, qrd, qrdd = lz.reference(t)
    nq, npl, nz = lz.nq, lz.npl, lz.nz
    y, yd, z = ca.SX.sym("y", nq), ca.SX.sym("yd", lz.nv), ca.SX.sym("z", nz)
    tau, zn = dc.function(dt, t, y, yd, qr, qrd, qrdd, z, dc.p0)
    v = ca.vertcat(y, yd, z)
    J = ca.Function("J", [v], [ca.jacobian(zn, v), ca.jacobian(tau, v)])
    Jz, Jt = (np.asarray(a) for a in J(m["x"]))
    import scipy.linalg as sla

    W = sla.expm(dt * np.block([[m["Ap"], m["Bp"]], [np.zeros((lz.nv, npl + lz.nv))]]))
    want = np.vstack([np.hstack([W[:npl, :npl], np.zeros((npl, nz))]) + W[:npl, npl:] @ Jt, Jz])
    got = rates.sampled_loop_map(chgo, t, dt, "euler")
    assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))


# ---------------------------------------------------------------------------
def test_noise_gain_against_monte_carlo(tmp_path):
    """The noise gain against the RMS velocity-estimate error of the compiled step itself,
    fed with seeded white position noise (the plant at rest, zero torque: the error is
    the estimate). 100000 samples of a well-damped map: sample RMS within 3 %."""
    seed = 1234
    a, b = 300.0, 400.0
    d = _slider(tmp_path, kp=0.0, kd=0.0, observer=(a + b, a * b))
    rate = 1000.0
    res = d.rate_limits(rate=rate, samples=2)
    rng = np.random.default_rng(seed)
    N = 100_000
    for meth in ("euler", "rk4", "zoh"):
        dc = d.discretize(meth)
        zs, vs = ca.MX.sym("z", 2), ca.MX.sym("v")
        step = ca.Function("s", [zs, vs], [dc.function(1.0 / rate, 0.0, vs, 0.0, 0.0, 0.0, 0.0, zs, dc.p0)[1]])
        v = rng.standard_normal(N)
        Z = np.asarray(step.mapaccum("run", N)(np.zeros(2), v.reshape(1, N)))
        w = Z[1, 1000:]  # qdhat after each update (the truth is at rest): the velocity-estimate error
        rms = float(np.sqrt(np.mean(w**2)))
        g = res["noise_gain"][meth]
        assert rms == pytest.approx(g, rel=0.03), f"seed {seed}, {meth}: Monte Carlo {rms} vs {g}"
        # and the linear map, by its Lyapunov equation, recomputed here
        Phi, Gam, Ez, Ey = rates.observer_map(d, 0.0, 1.0 / rate, meth)
        import scipy.linalg as sla

        P = sla.solve_discrete_lyapunov(Phi, Gam @ Gam.T)
        assert math.sqrt((Ez @ P @ Ez.T + Ey @ Ey.T)[0, 0]) == pytest.approx(g, rel=1e-5)


def test_noise_gain_unstable_rate_is_inf(chgo):
    res = chgo.rate_limits(rate=1000.0, samples=[0.0, 5.0])
    assert res["noise_gain"]["euler"] == math.inf and res["noise_gain"]["rk4"] == math.inf
    assert math.isfinite(res["noise_gain"]["zoh"])
    assert any("euler observer is unstable" in w and "2e-08" in w for w in res["warnings"]), res["warnings"]


# ---------------------------------------------------------------------------
def test_linearize_against_finite_differences(chgo):
    import control
    import pinocchio as pin

    seed = 7
    rng = np.random.default_rng(seed)
    cl = chgo.closed_loop()
    p = chgo.parameter_values()
    t = 1.3
    x = rates.reference_state(chgo, t) + 0.05 * rng.standard_normal(cl.nx)
    sys_ = chgo.linearize(t=t, x=x)
    assert isinstance(sys_, control.StateSpace)
    A, B, C, D = (np.asarray(M) for M in (sys_.A, sys_.B, sys_.C, sys_.D))
    # A: central differences of cl.rhs, column by column
    for j in range(cl.nx):
        h = 1e-4 * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        col = (np.asarray(cl.rhs(t, xp, p)) - np.asarray(cl.rhs(t, xm, p))).ravel() / (2 * h)
        err = np.max(np.abs(col - A[:, j]))
        assert err <= 1e-5 * max(1.0, np.max(np.abs(A[:, j]))), f"seed {seed}: column {j} err {err}"
    # B: the true plant's inverse inertia (Pinocchio, bodies scaled by 1 + theta)
    model = chgo.robot.model.copy()
    theta = cl.theta_true(p)
    for b in range(1, model.njoints):
        I = model.inertias[b]
        model.inertias[b] = pin.Inertia(I.mass * (1 + theta[b - 1]), I.lever, I.inertia * (1 + theta[b - 1]))
    data = model.createData()
    Minv = pin.computeMinverse(model, data, x[:2])
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    assert np.allclose(B[2:4, :], Minv, rtol=1e-9, atol=1e-12)
    assert np.all(B[:2] == 0) and np.all(B[4:] == 0)
    # C: central differences of the errors from cl.outputs
    names = cl.outputs.name_out()

    def errors(xx):
        o = cl.outputs(t, xx, p)
        qr, qh, qdh = (np.asarray(o[names.index(k)]).ravel() for k in ("qr", "qhat", "qdhat"))
        return np.concatenate([qr - xx[:2], xx[:2] - qh, xx[2:4] - qdh])

    for j in range(cl.nx):
        xp, xm = x.copy(), x.copy()
        xp[j] += 1e-6
        xm[j] -= 1e-6
        assert np.allclose((errors(xp) - errors(xm)) / 2e-6, C[:, j], atol=1e-8), f"column {j}"
    assert np.all(D == 0)
    assert sys_.input_labels == ["tau_d[0]", "tau_d[1]"]
    assert sys_.output_labels == ["e_q[0]", "e_q[1]", "e_qhat[0]", "e_qhat[1]", "e_qdhat[0]", "e_qdhat[1]"]
    assert sys_.state_labels[:4] == ["q[0]", "q[1]", "qd[0]", "qd[1]"] and "ahat" in sys_.state_labels


def test_linearize_poles_are_the_jacobian_eigenvalues(tmp_path):
    import control

    d = _slider(tmp_path, kp=9.0, kd=4.0, observer=(30.0, 200.0))
    sys_ = d.linearize(t=0.4)
    A = np.asarray(d.closed_loop().jac(0.4, rates.reference_state(d, 0.4), d.parameter_values()))
    got = np.sort_complex(np.asarray(control.poles(sys_)))
    want = np.sort_complex(np.linalg.eigvals(A))
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9)
    # the PD on m = 2: s^2 + (kd/m) s + kp/m, i.e. s = -1 +- i sqrt(3.5); and the observer's pair
    assert np.min(np.abs(want - complex(-1.0, math.sqrt(3.5)))) < 1e-9
    assert np.min(np.abs(want - (-10.0))) < 1e-9 and np.min(np.abs(want - (-20.0))) < 1e-9


# ---------------------------------------------------------------------------
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "workbench.cli", "design", "rate", *args],
                          capture_output=True, text=True, timeout=600)


def test_cli_rate_json_and_bad_input(tmp_path):
    r = _cli("--scenario", "ch5-hgo-case4", "--samples", "3", "--rate", "1000", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert set(data["observer"]) == {"euler", "rk4", "zoh"} and data["observer"]["zoh"] == "inf"
    assert 0 < data["closed_loop"]["euler"] < 0.1 and data["noise_gain"]["euler"] > 0
    r = _cli("--scenario", "ch5-hgo-case4", "--samples", "3")
    assert r.returncode == 0 and "observer" in r.stdout and "closed loop" in r.stdout, r.stderr
    for bad in (["--scenario", "ch5-hgo-case4", "--rate", "0"], ["--scenario", "ch5-hgo-case4", "--rate", "nan"],
                ["--scenario", "ch5-hgo-case4", "--rate", "inf"], [], ["--scenario", "no-such-scenario"],
                ["--scenario", "ch5-hgo-case4", "--design", str(tmp_path / "x.py")]):
        r = _cli(*bad)
        assert r.returncode == 2, (bad, r.stdout, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, (bad, r.stderr)


def test_delay_shrinks_the_closed_loop_limit_and_simulation_agrees():
    """A computation delay of d samples (the loop map carries the last d commanded torques): the
    largest stable period falls with d, and sampled-data runs (the compiled loop, another route)
    stay on the reference below it and leave it above it."""
    import warnings

    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=300.0, Kd=30.0),
                  reference=wb.references.sinusoid(amplitude=0.3, omega=2.0), horizon=2.0, grid_step=0.01,
                  name="pd_delay_limits")
    lims = [d.rate_limits(samples=5, delay=k)["closed_loop"]["euler"] for k in (0, 1, 2)]
    assert lims[0] > 1.5 * lims[1] > 1.5 * 1.2 * lims[2] > 0, lims
    for k, lim in ((1, lims[1]), (2, lims[2])):
        errs = []
        for f in (0.8, 1.25):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = wb.simulate(d, sampling={"dt": f * lim, "delay": k, "method": "euler", "plant_solver": "dopri5"})
            errs.append(float(np.nanmax(np.abs(r.x["q"] - r.x["qr"]))))
        assert errs[0] < 0.05 and errs[1] > 20 * errs[0], (k, lim, errs)
    with pytest.raises(wb.WorkbenchError, match="whole number"):
        d.rate_limits(samples=3, delay=1.5)
    # delay 1: the buffer holds the commanded torque, so feeding it straight through (tau applied now)
    # gives the delay-0 map: Phi0 = A + B Mt with A, B the delay-1 map's plant blocks and Mt its buffer row
    m0 = rates.sampled_loop_map(d, 0.5, 1e-3, "euler")
    m1 = rates.sampled_loop_map(d, 0.5, 1e-3, "euler", delay=1)
    n = m0.shape[0]
    assert m1.shape == (n + 2, n + 2)
    assert np.allclose(m0, m1[:n, :n] + m1[:n, n:] @ m1[n:, :n], rtol=0, atol=1e-14)
    assert np.all(m1[n:, n:] == 0)
