"""The standard components against independent numpy/Pinocchio implementations.

Every law is evaluated through the real pipeline (``build_closed_loop(...).controller_fn``,
``.observer_fn``, ``.outputs`` and ``.rhs``) at seeded random states and compared with the
formula written here in numpy on Pinocchio's numerics (``pin.crba``, ``pin.rnea``,
``pin.computeCoriolisMatrix``, ``pin.computeGeneralizedGravity``, ``pin.aba``), with the
configuration error from ``pin.difference``. Robots: the thesis arm (2 joints), the UR5
(6) and the Kinova arm (three continuous joints: nq = 9, nv = 6).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.interpolate import CubicSpline

import workbench as wb
from workbench.loop.closed_loop import build_closed_loop
from workbench.components import KINDS, controllers, disturbances, observers, references
from workbench.errors import WorkbenchError

ROBOTS = ["thesis-arm", "ur5", "kinova"]
NSTATES = 4
_robots, _loops = {}, {}


def robot_of(name):
    if name not in _robots:
        _robots[name] = wb.load_robot(name)
    return _robots[name]


def loop(name, key, **kw):
    """A closed loop built once per (robot, key)."""
    if (name, key) not in _loops:
        _loops[(name, key)] = build_closed_loop(robot_of(name), **kw)
    return _loops[(name, key)]


# ---------------------------------------------------------------- numpy side
class Pin:
    """Pinocchio's numerics of one model (optionally with other dynamic parameters)."""

    def __init__(self, model, pi=None):
        self.model = model.copy() if pi is not None else model
        if pi is not None:
            for b in range(1, model.njoints):
                self.model.inertias[b] = pin.Inertia.FromDynamicParameters(np.asarray(pi[10 * (b - 1): 10 * b], float))
        self.data = self.model.createData()

    def M(self, q):
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def h(self, q, v):
        return pin.rnea(self.model, self.data, q, v, np.zeros(self.model.nv))

    def g(self, q):
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def C(self, q, v):
        return pin.computeCoriolisMatrix(self.model, self.data, q, v).copy()

    def aba(self, q, v, tau):
        return pin.aba(self.model, self.data, q, v, tau)


def draw(robot, seed):
    """Seeded random (q, qd, qr, qrd, qrdd) with q, qr on the manifold."""
    m = robot.model
    rng = np.random.default_rng(seed)
    q = pin.integrate(m, pin.neutral(m), rng.uniform(-np.pi, np.pi, m.nv))
    qr = pin.integrate(m, q, rng.uniform(-0.8, 0.8, m.nv))
    return q, rng.uniform(-2, 2, m.nv), qr, rng.uniform(-2, 2, m.nv), rng.uniform(-4, 4, m.nv), rng


def controller_params(cl, rng, names, lo=0.5, hi=20.0):
    """Random positive diagonal gains; returns ({name: value}, controller block vector)."""
    n = cl.n
    vals = {k: rng.uniform(lo, hi, n) for k in names}
    p = cl.pack_params({"controller": vals})
    return vals, cl.block_vector("controller", p)


def call_controller(cl, t, q, qd, qr, qrd, qrdd, p, z=None):
    f = cl.controller_fn
    args = [t, q, qd, qr, qrd, qrdd] + ([z] if z is not None else []) + [p]
    out = f(*args)
    out = out if isinstance(out, (tuple, list)) else [out]
    return [np.asarray(o).ravel() for o in out]


def close(a, b, tol, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    err = np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))
    assert err < tol, f"{what}: relative error {err:.3g} (pipeline {a}, numpy {b})"


# ---------------------------------------------------------------- controllers
def _sat(x):
    return np.clip(x, -1.0, 1.0)


