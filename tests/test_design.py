"""Observer-gain design (workbench.analysis.observer_design), chapter 4 (4.17)-(4.28), (4.40)-(4.44).

Independent routes: Pinocchio's ABA by central differences for the linearisation, scipy's
``solve_continuous_are`` for the Kalman gain, ``numpy.roots`` for the Routh test, the closed
form of a second-order peak for the H-infinity sweep, eigenvalues of the closed loop of
``workbench.loop.closed_loop`` for the separation check.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

import workbench as wb
from workbench.analysis import observer_design as D
from workbench.errors import WorkbenchError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def arm():
    return wb.load_robot("thesis-arm")


@pytest.fixture(scope="module")
def hgo_design(arm):
    return D.design_observer(arm, "hgo", alpha=(2.0, 1.0), eps=0.01, eps_sweep=[0.004, 0.01, 0.025])


def _sorted(z):
    z = np.asarray(z)
    return z[np.lexsort((z.imag, z.real))]


# ---------------------------------------------------------------------------
@pytest.mark.parametrize("t_ref", [0.0, 1.3])
def test_linearisation_matches_pinocchio_aba_differences(arm, t_ref):
    lin = D.linearise(arm, t_ref)
    model = arm.model
    data = model.createData()
    n = lin.n

    def f(x):
        return pin.aba(model, data, x[:n], x[n:], lin.tau)

    x0 = np.concatenate([lin.q, lin.qd])
    assert np.allclose(f(x0), lin.qdd, atol=1e-10), "reference point is not on the trajectory"
    h = 1e-6
    J = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(2 * n)])
    assert np.allclose(lin.A[n:, :], J, atol=1e-6), (lin.A[n:, :], J)
    assert np.allclose(lin.A[:n, n:], np.eye(n)) and np.allclose(lin.A[:n, :n], 0)
    Minv = np.linalg.inv(pin.crba(model, data, lin.q))
    assert np.allclose(lin.B[n:], (Minv + Minv.T) / 2, atol=1e-12)


def test_place_gives_the_requested_poles(arm):
    poles = [-3.0, -4.0, -5.0 + 2.0j, -5.0 - 2.0j]
    d = D.design_observer(arm, "place", poles=poles, t_ref=0.7)
    got = np.linalg.eigvals(d.lin.A - d.L @ d.lin.C)
    assert np.allclose(_sorted(got), _sorted(poles), atol=1e-8), got
    assert d.report["design"]["placement_residual"] < 1e-8
    assert d.report["hurwitz"]["verdict"] is True
    assert d.observer == "luenberger" and "full matrix" in d.layout_note  # full L on the linearised robot


def test_place_per_joint_on_chain_maps_to_chgo_layout(arm):
    d = D.design_observer(arm, "place", poles=[-10.0, -20.0], model="chain")
    assert d.observer == "chgo"
    assert np.allclose(d.p, [30.0, 0.0, 200.0, 0.0])  # (s + 10)(s + 20) = s^2 + 30 s + 200
    lc = d.report["layout_check"]
    assert lc["passed"] and lc["residual_rel"] < 1e-12


def test_lqe_gain_equals_scipy_riccati(arm):
    seed = 20261213
    rng = np.random.default_rng(seed)
    for output in ("position", "full"):
        lin = D.linearise(arm, 0.4, output)
        n2, ny = lin.A.shape[0], lin.C.shape[0]
        G = rng.normal(size=(n2, n2))
        Q = G @ G.T + 0.1 * np.eye(n2)
        H = rng.normal(size=(ny, ny))
        R = H @ H.T + 0.5 * np.eye(ny)
        d = D.design_observer(arm, "lqe", Q=Q, R=R, t_ref=0.4, output=output)
        P = scipy.linalg.solve_continuous_are(lin.A.T, lin.C.T, Q, R)
        L = P @ lin.C.T @ np.linalg.inv(R)  # (4.17)
        assert np.allclose(d.L, L, rtol=1e-7, atol=1e-9), f"seed {seed}, output {output}"
        assert d.report["hurwitz"]["verdict"], f"seed {seed}"
        assert d.report["lyapunov"]["positive_definite"], f"seed {seed}"


def test_routh_hurwitz_agrees_with_roots():
    seed = 7
    rng = np.random.default_rng(seed)
    for k in range(200):
        deg = int(rng.integers(1, 6))
        c = rng.normal(size=deg) * 3 + rng.uniform(0, 3)
        roots = np.roots(np.concatenate([[1.0], c]))
        expect = bool(np.max(roots.real) < -1e-9)
        if abs(np.max(roots.real)) < 1e-6:
            continue
        assert D.routh_hurwitz(c)["hurwitz"] == expect, f"seed {seed}, draw {k}, coeffs {c}"
    assert D.routh_hurwitz([2.0, 1.0])["hurwitz"]
    for bad in ([2.0, -1.0], [-1.0, 1.0], [1.0, 0.0], [0.0, 1.0]):
        assert not D.routh_hurwitz(bad)["hurwitz"], bad


def test_hgo_poles_scale_with_eps_and_bad_alpha_rejected(arm):
    for eps in (0.1, 0.01):
        d = D.design_observer(arm, "hgo", alpha=(3.0, 2.0), eps=eps, model="chain", eps_sweep=[eps, 2 * eps])
        # (s + 1)(s + 2) = s^2 + 3 s + 2: per joint poles -1/eps, -2/eps
        assert np.allclose(_sorted(np.linalg.eigvals(d.A_obs)), _sorted([-1 / eps] * 2 + [-2 / eps] * 2), rtol=1e-9)
        assert d.p == [3.0, 2.0, eps, 0.0] and d.observer == "hgo"
    for alpha in ((2.0, -1.0), (-1.0, 1.0), (1.0, 0.0)):
        with pytest.raises(WorkbenchError, match="Hurwitz"):
            D.design_observer(arm, "hgo", alpha=alpha, eps=0.01)
    with pytest.raises(WorkbenchError, match="eps must be > 0"):
        D.design_observer(arm, "hgo", eps=0.0)


def test_hgo_report(hgo_design):
    d = hgo_design
    assert d.report["layout_check"]["passed"]
    hv = d.report["hinf_versus_eps"]
    assert hv["eq_4_40_check"]["verdict"]  # (4.40) is the transfer function of (4.34)-(4.35)
    # ||G||_inf = O(eps): fitted exponent of eps is 1 on the chain (the x2 channel's DC gain alpha1 eps/alpha2)
    assert abs(hv["fit_chain"]["k"] + 1.0) < 1e-3
    for r in hv["rows"]:
        # peak at w = 0: |G(0)| = |[eps^2/alpha2, alpha1 eps/alpha2]| = eps sqrt(eps^2 + 4) for alpha = (2, 1)
        exact = r["eps"] * np.sqrt(r["eps"] ** 2 + 4.0)
        assert abs(r["hinf_chain"] - exact) < 1e-9 * exact
    assert d.report["hinf"]["hamiltonian_check"]["confirmed"]
    ly = d.report["lyapunov"]
    assert ly["positive_definite"] and ly["residual"] < 1e-8


def test_hinf_sweep_matches_second_order_closed_form():
    # G(s) = w0^2/(s^2 + 2 z w0 s + w0^2): peak 1/(2 z sqrt(1 - z^2)) for z < 1/sqrt(2)
    for z, w0 in ((0.05, 3.0), (0.2, 40.0), (0.5, 0.7)):
        A = np.array([[0.0, 1.0], [-w0**2, -2 * z * w0]])
        B = np.array([[0.0], [w0**2]])
        C = np.array([[1.0, 0.0]])
        h = D.hinf_norm(A, B, C)
        exact = 1 / (2 * z * np.sqrt(1 - z**2))
        assert abs(h["value"] - exact) < 1e-8 * exact, (z, w0, h["value"], exact)
        assert abs(h["omega_peak"] - w0 * np.sqrt(1 - 2 * z**2)) < 1e-4 * w0
        assert h["hamiltonian_check"]["confirmed"]


def test_separation_linear_and_where_it_fails(arm, hgo_design):
    sep = D.separation_check(arm, hgo_design, theta=0.2, e0=0.05)
    lin = sep["linear"]
    assert lin["verdict"] and lin["eigenvalue_residual_rel"] < 1e-9 and lin["determinant_identity_residual_rel"] < 1e-9
    assert sep["stabilisable_AB"]["verdict"]
    assert sep["tau_c_minus_tau_ref"] < 1e-9  # controller output at the point = inverse dynamics
    cases = sep["nonlinear"]["cases"]
    nom = cases["nominal_plant_xhat_eq_x"]
    # the closed loop of workbench.loop.closed_loop, nominal plant, xhat = x: block triangular, equal to (4.27)
    assert nom["separation_holds"] and nom["jacobian_minus_Abar_rel"] < 1e-9
    mis = cases["true_plant_theta_0.2"]
    off = cases["nominal_plant_estimation_error_0.05rad"]
    for c in (mis, off):
        assert not c["separation_holds"]
        assert c["de_dx_block_norm"] > 1.0 and c["eigenvalue_residual_vs_union_rel"] > 1e-3


def test_peaking_exponent_short_sweep(arm):
    pk = D.peaking_sweep("thesis-arm", [0.02, 0.01, 0.005], u_max_values=(0.0, 40.0), horizon=0.15)
    f0 = pk["fits"]["u_max=0"]
    assert 0.85 < f0["peak_velocity_estimation_error"]["k"] < 1.15, f0  # O(1/eps), (4.42)-(4.44)
    assert 0.7 < f0["peak_tau_excess"]["k"] < 1.3, f0
    fs = pk["fits"]["u_max=40"]
    assert fs["tau_within_u_max"]
    sat = [r for r in pk["rows"] if r["u_max"] == 40.0]
    assert max(r["peak_tau"] for r in sat) <= 40.0 + 1e-9
    assert any(r["peak_tau_commanded"] > 40.0 for r in sat)  # the saturation is active
    # saturation does not remove the observer's peaking
    assert 0.85 < fs["peak_velocity_estimation_error"]["k"] < 1.15, fs


# ---------------------------------------------------------------------------
BAD = [
    (["--robot", "thesis-arm", "--method", "hgo", "--eps", "0"], "eps must be > 0"),
    (["--robot", "thesis-arm", "--method", "hgo", "--eps=-0.1"], "eps must be > 0"),
    (["--robot", "thesis-arm", "--method", "hgo", "--alpha=2,-1"], "Hurwitz"),
    (["--robot", "thesis-arm", "--method", "place", "--poles=-1,-1,-1,-1"], "cannot be placed"),
    (["--robot", "thesis-arm", "--method", "place", "--poles=-1+1j,-2,-3,-4"], "conjugate"),
    (["--robot", "thesis-arm", "--method", "place", "--poles=-1,-2,-3"], "give 4 poles"),
    (["--robot", "thesis-arm-horizontal", "--method", "place", "--poles=-1,-2,-3,-4", "--output", "velocity"],
     "not observable"),
    (["--robot", "thesis-arm-horizontal", "--method", "lqe", "--Q", "1", "--R", "1", "--output", "velocity"],
     "not detectable"),
    (["--robot", "thesis-arm", "--method", "lqe", "--Q", "0", "--R", "1", "--model", "chain"], "not stabilisable"),
    (["--robot", "thesis-arm", "--method", "lqe", "--Q", "1", "--R", "0"], "R must be positive definite"),
    (["--robot", "thesis-arm", "--method", "lqe", "--Q=-1,1,1,1", "--R", "1"], "Q must be positive semi-definite"),
    (["--robot", "thesis-arm", "--method", "lqe", "--Q", "[[1,2],[2,1]]", "--R", "1"], "Q must be 4 x 4"),
]


@pytest.mark.parametrize("args,msg", BAD, ids=[m for _, m in BAD])
def test_cli_bad_input_one_line(args, msg, tmp_path):
    out = tmp_path / "o"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "design", "observer", *args, "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert p.returncode != 0
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_cli_writes_report_and_figure(tmp_path):
    out = tmp_path / "d"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "design", "observer", "--robot", "thesis-arm",
                        "--method", "lqe", "--Q", "1", "--R", "0.01", "--model", "chain", "--json", "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["observer"] == "chgo" and rep["layout_check"]["passed"]
    assert rep["separation"]["linear"]["verdict"]
    assert json.loads((out / "design.json").read_text())["method"] == "lqe"
    assert (out / "design.png").stat().st_size > 1000


def test_analyse_thesis_gains_closed_form(arm):
    # chain model, per joint A0 - L C = [[-L1, 1 - L2], [-L3, -L4]] (5.28)-(5.29) with C = I
    L4 = 1.0 + 100.0**4
    d = D.analyse_gains(arm, "chgo", [51.0, 1.0, 50.0, L4], model="chain")
    assert np.allclose(_sorted(np.linalg.eigvals(d.A_obs)).real, [-L4, -L4, -51.0, -51.0], rtol=1e-9)
    assert d.report["hurwitz"]["verdict"] and d.report["layout_check"]["passed"]
    # TVHGO (5.40) frozen at t = 0.01 s: lambda1 ~ 0.995, det = L1 L4 - L3 (1 - L2) ... < 0: a saddle
    lam1 = 100.0 * (1 - np.exp(-0.01))
    L1, L2, L3, L4 = 51.0, 1 + lam1, 500.0, 1 + lam1**4
    det = L1 * L4 - (1 - L2) * (-L3)
    assert det < 0
    d = D.analyse_gains(arm, "tvhgo", [100.0, 100.0, 1.0, 500.0], t_gain=0.01, model="chain")
    assert d.report["hurwitz"]["verdict"] is False
    ev = np.linalg.eigvals(np.array([[-L1, 1 - L2], [-L3, -L4]]))
    assert np.allclose(_sorted(np.linalg.eigvals(d.A_obs)), _sorted(np.repeat(ev, 2)), rtol=1e-9)


# --- the matrix-gain observer that holds place/lqe designs -------------------------------------

def test_luenberger_observer_equals_numpy_formula():
    """observer_luenberger (the workbench's matrix-gain observer) against numpy + Pinocchio."""
    import pinocchio as pin

    from workbench.loop.closed_loop import build_closed_loop
    from workbench.components import controllers, observers

    robot = wb.load_robot("thesis-arm")
    ofn = build_closed_loop(robot, controllers.pd_gravity(), observer=observers.luenberger()).observer_fn

    def F(x1h, x2h, y, tau, p):
        zd = np.asarray(ofn(0.0, y, tau, np.concatenate([x1h, x2h]), p)[0]).ravel()
        return zd[:2], zd[2:]
    model, data = robot.model, robot.model.createData()
    seed = 20150471
    rng = np.random.default_rng(seed)
    for _ in range(20):
        x1h, x2h, y, tau = (rng.uniform(-1, 1, 2) for _ in range(4))
        L = rng.uniform(-50, 50, (4, 2))
        M = pin.crba(model, data, x1h)
        M = np.triu(M) + np.triu(M, 1).T
        acc = np.linalg.solve(M, tau - pin.nonLinearEffects(model, data, x1h, x2h))
        ref1 = x2h + L[:2] @ (y - x1h)
        ref2 = acc + L[2:] @ (y - x1h)
        o1, o2 = F(x1h, x2h, y, tau, L.ravel(order="F"))
        assert np.allclose(np.asarray(o1).ravel(), ref1, rtol=1e-12, atol=1e-12), f"seed {seed}"
        assert np.allclose(np.asarray(o2).ravel(), ref2, rtol=1e-12, atol=1e-12), f"seed {seed}"


def test_place_design_runs_in_the_closed_loop(tmp_path):
    """A full-matrix pole-placement design maps to observer_luenberger and is simulated."""
    from workbench.loop.scenarios import SCENARIO_DIR

    from workbench.analysis.observer_design import design_observer

    d = design_observer("thesis-arm", "place", poles=[-20, -25, -30, -35])
    assert d.observer == "luenberger" and len(d.p) == 8
    assert d.report["layout_check"]["passed"], d.report["layout_check"]
    f = tmp_path / "placed.toml"
    f.write_text(
        f'extends = "{SCENARIO_DIR / "ch5-chgo-case4.toml"}"\nhorizon = 4.0\n'
        f'[initial]\nqhat_offset = [0.05, -0.05]\n[observer]\nkind = "luenberger"\nL = {list(d.p)}\n'
    )
    r = wb.run_scenario(f)
    eq = np.abs(r.x["eq"])
    assert eq[0].max() > 0.04  # the initial estimation error is there ...
    assert eq[-200:].max() < 0.02, eq[-200:].max()  # ... and decays to the model-mismatch level

