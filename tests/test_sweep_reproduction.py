"""The thesis reproduction search: its verdicts come from the runs (re-simulated here through
run_scenario with the draw's values), the same draw is used in every case, and its output files."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.io.files import load_module
from workbench.sim.simulation import run_scenario
from workbench.loop.scenarios import SCENARIO_DIR


@pytest.fixture(scope="module")
def repro():
    return load_module(SCENARIO_DIR.parent / "reproduction.py", what="study module")


def test_draws_seeded_and_in_the_box(repro):
    a, b = repro.draw_choices(20, seed=4), repro.draw_choices(20, seed=4)
    assert a == b, "seed 4"
    for c in a:
        for k, spec in repro.BOX.items():
            if "choices" in spec:
                assert c[k] in spec["choices"]
            else:
                lo, hi = spec["range"]
                assert lo <= c[k] <= hi, (k, c[k], "seed 4")


def test_verdicts_from_the_runs(repro, tmp_path):
    seed = 3
    cases = ["ch5-tvhgo-case4", "ch5-chgo-case1"]
    res = repro.search(3, seed, cases=cases, workers=1, refine=3)
    choices = repro.draw_choices(3, seed)
    assert res["choices"] == choices
    c4 = res["cases"]["ch5-tvhgo-case4"]
    cl = c4["closest"]
    ch = choices[cl["draw"]]
    # re-simulate the closest run through the scenario route with the draw's values
    A = repro.AXIS[4]
    ph = repro.PHASES[ch["waveform"]]
    m = ch["initial_error"]
    q0 = {"plant": [0.5, 0.0], "observer": [0.0, 0.5], "plant and observer": [0.5, 0.0]}[m]
    off = {"plant": [0.0, 0.0], "observer": [0.5, -0.5], "plant and observer": [-0.5, 0.5]}[m]
    qdoff = [0.5, 0.0] if ch["velocity_error"] == "observer" else [0.0, 0.0]
    r = run_scenario("ch5-tvhgo-case4", controller={"gamma_eta": ch["gamma_eta"]}, observer={"varsigma": ch["varsigma"]},
                     disturbance={"amplitude": [ch["force_fraction_F1"] * A, 0.0, ch["force_fraction_F2"] * A],
                                  "phase": [ph[0], 0.0, ph[1]], "omega": ch["omega"]},
                     initial={"q": q0, "qhat_offset": off, "qdhat_offset": qdoff, "etahat": ch["etahat0"]})
    peak = max(r.summary["peak_abs_tau"])
    vel = max(r.summary["max_abs_velocity_estimation_error"])
    assert abs(peak - cl["peak_tau"]) < 1e-9 * peak, f"seed {seed}"
    assert abs(vel - cl["vel_err"]) < 1e-9 * max(1, vel), f"seed {seed}"
    tgt = repro.TARGETS["ch5-tvhgo-case4"]
    ok = abs(peak - tgt["peak_tau"]) <= repro.TORQUE_TOL * tgt["peak_tau"] and tgt["vel_err"][0] <= vel <= tgt["vel_err"][1]
    assert (cl["draw"] in c4["reproducing_draws"]) == ok
    assert c4["verdict"].startswith("reproduced") == (bool(c4["reproducing_draws"]) or c4.get("refined", {}).get("reproduces", False))
    if "refined" in c4:
        assert c4["refined"]["distance"] >= 0 and c4["refined"]["evaluations"] == 3
    # the joint statement counts the same draw across cases
    j = res["joint"]
    assert j["cases_matched"] == sum(j["best_draw"] in res["cases"][c]["reproducing_draws"] for c in cases)
    out = repro.write(res, tmp_path / "r")
    data = json.loads((out / "reproduction.json").read_text())
    assert set(data["cases"]) == set(cases) and "(5.5) printed reading" in data["not_searched"]
    md = (out / "reproduction.md").read_text()
    assert "ch5-tvhgo-case4" in md and "Not searched" in md


def test_distance_zero_inside_the_tolerances(repro):
    row = {"peak_abs_tau[0]": 80.0 * (1 + 0.5 * repro.TORQUE_TOL), "peak_abs_tau[1]": 1.0,
           "max_abs_velocity_estimation_error[0]": 2.0, "max_abs_velocity_estimation_error[1]": -3.0}
    assert repro._distance("ch5-tvhgo-case4", row) == 0.0
    row["max_abs_velocity_estimation_error[0]"] = 60.0
    assert math.isclose(repro._distance("ch5-tvhgo-case4", row), 1.0)
    assert np.isfinite(repro._distance("ch5-chgo-case2", row))


# -- (5.5) as printed --------------------------------------------------------------
@pytest.fixture(scope="module")
def printed():
    return load_module(SCENARIO_DIR.parent / "printed_reading.py", what="study module")


@pytest.fixture(scope="module")
def loop4(printed):
    return printed._Loop(printed._design("ch5-chgo-case4"))


def _f(loop):
    import casadi as ca

    t, x, z, p = loop.sym
    return ca.Function("f", [t, x, z, p], [loop.xdot])


def test_acc_loop_is_the_case_loop_at_the_reference_acceleration(loop4):
    """With z = qrdd(t) the DAE's right-hand side is the scenario's closed loop (the route of every run)."""
    seed = 11
    rng = np.random.default_rng(seed)
    f = _f(loop4)
    x0 = loop4.design.initial_state(p=loop4.p)
    for _ in range(5):
        t = rng.uniform(0, 15)
        x = x0 + 0.2 * rng.standard_normal(x0.size)
        qrdd = -0.5 * np.sin(np.array([t, t + np.pi / 2]))
        a = np.array(f(t, x, qrdd, loop4.p)).ravel()
        b = np.array(loop4.base_rhs(t, x, loop4.p_base)).ravel()
        assert np.allclose(a, b, rtol=1e-13, atol=1e-12), f"seed {seed}, t={t}"


def test_loop_jacobians_against_closed_forms(printed, loop4):
    """Measured reading with ahat = 0 (tau_a1 = 0) and qhat = q: I - M^-1 M0 = I/6 exactly (point masses
    +20 %: M = 1.2 M0). Estimated reading: I - d(x2hat_dot)/dz keeps only tau_a1: rank <= 1 (two joints)."""
    seed = 12
    rng = np.random.default_rng(seed)
    sl = loop4.cl.state_slices()
    for _ in range(5):
        x = loop4.design.initial_state(p=loop4.p).copy()
        x[sl["q"]] = rng.uniform(-1, 1, 2)
        x[sl["qhat"]] = x[sl["q"]]
        x[sl["qd"]] = rng.uniform(-1, 1, 2)
        x[sl["qdhat"]] = x[sl["qd"]] + 0.1 * rng.standard_normal(2)
        z = rng.normal(0, 3, 2)
        t = rng.uniform(0, 15)
        x[sl["ahat"]] = 0.0
        J = np.array(loop4.jac["measured"](t, x, z, loop4.p))
        assert np.allclose(J, np.eye(2) / 6, atol=1e-12), f"seed {seed}: {J}"
        x[sl["ahat"]] = rng.uniform(0.01, 0.5)
        sv = np.linalg.svd(np.array(loop4.jac["estimated"](t, x, z, loop4.p)), compute_uv=False)
        assert sv[-1] <= 1e-12 * max(1.0, sv[0]) and sv[0] > 1e-8, f"seed {seed}: {sv}"


def test_measured_reading_dae_against_finite_differences(printed):
    """The IDAS run of the measured reading (case 1, first 0.5 s): its algebraic variable z is the
    plant's acceleration, checked against central differences of the integrated qd."""
    base = printed._design("ch5-chgo-case1").with_changes(horizon=0.5, grid_step=0.0005)
    loop = printed._Loop(base)
    grid = base.grid()
    X, Z, stats = printed._simulate_measured(loop, grid, base.initial_state(p=base.parameter_values()))
    assert stats["max_loop_residual"] < 1e-6
    qd = X[:, loop.cl.state_slices()["qd"]]
    h = grid[1] - grid[0]
    fd = (qd[2:] - qd[:-2]) / (2 * h)
    assert np.abs(fd - Z[1:-1]).max() < 5e-3 * max(1.0, np.abs(Z).max()), np.abs(fd - Z[1:-1]).max()  # O(h^2) of fast dynamics


def test_printed_reading_verdicts_are_computed(printed):
    """Case 2 has no consistent initial acceleration (the least-squares residual is reported and is
    not small); the estimated reading's loop Jacobian is singular on the case's run."""
    res = printed.printed_reading(["ch5-chgo-case2"], simulate=False)
    m = res["ch5-chgo-case2"]["measured"]
    assert m["status"].startswith("no consistent acceleration at t = 0 s"), m["status"]
    assert float(m["status"].split("at least ")[1].split()[0]) > 1.0
    est = res["ch5-chgo-case2"]["estimated"]
    assert est["verdict"].startswith("singular") and est["loop_jacobian"]["sv_min_max"] < 1e-12