LAWS = {
    # name: (factory, gains, numpy law(P, q, qd, qr, qrd, qrdd, e, ed, gains))
    "pd_gravity": (controllers.pd_gravity, ("Kp", "Kd"),
                   lambda P, q, qd, qr, qrd, qrdd, e, ed, k: P.g(q) + k["Kp"] * e + k["Kd"] * ed),
    "computed_torque": (controllers.computed_torque, ("Kp", "Kd"),
                        lambda P, q, qd, qr, qrd, qrdd, e, ed, k: P.M(q) @ (qrdd + k["Kd"] * ed + k["Kp"] * e) + P.h(q, qd)),
    "sliding_mode": (controllers.sliding_mode, ("Lambda", "K", "phi"),
                     lambda P, q, qd, qr, qrd, qrdd, e, ed, k: P.M(q) @ (
                         qrdd + k["Lambda"] * ed + k["K"] * _sat((ed + k["Lambda"] * e) / k["phi"])) + P.h(q, qd)),
    "sliding_mode_unscaled": (lambda: controllers.sliding_mode(scaled=False), ("Lambda", "K", "phi"),
                              lambda P, q, qd, qr, qrd, qrdd, e, ed, k: P.M(q) @ (qrdd + k["Lambda"] * ed) + P.h(q, qd)
                              + k["K"] * _sat((ed + k["Lambda"] * e) / k["phi"])),
    "passivity_based": (controllers.passivity_based, ("Lambda", "K"),
                        lambda P, q, qd, qr, qrd, qrdd, e, ed, k: P.M(q) @ (qrdd + k["Lambda"] * ed)
                        + P.C(q, qd) @ (qrd + k["Lambda"] * e) + P.g(q) + k["K"] * (ed + k["Lambda"] * e)),
}


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("law", sorted(LAWS))
def test_stateless_controller_vs_numpy(robot, law):
    factory, gains, ref = LAWS[law]
    cl = loop(robot, law, controller=factory())
    R = robot_of(robot)
    P = Pin(R.model)
    for k in range(NSTATES):
        seed = 1000 + 17 * k + len(law)
        q, qd, qr, qrd, qrdd, rng = draw(R, seed)
        vals, p = controller_params(cl, rng, gains, lo=0.01 if law.startswith("sliding") else 0.5)
        if law.startswith("sliding"):
            vals["phi"] = vals["phi"] * 0.05  # some joints inside, some outside the boundary layer
            p = controller_params_fixed(cl, vals)
        (tau,) = call_controller(cl, 0.3, q, qd, qr, qrd, qrdd, p)
        e = pin.difference(R.model, q, qr)  # qr (-) q on the manifold
        close(tau, ref(P, q, qd, qr, qrd, qrdd, e, qrd - qd, vals), 1e-9, f"{law} on {robot}, seed {seed}")


def controller_params_fixed(cl, vals):
    p = cl.pack_params({"controller": vals})
    sl = cl.param_slices()
    return np.concatenate([p[sl[f"controller.{k}"]] for k, _ in cl.blocks["controller"]])


def test_sliding_mode_boundary_layer_is_exercised():
    """The seeded draws above put s both inside and outside the layer (else the test is weak)."""
    R = robot_of("ur5")
    inside = outside = 0
    for k in range(NSTATES):
        seed = 1000 + 17 * k + len("sliding_mode")
        q, qd, qr, qrd, qrdd, rng = draw(R, seed)
        vals = {g: rng.uniform(0.01, 20.0, R.nv) for g in ("Lambda", "K", "phi")}
        s = (qrd - qd) + vals["Lambda"] * pin.difference(R.model, q, qr)
        r = np.abs(s) / (0.05 * vals["phi"])
        inside, outside = inside + np.sum(r < 1), outside + np.sum(r > 1)
    assert inside > 0 and outside > 0, f"inside {inside}, outside {outside}"


def _columns_of(R, base, ar, vr, q, qd):
    """Ysl_b column by column from Pinocchio: the dynamics are linear in pi, so column j is
    ``sl(pi0 + e_j) - sl(pi0)`` with ``sl(pi) = M ar + C(q, qd) vr + g`` (pi0 keeps every mass > 0)."""
    pi0 = R.symbolic().pi

    def sl(pi):
        P = Pin(R.model, pi)
        return P.M(q) @ ar + P.C(q, qd) @ vr + P.g(q)

    s0 = sl(pi0)
    cols = []
    for j in base.columns:
        pi = pi0.copy()
        pi[j] += 1.0
        cols.append(sl(pi) - s0)
    return np.array(cols).T


