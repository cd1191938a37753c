"""Simulation (CVODES) of the chapter-5 closed loop: tracking, agreement with scipy Radau,
C vs VM backends, the force break, outputs, and bad input through the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.loop import scenarios as scn
from workbench.cli import cli
from workbench.sim.simulation import integrate, run_scenario

EXPECTED = [f"ch5-{o}-case{c}" for o in ("chgo", "tvhgo") for c in (1, 2, 3, 4)] + ["ch5-compare", "ch5-hgo-case4"]


def test_all_scenarios_listed_and_valid():
    names = scn.list_scenarios()
    assert set(EXPECTED) <= set(names), sorted(set(EXPECTED) - set(names))
    assert "ch6-sync" in names and scn.runner_of("ch6-sync") is not None
    for nm in (n for n in names if scn.runner_of(n) is None):
        sc = scn.validate(scn.load_scenario(nm))
        assert sc.get("title"), nm
        if "compare" not in sc:
            assert sc["horizon"] == 15.0, nm


def test_case_definitions():
    """Cases 1/3 start on the reference, 2/4 at q(0) = [0.5, 0]; 3/4 have a force from 5 s."""
    for obs in ("chgo", "tvhgo"):
        for c in (1, 2, 3, 4):
            sc = scn.load_scenario(f"ch5-{obs}-case{c}")
            assert sc["observer"]["function"].endswith(f"components.py:{obs}")
            assert sc["controller"]["function"].endswith("components.py:robust_adaptive")
            assert sc["initial"]["q"] == ([0.5, 0.0] if c in (2, 4) else [0.0, 0.5])
            forced = any(sc["disturbance"]["amplitude"])
            assert forced == (c in (3, 4)) and sc["disturbance"]["t_on"] == 5.0
            if obs == "tvhgo":
                assert set(sc["observer"]) - {"function"} == {"lambda", "lambda_max", "varsigma", "L3"}


def test_short_run_tracks():
    """Case 2, 2 s: the tracking error qr - q shrinks from 0.5 rad."""
    r = run_scenario("ch5-chgo-case2", horizon=2.0)
    e = np.linalg.norm(r.x["e"], axis=1)
    assert e[0] == pytest.approx(np.sqrt(0.5), rel=1e-12)
    late = e[r.t >= 1.5].max()
    assert late < 0.2 * e[0], f"max |e| on [1.5, 2] = {late}"
    assert r.x["q"].shape == (len(r.t), 2) and r.x["fext"].shape == (len(r.t), 3)
    assert r.summary["backend"] in ("c", "vm")
    assert r.summary["solver_stats"]["nsteps"] > 0


def test_cvodes_agrees_with_scipy_radau():
    """Same rhs, 0.3 s of case 2 with the thesis's stiff CHGO (L4 = 1e8): CVODES vs Radau."""
    from scipy.integrate import solve_ivp

    from khan2015_study import thesis_loop

    robot = wb.load_robot("thesis-arm")
    cl = thesis_loop(robot)
    x0 = cl.initial_state([0.5, 0.0], [0.0, 0.0], {"ahat": 0.02, "etahat": 0.02})
    p = cl.p0
    grid = np.linspace(0, 0.3, 7)
    X, _ = integrate(cl.rhs, x0, p, grid, solver={"abstol": 1e-11, "reltol": 1e-10})
    f = lambda t, x: np.array(cl.rhs(t, x, p)).ravel()  # noqa: E731
    jac = lambda t, x: np.array(cl.jac(t, x, p))  # noqa: E731
    sol = solve_ivp(f, (0, 0.3), x0, method="Radau", t_eval=grid, rtol=1e-10, atol=1e-11, jac=jac)
    assert sol.success
    Y = sol.y.T
    scale = 1 + np.abs(Y)
    err = np.abs(X - Y) / scale
    assert err.max() < 1e-6, f"max rel diff {err.max():.2e} at {np.unravel_index(err.argmax(), err.shape)}"


def test_c_backend_matches_vm():
    pytest.importorskip("workbench.codegen")
    a = run_scenario("ch5-tvhgo-case4", horizon=6.0, backend="vm")
    b = run_scenario("ch5-tvhgo-case4", horizon=6.0)
    assert a.summary["backend"] == "vm"
    if b.summary["backend"] != "c":
        pytest.skip("compiled backend not available")
    d = max(np.abs(a.x[k] - b.x[k]).max() / (1 + np.abs(a.x[k]).max()) for k in ("q", "qd", "qhat", "tau"))
    assert d < 1e-6, d


def test_force_onset_is_a_break():
    r = run_scenario("ch5-chgo-case3", horizon=5.5, grid_step=0.013)
    assert 5.0 in r.t
    assert r.parameters["breaks"] == [5.0]
    assert r.summary["solver_stats"]["segments"] == 2
    f = r.x["fext"]
    assert np.all(f[r.t < 5.0] == 0)
    on = r.t >= 5.0
    ref = 1.5 * np.column_stack([np.sin(2 * (r.t[on] - 5)), 0 * r.t[on], np.cos(2 * (r.t[on] - 5))])
    assert np.allclose(f[on], ref)


