"""Chapter 6 synchronization: (6.18)-(6.28) controller, the loop of (6.20), TVHGO (6.49)-(6.50), runs.

Independent route: Pinocchio (CRBA, RNEA, Coriolis matrix, frame Jacobian, ABA) and numpy
formulas written here from the printed equations, never the workbench's CasADi graphs.
"""
from __future__ import annotations

import copy
import json

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import workbench as wb
from khan2015_study import sync, sync_loop
from workbench.errors import WorkbenchError

SEED = 20150406


@pytest.fixture(scope="module")
def arm():
    return wb.load_robot("thesis-arm")


# ---------------------------------------------------------------- numpy / Pinocchio reference
def pin_M(model, q):
    M = pin.crba(model, model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def pin_h(model, q, v):
    return pin.rnea(model, model.createData(), q, v, np.zeros(model.nv))


def pin_Mdot(model, q, v):
    C = pin.computeCoriolisMatrix(model, model.createData(), q, v)
    return C + C.T


def pin_J(robot, q):
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    return pin.getFrameJacobian(robot.model, data, robot.tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]


def mass_model(robot, dm):
    """Thesis arm with the point masses changed by ``dm`` (kg)."""
    model = copy.deepcopy(robot.model)
    for b in range(1, model.njoints):
        I = model.inertias[b]
        f = 1 + dm[b - 1] / I.mass
        model.inertias[b] = pin.Inertia(I.mass * f, I.lever, I.inertia * f)
    return model


def pin_Phi(robot, q, v):
    h0 = pin_h(robot.model, q, v)
    return np.column_stack([pin_h(mass_model(robot, np.eye(2)[j]), q, v) - h0 for j in range(2)])


def np_references(K, d, Q):
    """(6.18)-(6.20): ``d - sum_j K_ij (Q_i - Q_j)`` for rows ``Q`` (p, n)."""
    p = Q.shape[0]
    return np.array([d - sum(K[i, j] * (Q[i] - Q[j]) for j in range(p) if j != i) for i in range(p)])


def np_arm_controller(robot, t, q, qd, qr, qrd, qrdd, ahat, etahat, Th, g):
    """(6.17), (6.21)-(6.28) with numpy + Pinocchio."""
    Kd, Lam = g["Kd"], g["Lambda"]
    Kp = Lam * Kd
    eps, epsd = qr - q, qrd - qd
    S = epsd + Lam * eps
    Sr = qrdd + Lam * epsd
    M0, h0, M0dot, J = pin_M(robot.model, q), pin_h(robot.model, q, qd), pin_Mdot(robot.model, q, qd), pin_J(robot, q)
    Phi = pin_Phi(robot, q, qd)
    d3 = g["delta"] * np.exp(-g["sigma"] * t) / 3
    nS, nSr, nJS = np.linalg.norm(S), np.linalg.norm(Sr), np.linalg.norm(J @ S)
    ta1 = ahat * S * (0.5 + ahat / (nS * ahat + d3) + ahat * (Sr @ Sr) / (nSr * nS * ahat + d3))
    ta2 = Phi @ Th + etahat**2 * J.T @ (J @ S) / (nJS * etahat + d3)
    tau = h0 + M0 @ Sr + (0.5 * M0dot + 2 * np.diag(Kp)) @ S + ta1 + ta2 - Kp * epsd - Kd * eps
    return tau, g["gamma_a"] * ((nSr + 1) * nS + 0.5 * S @ S), g["gamma_eta"] * nJS, g["Gamma"] * (Phi.T @ S)


GAINS = {"Kd": np.array([2.0, 3.0]), "Lambda": np.array([5.0, 8.0]), "delta": 0.2, "sigma": 0.1, "gamma_a": 0.03,
         "gamma_eta": 0.05, "Gamma": np.array([0.5, 0.7])}


def gains_vector():
    g = GAINS
    return np.concatenate([g["Kd"], g["Lambda"], [g["delta"], g["sigma"], g["gamma_a"], g["gamma_eta"]], g["Gamma"]])


# ---------------------------------------------------------------- tests
@pytest.mark.parametrize("coupling", [{"kind": "all-to-all", "gain": 0.7},
                                      {"kind": "table", "table": [[0, 0.3, 1.1, 0], [0.2, 0, 0, 0.4],
                                                                  [0.9, 0.5, 0, 0.1], [0, 0.6, 0.8, 0]]}])
def test_sync_controller_matches_numpy(arm, coupling):
    p, n = 4, 2
    rng = np.random.default_rng(SEED)
    f = sync.sync_controller(arm, p, coupling)
    K = sync.coupling_table(p, n, coupling)
    for trial in range(3):
        t = float(rng.uniform(0, 5))
        Q, V, A = rng.uniform(-1.5, 1.5, (p, n)), rng.uniform(-2, 2, (p, n)), rng.uniform(-5, 5, (p, n))
        d0, d1, d2 = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        ah, eh = rng.uniform(0.01, 2, p), rng.uniform(0.01, 2, p)
        Th = rng.uniform(-0.5, 0.5, (2, p))
        out = f(t, Q.T, V.T, A.T, d0, d1, d2, ah[None, :], eh[None, :], Th, gains_vector())
        qr, qrd, qrdd = np_references(K, d0, Q), np_references(K, d1, V), np_references(K, d2, A)
        for i in range(p):
            tau, ad, ed, Td = np_arm_controller(arm, t, Q[i], V[i], qr[i], qrd[i], qrdd[i], ah[i], eh[i], Th[:, i], GAINS)
            msg = f"seed {SEED}, trial {trial}, arm {i}"
            np.testing.assert_allclose(np.asarray(out[0])[:, i], tau, rtol=1e-10, atol=1e-10, err_msg=msg)
            np.testing.assert_allclose(np.asarray(out[1])[:, i], qr[i], rtol=1e-12, atol=1e-12, err_msg=msg)
            np.testing.assert_allclose(np.asarray(out[3])[:, i], qrdd[i], rtol=1e-12, atol=1e-12, err_msg=msg)
            np.testing.assert_allclose(float(np.asarray(out[5])[0, i]), ad, rtol=1e-10, err_msg=msg)
            np.testing.assert_allclose(float(np.asarray(out[6])[0, i]), ed, rtol=1e-10, atol=1e-14, err_msg=msg)
            np.testing.assert_allclose(np.asarray(out[7])[:, i], Td, rtol=1e-10, atol=1e-12, err_msg=msg)


def _state(sl, rng):
    p, n = sl.p, sl.n
    Q = np.column_stack([rng.uniform(0.3, 0.8, p), rng.uniform(-0.5, 0.5, p)])
    V = rng.uniform(-1, 1, (p, n))
    return sl.initial_state(Q, V, x1hat=Q + 0.01 * rng.normal(size=(p, n)), x2hat=V + 0.05 * rng.normal(size=(p, n)),
                            ahat=0.1, etahat=0.4, Thetahat=[0.1, -0.05])


@pytest.mark.parametrize("loop", ["exact", "estimated"])
@pytest.mark.parametrize("coupling", [0.5, {"kind": "ring", "gain": [0.4, 0.9]}])
def test_loop_solution_satisfies_the_algebraic_loop(arm, loop, coupling):
    """The accelerations fed to (6.20) are the ones the applied torque produces (plant or observer)."""
    p, n = 4, 2
    rng = np.random.default_rng(SEED + 1)
    force = {"amplitude": [3.0, 0.0, 2.0], "phase": [0.1, 0.0, 0.4], "omega": [2.0], "t_on": [0.5]}
    sl = sync_loop.build_sync_loop(arm, p, coupling=coupling, loop=loop, params={"force": force})
    x0, t = _state(sl, rng), 1.3
    o = {nm: np.asarray(v) for nm, v in zip(sl.outputs.name_out(), sl.outputs(t, x0, sl.p0))}
    parts = sl.split_state(x0)
    K = sl.K
    d0 = 0.5 * np.sin(t + np.array([0, np.pi / 2]))
    d1 = 0.5 * np.cos(t + np.array([0, np.pi / 2]))
    d2 = -d0
    acc = (o["qdd"] if loop == "exact" else o["xhat_ddot"]).T  # (p, n)
    X1, X2 = parts["x1hat"], parts["x2hat"]
    qr, qrd, qrdd = np_references(K, d0, X1), np_references(K, d1, X2), np_references(K, d2, acc)
    F = np.array(force["amplitude"]) * np.sin(2.0 * (t - 0.5) + np.array(force["phase"]))
    true = mass_model(arm, 0.2 * np.array([2.0, 1.0]))
    lam = 100 * (1 - np.exp(-t))
    for i in range(p):
        g = dict(GAINS, Kd=np.array([2.0, 2.0]), Gamma=np.array([0.5, 0.5]), gamma_eta=0.03)
        tau, *_ = np_arm_controller(arm, t, X1[i], X2[i], qr[i], qrd[i], qrdd[i], parts["ahat"][i, 0],
                                    parts["etahat"][i, 0], parts["Thetahat"][i], g)
        q, qd = parts["q"][i], parts["qd"][i]
        if loop == "exact":
            a_ref = pin.aba(true, true.createData(), q, qd, tau + pin_J(arm, q).T @ F)
        else:  # (6.50) as printed
            e1, e2 = q - X1[i], qd - X2[i]
            rhs = -pin_h(arm.model, X1[i], X2[i]) + tau + 500.0 * e1 + (1 + lam**4) * e2
            a_ref = np.linalg.solve(pin_M(arm.model, X1[i]), rhs)
        msg = f"seed {SEED + 1}, loop {loop}, arm {i}"
        assert np.max(np.abs(o["tau"][:, i] - tau)) / (1 + np.max(np.abs(tau))) < 1e-9, msg
        scale = 1 + np.max(np.abs(a_ref))
        assert np.max(np.abs(acc[i] - a_ref)) / scale < 1e-9, msg
    assert o["loop_residual"].item() < 1e-9 * (1 + np.max(np.abs(o["tau"])))


def test_structured_solve_equals_dense(arm):
    rng = np.random.default_rng(SEED + 2)
    import casadi as ca

    p, n = 5, 2
    for spec in (0.8, {"kind": "table", "table": rng.uniform(0, 1, (p, p))}):
        K = sync.coupling_table(p, n, spec)
        A = [rng.normal(size=(n, n)) + 3 * np.eye(n) for _ in range(p)]
        T = [rng.normal(size=(n, n)) + np.eye(n) for _ in range(p)]
        r = [rng.normal(size=n) for _ in range(p)]
        x = sync.solve_structured([ca.DM(a) for a in A], [ca.DM(b) for b in T], [ca.DM(v) for v in r], K)
        x = np.concatenate([np.asarray(ca.evalf(v)).ravel() for v in x])
        ref = np.linalg.solve(sync.loop_matrix(A, T, K), np.concatenate(r))
        np.testing.assert_allclose(x, ref, rtol=1e-11, atol=1e-12, err_msg=f"seed {SEED + 2}, coupling {spec}")


def test_well_posedness_check(arm):
    p, n, g = 2, 2, 0.5
    K = sync.coupling_table(p, n, g)
    A = [np.diag([1.0, 2.0]), np.diag([1.0, 2.0])]
    ok = sync.check_well_posed(A, [np.eye(n), np.eye(n)], K)
    assert 1 <= ok < 1e3
    # difference mode: A + 2 g T = 0 when T = -A / (2 g): singular loop
    with pytest.raises(WorkbenchError, match="not well posed"):
        sync.check_well_posed(A, [-a / (2 * g) for a in A], K)


def test_bad_inputs(arm):
    with pytest.raises(WorkbenchError):
        sync_loop.build_sync_loop(arm, 3, loop="magic")
    with pytest.raises(WorkbenchError):
        sync.coupling_table(3, 2, {"kind": "all-to-all", "gain": -1.0})
    with pytest.raises(WorkbenchError):
        sync.coupling_table(3, 2, {"kind": "table", "table": [[0, 1], [1, 0]]})
    with pytest.raises(WorkbenchError):
        wb.run_scenario("ch6-sync", robots=1)


def test_cli_bad_arms(tmp_path):
    from workbench.cli import cli

    bad = tmp_path / "bad.toml"
    from khan2015_study import STUDY

    bad.write_text(f'kind = "sync"\nrunner = "{STUDY / "sync_sim.py"}"\nrobot = "thesis-arm"\narms = 1\nhorizon = 1.0\ngrid_step = 0.01\n')
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert "arms must be an integer >= 2" in r.output
    assert not (tmp_path / "o").exists()


def test_two_arm_short_run(arm, tmp_path):
    out = tmp_path / "run"
    res = wb.run_scenario("ch6-sync", robots=2, horizon=0.3, grid_step=0.01, out=out, backend="vm")
    p, n, N = 2, 2, len(res.t)
    assert res.x["q"].shape == (N, p, n) and res.x["tau"].shape == (N, p, n)
    assert res.x["sync"].shape == (N, 1, n)
    np.testing.assert_allclose(res.x["sync"][:, 0], res.x["q"][:, 0] - res.x["q"][:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(res.x["q"][0, :, 0], [0.5, 0.6])  # q1 spread from 0.5..0.6 for p = 2
    s = json.loads((out / "summary.json").read_text())
    assert s["summary"]["loop"] == "exact" and s["parameters"]["loop"] == "exact"
    assert s["summary"]["max_loop_residual"] < 1e-8
    assert (out / "fig6-07_force.png").is_file() and (out / "fig6-22_torques_arm3.png").exists() is False
    assert (out / "fig6-21_torques_arm2.png").is_file() and (out / "animation.gif").is_file()
    assert "loop resolution of (6.20): exact" in (out / "trajectory.csv").read_text().splitlines()[0]
    # the synchronization error shrinks (0.1 rad at t = 0)
    assert abs(res.x["sync"][-1, 0, 0]) < 0.1


def test_block_and_exact_jacobian_agree(arm):
    a = wb.run_scenario("ch6-sync", robots=2, horizon=0.2, grid_step=0.01, backend="vm", jacobian="exact")
    b = wb.run_scenario("ch6-sync", robots=2, horizon=0.2, grid_step=0.01, backend="vm", jacobian="block")
    err = np.max(np.abs(a.x["q"] - b.x["q"]))
    assert err < 1e-5, f"block vs exact Jacobian runs differ by {err}"


def test_exact_jacobian_matches_finite_differences(arm):
    rng = np.random.default_rng(SEED + 3)
    sl = sync_loop.build_sync_loop(arm, 3, jacobian="exact")
    x0, t = _state(sl, rng), 0.8
    J = np.asarray(sl.jac(t, x0, sl.p0))
    f = lambda x: np.asarray(sl.rhs(t, x, sl.p0)).ravel()  # noqa: E731
    Jfd = np.zeros_like(J)
    for k in range(x0.size):
        h = 1e-7 * max(1.0, abs(x0[k]))
        e = np.zeros(x0.size)
        e[k] = h
        Jfd[:, k] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    rel = np.max(np.abs(J - Jfd)) / np.max(np.abs(J))
    assert rel < 1e-6, f"seed {SEED + 3}: relative Jacobian error {rel}"


def test_unsolved_loop_is_reported(arm):
    """At a state with a large ahat the Newton iterations do not solve the loop: the residual says so."""
    p = 4
    rng = np.random.default_rng(SEED + 1)
    force = {"amplitude": [3.0, 0.0, 2.0], "phase": [0.1, 0.0, 0.4], "omega": [2.0], "t_on": [0.5]}
    sl = sync_loop.build_sync_loop(arm, p, coupling=0.5, loop="exact", params={"force": force})
    x0 = _state(sl, rng)
    parts = sl.split_state(x0)
    x0 = sl.initial_state(parts["q"], parts["qd"], x1hat=parts["x1hat"], x2hat=parts["x2hat"], ahat=0.7, etahat=0.4,
                          Thetahat=[0.1, -0.05])
    o = dict(zip(sl.outputs.name_out(), sl.outputs(1.3, x0, sl.p0)))
    a = np.asarray(sl.loop_solution(1.3, x0, sl.p0)).ravel()
    R = np.asarray(sl.residual(1.3, x0, sl.p0, a)[0]).ravel()
    assert float(o["loop_residual"]) > 1.0, f"seed {SEED + 1}: residual {float(o['loop_residual'])}"
    np.testing.assert_allclose(float(o["loop_residual"]), np.max(np.abs(R)), rtol=1e-6)


def test_codegen_scenario_and_compiled_rhs(arm, tmp_path):
    """`workbench codegen --scenario` bundles the p-arm loop; the compiled C rhs equals the CasADi VM."""
    from workbench.cli import cli
    from workbench.codegen import compiled

    out = tmp_path / "bundle"
    r = CliRunner().invoke(cli, ["codegen", "--scenario", "ch6-sync", "--out", str(out)])
    assert r.exit_code == 0, r.output
    man = json.loads((out / "functions.json").read_text())
    names = [f["name"] for f in man["functions"]]
    assert {"sync_rhs", "sync_jac", "sync_controller", "sync_outputs"} <= set(names)
    assert man["sync"]["arms"] == 3 and man["sync"]["loop"] == "exact"
    assert "sync_rhs" in (out / "workbench_gen.h").read_text()
    sl = sync_loop.build_sync_loop(arm, 2, jacobian="block")
    rng = np.random.default_rng(SEED + 4)
    x0 = _state(sl, rng)
    ext = compiled(sl.rhs)
    vm, c = np.asarray(sl.rhs(0.7, x0, sl.p0)).ravel(), np.asarray(ext(0.7, x0, sl.p0)).ravel()
    np.testing.assert_allclose(c, vm, rtol=1e-12, atol=1e-9, err_msg=f"seed {SEED + 4}")
    import casadi as ca

    X = ca.MX.sym("x", sl.nx)
    Jc = ca.Function("Jc", [X], [ca.jacobian(ext(0.7, X, sl.p0), X)])(x0)
    np.testing.assert_allclose(np.asarray(Jc), np.asarray(sl.jac(0.7, x0, sl.p0)), rtol=1e-12, atol=1e-6)