@pytest.mark.parametrize("robot", ROBOTS)
def test_slotine_li_vs_numpy(robot):
    R = robot_of(robot)
    cl = loop(robot, "slotine_li", controller=controllers.slotine_li())
    sym = R.symbolic()
    base = sym.base
    P = Pin(R.model)
    for k in range(2):
        seed = 2000 + k
        q, qd, qr, qrd, qrdd, rng = draw(R, seed)
        vals = {g: rng.uniform(0.5, 20.0, R.nv) for g in ("Lambda", "K")}
        vals["Gamma"] = rng.uniform(0.1, 3.0, base.rank)
        p = controller_params_fixed(cl, vals)
        e, ed = pin.difference(R.model, q, qr), qrd - qd
        vr, ar, s = qrd + vals["Lambda"] * e, qrdd + vals["Lambda"] * ed, ed + vals["Lambda"] * e
        Yb = _columns_of(R, base, ar, vr, q, qd)
        # (a) at the nominal base parameters the law is M ar + C vr + g + K s of the full model
        beta0 = base.values(sym.pi)
        tau, zdot = call_controller(cl, 0.1, q, qd, qr, qrd, qrdd, p, beta0)
        close(tau, P.M(q) @ ar + P.C(q, qd) @ vr + P.g(q) + vals["K"] * s, 1e-8, f"slotine_li at beta0 on {robot}, seed {seed}")
        # (b) at a random estimate: tau = Yb thetahat + K s, thetahat' = Gamma Yb^T s
        th = beta0 + rng.normal(0, 0.3, base.rank)
        tau, zdot = call_controller(cl, 0.1, q, qd, qr, qrd, qrdd, p, th)
        close(tau, Yb @ th + vals["K"] * s, 1e-9, f"slotine_li tau on {robot}, seed {seed}")
        close(zdot, vals["Gamma"] * (Yb.T @ s), 1e-9, f"slotine_li thetahat' on {robot}, seed {seed}")


def test_slotine_li_initial_state_and_truth():
    """thetahat starts at the nominal base parameters G pi0 (or theta0); the truth is G pi_true."""
    R = robot_of("thesis-arm")
    sym = R.symbolic()
    cl = loop("thesis-arm", "slotine_li", controller=controllers.slotine_li())
    x0 = cl.initial_state(np.zeros(R.nq), np.zeros(R.nv))
    np.testing.assert_allclose(cl.split_state(x0)["thetahat"], sym.base.grouping @ sym.pi, rtol=1e-12)
    th0 = np.arange(1.0, sym.base.rank + 1)
    cl2 = build_closed_loop(R, controllers.slotine_li(theta0=th0))
    np.testing.assert_allclose(cl2.split_state(cl2.initial_state(np.zeros(2), np.zeros(2)))["thetahat"], th0)
    theta = np.array([0.1, -0.2])
    tr = controllers.slotine_li().truth(R, {"theta": list(theta)})["thetahat"]
    pi_true = np.concatenate([sym.pi[10 * b: 10 * b + 10] * (1 + theta[b]) for b in range(2)])
    np.testing.assert_allclose(tr, sym.base.grouping @ pi_true, rtol=1e-12)
    with pytest.raises(WorkbenchError, match="theta0 must have"):
        build_closed_loop(R, controllers.slotine_li(theta0=[1.0]))
    with pytest.raises(WorkbenchError, match="Gamma must have"):
        build_closed_loop(R, controllers.slotine_li(Gamma=[1.0, 2.0]))


def test_gain_bounds_are_checked():
    cl = loop("thesis-arm", "passivity_based", controller=controllers.passivity_based())
    with pytest.raises(WorkbenchError, match="controller.K must be > 0"):
        cl.pack_params({"controller": {"K": [1.0, -1.0]}})
    with pytest.raises(WorkbenchError, match="must be numeric"):
        cl.pack_params({"controller": {"Lambda": "3"}})


# ---------------------------------------------------------------- observers
def _tangent(model, q, v, h=1e-6):
    """dq/dt = T(q) v by central differences of pin.integrate (manifold)."""
    return (pin.integrate(model, q, h * v) - pin.integrate(model, q, -h * v)) / (2 * h)