def test_outputs_written(tmp_path):
    out = tmp_path / "run"
    r = run_scenario("ch5-hgo-case4", horizon=1.0, out=out)
    assert r.out == out.resolve()
    names = {p.name for p in out.iterdir()}
    for f in ("trajectory.csv", "summary.json", "positions.png", "torques.png", "estimation_errors.png",
              "tracking_errors.png", "adaptive.png", "velocities.png", "force.png"):
        assert f in names, f
    data = json.loads((out / "summary.json").read_text())
    assert data["parameters"]["observer"] == "high_gain"
    assert data["summary"]["peak_abs_tau"] == pytest.approx(np.abs(r.x["tau"]).max(axis=0).tolist())
    csv = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == len(r.t) and np.allclose(csv[:, 0], r.t)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_compare_scenario(tmp_path):
    r = run_scenario("ch5-compare", horizon=0.5, out=tmp_path / "cmp")
    assert set(r.runs) == {"ch5-chgo-case4", "ch5-tvhgo-case4"}
    assert (tmp_path / "cmp" / "comparison.png").is_file()
    assert (tmp_path / "cmp" / "ch5-tvhgo-case4" / "trajectory.csv").is_file()


def test_hgo_saturation():
    r = run_scenario("ch5-hgo-case4", horizon=0.3, saturation={"u_max": 5.0})
    assert np.abs(r.x["tau"]).max() <= 5.0 + 1e-12
    assert r.summary["saturated_fraction"] > 0
    assert np.abs(r.x["tau_c"]).max() > 5.0


# ---------------------------------------------------------------- bad input
BAD = {
    "malformed": ('extends = "_ch5-base"\n[controller\nK = 1\n', "malformed scenario file"),
    "size": ('extends = "_ch5-base"\n[controller]\nGamma = [1.0, 2.0, 3.0]\n', "controller.Gamma must have 2 entries"),
    "initial": ('extends = "_ch5-base"\n[initial]\nq = [0.1, 0.2, 0.3]\n', "initial q must have shape (2,)"),
    "negative": ('extends = "_ch5-base"\n[controller]\nK = [-1.0, 2.0]\n', "controller.K must be > 0"),
    "zero_eps": ('extends = "_ch5-base"\n[observer]\nkind = "high_gain"\neps = 0.0\n', "observer.eps must be > 0"),
    "unknown_gain": ('extends = "_ch5-base"\n[controller]\nKp = 1.0\n', "unknown parameter 'controller.Kp'"),
    "horizon": ('extends = "_ch5-base"\nhorizon = -1.0\n', "horizon must be > 0"),
    "solver": ('extends = "_ch5-base"\nhorizon = 0.5\n[solver]\nmax_num_steps = 3\n', "CVODES failed after t="),
}


def _run_cli(args):
    runner = CliRunner()
    return runner.invoke(cli, args)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_cli(tmp_path, case):
    text, msg = BAD[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    out = tmp_path / "out"
    res = _run_cli(["simulate", "--scenario", str(path), "--out", str(out)])
    assert res.exit_code == 2, (res.exit_code, res.output)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("workbench: error:"), res.stderr
    assert msg in lines[0], lines[0]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_unknown_scenario_lists_known(tmp_path):
    res = _run_cli(["simulate", "--scenario", "no-such-case", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    line = res.stderr.strip()
    assert "\n" not in line and "unknown scenario 'no-such-case'" in line and "ch5-chgo-case1" in line
    assert not (tmp_path / "o").exists()


def test_solver_failure_reports_time_and_state(tmp_path):
    path = tmp_path / "stiff.toml"
    path.write_text('extends = "_ch5-base"\nhorizon = 0.5\n[solver]\nmax_num_steps = 3\n')
    with pytest.raises(wb.WorkbenchError) as ei:
        run_scenario(path, out=tmp_path / "o")
    msg = str(ei.value)
    assert "t=" in msg and "q=" in msg and "Thetahat=" in msg and "\n" not in msg
    assert not (tmp_path / "o").exists()


def test_list_cli():
    res = _run_cli(["simulate", "--list"])
    assert res.exit_code == 0
    assert all(nm in res.output for nm in EXPECTED)


def test_no_figures_through_a_runner_and_a_comparison(tmp_path):
    """``figures=False`` reaches a scenario's own runner (the ch6 sync runner takes it): data files, no PNG
    or GIF; on a comparison it writes every run's data and no figure at all."""
    r = run_scenario("ch6-sync", horizon=0.05, out=tmp_path / "sync", figures=False)
    assert r.out == (tmp_path / "sync").resolve()
    names = sorted(p.name for p in (tmp_path / "sync").iterdir())
    assert names == [".workbench-output.json", "signals.npz", "summary.json", "trajectory.csv"], names
    run_scenario("ch5-compare", horizon=0.5, out=tmp_path / "cmp", figures=False)
    files = sorted(p.relative_to(tmp_path / "cmp").as_posix() for p in (tmp_path / "cmp").rglob("*") if p.is_file())
    assert not [f for f in files if f.endswith((".png", ".gif"))], files
    for nm in ("ch5-chgo-case4", "ch5-tvhgo-case4"):
        assert f"{nm}/trajectory.csv" in files and f"{nm}/summary.json" in files, files
    assert "summary.json" in files