OBSERVERS = {
    "luenberger": (observers.luenberger, lambda rng, n: (np.diag(rng.uniform(50, 300, n)) + rng.normal(0, 5, (n, n)),
                                                         np.diag(rng.uniform(1e3, 1e4, n)) + rng.normal(0, 50, (n, n)))),
    "high_gain": (observers.high_gain, None),
}


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("name", sorted(OBSERVERS))
def test_observer_vs_numpy(robot, name):
    R = robot_of(robot)
    factory, gains = OBSERVERS[name]
    cl = loop(robot, "obs-" + name, controller=controllers.pd_gravity(), observer=factory())
    P = Pin(R.model)
    n = R.nv
    sl = cl.param_slices()
    for k in range(NSTATES):
        seed = 3000 + 13 * k + len(name)
        q, qd, qhat, qdhat, tau, rng = draw(R, seed)
        tau = 5 * tau
        if name == "luenberger":
            L1, L2 = gains(rng, n)
            vals = {"L": np.vstack([L1, L2]).ravel(order="F")}
        else:
            vals = {"alpha1": rng.uniform(1, 3), "alpha2": rng.uniform(0.5, 2), "eps": rng.uniform(0.005, 0.05)}
            L1 = np.eye(n) * vals["alpha1"] / vals["eps"]
            L2 = np.eye(n) * vals["alpha2"] / vals["eps"] ** 2
        pfull = cl.pack_params({"observer": vals})
        p = np.concatenate([pfull[sl[f"observer.{kk}"]] for kk, _ in cl.blocks["observer"]])
        z = np.concatenate([qhat, qdhat])
        zdot, qh, qdh = (np.asarray(o).ravel() for o in cl.observer_fn(0.2, q, tau, z, p))
        e = pin.difference(R.model, qhat, q)  # y (-) qhat
        want = np.concatenate([_tangent(R.model, qhat, qdhat + L1 @ e), P.aba(qhat, qdhat, tau) + L2 @ e])
        close(zdot, want, 1e-7, f"{name} on {robot}, seed {seed}")
        close(qh, qhat, 1e-15, "qhat")
        close(qdh, qdhat, 1e-15, "qdhat")


def test_luenberger_wrong_gain_size():
    R = robot_of("thesis-arm")
    with pytest.raises(WorkbenchError, match="L must be 2n x n = 4 x 2"):
        build_closed_loop(R, controllers.pd_gravity(), observer=observers.luenberger(L=np.ones((3, 2))))


# ---------------------------------------------------------------- closed loop with a disturbance (rhs)
@pytest.mark.parametrize("robot", ["ur5", "kinova"])
def test_closed_loop_rhs_with_tip_step(robot):
    """qdd of the pipeline's rhs = aba(q, qd, tau + J^T F) with the step force on (Pinocchio)."""
    R = robot_of(robot)
    cl = loop(robot, "rhs-step", controller=controllers.computed_torque(),
              disturbance=disturbances.step([3.0, -2.0, 5.0], t_on=0.5), reference=references.quintic(0.1, 0.6, 0.0, 1.0))
    P = Pin(R.model)
    q, qd, _, _, _, rng = draw(R, 4000)
    x = np.concatenate([q, qd])
    for t in (0.2, 0.7):
        xdot = np.asarray(cl.rhs(t, x, cl.p0)).ravel()
        out = dict(zip(cl.outputs.name_out(), (np.asarray(o).ravel() for o in cl.outputs(t, x, cl.p0))))
        F = np.array([3.0, -2.0, 5.0]) * (t >= 0.5)
        close(out["fext"], F, 1e-15, f"step force at t={t}")
        pin.computeJointJacobians(R.model, P.data, q)
        pin.updateFramePlacements(R.model, P.data)
        J = pin.getFrameJacobian(R.model, P.data, R.tip_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        close(xdot[R.nq:], P.aba(q, qd, out["tau"] + J.T @ F), 1e-9, f"rhs qdd on {robot}, t={t}, seed 4000")
        close(xdot[:R.nq], _tangent(R.model, q, qd), 1e-7, f"rhs qdot on {robot}")


# ---------------------------------------------------------------- references
def ref_outputs(cl, t):
    x = np.zeros(cl.nx)
    out = dict(zip(cl.outputs.name_out(), cl.outputs(t, x, cl.p0)))
    return [np.asarray(out[k]).ravel() for k in ("qr", "qrd", "qrdd")]


def test_quintic_boundary_conditions_and_closed_form():
    R = robot_of("ur5")
    rng = np.random.default_rng(5000)
    q0, q1 = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    t0, t1 = 0.5, 2.5
    cl = build_closed_loop(R, controllers.pd_gravity(), reference=references.quintic(q0, q1, t0, t1))
    for t, want in ((0.0, q0), (t0, q0), (t1, q1), (4.0, q1)):
        qr, qrd, qrdd = ref_outputs(cl, t)
        close(qr, want, 1e-14, f"quintic qr({t})")
        close(qrd, 0 * q0, 1e-14, f"quintic qrd({t})")
        close(qrdd, 0 * q0, 1e-12, f"quintic qrdd({t})")
    # inside: the minimum-jerk polynomial, and derivatives by central differences in t (seed 5000)
    T = t1 - t0
    for t in rng.uniform(t0, t1, 4):
        s = (t - t0) / T
        qr, qrd, qrdd = ref_outputs(cl, t)
        close(qr, q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1e-13, f"quintic at t={t}")
        h = 1e-5
        fd1 = (ref_outputs(cl, t + h)[0] - ref_outputs(cl, t - h)[0]) / (2 * h)
        fd2 = (ref_outputs(cl, t + h)[1] - ref_outputs(cl, t - h)[1]) / (2 * h)
        close(qrd, fd1, 1e-7, f"quintic qrd vs finite differences at t={t}, seed 5000")
        close(qrdd, fd2, 1e-7, f"quintic qrdd vs finite differences at t={t}, seed 5000")
    # midpoint: exactly halfway, peak velocity 15/8 (q1 - q0)/T
    qr, qrd, _ = ref_outputs(cl, t0 + T / 2)
    close(qr, (q0 + q1) / 2, 1e-14, "quintic midpoint")
    close(qrd, 15 / 8 * (q1 - q0) / T, 1e-13, "quintic peak velocity")
    with pytest.raises(WorkbenchError, match="t0 < t1"):
        references.quintic(t0=2.0, t1=1.0)


@pytest.mark.parametrize("bc", ["clamped", "natural"])
def test_spline_vs_scipy(bc):
    R = robot_of("thesis-arm")
    rng = np.random.default_rng(5100)
    times = np.cumsum(rng.uniform(0.3, 1.0, 6))
    wps = rng.uniform(-1, 1, (6, 2))
    cl = build_closed_loop(R, controllers.pd_gravity(), reference=references.spline(times, wps, bc_type=bc))
    cs = CubicSpline(times, wps, axis=0, bc_type=bc)
    ts = list(rng.uniform(times[0], times[-1], 12)) + list(times)
    for t in ts:
        qr, qrd, qrdd = ref_outputs(cl, t)
        close(qr, cs(t), 1e-12, f"spline({bc}) qr at t={t}, seed 5100")
        close(qrd, cs(t, 1), 1e-11, f"spline({bc}) qrd at t={t}, seed 5100")
        if t not in (times[0], times[-1]):
            close(qrdd, cs(t, 2), 1e-10, f"spline({bc}) qrdd at t={t}, seed 5100")
    # constant outside the waypoint times
    for t, want in ((times[0] - 1.0, wps[0]), (times[-1] + 1.0, wps[-1])):
        qr, qrd, qrdd = ref_outputs(cl, t)
        close(qr, want, 1e-12, f"spline({bc}) held outside at t={t}")
        assert np.all(qrd == 0) and np.all(qrdd == 0)
    # the end conditions
    if bc == "clamped":
        close(ref_outputs(cl, times[0])[1], [0, 0], 1e-12, "clamped start velocity")
        close(ref_outputs(cl, times[-1] - 1e-12)[1], [0, 0], 1e-9, "clamped end velocity")
    else:
        close(ref_outputs(cl, times[0])[2], [0, 0], 1e-10, "natural start acceleration")


def test_spline_bad_input():
    with pytest.raises(WorkbenchError, match="strictly increasing"):
        references.spline([0, 1, 1], np.zeros((3, 2)))
    with pytest.raises(WorkbenchError, match="shape"):
        references.spline([0, 1, 2], np.zeros((2, 2)))
    with pytest.raises(WorkbenchError, match="bc_type"):
        references.spline([0, 1], np.zeros((2, 2)), bc_type="periodic-ish")
    with pytest.raises(WorkbenchError, match="2 joint column"):
        build_closed_loop(robot_of("ur5"), controllers.pd_gravity(), reference=references.spline([0, 1], np.zeros((2, 2))))


def _write(path, text):
    path.write_text(text)
    return path


def test_csv_reference_vs_scipy(tmp_path):
    rng = np.random.default_rng(5200)
    t = np.cumsum(rng.uniform(0.1, 0.5, 8))
    Y = rng.uniform(-1, 1, (8, 2))
    f = _write(tmp_path / "ref.csv", "t, q1, q2\n" + "".join(f"{float(a)!r}, {float(b)!r}, {float(c)!r}\n" for a, (b, c) in zip(t, Y)))
    cl = build_closed_loop(robot_of("thesis-arm"), controllers.pd_gravity(), reference=references.csv(f))
    cs = CubicSpline(t, Y, axis=0, bc_type="clamped")
    for tt in rng.uniform(t[0], t[-1], 8):
        qr, qrd, qrdd = ref_outputs(cl, tt)
        close(qr, cs(tt), 1e-12, f"csv qr at t={tt}, seed 5200")
        close(qrd, cs(tt, 1), 1e-11, f"csv qrd at t={tt}, seed 5200")
        close(qrdd, cs(tt, 2), 1e-10, f"csv qrdd at t={tt}, seed 5200")
    with pytest.raises(WorkbenchError, match="2 joint column.*6 joints"):
        build_closed_loop(robot_of("ur5"), controllers.pd_gravity(), reference=references.csv(f))


@pytest.mark.parametrize("text, match", [
    (None, "no such file"),
    ("time, q1\n0, 1\n1, 2\n", "header must be 't, name1"),
    ("t\n0\n1\n", "header must be"),
    ("t, q1\n0, 1\n0, 2\n", "strictly increasing"),
    ("t, q1, q2\n0, 1, 2\n1, 2\n", "line 3: 2 columns, the header has 3"),
    ("t, q1\n0, 1\n1, x\n", "line 3: non-numeric"),
    ("t, q1\n0, 1\n", "at least 2 samples"),
    ("t, q1\n", "no samples"),
    ("", "empty"),
])
def test_csv_reference_bad_files(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    if text is not None:
        f.write_text(text)
    with pytest.raises(WorkbenchError, match=match) as info:
        references.csv(f)
    msg = str(info.value)
    assert "\n" not in msg and str(tmp_path) not in msg and "bad.csv" in msg, msg


def test_csv_reference_needs_a_file():
    with pytest.raises(WorkbenchError, match="needs the file"):
        KINDS["reference"]["csv"]()


# ---------------------------------------------------------------- disturbances
def dist_outputs(cl, t, x=None):
    x = np.zeros(cl.nx) if x is None else x
    out = dict(zip(cl.outputs.name_out(), cl.outputs(t, x, cl.p0)))
    return np.asarray(out["fext"]).ravel()


def test_step_disturbance():
    R = robot_of("ur5")
    cl = build_closed_loop(R, controllers.pd_gravity(), disturbance=disturbances.step([1.0, 2.0, -3.0], t_on=0.75))
    assert cl.breaks(cl.p0) == [0.75]
    close(dist_outputs(cl, 0.7), [0, 0, 0], 1e-15, "step before t_on")
    close(dist_outputs(cl, 0.75), [1, 2, -3], 1e-15, "step at t_on")
    close(dist_outputs(cl, 3.0), [1, 2, -3], 1e-15, "step after t_on")
    cl0 = build_closed_loop(R, controllers.pd_gravity(), disturbance=disturbances.step(t_on=0.75))
    assert cl0.breaks(cl0.p0) == []  # zero amplitude: no break
    # joint torques, scalar broadcast; a wrench of 6
    clj = build_closed_loop(R, controllers.pd_gravity(), disturbance=disturbances.step(2.0, t_on=0.1, target="joint"))
    close(dist_outputs(clj, 1.0), np.full(6, 2.0), 1e-15, "joint step")
    clw = build_closed_loop(R, controllers.pd_gravity(), disturbance=disturbances.step([1, 2, 3, 0.1, 0.2, 0.3], t_on=0.1))
    close(dist_outputs(clw, 1.0), [1, 2, 3, 0.1, 0.2, 0.3], 1e-15, "wrench step")
    with pytest.raises(WorkbenchError, match="3 .force. or 6"):
        disturbances.step([1.0, 2.0])
    with pytest.raises(WorkbenchError, match="target must be"):
        disturbances.step(target="elbow")


def test_csv_disturbance_vs_numpy_interp(tmp_path):
    rng = np.random.default_rng(5300)
    t = np.cumsum(rng.uniform(0.05, 0.4, 10))
    F = rng.normal(0, 5, (10, 3))
    f = _write(tmp_path / "force.csv", "t, fx, fy, fz\n" + "".join(", ".join(repr(float(v)) for v in [a, *row]) + "\n" for a, row in zip(t, F)))
    cl = build_closed_loop(robot_of("ur5"), controllers.pd_gravity(), disturbance=disturbances.csv(f))
    for tt in list(rng.uniform(t[0] - 0.5, t[-1] + 0.5, 12)) + list(t):
        want = [np.interp(tt, t, F[:, i]) for i in range(3)]
        close(dist_outputs(cl, tt), want, 1e-12, f"csv force at t={tt}, seed 5300")
    # joint torques: the size is checked against the robot
    fj = _write(tmp_path / "tau.csv", "t, tau1, tau2\n0, 1, 2\n1, 3, 4\n")
    clj = build_closed_loop(robot_of("thesis-arm"), controllers.pd_gravity(), disturbance=disturbances.csv(fj, target="joint"))
    close(dist_outputs(clj, 0.25), [1.5, 2.5], 1e-14, "csv joint torque")
    with pytest.raises(WorkbenchError, match="2 joint torque column.*6 joints"):
        build_closed_loop(robot_of("ur5"), controllers.pd_gravity(), disturbance=disturbances.csv(fj, target="joint"))
    with pytest.raises(WorkbenchError, match="3 columns .or a wrench 6"):
        disturbances.csv(fj)
    with pytest.raises(WorkbenchError, match="no such file"):
        disturbances.csv(tmp_path / "missing.csv")


def test_registry_holds_the_library():
    assert set(KINDS["controller"]) >= {"pd_gravity", "computed_torque", "slotine_li", "sliding_mode", "passivity_based"}
    assert set(KINDS["observer"]) >= {"luenberger", "high_gain"}
    assert set(KINDS["reference"]) >= {"sinusoid", "quintic", "spline", "csv"}
    assert set(KINDS["disturbance"]) >= {"sinusoid", "step", "csv"}
    for role, kinds in KINDS.items():
        for name, factory in kinds.items():
            doc = factory.__doc__ or ""
            assert ".. math::" in doc, f"{role} {name}: docstring without the law in a math block"


def test_slotine_li_lyapunov_function_decreases_along_a_simulation():
    """On a 20 % wrong plant, V = 1/2 s^T M_true s + 1/2 btilde^T Gamma^-1 btilde computed in
    numpy (Pinocchio's crba on the true parameters) is non-increasing along the simulated
    closed loop (CVODES on the CasADi VM), and V(t) - V(0) is the integral of -s^T K s."""
    from workbench.sim.simulation import simulate_design

    R = robot_of("thesis-arm")
    sym = R.symbolic()
    theta = np.array([0.2, -0.15])
    d = wb.Design(R, controllers.slotine_li(Lambda=4.0, K=8.0, Gamma=2.0), uncertainty=theta, horizon=2.0,
                  reference=references.sinusoid(amplitude=0.6, omega=2.0), qd0=[0.5, -0.5], grid_step=0.0005)
    res = simulate_design(d, backend="vm", overrides={"solver": {"abstol": 1e-11, "reltol": 1e-10}})
    pi_true = np.concatenate([sym.pi[10 * b: 10 * b + 10] * (1 + theta[b]) for b in range(2)])
    beta = sym.base.grouping @ pi_true
    Ptrue = Pin(R.model, pi_true)
    q, qd, qr, qrd = (np.asarray(res.x[k]) for k in ("q", "qd", "qr", "qrd"))
    th = np.asarray(res.x["thetahat"])
    V, W = [], []
    for k in range(len(res.t)):
        s = (qrd[k] - qd[k]) + 4.0 * (qr[k] - q[k])
        bt = th[k] - beta
        V.append(0.5 * s @ Ptrue.M(q[k]) @ s + 0.5 * bt @ bt / 2.0)
        W.append(-8.0 * s @ s)
    V, W = np.array(V), np.array(W)
    assert V[0] > 0.1, V[0]
    assert np.all(np.diff(V) <= 1e-9 * V[0]), f"V increases by {np.max(np.diff(V)):.3g}"
    from scipy.integrate import cumulative_trapezoid

    drop = cumulative_trapezoid(W, res.t, initial=0.0)  # V(t) - V(0) = int_0^t -s^T K s (O(dt^2) error)
    err = np.max(np.abs((V - V[0]) - drop)) / V[0]
    assert err < 3e-4, f"V(t) - V(0) differs from the integral of -s^T K s by {err:.3g} V(0)"


@pytest.mark.parametrize("kind", ["pd_gravity", "computed_torque", "slotine_li", "sliding_mode", "passivity_based"])
def test_every_controller_tracks_in_simulation(kind):
    """End to end (CVODES on the CasADi VM, thesis arm, observer in the loop): starting 0.2 rad
    off a sinusoid (a set point for PD + gravity) on the nominal plant (10 % heavier for the
    adaptive Slotine-Li), the tracking error shrinks at least fivefold in 3 s."""
    from workbench.sim.simulation import simulate_design

    R = robot_of("thesis-arm")
    amp = 0.0 if kind == "pd_gravity" else 0.3
    d = wb.Design(R, KINDS["controller"][kind](), observer=observers.high_gain(),
                  uncertainty=0.1 if kind == "slotine_li" else 0.0, horizon=3.0,
                  reference=references.sinusoid(amplitude=amp, omega=1.5, offset=[0.5, -0.3]), q0=[0.7, -0.1],
                  grid_step=0.01)
    res = simulate_design(d, backend="vm")
    err = np.abs(np.asarray(res.x["q"]) - np.asarray(res.x["qr"])).max(axis=1)
    final = err[res.t >= 2.5].max()
    assert np.all(np.isfinite(err)) and final < err[0] / 5, f"{kind}: |e| from {err[0]:.3g} to {final:.3g}"


def test_spline_reference_and_csv_disturbance_in_simulation(tmp_path):
    """A clamped spline reference and a CSV joint-torque disturbance in one simulated loop."""
    from workbench.sim.simulation import simulate_design

    R = robot_of("thesis-arm")
    f = _write(tmp_path / "tau.csv", "t, tau1, tau2\n0, 0, 0\n0.5, 0.2, -0.1\n1.0, 0.0, 0.0\n")
    ref = references.spline([0.0, 0.5, 1.0, 1.5], [[0, 0], [0.3, -0.2], [0.5, 0.1], [0.4, 0.0]])
    d = wb.Design(R, controllers.computed_torque(), reference=ref, disturbance=disturbances.csv(f, target="joint"),
                  horizon=2.0, grid_step=0.01)
    res = simulate_design(d, backend="vm")
    k = np.searchsorted(res.t, 0.5)
    close(np.asarray(res.x["fext"])[k], [0.2, -0.1], 1e-12, "csv disturbance at t = 0.5 in the results")
    close(np.asarray(res.x["qr"])[-1], [0.4, 0.0], 1e-12, "spline end value held")
    assert np.abs(np.asarray(res.x["q"]) - np.asarray(res.x["qr"])).max() < 0.05
